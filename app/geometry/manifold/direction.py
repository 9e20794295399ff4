"""Far tensors: damped Newton in the direction b alone.

Minimised over a in closed form (``_grid_starts``), the objective is a function of unit b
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
"""

from __future__ import annotations

import math
import time

import numpy as np

from .. import _kernels as _k
from .._arrays import Array
from .._sym3 import (
    ENTRIES,
    eigenvector,
    eigenvector_one,
    largest_eigenvalue,
    largest_eigenvalue_one,
    symmetric,
)
from ..errors import DeadlineExceeded
from .lm import HAND_OFF
from .objective import (
    Ends,
    _compress,
    _dot3,
    _ends_at,
    _form,
    _negligible,
    _negligible_one,
    _sum_squares_items,
    _tangent_bases,
    _tangent_basis,
    _TensorOne,
    _Vec,
)

# a cross product of two rows of C - lambda_1 I shorter than this times their squared norm
# leaves the top eigenvector to LAPACK (lambda_1 double, or nearly)
CROSS_FLOOR = 1e-8
# the longest step in b (radians; the grid's points are 15 degrees apart): full Newton steps
# from the grid's starts were up to 7 radians long, and each one rejected cost an iteration
# (4.2 iterations a run with this bound, 5.1 without)
MAX_TURN = 0.5


def _top_eigenvector(C6: Array, lam: Array) -> Array:
    """The unit top eigenvector (3, K) of each symmetric C of entries C6 (6, K) (c00, c11, c22,
    c01, c02, c12), of top eigenvalue lam (``_sym3.eigenvector``; LAPACK's where lam is
    double, or nearly)."""
    a, top, rows2 = eigenvector(C6, lam)
    weak = np.flatnonzero(~(top > (CROSS_FLOOR * rows2) ** 2))
    if weak.size:
        C = np.moveaxis(symmetric([c[weak] for c in C6]), -1, 0)
        a[:, weak] = np.linalg.eigh(C)[1][..., -1].T
    return a


class _Direction:
    """The state at unit directions b (3, K) of tensors T (3, 3, 3, K): W (3, 3, K) with
    W[:, n] = T_n b, the entries C6 (6, K) of C = A - W W^T, lam = lambda_1(C), its unit
    eigenvector a (3, K), and g = tr C - lam (K,), for A6 the entries of A and T2 = |T|^2."""

    __slots__ = ("C6", "W", "a", "b", "g", "lam")

    def __init__(self, T: Array, A6: Array, T2: Array, b: Array) -> None:
        W = np.einsum("nuvk,vk->unk", T, b)
        WW = np.einsum("unk,vnk->uvk", W, W).reshape((9, -1))[[0, 4, 8, 1, 2, 5]]
        C6 = A6 - WW
        self.lam: Array = largest_eigenvalue(C6)
        self.a = _top_eigenvector(C6, self.lam)
        self.g: Array = T2 - WW[0] - WW[1] - WW[2] - self.lam
        self.b, self.W, self.C6 = b, W, C6

    def take(self, keep: Array) -> None:
        self.b, self.W, self.C6, self.lam, self.a, self.g = (
            _compress(keep, v) for v in (self.b, self.W, self.C6, self.lam, self.a, self.g))

    def merge(self, take: Array, other: _Direction) -> None:
        """This state where take is false, other's where it is true."""
        self.b, self.W, self.C6, self.lam, self.a, self.g = (np.where(take, u, v) for u, v in zip(
            (other.b, other.W, other.C6, other.lam, other.a, other.g),
            (self.b, self.W, self.C6, self.lam, self.a, self.g), strict=True))


def _top_eigenvector_one(c: _Vec, lam: float) -> _Vec:
    """``_top_eigenvector`` of one matrix."""
    a, top, rows2 = eigenvector_one(c, lam)
    if not top > (CROSS_FLOOR * rows2) ** 2:
        out: _Vec = np.linalg.eigh(symmetric(c))[1][:, -1].tolist()
        return out
    return a


class _DirectionOne:
    """``_Direction`` for one tensor: W[n] = T_n b, C's entries, lam, a and g."""

    __slots__ = ("C6", "W", "a", "b", "g", "lam")

    def __init__(self, ten: _TensorOne, A6: _Vec, T2: float, b: _Vec) -> None:
        W = [[_dot3(ten.rows[3 * n + u], b) for u in range(3)] for n in range(3)]
        WW = [W[0][u] * W[0][v] + W[1][u] * W[1][v] + W[2][u] * W[2][v] for u, v in ENTRIES]
        C6 = [A6[i] - WW[i] for i in range(6)]
        self.lam = largest_eigenvalue_one(C6)
        self.a = _top_eigenvector_one(C6, self.lam)
        self.g = T2 - WW[0] - WW[1] - WW[2] - self.lam
        self.b, self.W, self.C6 = b, W, C6


def _direction_step_one(ten: _TensorOne, st: _DirectionOne, radius: float
                        ) -> tuple[_Vec, float, float]:
    """``_direction_step`` for one tensor (b itself and NaN where the shifted H is
    singular)."""
    a, b, W = st.a, st.b, st.W
    u = [_dot3(a, W[n]) for n in range(3)]
    R = [[_dot3(a, ten.cols[3 * n + v]) for v in range(3)] for n in range(3)]   # T_n^T a
    B = ten.B
    grad = [R[0][v] * u[0] + R[1][v] * u[1] + R[2][v] * u[2] - _dot3(B[v], b)
            for v in range(3)]
    E = _tangent_basis(b)
    t = ten.t
    G = [[u[0] * t[3 * i + j] + u[1] * t[9 + 3 * i + j] + u[2] * t[18 + 3 * i + j]
          + W[0][i] * R[0][j] + W[1][i] * R[1][j] + W[2][i] * R[2][j] for j in range(3)]
         for i in range(3)]
    GE = [[_dot3(G[i], E[0]), _dot3(G[i], E[1])] for i in range(3)]
    RE = [[_dot3(R[n], E[0]), _dot3(R[n], E[1])] for n in range(3)]
    aGE = [a[0] * GE[0][j] + a[1] * GE[1][j] + a[2] * GE[2][j] for j in range(2)]
    c00, c11, c22, c01, c02, c12 = st.C6
    lam = st.lam
    m00, m11, m22 = lam - c00 + a[0] * a[0], lam - c11 + a[1] * a[1], lam - c22 + a[2] * a[2]
    m01, m02, m12 = a[0] * a[1] - c01, a[0] * a[2] - c02, a[1] * a[2] - c12
    i00, i01, i02 = m11 * m22 - m12 * m12, m02 * m12 - m01 * m22, m01 * m12 - m02 * m11
    i11, i12, i22 = m00 * m22 - m02 * m02, m01 * m02 - m00 * m12, m00 * m11 - m01 * m01
    det = m00 * i00 + m01 * i01 + m02 * i02
    det = det if abs(det) > 1e-300 else 1e-300
    Mi = [[i00 / det, i01 / det, i02 / det], [i01 / det, i11 / det, i12 / det],
          [i02 / det, i12 / det, i22 / det]]

    def entry(i: int, j: int) -> float:
        return (RE[0][i] * RE[0][j] + RE[1][i] * RE[1][j] + RE[2][i] * RE[2][j]
                - _form(B, E[i], E[j])
                - sum(GE[p][i] * Mi[p][q] * GE[q][j] for p in range(3) for q in range(3))
                + aGE[i] * aGE[j])

    sgb = _dot3(b, grad)
    h00, h01, h11 = entry(0, 0) - sgb, entry(0, 1), entry(1, 1) - sgb
    g0, g1 = _dot3(E[0], grad), _dot3(E[1], grad)
    half = (h00 + h11) / 2
    least = half - math.sqrt(max(half * half - (h00 * h11 - h01 * h01), 0.0))
    shift = max(0.0, -1.1 * least) + 1e-12 * (abs(h00) + abs(h11))
    s00, s11 = h00 + shift, h11 + shift
    dd = s00 * s11 - h01 * h01
    if not (dd != 0 and math.isfinite(dd)):
        return b, math.nan, math.nan
    t0 = (h01 * g1 - s11 * g0) / dd
    t1 = (h01 * g0 - s00 * g1) / dd
    length = math.sqrt(t0 * t0 + t1 * t1)
    if length > radius:
        t0, t1 = t0 * (radius / length), t1 * (radius / length)
    pred = -(g0 * t0 + g1 * t1) - 0.5 * (t0 * (h00 * t0 + h01 * t1) + t1 * (h01 * t0 + h11 * t1))
    bn = [b[k] + t0 * E[0][k] + t1 * E[1][k] for k in range(3)]
    s = 1.0 / math.sqrt(_dot3(bn, bn))
    return [bn[0] * s, bn[1] * s, bn[2] * s], t0 * t0 + t1 * t1, pred


def _direction_newton_one(T: Array, b0: _Vec, max_iter: int, deadline: float | None,
                          radius: float = MAX_TURN, start: int = 0) -> tuple[_Vec, bool, int]:
    """``_direction_newton`` for one tensor T (3, 3, 3) from unit b0, from iteration start
    with the step's bound radius (as the batched loop hands them on): x = (a, b), converged,
    iterations."""
    ten = _TensorOne(T)
    A6 = [ten.A[u][v] for u, v in ENTRIES]
    T2 = sum(v * v for v in ten.t)
    st = _DirectionOne(ten, A6, T2, list(b0))
    for it in range(start, max_iter):
        if deadline is not None and time.monotonic() > deadline:
            raise DeadlineExceeded("the distance computation ran past the request deadline")
        bn, step2, pred = _direction_step_one(ten, st, radius)
        final = _negligible_one(step2, pred, st.g)
        if math.isfinite(pred):
            nxt = _DirectionOne(ten, A6, T2, bn)
            if nxt.g < st.g or final:
                st, radius = nxt, MAX_TURN
            else:
                radius = math.sqrt(step2) / 4
        else:
            radius /= 4
        if final or radius < 1e-12:
            return st.a + st.b, final, it + 1
    return st.a + st.b, False, max_iter


def _inverse_symmetric(m: Array) -> Array:
    """The inverse (3, 3, K) of each symmetric 3x3 matrix of entries m (6, K), by its
    cofactors (``_kernels.cofactors``; a zero determinant counted as 1e-300: the matrices here
    are positive definite unless lambda_1 is double)."""
    M = symmetric(m)
    cof = _k.cofactors(M)                    # symmetric, as M: the inverse is cof / det
    det = _k.dot0(M[0], cof[0])
    out: Array = cof / np.where(np.abs(det) > 1e-300, det, 1e-300)
    return out


def _direction_model(T: Array, B: Array, st: _Direction) -> tuple[Array, Array, Array]:
    """The quadratic model of g/2 at st in the tangent basis E (2, 3, K) of ``_tangent_bases``
    at b: E, the gradient's coordinates (2, K) and the Hessian's entries h00, h01, h11
    (3, K), for T (3, 3, 3, K) and B = sum_n T_n^T T_n (3, 3, K)."""
    a, b, W = st.a, st.b, st.W
    u = np.einsum("uk,unk->nk", a, W)
    R = np.einsum("nuvk,uk->vnk", T, a)                 # R[:, n] = T_n^T a
    grad = np.einsum("vnk,nk->vk", R, u) - np.einsum("uvk,vk->uk", B, b)
    E = _tangent_bases(b[None])[0]                       # (2, 3, K)
    G = np.einsum("nk,nuvk->uvk", u, T) + np.einsum("unk,vnk->uvk", W, R)
    GE = np.einsum("uvk,ivk->uik", G, E)
    RE = np.einsum("vnk,ivk->nik", R, E)
    aGE = np.einsum("uk,uik->ik", a, GE)
    c00, c11, c22, c01, c02, c12 = st.C6
    lam = st.lam
    Mi = _inverse_symmetric(np.array([lam - c00 + a[0] * a[0], lam - c11 + a[1] * a[1],
                                      lam - c22 + a[2] * a[2], a[0] * a[1] - c01,
                                      a[0] * a[2] - c02, a[1] * a[2] - c12]))
    H = (np.einsum("nik,njk->ijk", RE, RE) - np.einsum("iuk,uvk,jvk->ijk", E, B, E)
         - np.einsum("uik,uwk,wjk->ijk", GE, Mi, GE) + aGE[:, None] * aGE[None])
    sgb = np.einsum("uk,uk->k", b, grad)
    return E, np.einsum("iuk,uk->ik", E, grad), np.stack([H[0, 0] - sgb, H[0, 1], H[1, 1] - sgb])


def _direction_step(T: Array, B: Array, st: _Direction, radius: Array
                    ) -> tuple[Array, Array, Array]:
    """The Newton step in b at st (``_direction_model``), shifted by
    max(0, -1.1 h_min) + 1e-12 |H| for h_min the least eigenvalue of the 2x2 Hessian H, and
    shortened to at most radius (K,): the new unit b (3, K), |t|^2 and the decrease of g/2 the
    model predicts (K,), t the step's tangent coordinates (NaN where the shifted H is
    singular)."""
    E, (g0, g1), (h00, h01, h11) = _direction_model(T, B, st)
    b = st.b
    half = (h00 + h11) / 2
    least = half - np.sqrt(np.maximum(half * half - (h00 * h11 - h01 * h01), 0.0))
    shift = np.maximum(0.0, -1.1 * least) + 1e-12 * (np.abs(h00) + np.abs(h11))
    s00, s11 = h00 + shift, h11 + shift
    det = s00 * s11 - h01 * h01
    with np.errstate(divide="ignore", invalid="ignore"):
        t0 = (h01 * g1 - s11 * g0) / det
        t1 = (h01 * g0 - s00 * g1) / det
        cut = np.minimum(1.0, radius / np.sqrt(t0 * t0 + t1 * t1))
    t0 *= cut
    t1 *= cut
    pred = -(g0 * t0 + g1 * t1) - 0.5 * (t0 * (h00 * t0 + h01 * t1) + t1 * (h01 * t0 + h11 * t1))
    bn = b + t0 * E[0] + t1 * E[1]
    bn /= np.sqrt(np.einsum("uk,uk->k", bn, bn))
    return bn, t0 * t0 + t1 * t1, pred


def _direction_newton(T: Array, b: Array, max_iter: int, deadline: float | None,
                      hand_off: int = HAND_OFF) -> Ends:
    """Damped Newton in b alone (``_Direction``) for tensors T (K, 3, 3, 3) from unit b (K, 3).

    A step is taken when g falls or its predicted decrease is negligible (then the item has
    converged); the steps are at most MAX_TURN long, and after a step not taken at most a
    quarter of its length, until one shorter than 1e-12 ends the item unconverged. As in
    ``_levenberg_marquardt``, once at most ``hand_off`` items iterate (and a batch this small
    from the start) each goes on from its state in the same loop on Python floats
    (``_direction_newton_one``), whose iterations cost a fifth of these over few items.
    Returns a, b, f, converged, iterations and the residual R (K, 3, 3, 3) at (a, b),
    f = |R|^2 from R, like ``_levenberg_marquardt``.
    """
    K = T.shape[0]
    if K <= hand_off:
        ends = [_direction_newton_one(t, v, max_iter, deadline) for t, v in zip(T, b.tolist(),
                                                                                strict=True)]
        return _ends_at(T, np.array([e[0] for e in ends]).reshape((K, 2, 3)),
                        np.array([e[1] for e in ends], dtype=bool),
                        np.array([e[2] for e in ends], dtype=np.int64))
    T = T_all = np.ascontiguousarray(np.moveaxis(T, 0, -1))      # (3, 3, 3, K)
    A = np.einsum("nuvk,nwvk->uwk", T, T)
    A6 = np.array([A[u, v] for u, v in ENTRIES])
    B = np.einsum("nuvk,nuwk->vwk", T, T)
    T2 = _sum_squares_items(T)
    st = _Direction(T, A6, T2, np.ascontiguousarray(b.T))
    a_out, b_out = st.a.copy(), st.b.copy()
    conv_out = np.zeros(K, dtype=bool)
    its_out = np.full(K, max_iter, dtype=np.int64)
    idx: Array = np.arange(K)
    radius = np.full(K, MAX_TURN)
    for it in range(max_iter):
        if idx.size <= hand_off:
            for j, i in enumerate(idx.tolist()):
                xj, conv_out[i], its_out[i] = _direction_newton_one(
                    T[..., j], st.b[:, j].tolist(), max_iter, deadline, float(radius[j]), it)
                a_out[:, i], b_out[:, i] = xj[:3], xj[3:]
            break
        if deadline is not None and time.monotonic() > deadline:
            raise DeadlineExceeded("the distance computation ran past the request deadline")
        bn, step2, pred = _direction_step(T, B, st, radius)
        final = _negligible(step2, pred, st.g)
        sane = np.isfinite(pred)
        nxt = _Direction(T, A6, T2, np.where(sane, bn, st.b))
        take = sane & ((nxt.g < st.g) | final)
        st.merge(take, nxt)
        radius = np.where(take, MAX_TURN, np.where(sane, np.sqrt(step2), radius) / 4)
        done = final | (radius < 1e-12)
        if np.any(done):
            di = idx[done]
            a_out[:, di], b_out[:, di] = st.a[:, done], st.b[:, done]
            conv_out[di], its_out[di] = final[done], it + 1
            keep = ~done
            if not keep.any():
                break
            idx, T, T2, A6, B, radius = (_compress(keep, v)
                                         for v in (idx, T, T2, A6, B, radius))
            st.take(keep)
    else:
        a_out[:, idx], b_out[:, idx] = st.a, st.b
    return _ends_at(np.moveaxis(T_all, -1, 0), np.stack([a_out.T, b_out.T], axis=1), conv_out,
                    its_out)
