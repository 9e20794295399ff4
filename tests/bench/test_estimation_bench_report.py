"""bench/estimation/report.py: each goal of issue 27 gets its ratio and the right verdict."""

from __future__ import annotations

import math

from bench.estimation import report
from bench.estimation.boofcv_compare import ransac_iterations


def _row(n: int, gs: float, ref: float, gs_true: float) -> dict:
    def one(rms: float, true: float) -> dict:
        return {"mean_rms": rms, "mean_rms_true": true, "quadratic_mean_rms_true": true,
                "failures": 0, "first_failure": None, "max_own_vs_bench_rel": None}
    return {"n": n, "sigma": 1.0, "trials": 3, "expected_rms": math.sqrt(1 - 6 / n),
            "expected_rms_true": math.sqrt(1 + 6 / n), "reference": one(ref, 1.0),
            "gold_standard": one(gs, gs_true), "algebraic": one(1.1, 1.2),
            "linear": one(1.2, 1.3)}


def test_goals_ratios_and_verdicts() -> None:
    d = {"synthetic": [_row(100, 0.9705, 0.9700, math.sqrt(1.06)),
                       _row(12, 0.7100, 0.7000, 1.3)],
         "speed": {"gold_standard_n100": {"median_s": 1.5e-3},
                   "gold_standard_n2000": {"median_s": 30e-3}},
         "boofcv": {"rows": [{"n": 100, "ours": "linear", "boofcv": "linear", "ours_rms": 1.0,
                              "boof_rms": 1.01, "rms_ratio": 1.0 / 1.01, "ours_s": 2e-3,
                              "boof_s": 1e-3, "time_ratio": 2.0,
                              "failures": {"ours": 0, "boofcv": 0}}]}}
    rows = {r[0]: r for r in report.goals(d)}
    acc100 = rows["synthetic N=100: gold_standard mean RMS / reference"]
    assert acc100[4] == "**met**" and abs(acc100[2] - 0.9705 / 0.97) < 1e-12
    assert rows["synthetic N=12: gold_standard mean RMS / reference"][4] == "**not met**"
    assert rows["synthetic N=100: gold_standard RMS to the noise-free points / σ√(1+6/N)"][4] \
        == "**met**"
    assert rows["synthetic N=12: gold_standard RMS to the noise-free points / σ√(1+6/N)"][4] \
        == "**not met**"  # 1.3 against 1.2247: 6% off
    speed = "(median wall, one core; thread CPU in brackets)"
    assert rows[f"speed: gold_standard N=100 {speed}"][4] == "**met**"
    assert rows[f"speed: gold_standard N=2,000 {speed}"][4] == "**not met**"
    assert rows[f"speed: robust, 50% outliers, N=1,000 {speed}"][4] == "–"
    assert rows["BoofCV N=100: linear vs linear: RMS ours / BoofCV"][4] == "**met**"
    assert rows["BoofCV N=100: linear vs linear: time ours / BoofCV"][4] == "**not met**"
    text = report.section(d)
    assert "goals met, " in text and "| 100 |" in text


def test_ransac_iterations_for_confidence() -> None:
    k = ransac_iterations(0.7, 0.999)
    assert (1 - 0.7 ** 7) ** k <= 0.001 < (1 - 0.7 ** 7) ** (k - 1)


def test_speed_beside_a_baseline_shows_both_trees_and_their_ratio() -> None:
    case = {"this": {"median_s": 2e-3, "cpu_median_s": 1.8e-3, "estimates": 20},
            "baseline": {"median_s": 2.5e-3, "cpu_median_s": 2.4e-3, "estimates": 20}}
    d = {"commit": "abc1234", "speed_baseline": {"commit": "6bf377b", "rounds": 2,
                                                 "cases": {"gold_standard_n100": case}}}
    text = report.section(d)
    assert "### Speed beside 6bf377b in the same run" in text
    row = next(line for line in text.splitlines() if line.startswith("| gold_standard, N = 100"))
    assert "| 1.800 | 2.400 | 0.7500 |" in row and "| 0.8000 |" in row
    assert "Speed beside" not in report.section({"commit": "abc1234"})
