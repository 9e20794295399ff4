"""Pure ASGI middlewares: security headers, API key, body limits.

Pure ASGI (not BaseHTTPMiddleware) so that a request costs one function call per layer
and the body is never buffered by a middleware. Each layer answers its own errors as
problem+json through ``app.errors.problem_body``.
"""

from __future__ import annotations

import hmac
from collections.abc import Iterable
from contextvars import ContextVar
from http import HTTPStatus

from starlette.types import ASGIApp, Message, Receive, Scope, Send

from api_schemas import PROBLEM_MEDIA_TYPE

from .errors import problem_body

# time.monotonic() value after which the current request's computation should stop, set by
# the batch routes when they start (app.routers._bulk); routers pass it to the geometry
# core's ``deadline`` keyword. None elsewhere: a fixed-size computation is bounded.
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


NOSNIFF = (b"x-content-type-options", b"nosniff")


class SecurityHeadersMiddleware:
    """Adds ``X-Content-Type-Options: nosniff`` to every answer, and makes every error
    answer problem+json: a refusal written by a component that does not speak it
    (Starlette's CORS preflight refusal, the static files' Range errors, plain text) is
    replaced by the problem of its status, its headers kept but the body's.

    Installed outermost (see ``app.main``), so that it covers every response, 500s included.
    A successful answer costs one appended header.
    """

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        rewrite: list[Message] = []

        async def send_with_headers(message: Message) -> None:
            if message["type"] == "http.response.start":
                headers = [*message.get("headers", ()), NOSNIFF]
                if message["status"] >= 400 and not _is_problem(headers):
                    rewrite.append({**message, "headers": headers})
                    return
                message = {**message, "headers": headers}
            elif rewrite:
                if not message.get("more_body", False):
                    await _send_as_problem(send, rewrite[0])
                return
            await send(message)

        await self.app(scope, receive, send_with_headers)


def _is_problem(headers: Iterable[tuple[bytes, bytes]]) -> bool:
    for name, value in headers:
        if name.lower() == b"content-type":
            media = value.split(b";")[0].strip().lower()
            return media == PROBLEM_MEDIA_TYPE.encode()
    return False


async def _send_as_problem(send: Send, start: Message) -> None:
    from .errors import code_for_status

    status = start["status"]
    keep = [(k, v) for k, v in start["headers"]
            if k.lower() not in (b"content-type", b"content-length")]
    try:
        phrase = HTTPStatus(status).phrase
    except ValueError:
        phrase = "Error"
    detail = {400: "The request was refused (for a CORS preflight: origin, method or headers "
                   "not allowed).",
              416: "The requested Range cannot be served from this file."}.get(
        status, f"{phrase}.")
    _, body = problem_body(code_for_status(status), detail, status=status)
    await send({"type": "http.response.start", "status": status,
                "headers": [(b"content-type", PROBLEM_MEDIA_TYPE.encode()),
                            (b"content-length", str(len(body)).encode()), *keep]})
    await send({"type": "http.response.body", "body": body})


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
    """Refuses bodies over their route's limit (413) and encoded bodies (415).

    The batch routes (``bulk_paths``) take up to ``max_bytes``; every other route has a
    fixed-size body of at most a few KB and takes up to ``max_single_bytes``, so that no
    route parses megabytes of JSON on the event loop. A Content-Length over the limit is
    refused before any byte of the body is read (the server then delivers no more than
    the length declared); a body without one (chunked) is counted while it is read and
    refused as soon as it passes the limit: the app sees a disconnect, and whatever it
    then answers is replaced by the 413 problem. Nothing else is wrapped: a request with a
    Content-Length within the limit costs one pass over its headers.

    The time a body takes to arrive is bounded by the server's protocol
    (app.runtime.protocol: TRIFOCAL_BODY_TIMEOUT_S), the computation by the request
    deadline where the work is (app.routers._bulk, the geometry core).

    A body with a Content-Encoding (gzip, ...) is refused with 415 before it is read: no
    route decodes one, and read as it is it would be answered as malformed JSON.
    """

    def __init__(self, app: ASGIApp, max_bytes: int, max_single_bytes: int,
                 bulk_paths: Iterable[str] = ()) -> None:
        self.app = app
        self.max_bytes = max_bytes
        self.max_single_bytes = max_single_bytes
        self.bulk_paths = frozenset(bulk_paths)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        limit = self.max_bytes if scope["path"] in self.bulk_paths else self.max_single_bytes
        declared = -1
        for name, value in scope["headers"]:
            if name == b"content-length":
                try:
                    declared = int(value)
                except ValueError:
                    declared = -1
                if declared > limit:
                    await send_problem(send, "body_too_large", _too_large(limit), _CLOSE)
                    return
            elif name == b"content-encoding" and value.strip().lower() not in (b"", b"identity"):
                await send_problem(
                    send, "unsupported_media_type",
                    f"Content-Encoding {value.decode('latin-1')} is not accepted: send the "
                    "body uncompressed (for bulk tensors, application/x-npy is the compact "
                    "format).", ((b"accept-encoding", b"identity"), *_CLOSE))
                return
        if declared >= 0 or scope["method"] in ("GET", "HEAD"):
            await self.app(scope, receive, send)
            return
        await _counted(self.app, scope, receive, send, limit)


def _too_large(limit: int) -> str:
    return f"The request body is over the limit of {limit} bytes."


async def _counted(app: ASGIApp, scope: Scope, receive: Receive, send: Send,
                   limit: int) -> None:
    """``app`` with a body of unknown length counted as it is read (BodyLimitMiddleware)."""
    received = 0
    refused = False
    sent_problem = False

    async def limited_receive() -> Message:
        nonlocal received, refused
        if refused:
            return {"type": "http.disconnect"}
        message = await receive()
        if message["type"] == "http.request":
            received += len(message.get("body", b""))
            if received > limit:
                refused = True
                return {"type": "http.disconnect"}   # the chunk is dropped here
        return message

    async def guarded_send(message: Message) -> None:
        nonlocal sent_problem
        if not refused:
            await send(message)
        elif not sent_problem:
            sent_problem = True
            await send_problem(send, "body_too_large", _too_large(limit), _CLOSE)

    await app(scope, limited_receive, guarded_send)
    if refused and not sent_problem:
        await send_problem(send, "body_too_large", _too_large(limit), _CLOSE)
