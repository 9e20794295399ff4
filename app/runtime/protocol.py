"""The service's HTTP/1.1 protocol: uvicorn's httptools protocol with the front's timeouts.

uvicorn closes an idle keep-alive connection, but it has no limit on the time a client takes
to send a request's head or its body, nor on how many connections a worker holds: a client
that opens connections and sends nothing, or half a request line, or a body that never ends,
keeps a descriptor and its buffers for ever (measured before: 0 of 1,000 silent connections
closed after 30 s; 20,200 used up the worker's descriptors). Here, per connection:

- the head (request line and headers) must be complete within ``head_timeout_s`` of the
  connection's opening or of the first byte of a new request, else the connection is closed
  (with a 408 problem when part of a head came);
- the body must be complete within ``body_timeout_s`` of the end of its head, else a 408
  problem is sent and the connection closed; the app sees a disconnect;
- past ``max_connections`` open connections, a new one is answered 503 and closed at once,
  before its request is read, so that the worker never runs out of descriptors (uvicorn's
  ``limit_concurrency`` answers 503 too, but only once the request head has been read);
- the parser's own refusals (a malformed request line, Content-Length together with
  Transfer-Encoding, RFC 9112 §6.3) are problem+json with the security headers, and close.

The parser's callbacks only note the phase of the connection and when it began; one timer
per worker looks at every connection every SWEEP_S (0.25 s) and ends what is late, so that
a request that needs no protection pays a few attribute stores. A timeout therefore ends
within SWEEP_S after its value. The same sweeper closes a keep-alive connection idle for
uvicorn's ``timeout_keep_alive`` after its last answer (uvicorn arms a timer after every
answer and cancels it at the next request). The app's own limits (body size, encoding, the request
deadline) are where the body is read and the work done (app.middleware, app.routers._bulk,
the geometry core), so that they hold under any ASGI server.

A response's head is written together with the first part of its body, in one write
(``_HeadWithBody``): uvicorn writes them apart, two sends and two segments on the wire for
every answer, and the second send was a fifth of the server's CPU on a small answer
(py-spy on a 1-worker server under hey). Heads of bodies too large to copy are still sent
first.

An ``Upgrade`` header other than websocket (the JDK's HttpClient asks for h2c on every first
request over http://) is renamed before the parser sees it: llhttp treats any upgrade as
a request without body (uvicorn#2722), and the service speaks only HTTP/1.1.
"""

from __future__ import annotations

import asyncio
import re
from collections.abc import Callable
from http import HTTPStatus
from typing import Any

from uvicorn.protocols.http.httptools_impl import HttpToolsProtocol

from api_schemas import PROBLEM_MEDIA_TYPE
from app.errors import problem_body
from app.settings import Settings, get_settings

# Every answer of the service carries these (app.middleware.SecurityHeadersMiddleware adds
# them to the app's answers; the protocol writes its own).
SECURITY_HEADERS = ((b"x-content-type-options", b"nosniff"),)
_UPGRADE = re.compile(rb"(?im)^upgrade(?=[ \t]*:)")


def problem_bytes(code: str, detail: str, extra: tuple[tuple[bytes, bytes], ...] = ()) -> bytes:
    """A whole HTTP/1.1 problem+json answer that closes the connection."""
    status, body = problem_body(code, detail)
    head = [b"HTTP/1.1 %d %s\r\n" % (status, HTTPStatus(status).phrase.encode()),
            b"content-type: " + PROBLEM_MEDIA_TYPE.encode() + b"\r\n",
            b"content-length: %d\r\n" % len(body), b"connection: close\r\n"]
    head += [name + b": " + value + b"\r\n" for name, value in (*SECURITY_HEADERS, *extra)]
    return b"".join(head) + b"\r\n" + body


# How often each worker looks at its connections' heads and bodies: a timeout fires between
# its value and its value plus this.
SWEEP_S = 0.25


class _Sweeper:
    """One timer per event loop that looks at every connection every SWEEP_S: a request
    then costs a few attribute stores (``_phase``, ``_since``: the loop's clock) instead of
    timers armed and cancelled (measured: two ``call_later`` and two cancels per request
    cost about a tenth of a bare echo request's CPU)."""

    def __init__(self, loop: asyncio.AbstractEventLoop, connections: set[Any]) -> None:
        self.loop = loop
        self.connections = connections
        self.now = loop.time()
        loop.call_later(SWEEP_S, self.sweep)

    def sweep(self) -> None:
        self.now = now = self.loop.time()
        for protocol in list(self.connections):
            if isinstance(protocol, FrontProtocol) and protocol._phase:
                protocol._look(now)
        self.loop.call_later(SWEEP_S, self.sweep)


_sweepers: dict[int, _Sweeper] = {}

# A first body part up to this size is joined to its head for one write; a larger one is not
# copied (the head goes first).
JOIN_BYTES = 1 << 16


class _HeadWithBody:
    """The transport as one response's cycle sees it: the head it writes is held back and
    written with the first part of the body (or when the response ends or the connection
    closes without one: a HEAD request, an empty answer)."""

    __slots__ = ("transport", "cycle", "head", "head_seen", "on_response")

    def __init__(self, transport: asyncio.Transport, cycle: Any,
                 on_response: Callable[[], None]) -> None:
        self.transport = transport
        self.cycle = cycle
        self.head = b""
        self.head_seen = False
        self.on_response = on_response

    def write(self, data: bytes) -> None:
        head = self.head
        if head:
            self.head = b""
            if len(data) <= JOIN_BYTES:
                self.transport.write(head + data)
                return
            self.transport.write(head)
        elif not self.head_seen and self.cycle.response_started:
            # the head (uvicorn's first write once the response has started; a
            # "100 Continue" is written before it starts)
            self.head_seen = True
            self.head = data
            return
        self.transport.write(data)

    def flush(self) -> None:
        head = self.head
        if head:
            self.head = b""
            self.transport.write(head)

    def complete(self) -> None:
        """The cycle's ``on_response``: its answer is complete."""
        self.flush()                     # a head without a body part (HEAD, empty answers)
        self.on_response()

    def is_closing(self) -> bool:
        return self.transport.is_closing()

    def close(self) -> None:
        self.flush()
        self.transport.close()

_IDLE, _HEAD, _BODY, _KEEP = 0, 1, 2, 3


class FrontProtocol(HttpToolsProtocol):
    """uvicorn's HttpToolsProtocol with head and body timeouts, a connection cap and
    problem+json refusals (module docstring)."""

    settings: Settings | None = None     # None: the TRIFOCAL_* environment, on first use

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        s = type(self).settings or get_settings()
        self.head_timeout_s = s.head_timeout_s
        self.body_timeout_s = s.body_timeout_s
        self.max_connections = s.max_connections
        sweeper = _sweepers.get(id(self.loop))
        if sweeper is None or sweeper.loop is not self.loop:
            sweeper = _sweepers[id(self.loop)] = _Sweeper(self.loop, self.connections)
        self._sweeper = sweeper
        # _HEAD from the connection's opening or a request's first byte to its complete
        # head, _BODY from there to the body's end, since the sweeper's time _since
        self._phase = _IDLE
        self._since = 0.0
        self._begun = False              # whether a byte of the head came
        self._refused = False

    # --- connections ------------------------------------------------------------------
    def connection_made(self, transport: asyncio.Transport) -> None:  # type: ignore[override]
        if len(self.connections) >= self.max_connections:
            # Answered before its request is read; the write side is shut so the client reads
            # the 503, what it sends meanwhile is discarded (closing with unread data would
            # reset the connection and lose the answer), and it is closed within a second.
            self._refused = True
            self.transport = transport
            transport.write(_BUSY)
            if transport.can_write_eof():
                transport.write_eof()
            self.loop.call_later(1.0, transport.close)
            return
        super().connection_made(transport)
        self._phase, self._since = _HEAD, self.loop.time()

    def connection_lost(self, exc: Exception | None) -> None:
        self._phase = _IDLE
        if self._refused:                # refused in connection_made: uvicorn never saw it
            return
        super().connection_lost(exc)

    def data_received(self, data: bytes) -> None:
        if self._refused:
            return
        if b"pgrade" in data or b"PGRADE" in data:
            data = _UPGRADE.sub(b"Ignored", data)
        super().data_received(data)

    # --- the head and the body ----------------------------------------------------------
    def on_message_begin(self) -> None:
        super().on_message_begin()
        self._begun = True
        if self._phase != _HEAD:         # (from the connection's opening it already is)
            self._phase, self._since = _HEAD, self.loop.time()

    def on_headers_complete(self) -> None:
        # A body may follow; when none does, llhttp calls on_message_complete at once.
        self._phase, self._since, self._begun = _BODY, self.loop.time(), False
        before = self.cycle
        super().on_headers_complete()
        cycle = self.cycle
        if cycle is not before and cycle is not None:
            writer = _HeadWithBody(self.transport, cycle, cycle.on_response)
            cycle.transport = writer  # type: ignore[assignment]
            cycle.on_response = writer.complete

    def on_message_complete(self) -> None:
        cycle = self.cycle
        if cycle is not None and cycle.response_complete:
            # answered before its body ended (a refusal): idle from now on
            self._phase, self._since = _KEEP, self.loop.time()
        else:
            self._phase = _IDLE
        super().on_message_complete()

    def on_response_complete(self) -> None:
        """uvicorn's, with the keep-alive timeout left to the sweeper: an idle connection is
        closed ``timeout_keep_alive`` after its last answer, without a timer armed after every
        answer and cancelled by the next request (2.6 us a request by micro-benchmark)."""
        self.server_state.total_requests += 1
        if self.transport.is_closing():
            return
        self.flow.resume_reading()
        if self.pipeline:
            cycle, app = self.pipeline.pop()
            self._start_asgi_task(cycle, app)
        elif self._phase == _IDLE:       # (else its body is still coming, and timed)
            self._phase, self._since = _KEEP, self.loop.time()

    def _look(self, now: float) -> None:
        """Called by the sweeper: end a head or a body that is late."""
        if self.transport.is_closing():
            self._phase = _IDLE
        elif self._phase == _HEAD and now - self._since >= self.head_timeout_s:
            self._head_expired()
        elif self._phase == _BODY and now - self._since >= self.body_timeout_s:
            self._body_expired()
        elif self._phase == _KEEP and now - self._since >= self.timeout_keep_alive:
            self._phase = _IDLE
            self.transport.close()

    def _head_expired(self) -> None:
        cycle = self.cycle
        if cycle is not None and not cycle.response_complete:
            return                       # a request is being served; its head comes after
        if self._begun:
            self.transport.write(problem_bytes(
                "head_timeout",
                f"The request head did not arrive within {self.head_timeout_s:g} s."))
        self._phase = _IDLE
        self.transport.close()

    def _body_expired(self) -> None:
        self._phase = _IDLE
        cycle = self.cycle
        if cycle is None or not cycle.more_body:
            return
        if cycle.response_complete:      # answered before its body ended (a refusal)
            self.transport.close()
            return
        if not cycle.response_started:
            self.transport.write(problem_bytes(
                "body_timeout",
                f"The request body did not arrive within {self.body_timeout_s:g} s."))
        self._drop(cycle)

    def _drop(self, cycle: Any) -> None:
        """End the request: the app sees a disconnect, its answer goes nowhere, what was
        buffered of the body is freed, the connection is closed."""
        cycle.body = bytearray()
        cycle.disconnected = True
        cycle.keep_alive = False
        cycle.message_event.set()
        self.transport.close()

    # --- the parser's refusals ----------------------------------------------------------
    def send_400_response(self, msg: str) -> None:
        self.transport.write(problem_bytes(
            "malformed_request",
            "The request is not valid HTTP/1.1 (request line, headers, chunked framing, or "
            "Content-Length together with Transfer-Encoding)."))
        self.transport.close()


_BUSY = problem_bytes(
    "too_many_connections",
    "This worker holds the most connections it takes (TRIFOCAL_MAX_CONNECTIONS); retry later.",
    ((b"retry-after", b"1"),))
