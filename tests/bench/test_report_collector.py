"""bench/make_report.py's collector table: medians per mode and route, and the settled /
CPython ratios of req/s and of the 99th percentile."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "bench"))

import make_report  # noqa: E402


def _row(mode: str, pair: str, rps: float, p50: float, p99: float) -> dict[str, Any]:
    return {"mode": mode, "pair": pair, "rps": rps, "p50_us": p50, "p99_us": p99}


def test_collector_table_medians_and_ratios() -> None:
    rows = [_row("settled", "check", 100.0, 1000.0, 2000.0),
            _row("settled", "check", 300.0, 3000.0, 4000.0),
            _row("cpython", "check", 100.0, 2000.0, 12000.0),
            _row("cpython", "check", 100.0, 2000.0, 12000.0),
            _row("settled", "from_cameras", 50.0, 500.0, 600.0)]   # no CPython turn: no row
    text = make_report.collector_section({"rows": rows, "turns": 2, "connections": 16,
                                          "duration_s": 3.0, "modes": {}})
    body = [line for line in text.splitlines() if line.startswith("| trifocal/")]
    assert body == ["| trifocal/check (with distance) | 200 | 100 | 2.00 | 2.00 | 2.00 | "
                    "3.00 | 12.0 | 0.250 |"]


def test_collector_missing_says_how_to_measure() -> None:
    assert "--parts collector" in make_report.collector_section(None)
