"""bench/make_report.py takes 5.4 from the numpy and C repetitions timed in turns when
core_bench has them, and from the separate native run otherwise."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "bench"))

import make_report  # noqa: E402


def _row(impl: str, op: str, ns: float, **extra: Any) -> dict[str, Any]:
    return {"impl": impl, "op": op, "n": 100_000, "per_item_ns": ns, **extra}


def _goals(core_rows: list[dict[str, Any]]) -> dict[str, list[Any]]:
    native = {"results": [_row("c", "construct", 50.0), _row("c", "check", 100.0),
                          _row("boofcv", "construct", 500.0)]}
    rows = make_report.native_goals({"native": native, "core": {"results": core_rows}})
    return {r[1].split(",")[0]: r for r in rows}


def test_the_paired_ratio_decides_5_4() -> None:
    paired = {"impl": "c", "op": "check", "per_item_ns": 150.0, "ratio": 9.5,
              "ratios": [9.0, 9.5, 10.5]}
    g = _goals([_row("numpy", "check", 1400.0, paired=paired), _row("numpy", "construct", 300.0)])
    check = g["42 constraints: numpy / C per item"]
    # 1400 / 100 = 14x against the separate run; the repetitions in turns say 9.5x
    assert "9.50×" in check[2] and "in turns" in check[2] and check[4] == "**met**"
    construct = g["construction: numpy / C per item"]            # no pairing: native.json
    assert "6.00×" in construct[2] and "in turns" not in construct[2]
    assert "createTrifocal: BoofCV / numpy per item" in g               # 5.5 unchanged


def test_without_pairs_the_separate_runs_decide() -> None:
    g = _goals([_row("numpy", "check", 1400.0), _row("numpy", "construct", 300.0)])
    check = g["42 constraints: numpy / C per item"]
    assert "14.0×" in check[2] and check[4] == "**not met**"
