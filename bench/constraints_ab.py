"""The 42 residuals' tables of another tree against this one's, in one process, in turns.

Loads the other tree's ``app/geometry/_constraint_kernels.py`` (which must take the same
arguments) beside this checkout's and times ``constraints.constraint_residuals`` with either
module in alternation (the order swapping each turn), thread CPU, malloc as the service tunes
it: both sides see the same heap and the same moments of a shared machine. Prints the median
per side and the median and quartiles of the per-turn ratios head / base; writes
bench/results/constraints_ab.json.

    git worktree add --detach /tmp/base d3eba26
    .venv/bin/python bench/constraints_ab.py --base /tmp/base [--sizes 24 256 10000 100000]
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from app.geometry import _constraint_kernels as head  # noqa: E402
from app.geometry import constraints  # noqa: E402
from app.geometry.trifocal import trifocal_from_cameras, validate_tensor  # noqa: E402
from app.runtime import allocator  # noqa: E402

OUT = ROOT / "bench" / "results" / "constraints_ab.json"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--base", type=Path, required=True, help="the other tree's checkout")
    ap.add_argument("--sizes", type=int, nargs="*",
                    default=[24, 64, 128, 256, 1000, 10_000, 30_000, 100_000])
    ap.add_argument("--turns", type=int, default=21)
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args(argv)
    tuned = allocator.tune()
    spec = importlib.util.spec_from_file_location(
        "app.geometry._ck_base", args.base / "app" / "geometry" / "_constraint_kernels.py")
    assert spec is not None and spec.loader is not None
    base = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = base
    spec.loader.exec_module(base)
    rows = []
    try:
        for n in args.sizes:
            P = np.random.default_rng(n).normal(size=(n, 3, 3, 4))
            U = validate_tensor(trifocal_from_cameras(P).tensor)
            calls = max(1, 20_000 // n)
            turns = args.turns if n < 50_000 else max(5, args.turns // 2)
            times: dict[str, list[float]] = {"base": [], "head": []}
            for turn in range(turns):
                order = (("base", base), ("head", head))
                for name, module in order if turn % 2 else order[::-1]:
                    constraints._ck = module
                    constraints.constraint_residuals(U)
                    t0 = time.thread_time_ns()
                    for _ in range(calls):
                        constraints.constraint_residuals(U)
                    times[name].append((time.thread_time_ns() - t0) / calls / 1e3)
            ratios = [h / b for h, b in zip(times["head"], times["base"], strict=True)]
            q1, _, q3 = statistics.quantiles(ratios, n=4)
            row = {"n": n, "turns": turns, "calls": calls,
                   "us": {k: statistics.median(v) for k, v in times.items()},
                   "ratio_head_to_base": statistics.median(ratios), "quartiles": [q1, q3]}
            rows.append(row)
            print(f"n={n:6d} base {row['us']['base']:9.1f} us  head {row['us']['head']:9.1f} us"
                  f"  ratio {row['ratio_head_to_base']:.3f} ({q1:.3f}-{q3:.3f})", flush=True)
    finally:
        constraints._ck = head
    args.out.write_text(json.dumps({"base": str(args.base), "malloc_tuned": tuned,
                                    "rows": rows}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
