"""The few operations of the optimiser's lanes that Python floats and numpy arrays spell apart.

The optimiser's per-item arithmetic is written once, as straight-line ``+ - * /`` on lanes
(docs/architecture.md): a lane is a Python float for one tensor or an array (K,) over the
items of a batch, and a mask a Python bool or a boolean array. Both kinds give the same IEEE
results operation by operation (numpy's elementwise float64 arithmetic and ``np.sqrt`` round
as Python's does), so one tensor and a batch take the same steps to the last bit. What the two
kinds spell differently is gathered here: square roots, selections, counts and negations of
masks (``~`` on a Python bool is an integer).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

_ARRAY = np.ndarray


def floats(v: Any) -> bool:
    """Whether v is a lane of Python floats (or bools), not of arrays."""
    return not isinstance(v, _ARRAY)


def sqrt(v: Any) -> Any:
    return np.sqrt(v) if isinstance(v, _ARRAY) else math.sqrt(v)


def copysign(v: Any, s: Any) -> Any:
    return np.copysign(v, s) if isinstance(s, _ARRAY) else math.copysign(v, s)


def where(m: Any, u: Any, v: Any) -> Any:
    """u where the mask m holds, v elsewhere."""
    if isinstance(m, _ARRAY):
        return np.where(m, u, v)
    return u if m else v


def maximum(u: Any, v: Any) -> Any:
    return np.maximum(u, v) if isinstance(u, _ARRAY) else max(u, v)


def minimum(u: Any, v: Any) -> Any:
    return np.minimum(u, v) if isinstance(u, _ARRAY) else min(u, v)


def negate(m: Any) -> Any:
    return ~m if isinstance(m, _ARRAY) else not m


def count(m: Any) -> int:
    """How many items the mask m holds for."""
    return int(np.count_nonzero(m)) if isinstance(m, _ARRAY) else int(m)


def finite(v: Any) -> Any:
    return np.isfinite(v) if isinstance(v, _ARRAY) else math.isfinite(v)


def size(v: Any) -> int:
    """How many items the lane v has."""
    return v.size if isinstance(v, _ARRAY) else 1


def take(m: Any, lanes: tuple[Any, ...]) -> tuple[Any, ...]:
    """The items of each lane where the mask (K,) holds (arrays only: a float lane is one
    item, which a loop either keeps whole or ends). Lane by lane: stacking them first costs
    more than the gathers (79 lanes of 90 items: 37 us against 20)."""
    idx = np.flatnonzero(m)
    return tuple(v.take(idx) for v in lanes)


def pick(m: Any, u: tuple[Any, ...], v: tuple[Any, ...]) -> tuple[Any, ...]:
    """Lane by lane, u where the mask m holds and v elsewhere."""
    if isinstance(m, _ARRAY):
        return tuple(np.where(m, a, b) for a, b in zip(u, v, strict=True))
    return u if m else v
