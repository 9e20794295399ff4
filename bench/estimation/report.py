"""The estimation section of BENCHMARKS.md, from bench/results/estimation.json.

    .venv/bin/python bench/estimation/report.py [--results bench/results/estimation.json]

section(data) returns the Markdown (bench/make_report.py appends it to BENCHMARKS.md); goals(data)
the goals of issue 27, each with its measured figure, ratio and met / not met. Standard library.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from bench import make_report  # noqa: E402
from bench.make_report import met  # noqa: E402

RESULTS = ROOT / "bench" / "results" / "estimation.json"


def f(x: Any, d: int = 4) -> str:
    """A number with ``d`` significant digits (bench/make_report.py's formatting)."""
    return make_report.f(x, d)


def table(head: list[str], rows: list[list[Any]]) -> str:
    return make_report.table(head, rows, digits=4)


def _ratio(a: Any, b: Any) -> float | None:
    if not isinstance(a, int | float) or not isinstance(b, int | float) or b == 0:
        return None
    return float(a) / float(b)


def goals(d: dict[str, Any]) -> list[list[Any]]:
    """[goal, measured, ratio, limit, met] rows."""
    g: list[list[Any]] = []
    for row in d.get("synthetic", []):
        n = row["n"]
        gs, ref = row["gold_standard"]["mean_rms"], row["reference"]["mean_rms"]
        r = _ratio(gs, ref)
        g.append([f"synthetic N={n}: gold_standard mean RMS / reference", f"{f(gs)} / {f(ref)} px",
                  r, "≤ 1.001", met(None if r is None else r <= 1.001)])
    for row in d.get("synthetic", []):
        n = row["n"]
        q = row["gold_standard"]["quadratic_mean_rms_true"]
        r = _ratio(q, row["expected_rms_true"])
        g.append([f"synthetic N={n}: gold_standard RMS to the noise-free points / σ√(1+6/N)",
                  f"{f(q)} / {f(row['expected_rms_true'])} px", r, "within 2%",
                  met(None if r is None else abs(r - 1) <= 0.02)])
    for name, s in (d.get("strecha") or {}).items():
        r = s.get("max_ratio")
        g.append([f"{name}: gold_standard / reference, worst triplet "
                  f"({s.get('evaluated')} of {s.get('requested')})", "", r, "≤ 1.001",
                  met(None if r is None else r <= 1.001)])
    h = d.get("house")
    if h:
        gs = h["segments"]["gold_standard"]
        ours = gs.get("segment_rms") if isinstance(gs, dict) else None
        cams = h["dataset_cameras"]["segment_rms"]
        r = _ratio(ours, cams)
        g.append(["Model-House from segments: end-point RMS / with the data set's cameras",
                  f"{f(ours)} / {f(cams)} px", r, "≤ 1", met(None if r is None else r <= 1)])
    rob = d.get("robust") or {}
    for row in rob.get("synthetic", []) + rob.get("strecha", []):
        label = (f"robust synthetic {row['outlier_fraction']:.0%} outliers (N={row['n']}, "
                 f"{row['trials']} scenes)" if "outlier_fraction" in row
                 else f"robust raw {row['dataset']} ({row['triplets']} triplets)")
        for key, lim in (("min_precision", 0.98), ("min_recall", 0.98)):
            v = row.get(key)
            g.append([f"{label}: {key.replace('min_', 'worst ')}", "", v, f"≥ {lim}",
                      met(None if v is None else v >= lim)])
        v = row.get("max_ratio")
        g.append([f"{label}: worst RMS on the true inliers / reference fit on them", "", v,
                  "≤ 1.01", met(None if v is None else v <= 1.01)])
    for row in (d.get("agreement") or {}).get("rows", []):
        for kind in ("point", "segment"):
            v = row.get(f"{kind}_max_abs_diff")
            if v is not None:
                g.append([f"app measures = bench measures, {kind}s, {row['case']}",
                          f"max diff {f(v)} px", None, "≤ 1e-6 px",
                          met(v <= 1e-6)])
    sp = d.get("speed") or {}
    for key, label, lim in (("gold_standard_n100", "gold_standard N=100", 2e-3),
                            ("gold_standard_n2000", "gold_standard N=2,000", 20e-3),
                            ("robust_50pct_n1000", "robust, 50% outliers, N=1,000", 50e-3)):
        v = sp.get(key, {}).get("median_s") if isinstance(sp.get(key), dict) else None
        c = sp.get(key, {}).get("cpu_median_s") if isinstance(sp.get(key), dict) else None
        g.append([f"speed: {label} (median wall, one core; thread CPU in brackets)",
                  f"{f(None if v is None else v * 1e3)} ms"
                  + (f" ({f(c * 1e3)} ms CPU)" if c is not None else ""),
                  _ratio(v, lim), f"≤ {lim * 1e3:g} ms", met(None if v is None else v <= lim)])
    for row in (d.get("boofcv") or {}).get("rows", []):
        label = f"BoofCV N={row['n']:,}: {row['ours']} vs {row['boofcv']}"
        r = row.get("rms_ratio")
        g.append([f"{label}: RMS ours / BoofCV", f"{f(row.get('ours_rms'))} / "
                  f"{f(row.get('boof_rms'))} px", r, "≤ 1", met(None if r is None else r <= 1)])
        t = row.get("time_ratio")
        os_, bs = row.get("ours_s"), row.get("boof_s")
        ms = [f(None if v is None else v * 1e3) for v in (os_, bs)]
        g.append([f"{label}: time ours / BoofCV", f"{ms[0]} / {ms[1]} ms",
                  t, "< 1", met(None if t is None else t < 1)])
        core = row.get("ours_core_s")
        if core is not None:   # beside the goal, not for it: the work BoofCV's time covers
            c = row.get("core_time_ratio")
            g.append([f"{label}: time of the tensor and its cameras alone (BoofCV's work; not "
                      "the goal, which is the whole answer) ours / BoofCV",
                      f"{f(core * 1e3)} / {ms[1]} ms", c, "(< 1)",
                      "(" + met(None if c is None else c < 1) + ")"])
    return g


def section(d: dict[str, Any]) -> str:
    g = goals(d)
    n_met = sum(1 for r in g if r[4] == "**met**")
    n_not = sum(1 for r in g if r[4] == "**not met**")
    n_none = sum(1 for r in g if r[4] == "–")   # the rows in brackets are beside the goals
    out = [f"## 9. Estimation (issue 27): {n_met} goals met, {n_not} not met, "
           f"{n_none} not measured",
           "",
           f"`{d.get('command')}` at {d.get('commit')}, {d.get('date')}"
           f"{' (QUICK: few trials)' if d.get('quick') else ''}, {d.get('seconds_total')} s; "
           f"machine {d.get('machine')}. Estimator: {d.get('estimator')}."
           + (f" Parts kept from an earlier run: {', '.join(d['stale_parts'])}."
              if d.get("stale_parts") else ""),
           "",
           "Every RMS below is computed by bench/estimation/measures.py (scipy, optimal "
           "triangulation per point and optimal 3D lines, independent of app/), for our "
           "cameras, the reference fit's and BoofCV's alike. The reference is "
           "bench/estimation/reference.py: the maximum-likelihood fit over P2, P3 and the 3D "
           "points (and lines) by scipy.optimize.least_squares, started from the true cameras.",
           ""]
    runs = d.get("part_runs") or {}
    if runs:
        out += ["Where each part's figures come from:", "",
                table(["part", "commit", "date", "command"],
                      [[k, v.get("commit"), v.get("date"), f"`{v.get('command')}`"
                        + (" (quick)" if v.get("quick") else "")] for k, v in runs.items()]), ""]
    out += ["### Goals", "", table(["goal", "measured", "ratio", "limit", "status"], g), ""]
    syn = d.get("synthetic")
    if syn:
        rows = []
        for r in syn:
            rows.append([r["n"], r["trials"], r["expected_rms"], r["reference"]["mean_rms"],
                         r["gold_standard"]["mean_rms"],
                         _ratio(r["gold_standard"]["mean_rms"], r["reference"]["mean_rms"]),
                         r["algebraic"]["mean_rms"], r["linear"]["mean_rms"],
                         r["expected_rms_true"], r["reference"]["quadratic_mean_rms_true"],
                         r["gold_standard"]["quadratic_mean_rms_true"],
                         r["algebraic"]["quadratic_mean_rms_true"],
                         r["linear"]["quadratic_mean_rms_true"],
                         sum(r[k]["failures"] for k in ("linear", "algebraic", "gold_standard"))])
        out += ["### Synthetic scene (Julià & Monasse), σ = 1 px", "",
                "Mean over the trials of the RMS to the observations; RMS to the noise-free "
                "points as the root of the trials' mean square (the quantity σ√(1+6/N) "
                "predicts). Seeds 1000·N + trial.", "",
                table(["N", "trials", "σ√(1−6/N)", "reference", "gold_standard", "ratio",
                       "algebraic", "linear", "σ√(1+6/N)", "ref. to true", "gold to true",
                       "alg. to true", "lin. to true", "failures"], rows), ""]
    sw = d.get("sweep")
    if sw:
        rows = [[r["sigma"], r["trials"], r["reference"]["mean_rms"],
                 r["gold_standard"]["mean_rms"],
                 _ratio(r["gold_standard"]["mean_rms"], r["reference"]["mean_rms"]),
                 r["algebraic"]["mean_rms"], r["linear"]["mean_rms"], r["expected_rms_true"],
                 r["gold_standard"]["quadratic_mean_rms_true"]] for r in sw]
        out += ["### σ sweep, N = 12 (their interval 0:0.25:3)", "",
                table(["σ px", "trials", "reference", "gold_standard", "ratio", "algebraic",
                       "linear", "σ√(1+6/N)", "gold to true"], rows), ""]
    st = d.get("strecha")
    if st:
        rows = []
        for name, s in st.items():
            mn = s.get("mean") or {}
            pub = s["published"]
            rows.append([name, f"{s['evaluated']} of {s['requested']}", mn.get("true_cameras"),
                         mn.get("reference"), mn.get("gold_standard"), s.get("max_ratio"),
                         mn.get("algebraic"), mn.get("linear"), pub["bundle_adjustment"],
                         pub["best_nonlinear_tft"], pub["linear_tft"]])
        out += ["### Strecha, Julià & Monasse's protocol", "",
                "Their first 70 (fountain-P11) and 50 (Herz-Jesu-P8) triplets of "
                "`indexes_sorted`; inliers: every coordinate within 1 px of the reprojection "
                "of the linear triangulation through the data set's cameras; 100 of them drawn "
                "(numpy default_rng(triplet number)) to estimate; RMS on all inliers. Published "
                "figures: calibrated poses (5 unknowns per view fewer than ours), evaluated "
                "after their own reconstruction; ours are projective.", "",
                table(["data set", "triplets", "data set's cameras", "reference",
                       "gold_standard", "worst ratio", "algebraic", "linear",
                       "published BA", "published best TFT", "published linear TFT"], rows), ""]
    h = d.get("house")
    if h:
        rows = [["data set's cameras", "", h["dataset_cameras"]["point_rms"],
                 h["dataset_cameras"]["segment_rms"], ""]]
        for k in ("points", "segments", "both"):
            for who in ("reference", "gold_standard"):
                e = h[k][who]
                if isinstance(e, dict):
                    rows.append([who, k, e["point_rms"], e["segment_rms"],
                                 f(h[k].get("seconds")) if who == "gold_standard" else ""])
                else:
                    rows.append([who, k, str(e), "", ""])
        out += [f"### Model-House, views 0, 1, 2 ({h['n_points']} points, {h['n_segments']} "
                "segments)", "",
                table(["cameras", "estimated from", "point RMS px", "segment end-point RMS px",
                       "seconds"], rows), ""]
    rob = d.get("robust")
    if rob:
        rows = []
        for r in rob.get("synthetic", []) + rob.get("strecha", []):
            label = (f"synthetic {r['outlier_fraction']:.0%}, N={r['n']}, σ={f(r['sigma'], 3)}"
                     if "outlier_fraction" in r else f"raw {r['dataset']}")
            rows.append([label, r.get("evaluated"), r.get("failures"), r.get("mean_precision"),
                         r.get("min_precision"), r.get("mean_recall"), r.get("min_recall"),
                         r.get("mean_ratio"), r.get("max_ratio"), r.get("median_seconds"),
                         f"{f(r.get('julia_mean_precision'))} / {f(r.get('julia_mean_recall'))}",
                         f"{f(r.get('min_ceiling_precision'))} / "
                         f"{f(r.get('min_ceiling_recall'))}",
                         f"{r['worst_case']}: {f(r.get('worst_case_ceiling'))}"
                         if r.get("worst_case") else "–"])
        out += ["### Robust (threshold 1 px, confidence 0.999, seed per case)", "",
                "Truth: the reference cameras' 1 px set, by the point residual of "
                "docs/conventions.md §4 (RMS over "
                "the views, optimal triangulation through the reference cameras) ≤ 1 px, the "
                "test the estimator applies with its own cameras; beside it (Julià) the mean "
                "precision and recall against the per-coordinate set of the accuracy protocol. "
                "The synthetic scenes have σ = 1/3 px so that the 1 px set holds the genuine "
                "matches (at σ = 1 about 40% of them would fall outside it); the Strecha sets' "
                "own noise is 0.19-0.51 px. RMS ratio: ours on the true inliers over the "
                "reference fit on them. Ceiling: the maximum-likelihood fit of exactly the "
                "true set (our gold_standard on it), each correspondence then classified by "
                "its own cameras at 1 px, the test any estimator that classifies by its own "
                "cameras applies: its cameras are not the reference's, so the points at the "
                "boundary fall differently and the ceiling's precision and recall are below 1; "
                "the last column gives the ceiling's precision on the triplet where ours is "
                "worst.", "",
                table(["case", "evaluated", "failures", "mean precision", "worst precision",
                       "mean recall", "worst recall", "mean RMS ratio", "worst RMS ratio",
                       "median s", "Julià set: precision / recall",
                       "ceiling: worst precision / recall", "our worst triplet: ceiling's "
                       "precision"], rows), ""]
    load = (d.get("speed") or {}).get("load_average")
    if load:
        out += [f"Load average (1 min) of this 2-core host during the speed part: "
                f"{f(load[0], 2)} at its start, {f(load[1], 2)} at its end; its estimates were "
                "taken in turns over the three cases.", ""]
    hist = d.get("speed_history") or []
    if hist:
        out += ["### Speed in the last runs (median wall ms; the host is shared)", "",
                table(["date", "commit", "gold N=100", "gold N=2,000", "robust 50%, N=1,000"],
                      [[h["date"], h["commit"]] + [None if h.get(k) is None else h[k] * 1e3
                       for k in ("gold_standard_n100", "gold_standard_n2000",
                                 "robust_50pct_n1000")] for h in hist]), ""]
    sb = d.get("speed_baseline")
    if sb:
        names = {"gold_standard_n100": "gold_standard, N = 100",
                 "gold_standard_n2000": "gold_standard, N = 2,000",
                 "robust_50pct_n1000": "robust, 50% outliers, N = 1,000",
                 "linear_n100": "linear, N = 100", "linear_n2000": "linear, N = 2,000"}
        rows = []
        for case, v in sb.get("cases", {}).items():
            this, base = v.get("this", {}), v.get("baseline", {})
            rows.append([names.get(case, case), 1e3 * this["cpu_median_s"],
                         1e3 * base["cpu_median_s"],
                         _ratio(this["cpu_median_s"], base["cpu_median_s"]),
                         1e3 * this["median_s"], 1e3 * base["median_s"],
                         _ratio(this["median_s"], base["median_s"])])
        out += [f"### Speed beside {sb.get('commit')} in the same run", "",
                f"bench/estimation/speed_ab.py: one worker process per tree ({d.get('commit')} "
                f"and {sb.get('commit')}, both with the service's malloc thresholds), asked in "
                f"alternating order, {sb.get('rounds')} turns each; medians over all the "
                "estimates of a case, in ms.", "",
                table(["case", "CPU, this", "CPU, baseline", "ratio", "wall, this",
                       "wall, baseline", "ratio"], rows), ""]
    bo = d.get("boofcv")
    if bo:
        rows = [[r["n"], f"{r['ours']} / {r['boofcv']}", r.get("ours_rms"), r.get("boof_rms"),
                 r.get("rms_ratio"),
                 None if r.get("ours_s") is None else r["ours_s"] * 1e3,
                 None if r.get("boof_s") is None else r["boof_s"] * 1e3, r.get("time_ratio"),
                 None if r.get("ours_core_s") is None else r["ours_core_s"] * 1e3,
                 r.get("core_time_ratio"),
                 f"{f(r.get('ours_prec'))} / {f(r.get('boof_prec'))}; "
                 f"{f(r.get('ours_rec'))} / {f(r.get('boof_rec'))}" if r["ours"] == "robust"
                 else "", f"{r['failures']['ours']} / {r['failures']['boofcv']}"]
                for r in bo.get("rows", [])]
        out += ["### BoofCV 1.2.2 on the same inputs", "",
                f"{bo.get('trials')} scenes per N (σ = 1 px); robust pair on the same kind of "
                f"scenes with {f(100 * bo.get('outlier_fraction', 0), 2)}% gross outliers, "
                f"BoofCV's RANSAC {bo.get('ransac_iterations')} samples, threshold "
                f"{f(bo.get('ransac_threshold_px'))} px on its root-sum-square over the views "
                f"(= ours, {f(bo.get('threshold_px'))} px on the RMS over the views; 1 px would "
                "keep only ~60% of the genuine matches at σ = 1). Precision and recall against "
                "the genuine matches. Our times include what every answer carries (the "
                "residuals by optimal triangulation, the distance to the manifold); BoofCV's "
                "the tensor and its cameras only: for the linear pair the time of that same "
                "part of ours is given beside (validation, normalisation, linear solution, "
                "cameras). Times: median wall time of "
                "one estimate after warm-up, both in process on one core. "
                f"{bo.get('boofcv') or ''}", "",
                table(["N", "ours / BoofCV", "RMS ours", "RMS BoofCV", "ratio", "ms ours",
                       "ms BoofCV", "time ratio", "ms ours, tensor + cameras", "its ratio",
                       "precision; recall, ours / BoofCV",
                       "failures ours / BoofCV"], rows), ""]
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--results", type=Path, default=RESULTS)
    args = ap.parse_args(argv)
    print(section(json.loads(args.results.read_text())))
    return 0


if __name__ == "__main__":
    sys.exit(main())
