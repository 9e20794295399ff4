"""The objective of the distance and its derivatives, on lanes of both kinds.

The derivatives come in closed form from 3x3 quantities. For unit a, b,
``f = |T|^2 - a^T A a - b^T B b + sum_n c_n^2`` with ``A = sum_n T_n T_n^T``,
``B = sum_n T_n^T T_n`` and ``c_n = a^T T_n b = x^T S_n x / 2``, where x = (a, b) and
``S_n = [[0, T_n], [T_n^T, 0]]``, whose gradient is ``Z_n = S_n x = (T_n b, T_n^T a)``. With
``N = -blockdiag(A, B)``, half the gradient in R^6 is ``g = N x + sum_n c_n Z_n`` and half the
Hessian ``N + sum_n (Z_n Z_n^T + c_n S_n)``; the Gauss-Newton matrix (J^T J of the residual) is
``N + sum_n Z_n Z_n^T`` with the signs of its diagonal blocks flipped. On S^2 x S^2 both act
on the tangent space through the projector P, plus ``diag(s_a I, s_b I)`` with
``s = -x . g`` per sphere. Near a minimum f is evaluated from R, which keeps its relative
accuracy when f is tiny (``lm.objective``).

Every piece is straight-line arithmetic on lanes (``lanes``): Python floats for one tensor
(inside the server a numpy call over one tensor costs more than its arithmetic), arrays (K,)
over the items of a batch, which run the same operations and so round alike.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from .._arrays import Array
from . import lanes

# Converged when a step would lower f/2 by at most PRED_TOL f (or is shorter than 1e-12), or
# by no more than the rounding of the gradient alone predicts along it (``negligible``).
PRED_TOL = 1e-12
# The rounding of half the gradient g6, in units of |T|^2: each of its entries is three products
# c_n Z_n minus three A x (or B x), terms of size up to |T|^2 that cancel near the manifold,
# with A and B sums of nine products; a few eps |T|^2 (eps = 2^-52).
GRADIENT_ROUNDING = 4 * 2.0 ** -52
# f at most this times |T|^2 (a residual of about 4.5 eps |T|, the rounding of the residual
# itself) ends an item at once.
F_FLOOR = 1e-30

_EYE = np.eye(3)


def _projector(x: Array) -> Array:
    out: Array = _EYE - x[..., :, None] * x[..., None, :]
    return out


def residual(T: Array, a: Array, b: Array) -> Array:
    """``Q_a T[n] Q_b`` for unit a, b: the part of T no tensor with these epipoles explains."""
    out: Array = _projector(a)[..., None, :, :] @ T @ _projector(b)[..., None, :, :]
    return out


# --- lanes: one formula for one tensor (Python floats) and for many (arrays (K,)) ----------
#
# A tensor's lanes are its 27 entries t[9 n + 3 u + v] = T[n][u][v], the entries (00, 01, 02,
# 11, 12, 22) of A and of B, and |T|^2; a point's are x = (a0, a1, a2, b0, b1, b2) and
# ``point``'s 27: Z (T_n b at 3 n + u, then T_n^T a at 9 + 3 n + v), c (18 + n) and half the
# gradient g6 (21 + u for a, 24 + v for b).

Lanes = tuple[Any, ...]


class Tensor(NamedTuple):
    """A tensor's lanes: its entries t (27), A and B (6 each) and T2 = |T|^2."""

    t: Lanes
    A: Lanes
    B: Lanes
    T2: Any


def tensor_lanes(T: Array) -> Tensor:
    """The lanes of tensors T (K, 3, 3, 3): arrays (K,) each, or Python floats for T of shape
    (3, 3, 3). A = sum_n T_n T_n^T and B = sum_n T_n^T T_n are the Gram matrices of the rows
    T[n][u] and of the columns T[n][:, v], each 9 entries long."""
    if T.ndim != 3:
        return _tensor_arrays(np.ascontiguousarray(T.reshape(-1, 27).T))
    t: Lanes = tuple(T.reshape(27).tolist())
    (t0, t1, t2, t3, t4, t5, t6, t7, t8, t9, t10, t11, t12, t13, t14, t15, t16, t17, t18, t19,
     t20, t21, t22, t23, t24, t25, t26) = t
    A00 = (t0 * t0 + t1 * t1 + t2 * t2 + t9 * t9 + t10 * t10 + t11 * t11 + t18 * t18
           + t19 * t19 + t20 * t20)
    A01 = (t0 * t3 + t1 * t4 + t2 * t5 + t9 * t12 + t10 * t13 + t11 * t14 + t18 * t21
           + t19 * t22 + t20 * t23)
    A02 = (t0 * t6 + t1 * t7 + t2 * t8 + t9 * t15 + t10 * t16 + t11 * t17 + t18 * t24
           + t19 * t25 + t20 * t26)
    A11 = (t3 * t3 + t4 * t4 + t5 * t5 + t12 * t12 + t13 * t13 + t14 * t14 + t21 * t21
           + t22 * t22 + t23 * t23)
    A12 = (t3 * t6 + t4 * t7 + t5 * t8 + t12 * t15 + t13 * t16 + t14 * t17 + t21 * t24
           + t22 * t25 + t23 * t26)
    A22 = (t6 * t6 + t7 * t7 + t8 * t8 + t15 * t15 + t16 * t16 + t17 * t17 + t24 * t24
           + t25 * t25 + t26 * t26)
    B00 = (t0 * t0 + t3 * t3 + t6 * t6 + t9 * t9 + t12 * t12 + t15 * t15 + t18 * t18
           + t21 * t21 + t24 * t24)
    B01 = (t0 * t1 + t3 * t4 + t6 * t7 + t9 * t10 + t12 * t13 + t15 * t16 + t18 * t19
           + t21 * t22 + t24 * t25)
    B02 = (t0 * t2 + t3 * t5 + t6 * t8 + t9 * t11 + t12 * t14 + t15 * t17 + t18 * t20
           + t21 * t23 + t24 * t26)
    B11 = (t1 * t1 + t4 * t4 + t7 * t7 + t10 * t10 + t13 * t13 + t16 * t16 + t19 * t19
           + t22 * t22 + t25 * t25)
    B12 = (t1 * t2 + t4 * t5 + t7 * t8 + t10 * t11 + t13 * t14 + t16 * t17 + t19 * t20
           + t22 * t23 + t25 * t26)
    B22 = (t2 * t2 + t5 * t5 + t8 * t8 + t11 * t11 + t14 * t14 + t17 * t17 + t20 * t20
           + t23 * t23 + t26 * t26)
    return Tensor(t, (A00, A01, A02, A11, A12, A22), (B00, B01, B02, B11, B12, B22),
                  A00 + A11 + A22)


# the entries of A's rows T[n][u] and of B's columns T[n][:, v], in the order of the sums
_ROWS = np.array([[9 * n + 3 * u + v for n in range(3) for v in range(3)] for u in range(3)])
_COLUMNS = np.array([[9 * n + 3 * u + v for n in range(3) for u in range(3)] for v in range(3)])
_PAIRS = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))


def _tensor_arrays(t: Array) -> Tensor:
    """``tensor_lanes`` of the entries t (27, K): each entry of A and B the same nine products
    summed in the same order, by one reduction over the rows (np.add.reduce over the first
    axis adds them one after another), not 17 numpy calls each."""
    rows, cols = t[_ROWS], t[_COLUMNS]
    A = tuple(np.add.reduce(rows[u] * rows[w], axis=0) for u, w in _PAIRS)
    B = tuple(np.add.reduce(cols[v] * cols[w], axis=0) for v, w in _PAIRS)
    return Tensor(tuple(t), A, B, A[0] + A[3] + A[5])


def point(ten: Tensor, x: Lanes) -> Lanes:
    """Z, c and half the gradient g6 = N x + sum_n c_n Z_n at x = (a, b) (27 lanes)."""
    a0, a1, a2, b0, b1, b2 = x
    (t0, t1, t2, t3, t4, t5, t6, t7, t8, t9, t10, t11, t12, t13, t14, t15, t16, t17, t18, t19,
     t20, t21, t22, t23, t24, t25, t26) = ten.t
    z0 = t0 * b0 + t1 * b1 + t2 * b2
    z1 = t3 * b0 + t4 * b1 + t5 * b2
    z2 = t6 * b0 + t7 * b1 + t8 * b2
    z3 = t9 * b0 + t10 * b1 + t11 * b2
    z4 = t12 * b0 + t13 * b1 + t14 * b2
    z5 = t15 * b0 + t16 * b1 + t17 * b2
    z6 = t18 * b0 + t19 * b1 + t20 * b2
    z7 = t21 * b0 + t22 * b1 + t23 * b2
    z8 = t24 * b0 + t25 * b1 + t26 * b2
    y0 = a0 * t0 + a1 * t3 + a2 * t6
    y1 = a0 * t1 + a1 * t4 + a2 * t7
    y2 = a0 * t2 + a1 * t5 + a2 * t8
    y3 = a0 * t9 + a1 * t12 + a2 * t15
    y4 = a0 * t10 + a1 * t13 + a2 * t16
    y5 = a0 * t11 + a1 * t14 + a2 * t17
    y6 = a0 * t18 + a1 * t21 + a2 * t24
    y7 = a0 * t19 + a1 * t22 + a2 * t25
    y8 = a0 * t20 + a1 * t23 + a2 * t26
    c0 = a0 * z0 + a1 * z1 + a2 * z2
    c1 = a0 * z3 + a1 * z4 + a2 * z5
    c2 = a0 * z6 + a1 * z7 + a2 * z8
    A00, A01, A02, A11, A12, A22 = ten.A
    B00, B01, B02, B11, B12, B22 = ten.B
    return (z0, z1, z2, z3, z4, z5, z6, z7, z8, y0, y1, y2, y3, y4, y5, y6, y7, y8, c0, c1, c2,
            c0 * z0 + c1 * z3 + c2 * z6 - (A00 * a0 + A01 * a1 + A02 * a2),
            c0 * z1 + c1 * z4 + c2 * z7 - (A01 * a0 + A11 * a1 + A12 * a2),
            c0 * z2 + c1 * z5 + c2 * z8 - (A02 * a0 + A12 * a1 + A22 * a2),
            c0 * y0 + c1 * y3 + c2 * y6 - (B00 * b0 + B01 * b1 + B02 * b2),
            c0 * y1 + c1 * y4 + c2 * y7 - (B01 * b0 + B11 * b1 + B12 * b2),
            c0 * y2 + c1 * y5 + c2 * y8 - (B02 * b0 + B12 * b1 + B22 * b2))


def residual_lanes(ten: Tensor, x: Lanes, pt: Lanes) -> Lanes:
    """``Q_a T_n Q_b = T_n - a (T_n^T a - c_n b)^T - (T_n b) b^T`` (27 lanes) at the point pt
    of x."""
    a0, a1, a2, b0, b1, b2 = x
    (t0, t1, t2, t3, t4, t5, t6, t7, t8, t9, t10, t11, t12, t13, t14, t15, t16, t17, t18, t19,
     t20, t21, t22, t23, t24, t25, t26) = ten.t
    (z0, z1, z2, z3, z4, z5, z6, z7, z8, y0, y1, y2, y3, y4, y5, y6, y7, y8, c0, c1,
     c2) = pt[:21]
    w0 = y0 - c0 * b0
    w1 = y1 - c0 * b1
    w2 = y2 - c0 * b2
    w3 = y3 - c1 * b0
    w4 = y4 - c1 * b1
    w5 = y5 - c1 * b2
    w6 = y6 - c2 * b0
    w7 = y7 - c2 * b1
    w8 = y8 - c2 * b2
    return (t0 - a0 * w0 - z0 * b0,
            t1 - a0 * w1 - z0 * b1,
            t2 - a0 * w2 - z0 * b2,
            t3 - a1 * w0 - z1 * b0,
            t4 - a1 * w1 - z1 * b1,
            t5 - a1 * w2 - z1 * b2,
            t6 - a2 * w0 - z2 * b0,
            t7 - a2 * w1 - z2 * b1,
            t8 - a2 * w2 - z2 * b2,
            t9 - a0 * w3 - z3 * b0,
            t10 - a0 * w4 - z3 * b1,
            t11 - a0 * w5 - z3 * b2,
            t12 - a1 * w3 - z4 * b0,
            t13 - a1 * w4 - z4 * b1,
            t14 - a1 * w5 - z4 * b2,
            t15 - a2 * w3 - z5 * b0,
            t16 - a2 * w4 - z5 * b1,
            t17 - a2 * w5 - z5 * b2,
            t18 - a0 * w6 - z6 * b0,
            t19 - a0 * w7 - z6 * b1,
            t20 - a0 * w8 - z6 * b2,
            t21 - a1 * w6 - z7 * b0,
            t22 - a1 * w7 - z7 * b1,
            t23 - a1 * w8 - z7 * b2,
            t24 - a2 * w6 - z8 * b0,
            t25 - a2 * w7 - z8 * b1,
            t26 - a2 * w8 - z8 * b2)


def squares(r: Lanes) -> Any:
    """The sum of the squares of the lanes r, in order."""
    s = r[0] * r[0]
    for v in r[1:]:
        s = s + v * v
    return s



def closed_form(ten: Tensor, pt: Lanes) -> Any:
    """f = |T|^2 - sum_n (|T_n b|^2 + |T_n^T a|^2 - c_n^2) at pt: |Q_a T Q_b|^2 to an absolute
    error of order eps |T|^2."""
    return ten.T2 - squares(pt[:18]) + squares(pt[18:21])


def retract(x: Lanes, d: Lanes) -> Lanes:
    """(unit(a + d_a), unit(b + d_b))."""
    a0, a1, a2, b0, b1, b2 = x
    d0, d1, d2, d3, d4, d5 = d
    y0, y1, y2, y3, y4, y5 = a0 + d0, a1 + d1, a2 + d2, b0 + d3, b1 + d4, b2 + d5
    na = lanes.sqrt(y0 * y0 + y1 * y1 + y2 * y2)
    nb = lanes.sqrt(y3 * y3 + y4 * y4 + y5 * y5)
    return (y0 / na, y1 / na, y2 / na, y3 / nb, y4 / nb, y5 / nb)


def tangent_basis(x0: Any, x1: Any, x2: Any) -> Lanes:
    """Two unit vectors p, q (6 lanes) with (x, p, q) orthonormal, for unit x: the second and
    third columns of the Householder reflection I - h h^T / (1 + |x_0|), h = x + sign(x_0) e_0,
    which maps e_0 to -sign(x_0) x (1 + |x_0| >= 1: no cancellation)."""
    h0 = x0 + lanes.copysign(1.0, x0)
    w = 1.0 + abs(x0)
    u1, u2 = x1 / w, x2 / w
    return (-(u1 * h0), 1.0 - u1 * x1, -(u1 * x2), -(u2 * h0), -(u2 * x1), 1.0 - u2 * x2)


def negligible(step2: Any, pred: Any, f: Any, T2: Any) -> Any:
    """Whether a step of squared length step2 and predicted decrease pred of f/2 is the last,
    for a tensor of squared norm T2.

    The step is the last when it is shorter than 1e-12, when pred is at most PRED_TOL f, or
    when |pred| <= GRADIENT_ROUNDING T2 |d|. pred is -g6 . d (plus the damping's term), and an
    error of GRADIENT_ROUNDING T2 in the computed g6 alone moves it by up to that much: what
    such a step predicts is the gradient's rounding, not a decrease of f. The test is relative
    to the tensor (T2), so it holds at any scale. Without it a tensor on the manifold to
    rounding (one built from cameras) went on: its f, that of the last point evaluated (the
    later Newton steps are taken unevaluated), stayed far above the point's own, so PRED_TOL f
    was no test; and its steps, solutions of an ill-conditioned system (pixel coordinates:
    entries from 1e-12 to 1) for a gradient that is all rounding, were about 3e-11 long, not
    1e-12. Of 1,000 exact tensors in pixel coordinates 33 ran their 100 iterations unconverged
    (11.9 on average), and exact ones in normalised coordinates took up to 8; both now stop
    within 2, and the distances of 200 noisy tensors (noise 1e-6 and over) sum to the same
    16 digits (those of the benchmark's realistic batches likewise).
    """
    return ((step2 <= 1e-24) | ((pred >= 0) & (pred <= PRED_TOL * f))
            | (pred * pred <= (GRADIENT_ROUNDING * T2) ** 2 * step2))


def cameras_lanes(x: Lanes, pt: Lanes) -> Lanes:
    """The canonical cameras (3, 3, 4) of T - R at x from its point, as 36 lanes row by row:
    P1 = [I|0], P2 = [T_n b | a], P3 = [c_n b - T_n^T a | b] = [-Q_b T_n^T a | b] (the
    columns of T - R are those of T, as R b = 0 and R^T a = 0)."""
    a0, a1, a2, b0, b1, b2 = x
    zero = 0.0 * a0
    one = zero + 1.0
    c0, c1, c2 = pt[18:21]
    return (one, zero, zero, zero, zero, one, zero, zero, zero, zero, one, zero,
            pt[0], pt[3], pt[6], a0, pt[1], pt[4], pt[7], a1, pt[2], pt[5], pt[8], a2,
            b0 * c0 - pt[9], b0 * c1 - pt[12], b0 * c2 - pt[15], b0,
            b1 * c0 - pt[10], b1 * c1 - pt[13], b1 * c2 - pt[16], b1,
            b2 * c0 - pt[11], b2 * c1 - pt[14], b2 * c2 - pt[17], b2)
