"""The distance to the trifocal manifold in process: one tensor (the check request's) and
batches of realistic tensors, this tree beside another checkout, in turns.

For each tree a subprocess times ``nearest_trifocal`` on: the one tensor of the check
request (bench/http_bench.py's body, with its null lines, as check_tensors calls it; best
and median of ``--reps`` rounds of 300 calls), check_tensors on that body, and realistic
tensors (bench/_common.py: noise 1e-6, one in ten random) at N = 100, 10,000 and 100,000
(median of ``--reps`` calls, per tensor). Times are the thread's CPU time
(``time.thread_time``, one BLAS thread): on the shared machine a wall clock counts the other
engineers' processes too. The trees run in turns, ``--turns`` times, so that the machine's
load falls on both alike; the summary gives the median over turns and the ratio
base / this tree (> 1: faster here).

    .venv/bin/python bench/distance_bench.py [--base DIR] [--turns 3] [--reps 5]

Writes bench/results/distance.json.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CHILD = r"""
import json, sys, time
sys.path.insert(0, "bench")
import numpy as np
from _common import realistic_tensors
from http_bench import single_bodies
from app.geometry.decompose import null_lines
from app.geometry.manifold import nearest_trifocal
from app.geometry.operations import check_tensors, validate_tensor
reps, sizes = int(sys.argv[1]), [int(v) for v in sys.argv[2].split(",")]
body = single_bodies()["check"]["body"]
T = validate_tensor(body["tensor"], "tensor")
nl = null_lines(T)
out = {"distance": float(nearest_trifocal(T, nl=nl).distance)}
def rounds(fn, n):
    r = []
    for _ in range(reps):
        t = time.thread_time()
        for _ in range(n):
            fn()
        r.append((time.thread_time() - t) / n * 1e6)
    return min(r), sorted(r)[len(r) // 2]
out["one_us"] = rounds(lambda: nearest_trifocal(T, nl=nl), 300)
out["check_one_us"] = rounds(lambda: check_tensors(body["tensor"]), 300)
for n in sizes:
    X = realistic_tensors(n)
    nearest_trifocal(X[:100])
    times = []
    for _ in range(reps if n < 100000 else max(1, reps // 2)):
        t = time.thread_time()
        p = nearest_trifocal(X)
        times.append(time.thread_time() - t)
    out[f"batch_{n}_us_per_tensor"] = statistics.median(times) / n * 1e6
    out[f"batch_{n}_distance_sum"] = float(np.sum(p.distance))
print(json.dumps(out))
"""


def run(tree: Path, reps: int, sizes: list[int]) -> dict[str, object]:
    proc = subprocess.run([str(ROOT / ".venv" / "bin" / "python"), "-c",
                           "import statistics\n" + CHILD, str(reps),
                           ",".join(map(str, sizes))], cwd=tree, capture_output=True,
                          text=True, check=True, env={"PYTHONPATH": str(tree),
                                                      "OPENBLAS_NUM_THREADS": "1",
                                                      "OMP_NUM_THREADS": "1"})
    out: dict[str, object] = json.loads(proc.stdout.strip().splitlines()[-1])
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--base", type=Path, default=None, help="the other checkout")
    parser.add_argument("--turns", type=int, default=3)
    parser.add_argument("--reps", type=int, default=5)
    parser.add_argument("--sizes", default="100,10000,100000")
    parser.add_argument("--out", type=Path, default=ROOT / "bench" / "results" / "distance.json")
    cfg = parser.parse_args()
    sizes = [int(v) for v in cfg.sizes.split(",")]
    trees = {"this": ROOT} | ({"base": cfg.base.resolve()} if cfg.base else {})
    turns: dict[str, list[dict[str, object]]] = {k: [] for k in trees}
    for turn in range(cfg.turns):
        order = list(trees) if turn % 2 == 0 else list(trees)[::-1]
        for name in order:
            turns[name].append(run(trees[name], cfg.reps, sizes))
            print(name, json.dumps(turns[name][-1]), flush=True)
    keys = ["one_us", "check_one_us"] + [f"batch_{n}_us_per_tensor" for n in sizes]
    summary: dict[str, dict[str, object]] = {}
    for name, runs in turns.items():
        summary[name] = {"tree": str(trees[name]), "distance": runs[0]["distance"]}
        for k in keys:
            vals = [r[k][0] if isinstance(r[k], list) else r[k] for r in runs]
            summary[name][k] = {"median": statistics.median(vals), "min": min(vals),
                                "max": max(vals)}
    if "base" in summary:
        summary["ratio_base_over_this"] = {
            k: summary["base"][k]["median"] / summary["this"][k]["median"]  # type: ignore[index]
            for k in keys}
    cfg.out.write_text(json.dumps({"turns": turns, "summary": summary}, indent=1) + "\n")
    print(json.dumps(summary, indent=1))


if __name__ == "__main__":
    main()
