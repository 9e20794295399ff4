"""Benchmarks of issue 27 (estimation): accuracy against a scipy maximum-likelihood reference
fit, real data (Strecha, Model-House), robustness, speed, and BoofCV 1.2.2 in the same run.

    OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/estimation/run.py [--quick] [--skip-java]
        [--parts agreement synthetic sweep strecha house robust speed boofcv]
        [--baseline OTHER_TREE [--baseline-rounds 12]]

Prints the tables, writes bench/results/estimation.json, and the section of BENCHMARKS.md
(bench/estimation/report.py renders it from the JSON; bench/make_report.py includes it).
Every figure is evaluated by bench/estimation/measures.py (scipy, independent of app/): the
estimators' own reported rms is recorded beside it, as a check of app/'s measures.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from app.runtime import allocator  # noqa: E402
from bench.estimation import measures as m  # noqa: E402
from bench.estimation.reference import reference_fit  # noqa: E402
from bench.estimation.scene import synthetic_scene  # noqa: E402

# In-process timings see malloc as the service's workers set it (app/runtime/allocator.py),
# as bench/_common.py's benchmarks do. With glibc's defaults the system of 8,000 rows, the
# triangulation's lanes and the gold fit's blocks at N = 2,000 mapped and faulted in their
# temporaries afresh on every call: 0.65-0.69x the time with the service's thresholds at
# N = 2,000 (linear and gold_standard, 6bf377b, alternating processes), the same at N = 100.
MALLOC_TUNED = allocator.tune()

RESULTS = ROOT / "bench" / "results" / "estimation.json"
SHARED = next((p for p in (ROOT.parent / "shared" / "data", Path("/work/shared/data"))
               if (p / "load.py").is_file()), ROOT.parent / "shared" / "data")
METHODS = ("linear", "algebraic", "gold_standard")
NS = (7, 12, 25, 50, 100)
SIGMAS = tuple(0.25 * k for k in range(13))
PUBLISHED = {"fountain-P11": {"bundle_adjustment": 0.281, "linear_tft": 2.40,
                              "best_nonlinear_tft": 2.05, "triplets": 70},
             "Herz-Jesu-P8": {"bundle_adjustment": 0.372, "linear_tft": 4.81,
                              "best_nonlinear_tft": 3.48, "triplets": 50}}
ROBUST_SIGMA = 1.0 / 3.0
SPEED_ROUNDS = 7


def _load_module() -> Any:
    sys.path.insert(0, str(SHARED))
    import load  # type: ignore[import-not-found]
    return load


def estimator() -> tuple[Any, Any, str | None]:
    try:
        from app.geometry import estimation as est
        robust_options = getattr(est, "RobustOptions", None)
        if robust_options is None:
            from app.geometry.estimation.robust import RobustOptions as robust_options
        return est.estimate_trifocal, robust_options, None
    except Exception as exc:  # noqa: BLE001 - reported in the results
        return None, None, f"app.geometry.estimation.estimate_trifocal not importable: {exc}"


ESTIMATE, ROBUST, MISSING = estimator()


def ours(method: str, points: np.ndarray | None = None, segments: np.ndarray | None = None,
         robust: dict[str, Any] | None = None) -> dict[str, Any]:
    """One estimate, timed; cameras and the estimator's own rms, or the error."""
    if ESTIMATE is None:
        return {"error": MISSING}
    opts = ROBUST(**robust) if robust is not None else None
    t0 = time.perf_counter()
    try:
        r = ESTIMATE(points=points, segments=segments, method=method, robust=opts)
    except Exception as exc:  # noqa: BLE001 - a failure is a result here
        return {"error": f"{type(exc).__name__}: {exc}", "seconds": time.perf_counter() - t0}
    out = {"seconds": time.perf_counter() - t0, "P": np.asarray(r.cameras),
           "rms_own": None if r.rms is None else float(r.rms),
           "distance": float(r.distance), "iterations": int(r.iterations),
           "converged": bool(r.converged)}
    if robust is not None and points is not None:
        out["inliers"] = np.asarray(r.point_inliers, dtype=bool)
    return out


def mean(xs: list[float]) -> float | None:
    xs = [x for x in xs if x is not None and np.isfinite(x)]
    return float(np.mean(xs)) if xs else None


def qmean(xs: list[float]) -> float | None:
    xs = [x for x in xs if x is not None and np.isfinite(x)]
    return float(np.sqrt(np.mean(np.square(xs)))) if xs else None


# ---------------------------------------------------------------------------- synthetic

def synthetic(ns: tuple[int, ...], trials: int, sigma: float = 1.0, base: int = 0) -> list[
        dict[str, Any]]:
    rows = []
    for n in ns:
        acc: dict[str, dict[str, list[Any]]] = {k: {"rms": [], "rms_true": [], "own": [],
                                                     "fail": []}
                                                for k in ("reference", *METHODS)}
        for t in range(trials):
            seed = base + 1000 * n + t
            s = synthetic_scene(n, sigma=sigma, seed=seed)
            ref = reference_fit(s.P, s.points)
            pm = m.point_measure(ref.P, s.points, s.points_true)
            acc["reference"]["rms"].append(pm.rms)
            acc["reference"]["rms_true"].append(pm.rms_true)
            for meth in METHODS:
                r = ours(meth, points=s.points)
                if "error" in r:
                    acc[meth]["fail"].append(r["error"])
                    continue
                pm = m.point_measure(r["P"], s.points, s.points_true)
                acc[meth]["rms"].append(pm.rms)
                acc[meth]["rms_true"].append(pm.rms_true)
                acc[meth]["own"].append(r["rms_own"])
        row: dict[str, Any] = {"n": n, "sigma": sigma, "trials": trials,
                               "expected_rms": sigma * np.sqrt(max(0.0, 1 - 6 / n)),
                               "expected_rms_true": sigma * np.sqrt(1 + 6 / n)}
        for k, a in acc.items():
            row[k] = {"mean_rms": mean(a["rms"]), "mean_rms_true": mean(a["rms_true"]),
                      "quadratic_mean_rms_true": qmean(a["rms_true"]),
                      "failures": len(a["fail"]), "first_failure": a["fail"][0] if a["fail"]
                      else None, "max_own_vs_bench_rel": _own_gap(a["own"], a["rms"])}
        rows.append(row)
        print(f"  N={n:4d} sigma={sigma:.2f}: " + ", ".join(
            f"{k} {row[k]['mean_rms']}" for k in acc), flush=True)
    return rows


def _own_gap(own: list[Any], bench: list[float]) -> float | None:
    pairs = [(o, b) for o, b in zip(own, bench, strict=False) if o is not None and b > 1e-9]
    return max((abs(o - b) / b for o, b in pairs), default=None)


# ---------------------------------------------------------------------------- Strecha

def strecha(limit: int | None) -> dict[str, Any]:
    load = _load_module()
    out: dict[str, Any] = {}
    for name, pub in PUBLISHED.items():
        z = np.load(SHARED / name / "cameras" / "Corresp_triplets.npz")
        trip = [tuple(int(v) - 1 for v in row[:3]) for row in z["indexes_sorted"][:pub["triplets"]]]
        if limit:
            trip = trip[:limit]
        rows = []
        for it, views in enumerate(trip, start=1):
            info = load.load_triplet_info(name, views)
            P, pts = info["P"], info["points"]
            inl = m.reference_inliers(P, pts, 1.0)
            x = pts[inl]
            rng = np.random.default_rng(it)
            sample = x[rng.choice(len(x), size=min(100, len(x)), replace=False)]
            row: dict[str, Any] = {"views": list(views), "matches": len(pts), "inliers": len(x),
                                   "sample": len(sample)}
            if len(sample) < 7:
                row["skipped"] = "fewer than 7 inliers"
                rows.append(row)
                continue
            ref = reference_fit(P, sample)
            row["reference"] = m.point_measure(ref.P, x).rms
            row["true_cameras"] = m.point_measure(P, x).rms
            for meth in METHODS:
                r = ours(meth, points=sample)
                row[meth] = r.get("error") if "error" in r else m.point_measure(r["P"], x).rms
            if isinstance(row["gold_standard"], float):
                row["ratio"] = row["gold_standard"] / row["reference"]
            rows.append(row)
            print(f"  {name} {views}: {len(x)} inliers, ref {row['reference']:.4f}, gs "
                  f"{row['gold_standard']}", flush=True)
        ok = [r for r in rows if isinstance(r.get("gold_standard"), float)]
        out[name] = {"published": pub, "triplets": rows,
                     "mean": {k: mean([r[k] for r in rows if isinstance(r.get(k), float)])
                              for k in ("reference", "true_cameras", *METHODS)},
                     "max_ratio": max((r["ratio"] for r in ok), default=None),
                     "evaluated": len(ok), "requested": len(trip)}
    return out


# ---------------------------------------------------------------------------- Model-House

def house() -> dict[str, Any]:
    load = _load_module()
    P, pts, seg = load.load_triplet("Model-House", (0, 1, 2))
    out: dict[str, Any] = {"n_points": len(pts), "n_segments": len(seg),
                           "dataset_cameras": {"point_rms": m.point_measure(P, pts).rms,
                                               "segment_rms": m.segment_measure(P, seg).rms}}
    for label, kw in (("points", {"points": pts}), ("segments", {"segments": seg}),
                      ("both", {"points": pts, "segments": seg})):
        ref = reference_fit(P, kw.get("points"), kw.get("segments"))
        r = ours("gold_standard", **kw)
        entry: dict[str, Any] = {"reference": _house_measure(ref.P, pts, seg)}
        entry["gold_standard"] = r["error"] if "error" in r else _house_measure(r["P"], pts, seg)
        if "seconds" in r:
            entry["seconds"] = r["seconds"]
        out[label] = entry
        print(f"  Model-House from {label}: {entry}", flush=True)
    return out


def _house_measure(P: np.ndarray, pts: np.ndarray, seg: np.ndarray) -> dict[str, float]:
    return {"point_rms": m.point_measure(P, pts).rms, "segment_rms": m.segment_measure(P, seg).rms}


# ---------------------------------------------------------------------------- robust

def robust_synthetic(n: int, fractions: tuple[float, ...], trials: int) -> list[dict[str, Any]]:
    rows = []
    for f in fractions:
        per = []
        for t in range(trials):
            s = synthetic_scene(n, sigma=ROBUST_SIGMA, seed=50000 + int(100 * f) * 1000 + t,
                                outlier_fraction=f)
            per.append(_robust_case(s.P, s.points, seed=t))
        rows.append(_robust_summary({"n": n, "outlier_fraction": f, "sigma": ROBUST_SIGMA,
                                     "trials": trials}, per))
        print(f"  robust synthetic {f:.0%}: {rows[-1]}", flush=True)
    return rows


def _robust_case(P: np.ndarray, x: np.ndarray, seed: int) -> dict[str, Any]:
    """Truth: §4's point residual through the reference cameras within 1 px (the test
    the estimator applies with its own cameras); Julià's per-coordinate set beside it."""
    truth = m.point_measure(P, x).residuals <= 1.0
    julia = m.reference_inliers(P, x, 1.0)
    ref = reference_fit(P, x[truth])
    out: dict[str, Any] = {"reference": m.point_measure(ref.P, x[truth]).rms,
                           "n": len(x), "true_inliers": int(truth.sum()),
                           "julia_inliers": int(julia.sum())}
    # the ceiling of any estimator that classifies by its own cameras: the maximum-likelihood
    # fit of exactly the true set, each point then an inlier when within 1 px of it (its
    # cameras are not the reference's, so the boundary points fall differently)
    ceiling = ours("gold_standard", points=x[truth])
    if "error" not in ceiling:
        own = m.point_measure(ceiling["P"], x).residuals <= 1.0
        out["ceiling_precision"], out["ceiling_recall"] = m.precision_recall(own, truth)
    r = ours("gold_standard", points=x, robust={"threshold": 1.0, "seed": seed})
    if "error" in r:
        out["error"] = r["error"]
        return out
    out["precision"], out["recall"] = m.precision_recall(r["inliers"], truth)
    out["julia_precision"], out["julia_recall"] = m.precision_recall(r["inliers"], julia)
    out["rms"] = m.point_measure(r["P"], x[truth]).rms
    out["ratio"] = out["rms"] / out["reference"]
    out["seconds"] = r["seconds"]
    return out


def _robust_summary(head: dict[str, Any], per: list[dict[str, Any]]) -> dict[str, Any]:
    ok = [p for p in per if "error" not in p]
    head.update({"evaluated": len(ok), "failures": len(per) - len(ok),
                 "first_failure": next((p["error"] for p in per if "error" in p), None)})
    if ok:
        head.update({"min_precision": min(p["precision"] for p in ok),
                     "min_recall": min(p["recall"] for p in ok),
                     "mean_precision": mean([p["precision"] for p in ok]),
                     "mean_recall": mean([p["recall"] for p in ok]),
                     "julia_mean_precision": mean([p["julia_precision"] for p in ok]),
                     "julia_mean_recall": mean([p["julia_recall"] for p in ok]),
                     "max_ratio": max(p["ratio"] for p in ok),
                     "min_ceiling_precision": min(p.get("ceiling_precision", 1.0) for p in ok),
                     "min_ceiling_recall": min(p.get("ceiling_recall", 1.0) for p in ok),
                     # the case of the worst precision, and the ceiling there
                     "worst_case": min(ok, key=lambda p: p["precision"]).get("case"),
                     "worst_case_ceiling": min(ok, key=lambda p: p["precision"]).get(
                         "ceiling_precision"),
                     "mean_ratio": mean([p["ratio"] for p in ok]),
                     "median_seconds": statistics.median(p["seconds"] for p in ok)})
    return head


def robust_strecha(limit: int) -> list[dict[str, Any]]:
    load = _load_module()
    rows = []
    for name, pub in PUBLISHED.items():
        z = np.load(SHARED / name / "cameras" / "Corresp_triplets.npz")
        trip = [tuple(int(v) - 1 for v in row[:3]) for row in z["indexes_sorted"][:pub["triplets"]]]
        per = []
        for it, views in enumerate(trip[:limit], start=1):
            info = load.load_triplet_info(name, views)
            per.append({"case": str(views), **_robust_case(info["P"], info["points"],
                                                            seed=it)})
        rows.append(_robust_summary({"dataset": name, "triplets": len(per)}, per))
        print(f"  robust {name}: {rows[-1]}", flush=True)
    return rows


# ---------------------------------------------------------------------------- agreement

def agreement() -> dict[str, Any]:
    """app/geometry/estimation/measures.py against bench/estimation/measures.py: the largest
    difference of the per-point and per-segment residuals (px) on the same cameras."""
    try:
        from app.geometry.estimation import measures as am
    except Exception as exc:  # noqa: BLE001
        return {"error": f"app measures not importable: {exc}"}
    from bench.estimation.reference import to_first_canonical
    load = _load_module()
    cases = []
    for n, sigma in ((7, 1.0), (100, 1.0), (2000, 1.0), (100, 3.0)):
        sc = synthetic_scene(n, sigma=sigma, seed=424242 + n)
        cases.append((f"synthetic N={n} σ={sigma:g}", sc.P, sc.points, None))
        cases.append((f"synthetic N={n} σ={sigma:g}, P1=[I|0] frame",
                      to_first_canonical(sc.P)[0], sc.points, None))
    P, pts, seg = load.load_triplet("Model-House", (0, 1, 2))
    cases.append(("Model-House (0,1,2)", P, pts, seg))
    cases.append(("Model-House (0,1,2), P1=[I|0] frame", to_first_canonical(P)[0], pts, seg))
    P, pts, _ = load.load_triplet("fountain-P11", (4, 5, 6))
    cases.append(("fountain-P11 (4,5,6) raw, with outliers", P, pts, None))
    rows = []
    for label, P, x, sg in cases:
        row: dict[str, Any] = {"case": label}
        a = np.asarray(am.point_residuals(P, x))
        b = m.point_measure(P, x).residuals
        row["points"] = len(x)
        row["point_max_abs_diff"] = float(np.abs(a - b).max())
        row["point_app_above_bench"] = float((a - b).max())
        if sg is not None:
            a = np.asarray(am.segment_residuals(P, sg))
            b = m.segment_measure(P, sg).residuals
            row["segments"] = len(sg)
            row["segment_max_abs_diff"] = float(np.abs(a - b).max())
            row["segment_app_above_bench"] = float((a - b).max())
            row["segment_worst"] = int(np.argmax(a - b))
        rows.append(row)
        print(f"  {row}", flush=True)
    return {"rows": rows}


# ---------------------------------------------------------------------------- speed

def _samples(cases: dict[str, tuple[Any, int]], rounds: int
             ) -> dict[str, list[tuple[float, float]]]:
    """(wall, this thread's CPU) seconds of each case's estimates (fn, how many), taken in
    ``rounds`` turns over the cases, each case warmed up once first."""
    out: dict[str, list[tuple[float, float]]] = {k: [] for k in cases}
    for fn, _ in cases.values():
        fn()
    for r in range(rounds):
        for k, (fn, repeat) in cases.items():
            for _ in range(r, repeat, rounds):
                c0, t0 = time.thread_time(), time.perf_counter()
                fn()
                out[k].append((time.perf_counter() - t0, time.thread_time() - c0))
    return out


def _summary(xs: list[tuple[float, float]]) -> dict[str, float]:
    """Median wall seconds (the figure) and the thread's CPU seconds beside it (on a shared
    machine they part by the time other processes took the core)."""
    return {"median_s": statistics.median(w for w, _ in xs), "best_s": min(w for w, _ in xs),
            "cpu_median_s": statistics.median(c for _, c in xs), "repeat": len(xs)}


def speed(repeat: int) -> dict[str, Any]:
    """The speed goals' cases, in this process, their estimates taken in turns over the
    cases (SPEED_ROUNDS turns), not each case's all at once: on a shared host the load
    changes from one second to the next, and 21 estimates of 2 ms in a row measured whatever
    it was in those 50 ms (gold N = 100: 4.5 ms here against 2.8 ms in speed_ab's worker a
    few minutes later). This process's state is not what differs: after the accuracy parts
    (scipy, the reference fits) it measured 2.44 ms against 2.42 for a fresh worker, asked
    in turns. The load average at the start and the end is recorded beside."""
    if ESTIMATE is None:
        return {"error": MISSING}
    cases: dict[str, tuple[Any, int]] = {}
    for n in (100, 2000):
        s = synthetic_scene(n, sigma=1.0, seed=7 + n)
        cases[f"gold_standard_n{n}"] = (lambda s=s: ESTIMATE(points=s.points), repeat)
    o = synthetic_scene(1000, sigma=ROBUST_SIGMA, seed=99, outlier_fraction=0.5)
    cases["robust_50pct_n1000"] = (lambda: ESTIMATE(points=o.points, robust=ROBUST(seed=0)),
                                   max(3, repeat // 2))
    load = os.getloadavg()[0]
    out: dict[str, Any] = {k: _summary(v) for k, v in _samples(cases, SPEED_ROUNDS).items()}
    out["load_average"] = [load, os.getloadavg()[0]]
    return out


# ---------------------------------------------------------------------------- BoofCV

def boofcv(ns: tuple[int, ...], trials: int, skip: bool) -> dict[str, Any]:
    from bench.estimation import boofcv_compare
    return boofcv_compare.compare(ns, trials, skip, ours)


def machine() -> dict[str, Any]:
    return {"host": platform.node(), "cores": os.cpu_count(), "python": platform.python_version(),
            "numpy": np.__version__, "openblas_threads": os.environ.get("OPENBLAS_NUM_THREADS"),
            "malloc_tuned": MALLOC_TUNED}


def git_head(root: Path = ROOT) -> str:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=root, text=True,
                              capture_output=True).stdout.strip()
    except OSError:
        return "unknown"


def to_json(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: to_json(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [to_json(v) for v in x]
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.floating | np.integer | np.bool_):
        return x.item()
    return x


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="few trials, a few triplets")
    ap.add_argument("--skip-java", action="store_true")
    ap.add_argument("--parts", nargs="+", default=["agreement", "synthetic", "sweep", "strecha",
                                                   "house", "robust", "speed", "boofcv"])
    ap.add_argument("--out", type=Path, default=RESULTS)
    ap.add_argument("--baseline", type=Path, default=None,
                    help="with the speed part: another tree (a checkout of an earlier commit) "
                         "timed on the same cases in turns with this one (speed_ab.py)")
    ap.add_argument("--baseline-rounds", type=int, default=12)
    args = ap.parse_args(argv)
    q = args.quick
    started = dt.datetime.now(dt.UTC)
    t0 = time.perf_counter()
    command = " ".join(["bench/estimation/run.py", *(argv or sys.argv[1:])])
    data: dict[str, Any] = {"date": started.isoformat(timespec="seconds"), "command": command,
                            "quick": q, "commit": git_head(), "machine": machine(),
                            "estimator": "available" if ESTIMATE else MISSING}
    old: dict[str, Any] = {}
    if args.out.exists():  # parts not run this time keep their last figures
        try:
            old = json.loads(args.out.read_text())
            for k in ("agreement", "synthetic", "sweep", "strecha", "house", "robust", "speed",
                      "boofcv"):
                if k in old and k not in args.parts:
                    data[k] = old[k]
                    if k == "speed" and "speed_baseline" in old:   # it goes with its part
                        data["speed_baseline"] = old["speed_baseline"]
                    data.setdefault("stale_parts", []).append(k)
                    if k in old.get("part_runs", {}):
                        data.setdefault("part_runs", {})[k] = old["part_runs"][k]
        except (OSError, ValueError):
            pass
    parts = args.parts
    if "agreement" in parts:
        print("== app measures against the bench's", flush=True)
        data["agreement"] = agreement()
    if "synthetic" in parts:
        print("== synthetic, sigma = 1", flush=True)
        data["synthetic"] = synthetic(NS, 10 if q else 100)
    if "sweep" in parts:
        print("== sigma sweep, N = 12", flush=True)
        data["sweep"] = [synthetic((12,), 5 if q else 100, sigma=s, base=10 ** 6)[0]
                         for s in (SIGMAS[::4] if q else SIGMAS)]
    if "strecha" in parts:
        print("== Strecha", flush=True)
        data["strecha"] = strecha(3 if q else None)
    if "house" in parts:
        print("== Model-House", flush=True)
        data["house"] = house()
    if "robust" in parts:
        print("== robust", flush=True)
        data["robust"] = {"synthetic": robust_synthetic(200, (0.3, 0.5), 3 if q else 20),
                          "strecha": robust_strecha(2 if q else 10)}
    if "speed" in parts:
        print("== speed", flush=True)
        data["speed"] = speed(5 if q else 21)
        # the host is shared: keep the last runs' medians so the spread is visible
        hist = [h for h in (old.get("speed_history", []) if args.out.exists() else [])]
        if not q and "error" not in data["speed"]:
            hist.append({"date": data["date"], "commit": data["commit"],
                         **{k: v["median_s"] for k, v in data["speed"].items()
                            if isinstance(v, dict)}})
        data["speed_history"] = hist[-8:]
        if args.baseline is not None:
            from bench.estimation import speed_ab
            print(f"== speed beside {args.baseline}, in turns", flush=True)
            data["speed_baseline"] = {
                "root": str(args.baseline), "commit": git_head(args.baseline),
                "rounds": args.baseline_rounds,
                "cases": speed_ab.alternate({"this": ROOT, "baseline": args.baseline},
                                            args.baseline_rounds)}
    if "boofcv" in parts:
        print("== BoofCV", flush=True)
        data["boofcv"] = boofcv((100, 2000), 3 if q else 10, args.skip_java)
    data["seconds_total"] = round(time.perf_counter() - t0, 1)
    for k in parts:  # which run each part's figures come from
        data.setdefault("part_runs", {})[k] = {"commit": data["commit"], "date": data["date"],
                                               "command": command, "quick": q}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.out.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(to_json(data), indent=1) + "\n")
    tmp.replace(args.out)
    from bench.estimation import report
    print(report.section(to_json(data)))
    print(f"wrote {args.out} in {data['seconds_total']} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
