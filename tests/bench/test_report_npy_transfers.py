"""bench/make_report.py's table of the transfers in .npy: one line per route and N, the ratio
against the 5x mark, and none of them among the goals of section 0."""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "bench"))

import make_report  # noqa: E402


def _row(route: str, n: int, json: float, npy: float) -> dict[str, object]:
    return {"route": route, "n": n, "json_items_per_s": json, "npy_items_per_s": npy,
            "ratio": npy / json, "cpu_ratio": None, "json_bytes": 2e6, "npy_bytes": 1e6,
            "json_response_bytes": 1e6, "npy_response_bytes": 5e5}


NPY = {"rows": [], "response_format": "x", "transfer_rows": [
    _row("transfer_lines", 10_000, 100.0, 600.0), _row("transfer_points", 100_000, 100.0, 400.0)]}


def test_transfer_rows_are_tabulated_against_the_mark() -> None:
    text = make_report.npy_section(NPY)
    lines = [x for x in text.splitlines() if x.startswith("| transfer/")]
    assert lines == [
        "| transfer/lines | 10,000 | 100 | 600 | **6.00** | – | 2.00 / 1.00 | 1.00 / 0.500 | ≥ 5 "
        "| **met** |",
        "| transfer/points | 100,000 | 100 | 400 | **4.00** | – | 2.00 / 1.00 | 1.00 / 0.500 | "
        "≥ 5 | **not met** |"]


def test_they_are_not_goals() -> None:
    rows = [r for r in make_report.goals({"npy": NPY}) if r[0] == "5.3"]
    assert rows and not any("transfer" in str(r[1]) for r in rows)
