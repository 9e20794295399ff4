"""The core's small-batch costs against earlier trees, in process, in turns (issue 30).

One worker process per tree (``--tree NAME=PATH``, this checkout as ``head``), each with the
same seeded inputs and OPENBLAS_NUM_THREADS=1; each turn runs every tree once on the same
workload (the order rotating per turn), timing thread CPU per call over enough calls to
last about 20 ms. Prints the median per tree and the median of the per-turn ratios to the
first tree; writes bench/results/core_ab.json.

    git worktree add --detach /tmp/base fa37710
    .venv/bin/python bench/core_ab.py --tree fa37710=/tmp/base [--turns 9] [--only lines]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "bench" / "results" / "core_ab.json"
SIZES = (1, 10, 24, 100, 1000, 100_000)
# op -> its sizes
WORK = {
    "from_cameras": SIZES,          # trifocal.trifocal_from_cameras: tensor, F's, epipoles
    "three_views": SIZES,           # operations.three_views: the route's full construction
    "tensor": SIZES,                # trifocal.tensor_from_cameras: the tensor alone
    "two_views": SIZES,             # operations.two_views: F, epipoles of camera pairs
    "lines": (1, 10, 23) + SIZES[2:],   # operations.lines_transfer: one tensor, lines as arrays
    "from_cameras_nested": (1,),    # trifocal_from_cameras of a request's one triple, lists
    "lines_nested": (1, 10),        # lines_transfer of a request's lines, nested lists
    "check": (24, 64, 128, 256, 1000, 10_000, 30_000, 100_000),  # constraint_residuals, unit
}

WORKER = r"""
import json, sys, time
import numpy as np
sys.path.insert(0, sys.argv[1])
from app.geometry import lines_transfer, three_views, two_views
from app.geometry.constraints import constraint_residuals
from app.geometry.trifocal import validate_tensor
from app.geometry.trifocal import tensor_from_cameras, trifocal_from_cameras

def make(op, n):
    rng = np.random.default_rng(n)
    P = rng.normal(size=(n, 3, 3, 4))
    if op == "from_cameras":
        return lambda: trifocal_from_cameras(P)
    if op == "three_views":
        return lambda: three_views(P)
    if op == "tensor":
        return lambda: tensor_from_cameras(P[:, 0], P[:, 1], P[:, 2])
    if op == "two_views":
        return lambda: two_views(P[:, :2])
    if op == "check":
        U = validate_tensor(trifocal_from_cameras(P).tensor)
        return lambda: constraint_residuals(U)
    if op == "from_cameras_nested":
        one = P[0].tolist()
        return lambda: trifocal_from_cameras(one)
    T = trifocal_from_cameras(P[0]).tensor
    lj, lk = rng.normal(size=(n, 3)), rng.normal(size=(n, 3))
    if op == "lines_nested":
        t, a, b = T.tolist(), lj.tolist(), lk.tolist()
        return lambda: lines_transfer(t, a, b)
    return lambda: lines_transfer(T, lj, lk)

work = {}
for line in sys.stdin:
    op, n, calls = json.loads(line)
    fn = work.get((op, n)) or work.setdefault((op, n), make(op, n))
    fn()
    t0 = time.thread_time_ns()
    for _ in range(calls):
        fn()
    print(json.dumps((time.thread_time_ns() - t0) / calls / 1e3), flush=True)
"""


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--tree", action="append", default=[], help="NAME=PATH of a baseline")
    ap.add_argument("--turns", type=int, default=9)
    ap.add_argument("--only", nargs="*", default=list(WORK))
    ap.add_argument("--sizes", type=int, nargs="*")
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args(argv)
    trees = dict(t.split("=", 1) for t in args.tree)
    trees["head"] = str(ROOT)
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1",
           "MKL_NUM_THREADS": "1"}
    procs = {name: subprocess.Popen([sys.executable, "-c", WORKER, path], stdin=subprocess.PIPE,
                                    stdout=subprocess.PIPE, text=True, env=env)
             for name, path in trees.items()}

    def run(name: str, op: str, n: int, calls: int) -> float:
        p = procs[name]
        assert p.stdin is not None and p.stdout is not None
        p.stdin.write(json.dumps((op, n, calls)) + "\n")
        p.stdin.flush()
        return float(json.loads(p.stdout.readline()))

    names = list(trees)
    rows = []
    try:
        for op in args.only:
            for n in WORK[op]:
                if args.sizes and n not in args.sizes:
                    continue
                one = min(run(name, op, n, 1) for name in names)
                calls = max(1, int(20_000 / max(one, 1.0)))
                turns = args.turns if n < 100_000 else max(3, args.turns // 2)
                times: dict[str, list[float]] = {name: [] for name in names}
                for turn in range(turns):
                    for name in names[turn % len(names):] + names[:turn % len(names)]:
                        times[name].append(run(name, op, n, calls))
                med = {name: statistics.median(t) for name, t in times.items()}
                ratio = {name: statistics.median(a / b for a, b in zip(
                    times[name], times[names[0]], strict=True)) for name in names}
                rows.append({"op": op, "n": n, "us": med, "ratio_to_" + names[0]: ratio,
                             "turns": turns, "calls": calls})
                print(f"{op:13s} n={n:6d} " + "  ".join(
                    f"{name} {med[name]:10.1f} us ({ratio[name]:.2f}x)" for name in names),
                    flush=True)
    finally:
        for p in procs.values():
            assert p.stdin is not None
            p.stdin.close()
            p.wait()
    args.out.write_text(json.dumps({"trees": trees, "rows": rows}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
