"""Lines of P^3 in Plücker coordinates (paper section 2, Props. 1-5; docs/conventions.md §1).

Order of the six coordinates: (L12, L13, L14, L23, L24, L34), 0-based pairs PLUCKER_PAIRS.
"""

from __future__ import annotations

import numpy as np

from ._arrays import Array, norm

PLUCKER_PAIRS = ((0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3))
_I = np.array([p[0] for p in PLUCKER_PAIRS])
_J = np.array([p[1] for p in PLUCKER_PAIRS])

# Matrix of the inner product, eq. 4: [L|L'] = L W L'.
INNER = np.zeros((6, 6))
for _a, _b, _s in ((0, 5, 1.0), (1, 4, -1.0), (2, 3, 1.0)):
    INNER[_a, _b] = INNER[_b, _a] = _s
INNER.setflags(write=False)

# Coordinates of a meet from the 2x2 minors s_ij of two planes: (s34, -s24, s23, s14, -s13, s12).
_MEET_ORDER = np.array([5, 4, 3, 2, 1, 0])
_MEET_SIGN = np.array([1.0, -1.0, 1.0, 1.0, -1.0, 1.0])


def _minors(a: Array, b: Array) -> Array:
    out: Array = a[..., _I] * b[..., _J] - a[..., _J] * b[..., _I]
    return out


def join(a: Array, b: Array) -> Array:
    """Line through points a, b: ``L_ij = a_i b_j - a_j b_i``.

    a, b : shape (..., 4); returns shape (..., 6). Zero when the points coincide.
    """
    return _minors(np.asarray(a, float), np.asarray(b, float))


def meet(p: Array, q: Array) -> Array:
    """Line of intersection of planes p, q (docs/conventions.md §1, so Prop. 4 holds exactly).

    p, q : shape (..., 4); returns shape (..., 6). Zero when the planes coincide.
    """
    s = _minors(np.asarray(p, float), np.asarray(q, float))
    out: Array = s[..., _MEET_ORDER] * _MEET_SIGN
    return out


def inner(l1: Array, l2: Array) -> Array:
    """The inner product ``[L|L']`` of eq. 4. Shapes (..., 6) -> (...)."""
    out: Array = np.einsum("...i,ij,...j->...", l1, INNER, l2)
    return out


def _relative_inner(l1: Array, l2: Array) -> Array:
    n = norm(l1) * norm(l2)
    out: Array = np.abs(inner(l1, l2)) / np.where(n == 0, 1.0, n)
    return out


def is_line(v: Array, tol: float = 1e-10) -> Array:
    """Prop. 1: a non-zero 6-vector is a line iff ``[L|L] = 0`` (relative to ``|L|^2``)."""
    v = np.asarray(v, float)
    result: Array = (_relative_inner(v, v) <= tol) & (norm(v) > 0)
    return result


def coplanar(l1: Array, l2: Array, tol: float = 1e-10) -> Array:
    """Prop. 5: two lines are coplanar iff ``[L|L'] = 0`` (relative to ``|L||L'|``)."""
    result: Array = _relative_inner(np.asarray(l1, float), np.asarray(l2, float)) <= tol
    return result


_KEEP = np.array([(1, 2, 3), (0, 2, 3), (0, 1, 3), (0, 1, 2)])
_ALTERNATE = np.array([1.0, -1.0, 1.0, -1.0])


def centre_of_rows(m: Array) -> Array:
    """Signed 3x3 minors of a (..., 3, 4) matrix: its null vector (Prop. 7)."""
    from ._arrays import det3

    sub = np.swapaxes(np.asarray(m, float)[..., :, _KEEP], -3, -2)   # (..., 4, 3, 3)
    out: Array = det3(sub) * _ALTERNATE
    return out
