"""The objective of the distance and its derivatives, on lanes of both kinds.

The derivatives come in closed form from 3x3 quantities. For unit a, b,
``f = |T|^2 - a^T A a - b^T B b + sum_n c_n^2`` with ``A = sum_n T_n T_n^T``,
``B = sum_n T_n^T T_n`` and ``c_n = a^T T_n b = x^T S_n x / 2``, where x = (a, b) and
``S_n = [[0, T_n], [T_n^T, 0]]``, whose gradient is ``Z_n = S_n x = (T_n b, T_n^T a)``. With
``N = -blockdiag(A, B)``, half the gradient in R^6 is ``g = N x + sum_n c_n Z_n`` and half the
Hessian ``N + sum_n (Z_n Z_n^T + c_n S_n)``; the Gauss-Newton matrix (J^T J of the residual) is
``N + sum_n Z_n Z_n^T`` with the signs of its diagonal blocks flipped. On S^2 x S^2 both act
on the tangent space through the projector P, plus ``diag(s_a I, s_b I)`` with
``s = -x . g`` per sphere. The objective itself is always evaluated from R, which keeps its
relative accuracy when f is tiny.

The pieces here serve both loops: over many tensors the items are the last axis of every array
(T as (3, 3, 3, K), x = (a, b) as (2, 3, K)), over one tensor they are Python floats
(``_TensorOne``: inside the server a numpy call over one tensor costs more than its arithmetic).
"""

from __future__ import annotations

import math
import operator
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from .._arrays import Array

# Converged when a step would lower f/2 by at most PRED_TOL f (or is shorter than 1e-12).
PRED_TOL = 1e-12

_EYE = np.eye(3)

_Vec = list[float]
_Mat = list[list[float]]


class Ends(NamedTuple):
    """Where the runs of a batch of K tensors ended."""

    a: Array            # (K, 3) unit e21
    b: Array            # (K, 3) unit e31
    f: Array            # (K,) |R|^2
    conv: Array         # (K,) converged
    its: Array          # (K,) iterations
    R: Array            # (K, 3, 3, 3) the residual Q_a T Q_b at (a, b)


def _projector(x: Array) -> Array:
    out: Array = _EYE - x[..., :, None] * x[..., None, :]
    return out


def residual(T: Array, a: Array, b: Array) -> Array:
    """``Q_a T[n] Q_b`` for unit a, b: the part of T no tensor with these epipoles explains."""
    out: Array = _projector(a)[..., None, :, :] @ T @ _projector(b)[..., None, :, :]
    return out


def _sum_squares(R: Array) -> Array:
    out: Array = np.einsum("knuv,knuv->k", R, R)
    return out


def _residual_items(T: Array, x: Array, Z: Array, c: Array) -> Array:
    """``Q_a T_n Q_b = T_n - a (T_n^T a - c_n b)^T - (T_n b) b^T`` (3, 3, 3, K) for T
    (3, 3, 3, K) at x = (a, b) (2, 3, K), with Z, c of ``_contractions``."""
    a, b = x
    w = Z[1] - c[:, None] * b
    out: Array = a[:, None] * w[:, None]            # two temporaries of T's size, not four
    np.subtract(T, out, out=out)
    out -= Z[0][:, :, None] * b
    return out


def _contractions(T: Array, x: Array) -> tuple[Array, Array]:
    """Z (2, 3, 3, K) with Z[0, n] = T_n b and Z[1, n] = T_n^T a, and c (3, K) with
    c_n = a . T_n b, for T (3, 3, 3, K) at x = (a, b) (2, 3, K)."""
    Z = np.empty((2,) + T.shape[:2] + T.shape[3:])
    np.einsum("nuvk,vk->nuk", T, x[1], out=Z[0])
    np.einsum("nuvk,uk->nvk", T, x[0], out=Z[1])
    c: Array = np.einsum("nuk,uk->nk", Z[0], x[0])
    return Z, c


def _closed_form(T2: Array, Z: Array, c: Array) -> Array:
    """f = |T|^2 - sum_n (|T_n b|^2 + |T_n^T a|^2 - c_n^2) (K,), for T2 = |T|^2 and Z, c
    of ``_contractions``: |Q_a T Q_b|^2 to an absolute error of order eps |T|^2."""
    out: Array = T2 - np.einsum("snuk,snuk->k", Z, Z) + np.einsum("nk,nk->k", c, c)
    return out


def _compress(keep: Array, v: Array) -> Array:
    """The items of v (..., K) where keep (K,) is true, C-contiguous (``v[..., keep]`` puts
    the items first in memory)."""
    out: Array = np.compress(keep, v, axis=-1)
    return out


def _sum_squares_items(R: Array) -> Array:
    out: Array = np.einsum("nuvk,nuvk->k", R, R)
    return out


_AXES_12 = np.eye(3)[1:, :, None]          # e_1, e_2 as (2, 3, 1)


def _tangent_bases(x: Array) -> Array:
    """E (2, 2, 3, K): for each unit vector x[s] (x (2, 3, K)) two unit vectors E[s, 0],
    E[s, 1] with (x[s], E[s, 0], E[s, 1]) orthonormal, as ``_tangent_basis``: the columns
    e_1 - h x_1 / (1 + |x_0|) and e_2 - h x_2 / (1 + |x_0|), h = x + sign(x_0) e_0."""
    x0 = x[:, 0]
    h = x.copy()
    h[:, 0] += np.copysign(1.0, x0)
    xw = x[:, 1:] / (1.0 + np.abs(x0))[:, None]
    out: Array = _AXES_12 - xw[:, :, None] * h[:, None]
    return out


def _retract(x: Array, d: Array) -> Array:
    """(unit(a + d_a), unit(b + d_b)) for x, d (2, 3, K)."""
    y = x + d
    y /= np.sqrt(np.einsum("suk,suk->sk", y, y))[:, None]
    return y


def _negligible(step2: Array, pred: Array, f: Array) -> Array:
    out: Array = (step2 <= 1e-24) | ((pred >= 0) & (pred <= PRED_TOL * f))
    return out


def _ends_at(T: Array, x: Array, conv: Array, its: Array) -> Ends:
    """The ends a, b, f, conv, its, R of tensors T (K, 3, 3, 3) at x = (a, b) (K, 2, 3), with
    f = |R|^2 from the residual R (K, 3, 3, 3) (``_Point.residual``, items last)."""
    X = np.ascontiguousarray(np.moveaxis(T, 0, -1))
    xs = np.ascontiguousarray(np.moveaxis(x, 0, -1))               # (2, 3, K)
    Z, c = _contractions(X, xs)
    R = np.moveaxis(_residual_items(X, xs, Z, c), -1, 0)
    return Ends(x[:, 0], x[:, 1], _sum_squares(R), conv, its, R)


def _objective_at(flat: Array, a: Array, b: Array) -> Array:
    """f = |Q_a T Q_b|^2 (K,) of tensors flat (K, 3, 3, 3) at unit a, b (K, 3), by
    ``_closed_form`` over the items as the last axis: its absolute error, of order eps |T|^2,
    does not matter against EARLY_RESTART^2 (the residual itself, by 3x3 products over items
    first, took 17% of the optimiser's time on near tensors)."""
    T = np.ascontiguousarray(np.moveaxis(flat, 0, -1))            # (3, 3, 3, K)
    Z, c = _contractions(T, np.ascontiguousarray(np.stack([a.T, b.T])))   # items last
    return _closed_form(_sum_squares_items(T), Z, c)


# --- one tensor, on Python floats -----------------------------------------------------------


def _dot3(x: Sequence[float], y: Sequence[float]) -> float:
    return x[0] * y[0] + x[1] * y[1] + x[2] * y[2]


class _TensorOne:
    """One tensor as Python floats: t (27, [n][u][v]), its rows T_n[u] and columns
    T_n[:, v] as 9 triples each (index 3 n + u, 3 n + v), and A = sum_n T_n T_n^T,
    B = sum_n T_n^T T_n as 3x3 lists."""

    __slots__ = ("A", "B", "cols", "rows", "t")

    def __init__(self, T: Array) -> None:
        t: _Vec = T.reshape(27).tolist()
        self.t = t
        self.rows = [(t[k], t[k + 1], t[k + 2]) for k in range(0, 27, 3)]
        self.cols = [(t[k], t[k + 3], t[k + 6]) for k in (0, 1, 2, 9, 10, 11, 18, 19, 20)]
        # A[u][w] sums T[n][u][v] T[n][w][v] over (n, v), B[v][w] T[n][u][v] T[n][u][w]
        # over (n, u): dot products of 9-vectors
        au = [t[3 * u:3 * u + 3] + t[9 + 3 * u:12 + 3 * u] + t[18 + 3 * u:21 + 3 * u]
              for u in range(3)]
        bv = [t[v::3] for v in range(3)]
        self.A = _gram(au)
        self.B = _gram(bv)


def _gram(v: list[_Vec]) -> _Mat:
    """The 3x3 matrix of dot products of three vectors."""
    d01 = sum(map(operator.mul, v[0], v[1]))
    d02 = sum(map(operator.mul, v[0], v[2]))
    d12 = sum(map(operator.mul, v[1], v[2]))
    return [[sum(map(operator.mul, v[0], v[0])), d01, d02],
            [d01, sum(map(operator.mul, v[1], v[1])), d12],
            [d02, d12, sum(map(operator.mul, v[2], v[2]))]]


def _sum_squares_floats(r: _Vec) -> float:
    out: float = sum(map(operator.mul, r, r))
    return out


def _tangent_basis(x: _Vec) -> tuple[_Vec, _Vec]:
    """Two unit vectors p, q with (x, p, q) orthonormal, for unit x: the second and third
    columns of the Householder reflection I - h h^T / (1 + |x_0|), h = x + sign(x_0) e_0,
    which maps e_0 to -sign(x_0) x (1 + |x_0| >= 1: no cancellation)."""
    x0, x1, x2 = x
    w = 1.0 / (1.0 + abs(x0))
    h0w = (x0 + math.copysign(1.0, x0)) * w
    w1, w2 = x1 * w, x2 * w
    return [-h0w * x1, 1.0 - x1 * w1, -x2 * w1], [-h0w * x2, -x2 * w1, 1.0 - x2 * w2]


def _form(X: _Mat, u: _Vec, v: _Vec) -> float:
    """u^T X v for 3x3 X."""
    return (u[0] * (X[0][0] * v[0] + X[0][1] * v[1] + X[0][2] * v[2])
            + u[1] * (X[1][0] * v[0] + X[1][1] * v[1] + X[1][2] * v[2])
            + u[2] * (X[2][0] * v[0] + X[2][1] * v[1] + X[2][2] * v[2]))


def _retract_one(x: _Vec, d: _Vec) -> _Vec:
    """``_retract`` of one x by the step d, on Python floats."""
    y0, y1, y2, y3, y4, y5 = (u + v for u, v in zip(x, d, strict=True))
    na = math.sqrt(y0 * y0 + y1 * y1 + y2 * y2)
    nb = math.sqrt(y3 * y3 + y4 * y4 + y5 * y5)
    return [y0 / na, y1 / na, y2 / na, y3 / nb, y4 / nb, y5 / nb]


def _negligible_one(step2: float, pred: float, f: float) -> bool:
    return step2 <= 1e-24 or 0 <= pred <= PRED_TOL * f
