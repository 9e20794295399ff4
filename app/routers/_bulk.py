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
import json
import math
import re
import threading
import time
from collections.abc import Callable, Coroutine, Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from functools import cache
from typing import Any

import numpy as np
import orjson
from fastapi import Request, Response
from fastapi.exceptions import RequestValidationError
from fastapi.routing import APIRoute
from pydantic import BaseModel, ConfigDict, Field, TypeAdapter, ValidationError, field_validator
from starlette.concurrency import run_in_threadpool

from api_schemas import (
    EpipolarTransferRequest,
    LineTransferRequest,
    PointTransferRequest,
    TensorCheckBatchRequest,
)
from app.errors import (
    MAX_LISTED_ERRORS,
    CappedValidationError,
    RequestLimitError,
    deadline_response,
    geometry_response,
    invalid_response,
    limit_response,
    non_finite_response,
    problem_response,
)
from app.geometry import view_conditioning
from app.geometry.errors import DeadlineExceeded, GeometryError
from app.geometry.transfer import TRANSFER_CODES
from app.middleware import REQUEST_DEADLINE

from ._translate import INLINE_ITEMS, computed, limit_batch, transfer_answer

NPY = "application/x-npy"
FAMILIES = ("rank", "epipolar", "vertical", "row", "column", "extended_rank")
# One record per tensor, the same fields whatever the options: `distance` is NaN when the
# request asked for no distance (null in JSON).
RESULT_FIELDS: list[tuple[str, str]] = (
    [("is_trifocal", "?"), ("distance", "<f8")]
    + [(f"{f}_{what}", kind) for f in FAMILIES for what, kind in (("max", "<f8"),
                                                                   ("satisfied", "?"))]
    + [(f"theorem{n}_{what}", "?") for n in (4, 5)
       for what in ("satisfied", "hypotheses_hold", "certified")]
)


# A positive decimal number below 10^9 (so that every one the pattern admits is a finite,
# positive float: the OpenAPI states the same pattern), six of them.
_SIZE = r"(?:0*[1-9][0-9]{0,8}(?:\.[0-9]{1,12})?|0*\.[0-9]{0,11}[1-9][0-9]{0,11})"
SIX_SIZES = re.compile(f"{_SIZE}(?:,{_SIZE}){{5}}")


class NpyOptions(BaseModel):
    """Query options of an .npy request (a JSON body carries them itself)."""

    model_config = ConfigDict(extra="ignore")
    tolerance: float = Field(default=1e-8, gt=0, le=1, allow_inf_nan=False)
    distance: bool = True
    # "w1,h1,w2,h2,w3,h3": the JSON body's image_sizes, flat, for a body that has no fields
    image_sizes: str | None = None

    @field_validator("image_sizes")
    @classmethod
    def _six_sizes(cls, v: str | None) -> str | None:
        if v is not None and not SIX_SIZES.fullmatch(v):
            raise ValueError("image_sizes is six positive decimal numbers w1,h1,w2,h2,w3,h3 "
                             "(pixels, below 10^9)")
        return v

    def sizes(self) -> list[list[float]] | None:
        if self.image_sizes is None:
            return None
        flat = [float(x) for x in self.image_sizes.split(",")]
        return [flat[0:2], flat[2:4], flat[4:6]]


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


# A JSON body up to this size is parsed and validated on the event loop, by FastAPI's own
# path (a few ms at most, and the errors it can hold are few); a larger one in the thread
# pool, within the request deadline, with its validation errors capped (validate_bulk).
INLINE_BYTES = 64 * 1024
# Items validated per pydantic call: the errors of one chunk are all that is ever built
# beyond the listed ones (at most 256 x 27 for tensors of strings).
CHUNK = 256


class MalformedJson(Exception):
    """A body sent as JSON that is not JSON (answered 400 malformed_json)."""


def parse_json(raw: bytes) -> Any:
    """The JSON document ``raw``: by orjson, or where it refuses (NaN literals, numbers past
    the doubles, ...) by json.loads as FastAPI would; MalformedJson when neither reads it."""
    doc = loads(raw)
    if doc is not None or raw.strip() == b"null":
        return doc
    try:
        return json.loads(raw)
    except (json.JSONDecodeError, UnicodeDecodeError, RecursionError) as exc:
        where = f" at character {exc.pos}" if isinstance(exc, json.JSONDecodeError) else ""
        reason = exc.msg if isinstance(exc, json.JSONDecodeError) else "invalid JSON"
        raise MalformedJson(f"The body is not valid JSON: {reason}{where}.") from None


@cache
def _items_adapter(model: type[BaseModel], field: str) -> TypeAdapter[Any]:
    """Validates the items of ``model.field`` (a list) as the model does, strict, without
    the list's own length bounds (the service's limit is TRIFOCAL_MAX_BATCH_ITEMS)."""
    annotation: Any = model.model_fields[field].annotation
    return TypeAdapter(annotation, config=ConfigDict(strict=True))


def _check_deadline(deadline: float | None) -> None:
    if deadline is not None and time.monotonic() > deadline:
        raise DeadlineExceeded("the request ran past its deadline")


def validate_bulk(model: type[BaseModel], doc: Any, fields: tuple[str, ...], limit: int,
                  deadline: float | None) -> Any:
    """``doc`` (parsed JSON) validated as ``model``, whose ``fields`` are lists of items.

    Each list is first counted (RequestLimitError past ``limit``, before any validation),
    then validated ``CHUNK`` items at a time: of the errors only the first
    MAX_LISTED_ERRORS are built, the others counted (CappedValidationError), and the
    deadline is looked at between chunks. The other fields are validated by the model
    itself, with each list cut to one item; the model is then assembled from the parts, each
    validated once. A body of 100,000 tensors whose 2.7 million entries are strings is
    answered in about as long as a valid one takes to validate, and holds one chunk's
    errors at a time (before: 2.7 million errors built, 45-75 s, 5 GB)."""
    if not isinstance(doc, dict):
        return _whole(model, doc)
    lists = [f for f in fields if isinstance(doc.get(f), list) and doc[f]]
    for f in lists:
        if len(doc[f]) > limit:
            raise RequestLimitError(f"{f} has {len(doc[f])} items; this service accepts at "
                                    f"most {limit}", field=f)
    errors: list[Any] = []
    total = 0
    validated: dict[str, list[Any]] = {}
    for f in lists:
        adapter = _items_adapter(model, f)
        items = doc[f]
        out: list[Any] = []
        for start in range(0, len(items), CHUNK):
            _check_deadline(deadline)
            try:
                chunk = adapter.validate_python(items[start:start + CHUNK])
            except ValidationError as exc:
                total += exc.error_count()
                room = MAX_LISTED_ERRORS - len(errors)
                if room > 0:
                    for e in exc.errors(include_url=False, include_input=False)[:room]:
                        index = start + int(e["loc"][0])
                        errors.append({**e, "loc": ("body", f, index, *e["loc"][1:])})
                continue
            if not total:
                out.extend(chunk)
        validated[f] = out
    try:
        small = model.model_validate({**doc, **{f: doc[f][:1] for f in lists}})
    except ValidationError as exc:
        # the lists' items were counted above: only the other fields' errors count here
        others = [{**e, "loc": ("body", *e["loc"])}
                  for e in exc.errors(include_url=False, include_input=False)
                  if not (e["loc"] and e["loc"][0] in validated and len(e["loc"]) > 1)]
        total += len(others)
        errors += others[:MAX_LISTED_ERRORS - len(errors)]
        small = None
    if total or small is None:
        raise CappedValidationError(errors, max(total, len(errors)))
    values = {name: getattr(small, name) for name in small.model_fields_set}
    values.update(validated)
    return model.model_construct(_fields_set=small.model_fields_set, **values)


def _whole(model: type[BaseModel], doc: Any) -> Any:
    """A body that is no object: the model's own (single) error."""
    try:
        return model.model_validate(doc)
    except ValidationError as exc:
        errors = [{**e, "loc": ("body", *e["loc"])}
                  for e in exc.errors(include_url=False, include_input=False)]
        raise CappedValidationError(errors[:MAX_LISTED_ERRORS], exc.error_count()) from None


def refusal(exc: Exception) -> Response:
    """The answer to an exception of the bulk path, built where it was raised (in the
    thread), so that no exception carrying the body's frames leaves it."""
    if isinstance(exc, CappedValidationError):
        return invalid_response(exc.errors(), exc.total)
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


REFUSED = (CappedValidationError, RequestLimitError, GeometryError, DeadlineExceeded)


async def in_thread(request: Request, started: float, work: Callable[[], Response]
                    ) -> Response:
    """``work()`` in the thread pool under the deadline of the request ``started`` then
    (REQUEST_DEADLINE, which the core reads); the refusals it raises answered there."""
    timeout: float = request.app.state.settings.request_timeout_s
    token = REQUEST_DEADLINE.set(started + timeout)

    def guarded() -> Response:
        try:
            return work()
        except (*REFUSED, MalformedNpy, MalformedJson) as exc:
            return refusal(exc)

    try:
        return await run_in_threadpool(guarded)
    finally:
        REQUEST_DEADLINE.reset(token)


def bulk_paths(routes: Iterable[Any], depth: int = 0) -> list[str]:
    """The paths of the batch routes, which take bodies up to TRIFOCAL_MAX_BODY_BYTES
    (through FastAPI's included routers, whose effective routes carry the full path)."""
    found: list[str] = []
    for r in routes:
        if isinstance(getattr(r, "original_route", r), BulkRoute | CheckBatchRoute):
            found.append(r.path)
        if depth < 5 and hasattr(r, "effective_candidates"):
            found += bulk_paths(r.effective_candidates(), depth + 1)
    return found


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
    raise _Unsupported(f"its format version is {version[0]}.{version[1]}; numpy writes 1.0, "
                       "2.0 or 3.0")


class _Unsupported(ValueError):
    """An .npy version this service does not read."""


_BAD_HEADER = (
    "The .npy body cannot be read: its header is not an .npy header (after the magic "
    "bytes and version, a length and a Python dict literal with the keys 'descr' (a dtype "
    "string such as '<f8'), 'fortran_order' (True or False) and 'shape' (a tuple of "
    "integers), as numpy.save writes it).")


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
    except _Unsupported as exc:
        raise MalformedNpy(f"The .npy body cannot be read: {exc}") from None
    except (ValueError, OSError, EOFError, SyntaxError, TypeError):
        # numpy's own messages quote the header's parse (object reprs such as
        # "<ast.Call object at 0x...>"): say what is expected instead.
        raise MalformedNpy(_BAD_HEADER) from None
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
    out = np.zeros(r.is_trifocal.shape, dtype=RESULT_FIELDS)
    out["is_trifocal"] = r.is_trifocal
    out["distance"] = proj.distance if proj is not None else np.nan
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

    The body is read here and everything else happens in one trip to the thread pool,
    within the request deadline: the JSON parse (orjson) and its validation capped at the
    errors listed (``validate_bulk``), or the .npy header checks; the check (the core looks
    at the deadline between blocks), and the answer written by orjson from the core's
    arrays (for 10,000 tensors FastAPI's own path, json.loads then the response model, cost
    more than the check itself). Bodies that are neither JSON nor .npy, and empty ones, go
    to FastAPI's handling, which answers them as on every other route."""

    def get_route_handler(self) -> Callable[[Request], Coroutine[Any, Any, Response]]:
        json_handler = super().get_route_handler()

        async def handler(request: Request) -> Response:
            with paused_gc():
                return await bulk(request)

        async def bulk(request: Request) -> Response:
            started = time.monotonic()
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
            npy = wants_npy(request)
            deadline = started + request.app.state.settings.request_timeout_s

            def answer() -> Response:         # one trip to the thread pool
                tensors: Any
                conditioning: tuple[Any, Any]
                if npy_body:
                    tensors = parse_tensors(raw, limit)
                    tolerance, distance = options.tolerance, options.distance
                    conditioning = (options.sizes(), None)
                else:
                    body = validate_bulk(TensorCheckBatchRequest, parse_json(raw),
                                         ("tensors",), limit, deadline)
                    tensors, tolerance, distance = body.tensors, body.tolerance, body.distance
                    conditioning = (body.image_sizes, body.normalisations)
                result = run_check_batch(tensors, tolerance, distance, *conditioning)
                del tensors
                _check_deadline(deadline)     # before the answer is written (seconds at 10^5)
                if npy:
                    return Response(encode_results(result), media_type=NPY)
                plain = batch_results(result)
                if plain is None:
                    return non_finite_response()
                return Response(orjson.dumps(plain), media_type="application/json")

            return await in_thread(request, started, answer)

        return handler


# What an .npy array of the request may be, as parse_array checks it (tests/api/test_npy.py
# sends each of these).
NPY_ACCEPTS = (
    "Accepted: .npy format version 1.0, 2.0 or 3.0 (numpy.save, no pickle); any real "
    "dtype, that is floats (float16, float32, float64, longdouble) and signed or unsigned "
    "integers of any width; either byte order (little- or big-endian); C or Fortran order. "
    "The values are converted to float64; one past float64's range is refused as not "
    "finite, as NaN and infinities are. Refused: bool, complex, structured and object "
    "dtypes, other shapes, and data longer or shorter than the header says.")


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
        {"name": "image_sizes", "in": "query", "required": False,
         "description": "For an application/x-npy body: the image sizes of views (i, j, k) "
                        "as w1,h1,w2,h2,w3,h3 in pixels, as a JSON body's image_sizes: the "
                        "distance and residuals are then those of the tensors in conditioned "
                        "coordinates (docs/api.md, conditioned coordinates).",
         "schema": {"type": "string", "pattern": f"^{SIX_SIZES.pattern}$",
                    "example": "768,576,768,576,768,576"}},
    ],
    "requestBody": {"content": {NPY: _binary(
        "An .npy file (numpy.save) of a real array of shape (N, 3, 3, 3): N tensors "
        "T[n][u][v]. " + NPY_ACCEPTS)}},
    "responses": {"200": {"content": {NPY: _binary(
        "With Accept: application/x-npy, a structured .npy array with one record per "
        "tensor and the fields " + ", ".join(n for n, _ in RESULT_FIELDS) + ", whatever the "
        "options: distance is NaN where it was not computed (distance=false; null in JSON). "
        "The theorems' details in words are JSON only.")}}},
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
    # (fixed, first, second, the views' conditioning or None) -> TransferResult
    compute: Callable[[Any, Any, Any, Any], Any]
    conditioned: bool = False        # takes image_sizes / normalisations (the tensor's routes)

    def conditioning(self, body: Any) -> Any:
        """The views' normalising homographies a JSON body asks for (None: none)."""
        if not self.conditioned:
            return None
        return view_conditioning(getattr(body, "image_sizes", None),
                                 getattr(body, "normalisations", None))

    def npy_conditioning(self, request: Request) -> Any:
        """Those an .npy body's query asks for (image_sizes=w1,h1,...,h3), as check/batch."""
        if not self.conditioned or "image_sizes" not in request.query_params:
            return None
        try:
            sizes = NpyOptions.model_validate(
                {"image_sizes": request.query_params["image_sizes"]}).sizes()
        except ValidationError as exc:
            raise RequestValidationError(
                [{**e, "loc": ("query", *e["loc"])} for e in exc.errors()]) from None
        return view_conditioning(sizes)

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


# The JSON request model of each transfer, by its answer's field.
TRANSFER_MODELS: dict[str, type[BaseModel]] = {
    "lines_i": LineTransferRequest,
    "points_k": PointTransferRequest,
    "points_3": EpipolarTransferRequest,
}


def _declared(request: Request) -> int:
    """The request's Content-Length, -1 without one (chunked)."""
    value = request.headers.get("content-length")
    try:
        return int(value) if value is not None else -1
    except ValueError:
        return -1


def transfer_route(spec: TransferNpy) -> type[APIRoute]:
    """A BulkRoute that also takes an .npy body (``parse_transfer``). Every other body is
    FastAPI's (BulkRoute's handler), whose endpoint answers in .npy when Accept asks for it
    (``transfer_reply``)."""

    class TransferRoute(BulkRoute):
        def get_route_handler(self) -> Callable[[Request], Coroutine[Any, Any, Response]]:
            json_handler = super().get_route_handler()

            async def handler(request: Request) -> Response:
                media = _media(request.headers.get("content-type"))
                if media != NPY:
                    if not _is_json(media):
                        return await json_handler(request)
                    if 0 <= _declared(request) <= INLINE_BYTES:
                        return await small_json(request)
                    return await large_json(request)
                with paused_gc():
                    H = spec.npy_conditioning(request)
                    raw = await request.body()
                    limit: int = request.app.state.settings.max_batch_items
                    try:
                        fixed, pairs = parse_transfer(raw, spec, limit)
                    except MalformedNpy as exc:
                        return problem_response("malformed_npy", str(exc))
                    npy = wants_npy(request)
                    return await computed(len(pairs), lambda: transfer_reply(
                        spec, spec.compute(fixed, pairs[:, 0], pairs[:, 1], H), npy))

            async def small_json(request: Request) -> Response:
                # A body of a few items (one line, as most clients send): the model
                # validated from the bytes and the transfer computed here, as the endpoint
                # would; a body the model refuses goes FastAPI's way, which words it.
                model = TRANSFER_MODELS.get(spec.output)
                raw = await request.body()
                if model is None or not raw:
                    return await json_handler(request)
                try:
                    body = model.model_validate_json(raw)
                except ValidationError:
                    return await json_handler(request)
                items = {name: getattr(body, name) for name in spec.inputs}
                limit_batch(request.app.state.settings.max_batch_items, **items)
                a, b = items.values()
                npy = wants_npy(request)

                H = spec.conditioning(body)

                def work() -> Response:
                    return transfer_reply(
                        spec, spec.compute(getattr(body, spec.fixed), a, b, H), npy)

                if len(a) <= INLINE_ITEMS:         # a few objects: the collector stays on
                    return work()
                with paused_gc():
                    return await computed(len(a), work)

            async def large_json(request: Request) -> Response:
                started = time.monotonic()
                with paused_gc():
                    raw = await request.body()
                    if len(raw) <= INLINE_BYTES or raw.lstrip()[:1] != b"{":
                        return await json_handler(request)     # it reads the same body
                    settings = request.app.state.settings
                    limit: int = settings.max_batch_items
                    deadline = started + settings.request_timeout_s
                    npy = wants_npy(request)

                    def work() -> Response:
                        body = validate_bulk(TRANSFER_MODELS[spec.output], parse_json(raw),
                                             spec.inputs, limit, deadline)
                        a, b = (getattr(body, name) for name in spec.inputs)
                        return transfer_reply(spec, spec.compute(
                            getattr(body, spec.fixed), a, b, spec.conditioning(body)), npy)

                    return await in_thread(request, started, work)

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
            f"real array of shape (N, 2, 3) whose item i is ({a}[i], {b}[i]). "
            + (f"The query may add image_sizes=w1,h1,w2,h2,w3,h3 (pixels; the pattern "
               f"{SIX_SIZES.pattern}), with a JSON body's image_sizes' effect. "
               if spec.conditioned else "")
            + NPY_ACCEPTS)}},
        "responses": {"200": {"content": {NPY: _binary(
            f"With Accept: application/x-npy, a structured .npy array with one record per "
            f"item and the fields {spec.output} (3 float64, zero where undefined), defined "
            f"(bool) and degeneracy (uint8, the code's number: {CODE_WORDS}); the "
            f"diagnostics are JSON only.")}}},
    }
