"""The numpy core per item, on the operations the compiled baselines of bench/native time.

bench/native_bench.py times the C floor and BoofCV but not the numpy core; this times the
core on the same operations and sizes (N = 1, 100, 10,000, 100,000), so that
bench/make_report.py can set them side by side (issue 5, items 4 and 5):

  construct          trifocal.tensor_from_cameras: the tensor alone (what C and BoofCV's
                     createTrifocal compute)
  construct_full     operations.three_views: tensor + validation + epipoles + F's (the route)
  check              constraint_residuals(validate_tensor(T)): the 42 residuals on T/|T|
                     (what the C floor computes)
  check_full         check_tensors(..., with_distance=False): + Theorems 4, 5 and verdicts
  transfer_points    operations.points_transfer: one tensor, N point pairs (the service's transfer)
  extract_epipoles_fundamentals   e21, e31 and F12, F13 of N tensors (decompose module)

    .venv/bin/python bench/core_bench.py [--n 1 100 10000 100000] [--quick]

Writes bench/results/core.json (seconds per pass: median of repetitions; per_item_ns).

construct and check are also timed in turns with the C floor (bench/build/trifocal_floor,
built by bench/native_bench.py; skipped when it is missing): after each numpy repetition one
C repetition of the same operation and N, so that both sides see the same moment of a shared
machine. Their rows carry ``paired``: the C medians and the median of the per-repetition
ratios numpy / C, which bench/make_report.py uses for 5.4. Each paired numpy repetition
follows one untimed pass, as the C floor times its passes after a warming one: otherwise
numpy's inputs come to each repetition out of the caches that the C run just filled with its
own (at N = 100,000, construct: 410-425 ns per item against 270-320 warm, in turns).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import RESULTS, machine, median, now, random_cameras, write_json  # noqa: E402

from app.geometry import check_tensors, points_transfer, three_views  # noqa: E402
from app.geometry.camera import project_points  # noqa: E402
from app.geometry.constraints import constraint_residuals  # noqa: E402
from app.geometry.decompose import epipoles_from_tensor, fundamentals_from_tensor  # noqa: E402
from app.geometry.trifocal import tensor_from_cameras, validate_tensor  # noqa: E402

OUT = RESULTS / "core.json"
C_FLOOR = Path(__file__).resolve().parent / "build" / "trifocal_floor"
# numpy op -> the C floor's op that does the same work
PAIRED = {"construct": "construct", "check": "check"}


def c_once(op: str, n: int) -> float | None:
    """One repetition of the C floor's op over n items, ns per item (None: no binary)."""
    if not C_FLOOR.exists():
        return None
    out = subprocess.run([str(C_FLOOR), "bench", "--reps", "1", str(n)], capture_output=True,
                         text=True, timeout=120, check=True).stdout
    for line in out.splitlines():
        row = json.loads(line)
        if row.get("op") == op:
            return float(row["per_item_ns"])
    raise RuntimeError(f"the C floor printed no {op} row for n={n}")


def workloads(n: int, rng: np.random.Generator) -> dict[str, Callable[[], object]]:
    P = random_cameras(n, rng)
    T = three_views(P).views.tensor
    one = P[0]
    T1 = three_views(one).views.tensor
    X = np.concatenate([rng.normal(size=(n, 3)), np.ones((n, 1))], axis=1)
    mi, mj = project_points(one[0], X), project_points(one[1], X)

    def extract() -> object:
        U = validate_tensor(T)
        e21, e31 = epipoles_from_tensor(U)
        return fundamentals_from_tensor(U, e21, e31)

    return {
        "construct": lambda: tensor_from_cameras(P[:, 0], P[:, 1], P[:, 2]),
        "construct_full": lambda: three_views(P),
        "check": lambda: constraint_residuals(validate_tensor(T)),
        "check_full": lambda: check_tensors(T, with_distance=False),
        "transfer_points": lambda: points_transfer(T1, mi, mj),
        "extract_epipoles_fundamentals": extract,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, nargs="+", default=[1, 100, 10_000, 100_000])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--quick", action="store_true", help="N = 1, 100, 10000; 3 repetitions")
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args(argv)
    if args.quick:
        args.n, args.repeat = [n for n in args.n if n <= 10_000], min(args.repeat, 3)
    rng = np.random.default_rng(3)
    rows: list[dict[str, Any]] = []
    t_start = time.perf_counter()
    date, mach = now(), machine()
    for n in args.n:
        for op, fn in workloads(n, rng).items():
            fn()
            # small N: many passes per repetition so that one repetition lasts ~ 20 ms
            t0 = time.perf_counter()
            fn()
            one = max(time.perf_counter() - t0, 1e-7)
            passes = max(1, min(10_000, int(0.02 / one)))
            times, c_ns = [], []
            budget = time.perf_counter() + 15.0
            for rep in range(args.repeat):
                if rep and op in PAIRED:
                    fn()            # warm again after the C run, as the C floor warms its own
                t0 = time.perf_counter()
                for _ in range(passes):
                    fn()
                times.append((time.perf_counter() - t0) / passes)
                if op in PAIRED and (c := c_once(PAIRED[op], n)) is not None:
                    c_ns.append(c)
                if time.perf_counter() > budget:
                    break
            sec = median(times)
            row: dict[str, Any] = {"impl": "numpy", "op": op, "n": n, "seconds": sec,
                                   "best_seconds": min(times), "per_item_ns": sec / n * 1e9,
                                   "reps": len(times), "passes_per_rep": passes}
            if c_ns:
                ratios = [t / n * 1e9 / c for t, c in zip(times, c_ns, strict=True)]
                row["paired"] = {"impl": "c", "op": PAIRED[op], "per_item_ns": median(c_ns),
                                 "ratio": median(ratios), "ratios": ratios}
            rows.append(row)
            paired = (f"   C in turns {row['paired']['per_item_ns']:8.1f} ns/item, ratio "
                      f"{row['paired']['ratio']:.2f}" if c_ns else "")
            print(f"numpy {op:30s} n={n:6d}: {sec / n * 1e9:12.1f} ns/item{paired}", flush=True)
    data = {"date": date, "command": " ".join([".venv/bin/python", "bench/core_bench.py",
                                               *(argv if argv is not None else sys.argv[1:])]),
            "machine": mach, "results": rows, "seconds_total": time.perf_counter() - t_start}
    write_json(args.out, data)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
