"""A worker of ``python -m app``: its process tuned, then its app built (uvicorn's factory).

``create_app`` changes nothing in the process (a TestClient, a script or another server may
build it); what a serving worker changes in its own process is done here, once, before and
after it builds the app, each by its setting:

- ``tune_malloc``: glibc's mmap and trim thresholds fixed, and its arenas limited to
  ``malloc_arena_max`` (app.runtime.allocator.tune);
- ``settle_gc``: the start-up objects frozen out of the collector's passes, its first
  generation's threshold raised (app.runtime.settle);
- ``trim_after_bytes``: after a request whose body had at least that many bytes, the freed
  memory of every malloc arena given back (``TrimAfterLarge``).

The BLAS threads are set before numpy loads, by ``app.runtime.configure`` in the process that
starts the workers (they inherit its environment).
"""

from __future__ import annotations

from collections.abc import Callable

from starlette.types import ASGIApp, Message, Receive, Scope, Send

from app.settings import Settings, get_settings

from . import allocator, settle


class TrimAfterLarge:
    """Calls ``trim`` after each request whose body had ``min_bytes`` or more (declared by
    Content-Length, or counted as read), whatever its answer, refusals and disconnects
    included: its memory is then given back to the system when the request ends, not kept
    by the arena of the thread that parsed it (app.runtime.allocator). A request with a
    smaller Content-Length costs one pass over its headers."""

    def __init__(self, app: ASGIApp, min_bytes: int,
                 trim: Callable[[], object] = allocator.trim) -> None:
        self.app = app
        self.min_bytes = min_bytes
        self.trim = trim

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or scope["method"] in ("GET", "HEAD"):
            await self.app(scope, receive, send)
            return
        for name, value in scope["headers"]:
            if name == b"content-length":
                if not value.isdigit() or int(value) < self.min_bytes:
                    await self.app(scope, receive, send)
                    return
                try:
                    await self.app(scope, receive, send)
                finally:
                    self.trim()
                return
        await self._counted(scope, receive, send)

    async def _counted(self, scope: Scope, receive: Receive, send: Send) -> None:
        received = 0

        async def counting() -> Message:
            nonlocal received
            message = await receive()
            received += len(message.get("body", b""))
            return message

        try:
            await self.app(scope, counting, send)
        finally:
            if received >= self.min_bytes:
                self.trim()


def tuned_app(settings: Settings) -> ASGIApp:
    """The app of a worker that serves with ``settings``, its process tuned by them."""
    from app.main import create_app

    if settings.tune_malloc:
        allocator.tune(settings.malloc_arena_max)
    app: ASGIApp = create_app(settings)
    if settings.trim_after_bytes > 0:
        app = TrimAfterLarge(app, settings.trim_after_bytes)
    if settings.settle_gc:
        settle.settle(settings.gc_first_generation)
    return app


def serve() -> ASGIApp:
    """uvicorn's factory (``app.runtime.worker:serve``): the worker's app, by the TRIFOCAL_*
    environment."""
    return tuned_app(get_settings())
