"""The app's router with its routes indexed by path.

Starlette (and FastAPI's APIRouter) find a request's route by trying each route in turn: a
regular expression per route. With the service's 17 routes that is up to 17 tries per
request (measured in process: the echo routes, last, spent a sixth of their time there;
a bare app of 4 routes tries at most 4). The service's paths are literal, so the routes of
the request's path are looked up in a dict and tried first; a path not in it (a Mount, an
unknown path) goes the usual way, which therefore still words every 404 and 405.
"""

from __future__ import annotations

from typing import Any

# FastAPI's own steps after a match, as its APIRouter.app takes them (FastAPI 0.168, pinned
# by requirements.lock; tests/api/test_routes.py runs every route through the index)
from fastapi.routing import APIRouter, _update_scope
from fastapi.telemetry._api import _route_selected
from starlette.routing import BaseRoute, Match, Mount, Route
from starlette.types import Receive, Scope, Send


def index_routes(routes: list[BaseRoute]) -> dict[str, tuple[BaseRoute, ...]]:
    """path -> the routes of that literal path, in their order; a path that a Mount before
    them could also take is left out (the usual way then decides)."""
    mounts: list[str] = []
    index: dict[str, list[BaseRoute]] = {}
    for route in routes:
        if isinstance(route, Mount):
            mounts.append(route.path)
        elif isinstance(route, Route) and "{" not in route.path:
            if not any(route.path == m or route.path.startswith(m + "/") for m in mounts):
                index.setdefault(route.path, []).append(route)
    return {path: tuple(found) for path, found in index.items()}


class IndexedRouter(APIRouter):
    """APIRouter whose literal paths are looked up (module docstring)."""

    _index: dict[str, tuple[BaseRoute, ...]] = {}
    _indexed: tuple[int, int] = (0, -1)

    async def app(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] == "http" and not scope.get("root_path"):
            key = (id(self.routes), len(self.routes))
            if key != self._indexed:
                self._index, self._indexed = index_routes(self.routes), key
            for route in self._index.get(scope["path"], ()):
                match, child_scope = route.matches(scope)
                if match == Match.FULL:
                    if "router" not in scope:
                        scope["router"] = self
                    _update_scope(scope, child_scope)
                    _route_selected(scope=scope, path=getattr(route, "path_format", None),
                                    mount=False)
                    await route.handle(scope, receive, send)
                    return
        await super().app(scope, receive, send)


def use_index(router: Any) -> None:
    """Make ``router`` (an app's APIRouter) an IndexedRouter."""
    if type(router) is APIRouter:
        router.__class__ = IndexedRouter
        # Starlette's Router calls the ``app`` it bound when it was built (its middleware
        # stack, here none): bind the indexed one.
        if getattr(router.middleware_stack, "__func__", None) is APIRouter.app:
            router.middleware_stack = router.app
