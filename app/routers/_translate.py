"""Shared translation between the geometry core's plain data and the wire schemas.

No mathematics here: only lists from arrays, nulls where the core says "undefined", and
the request limits that depend on the settings.
"""

from __future__ import annotations

from typing import Annotated, Any

import numpy as np
from fastapi import Depends, Request

from api_schemas import Diagnostics
from app import geometry
from app.errors import RequestLimitError


def diagnostics(d: geometry.Diagnostics) -> Diagnostics:
    return Diagnostics.model_validate(
        {
            "condition_numbers": d.condition,
            "degeneracies": d.degeneracies,
            "warnings": d.warnings,
        }
    )


def nullable(values: np.ndarray, defined: np.ndarray) -> list[Any]:
    """Each row of ``values`` as a list, or None where ``defined`` is False."""
    rows = values.reshape(-1, values.shape[-1]).tolist()
    return [row if ok else None for row, ok in zip(rows, defined.reshape(-1).tolist(),
                                                   strict=True)]


def transfer_fields(r: geometry.operations.TransferResult, values: str) -> dict[str, Any]:
    """The body of a transfer response: the vectors under ``values`` (null where undefined),
    their degeneracy codes, and the diagnostics."""
    t = r.transfer
    return {values: nullable(t.values, t.defined), "degeneracies": t.degeneracies(),
            "diagnostics": diagnostics(r.diagnostics)}


def _batch_limit(request: Request) -> int:
    limit: int = request.app.state.settings.max_batch_items
    return limit


# The configured TRIFOCAL_MAX_BATCH_ITEMS, as a dependency of the batch routes.
BatchLimit = Annotated[int, Depends(_batch_limit)]


def limit_batch(limit: int, **batches: list[Any]) -> None:
    """Refuse a batch longer than TRIFOCAL_MAX_BATCH_ITEMS (the schema caps it at 100,000)."""
    for field, items in batches.items():
        if len(items) > limit:
            raise RequestLimitError(
                f"{field} has {len(items)} items; this service accepts at most {limit}",
                field=field,
            )
