"""Small linear solves of the optimiser's 4x4 tangent steps: across the items (``_lu``) and
on Python floats (``_lu_one``), both Gaussian elimination with partial pivoting where it is
needed."""

from __future__ import annotations

import numpy as np

from .._arrays import Array

_Factors = tuple[Array, tuple[Array, Array] | None]


def _lu(H: Array) -> _Factors:
    """LU factors of each H[..., k] (4, 4, K): the rows in pivot order with the multipliers
    below the diagonal, and (the items whose rows were exchanged, their order (4, len)), or
    None where none were.

    Without row exchanges where every pivot that gives is positive: then H is positive
    definite (its pivots are ratios of its leading minors) and elimination is stable without
    them, the usual case for Gauss-Newton matrices and for Newton matrices near a minimum.
    The other items with partial pivoting, as ``_lu_one`` (the first of equal pivots).
    Raises LinAlgError on a zero pivot, as np.linalg.solve did over a batch.
    """
    size = H.shape[0]
    a = H.copy()
    with np.errstate(divide="ignore", invalid="ignore"):    # items with a zero pivot:
        for k in range(size - 1):                           # pivoted below
            m = a[k + 1:, k] / a[k, k]
            a[k + 1:, k] = m
            a[k + 1:, k + 1:] -= m[:, None] * a[k, k + 1:]
    definite = np.all(a.reshape((size * size,) + a.shape[2:])[::size + 1] > 0, axis=0)
    if np.all(definite):
        return a, None
    other = np.flatnonzero(~definite)
    a[..., other], order = _lu_pivoted(np.take(H, other, axis=-1))
    return a, (other, order)


def _lu_pivoted(H: Array) -> tuple[Array, Array]:
    """``_lu`` with partial pivoting for every item."""
    a = H
    size, K = a.shape[0], a.shape[-1]
    order = np.broadcast_to(np.arange(size)[:, None], (size, K))
    items = np.arange(K)
    for k in range(size - 1):
        p = np.argmax(np.abs(a[k:, k]), axis=0)
        if p.any():
            perm = np.broadcast_to(np.arange(size)[:, None], (size, K)).copy()
            perm[k] = p + k
            perm[p + k, items] = k
            a = np.take_along_axis(a, perm[:, None], axis=0)
            order = np.take_along_axis(order, perm, axis=0)
        if not np.all(a[k, k]):
            raise np.linalg.LinAlgError("Singular matrix")
        m = a[k + 1:, k] / a[k, k]
        a[k + 1:, k] = m
        a[k + 1:, k + 1:] -= m[:, None] * a[k, k + 1:]
    if not np.all(a[-1, -1]):
        raise np.linalg.LinAlgError("Singular matrix")
    return a, order


def _lu_solve(factors: _Factors, y: Array) -> Array:
    """x (4, K) with H x = y (4, K) from ``_lu(H)``."""
    r, pivoted = factors
    if pivoted is not None:
        other, order = pivoted
        y = y.copy()
        y[:, other] = np.take_along_axis(y[:, other], order, axis=0)
    y0, y1, y2, y3 = y
    y1 = y1 - r[1, 0] * y0
    y2 = y2 - (r[2, 0] * y0 + r[2, 1] * y1)
    y3 = (y3 - (r[3, 0] * y0 + r[3, 1] * y1 + r[3, 2] * y2)) / r[3, 3]
    y2 = (y2 - r[2, 3] * y3) / r[2, 2]
    y1 = (y1 - r[1, 2] * y2 - r[1, 3] * y3) / r[1, 1]
    y0 = (y0 - r[0, 1] * y1 - r[0, 2] * y2 - r[0, 3] * y3) / r[0, 0]
    return np.stack([y0, y1, y2, y3])


_LU = tuple[list[list[float]], list[int]]


def _lu_one(A: list[list[float]]) -> _LU:
    """The LU factors of a small square matrix by Gaussian elimination with partial pivoting
    (what LAPACK's getrf does for so small a matrix; the first of equal pivots): the rows in
    pivot order with the multipliers below the diagonal, and that order. On Python floats:
    inside the server a cold LAPACK call costs a request several times its arithmetic.
    Raises LinAlgError on a zero pivot, as np.linalg.inv and solve do."""
    size = len(A)
    a = [row[:] for row in A]
    order = list(range(size))
    for k in range(size):
        p, big = k, abs(a[k][k])
        for i in range(k + 1, size):
            v = abs(a[i][k])
            if v > big:
                p, big = i, v
        if big == 0.0:
            raise np.linalg.LinAlgError("Singular matrix")
        if p != k:
            a[k], a[p] = a[p], a[k]
            order[k], order[p] = order[p], order[k]
        rk = a[k]
        pivot = rk[k]
        rest = range(k + 1, size)
        for i in rest:
            ri = a[i]
            m = ri[k] / pivot
            ri[k] = m
            for j in rest:
                ri[j] -= m * rk[j]
    return a, order


def _lu_solve_one(factors: _LU, b: list[float]) -> list[float]:
    """x with A x = b from ``_lu_one(A)`` of a 4x4 A."""
    (r0, r1, r2, r3), order = factors
    y0, y1, y2, y3 = [b[i] for i in order]
    y1 -= r1[0] * y0
    y2 -= r2[0] * y0 + r2[1] * y1
    y3 -= r3[0] * y0 + r3[1] * y1 + r3[2] * y2
    y3 /= r3[3]
    y2 = (y2 - r2[3] * y3) / r2[2]
    y1 = (y1 - r1[2] * y2 - r1[3] * y3) / r1[1]
    y0 = (y0 - r0[1] * y1 - r0[2] * y2 - r0[3] * y3) / r0[0]
    return [y0, y1, y2, y3]
