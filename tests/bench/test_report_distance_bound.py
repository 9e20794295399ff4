"""bench/make_report.py states what 5.3's distance row would need: with per-tensor times
J (JSON) and Q (npy) of the algebraic check and D of the distance, (J + D) / (Q + D) >= 5
only for D <= (J - 5 Q) / 4."""

from __future__ import annotations

import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "bench"))

import make_report  # noqa: E402


def _row(mode: str, json_us: float, npy_us: float) -> dict[str, object]:
    return {"n": 10_000, "mode": mode, "json_tensors_per_s": 1e6 / json_us,
            "npy_tensors_per_s": 1e6 / npy_us}


def test_bound_is_the_largest_distance_time_that_gives_five():
    # J = 30, Q = 4: D <= (30 - 20) / 4 = 2.5 us; the distance takes 34 - 4 = 30 us
    text = make_report.distance_bound([_row("algebraic", 30.0, 4.0),
                                       _row("distance", 55.0, 34.0)])
    assert text is not None
    assert "= 2.50 µs" in text and "(30.0 µs per tensor in npy" in text
    assert "12.0× less" in text
    # (the bound is tight: at D = 2.5 the ratio (30 + 2.5) / (4 + 2.5) is exactly 5)
    assert re.search(r"here, 25\.0 in JSON", text)
    # a free npy path: (30 + 30) / 30 = 2
    assert "(JSON + D) / D = 2.00×, under 5×" in text


def test_free_wire_format_reaches_five_when_the_distance_is_cheap():
    # J = 30, Q = 4, D = 7.5 - 4 = 3.5 > 2.5: (30 + 3.5) / 3.5 = 9.57, no "under", and no
    # claim that no wire format would do
    text = make_report.distance_bound([_row("algebraic", 30.0, 4.0),
                                       _row("distance", 40.0, 7.5)])
    assert text is not None
    assert "Only an npy path that cost nothing but the distance would give 5×: " in text
    assert "(JSON + D) / D = 9.57×." in text
    assert "no wire format" not in text and "under 5×" not in text


def test_a_distance_within_the_bound_is_said_to_be():
    # J = 30, Q = 4, D = 5 - 4 = 1 <= 2.5: the row meets 5x, nothing is out of reach
    text = make_report.distance_bound([_row("algebraic", 30.0, 4.0),
                                       _row("distance", 40.0, 5.0)])
    assert text is not None
    assert text.endswith("= 2.50 µs, and it takes 1.00.")


def test_no_bound_without_both_modes_at_one_n():
    assert make_report.distance_bound([_row("distance", 55.0, 34.0)]) is None
    assert make_report.distance_bound([_row("algebraic", 30.0, 4.0)]) is None
