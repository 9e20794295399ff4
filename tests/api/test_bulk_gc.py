"""check/batch holds off the cyclic collector while it works, and always resumes it."""

from __future__ import annotations

import gc
import threading

from fastapi.testclient import TestClient

from app.routers._bulk import paused_gc
from tests.api.api_examples import EXAMPLES

BATCH = "/v1/trifocal/check/batch"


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
