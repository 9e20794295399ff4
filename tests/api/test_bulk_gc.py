"""The routes whose bodies are lists of items (check/batch, the transfers) hold off the
cyclic collector while they work, and always resume it."""

from __future__ import annotations

import gc
import threading
from typing import Any

import pytest
from fastapi.testclient import TestClient

from app import geometry
from app.routers import trifocal
from app.runtime import collector
from app.runtime.collector import paused_gc
from tests.api.api_examples import EXAMPLES
from tests.api.conftest import MakeClient

BATCH = "/v1/trifocal/check/batch"
# route -> where the function it calls is looked up, and its name
LIST_ROUTES = {BATCH: (trifocal, "run_check_batch"),
               "/v1/trifocal/transfer/lines": (geometry, "lines_transfer"),
               "/v1/trifocal/transfer/points": (geometry, "points_transfer"),
               "/v1/epipolar/transfer": (geometry, "points_epipolar_transfer")}


def collector_at_calls(monkeypatch: pytest.MonkeyPatch, module: Any, name: str) -> list[bool]:
    """Whether the collector was on at each call of ``module.name`` from now on."""
    seen: list[bool] = []
    real = getattr(module, name)

    def spy(*args: Any, **kwargs: Any) -> Any:
        seen.append(gc.isenabled())
        return real(*args, **kwargs)

    monkeypatch.setattr(module, name, spy)
    return seen


@pytest.mark.parametrize("path", sorted(LIST_ROUTES))
def test_list_routes_work_with_the_collector_paused(client: TestClient, path: str,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    seen = collector_at_calls(monkeypatch, *LIST_ROUTES[path])
    assert gc.isenabled()
    assert client.post(path, json=_many(path)).status_code == 200
    assert seen == [False]
    assert gc.isenabled()


def _many(path: str, times: int = 150) -> dict[str, Any]:
    """The route's example with its lists of items repeated (300 items and more)."""
    example = EXAMPLES[path]
    return {k: (v * times if isinstance(v, list) and k not in ("tensor", "cameras") else v)
            for k, v in example.items()}


@pytest.mark.parametrize("path", sorted(set(LIST_ROUTES) - {BATCH}))
def test_a_transfer_of_a_few_items_leaves_the_collector_alone(
        client: TestClient, path: str, monkeypatch: pytest.MonkeyPatch) -> None:
    # a few objects, computed on the event loop: pausing would cost more than it saves
    seen = collector_at_calls(monkeypatch, *LIST_ROUTES[path])
    assert client.post(path, json=EXAMPLES[path]).status_code == 200
    assert seen == [True]


def test_the_single_item_routes_leave_the_collector_alone(client: TestClient,
                                                          monkeypatch: pytest.MonkeyPatch
                                                          ) -> None:
    seen = collector_at_calls(monkeypatch, geometry, "check_tensors")
    assert client.post("/v1/trifocal/check", json=EXAMPLES["/v1/trifocal/check"]
                       ).status_code == 200
    assert seen == [True]


def test_the_transfer_echo_pauses_as_its_route(make_client: MakeClient,
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    calls: list[int] = []
    real = collector.paused_gc

    def counting() -> Any:
        calls.append(1)
        return real()

    monkeypatch.setattr(collector, "paused_gc", counting)
    client = make_client(benchmark_routes=True)
    echo = "/v1/_baseline/echo-transfer-lines"
    many = _many("/v1/trifocal/transfer/lines")
    assert client.post(echo, json=many).status_code == 200
    assert client.post("/v1/trifocal/transfer/lines", json=many).status_code == 200
    assert len(calls) == 2


def test_collector_runs_again_after_answers_and_errors(client: TestClient) -> None:
    assert gc.isenabled()
    assert client.post(BATCH, json=EXAMPLES[BATCH]).status_code == 200
    assert gc.isenabled()
    assert client.post(BATCH, json={"tensors": [[[[1.0]]]]}).status_code == 422
    assert gc.isenabled()
    bad = client.post(BATCH, content=b"\x93NUMPY garbage",
                      headers={"content-type": "application/x-npy"})
    assert bad.status_code == 400
    assert gc.isenabled()


def test_overlapping_pauses_resume_only_at_the_last() -> None:
    first_in, release = threading.Event(), threading.Event()
    seen: list[bool] = []

    def hold() -> None:
        with paused_gc():
            first_in.set()
            release.wait(5)

    worker = threading.Thread(target=hold)
    worker.start()
    first_in.wait(5)
    with paused_gc():
        seen.append(gc.isenabled())
    seen.append(gc.isenabled())        # the other request still holds it
    release.set()
    worker.join(5)
    seen.append(gc.isenabled())
    assert seen == [False, False, True]


def test_an_exception_inside_resumes_the_collector() -> None:
    try:
        with paused_gc():
            raise RuntimeError("boom")
    except RuntimeError:
        pass
    assert gc.isenabled()


def test_requests_that_keep_overlapping_still_collect(monkeypatch: pytest.MonkeyPatch) -> None:
    """Past PAUSE_LIMIT_S of pause, a request that ends while others still hold the pause
    collects once, and the pause goes on until the last one ends."""
    collected: list[int] = []
    monkeypatch.setattr(collector.gc, "collect", lambda *a: collected.append(1) or 0)
    monkeypatch.setattr(collector, "PAUSE_LIMIT_S", 0.0)
    with paused_gc():
        with paused_gc():
            pass
        assert collected == [1]
        assert not gc.isenabled()
    assert gc.isenabled()
    assert collected == [1]        # the last one to end resumes the collector instead
