"""The route class of the batch routes: one decoding step into the request model, then the
route's one endpoint.

A batch route's body carries lists of items (check/batch's tensors, the transfers' pairs,
the estimation's correspondences) and may be as large as TRIFOCAL_MAX_BODY_BYTES
(``bulk_paths`` names these routes to the body limit). ``BulkRoute`` turns the body into the
route's request model, from JSON (app/routers/_decode.py) or from ``application/x-npy``
(app/routers/_npy.py: the arrays, with options from the query), and calls the endpoint with
it, as FastAPI would, but

- a body of at most ``INLINE_BYTES`` on a route that allows it is validated from its bytes on
  the event loop and a few items computed there (``INLINE_ITEMS``), more in the thread pool;
- any larger body is parsed, validated (lists counted before, errors capped) and computed in
  one trip to the thread pool, under the request deadline, with the collector paused;
- a body that is neither (another content type, no body, not an object, a byte-order mark or
  UTF-16, a small body the model refuses) goes FastAPI's way, which words its answer as on
  every other route, and calls the same endpoint.

Every endpoint returns its own Response (JSON written by orjson from the core's arrays, or
.npy when Accept asks for it).
"""

from __future__ import annotations

import dataclasses
import re
import time
from collections.abc import Callable, Coroutine, Iterable
from dataclasses import dataclass
from functools import cache
from typing import Any

from fastapi import Request, Response
from fastapi.exceptions import RequestValidationError
from fastapi.routing import APIRoute
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator
from starlette.concurrency import run_in_threadpool

from api_schemas import DEFAULT_TOLERANCE
from app.errors import (
    RequestLimitError,
    deadline_response,
    geometry_response,
    invalid_response,
    limit_response,
    problem_response,
)
from app.geometry.errors import DeadlineExceeded, GeometryError
from app.middleware import REQUEST_DEADLINE
from app.runtime import collector

from ._decode import MalformedJson, decode_json
from ._media import NPY, is_json, media_type
from ._npy import MalformedNpy, parse_array, parse_leading

# A batch of at most this many items is computed on the event loop, a larger one in the thread
# pool so that it does not hold up other requests. Measured in a 1-worker server: the hop to
# the pool cost about 0.25-0.4 ms of the 1.55 ms a transfer of one line took end to end, while
# 256 items take 0.2-0.37 ms to transfer (lines, points, epipolar).
INLINE_ITEMS = 256
# A body up to this size may be validated on the event loop (a few ms at most, and the
# errors it can hold are few); a larger one in the thread pool, within the request deadline,
# with its validation errors capped (validate_bulk).
INLINE_BYTES = 64 * 1024

# A positive decimal number below 10^9 (so that every one the pattern admits is a finite,
# positive float: the OpenAPI states the same pattern), six of them.
_SIZE = r"(?:0*[1-9][0-9]{0,8}(?:\.[0-9]{1,12})?|0*\.[0-9]{0,11}[1-9][0-9]{0,11})"
SIX_SIZES = re.compile(f"{_SIZE}(?:,{_SIZE}){{5}}")


class SizesQuery(BaseModel):
    """The query of an .npy body whose route takes image sizes (a JSON body carries them)."""

    model_config = ConfigDict(extra="ignore")
    # "w1,h1,w2,h2,w3,h3": the JSON body's image_sizes, flat, for a body that has no fields
    image_sizes: str | None = None

    @field_validator("image_sizes")
    @classmethod
    def _six_sizes(cls, v: str | None) -> str | None:
        if v is not None and not SIX_SIZES.fullmatch(v):
            raise ValueError("image_sizes is six positive decimal numbers w1,h1,w2,h2,w3,h3 "
                             "(pixels, below 10^9)")
        return v

    def fields(self) -> dict[str, Any]:
        """The request model's fields these options stand for."""
        if self.image_sizes is None:
            return {"image_sizes": None}
        flat = [float(x) for x in self.image_sizes.split(",")]
        return {"image_sizes": [flat[0:2], flat[2:4], flat[4:6]]}


class CheckQuery(SizesQuery):
    """check/batch's query: its .npy body's options."""

    tolerance: float = Field(default=DEFAULT_TOLERANCE, gt=0, le=1, allow_inf_nan=False)
    distance: bool = True

    def fields(self) -> dict[str, Any]:
        return {"tolerance": self.tolerance, "distance": self.distance, **super().fields()}


@cache
def _defaults(query: type[SizesQuery]) -> dict[str, Any]:
    """The fields a query without parameters gives (not to be changed: shared)."""
    return query().fields()


# A body that is a JSON object: FastAPI's own handling takes any other (no body, an array, a
# byte-order mark, UTF-16). Matched, not stripped: a copy of a large body costs.
_OBJECT = re.compile(rb"\s*\{")


@dataclass(frozen=True)
class NpyBody:
    """How an ``application/x-npy`` body fills a route's request model: an optional leading
    array (``leading``, of ``leading_shape``), then the items, an array (N, *core) that is the
    one list field, or whose halves (N, 2, 3) are the two list fields; the other fields from
    the query (``query``)."""

    core: tuple[int, ...]
    noun: str                                  # what the errors call the items
    leading: str | None = None                 # "tensor" or "cameras"
    leading_shape: tuple[int, ...] = ()
    query: type[SizesQuery] | None = None


@dataclass(frozen=True)
class Bulk:
    """What a batch route's body is: its request model, the model's list fields (counted
    against the setting ``limit`` before any item is validated), how an .npy body fills it
    (None: JSON only), and whether a small body may be validated and computed on the event
    loop (``on_loop``; False where an item's work has no small bound)."""

    model: type[BaseModel]
    items: tuple[str, ...]
    limit: str = "max_batch_items"
    npy: NpyBody | None = None
    on_loop: bool = True

    def options(self, request: Request) -> dict[str, Any]:
        """The fields the query gives an .npy body; the query is checked whatever the body
        (a JSON body's own fields win)."""
        query = self.npy.query if self.npy is not None else None
        if query is None:
            return {}
        if not request.scope["query_string"]:   # most requests: no query to validate
            return _defaults(query)
        try:
            return query.model_validate(dict(request.query_params)).fields()
        except ValidationError as exc:
            raise RequestValidationError(
                [{**e, "loc": ("query", *e["loc"])} for e in exc.errors()]) from None

    def from_npy(self, raw: bytes, limit: int, options: dict[str, Any]) -> Any:
        """The request model of an .npy body, its arrays checked (app/routers/_npy.py)."""
        spec = self.npy
        assert spec is not None
        values = dict(options)
        start = 0
        if spec.leading is not None:
            values[spec.leading], start = parse_leading(
                raw, spec.leading, spec.leading_shape,
                "the " + spec.noun + " (" + ", ".join(["N", *map(str, spec.core)]) + ")")
        array = parse_array(raw, spec.core, limit, self.items[0], spec.noun, start)
        if len(self.items) == 1:
            values[self.items[0]] = array
        else:
            values.update({name: array[:, i] for i, name in enumerate(self.items)})
        return self.model.model_construct(**values)

    def decode(self, raw: bytes, npy: bool, limit: int, options: dict[str, Any],
               deadline: float | None) -> Any:
        """The request model of any body this route reads itself (module docstring)."""
        if npy:
            return self.from_npy(raw, limit, options)
        return decode_json(self.model, raw, self.items, limit, deadline, self.shapes())

    def shapes(self) -> dict[str, tuple[int, ...]] | None:
        """The shape of an item of each list, for a route that computes on arrays (one that
        takes .npy: its endpoint is given arrays either way); None: lists."""
        if self.npy is None:
            return None
        core = self.npy.core if len(self.items) == 1 else self.npy.core[1:]
        return dict.fromkeys(self.items, core)

    def json_only(self) -> Bulk:
        return dataclasses.replace(self, npy=None)

    def count(self, body: Any) -> int:
        return len(getattr(body, self.items[0]))


def refusal(exc: Exception) -> Response:
    """The answer to an exception of the bulk path, built where it was raised (in the
    thread), so that no exception carrying the body's frames leaves it."""
    if isinstance(exc, RequestValidationError):     # capped, or an .npy array of a wrong kind
        errors = exc.errors()
        return invalid_response(errors, getattr(exc, "total", len(errors)))
    if isinstance(exc, RequestLimitError):
        return limit_response(exc)
    if isinstance(exc, DeadlineExceeded):
        return deadline_response()
    if isinstance(exc, GeometryError):
        return geometry_response(exc)
    if isinstance(exc, MalformedNpy):
        return problem_response("malformed_npy", str(exc))
    if isinstance(exc, MalformedJson):
        return problem_response("malformed_json", str(exc))
    raise exc


REFUSED = (RequestValidationError, RequestLimitError, GeometryError, DeadlineExceeded,
           MalformedNpy, MalformedJson)


async def in_thread(request: Request, started: float, work: Callable[[], Response]
                    ) -> Response:
    """``work()`` in the thread pool under the deadline of the request ``started`` then
    (REQUEST_DEADLINE, which the core reads); the refusals it raises answered there."""
    timeout: float = request.app.state.settings.request_timeout_s
    token = REQUEST_DEADLINE.set(started + timeout)

    def guarded() -> Response:
        try:
            return work()
        except REFUSED as exc:
            return refusal(exc)

    try:
        return await run_in_threadpool(guarded)
    finally:
        REQUEST_DEADLINE.reset(token)


class BulkRoute(APIRoute):
    """A batch route (module docstring); ``bulk_route(spec)`` makes the class of one."""

    bulk: Bulk

    def get_route_handler(self) -> Callable[[Request], Coroutine[Any, Any, Response]]:
        fastapi_handler = super().get_route_handler()
        spec, endpoint = self.bulk, self.endpoint

        async def fastapis(request: Request, started: float) -> Response:
            # under the same deadline (the sync endpoint runs in the thread pool, which
            # copies the context)
            token = REQUEST_DEADLINE.set(started + request.app.state.settings.request_timeout_s)
            try:
                return await fastapi_handler(request)
            finally:
                REQUEST_DEADLINE.reset(token)

        async def handler(request: Request) -> Response:
            started = time.monotonic()
            media = media_type(request.headers.get("content-type"))
            npy = media == NPY and spec.npy is not None
            if not npy and not is_json(media):
                return await fastapis(request, started)
            raw = await request.body()
            if not npy and not _OBJECT.match(raw):
                return await fastapis(request, started)
            options = spec.options(request)
            settings = request.app.state.settings
            limit: int = getattr(settings, spec.limit)
            if spec.on_loop and len(raw) <= INLINE_BYTES:
                if npy:
                    try:
                        body = spec.from_npy(raw, limit, options)
                    except MalformedNpy as exc:
                        return problem_response("malformed_npy", str(exc))
                else:
                    try:
                        body = spec.model.model_validate_json(raw)
                    except ValidationError:
                        return await fastapis(request, started)   # it words the errors
                if spec.count(body) <= INLINE_ITEMS:  # a few objects: the collector stays on
                    result: Response = endpoint(body=body, request=request)
                    return result
                with collector.paused_gc():
                    return await in_thread(request, started,
                                           lambda: endpoint(body=body, request=request))
            deadline = started + settings.request_timeout_s

            def work() -> Response:
                # the body handed over, not kept here: the endpoint may drop it early
                answer: Response = endpoint(
                    body=spec.decode(raw, npy, limit, options, deadline), request=request)
                return answer

            with collector.paused_gc():
                return await in_thread(request, started, work)

        return handler


def bulk_route(spec: Bulk) -> type[BulkRoute]:
    """The route class of a batch route whose body is ``spec``."""
    name = f"BulkRoute_{spec.model.__name__}"
    return type(name, (BulkRoute,), {"bulk": spec, "__qualname__": name})


def bulk_paths(routes: Iterable[Any], depth: int = 0) -> list[str]:
    """The paths of the batch routes, which take bodies up to TRIFOCAL_MAX_BODY_BYTES
    (through FastAPI's included routers, whose effective routes carry the full path)."""
    found: list[str] = []
    for r in routes:
        if isinstance(getattr(r, "original_route", r), BulkRoute):
            found.append(r.path)
        if depth < 5 and hasattr(r, "effective_candidates"):
            found += bulk_paths(r.effective_candidates(), depth + 1)
    return found
