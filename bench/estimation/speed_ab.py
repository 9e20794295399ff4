"""The speed cases of bench/estimation/run.py for two trees in the same run, in turns.

    .venv/bin/python bench/estimation/run.py --parts speed --baseline ../main-checkout

One worker process per tree (``--worker ROOT``: that tree's app on sys.path, malloc tuned as
the service's workers tune it) times a case when asked on its stdin; the parent asks the two
in alternating order, a few estimates at a time, so that both see the same load on a shared
host. Each figure is the median of this thread's CPU time over all the estimates of a case
(and the median wall time beside it). Standard library in the parent; numpy in the workers.
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve()
# (name, method, N, estimates per turn): the speed goals' cases and the linear pairs of the
# BoofCV comparison (its first scene of each N)
CASES = (("gold_standard_n100", "gold_standard", 100, 10),
         ("gold_standard_n2000", "gold_standard", 2000, 2),
         ("robust_50pct_n1000", "robust50", 1000, 1),
         ("linear_n100", "linear", 100, 10),
         ("linear_n2000", "linear", 2000, 2))


def _scene(method: str, n: int) -> Any:
    from bench.estimation.scene import synthetic_scene
    if method == "robust50":
        return synthetic_scene(n, sigma=1.0 / 3.0, seed=99, outlier_fraction=0.5)
    if method == "linear":
        return synthetic_scene(n, sigma=1.0, seed=70000 + n)
    return synthetic_scene(n, sigma=1.0, seed=7 + n)


def worker(root: str) -> None:
    """Answer "method n k" lines with k (wall, CPU) pairs of one estimate each."""
    sys.path.insert(0, root)
    os.chdir(root)
    from app.geometry import estimation as est
    from app.runtime import allocator
    allocator.tune()
    calls: dict[tuple[str, int], Any] = {}
    for line in sys.stdin:
        method, n_text, k_text = line.split()
        key = (method, int(n_text))
        if key not in calls:
            s = _scene(*key)
            if method == "robust50":
                opts = est.RobustOptions(seed=0)
                calls[key] = lambda s=s, o=opts: est.estimate_trifocal(points=s.points, robust=o)
            else:
                calls[key] = lambda s=s, m=method: est.estimate_trifocal(points=s.points,
                                                                          method=m)
            calls[key]()                      # warm-up
        out = []
        for _ in range(int(k_text)):
            c0, t0 = time.thread_time(), time.perf_counter()
            calls[key]()
            out += [time.perf_counter() - t0, time.thread_time() - c0]
        print(" ".join(repr(x) for x in out), flush=True)


def alternate(roots: dict[str, Path], rounds: int) -> dict[str, Any]:
    """Median wall and CPU seconds of each case for each tree, asked in alternating order."""
    env = dict(os.environ, OPENBLAS_NUM_THREADS=os.environ.get("OPENBLAS_NUM_THREADS", "1"))
    procs = {name: subprocess.Popen([sys.executable, str(HERE), "--worker", str(root)],
                                    stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
                                    env=env) for name, root in roots.items()}
    out: dict[str, Any] = {}
    try:
        for case, method, n, k in CASES:
            wall: dict[str, list[float]] = {name: [] for name in roots}
            cpu: dict[str, list[float]] = {name: [] for name in roots}
            order = list(roots)
            for r in range(rounds):
                for name in (order if r % 2 == 0 else order[::-1]):
                    p = procs[name]
                    assert p.stdin is not None and p.stdout is not None
                    p.stdin.write(f"{method} {n} {k}\n")
                    p.stdin.flush()
                    xs = [float(x) for x in p.stdout.readline().split()]
                    wall[name] += xs[0::2]
                    cpu[name] += xs[1::2]
            out[case] = {name: {"median_s": statistics.median(wall[name]),
                                "cpu_median_s": statistics.median(cpu[name]),
                                "estimates": len(cpu[name])} for name in roots}
            print(f"  {case}: " + ", ".join(
                f"{name} {1e3 * v['cpu_median_s']:.3f} ms CPU" for name, v in out[case].items()),
                flush=True)
    finally:
        for p in procs.values():
            if p.stdin is not None:
                p.stdin.close()
            p.wait()
    return out


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "--worker":
        worker(sys.argv[2])
    else:
        sys.exit(__doc__)
