"""Pure ASGI middlewares: security headers, API key, body limits, compute deadline.

Pure ASGI (not BaseHTTPMiddleware) so that a request costs one function call per layer
and the body is never buffered by a middleware. Each layer answers its own errors as
problem+json through ``app.errors.problem_body``.
"""

from __future__ import annotations

import hmac
import time
from collections.abc import Iterable
from contextvars import ContextVar

import anyio
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from api_schemas import PROBLEM_MEDIA_TYPE

from .errors import DEADLINE_DETAIL, problem_body

# time.monotonic() value after which the current request's computation should stop;
# routers pass it to the geometry core's ``deadline`` keyword.
REQUEST_DEADLINE: ContextVar[float | None] = ContextVar("request_deadline", default=None)


def current_deadline() -> float | None:
    return REQUEST_DEADLINE.get()


async def send_problem(
    send: Send, code: str, detail: str, headers: Iterable[tuple[bytes, bytes]] = ()
) -> None:
    status, body = problem_body(code, detail)
    await send(
        {
            "type": "http.response.start",
            "status": status,
            "headers": [
                (b"content-type", PROBLEM_MEDIA_TYPE.encode()),
                (b"content-length", str(len(body)).encode()),
                *headers,
            ],
        }
    )
    await send({"type": "http.response.body", "body": body})


_CLOSE = ((b"connection", b"close"),)


class SecurityHeadersMiddleware:
    """Adds ``X-Content-Type-Options: nosniff`` and drops any ``Server`` header.

    Installed outermost (see ``app.main``), so that it covers every response, 500s included.
    """

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return

        async def send_with_headers(message: Message) -> None:
            if message["type"] == "http.response.start":
                headers = [(k, v) for k, v in message.get("headers", ()) if k.lower() != b"server"]
                headers.append((b"x-content-type-options", b"nosniff"))
                message = {**message, "headers": headers}
            await send(message)

        await self.app(scope, receive, send_with_headers)


class ApiKeyMiddleware:
    """Requires ``Authorization: Bearer <key>`` or ``X-API-Key: <key>`` off the public paths.

    Public: ``/healthz`` (for probes), and the documentation (``/docs``, its assets and
    ``/openapi.json``), which describe the API but serve no data; /docs then takes the key
    through its Authorize button.
    """

    def __init__(self, app: ASGIApp, key: str, public_paths: Iterable[str],
                 public_prefixes: Iterable[str] = ()) -> None:
        self.app = app
        self.key = key.encode()
        self.public_paths = frozenset(public_paths)
        self.public_prefixes = tuple(public_prefixes)

    def _presented(self, scope: Scope) -> bytes | None:
        for name, value in scope["headers"]:
            if name == b"x-api-key":
                return bytes(value).strip()
            if name == b"authorization":
                scheme, _, token = bytes(value).partition(b" ")
                if scheme.lower() == b"bearer":
                    return token.strip()
        return None

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        path = scope.get("path", "")
        if (
            scope["type"] != "http"
            or path in self.public_paths
            or path.startswith(self.public_prefixes)
        ):
            await self.app(scope, receive, send)
            return
        presented = self._presented(scope)
        # compare_digest takes the same time whatever the key's prefix in common.
        if presented is not None and hmac.compare_digest(presented, self.key):
            await self.app(scope, receive, send)
            return
        detail = (
            "This service requires an API key: send Authorization: Bearer <key> or X-API-Key."
            if presented is None
            else "The API key is not valid."
        )
        await send_problem(
            send, "unauthorized", detail,
            headers=[(b"www-authenticate", b'Bearer realm="trifocal"')],
        )


class BodyLimitMiddleware:
    """Refuses bodies over ``max_bytes`` (413) and bodies that take too long to arrive (408).

    A Content-Length over the limit is refused before any byte of the body is read. A body
    without one (chunked) is counted while it is read, and refused as soon as it passes the
    limit. Uvicorn has no timeout for a body that never finishes, so the whole body must
    arrive within ``timeout_s`` of the first read; otherwise the connection is answered 408
    and closed, and the worker is free.

    The app sees an overflow or a timeout as a client disconnect; whatever it then tries to
    answer is replaced by the 413 or 408 problem.

    A body with a Content-Encoding (gzip, ...) is refused with 415 before it is read: no
    route decodes one, and read as it is it would be answered as malformed JSON.
    """

    def __init__(self, app: ASGIApp, max_bytes: int, timeout_s: float) -> None:
        self.app = app
        self.max_bytes = max_bytes
        self.timeout_s = timeout_s

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        for name, value in scope["headers"]:
            if name == b"content-length":
                try:
                    declared = int(value)
                except ValueError:
                    declared = -1
                if declared > self.max_bytes:
                    await send_problem(send, "body_too_large", self._too_large(), _CLOSE)
                    return
            elif name == b"content-encoding" and value.strip().lower() not in (b"", b"identity"):
                await send_problem(
                    send, "unsupported_media_type",
                    f"Content-Encoding {value.decode('latin-1')} is not accepted: send the "
                    "body uncompressed (for bulk tensors, application/x-npy is the compact "
                    "format).", ((b"accept-encoding", b"identity"), *_CLOSE))
                return
        refusal: tuple[str, str] | None = None
        received = 0
        ends_at: float | None = None
        sent_problem = False

        body_done = False

        async def limited_receive() -> Message:
            nonlocal refusal, received, ends_at, body_done
            if refusal is not None:
                return {"type": "http.disconnect"}
            if body_done:
                # Past the body only a disconnect can come; waiting for it is not stalling.
                return await receive()
            if ends_at is None:
                ends_at = time.monotonic() + self.timeout_s
            with anyio.move_on_after(max(0.0, ends_at - time.monotonic())):
                message = await receive()
                if message["type"] == "http.request":
                    received += len(message.get("body", b""))
                    if received > self.max_bytes:
                        refusal = ("body_too_large", self._too_large())
                        return {"type": "http.disconnect"}
                    body_done = not message.get("more_body", False)
                return message
            refusal = (
                "body_timeout",
                f"The request body did not arrive within {self.timeout_s:g} s.",
            )
            return {"type": "http.disconnect"}

        async def guarded_send(message: Message) -> None:
            nonlocal sent_problem
            if refusal is None:
                await send(message)
            elif not sent_problem:
                sent_problem = True
                await send_problem(send, refusal[0], refusal[1], _CLOSE)

        await self.app(scope, limited_receive, guarded_send)
        if refusal is not None and not sent_problem:
            sent_problem = True
            await send_problem(send, refusal[0], refusal[1], _CLOSE)

    def _too_large(self) -> str:
        return f"The request body is over the limit of {self.max_bytes} bytes."


class DeadlineMiddleware:
    """Answers 503 when a request runs past ``timeout_s``; the worker goes on serving.

    The deadline is published in ``REQUEST_DEADLINE`` so that the geometry core can stop
    by itself (its ``deadline`` keyword). Should a computation not check it, the client still
    gets its 503 on time: the endpoint runs in a worker thread, which is left to finish
    while its late answer is dropped.
    """

    def __init__(self, app: ASGIApp, timeout_s: float) -> None:
        self.app = app
        self.timeout_s = timeout_s

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        started = False
        expired = False
        answered = False            # this middleware's 503 went out

        async def guarded_send(message: Message) -> None:
            nonlocal started
            if answered:
                return
            if message["type"] == "http.response.start":
                started = True
            await send(message)

        done = anyio.Event()
        error: Exception | None = None

        async def run() -> None:
            nonlocal error
            try:
                await self.app(scope, receive, guarded_send)
            except Exception as exc:
                # Re-raised below, outside the task group, so that Starlette's error
                # handler sees the exception itself and not an ExceptionGroup.
                if not expired:
                    error = exc
            finally:
                done.set()

        token = REQUEST_DEADLINE.set(time.monotonic() + self.timeout_s)
        try:
            async with anyio.create_task_group() as tg:
                tg.start_soon(run)
                with anyio.move_on_after(self.timeout_s):
                    await done.wait()
                if not done.is_set():
                    expired = True
                    if started:
                        # the endpoint's answer began just before the deadline (a core that
                        # stops at the deadline answers its own 503 at that instant): let its
                        # body follow, which dropping would leave the client without
                        await done.wait()
                    else:
                        answered = True
                        await send_problem(send, "deadline_exceeded", DEADLINE_DETAIL)
                        # The endpoint's thread cannot be interrupted; the task group waits
                        # for it (the core stops at its deadline) while its answer is dropped.
                        tg.cancel_scope.cancel()
        finally:
            REQUEST_DEADLINE.reset(token)
        if error is not None:
            raise error
