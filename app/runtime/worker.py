"""A worker of ``python -m app``: its process tuned, then its app built (uvicorn's factory).

``create_app`` changes nothing in the process (a TestClient, a script or another server may
build it); what a serving worker changes in its own process is done here, once, before and
after it builds the app, each by its setting:

- ``tune_malloc``: glibc's mmap and trim thresholds fixed, and its arenas limited to
  ``malloc_arena_max`` (app.runtime.allocator.tune);
- ``settle_gc``: the start-up objects frozen out of the collector's passes, its first
  generation's threshold raised (app.runtime.settle);
- ``trim_after_bytes``: once the requests whose bodies had at least that many bytes are over,
  the freed memory of malloc given back to the system (``TrimAfterLarge``).

The BLAS threads are set before numpy loads, by ``app.runtime.configure`` in the process that
starts the workers (they inherit its environment).
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable

from starlette.types import ASGIApp, Message, Receive, Scope, Send

from app.main import create_app
from app.settings import Settings, get_settings

from . import allocator, settle

# How long a worker must have served no large request before it trims: longer than the gap
# between the requests of a client that sends them one after another (a few ms on loopback),
# short beside the time a person or a probe looks at the worker's memory.
TRIM_IDLE_S = 0.25


class TrimAfterLarge:
    """Calls ``trim`` once the worker has served no request with a body of ``min_bytes`` or
    more (declared by Content-Length, or counted as read) for ``idle_s``, whatever their
    answers, refusals and disconnects included: the memory of large requests is then given
    back to the system when they are over, not kept by malloc (app.runtime.allocator), while
    requests that come back to back reuse it (trimming after each cost 1.11-1.18 times the
    CPU of check/batch requests of 10,000 tensors sent one after another: their pages were
    faulted in again each time). A request with a smaller Content-Length costs one pass over
    its headers."""

    def __init__(self, app: ASGIApp, min_bytes: int,
                 trim: Callable[[], object] = allocator.trim, idle_s: float = TRIM_IDLE_S
                 ) -> None:
        self.app = app
        self.min_bytes = min_bytes
        self.trim = trim
        self.idle_s = idle_s
        self._large = 0                      # large requests in flight
        self._pending: asyncio.TimerHandle | None = None

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or scope["method"] in ("GET", "HEAD"):
            await self.app(scope, receive, send)
            return
        for name, value in scope["headers"]:
            if name == b"content-length":
                if not value.isdigit() or int(value) < self.min_bytes:
                    await self.app(scope, receive, send)
                    return
                self._began()
                try:
                    await self.app(scope, receive, send)
                finally:
                    self._ended()
                return
        await self._counted(scope, receive, send)

    async def _counted(self, scope: Scope, receive: Receive, send: Send) -> None:
        received = 0
        large = False

        async def counting() -> Message:
            nonlocal received, large
            message = await receive()
            received += len(message.get("body", b""))
            if not large and received >= self.min_bytes:
                large = True
                self._began()
            return message

        try:
            await self.app(scope, counting, send)
        finally:
            if large:
                self._ended()

    def _began(self) -> None:
        self._large += 1
        if self._pending is not None:
            self._pending.cancel()
            self._pending = None

    def _ended(self) -> None:
        self._large -= 1
        if self._large == 0:
            self._pending = asyncio.get_running_loop().call_later(self.idle_s, self._idle)

    def _idle(self) -> None:
        self._pending = None
        if self._large == 0:
            self.trim()


def tuned_app(settings: Settings) -> ASGIApp:
    """The app of a worker that serves with ``settings``, its process tuned by them."""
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
