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


def floats(v: Any) -> bool:
    """Whether v is a lane of Python floats (or bools), not of arrays."""
    return not isinstance(v, np.ndarray)


def sqrt(v: Any) -> Any:
    return math.sqrt(v) if floats(v) else np.sqrt(v)


def copysign(v: Any, s: Any) -> Any:
    return math.copysign(v, s) if floats(s) else np.copysign(v, s)


def where(m: Any, u: Any, v: Any) -> Any:
    """u where the mask m holds, v elsewhere."""
    if floats(m):
        return u if m else v
    return np.where(m, u, v)


def maximum(u: Any, v: Any) -> Any:
    return max(u, v) if floats(u) else np.maximum(u, v)


def negate(m: Any) -> Any:
    return not m if floats(m) else ~m


def count(m: Any) -> int:
    """How many items the mask m holds for."""
    return int(m) if floats(m) else int(np.count_nonzero(m))


def finite(v: Any) -> Any:
    return math.isfinite(v) if floats(v) else np.isfinite(v)


def take(m: Any, lanes: tuple[Any, ...]) -> tuple[Any, ...]:
    """The items of each lane where the mask (K,) holds (arrays only: a float lane is one
    item, which a loop either keeps whole or ends)."""
    return tuple(np.compress(m, np.stack(lanes), axis=-1))


def pick(m: Any, u: tuple[Any, ...], v: tuple[Any, ...]) -> tuple[Any, ...]:
    """Lane by lane, u where the mask m holds and v elsewhere."""
    if floats(m):
        return u if m else v
    return tuple(np.where(m, np.stack(u), np.stack(v)))
