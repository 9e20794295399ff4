"""``application/x-npy`` for the batch routes: numpy's own format, for bulk clients.

check/batch: a request body may be an .npy file holding a real array of shape (N, 3, 3, 3)
(N tensors, T[n][u][v] each); its options then come from the query (``tolerance``,
``distance``). A request with ``Accept: application/x-npy`` (JSON or .npy body) gets its
verdicts back as a structured .npy array, one record per tensor (RESULT_FIELDS).

The transfers (trifocal lines and points, epipolar points): an .npy body holds two arrays, as
``np.save`` writes them one after the other to one file: the tensor (or the three cameras),
then the pairs of image vectors (N, 2, 3). With ``Accept: application/x-npy`` the answer is a
structured array of the transferred vectors, their flags and degeneracy codes
(``TransferNpy``).

Only translation lives here: the answers are the core's, as for JSON.
"""

from __future__ import annotations

import gc
import io
import math
import threading
import time
from collections.abc import Callable, Coroutine, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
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
from app.geometry.transfer import TRANSFER_CODES

from ._translate import computed, transfer_answer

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


def wants_npy(request: Request) -> bool:
    """Whether Accept asks for .npy: listed with q > 0 and above application/json's q
    (wildcards never outrank the type named). Naming both at the same q is JSON: the clients
    generated from the OpenAPI (openapi-generator's Java client) list every type a route
    produces, and read the answer as JSON."""
    npy = json = 0.0
    for part in request.headers.get("accept", "").split(","):
        media = _media(part)
        if media == NPY:
            npy = max(npy, _quality(part))
        elif media == "application/json":
            json = max(json, _quality(part))
    return npy > 0 and npy > json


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


def _invalid(msg: str, loc: tuple[str, ...] = ("body",)) -> RequestValidationError:
    return RequestValidationError([{"type": "value_error", "loc": loc, "msg": msg,
                                    "input": None}])


_MAGIC = b"\x93NUMPY"


def _require_magic(raw: bytes, start: int = 0) -> None:
    if not raw.startswith(_MAGIC, start):
        raise MalformedNpy("The body is not an .npy file (numpy.save format, starting with "
                           "the bytes \\x93NUMPY).")


def _header_at(raw: bytes, start: int) -> tuple[tuple[int, ...], bool, np.dtype[Any], int]:
    """Shape, Fortran order, dtype and data offset of the .npy array whose header begins at
    ``start``; MalformedNpy when none does, RequestValidationError when it holds no real
    numbers."""
    stream = io.BytesIO(raw)
    stream.seek(start)
    try:
        shape, fortran, dtype = _npy_header(stream)
    except (ValueError, OSError, EOFError) as exc:
        raise MalformedNpy(f"The .npy body cannot be read: {exc}") from None
    if dtype.hasobject:
        raise MalformedNpy("The .npy body cannot be read: it holds Python objects, which "
                           "this service never unpickles")
    if dtype.kind not in "fiu":               # (a subarray or structured dtype is "V")
        raise _invalid("the .npy array must hold real numbers (float or integer dtype)")
    return shape, fortran, dtype, stream.tell()


def _data(raw: bytes, offset: int, shape: tuple[int, ...], fortran: bool,
          dtype: np.dtype[Any]) -> np.ndarray:
    """The array a checked header describes, as C-ordered float64 (a copy: raw is
    read-only)."""
    array = np.frombuffer(raw, dtype=dtype, count=math.prod(shape), offset=offset)
    array = array.reshape(shape[::-1]).transpose() if fortran else array.reshape(shape)
    with np.errstate(over="ignore"):  # past float64: inf, refused as non-finite by the core
        return np.array(array, dtype=np.float64, order="C")


def parse_array(raw: bytes, core: tuple[int, ...], limit: int, field: str, items: str,
                start: int = 0) -> np.ndarray:
    """The (N, *core) float64 array of an .npy body from byte ``start`` on; MalformedNpy when
    it is not an .npy file, RequestValidationError when it is one of the wrong kind,
    RequestLimitError past ``limit`` items (``field`` names them in that error, ``items``
    in the others).

    The header is checked before any array is made, and the data must be exactly as long
    as the header says: ``np.load`` would allocate whatever shape a header names (a few
    bytes claiming 10^11 tensors asked for 20 TiB) and ignore bytes after the data."""
    _require_magic(raw, start)
    shape, fortran, dtype, offset = _header_at(raw, start)
    if len(shape) != 1 + len(core) or shape[1:] != core or shape[0] < 1:
        wanted = ", ".join(["N", *map(str, core)])
        raise _invalid(f"the .npy array must have shape ({wanted}) with N >= 1; got {shape}")
    expected = shape[0] * math.prod(core) * dtype.itemsize
    if len(raw) - offset != expected:
        raise MalformedNpy(f"The .npy body cannot be read: its header describes {expected} "
                           f"bytes of data ({shape[0]} {items} of {dtype.str}), and "
                           f"{len(raw) - offset} follow it")
    if shape[0] > limit:
        raise RequestLimitError(f"{field} has {shape[0]} items; this service accepts at most "
                                f"{limit}", field=field)
    return _data(raw, offset, shape, fortran, dtype)


def parse_tensors(raw: bytes, limit: int) -> np.ndarray:
    """The (N, 3, 3, 3) float64 array of check/batch's .npy body (``parse_array``)."""
    return parse_array(raw, (3, 3, 3), limit, "tensors", "tensors")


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
                conditioning: tuple[Any, Any] = (None, None)   # JSON bodies only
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
                conditioning = (body.image_sizes, body.normalisations)
            npy = wants_npy(request)

            def answer() -> Response:         # one trip to the thread pool, not two
                result = run_check_batch(tensors, tolerance, distance, *conditioning)
                if npy:
                    return Response(encode_results(result), media_type=NPY)
                plain = batch_results(result)
                if plain is None:
                    return non_finite_response()
                return Response(orjson.dumps(plain), media_type="application/json")

            return await run_in_threadpool(answer)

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


# --- the transfers: one tensor (or three cameras) and N pairs of image vectors -------------

@dataclass(frozen=True)
class TransferNpy:
    """How one transfer route speaks .npy: its fixed part, the first array of the body
    (``fixed``, ``fixed_shape``), the names of its two item lists and of its answer, and the
    core operation."""

    fixed: str                       # "tensor" or "cameras"
    fixed_shape: tuple[int, ...]     # (3, 3, 3) or (3, 3, 4)
    fixed_words: str                 # how the OpenAPI names the fixed part
    inputs: tuple[str, str]          # ("lines_j", "lines_k"), ...
    output: str                      # "lines_i", ...
    compute: Callable[[Any, Any, Any], Any]     # (fixed, first, second) -> TransferResult

    @property
    def result_dtype(self) -> np.dtype[Any]:
        return np.dtype([(self.output, "<f8", (3,)), ("defined", "?"),
                         ("degeneracy", "u1")])


def _code_words() -> str:
    """The degeneracy codes of the .npy answers as the OpenAPI states them."""
    return ", ".join(f"{i} {c or 'none (defined)'}" for i, c in enumerate(TRANSFER_CODES))


# One byte per item: the code's index, in the order of TRANSFER_CODES (the names as bytes
# took 28 of the 53 bytes of a record, more than the vector).
CODE_WORDS = _code_words()


def parse_transfer(raw: bytes, spec: TransferNpy, limit: int) -> tuple[np.ndarray, np.ndarray]:
    """The two arrays of a transfer's .npy body, one after the other as ``np.save`` writes
    them to one file: ``spec.fixed`` (the tensor (3, 3, 3) or the cameras (3, 3, 4)), then the
    pairs (N, 2, 3). Checked as ``parse_array`` checks one array; the core checks the values
    (a zero tensor, a camera of rank < 3, a zero vector), as for JSON."""
    _require_magic(raw)
    shape, fortran, dtype, offset = _header_at(raw, 0)
    if shape != spec.fixed_shape:
        raise _invalid(f"the first .npy array must be the {spec.fixed}, of shape "
                       f"{spec.fixed_shape}; got {shape}")
    end = offset + math.prod(shape) * dtype.itemsize
    if end >= len(raw) or not raw.startswith(_MAGIC, end):
        raise MalformedNpy(f"The .npy body cannot be read: after the {spec.fixed} "
                           f"({math.prod(shape) * dtype.itemsize} bytes of data) it must hold "
                           f"a second .npy array, the pairs (N, 2, 3), and "
                           f"{max(len(raw) - end, 0)} bytes follow, not starting one")
    fixed = _data(raw, offset, shape, fortran, dtype)
    return fixed, parse_array(raw, (2, 3), limit, spec.inputs[0], "pairs", start=end)


def encode_transfer(r: Any, spec: TransferNpy) -> bytes:
    """The structured .npy array of a transfer's answer: per item the vector (zero where
    undefined), whether it is defined, and its degeneracy code's index (0 where defined)."""
    t = r.transfer
    out = np.empty(t.defined.shape, dtype=spec.result_dtype)
    out[spec.output] = t.values
    out["defined"] = t.defined
    out["degeneracy"] = t.codes
    buffer = io.BytesIO()
    np.save(buffer, out, allow_pickle=False)
    return buffer.getvalue()


def transfer_reply(spec: TransferNpy, result: Any, npy: bool) -> Response:
    """A transfer's answer: the JSON route's, or with ``npy`` the structured .npy array."""
    if npy:
        return Response(encode_transfer(result, spec), media_type=NPY)
    return transfer_answer(result, spec.output)


def transfer_route(spec: TransferNpy) -> type[APIRoute]:
    """A BulkRoute that also takes an .npy body (``parse_transfer``). Every other body is
    FastAPI's (BulkRoute's handler), whose endpoint answers in .npy when Accept asks for it
    (``transfer_reply``)."""

    class TransferRoute(BulkRoute):
        def get_route_handler(self) -> Callable[[Request], Coroutine[Any, Any, Response]]:
            json_handler = super().get_route_handler()

            async def handler(request: Request) -> Response:
                if _media(request.headers.get("content-type")) != NPY:
                    return await json_handler(request)
                with paused_gc():
                    raw = await request.body()
                    limit: int = request.app.state.settings.max_batch_items
                    try:
                        fixed, pairs = parse_transfer(raw, spec, limit)
                    except MalformedNpy as exc:
                        return problem_response("malformed_npy", str(exc))
                    npy = wants_npy(request)
                    return await computed(len(pairs), lambda: transfer_reply(
                        spec, spec.compute(fixed, pairs[:, 0], pairs[:, 1]), npy))

            return handler

    TransferRoute.__name__ = TransferRoute.__qualname__ = f"TransferRoute_{spec.output}"
    return TransferRoute


def transfer_openapi(spec: TransferNpy) -> dict[str, Any]:
    """The .npy content types of a transfer route (no parameter: the body holds it all, so
    that the clients generated for JSON keep their signatures)."""
    a, b = spec.inputs
    return {
        "requestBody": {"content": {NPY: _binary(
            f"Two .npy arrays one after the other, as numpy.save writes them to one file: "
            f"{spec.fixed_words}, a real array of shape {spec.fixed_shape}; then the pairs, a "
            f"real array of shape (N, 2, 3) whose item i is ({a}[i], {b}[i]).")}},
        "responses": {"200": {"content": {NPY: _binary(
            f"With Accept: application/x-npy, a structured .npy array with one record per "
            f"item and the fields {spec.output} (3 float64, zero where undefined), defined "
            f"(bool) and degeneracy (uint8, the code's number: {CODE_WORDS}); the "
            f"diagnostics are JSON only.")}}},
    }
