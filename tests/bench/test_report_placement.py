"""bench/make_report.py's placement table: trials served by both workers counted per mode,
medians per mode, and the balanced / uvicorn ratios."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "bench"))

import make_report  # noqa: E402


def _bulk(mode: str, spread: bool, items: float) -> dict[str, Any]:
    return {"kind": "bulk", "mode": mode, "spread": spread, "items_per_s": items}


def _churn(mode: str, connection: str, rps: float) -> dict[str, Any]:
    return {"kind": "churn", "mode": mode, "connection": connection, "rps": rps}


def test_placement_table_counts_and_ratios() -> None:
    rows = [_bulk("balanced", True, 100.0), _bulk("balanced", True, 300.0),
            _bulk("uvicorn", True, 100.0), _bulk("uvicorn", False, 50.0),
            _churn("balanced", "close", 90.0), _churn("uvicorn", "close", 100.0),
            _churn("balanced", "keep-alive", 200.0), _churn("uvicorn", "keep-alive", 100.0)]
    text = make_report.placement_section({
        "rows": rows, "modes": {"balanced": {}, "uvicorn": {}}, "turns": 1, "trials": 2,
        "n": 10_000, "connections": 16, "duration_s": 3.0})
    lines = {line.split(" | ")[0].strip("| "): line for line in text.splitlines()
             if line.startswith("| ") and " | " in line}
    assert lines["balanced"].endswith("| 2 of 2 | 200 | 90.0 | 200 |")
    assert lines["uvicorn"].endswith("| 1 of 2 | 75.0 | 100 | 100 |")
    assert lines["balanced / uvicorn"].endswith("| 2.67 | 0.900 | 2.00 |")


def test_placement_missing_says_how_to_measure() -> None:
    assert "--parts placement" in make_report.placement_section(None)
