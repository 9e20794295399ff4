"""Shared translation between the geometry core's plain data and the wire schemas.

No mathematics here: only lists from arrays, nulls where the core says "undefined", and
the request limits that depend on the settings.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import orjson
from fastapi import Response

from app import geometry
from app.errors import RequestLimitError, non_finite_response

_NUMPY = orjson.OPT_SERIALIZE_NUMPY


def _fallback(x: Any) -> Any:
    # orjson writes C-contiguous float64 arrays itself; views that are not (a slice of the
    # epipoles, a transposed block) come here.
    if isinstance(x, np.ndarray):
        return x.tolist()
    raise TypeError(f"{type(x).__name__} is not JSON serialisable")


def diagnostics(d: geometry.Diagnostics) -> dict[str, Any]:
    """The ``diagnostics`` object of api_schemas.Diagnostics, in its field order."""
    return {"condition_numbers": d.condition, "degeneracies": d.degeneracies,
            "warnings": d.warnings}


def answer(payload: dict[str, Any], *numbers: Any,
           condition: dict[str, float] | None = None, nulls: int = 0) -> Response:
    """A route's JSON answer, written by orjson straight from the core's arrays.

    ``payload`` holds plain data and numpy arrays, keyed and ordered as the route's declared
    response model (which the OpenAPI publishes and the tests validate every answer
    against). ``numbers`` are the arrays and floats that go into it, and ``condition`` the
    diagnostics' condition numbers: when one is not finite, the answer is the
    non_finite_result problem, so that no response carries NaN or Infinity. Skipping the
    response model's construction and validation saves more than the geometry of a single
    item costs.

    orjson writes a non-finite float as the value ``null``, which in its compact output
    follows ``:``, ``[`` or ``,``; ``nulls`` is how many such values the payload holds by
    design (a nullable field's; the words "null lines" of a message follow a space and do
    not count), so an answer with no more than those had no non-finite number, and the
    numbers are looked at one by one only when it has more.
    """
    out = orjson.dumps(payload, default=_fallback, option=_NUMPY)
    if out.count(b":null") + out.count(b"[null") + out.count(b",null") > nulls:
        for x in numbers:
            if not bool(np.isfinite(x).all()):
                return non_finite_response()
        if condition and not all(math.isfinite(v) for v in condition.values()):
            return non_finite_response()
    return Response(out, media_type="application/json")


def nullable(values: np.ndarray, defined: np.ndarray) -> list[Any]:
    """Each row of ``values`` as a list, or None where ``defined`` is False."""
    rows = values.reshape(-1, values.shape[-1]).tolist()
    return [row if ok else None for row, ok in zip(rows, defined.reshape(-1).tolist(),
                                                   strict=True)]


def transfer_fields(r: geometry.operations.TransferResult, values: str) -> dict[str, Any]:
    """The body of a transfer response: the vectors under ``values`` (null where undefined),
    their degeneracy codes, and the diagnostics. Where every item is defined (the usual
    case) the vectors go to orjson as the array itself, rows of the same numbers."""
    t = r.transfer
    codes = t.degeneracies()
    vectors = (nullable(t.values, t.defined) if any(codes)
               else t.values.reshape(-1, t.values.shape[-1]))
    return {values: vectors, "degeneracies": codes, "diagnostics": diagnostics(r.diagnostics)}


def transfer_answer(r: geometry.operations.TransferResult, values: str) -> Response:
    """transfer_fields as the route's answer. Each item is null once by design, its vector
    where undefined (zero in ``values``), its degeneracy where defined; so the finiteness
    test of all of them is that of the defined ones."""
    t = r.transfer
    return answer(transfer_fields(r, values), t.values, condition=r.diagnostics.condition,
                  nulls=t.defined.size)


def limit_batch(limit: int, **batches: list[Any]) -> None:
    """Refuse a batch longer than TRIFOCAL_MAX_BATCH_ITEMS (the schema caps it at 100,000)."""
    for field, items in batches.items():
        if len(items) > limit:
            raise RequestLimitError(
                f"{field} has {len(items)} items; this service accepts at most {limit}",
                field=field,
            )
