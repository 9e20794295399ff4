"""The hostile clients of issue 26's table, one function per row, against a live server.

Each ``row_N(port, pid)`` sends exactly what the row says to ``python -m app`` on 127.0.0.1
and returns what came back and what it cost: the answers' statuses and codes, the time, and
the worker's memory (VmRSS and VmHWM from /proc, in MiB) before and after. The tests
(tests/reliability/test_front.py) assert on these; bench/front_bench.py runs the same
functions against an older tree to have its "before". Every wait is bounded, everything
is on loopback.
"""

from __future__ import annotations

import io
import json
import socket
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

HOST = "127.0.0.1"
MIB = 1024 * 1024


# --------------------------------------------------------------------------- /proc

def _status(pid: int, key: str) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith(key + ":"):
            return int(line.split()[1]) / 1024
    return 0.0


def rss_mib(pid: int) -> float:
    return _status(pid, "VmRSS")


def cpu_s(pid: int) -> float:
    """User and system CPU time of ``pid`` (all its threads), in seconds."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    import os

    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def open_fds(pid: int) -> int:
    return len(list(Path(f"/proc/{pid}/fd").iterdir()))


class PeakRss:
    """The largest VmRSS of ``pid`` while the block runs (sampled every 10 ms)."""

    def __init__(self, pid: int) -> None:
        self.pid = pid
        self.peak = 0.0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        while not self._stop.is_set():
            self.peak = max(self.peak, rss_mib(self.pid))
            self._stop.wait(0.01)

    def __enter__(self) -> PeakRss:
        self.before = rss_mib(self.pid)
        self._thread.start()
        return self

    def __exit__(self, *exc: Any) -> None:
        self._stop.set()
        self._thread.join()
        self.peak = max(self.peak, rss_mib(self.pid))
        self.after = rss_mib(self.pid)


# --------------------------------------------------------------------------- raw HTTP

def exchange(port: int, data: bytes | Sequence[bytes], timeout: float = 30.0,
             pause: float = 0.0) -> tuple[bytes, float]:
    """Send ``data`` (parts with ``pause`` between them) on a new connection and read until
    the server closes or ``timeout``; (all bytes received, seconds from the last byte sent)."""
    parts = [data] if isinstance(data, bytes) else list(data)
    with socket.create_connection((HOST, port), timeout=timeout) as sock:
        try:
            for part in parts:
                sock.sendall(part)
                if pause:
                    time.sleep(pause)
        except OSError:
            pass                                # refused mid-body: read what was answered
        start = time.monotonic()
        parts_in: list[bytes] = []
        try:
            while True:
                chunk = sock.recv(1 << 20)
                if not chunk:
                    break
                parts_in.append(chunk)
        except OSError:
            pass
        return b"".join(parts_in), time.monotonic() - start


def post_head(path: str, length: int | None, ctype: str = "application/json",
              extra: str = "") -> bytes:
    framing = (f"Content-Length: {length}\r\n" if length is not None
               else "Transfer-Encoding: chunked\r\n")
    return (f"POST {path} HTTP/1.1\r\nHost: t\r\nContent-Type: {ctype}\r\n{framing}{extra}"
            "\r\n").encode()


def post(port: int, path: str, body: bytes, ctype: str = "application/json",
         extra: str = "", timeout: float = 120.0) -> tuple[int, dict[str, str], bytes, float]:
    """One POST with Connection: close; (status, headers, body, seconds)."""
    start = time.monotonic()
    raw, _ = exchange(port, post_head(path, len(body), ctype, extra + "Connection: close\r\n")
                      + body, timeout)
    return (*parse(raw), time.monotonic() - start)


def parse(raw: bytes) -> tuple[int, dict[str, str], bytes]:
    if not raw.startswith(b"HTTP/"):
        return 0, {}, raw
    head, _, body = raw.partition(b"\r\n\r\n")
    lines = head.decode("latin-1").split("\r\n")
    headers = {}
    for line in lines[1:]:
        name, _, value = line.partition(":")
        headers[name.strip().lower()] = value.strip()
    return int(lines[0].split()[1]), headers, body


def code_of(body: bytes) -> str | None:
    try:
        code = json.loads(body).get("code")
        return None if code is None else str(code)
    except ValueError:
        return None


def responses_in(raw: bytes) -> int:
    """How many HTTP responses ``raw`` holds (status lines)."""
    import re

    return len(re.findall(rb"HTTP/1\.1 \d{3} ", raw))


def healthz_latency(port: int, during: Callable[[], Any], delay: float = 0.3
                    ) -> tuple[Any, float | None]:
    """Run ``during()``; ``delay`` s after it starts, time a GET /healthz on another
    connection. (its result, the probe's seconds or None if it failed)."""
    probe: list[float | None] = [None]

    def health() -> None:
        time.sleep(delay)
        start = time.monotonic()
        raw, _ = exchange(port, b"GET /healthz HTTP/1.1\r\nHost: t\r\nConnection: close\r\n\r\n",
                          timeout=120)
        if parse(raw)[0] == 200:
            probe[0] = time.monotonic() - start

    thread = threading.Thread(target=health)
    thread.start()
    result = during()
    thread.join(130)
    return result, probe[0]


# --------------------------------------------------------------------------- bodies

TENSOR = np.arange(27, dtype=float).reshape(3, 3, 3).tolist()


def npy_bytes(array: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    np.save(buffer, array, allow_pickle=False)
    return buffer.getvalue()


def string_tensors(n: int) -> bytes:
    """check/batch with ``n`` tensors whose 27 entries are strings (row 1: 13 MB at 100,000)."""
    one = json.dumps([[["x"] * 3] * 3] * 3, separators=(",", ":"))
    return b'{"tensors":[' + ",".join([one] * n).encode() + b"]}"


def string_lines(n: int) -> bytes:
    """transfer/lines with ``n`` lines of strings on each side."""
    line = '["a","b","c"]'
    lines = ",".join([line] * n)
    return (f'{{"tensor":{json.dumps(TENSOR)},"lines_j":[{lines}],"lines_k":[{lines}]}}'
            ).encode()


def lines_body(n: int) -> bytes:
    rng = np.random.default_rng(3)
    lj, lk = rng.normal(size=(2, n, 3)).tolist()
    return json.dumps({"tensor": TENSOR, "lines_j": lj, "lines_k": lk}).encode()


def tensors_json(n: int) -> bytes:
    t = np.random.default_rng(4).normal(size=(n, 3, 3, 3))
    return json.dumps({"tensors": t.tolist(), "distance": False}).encode()


# --------------------------------------------------------------------------- the rows

def row1(port: int, pid: int, n: int = 100_000, lines: int = 99_000) -> dict[str, Any]:
    """check/batch with ``n`` tensors of strings, /healthz meanwhile; transfer/lines with
    2.8 MB of strings."""
    body = string_tensors(n)
    with PeakRss(pid) as mem:
        (status, _, answer, seconds), probe = healthz_latency(
            port, lambda: post(port, "/v1/trifocal/check/batch", body))
    doc = json.loads(answer) if status else {}
    lines_raw = string_lines(lines)
    time.sleep(0.5)                  # back to its level first (the trim, once idle)
    with PeakRss(pid) as mem2:
        s2, _, a2, t2 = post(port, "/v1/trifocal/transfer/lines", lines_raw)
    time.sleep(0.5)                  # the worker trims once idle (app/runtime/worker.py)
    return {"body_mb": len(body) / 1e6, "status": status, "code": doc.get("code"),
            "listed": len(doc.get("errors") or []), "detail": str(doc.get("detail"))[:120],
            "seconds": seconds, "healthz_s": probe, "rss_before": mem.before,
            "rss_peak": mem.peak, "rss_after": mem.after, "rss_settled": rss_mib(pid),
            "lines_body_mb": len(lines_raw) / 1e6, "lines_status": s2, "lines_code": code_of(a2),
            "lines_seconds": t2, "lines_rss_peak": mem2.peak, "lines_rss_before": mem2.before}


def _chunked_over(path: str, total: int, ctype: str = "application/json") -> list[bytes]:
    chunk = b" " * MIB
    return [post_head(path, None, ctype)] + [b"%x\r\n%s\r\n" % (len(chunk), chunk)] * (
        total // MIB + 1)


def row2(port: int, pid: int, limit: int, uploads: int = 12) -> dict[str, Any]:
    """Chunked uploads just over ``limit`` to /v1/lines/join and check/batch, bodies that
    stall and clients that drop mid-upload; the worker's memory before and after."""
    before = rss_mib(pid)
    statuses: list[int] = []
    with PeakRss(pid) as mem:
        for i in range(uploads):
            path = "/v1/lines/join" if i % 2 else "/v1/trifocal/check/batch"
            raw, _ = exchange(port, _chunked_over(path, limit), timeout=30)
            statuses.append(parse(raw)[0])
        for _ in range(uploads // 2):           # dropped mid-upload
            with socket.create_connection((HOST, port), timeout=10) as sock:
                sock.sendall(post_head("/v1/trifocal/check/batch", None))
                for _ in range(4):
                    sock.sendall(b"%x\r\n%s\r\n" % (MIB, b" " * MIB))
    time.sleep(0.5)
    return {"statuses": statuses, "rss_before": before, "rss_peak": mem.peak,
            "rss_after": rss_mib(pid)}


def row3(port: int, pid: int, silent: int, wait_s: float) -> dict[str, Any]:
    """``silent`` connections that send nothing and as many that send half a request
    line; how many are closed by the server after ``wait_s``; a new client meanwhile."""
    fds_before = open_fds(pid)
    socks: list[socket.socket] = []
    for i in range(2 * silent):
        s = socket.create_connection((HOST, port), timeout=10)
        if i % 2:
            s.sendall(b"POST /v1/trifocal/ch")
        socks.append(s)
    time.sleep(0.2)
    answers: list[int] = []
    for s in socks:
        s.setblocking(False)
    fds_peak = open_fds(pid)
    deadline = time.monotonic() + wait_s
    closed: set[int] = set()
    busy = 0
    while time.monotonic() < deadline and len(closed) < len(socks):
        for i, s in enumerate(socks):
            if i in closed:
                continue
            try:
                data = s.recv(1 << 16)
            except BlockingIOError:
                continue
            except OSError:
                closed.add(i)
                continue
            if not data:
                closed.add(i)
            elif b" 503 " in data[:20]:
                busy += 1
                answers.append(503)
        time.sleep(0.05)
    for s in socks:
        s.close()
    time.sleep(0.3)
    raw, _ = exchange(port, b"GET /healthz HTTP/1.1\r\nHost: t\r\nConnection: close\r\n\r\n")
    return {"opened": len(socks), "closed_by_server": len(closed), "answered_503": busy,
            "fds_before": fds_before, "fds_peak": fds_peak, "fds_after": open_fds(pid),
            "healthz_after": parse(raw)[0]}


BATCH_ROUTES = ("/v1/trifocal/check/batch", "/v1/trifocal/transfer/lines",
                "/v1/trifocal/transfer/points", "/v1/epipolar/transfer")


def row4(port: int, pid: int, limit: int) -> dict[str, Any]:
    """A stalled body and a chunked body over the limit on each batch route."""
    out: dict[str, Any] = {}
    for path in BATCH_ROUTES:
        raw, waited = exchange(port, [post_head(path, 1000), b'{"tensor'], timeout=60)
        out[f"stalled {path}"] = (parse(raw)[0], code_of(parse(raw)[2]), round(waited, 2))
        raw, _ = exchange(port, _chunked_over(path, limit), timeout=60)
        out[f"over {path}"] = (parse(raw)[0], code_of(parse(raw)[2]))
    return out


def row5(port: int, pid: int, n: int = 100_001) -> dict[str, Any]:
    """60 MiB of empty arrays to /v1/lines/join; ``n`` tensors in JSON to check/batch; a
    /healthz meanwhile."""
    empty = b'{"a":[' + b"[]," * (20 * MIB) + b'[]],"b":[1,2,3,4]}'
    with PeakRss(pid) as mem:
        (s1, _, a1, t1), probe1 = healthz_latency(
            port, lambda: post(port, "/v1/lines/join", empty), delay=0.1)
    big = tensors_json(n)
    with PeakRss(pid) as mem2:
        (s2, _, a2, t2), probe2 = healthz_latency(
            port, lambda: post(port, "/v1/trifocal/check/batch", big), delay=0.3)
    return {"empty_mb": len(empty) / MIB, "empty_status": s1, "empty_code": code_of(a1),
            "empty_seconds": t1, "empty_healthz_s": probe1, "empty_rss_peak": mem.peak,
            "empty_rss_before": mem.before,
            "n": n, "n_body_mb": len(big) / MIB, "n_status": s2, "n_code": code_of(a2),
            "n_seconds": t2, "n_healthz_s": probe2, "n_rss_peak": mem2.peak,
            "n_rss_before": mem2.before}


def row6(port: int, pid: int, n: int = 40_000, retries: int = 6) -> dict[str, Any]:
    """check/batch with the distance of ``n`` tensors past the deadline, ``retries`` times;
    the CPU the worker spends after each answer, its memory at the end."""
    body = json.dumps({"tensors": np.random.default_rng(6).normal(size=(n, 3, 3, 3)).tolist()}
                      ).encode()
    before = rss_mib(pid)
    runs = []
    for _ in range(retries):
        status, _, answer, seconds = post(port, "/v1/trifocal/check/batch", body)
        at_answer = cpu_s(pid)
        time.sleep(1.0)
        runs.append({"status": status, "code": code_of(answer), "seconds": round(seconds, 2),
                     "cpu_after_answer_s": round(cpu_s(pid) - at_answer, 3),
                     "rss": rss_mib(pid)})
    return {"runs": runs, "rss_before": before, "rss_after": rss_mib(pid)}


def row7(port: int, pid: int) -> dict[str, Any]:
    """Content-Length and Transfer-Encoding together, a request smuggled after the body."""
    smuggle = (b"POST /v1/lines/join HTTP/1.1\r\nHost: t\r\nContent-Type: application/json\r\n"
               b"Content-Length: 4\r\nTransfer-Encoding: chunked\r\n\r\n"
               b"0\r\n\r\nGET /healthz HTTP/1.1\r\nHost: t\r\n\r\n")
    raw, waited = exchange(port, smuggle, timeout=10)
    status, headers, body = parse(raw)
    return {"status": status, "code": code_of(body), "responses": responses_in(raw),
            "closed_after_s": round(waited, 2), "connection": headers.get("connection"),
            "content_type": headers.get("content-type"), "nosniff": headers.get(
                "x-content-type-options")}


def row8(port: int, pid: int) -> dict[str, Any]:
    raw, _ = exchange(port, b"GET /healthz/ HTTP/1.1\r\nHost: evil.example\r\n"
                            b"Connection: close\r\n\r\n")
    status, headers, body = parse(raw)
    return {"status": status, "location": headers.get("location"), "code": code_of(body)}


def row9(port: int, pid: int, limit: int) -> dict[str, Any]:
    """With TRIFOCAL_MAX_BATCH_ITEMS=``limit`` above 100,000: JSON and .npy, under and over."""
    out: dict[str, Any] = {}
    for n in (limit - 1, limit + 1):
        s, _, a, t = post(port, "/v1/trifocal/transfer/lines", lines_body(n))
        out[f"json {n}"] = (s, code_of(a))
        rng = np.random.default_rng(9)
        body = npy_bytes(np.asarray(TENSOR, dtype=float)) + npy_bytes(rng.normal(size=(n, 2, 3)))
        s, _, a, t = post(port, "/v1/trifocal/transfer/lines", body, "application/x-npy")
        out[f"npy {n}"] = (s, code_of(a))
    return out


BAD_HEADERS = {
    "a call in the dict": b"{'descr': f(), 'fortran_order': False, 'shape': (1, 3, 3, 3), }",
    "a name for the shape": b"{'descr': '<f8', 'fortran_order': False, 'shape': x, }",
    "not a dict": b"[1, 2, 3]",
    "an unknown dtype": b"{'descr': 'zz9', 'fortran_order': False, 'shape': (1, 3, 3, 3), }",
    "a lambda": b"{'descr': (lambda: 0), 'fortran_order': False, 'shape': (1,), }",
}


def npy_with_header(text: bytes) -> bytes:
    header = text + b" " * ((64 - (10 + len(text) + 1) % 64) % 64) + b"\n"
    return b"\x93NUMPY\x01\x00" + len(header).to_bytes(2, "little") + header + b"\0" * 216


def row10(port: int, pid: int) -> dict[str, Any]:
    out = {}
    for name, text in BAD_HEADERS.items():
        s, _, a, _ = post(port, "/v1/trifocal/check/batch", npy_with_header(text),
                          "application/x-npy")
        out[name] = (s, code_of(a), json.loads(a).get("detail") if a[:1] == b"{" else a[:200])
    return out


def row11(port: int, pid: int, origin_allowed: str | None) -> dict[str, Any]:
    """The server's own 400s, a CORS refusal, Range errors on the docs' assets."""
    out = {}
    cases = {
        "bad request line": b"GARBAGE\r\n\r\n",
        "bad header": b"GET /healthz HTTP/1.1\r\nHost: t\r\nBad Header: x\r\n\r\n",
        "bad chunk": post_head("/v1/lines/join", None) + b"zz\r\n",
        "range past the end": b"GET /docs/assets/swagger-ui.css HTTP/1.1\r\nHost: t\r\n"
                              b"Range: bytes=99999999-\r\nConnection: close\r\n\r\n",
        "malformed range": b"GET /docs/assets/swagger-ui.css HTTP/1.1\r\nHost: t\r\n"
                           b"Range: pages=1-2\r\nConnection: close\r\n\r\n",
    }
    if origin_allowed is not None:
        cases["CORS preflight refused"] = (
            b"OPTIONS /v1/lines/join HTTP/1.1\r\nHost: t\r\nOrigin: https://evil.example\r\n"
            b"Access-Control-Request-Method: POST\r\nConnection: close\r\n\r\n")
    for name, data in cases.items():
        raw, _ = exchange(port, data, timeout=10)
        status, headers, body = parse(raw)
        out[name] = (status, headers.get("content-type"), headers.get("x-content-type-options"),
                     code_of(body))
    return out


def row12(port: int, pid: int) -> dict[str, Any]:
    raw, _ = exchange(port, b"HEAD /healthz HTTP/1.1\r\nHost: t\r\nConnection: close\r\n\r\n")
    status, headers, body = parse(raw)
    return {"status": status, "body_bytes": len(body), "nosniff": headers.get(
        "x-content-type-options")}
