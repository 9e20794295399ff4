"""A/B of the core's size switches, in process, in alternating turns, thread CPU time.

Each switch (ROW_WISE) is timed with its value as on main and with the values that make one side
run at every size, at the sizes around the switch and at 100,000 items. Prints a table of medians
(us) and ratios against the main value; writes bench/results/thresholds_ab.json.

    .venv/bin/python bench/thresholds_ab.py [--turns 15] [--only ROW_WISE ...]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from app.geometry import _constraint_kernels  # noqa: E402
from app.geometry.constraints import constraint_residuals  # noqa: E402
from app.geometry.trifocal import tensor_from_cameras, validate_tensor  # noqa: E402
from app.runtime import allocator  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results"
BIG = 10**9


def tensors(n: int, rng: np.random.Generator) -> np.ndarray:
    P = rng.standard_normal((n, 3, 3, 4))
    return np.asarray(tensor_from_cameras(P[:, 0], P[:, 1], P[:, 2]))


def timed(fn, reps: int) -> float:
    t0 = time.thread_time_ns()
    for _ in range(reps):
        fn()
    return (time.thread_time_ns() - t0) / reps / 1e3


def ab(module, name, values, sizes, make, turns, reps_for=20000):
    out = {}
    for n in sizes:
        work = make(n)
        reps = max(1, int(reps_for // max(n, 1)))
        times = {v: [] for v in values}
        for _ in range(turns):
            for v in values:
                setattr(module, name, v)
                work()
                times[v].append(timed(work, reps))
        setattr(module, name, values[0])
        med = {v: statistics.median(t) for v, t in times.items()}
        ratio = {v: statistics.median(a / b for a, b in
                                      zip(times[v], times[values[0]], strict=True))
                 for v in values}
        out[n] = {str(v): {"us": med[v], "ratio": ratio[v]} for v in values}
        print(name, n, "  ".join(f"{v}: {med[v]:.1f}us x{ratio[v]:.3f}" for v in values),
              flush=True)
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--turns", type=int, default=15)
    ap.add_argument("--only", nargs="*")
    a = ap.parse_args()
    print("malloc as the service sets it:", allocator.tune(), flush=True)
    rng = np.random.default_rng(5)
    res = {}

    def want(k):
        return not a.only or k in a.only

    if want("ROW_WISE"):
        def make_check(n):
            T = validate_tensor(tensors(n, rng))
            return lambda: constraint_residuals(T)
        res["ROW_WISE"] = ab(_constraint_kernels, "ROW_WISE", [512, 0, BIG, 24],
                             [24, 100, 256, 511, 512, 1024, 4096, 100000], make_check, a.turns)
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "thresholds_ab.json").write_text(json.dumps(res, indent=1, default=str))


if __name__ == "__main__":
    main()
