"""``application/x-npy`` for check/batch: numpy's own format, for bulk clients.

A request body may be an .npy file holding a real array of shape (N, 3, 3, 3) (N tensors,
T[n][u][v] each); its options then come from the query (``tolerance``, ``distance``). A
request with ``Accept: application/x-npy`` (JSON or .npy body) gets its verdicts back as a
structured .npy array, one record per tensor (RESULT_FIELDS). Only translation lives here:
the verdicts are the core's, as for JSON.
"""

from __future__ import annotations

import gc
import io
import threading
import time
from collections.abc import Callable, Coroutine, Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np
import orjson
from fastapi import Request, Response
from fastapi.exceptions import RequestValidationError
from fastapi.routing import APIRoute
from pydantic import BaseModel, ConfigDict, Field, ValidationError
from starlette.concurrency import run_in_threadpool

from api_schemas import TensorCheckBatchRequest
from app.errors import RequestLimitError, non_finite_response, problem_response

NPY = "application/x-npy"
FAMILIES = ("rank", "epipolar", "vertical", "row", "column", "extended_rank")
# One record per tensor; `distance` is left out when the request asked for no distance.
RESULT_FIELDS: list[tuple[str, str]] = (
    [("is_trifocal", "?"), ("distance", "<f8")]
    + [(f"{f}_{what}", kind) for f in FAMILIES for what, kind in (("max", "<f8"),
                                                                   ("satisfied", "?"))]
    + [(f"theorem{n}_{what}", "?") for n in (4, 5)
       for what in ("satisfied", "hypotheses_hold", "certified")]
)


class NpyOptions(BaseModel):
    """Query options of an .npy request (a JSON body carries them itself)."""

    model_config = ConfigDict(extra="ignore")
    tolerance: float = Field(default=1e-8, gt=0, le=1, allow_inf_nan=False)
    distance: bool = True


def _media(value: str | None) -> str:
    return (value or "").split(";")[0].strip().lower()


def _is_json(media: str) -> bool:
    """What FastAPI parses as JSON: application/json and application/*+json."""
    return media == "application/json" or (media.startswith("application/")
                                           and media.endswith("+json"))


def _quality(part: str) -> float:
    """The q of one Accept entry (1 when absent or unreadable)."""
    for param in part.split(";")[1:]:
        name, _, value = param.partition("=")
        if name.strip().lower() == "q":
            try:
                return float(value.strip())
            except ValueError:
                return 1.0
    return 1.0


def _wants_npy(request: Request) -> bool:
    """Whether Accept asks for .npy: listed with q > 0 and not below application/json's q
    (wildcards never outrank the type named; as before, naming both at the same q is .npy)."""
    npy = json = 0.0
    for part in request.headers.get("accept", "").split(","):
        media = _media(part)
        if media == NPY:
            npy = max(npy, _quality(part))
        elif media == "application/json":
            json = max(json, _quality(part))
    return npy > 0 and npy >= json


_paused = 0
_paused_since = 0.0
_paused_lock = threading.Lock()
# Requests that keep overlapping would hold the collector off for good, and with it the
# collection of any reference cycle they leave: past this long, the request that ends
# collects once (over the others' objects too, as the collector would have).
PAUSE_LIMIT_S = 30.0


@contextmanager
def paused_gc() -> Iterator[None]:
    """Hold off the cyclic garbage collector while a bulk request builds and drops its
    objects: 10,000 tensors are some 130,000 nested lists in and 60,000 dicts out, all freed
    by reference counting, and the collector's passes over them cost a third of the JSON
    path (measured: 351 -> 223 ms for the algebraic check of 10,000; 10,000 points to
    transfer, 98 -> 38-48 ms). Counted, so that overlapping requests resume it only when the
    last one ends."""
    global _paused, _paused_since
    with _paused_lock:
        _paused += 1
        if _paused == 1:
            gc.disable()
            _paused_since = time.monotonic()
    try:
        yield
    finally:
        collect = False
        with _paused_lock:
            _paused -= 1
            if _paused == 0:
                gc.enable()
            elif time.monotonic() - _paused_since > PAUSE_LIMIT_S:
                _paused_since, collect = time.monotonic(), True
        if collect:
            gc.collect()


def loads(raw: bytes) -> Any:
    """The JSON document ``raw`` as Python objects, by orjson: 4-5 times as fast as json.loads
    on a body of numbers (10,000 lines to transfer: 4.4 against 19.4 ms), with the same
    values, doubles to the bit. None where orjson refuses it and json.loads may not (NaN or
    Infinity literals, numbers past the doubles, lone surrogates, other encodings): the
    caller's usual parser then reads it or words the error, as before. Past 64 bits an
    integer comes out as the nearest double, which is what a number field makes of it."""
    try:
        return orjson.loads(raw)
    except orjson.JSONDecodeError:
        return None


class BulkRoute(APIRoute):
    """A route whose requests carry lists of items (the transfers): ``paused_gc`` around the
    whole request, FastAPI's parse of the body and the answer included, and a JSON body
    parsed by ``loads`` (Starlette keeps it on the request, where FastAPI reads it)."""

    def get_route_handler(self) -> Callable[[Request], Coroutine[Any, Any, Response]]:
        handler = super().get_route_handler()

        async def bulk(request: Request) -> Response:
            with paused_gc():
                if _is_json(_media(request.headers.get("content-type"))):
                    raw = await request.body()
                    parsed = loads(raw) if raw else None
                    if parsed is not None:
                        request._json = parsed       # Request.json()'s cache
                return await handler(request)

        return bulk


class MalformedNpy(Exception):
    """A body sent as application/x-npy that is not an .npy file (answered 400)."""


def _npy_header(stream: io.BytesIO) -> tuple[tuple[int, ...], bool, np.dtype[Any]]:
    """Shape, Fortran order and dtype from an .npy header (any version), read by numpy's
    own header parser, which evaluates no code and caps the header's size."""
    version = np.lib.format.read_magic(stream)
    if version == (1, 0):
        return np.lib.format.read_array_header_1_0(stream)
    if version in ((2, 0), (3, 0)):  # 3.0 differs from 2.0 only in allowing utf-8 text,
        return np.lib.format.read_array_header_2_0(stream)   # which no number dtype has
    raise ValueError(f"unsupported .npy version {version[0]}.{version[1]}")


def parse_tensors(raw: bytes, limit: int) -> np.ndarray:
    """The (N, 3, 3, 3) float64 array of an .npy body; MalformedNpy when it is not an .npy
    file, RequestValidationError when it is one of the wrong kind.

    The header is checked before any array is made, and the data must be exactly as long
    as the header says: ``np.load`` would allocate whatever shape a header names (a few
    bytes claiming 10^11 tensors asked for 20 TiB) and ignore bytes after the data."""
    def invalid(msg: str) -> RequestValidationError:
        return RequestValidationError([{"type": "value_error", "loc": ("body",), "msg": msg,
                                        "input": None}])
    if not raw.startswith(b"\x93NUMPY"):
        raise MalformedNpy("The body is not an .npy file (numpy.save format, starting with "
                           "the bytes \\x93NUMPY).")
    stream = io.BytesIO(raw)
    try:
        shape, fortran, dtype = _npy_header(stream)
    except (ValueError, OSError, EOFError) as exc:
        raise MalformedNpy(f"The .npy body cannot be read: {exc}") from None
    if dtype.hasobject:
        raise MalformedNpy("The .npy body cannot be read: it holds Python objects, which "
                           "this service never unpickles")
    if dtype.kind not in "fiu":               # (a subarray or structured dtype is "V")
        raise invalid("the .npy array must hold real numbers (float or integer dtype)")
    if len(shape) != 4 or shape[1:] != (3, 3, 3) or shape[0] < 1:
        raise invalid(f"the .npy array must have shape (N, 3, 3, 3) with N >= 1; got {shape}")
    offset = stream.tell()
    expected = shape[0] * 27 * dtype.itemsize
    if len(raw) - offset != expected:
        raise MalformedNpy(f"The .npy body cannot be read: its header describes {expected} "
                           f"bytes of data ({shape[0]} tensors of {dtype.str}), and "
                           f"{len(raw) - offset} follow it")
    if shape[0] > limit:
        raise RequestLimitError(f"tensors has {shape[0]} items; this service accepts at most "
                                f"{limit}", field="tensors")
    array = np.frombuffer(raw, dtype=dtype, count=shape[0] * 27, offset=offset)
    array = array.reshape(shape[::-1]).transpose() if fortran else array.reshape(shape)
    with np.errstate(over="ignore"):  # past float64: inf, refused as non-finite by the core
        return np.array(array, dtype=np.float64, order="C")   # a copy: raw is read-only


def encode_results(r: Any) -> bytes:
    """The structured .npy array of check/batch verdicts."""
    alg, proj = r.algebraic, r.projection
    fields = [f for f in RESULT_FIELDS if proj is not None or f[0] != "distance"]
    out = np.zeros(r.is_trifocal.shape, dtype=fields)
    out["is_trifocal"] = r.is_trifocal
    if proj is not None:
        out["distance"] = proj.distance
    for f in FAMILIES:
        out[f"{f}_max"] = alg.max[f]
        out[f"{f}_satisfied"] = alg.satisfied[f]
    for n, thm in ((4, alg.theorem4), (5, alg.theorem5)):
        out[f"theorem{n}_satisfied"] = thm.satisfied
        out[f"theorem{n}_hypotheses_hold"] = thm.hypotheses_hold
        out[f"theorem{n}_certified"] = thm.certified
    buffer = io.BytesIO()
    np.save(buffer, out, allow_pickle=False)
    return buffer.getvalue()


class CheckBatchRoute(APIRoute):
    """check/batch: JSON and .npy bodies, JSON and .npy answers.

    The JSON body is validated straight from its bytes (pydantic's parser, with the same
    errors as FastAPI's) and the answer written by orjson from the core's arrays: for 10,000
    tensors FastAPI's own path (json.loads, then the response model) cost more than the
    check itself. Bodies that are neither JSON nor .npy, and empty ones, go to FastAPI's
    handling, which answers them as on every other route."""

    def get_route_handler(self) -> Callable[[Request], Coroutine[Any, Any, Response]]:
        json_handler = super().get_route_handler()

        async def handler(request: Request) -> Response:
            with paused_gc():
                return await bulk(request)

        async def bulk(request: Request) -> Response:
            # The query options are checked whatever the body (a JSON body's own fields win).
            try:
                options = NpyOptions.model_validate(dict(request.query_params))
            except ValidationError as exc:
                raise RequestValidationError(
                    [{**e, "loc": ("query", *e["loc"])} for e in exc.errors()]) from None
            media = _media(request.headers.get("content-type"))
            npy_body = media == NPY
            raw = await request.body()
            if not npy_body and (not _is_json(media) or raw.lstrip()[:1] != b"{"):
                # Neither JSON nor .npy (415), no body, not an object, a byte-order mark or
                # UTF-16: FastAPI's own handling, as on every other route.
                return await json_handler(request)
            from .trifocal import batch_results, run_check_batch

            limit: int = request.app.state.settings.max_batch_items
            if npy_body:
                try:
                    tensors: Any = parse_tensors(raw, limit)
                except MalformedNpy as exc:
                    return problem_response("malformed_npy", str(exc))
                tolerance, distance = options.tolerance, options.distance
            else:
                try:
                    body = TensorCheckBatchRequest.model_validate_json(raw)
                except ValidationError as exc:
                    raise RequestValidationError(
                        [{**e, "loc": ("body", *e["loc"])} for e in exc.errors()],
                        body=None) from None
                if len(body.tensors) > limit:
                    raise RequestLimitError(f"tensors has {len(body.tensors)} items; this "
                                            f"service accepts at most {limit}", field="tensors")
                tensors, tolerance, distance = body.tensors, body.tolerance, body.distance
            result = await run_in_threadpool(run_check_batch, tensors, tolerance, distance)
            if _wants_npy(request):
                return Response(await run_in_threadpool(encode_results, result),
                                media_type=NPY)
            answer = await run_in_threadpool(batch_results, result)
            if answer is None:
                return non_finite_response()
            return Response(orjson.dumps(answer), media_type="application/json")

        return handler


def _binary(description: str) -> dict[str, Any]:
    return {"schema": {"type": "string", "format": "binary", "description": description}}


CHECK_BATCH_OPENAPI: dict[str, Any] = {
    "parameters": [
        {"name": "tolerance", "in": "query", "required": False,
         "description": "For an application/x-npy body (a JSON body carries its own, which "
                        "wins): tolerance on the distance and on each normalised residual.",
         "schema": {"type": "number", "format": "double", "exclusiveMinimum": 0,
                    "maximum": 1, "default": 1e-8}},
        {"name": "distance", "in": "query", "required": False,
         "description": "For an application/x-npy body: compute the distance.",
         "schema": {"type": "boolean", "default": True}},
    ],
    "requestBody": {"content": {NPY: _binary(
        "An .npy file (numpy.save) of a real array of shape (N, 3, 3, 3): N tensors "
        "T[n][u][v].")}},
    "responses": {"200": {"content": {NPY: _binary(
        "With Accept: application/x-npy, a structured .npy array with one record per "
        "tensor and the fields " + ", ".join(n for n, _ in RESULT_FIELDS) + " (distance "
        "absent when not computed); the theorems' details in words are JSON only.")}}},
}
