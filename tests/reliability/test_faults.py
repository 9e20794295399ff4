"""bench/faults in a short form: nginx failover, a killed worker, SIGTERM drain, and a
rolling restart behind nginx."""

from __future__ import annotations

import json

import pytest

from bench.faults import fault_nginx, fault_rolling, fault_sigterm, fault_worker

pytestmark = [pytest.mark.slow, pytest.mark.timeout(300)]


def _shown(result: dict[str, object], capsys: pytest.CaptureFixture[str]) -> str:
    with capsys.disabled():
        print("\n" + str(result["line"]))
    return json.dumps(result, indent=1, default=str)[:4000]


class TestFaultNginx:
    def test_nginx_fails_over_when_an_instance_is_killed(self, capsys: pytest.CaptureFixture[str]
                                                         ) -> None:
        result = fault_nginx(seconds=8, connections=32, max_errors=5)
        detail = _shown(result, capsys)
        assert result["errors"] <= 5, detail
        assert result["answers_identical"] and result["survivor_healthy"], detail
        assert result["passed"], detail


class TestFaultWorker:
    def test_a_killed_worker_is_replaced(self, capsys: pytest.CaptureFixture[str]) -> None:
        result = fault_worker(seconds=8, connections=16)
        detail = _shown(result, capsys)
        assert result["ready_after_s"] is not None, detail
        assert result["killed_pid"] not in result["workers_after"], detail
        assert len(result["workers_after"]) == 2, detail
        assert result["both_workers_answer"] and result["answers_identical"], detail
        assert result["after_load"]["errors"] == 0, detail
        assert result["passed"], detail


class TestFaultSigterm:
    def test_sigterm_drains_requests_in_flight(self, capsys: pytest.CaptureFixture[str]) -> None:
        result = fault_sigterm(in_flight=3, tensors=1000, under_load=False)
        detail = _shown(result, capsys)
        assert result["completed_200"] == 3, detail
        assert result["exit_code"] == 0, detail
        assert result["passed"], detail


class TestFaultRolling:
    def test_rolling_restart_behind_nginx_loses_nothing(
            self, capsys: pytest.CaptureFixture[str]) -> None:
        result = fault_rolling(seconds=12, connections=32, max_errors=0)
        detail = _shown(result, capsys)
        assert result["errors"] == 0, detail
        assert result["answers_identical"], detail
        assert result["passed"], detail
