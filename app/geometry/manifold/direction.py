"""Far tensors: damped Newton in the direction b alone.

Minimised over a in closed form (``grid.grid_directions``), the objective is a function of unit b
alone, g(b) = tr C - lambda_1(C) with C = A - W W^T and W = [T_1 b, T_2 b, T_3 b], reached
at the top eigenvector a of C. With u_n = a . T_n b, r_n = T_n^T a and
G = sum_n (u_n T_n + (T_n b) r_n^T) (so that dC a = -G db), half its gradient and Hessian in
R^3 are

    grad / 2 = sum_n u_n r_n - B b,
    Hess / 2 = sum_n r_n r_n^T - B - G^T M G,   M = sum_{k>1} v_k v_k^T / (lambda_1 - lambda_k)
                                                  = (lambda_1 I - C + a a^T)^-1 - a a^T

(the second derivative of a simple eigenvalue), and on the sphere the Hessian in a tangent
basis E is E^T (Hess / 2) E - (b . grad / 2) I. This is variable projection carried one
step further than the loop over (a, b): a two-dimensional Newton problem whose steps need
no Gauss-Newton phase. From the grid's starts it reaches the same minima as the loop over
(a, b) (on the benchmark's 1,000 random tensors and 2,000 others: the same f to 1e-15 for
every one) in 4.2 iterations against 9.4, each of them cheaper (the runs of 1,000 tensors:
9.9 ms against 37); the Gauss-Newton runs of the loop over (a, b) crawled along the valleys
of a and b together. It is for far tensors only: g from its closed form
has an absolute error of order eps |T|^2, negligible against the f of a tensor farther than
RESTART_ABOVE, not against that of a tensor near the manifold.

Like the loop over (a, b) (``lm``) it is written once over lanes: Python floats for one item,
arrays (K,) over many, which hand their last few items on to floats (``lm.HAND_OFF``).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

from .._sym3 import (
    eigenvector,
    eigenvector_one,
    largest_eigenvalue,
    largest_eigenvalue_one,
    symmetric,
)
from ..errors import DeadlineExceeded
from . import lanes as ln
from . import lm
from .objective import Lanes, Tensor, negligible, tangent_basis

# a cross product of two rows of C - lambda_1 I shorter than this times their squared norm
# leaves the top eigenvector to LAPACK (lambda_1 double, or nearly)
CROSS_FLOOR = 1e-8
# the longest step in b (radians; the grid's points are 15 degrees apart): full Newton steps
# from the grid's starts were up to 7 radians long, and each one rejected cost an iteration
# (4.2 iterations a run with this bound, 5.1 without)
MAX_TURN = 0.5


def top_eigenpair(C6: Lanes) -> tuple[Any, Lanes]:
    """lambda_1 and its unit eigenvector (3 lanes) of each symmetric C of entries C6 (6 lanes:
    c00, c11, c22, c01, c02, c12) (``_sym3``; LAPACK's vector where lambda_1 is double, or
    nearly)."""
    if ln.floats(C6[0]):
        lam = largest_eigenvalue_one(C6)
        a, top, rows2 = eigenvector_one(C6, lam)
        if not top > (CROSS_FLOOR * rows2) ** 2:
            a = np.linalg.eigh(symmetric(C6))[1][:, -1].tolist()
        return lam, tuple(a)
    C = np.array(C6)
    lams = largest_eigenvalue(C)
    v, tops, norms = eigenvector(C, lams)
    weak = np.flatnonzero(~(tops > (CROSS_FLOOR * norms) ** 2))
    if weak.size:
        v[:, weak] = np.linalg.eigh(np.moveaxis(symmetric(C[:, weak]), -1, 0))[1][..., -1].T
    return lams, tuple(v)


class Direction(NamedTuple):
    """The state at unit directions b (3 lanes): W (9 lanes, T_n b at 3 n + u), the entries
    C6 of C = A - W W^T, lam = lambda_1(C), its unit eigenvector a (3 lanes) and
    g = tr C - lam."""

    b: Lanes
    W: Lanes
    C6: Lanes
    lam: Any
    a: Lanes
    g: Any


def direction(ten: Tensor, b: Lanes) -> Direction:
    """The state at b of the tensors ten."""
    b0, b1, b2 = b
    t = ten.t
    W = tuple(t[k] * b0 + t[k + 1] * b1 + t[k + 2] * b2 for k in range(0, 27, 3))
    w00 = W[0] * W[0] + W[3] * W[3] + W[6] * W[6]
    w11 = W[1] * W[1] + W[4] * W[4] + W[7] * W[7]
    w22 = W[2] * W[2] + W[5] * W[5] + W[8] * W[8]
    w01 = W[0] * W[1] + W[3] * W[4] + W[6] * W[7]
    w02 = W[0] * W[2] + W[3] * W[5] + W[6] * W[8]
    w12 = W[1] * W[2] + W[4] * W[5] + W[7] * W[8]
    A00, A01, A02, A11, A12, A22 = ten.A
    C6 = (A00 - w00, A11 - w11, A22 - w22, A01 - w01, A02 - w02, A12 - w12)
    lam, a = top_eigenpair(C6)
    return Direction(b, W, C6, lam, a, ten.T2 - w00 - w11 - w22 - lam)


def _dot3(x: Sequence[Any], y: Sequence[Any]) -> Any:
    return x[0] * y[0] + x[1] * y[1] + x[2] * y[2]


def direction_model(ten: Tensor, st: Direction) -> tuple[Lanes, Lanes, Lanes]:
    """The quadratic model of g/2 at st in the tangent basis E (6 lanes: E0, E1) of
    ``objective.tangent_basis`` at b: E, the gradient's coordinates (g0, g1) and the
    Hessian's entries (h00, h01, h11)."""
    a, b, W = st.a, st.b, st.W
    t = ten.t
    u = [_dot3(a, W[3 * n:3 * n + 3]) for n in range(3)]
    # R[n] = T_n^T a
    R = [tuple(a[0] * t[9 * n + v] + a[1] * t[9 * n + 3 + v] + a[2] * t[9 * n + 6 + v]
               for v in range(3)) for n in range(3)]
    B00, B01, B02, B11, B12, B22 = ten.B
    Bb = (B00 * b[0] + B01 * b[1] + B02 * b[2], B01 * b[0] + B11 * b[1] + B12 * b[2],
          B02 * b[0] + B12 * b[1] + B22 * b[2])
    grad = tuple(R[0][v] * u[0] + R[1][v] * u[1] + R[2][v] * u[2] - Bb[v] for v in range(3))
    E = tangent_basis(*b)
    E0, E1 = E[:3], E[3:]
    G = [[u[0] * t[3 * i + j] + u[1] * t[9 + 3 * i + j] + u[2] * t[18 + 3 * i + j]
          + W[i] * R[0][j] + W[3 + i] * R[1][j] + W[6 + i] * R[2][j] for j in range(3)]
         for i in range(3)]
    GE = [(_dot3(G[i], E0), _dot3(G[i], E1)) for i in range(3)]
    RE = [(_dot3(R[n], E0), _dot3(R[n], E1)) for n in range(3)]
    aGE = [a[0] * GE[0][j] + a[1] * GE[1][j] + a[2] * GE[2][j] for j in range(2)]
    c00, c11, c22, c01, c02, c12 = st.C6
    lam = st.lam
    # M = (lambda_1 I - C + a a^T)^-1 - a a^T, from the cofactors of its first term
    m00, m11, m22 = lam - c00 + a[0] * a[0], lam - c11 + a[1] * a[1], lam - c22 + a[2] * a[2]
    m01, m02, m12 = a[0] * a[1] - c01, a[0] * a[2] - c02, a[1] * a[2] - c12
    i00, i01, i02 = m11 * m22 - m12 * m12, m02 * m12 - m01 * m22, m01 * m12 - m02 * m11
    i11, i12, i22 = m00 * m22 - m02 * m02, m01 * m02 - m00 * m12, m00 * m11 - m01 * m01
    det = m00 * i00 + m01 * i01 + m02 * i02
    det = ln.where(abs(det) > 1e-300, det, 1e-300)
    n00, n01, n02, n11, n12, n22 = i00 / det, i01 / det, i02 / det, i11 / det, i12 / det, \
        i22 / det
    # (M^-1 GE)[:, j] and the forms GE^T M^-1 GE, E^T B E of the Hessian
    MG = [(n00 * GE[0][j] + n01 * GE[1][j] + n02 * GE[2][j],
           n01 * GE[0][j] + n11 * GE[1][j] + n12 * GE[2][j],
           n02 * GE[0][j] + n12 * GE[1][j] + n22 * GE[2][j]) for j in range(2)]
    BE = [(B00 * Ej[0] + B01 * Ej[1] + B02 * Ej[2], B01 * Ej[0] + B11 * Ej[1] + B12 * Ej[2],
           B02 * Ej[0] + B12 * Ej[1] + B22 * Ej[2]) for Ej in (E0, E1)]

    def entry(i: int, j: int) -> Any:
        Ei = E0 if i == 0 else E1
        return (RE[0][i] * RE[0][j] + RE[1][i] * RE[1][j] + RE[2][i] * RE[2][j]
                - _dot3(Ei, BE[j])
                - (GE[0][i] * MG[j][0] + GE[1][i] * MG[j][1] + GE[2][i] * MG[j][2])
                + aGE[i] * aGE[j])

    sgb = _dot3(b, grad)
    return E, (_dot3(E0, grad), _dot3(E1, grad)), (entry(0, 0) - sgb, entry(0, 1),
                                                   entry(1, 1) - sgb)


def direction_step(ten: Tensor, st: Direction, radius: Any) -> tuple[Lanes, Any, Any]:
    """The Newton step in b at st (``direction_model``), shifted by
    max(0, -1.1 h_min) + 1e-12 |H| for h_min the least eigenvalue of the 2x2 Hessian H, and
    shortened to at most radius: the new unit b (3 lanes), |t|^2 and the decrease of g/2 the
    model predicts, t the step's tangent coordinates (NaN where the shifted H is singular)."""
    E, (g0, g1), (h00, h01, h11) = direction_model(ten, st)
    b, E0, E1 = st.b, E[:3], E[3:]
    half = (h00 + h11) / 2
    least = half - ln.sqrt(ln.maximum(half * half - (h00 * h11 - h01 * h01), 0.0))
    shift = ln.maximum(-1.1 * least, 0.0) + 1e-12 * (abs(h00) + abs(h11))
    s00, s11 = h00 + shift, h11 + shift
    dd = s00 * s11 - h01 * h01
    sane = (dd != 0) & ln.finite(dd)
    dd = ln.where(sane, dd, math.nan)
    if ln.floats(dd) and not sane:
        return b, math.nan, math.nan
    t0 = (h01 * g1 - s11 * g0) / dd
    t1 = (h01 * g0 - s00 * g1) / dd
    length = ln.sqrt(t0 * t0 + t1 * t1)
    long = length > radius
    cut = ln.where(long, radius / ln.where(long, length, 1.0), 1.0)
    t0, t1 = t0 * cut, t1 * cut
    pred = -(g0 * t0 + g1 * t1) - 0.5 * (t0 * (h00 * t0 + h01 * t1) + t1 * (h01 * t0 + h11 * t1))
    bn = tuple(b[k] + t0 * E0[k] + t1 * E1[k] for k in range(3))
    s = ln.sqrt(_dot3(bn, bn))
    return (bn[0] / s, bn[1] / s, bn[2] / s), t0 * t0 + t1 * t1, pred


Out = tuple[Any, Any, Any]          # x (6, K), converged (K,), iterations (K,)


def _write(out: Out, idx: Any, st: Direction, conv: Any, its: int) -> None:
    x = st.a + st.b
    if isinstance(out[0], list):             # one item's run
        out[0][0], out[1][0], out[2][0] = x, conv, its
        return
    out[0][:, idx] = x if ln.floats(x[0]) else np.stack(x)
    out[1][idx], out[2][idx] = conv, its


def _loop(ten: Tensor, st: Direction, radius: Any, idx: Any, start: int, out: Out,
          max_iter: int, deadline: float | None) -> None:
    """The iterations from ``start`` for the items of st, each written to out as it ends."""
    for it in range(start, max_iter):
        k = ln.size(st.g)
        if k <= lm.HAND_OFF and not ln.floats(st.g):
            # each item on floats (one conversion for all)
            for v in np.array(ten.t + ten.A + ten.B + (ten.T2,) + st.b + st.W + st.C6
                              + (st.lam,) + st.a + (st.g, radius, idx)).T.tolist():
                one = Direction(tuple(v[40:43]), tuple(v[43:52]), tuple(v[52:58]), v[58],
                                tuple(v[59:62]), v[62])
                _loop(Tensor(tuple(v[:27]), tuple(v[27:33]), tuple(v[33:39]), v[39]), one,
                      v[63], int(v[64]), it, out, max_iter, deadline)
            return
        if deadline is not None and time.monotonic() > deadline:
            raise DeadlineExceeded("the distance computation ran past the request deadline")
        bn, step2, pred = direction_step(ten, st, radius)
        final = negligible(step2, pred, st.g, ten.T2)
        sane = ln.finite(pred)
        nxt = direction(ten, ln.pick(sane, bn, st.b))
        take = sane & ((nxt.g < st.g) | final)
        ntake = ln.count(take)
        if ntake == k:
            st = nxt
        elif ntake:
            st = Direction(*(ln.pick(take, u, v) if isinstance(u, tuple)
                             else np.where(take, u, v) for u, v in zip(nxt, st, strict=True)))
        radius = ln.where(take, MAX_TURN, ln.where(sane, ln.sqrt(step2), radius) / 4)
        done = final | (radius < 1e-12)
        nd = ln.count(done)
        if nd == k:
            _write(out, idx, st, final, it + 1)
            return
        if nd:
            _write(out, idx[done], Direction(*(ln.take(done, v) if isinstance(v, tuple)
                                              else v[done] for v in st)), final[done], it + 1)
            keep = ln.negate(done)
            ten = Tensor(*(ln.take(keep, v) if isinstance(v, tuple) else v[keep] for v in ten))
            st = Direction(*(ln.take(keep, v) if isinstance(v, tuple) else v[keep] for v in st))
            radius, idx = radius[keep], idx[keep]
    _write(out, idx, st, False, max_iter)


def direction_newton(ten: Tensor, b: Lanes, max_iter: int, deadline: float | None
                     ) -> tuple[Lanes, Any, Any]:
    """Damped Newton in b alone (``Direction``) for the tensors of lanes ten from unit b.

    A step is taken when g falls or its predicted decrease is negligible (then the item has
    converged); the steps are at most MAX_TURN long, and after a step not taken at most a
    quarter of its length, until one shorter than 1e-12 ends the item unconverged. Returns
    x = (a, b), converged and iterations, lanes of the kind of b.
    """
    st = direction(ten, b)
    if ln.floats(st.g):
        out: Out = ([st.a + st.b], [False], [max_iter])
        _loop(ten, st, MAX_TURN, 0, 0, out, max_iter, deadline)
        return out[0][0], out[1][0], out[2][0]
    K = st.g.size
    out = (np.empty((6, K)), np.zeros(K, dtype=bool), np.full(K, max_iter, dtype=np.int64))
    _loop(ten, st, np.full(K, MAX_TURN), np.arange(K), 0, out, max_iter, deadline)
    return tuple(out[0]), out[1], out[2]
