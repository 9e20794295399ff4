"""Against a live uvicorn on loopback (``python -m app``): routes, headers, limits, stalls."""

from __future__ import annotations

import io
import json
import socket
import threading
import time
from collections.abc import Sequence
from typing import Any

import httpx
import numpy as np
import pytest

from tests.api.api_examples import EXAMPLES, GEOMETRY_PATHS
from tests.api.conftest import API_KEY, ORIGIN, LiveServer
from tests.api.problems import problem


def raw_exchange(server: LiveServer, head: bytes, body_parts: Sequence[bytes] = (),
                 timeout: float = 10) -> tuple[bytes, float]:
    """Send ``head`` and ``body_parts`` on one socket; return all that comes back, and when."""
    with socket.create_connection((server.host, server.port), timeout=timeout) as sock:
        sock.sendall(head)
        for part in body_parts:
            sock.sendall(part)
        start = time.monotonic()
        data = b""
        while True:
            chunk = sock.recv(65536)
            if not chunk:
                break
            data += chunk
        return data, time.monotonic() - start


def status_of(response: bytes) -> int:
    return int(response.split(b" ", 2)[1])


def body_of(response: bytes) -> dict[str, Any]:
    out: dict[str, Any] = json.loads(response.split(b"\r\n\r\n", 1)[1])
    return out


class TestLiveServer:
    """The service run by uvicorn on loopback."""

    @pytest.mark.parametrize("path", GEOMETRY_PATHS)
    def test_every_route_live_equals_in_process(self, live: LiveServer, client: Any,
                                                path: str) -> None:
        with live.client() as http:
            r = http.post(path, json=EXAMPLES[path])
        assert r.status_code == 200, r.text
        assert r.content == client.post(path, json=EXAMPLES[path]).content

    def test_healthz_live_headers(self, live: LiveServer) -> None:
        r = httpx.get(live.url + "/healthz")
        assert r.json() == {"status": "ok"}
        assert r.headers["x-content-type-options"] == "nosniff"
        assert "server" not in r.headers
        assert "date" in r.headers

    def test_errors_live_are_problems(self, live: LiveServer) -> None:
        with live.client() as http:
            problem(http.get("/v1/nope"), 404, "not_found")
            problem(http.get("/v1/trifocal/check"), 405, "method_not_allowed")
            problem(http.post("/v1/cameras/analyze", content=b"{", headers={
                "content-type": "application/json"}), 400, "malformed_json")
            r = http.post("/v1/cameras/analyze", content=b'{"camera": [[NaN, 0, 0, 0]]}',
                          headers={"content-type": "application/json"})
            problem(r, 422, "invalid_input")
            assert "server" not in r.headers

    def test_declared_oversized_body_is_refused_before_it_is_sent(self, live: LiveServer) -> None:
        # Headers only: the server must answer 413 without waiting for a byte of the body.
        head = (b"POST /v1/cameras/analyze HTTP/1.1\r\nHost: t\r\n"
                b"Content-Type: application/json\r\n"
                b"Content-Length: 5000000\r\n\r\n")
        response, elapsed = raw_exchange(live, head)
        assert status_of(response) == 413
        assert body_of(response)["code"] == "body_too_large"
        assert elapsed < 0.9  # well before the 1 s body timeout

    def test_chunked_oversized_body_is_refused_while_reading(self, live: LiveServer) -> None:
        head = (b"POST /v1/cameras/analyze HTTP/1.1\r\nHost: t\r\n"
                b"Content-Type: application/json\r\n"
                b"Transfer-Encoding: chunked\r\n\r\n")
        chunk = b"%x\r\n%s\r\n" % (100_000, b" " * 100_000)
        # 10 chunks reach the 1,000,000-byte limit and 10 more bytes pass it; the body is never
        # finished. (Nothing more is sent: uvicorn closes at once after the 413, and bytes left
        # unread would turn that close into a reset that can swallow the response.)
        response, elapsed = raw_exchange(live, head,
                                         [chunk] * 10 + [b"a\r\n" + b" " * 10 + b"\r\n"])
        assert status_of(response) == 413
        assert body_of(response)["code"] == "body_too_large"
        assert elapsed < 0.9

    def test_stalled_body_gets_408_and_does_not_block_others(self, live: LiveServer) -> None:
        head = (b"POST /v1/cameras/analyze HTTP/1.1\r\nHost: t\r\n"
                b"Content-Type: application/json\r\n"
                b"Content-Length: 100\r\n\r\n")
        results: dict[str, Any] = {}

        def stall() -> None:
            results["stalled"] = raw_exchange(live, head, [b'{"camera": '])

        thread = threading.Thread(target=stall)
        thread.start()
        time.sleep(0.2)
        with live.client() as http:
            start = time.monotonic()
            for path in ("/v1/cameras/analyze", "/v1/trifocal/check"):
                assert http.post(path, json=EXAMPLES[path]).status_code == 200
            assert time.monotonic() - start < 0.8  # answered while the other body is stalled
        thread.join(10)
        response, elapsed = results["stalled"]
        assert status_of(response) == 408
        assert body_of(response)["code"] == "body_timeout"
        assert b"connection: close" in response.lower()
        assert 0.5 < elapsed < 3

    def test_idle_keep_alive_connection_is_closed(self, live: LiveServer) -> None:
        request = b"GET /healthz HTTP/1.1\r\nHost: t\r\n\r\n"
        with socket.create_connection((live.host, live.port), timeout=10) as sock:
            sock.sendall(request)
            first = b""
            while not first.endswith(b'{"status":"ok"}'):
                first += sock.recv(65536)
            assert status_of(first) == 200
            start = time.monotonic()
            assert sock.recv(65536) == b""  # closed by the server after TRIFOCAL_KEEP_ALIVE_S
            assert time.monotonic() - start < 3

    def test_live_api_key_cors_and_deadline(self, live_locked: LiveServer) -> None:
        path = "/v1/cameras/analyze"
        with live_locked.client() as http:
            r = http.post(path, json=EXAMPLES[path])
            problem(r, 401, "unauthorized")
            assert r.headers["www-authenticate"].startswith("Bearer")
            assert http.get("/healthz").status_code == 200
            ok = http.post(path, json=EXAMPLES[path], headers={"Authorization": f"Bearer {API_KEY}",
                                                                "Origin": ORIGIN})
            assert ok.status_code == 200
            assert ok.headers["access-control-allow-origin"] == ORIGIN
            # 0.3 s deadline: a batch that takes seconds (100,000 random tensors, each restarted
            # from the grid: about 17 us apiece, 1.7 s) gets a 503 on time. In npy, so that the
            # request itself costs little (21.6 MB, parsed in milliseconds).
            body = io.BytesIO()
            np.save(body, np.random.default_rng(9).normal(size=(100_000, 3, 3, 3)))
            start = time.monotonic()
            slow = http.post("/v1/trifocal/check/batch", content=body.getvalue(),
                             headers={"X-API-Key": API_KEY, "Content-Type": "application/x-npy"})
            problem(slow, 503, "deadline_exceeded")
            assert time.monotonic() - start < 3
            again = http.post(path, json=EXAMPLES[path], headers={"X-API-Key": API_KEY})
            assert again.status_code == 200
