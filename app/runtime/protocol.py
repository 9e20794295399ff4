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

Each timer is one ``call_later`` armed and cancelled by the parser's callbacks: a request
that needs no protection pays two timer handles. The app's own limits (body size, encoding,
the request deadline) are where the body is read and the work done (app.middleware,
app.routers._bulk, the geometry core), so that they hold under any ASGI server.

An ``Upgrade`` header other than websocket (the JDK's HttpClient asks for h2c on every first
request over http://) is renamed before the parser sees it: llhttp treats any upgrade as
a request without body (uvicorn#2722), and the service speaks only HTTP/1.1.
"""

from __future__ import annotations

import asyncio
import re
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
        self._head_timer: asyncio.TimerHandle | None = None
        self._body_timer: asyncio.TimerHandle | None = None
        self._in_head = False          # between a request's first byte (or the connection's
        self._begun = False            # opening) and its complete head; whether a byte came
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
            self._head_timer = self.loop.call_later(1.0, transport.close)
            return
        super().connection_made(transport)
        self._in_head = True
        self._head_timer = self.loop.call_later(self.head_timeout_s, self._head_expired)

    def connection_lost(self, exc: Exception | None) -> None:
        self._cancel_timers()
        if self._refused:                # refused in connection_made: uvicorn never saw it
            return
        super().connection_lost(exc)

    def _cancel_timers(self) -> None:
        if self._head_timer is not None:
            self._head_timer.cancel()
            self._head_timer = None
        if self._body_timer is not None:
            self._body_timer.cancel()
            self._body_timer = None

    def data_received(self, data: bytes) -> None:
        if self._refused:
            return
        if b"pgrade" in data or b"PGRADE" in data:
            data = _UPGRADE.sub(b"Ignored", data)
        super().data_received(data)

    # --- the head ---------------------------------------------------------------------
    def on_message_begin(self) -> None:
        super().on_message_begin()
        self._in_head = self._begun = True
        if self._head_timer is None:
            self._head_timer = self.loop.call_later(self.head_timeout_s, self._head_expired)

    def on_headers_complete(self) -> None:
        self._in_head = self._begun = False
        if self._head_timer is not None:
            self._head_timer.cancel()
            self._head_timer = None
        super().on_headers_complete()
        # A body may follow; when none does, llhttp calls on_message_complete at once.
        self._body_timer = self.loop.call_later(self.body_timeout_s, self._body_expired)

    def on_message_complete(self) -> None:
        if self._body_timer is not None:
            self._body_timer.cancel()
            self._body_timer = None
        super().on_message_complete()

    def _head_expired(self) -> None:
        self._head_timer = None
        if self.transport.is_closing():
            return
        cycle = self.cycle
        if cycle is not None and not cycle.response_complete:
            # a request is being served (a pipelined head comes after it): look again later
            self._head_timer = self.loop.call_later(self.head_timeout_s, self._head_expired)
            return
        if self._in_head and self._begun:
            self.transport.write(problem_bytes(
                "head_timeout",
                f"The request head did not arrive within {self.head_timeout_s:g} s."))
        self.transport.close()

    def _body_expired(self) -> None:
        self._body_timer = None
        cycle = self.cycle
        if cycle is None or self.transport.is_closing() or not cycle.more_body:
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
