"""The compute deadline, in process: a 503 problem on time, and the app goes on serving."""

from __future__ import annotations

import threading
import time
from typing import Any

import numpy as np
import pytest

from app import geometry
from tests.api.api_examples import EXAMPLES
from tests.api.conftest import MakeClient
from tests.api.problems import problem


def test_core_deadline_gives_503(make_client: MakeClient) -> None:
    # The core checks the deadline itself (check_tensors' `deadline`).
    client = make_client(request_timeout_s=0.05)
    tensors = np.random.default_rng(5).normal(size=(3000, 3, 3, 3)).tolist()
    start = time.monotonic()
    r = client.post("/v1/trifocal/check/batch", json={"tensors": tensors})
    problem(r, 503, "deadline_exceeded")
    assert time.monotonic() - start < 2.5
    assert client.get("/healthz").status_code == 200


def test_a_computation_that_ignores_the_deadline_still_gets_503(
    make_client: MakeClient, monkeypatch: pytest.MonkeyPatch
) -> None:
    release = threading.Event()
    original = geometry.analyze_camera
    answered_at: list[float] = []

    def stuck(camera: Any) -> Any:
        release.wait(10)
        return original(camera)

    monkeypatch.setattr(geometry, "analyze_camera", stuck)
    client = make_client(request_timeout_s=0.2)

    sent: list[dict[str, Any]] = []
    app = client.app

    async def call() -> None:
        # Drive the ASGI app directly to see when the 503 is sent, before the thread ends.
        body = b'{"camera": [[1,0,0,1],[0,1,0,1],[0,0,1,0]]}'
        messages = [{"type": "http.request", "body": body, "more_body": False}]

        async def receive() -> dict[str, Any]:
            return messages.pop(0) if messages else {"type": "http.disconnect"}

        async def send(message: dict[str, Any]) -> None:
            if message["type"] == "http.response.start":
                answered_at.append(time.monotonic())
            sent.append(message)
            if message["type"] == "http.response.body" and not message.get("more_body"):
                release.set()  # the client has its answer: let the thread finish

        scope = {"type": "http", "asgi": {"version": "3.0"}, "http_version": "1.1",
                 "method": "POST", "scheme": "http", "path": "/v1/cameras/analyze",
                 "raw_path": b"/v1/cameras/analyze", "query_string": b"", "root_path": "",
                 "headers": [(b"content-type", b"application/json"),
                             (b"content-length", str(len(body)).encode())],
                 "client": ("127.0.0.1", 1), "server": ("testserver", 80), "state": {}}
        await app(scope, receive, send)

    import anyio

    start = time.monotonic()
    anyio.run(call)
    assert sent[0]["status"] == 503
    assert answered_at[0] - start < 1.0
    assert b"deadline_exceeded" in sent[1]["body"]
    assert len([m for m in sent if m["type"] == "http.response.start"]) == 1
    monkeypatch.setattr(geometry, "analyze_camera", original)
    assert client.post("/v1/cameras/analyze",
                       json=EXAMPLES["/v1/cameras/analyze"]).status_code == 200
