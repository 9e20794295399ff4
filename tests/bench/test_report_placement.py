"""bench/make_report.py's placement table: one row per topology of bench/front_accept.py,
its medians in the columns, and the note of how to measure it when the results are missing."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "bench"))

import make_report  # noqa: E402


def _topology(keep_alive: float, close: float, p99: float, wall: float, spread: str
              ) -> dict[str, Any]:
    return {"keep-alive": {"rps": {"median": keep_alive}, "p99_ms": {"median": p99}},
            "close": {"rps": {"median": close}},
            "bulk pair": {"wall_s": {"median": wall}, "spread": spread}}


class TestPlacementSection:
    def test_one_row_per_topology_with_its_medians(self) -> None:
        text = make_report.placement_section({
            "when": "2026-12-25T08:54:24+00:00",
            "settings": {"workers": 2, "turns": 4, "connections": 16, "duration": 4.0,
                         "n": 5000},
            "summary": {"shared": _topology(769.0, 551.0, 48.5, 1.73, "9/16"),
                        "nginx": _topology(784.0, 711.0, 40.0, 1.03, "16/16")}})
        lines = {line.split(" | ")[0].strip("| "): line for line in text.splitlines()
                 if line.startswith("| ") and " | " in line}
        assert lines["shared"].endswith("| 769 | 551 | 48.5 | 1.73 | 9/16 |")
        assert lines["nginx"].endswith("| 784 | 711 | 40.0 | 1.03 | 16/16 |")
        assert "2 workers, 4 turns" in text and "5,000 tensors" in text

    def test_missing_results_say_how_to_measure(self) -> None:
        assert "bench/front_accept.py" in make_report.placement_section(None)
