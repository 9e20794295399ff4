"""BoofCV 1.2.2 beside our estimators on the same inputs (issue 27, "ahead of the peer").

Python writes the scenes (Julià & Monasse's, sigma = 1 px) to a file, the Java harness
(bench/native/java, EstimationBench) estimates with TrifocalLinearPoint7, TrifocalAlgebraicPoint7,
RefineThreeViewProjectiveGeometric (from the algebraic cameras) and
FactoryMultiViewRobust.trifocalRansac and writes back its cameras and times; every camera
triple, BoofCV's and ours, is then evaluated by bench/estimation/measures.py. The robust pair
runs on the same scenes with 30% of the correspondences made gross outliers; their RMS, precision
and recall are taken on the genuine correspondences (at sigma = 1 px the true cameras' 1 px set
would drop about half of them). BoofCV's RANSAC draws the samples that 99.9% confidence needs at
70% inliers, with the threshold 2 sqrt(3) px on its root-sum-square error over the three views
(ours: 2 px on the RMS over the views, the same test; see THRESHOLD).

Pairs (ours vs BoofCV): linear vs TrifocalLinearPoint7, algebraic vs TrifocalAlgebraicPoint7,
gold_standard vs algebraic + RefineThreeViewProjectiveGeometric, robust (gold_standard refit)
vs trifocalRansac.
"""

from __future__ import annotations

import json
import math
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from bench.estimation import measures as m
from bench.estimation.scene import synthetic_scene

ROOT = Path(__file__).resolve().parents[2]
PAIRS = {"linear": "linear", "algebraic": "algebraic", "gold_standard": "geometric",
         "robust": "ransac"}
OUTLIERS = 0.3
CONFIDENCE = 0.999
# at sigma = 1 px a 1 px threshold on the RMS over the views keeps about 60% of the genuine
# matches: the sampling of an adaptive RANSAC then sees ~40% inliers and runs to its cap; 2 px
# keeps 99.3% of them (chi-square, 3 degrees of freedom: 3 (t / sigma)^2 = 12)
THRESHOLD = 2.0


def ransac_iterations(inlier_fraction: float, confidence: float = CONFIDENCE) -> int:
    """Samples of 7 that RANSAC needs to draw one all-inlier sample with this confidence."""
    return math.ceil(math.log(1 - confidence) / math.log(1 - inlier_fraction ** 7))


def _native() -> Any:
    sys.path.insert(0, str(ROOT / "bench"))
    import native_bench
    return native_bench


def compare(ns: tuple[int, ...], trials: int, skip: bool, ours: Any) -> dict[str, Any]:
    cases: dict[str, dict[str, Any]] = {}
    for n in ns:
        for t in range(trials):
            s = synthetic_scene(n, sigma=1.0, seed=70000 + n + t)
            cases[f"clean-{n}-{t}"] = {"n": n, "points": s.points, "true": s.points_true,
                                       "P": s.P, "kind": "clean"}
            o = synthetic_scene(n, sigma=1.0, seed=80000 + n + t, outlier_fraction=OUTLIERS)
            # at sigma = 1 the 1 px set of the true cameras drops many genuine matches
            # (each coordinate within 1 px), so here the truth is the scene's own
            cases[f"outliers-{n}-{t}"] = {"n": n, "points": o.points, "P": o.P,
                                          "kind": "outliers", "truth": ~o.outlier}
    out: dict[str, Any] = {"ns": list(ns), "trials": trials, "outlier_fraction": OUTLIERS,
                           "ransac_iterations": ransac_iterations(1 - OUTLIERS),
                           "threshold_px": THRESHOLD,
                           "ransac_threshold_px": math.sqrt(3.0) * THRESHOLD}
    boof: dict[tuple[str, str], dict[str, Any]] = {}
    nb = None
    if skip:
        out["boofcv"] = "skipped (--skip-java)"
    else:
        try:
            nb = _native()
            out["build"] = nb.build_java()
        except Exception as exc:  # noqa: BLE001 - reported, the rest still runs
            out["boofcv"] = f"failed: {exc}"
            nb = None
    out["java_seconds"] = 0.0
    rows = []
    for n in ns:
        # BoofCV's estimates of this N, then ours right after: on a shared host the load
        # changes less between the two than between BoofCV's whole run and ours
        if nb is not None:
            try:
                out["java_seconds"] += _java(nb, {k: c for k, c in cases.items()
                                                  if c["n"] == n}, out, boof)
            except Exception as exc:  # noqa: BLE001 - reported, the rest still runs
                out["boofcv"] = f"failed: {exc}"
                nb = None
        for ours_name, b_name in PAIRS.items():
            kind = "outliers" if ours_name == "robust" else "clean"
            acc: dict[str, list[float]] = {"ours_rms": [], "ours_s": [], "boof_rms": [],
                                           "boof_s": [], "ours_prec": [], "ours_rec": [],
                                           "boof_prec": [], "boof_rec": [], "ours_core_s": []}
            fails = {"ours": 0, "boofcv": 0}
            for cid, c in cases.items():
                if c["n"] != n or c["kind"] != kind:
                    continue
                x = c["points"]
                sel = c["truth"] if kind == "outliers" else np.ones(len(x), bool)
                if ours_name == "robust":
                    r = ours("gold_standard", points=x, robust={"threshold": THRESHOLD, "seed": 0})
                else:
                    r = ours(ours_name, points=x)
                if "error" in r:
                    fails["ours"] += 1
                else:
                    acc["ours_rms"].append(m.point_measure(r["P"], x[sel]).rms)
                    acc["ours_s"].append(_ours_time(ours, ours_name, x, r["seconds"]))
                    if ours_name == "linear":
                        acc["ours_core_s"].append(_linear_core_time(x))
                    if "inliers" in r:
                        p, q = m.precision_recall(r["inliers"], sel)
                        acc["ours_prec"].append(p)
                        acc["ours_rec"].append(q)
                b = boof.get((cid, b_name))
                if b is None or b.get("failed"):
                    fails["boofcv"] += 1
                    continue
                P = np.stack([np.hstack([np.eye(3), np.zeros((3, 1))]),
                              np.array(b["P2"]).reshape(3, 4), np.array(b["P3"]).reshape(3, 4)])
                acc["boof_rms"].append(m.point_measure(P, x[sel]).rms)
                acc["boof_s"].append(b["seconds"])
                if "inliers" in b:
                    found = np.zeros(len(x), bool)
                    found[b["inliers"]] = True
                    p, q = m.precision_recall(found, sel)
                    acc["boof_prec"].append(p)
                    acc["boof_rec"].append(q)
            row: dict[str, Any] = {"n": n, "ours": ours_name, "boofcv": b_name, "failures": fails}
            for k, v in acc.items():
                row[k] = (statistics.median(v) if k.endswith("_s") else float(np.mean(v))) \
                    if v else None
            if row["ours_rms"] is not None and row["boof_rms"] is not None:
                row["rms_ratio"] = row["ours_rms"] / row["boof_rms"]
                row["time_ratio"] = row["ours_s"] / row["boof_s"]
                if row["ours_core_s"] is not None:
                    row["core_time_ratio"] = row["ours_core_s"] / row["boof_s"]
            rows.append(row)
            print(f"  BoofCV N={n} {ours_name} vs {b_name}: {row}", flush=True)
    out["rows"] = rows
    return out


def _java(nb: Any, cases: dict[str, dict[str, Any]], out: dict[str, Any],
          boof: dict[tuple[str, str], dict[str, Any]]) -> float:
    """Run the Java harness on these cases; its results go into ``boof``; seconds taken."""
    with tempfile.TemporaryDirectory() as tmp:
        inp, res = Path(tmp) / "in.txt", Path(tmp) / "out.jsonl"
        with inp.open("w") as f:
            for cid, c in cases.items():
                f.write(f"case {cid} {len(c['points'])} {out['ransac_iterations']} "
                        f"{math.sqrt(3.0) * THRESHOLD!r}\n")
                for row in c["points"].reshape(-1, 6):
                    f.write(" ".join(repr(float(v)) for v in row) + "\n")
        t0 = time.perf_counter()
        nb.run(nb.java_cmd("estimate", str(inp), str(res), "--rounds", "5"),
               "BoofCV estimation benchmark")
        for line in res.read_text().splitlines():
            r = json.loads(line)
            boof[(r["case"], r["method"])] = r
    return time.perf_counter() - t0


def _ours_time(ours: Any, name: str, x: np.ndarray, first: float) -> float:
    """Median of 5 more runs (the first run, already done, warms caches as BoofCV's warm-up)."""
    ts = []
    for _ in range(5):
        if name == "robust":
            r = ours("gold_standard", points=x, robust={"threshold": THRESHOLD, "seed": 0})
        else:
            r = ours(name, points=x)
        ts.append(r.get("seconds", first))
    return statistics.median(ts)


def _linear_core_time(x: np.ndarray) -> float:
    """Median of 5 runs (after one) of the part of our linear estimate that BoofCV's time
    covers: TrifocalLinearPoint7.process (the normalised linear solution, its epipoles and the
    tensor with them) and MultiViewOps.trifocalToCameraMatrices, i.e. our validation,
    normalisation, linear solution and cameras (``estimate_trifocal``'s own ``_fit``), without
    what every answer of ours also carries (docs/conventions.md §4: the residuals by optimal
    triangulation, the distance to the manifold, the F's and epipoles of
    trifocal_from_cameras)."""
    from app.geometry import estimation as est
    from app.geometry.estimation import linear
    from app.geometry.operations import Diagnostics

    def once() -> float:
        t0 = time.perf_counter()
        c = linear.correspondences(x)
        est._fit(c, linear.normalise(c), "linear", Diagnostics(), None)
        return time.perf_counter() - t0

    once()
    return statistics.median(once() for _ in range(5))
