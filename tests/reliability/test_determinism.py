"""The same request gives byte-identical responses: across repeats, across the 2 workers of
one server, across two starts of the server, and in process."""

from __future__ import annotations

import warnings

import pytest

with warnings.catch_warnings():
    warnings.filterwarnings("ignore", message="Using `httpx` with `starlette.testclient`")
    from fastapi.testclient import TestClient

from app.main import create_app
from app.settings import Settings
from bench.faults import both_workers_answer
from bench.load import answers
from bench.load.mix import large_transfer, mix
from tests.reliability.servers import running_service

pytestmark = pytest.mark.timeout(300)
REPEAT = 8


def _one_server_run() -> tuple[dict[str, bytes], bytes]:
    """Every route's answer (each sent REPEAT times on fresh connections, 8 at a time: all
    identical), and the answer to a 100 kB request that both workers are shown to serve."""
    with running_service(workers=2) as service:
        got = answers(service, mix(), REPEAT)
        both, big, read = both_workers_answer(service, large_transfer())
    for name, distinct in got.items():
        assert len(distinct) == 1, f"{name}: {len(distinct)} different answers"
        assert next(iter(distinct)).startswith(b"200 "), name
    assert both, f"not every worker answered the big request (bytes read per worker: {read})"
    assert len(big) == 1, f"{len(big)} different answers to the big request across workers"
    return {name: next(iter(v)) for name, v in got.items()}, next(iter(big))


class TestAnswers:
    """bench.load.answers: every route's answer, over repeats, workers and restarts."""

    def test_byte_identical_across_repeats_workers_and_restarts(self) -> None:
        first, first_big = _one_server_run()
        second, second_big = _one_server_run()
        assert first == second
        assert first_big == second_big
        # And what the app answers in process, through ASGI, is the same bytes.
        settings = Settings(api_key=None, cors_origins=[], request_timeout_s=30.0)
        with TestClient(create_app(settings), raise_server_exceptions=False) as client:
            for call in mix():
                r = client.request(call.method, call.path, content=call.body,
                                   headers={"content-type": "application/json"})
                assert b"%d " % r.status_code + r.content == first[call.name], call.name
