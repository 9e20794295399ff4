"""The check's core functions of two trees in turns: one tensor, and batches.

Beside a baseline checkout (``--before``, e.g. main) in the same run, in turns (one process
per tree and turn, the order alternating): thread CPU per tensor of ``null_lines``,
``epipoles_from_tensor``, ``check_algebraic`` and ``check_tensors`` (with its distance) on
realistic tensors (bench/_common.py: noise 1e-6, one in ten random), the best of several
repetitions in each turn; the summary gives each function's median over the turns and the
ratio after / before. For the null lines of issue 30 (one lanes formula for one tensor and
for a block) and the check of issue 26.

    .venv/bin/python bench/check_ab.py --before /work/main [--turns 3] [--sizes 1,1000,100000]

Writes bench/results/check-ab.json.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))
from _common import RESULTS, machine, median, now, write_json  # noqa: E402

# what one turn runs, in the tree given (its own app and bench/_common.py)
_TURN = r"""
import json, sys, time
tree, sizes = sys.argv[1], [int(x) for x in sys.argv[2].split(",")]
sys.path[:0] = [tree, tree + "/bench"]
from _common import realistic_tensors
from app.geometry.constraints import check_algebraic
from app.geometry.decompose import epipoles_from_tensor, null_lines
from app.geometry.operations import check_tensors
out = {}
for n in sizes:
    T = realistic_tensors(max(n, 1))
    T = T[0] if n == 1 else T
    reps = max(5, int(300_000 // max(n, 1))) if n > 1 else 3000
    def best(f):
        f()
        times = []
        for _ in range(min(reps, 50) if n > 1 else 20):
            k = 1 if n > 1 else reps // 20
            t = time.thread_time()
            for _ in range(k):
                f()
            times.append((time.thread_time() - t) / k)
        return min(times) / max(n, 1) * 1e6
    out[f"null_lines/{n}"] = best(lambda: null_lines(T).left)
    out[f"epipoles_from_tensor/{n}"] = best(lambda: epipoles_from_tensor(T))
    out[f"check_algebraic/{n}"] = best(lambda: check_algebraic(T))
    if n <= 1000:
        out[f"check_tensors/{n}"] = best(lambda: check_tensors(T))
print(json.dumps(out))
"""


def turn(tree: Path, sizes: str) -> dict[str, float]:
    python = str(ROOT / ".venv" / "bin" / "python")
    out = subprocess.run([python, "-c", _TURN, str(tree), sizes], cwd=tree, check=True,
                         capture_output=True, text=True, timeout=600).stdout
    result: dict[str, float] = json.loads(out.strip().splitlines()[-1])
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--before", type=Path, required=True)
    parser.add_argument("--turns", type=int, default=3)
    parser.add_argument("--sizes", default="1,1000,100000")
    parser.add_argument("--out", type=Path, default=RESULTS / "check-ab.json")
    cfg = parser.parse_args()
    trees = {"after": ROOT, "before": cfg.before.resolve()}
    cells: list[dict[str, Any]] = []
    for t in range(cfg.turns):
        order = list(trees) if t % 2 == 0 else list(trees)[::-1]
        for which in order:
            cells.append({"turn": t, "tree": which, **turn(trees[which], cfg.sizes)})
            print(f"turn {t} {which}: " + ", ".join(
                f"{k} {v:.2f}" for k, v in cells[-1].items() if "/" in k), flush=True)
    keys = [k for k in cells[0] if "/" in k]
    summary = {}
    for k in keys:
        after = median([c[k] for c in cells if c["tree"] == "after"])
        before = median([c[k] for c in cells if c["tree"] == "before"])
        summary[k] = {"after_us": after, "before_us": before, "after_over_before": after / before}
        print(f"{k:28s} after {after:8.2f} us  before {before:8.2f} us  ratio "
              f"{after / before:.2f}")
    write_json(cfg.out, {"when": now(), "machine": machine(), "before": str(cfg.before),
                         "turns": cfg.turns, "unit": "thread CPU us per tensor (best of reps)",
                         "summary": summary, "cells": cells})


if __name__ == "__main__":
    main()
