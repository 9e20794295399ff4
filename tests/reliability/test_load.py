"""bench/load for 10 s (60 s with ``python -m bench.load``): zero errors, bounded memory."""

from __future__ import annotations

import pytest

from bench.load import MAX_GROWTH, report, run_load

pytestmark = [pytest.mark.slow, pytest.mark.timeout(300)]


class TestRunLoad:
    def test_ten_seconds_at_64_connections(self, capsys: pytest.CaptureFixture[str]) -> None:
        result = run_load(seconds=10, connections=64, workers=2, warmup_s=5)
        text = report(result)
        with capsys.disabled():
            print("\n" + text)
        load = result["load"]
        assert load["requests"] > 500, text
        assert load["non_2xx"] == 0, text
        assert sum(load["socket_errors"].values()) == 0, text
        assert result["max_growth"] is not None and result["max_growth"] < MAX_GROWTH, text
        assert result["answers_identical_before_and_after"] and result["all_200"], text
        assert result["workers_unchanged"] and result["healthy_after"], text
        assert result["passed"], text
