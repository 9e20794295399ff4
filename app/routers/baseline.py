"""POST /v1/_baseline/*: validate a request model and return it unchanged.

For benchmarks only: the cost of HTTP, JSON and validation without any geometry, to set
beside the real routes with the same bodies. Each echo takes its route's request model and
runs as its route does (on the event loop for the fixed-size routes; for transfer, its route
class: validated on the event loop for a small body and a few lines, in the thread pool with
the collector paused for more), so that the comparison does not credit a route for how
FastAPI schedules and parses it.

The service mounts them only with TRIFOCAL_BENCHMARK_ROUTES=1 (bench/ starts its servers so),
and never lists them in the OpenAPI: clients generated from it have no echo methods.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, get_type_hints

from fastapi import APIRouter, Request, Response
from fastapi.routing import APIRoute

from app.errors import GEOMETRY_ERRORS

from . import fundamental, trifocal
from ._bulk import BulkRoute, bulk_route

PREFIX = "/v1/_baseline"
router = APIRouter(prefix=PREFIX, tags=["baseline"], responses=GEOMETRY_ERRORS,
                   include_in_schema=False)

# echo route -> the route whose request model it validates and echoes
ECHOES = {
    f"{PREFIX}/echo-check": "/v1/trifocal/check",
    f"{PREFIX}/echo-from-cameras": "/v1/trifocal/from-cameras",
    f"{PREFIX}/echo-fundamental": "/v1/fundamental/from-cameras",
    f"{PREFIX}/echo-transfer-lines": "/v1/trifocal/transfer/lines",
}

_ROUTES = {r.path: r for r in (*trifocal.router.routes, *fundamental.router.routes)
           if isinstance(r, APIRoute)}


def _echo(route: APIRoute) -> Callable[..., Any]:
    """An endpoint that takes ``route``'s request model and answers it back: returned for
    FastAPI to write, or for a batch route, whose route class calls it, as a Response."""
    model = get_type_hints(route.endpoint)["body"]

    async def echo(body: Any) -> Any:
        return body

    def echo_batch(body: Any, request: Request) -> Response:
        return Response(body.model_dump_json(), media_type="application/json")

    if isinstance(route, BulkRoute):
        echo_batch.__annotations__ = {"body": model, "request": Request, "return": Response}
        endpoint: Callable[..., Any] = echo_batch
    else:
        echo.__annotations__ = {"body": model, "return": model}
        endpoint = echo
    endpoint.__doc__ = f"For benchmarks: the body of {route.path}, validated and echoed."
    return endpoint


for _path, _target in ECHOES.items():
    _route = _ROUTES[_target]
    _endpoint = _echo(_route)
    _endpoint.__name__ = _endpoint.__qualname__ = _path.rsplit("/", 1)[1].replace("-", "_")
    # a batch route's echo reads its body as the route reads JSON
    _class = bulk_route(_route.bulk.json_only()) if isinstance(_route, BulkRoute) else APIRoute
    router.add_api_route(_path.removeprefix(PREFIX), _endpoint, methods=["POST"],
                         route_class_override=_class)
