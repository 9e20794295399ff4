"""A worker of ``python -m app``: its process tuned, then its app built (uvicorn's factory).

``create_app`` changes nothing in the process (a TestClient, a script or another server may
build it); what a serving worker changes in its own process is done here, once, before and
after it builds the app, each by its setting:

- ``tune_malloc``: glibc's mmap and trim thresholds fixed, and its arenas limited to
  ``malloc_arena_max`` (app.runtime.allocator.tune);
- ``settle_gc``: the start-up objects frozen out of the collector's passes, its first
  generation's threshold raised (app.runtime.settle);
- ``trim_after_bytes``, ``trim_idle_s``: once the worker has had no request whose body had at
  least that many bytes for that long, the freed memory of malloc given back to the system
  (``TrimAfterLarge``).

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


class TrimAfterLarge:
    """Calls ``trim`` once the worker has served no request with a body of ``min_bytes`` or
    more (declared by Content-Length, or counted as read) for ``idle_s``, whatever their
    answers, refusals and disconnects included: the memory of large requests is then given
    back to the system once they are over, not kept by malloc (app.runtime.allocator).
    A request with a smaller Content-Length costs one pass over its headers.

    The harm a trim does: the next large request faults the pages it gave back in again.
    Measured (bench/front_trim.py --part spaced, .npy check/batch of 10,000 tensors with the
    distance): 1,900-4,200 minor faults and 10-28 ms of system CPU per request without the trim,
    15,200-18,200 and 40-83 ms when a trim came between two requests, that is 50 MiB faulted in
    again (the worker at 86-93 MiB between requests instead of 137-147). Requests that come
    within ``idle_s`` of each other cancel the trim and reuse that memory, so at most one
    request per ``idle_s`` pays the re-fault: the extra CPU is at most (re-fault cost) /
    ``idle_s`` of a core, whatever the traffic. With 0.25 s every request spaced by 0.25-5 s
    paid it; the default of TRIFOCAL_TRIM_IDLE_S (10 s) spares those (measured up to 5 s), and
    the memory returns 10 s after the large requests stop. Memory does not grow while they go
    on: one arena gives back its top past the trim threshold by itself, and the next request
    reuses the rest."""

    def __init__(self, app: ASGIApp, min_bytes: int,
                 trim: Callable[[], object] = allocator.trim, *, idle_s: float) -> None:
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
        app = TrimAfterLarge(app, settings.trim_after_bytes, idle_s=settings.trim_idle_s)
    if settings.settle_gc:
        settle.settle(settings.gc_first_generation)
    return app


def serve() -> ASGIApp:
    """uvicorn's factory (``app.runtime.worker:serve``): the worker's app, by the TRIFOCAL_*
    environment."""
    return tuned_app(get_settings())
