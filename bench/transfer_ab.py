"""Line transfer of this tree against another checkout (main), in turns: two worker
processes, one per tree, each timing one turn of every case (thread CPU) when told, the
driver alternating them. Cases: operations.lines_transfer of one tensor and N lines (N = 1
as nested floats, a request's body; 10, 100, 10,000, 100,000 as arrays) and
transfer.transfer_lines of N tensors with one line each.

    .venv/bin/python bench/transfer_ab.py /work/main [--turns 11]

Writes bench/results/transfer_ab.json (AB_OUT names another file; AB_SIZES other sizes):
median us per call and the median of the per-turn ratios this tree / the other.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent.parent
SIZES = tuple(int(x) for x in os.environ.get("AB_SIZES", "1 10 100 10000 100000").split())


def worker() -> None:
    import numpy as np

    from app.geometry import lines_transfer, three_views
    from app.geometry.transfer import transfer_lines
    from app.runtime import allocator

    allocator.tune()
    rng = np.random.default_rng(7)
    T = three_views(rng.normal(size=(3, 3, 4))).views.tensor
    cases = {}
    for n in SIZES:
        lj, lk = rng.normal(size=(2, n, 3))
        if n == 1:
            body = (T.tolist(), lj.tolist(), lk.tolist())
            cases["lines_one_tensor_1_floats"] = lambda b=body: lines_transfer(*b)
        cases[f"lines_one_tensor_{n}"] = lambda a=lj, b=lk: lines_transfer(T, a, b)
        Tn = three_views(rng.normal(size=(n, 3, 3, 4))).views.tensor
        uj = lj / np.linalg.norm(lj, axis=-1, keepdims=True)
        uk = lk / np.linalg.norm(lk, axis=-1, keepdims=True)
        cases[f"transfer_lines_{n}_tensors"] = lambda t=Tn, a=uj, b=uk: transfer_lines(t, a, b)
    for line in sys.stdin:
        if line.strip() != "go":
            break
        out = {}
        for k, f in cases.items():
            n = int(k.split("_")[3] if k.startswith("lines") else k.split("_")[2])
            reps = max(1, 20_000 // n)
            f()
            t0 = time.thread_time_ns()
            for _ in range(reps):
                f()
            out[k] = (time.thread_time_ns() - t0) / reps / 1e3
        print(json.dumps(out), flush=True)


def main() -> None:
    other = Path(sys.argv[1])
    turns = int(sys.argv[sys.argv.index("--turns") + 1]) if "--turns" in sys.argv else 11
    procs = {name: subprocess.Popen([sys.executable, __file__, "--worker"], cwd=tree,
                                    stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
                                    env={"PYTHONPATH": str(tree), "PATH": "/usr/bin:/bin",
                                         "AB_SIZES": " ".join(map(str, SIZES))})
             for name, tree in (("this", HERE), ("other", other))}
    times: dict[str, list[dict[str, float]]] = {"this": [], "other": []}
    for turn in range(turns):
        for name in (("this", "other") if turn % 2 == 0 else ("other", "this")):
            p = procs[name]
            assert p.stdin is not None and p.stdout is not None
            p.stdin.write("go\n")
            p.stdin.flush()
            times[name].append(json.loads(p.stdout.readline()))
    for p in procs.values():
        assert p.stdin is not None
        p.stdin.close()
        p.wait()
    res = {}
    for k in times["this"][0]:
        a = [t[k] for t in times["this"]]
        b = [t[k] for t in times["other"]]
        r = sorted(x / y for x, y in zip(a, b, strict=True))
        res[k] = {"this_us": statistics.median(a), "other_us": statistics.median(b),
                  "ratio": statistics.median(r), "ratio_iqr": [r[len(r) // 4], r[3 * len(r) // 4]]}
        print(f"{k:32s} this {res[k]['this_us']:10.1f} us  main {res[k]['other_us']:10.1f} us"
              f"  x{res[k]['ratio']:.3f} ({r[len(r) // 4]:.3f}-{r[3 * len(r) // 4]:.3f})")
    name = os.environ.get("AB_OUT", "transfer_ab.json")
    (HERE / "bench" / "results" / name).write_text(json.dumps(
        {"other": str(other), "turns": turns, "cases": res}, indent=1))


if __name__ == "__main__":
    if "--worker" in sys.argv:
        worker()
    else:
        main()
