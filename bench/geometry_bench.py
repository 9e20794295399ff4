"""Throughput of the geometry core, batched, beside a per-item Python loop over the same inputs.

For N = 1, 100 and 10,000 (``--n`` to change): tensor construction from cameras, the
algebraic check (42 residuals, Theorems 4 and 5), the full check with the distance to the
manifold, and line transfer. Prints a table and writes bench/results/geometry.json.

    .venv/bin/python bench/geometry_bench.py [--n 1 100 10000] [--repeat 5]
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from app.geometry import check_tensors, lines_transfer, three_views  # noqa: E402
from app.geometry.camera import project_line  # noqa: E402
from app.geometry.lines import join  # noqa: E402
from app.runtime import allocator  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results" / "geometry.json"
# malloc as the service's workers set it (app/runtime/allocator.py)
MALLOC_TUNED = allocator.tune()


def median_seconds(fn: Callable[[], object], repeat: int, budget: float = 20.0) -> float:
    times: list[float] = []
    start = time.perf_counter()
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
        if time.perf_counter() - start > budget:
            break
    return statistics.median(times)


def workloads(n: int, rng: np.random.Generator) -> dict[str, tuple[Callable[[], object],
                                                              Callable[[], object]]]:
    P = rng.normal(size=(n, 3, 3, 4))
    T = three_views(P).views.tensor
    L = join(rng.normal(size=(n, 4)), rng.normal(size=(n, 4)))
    single = P[0]
    lj, lk = project_line(single[1], L), project_line(single[2], L)
    T0 = three_views(single).views.tensor

    return {
        "construct": (lambda: three_views(P),
                      lambda: [three_views(p) for p in P]),
        "check_algebraic": (lambda: check_tensors(T, with_distance=False),
                            lambda: [check_tensors(t, with_distance=False) for t in T]),
        "check_with_distance": (lambda: check_tensors(T),
                                lambda: [check_tensors(t) for t in T]),
        # N lines through one tensor, the shape of a transfer request
        "transfer_lines": (lambda: lines_transfer(T0, lj, lk),
                           lambda: [lines_transfer(T0, a[None], b[None])
                                    for a, b in zip(lj, lk, strict=True)]),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, nargs="+", default=[1, 100, 10_000])
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    rng = np.random.default_rng(7)
    rows = []
    print(f"{'operation':22s} {'N':>7s} {'batched items/s':>16s} {'loop items/s':>14s} "
          f"{'speed-up':>9s}")
    for n in args.n:
        for name, (batched, loop) in workloads(n, rng).items():
            batched()  # warm caches and imports
            tb = median_seconds(batched, args.repeat)
            tl = median_seconds(loop, max(1, min(args.repeat, 3)), budget=60.0)
            row = {"operation": name, "n": n, "batched_seconds": tb, "loop_seconds": tl,
                   "batched_items_per_s": n / tb, "loop_items_per_s": n / tl,
                   "speedup": tl / tb}
            rows.append(row)
            print(f"{name:22s} {n:7d} {n / tb:16.0f} {n / tl:14.0f} {tl / tb:8.1f}x")
    meta = {"machine": platform.machine(), "processor": platform.processor(),
            "python": platform.python_version(), "numpy": np.__version__,
            "cpus": __import__("os").cpu_count(), "malloc_tuned": MALLOC_TUNED,
            "date": time.strftime("%Y-%m-%d %H:%M:%S %Z"),
            "command": "python bench/geometry_bench.py " + " ".join(sys.argv[1:])}
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps({"meta": meta, "rows": rows}, indent=2) + "\n")
    print(f"wrote {RESULTS}")


if __name__ == "__main__":
    main()
