"""Issue 26's table, row by row, against ``python -m app`` in a subprocess on loopback: each
test sends exactly what its row says (bench/front_attacks.py) and asserts the answer, the
time it took and the worker's memory (from /proc). RELIABILITY.md has the figures before
and after."""

from __future__ import annotations

import json
import re
import socket
import time
from collections.abc import Iterator
from typing import Any

import pytest

from bench import front_attacks as attack
from bench.load.service import Service, running_service

MIB = 1024 * 1024
LIMIT = 64 * MIB                                   # the default TRIFOCAL_MAX_BODY_BYTES
KEEP_ALIVE_S = 1
FRONT_ENV = {"TRIFOCAL_HEAD_TIMEOUT_S": "1", "TRIFOCAL_BODY_TIMEOUT_S": "1",
             "TRIFOCAL_MAX_CONNECTIONS": "300", "TRIFOCAL_KEEP_ALIVE_S": str(KEEP_ALIVE_S)}
ORIGIN = "https://app.example"


@pytest.fixture(scope="module")
def front() -> Iterator[tuple[Service, int]]:
    """One worker with the default limits, short head and body timeouts and a cap of 300."""
    with running_service(1, env=FRONT_ENV) as service:
        yield service, service.worker_pids()[0]


@pytest.fixture(scope="module")
def short_deadline() -> Iterator[tuple[Service, int]]:
    with running_service(1, env={"TRIFOCAL_REQUEST_TIMEOUT_S": "0.3",
                                 "TRIFOCAL_CORS_ORIGINS": ORIGIN}) as service:
        yield service, service.worker_pids()[0]


def _no_traceback(service: Service) -> None:
    log = service.log_text(0)
    assert "Traceback" not in log and "Exception in ASGI" not in log, log[-3000:]


class TestRow1BatchOfStrings:
    def test_refused_fast_with_its_first_errors(self, front: tuple[Service, int]) -> None:
        service, pid = front
        got = attack.row1(service.port, pid)
        assert (got["status"], got["code"], got["listed"]) == (422, "invalid_input", 100)
        assert got["detail"].startswith("2700000 invalid values: body.tensors[0][0][0][0]")
        assert got["seconds"] < 10                      # before: 45-75 s
        assert got["healthz_s"] is not None and got["healthz_s"] < 2   # before: the whole time
        # what the parsed JSON holds, about as much per byte as a valid body (before: 5 GB)
        assert got["rss_peak"] - got["rss_before"] < 35 * got["body_mb"]
        assert got["rss_settled"] - got["rss_before"] < 24        # and it is given back
        assert (got["lines_status"], got["lines_code"]) == (422, "invalid_input")
        assert got["lines_seconds"] < 5                 # before: 8 s, 1.7 GB
        assert got["lines_rss_peak"] - got["lines_rss_before"] < 35 * got["lines_body_mb"]
        _no_traceback(service)


class TestRow2RefusedUploads:
    def test_refused_bodies_are_freed(self, front: tuple[Service, int]) -> None:
        service, pid = front
        first = attack.row2(service.port, pid, LIMIT)
        second = attack.row2(service.port, pid, LIMIT)
        assert set(first["statuses"]) == set(second["statuses"]) == {413}
        # 12 refused 64 MiB uploads and 6 dropped ones each time: the memory of every one is
        # given back when it ends (app/runtime/worker.py's trim, one malloc arena), so the worker
        # is back at its level (before: 45 uploads, +2.9 GB; then +39..63 MiB, the trim threshold
        # of each thread's arena); one body kept would be +64 MiB
        assert first["rss_after"] - first["rss_before"] < 16
        assert second["rss_after"] - first["rss_before"] < 16
        _no_traceback(service)


class TestRow3SilentConnections:
    @pytest.mark.slow
    def test_closed_and_capped(self, front: tuple[Service, int]) -> None:
        service, pid = front
        got = attack.row3(service.port, pid, silent=200, wait_s=6)
        assert got["closed_by_server"] == got["opened"] == 400       # before: 0 of 1,000
        assert got["answered_503"] >= 90                # the 100 past the cap of 300, less a few
        # (a refused connection is closed within a second of its 503: the descriptors held
        # stay near the cap however many come; before, every descriptor was used)
        assert got["fds_after"] <= got["fds_before"] + 2
        assert got["healthz_after"] == 200


class TestRow4StalledBodies:
    @pytest.mark.slow
    def test_408_and_413(self, front: tuple[Service, int]) -> None:
        service, pid = front
        got = attack.row4(service.port, pid, LIMIT)
        for path in attack.BATCH_ROUTES:
            status, code, waited = got[f"stalled {path}"]
            assert (status, code) == (408, "body_timeout")  # before: 500, 16 of 16
            assert 0.8 < waited < 3
            assert tuple(got[f"over {path}"]) == (413, "body_too_large")   # before: 500
        _no_traceback(service)


class TestRow5LargeJson:
    def test_not_parsed_on_the_event_loop(self, front: tuple[Service, int]) -> None:
        service, pid = front
        got = attack.row5(service.port, pid)
        # 60 MiB to a fixed-size route: refused from its Content-Length (before: 9.8 s, 2 GB)
        assert (got["empty_status"], got["empty_code"]) == (413, "body_too_large")
        assert got["empty_seconds"] < 1
        assert got["empty_rss_peak"] - got["empty_rss_before"] < 20
        # 100,001 tensors: counted as soon as parsed, in the thread pool (before: 3.1 s, loop
        # blocked)
        assert (got["n_status"], got["n_code"]) == (422, "too_many_items")
        assert got["n_seconds"] < 5, got
        assert got["n_healthz_s"] is not None and got["n_healthz_s"] < 3, got


class TestRow6PastTheDeadline:
    def test_work_stops_and_memory_returns(self, short_deadline: tuple[Service, int]) -> None:
        service, pid = short_deadline
        got = attack.row6(service.port, pid, retries=6)
        for run in got["runs"]:
            assert (run["status"], run["code"]) == (503, "deadline_exceeded")
            assert run["seconds"] < 1.5
            assert run["cpu_after_answer_s"] < 0.1     # before: 1.3-4.7 CPU-s after the 503
        # retries do not pile up: memory returns to the level of the first, warm request
        # after each (before: 68 -> 1,287 MiB; then +49..179 MiB over the six, kept by the
        # pool threads' malloc arenas; now +4..6 MiB; what the first one loads of the core
        # is kept, as a valid request's would be)
        assert got["rss_after"] - got["runs"][0]["rss"] < 12
        assert got["rss_after"] - got["rss_before"] < 40
        _no_traceback(service)


class TestRow7LengthWithChunked:
    def test_400_and_closed(self, front: tuple[Service, int]) -> None:
        got = attack.row7(front[0].port, front[1])
        assert (got["status"], got["code"]) == (400, "malformed_request")
        assert got["responses"] == 1                    # the smuggled GET is never answered
        assert got["connection"] == "close" and got["closed_after_s"] < 1
        assert got["content_type"] == "application/problem+json" and got["nosniff"] == "nosniff"


class TestRow8HostHeader:
    def test_no_redirect_from_it(self, front: tuple[Service, int]) -> None:
        got = attack.row8(front[0].port, front[1])
        assert got == {"status": 404, "location": None, "code": "not_found"}


class TestRow9BatchLimit:
    def test_one_limit_one_code(self) -> None:
        with running_service(1, env={"TRIFOCAL_MAX_BATCH_ITEMS": "150000"}) as service:
            got = attack.row9(service.port, service.worker_pids()[0], 150_000)
        assert got == {"json 149999": (200, None), "npy 149999": (200, None),
                       "json 150001": (422, "too_many_items"),
                       "npy 150001": (422, "too_many_items")}


class TestRow10NpyHeaders:
    def test_errors_are_words(self, front: tuple[Service, int]) -> None:
        got = attack.row10(front[0].port, front[1])
        assert set(got) == set(attack.BAD_HEADERS)
        for status, code, detail in got.values():
            assert (status, code) == (400, "malformed_npy")
            assert not re.search(r"object at 0x|<ast|<[a-z_.]+ object", detail), detail
            assert "'descr'" in detail and "'shape'" in detail


class TestRow11ServerRefusals:
    def test_every_answer_is_a_problem_with_the_headers(self, front: tuple[Service, int],
                                                        short_deadline: tuple[Service, int]
                                                        ) -> None:
        answers: dict[str, Any] = {
            **attack.row11(front[0].port, front[1], None),
            **attack.row11(short_deadline[0].port, short_deadline[1], ORIGIN)}
        assert "CORS preflight refused" in answers
        for name, (status, ctype, nosniff, code) in answers.items():
            assert status in (400, 416), name
            assert ctype == "application/problem+json", name
            assert nosniff == "nosniff", name
            assert code is not None, name


class TestRow12HeadHealthz:
    def test_200_without_a_body(self, front: tuple[Service, int]) -> None:
        got = attack.row12(front[0].port, front[1])
        assert got == {"status": 200, "body_bytes": 0, "nosniff": "nosniff"}


class TestH2cUpgrade:
    def test_the_request_keeps_its_body(self, front: tuple[Service, int]) -> None:
        # The JDK's HttpClient asks every first request over http:// to upgrade to h2c; llhttp
        # then drops the body (uvicorn#2722): the protocol ignores the Upgrade header.
        body = attack.lines_body(2)
        head = ("POST /v1/trifocal/transfer/lines HTTP/1.1\r\nHost: t\r\n"
                "Connection: Upgrade, HTTP2-Settings\r\nUpgrade: h2c\r\n"
                "HTTP2-Settings: AAMAAABkAAQ\r\n"
                f"Content-Type: application/json\r\nContent-Length: {len(body)}\r\n"
                "Connection: close\r\n\r\n").encode()
        raw, _ = attack.exchange(front[0].port, head + body, timeout=10)
        status, headers, answer = attack.parse(raw)
        assert status == 200, answer
        assert len(json.loads(answer)["lines_i"]) == 2


def _read_answer(sock: socket.socket) -> bytes:
    """One answer's bytes off ``sock``: its head, then Content-Length bytes of body (none
    after a 1xx)."""
    raw = b""
    while b"\r\n\r\n" not in raw:
        chunk = sock.recv(65536)
        assert chunk, raw
        raw += chunk
    head = raw.partition(b"\r\n\r\n")[0]
    declared = re.search(rb"(?im)^content-length: *(\d+)", head)
    length = int(declared.group(1)) if declared else 0
    while len(raw) < len(head) + 4 + length:
        chunk = sock.recv(65536)
        assert chunk, raw
        raw += chunk
    return raw


class TestKeepAlive:
    """The sweeper closes a connection idle for TRIFOCAL_KEEP_ALIVE_S after its last answer,
    and only then (app.runtime.protocol: no timer per answer)."""

    def test_idle_connection_closed_after_its_timeout(self, front: tuple[Service, int]) -> None:
        request = b"GET /healthz HTTP/1.1\r\nHost: t\r\n\r\n"
        raw, elapsed = attack.exchange(front[0].port, request * 2, timeout=10)  # pipelined
        assert raw.count(b"HTTP/1.1 200 OK\r\n") == 2
        assert raw.count(b'{"status":"ok"}') == 2
        assert KEEP_ALIVE_S <= elapsed < KEEP_ALIVE_S + 1    # swept every 0.25 s

    def test_a_connection_in_use_is_kept(self, front: tuple[Service, int]) -> None:
        request = b"GET /healthz HTTP/1.1\r\nHost: t\r\n\r\n"
        with socket.create_connection((attack.HOST, front[0].port), timeout=10) as sock:
            start = time.monotonic()
            for _ in range(4):                                # 4 x 0.6 s, past the timeout
                sock.sendall(request)
                assert _read_answer(sock).startswith(b"HTTP/1.1 200")
                time.sleep(0.6)
            assert time.monotonic() - start > 2 * KEEP_ALIVE_S


class TestOneWritePerAnswer:
    """An answer's head goes out with its body (app.runtime.protocol._HeadWithBody); what
    uvicorn writes before the head, a 100 Continue, is not held back."""

    def test_continue_then_the_answer(self, front: tuple[Service, int]) -> None:
        body = attack.lines_body(2)
        head = ("POST /v1/trifocal/transfer/lines HTTP/1.1\r\nHost: t\r\n"
                "Expect: 100-continue\r\nContent-Type: application/json\r\n"
                f"Content-Length: {len(body)}\r\n\r\n").encode()
        with socket.create_connection((attack.HOST, front[0].port), timeout=10) as sock:
            sock.sendall(head)
            assert _read_answer(sock) == b"HTTP/1.1 100 Continue\r\n\r\n"
            sock.sendall(body)
            raw = _read_answer(sock)
        status, headers, answer = attack.parse(raw)
        assert status == 200, answer
        assert headers["x-content-type-options"] == "nosniff"
        assert int(headers["content-length"]) == len(answer)
        assert len(json.loads(answer)["lines_i"]) == 2
