"""Distance to the manifold of trifocal tensors, and the nearest trifocal tensor.

Every tensor of the form ``T[n] = X[:, n] b^T - a Y[:, n]^T`` is trifocal (Definition 1, SPEC
sign), so for fixed epipoles (a, b) = (e21, e31) the trifocal tensors form a linear space whose
orthogonal complement is ``{N : a^T N[n] = 0, N[n] b = 0}``. The least-squares residual of a
unit tensor against that space is therefore ``R[n] = Q_a T[n] Q_b`` with ``Q_x = I - x x^T``,
and

    distance(T)^2 = min over unit a, b of  sum_n |Q_a T[n] Q_b|^2,

a nonlinear least-squares problem in the four degrees of freedom of the epipoles, the other 14
of the 18-dimensional manifold (X, Y up to gauge, and scale) being eliminated exactly (variable
projection). It is solved by a damped Newton method on the two spheres, batched over tensors
and over several starting points (the decomposition's epipoles, and pairs built from the
singular vectors of the tensor's unfoldings) so that it does not stop in a poor local minimum.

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

Far from a minimum the steps are Levenberg-Marquardt (Gauss-Newton, as the optimiser always
was, so that it settles in the same minima); once a step is shorter than ``SWITCH`` (or from
the start when ``f <= NEAR``, a distance below 1e-3) they are Newton steps, which converge
quadratically. A Newton step too short for the cubic remainder of the model to undo
its predicted decrease is taken without evaluating f, and so is the last step, whose
predicted decrease is negligible: from the decomposition's epipoles a tensor with noise 1e-6
takes two iterations.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from ._arrays import Array, some
from .decompose import (
    NullLines,
    canonical_cameras,
    common_points_one,
    epipoles_from_null_lines,
    epipoles_from_tensor,
)
from .errors import DeadlineExceeded

MAX_ITERATIONS = 100
# Tensors this close to the manifold converge from the decomposition's epipoles; farther ones
# are restarted from more points (a test compares with 30 random starts over all 24 camera
# parameters).
RESTART_ABOVE = 1e-3
# Converged when a step would lower f/2 by at most PRED_TOL f (or is shorter than 1e-12).
PRED_TOL = 1e-12
# Newton steps from the start for f <= NEAR, otherwise after a Gauss-Newton step shorter than
# SWITCH (larger values reach other, sometimes poorer, minima from far starts).
NEAR = 1e-6
SWITCH = 1e-2
NEWTON_MU = 1e-12
# Along a step d the remainder of the quadratic model of f is below about 6 |d|^3 for a unit
# tensor (f is a trigonometric polynomial of degree 4 along great circles, with values in
# [0, 1]); a Newton step with CUBIC |d|^3 <= its predicted decrease is taken unevaluated.
CUBIC = 100.0
# Batches of at most this many items keep the inverse of a short Newton step's matrix, to test
# convergence at the next point without building the Hessian again.
CHORD_ITEMS = 24

_EYE = np.eye(3)
_EYE6 = np.eye(6)
_BLOCKS = np.kron(np.eye(2), np.ones((3, 3)))                           # the a and b blocks
_GAUSS_NEWTON = np.kron(np.array([[-1.0, 1.0], [1.0, -1.0]]), np.ones((3, 3)))
_EYE34 = np.eye(3, 4)
# S_n of ``_moments`` for one tensor as one scatter: entry (u, v) of T[n] (source u * 3 + v)
# goes to (u, 3 + v) and to (3 + v, u) of the 6x6 matrix (flat index).
_S_SRC = np.array([u * 3 + v for u in range(3) for v in range(3)] * 2, dtype=np.intp)
_S_DST = np.array([u * 6 + 3 + v for u in range(3) for v in range(3)]
                  + [(3 + v) * 6 + u for u in range(3) for v in range(3)], dtype=np.intp)


@dataclass(frozen=True)
class Projection:
    distance: Array     # (...): |T - T*| for the unit tensor T: the sine of the angle
    nearest: Array      # (..., 3, 3, 3): T*, the nearest trifocal tensor at the scale of T
    cameras: Array      # (..., 3, 3, 4): canonical witness cameras of T*
    epipoles: tuple[Array, Array]  # (e21, e31) of T*
    converged: Array    # (...)
    iterations: Array   # (...)


def _projector(x: Array) -> Array:
    out: Array = _EYE - x[..., :, None] * x[..., None, :]
    return out


def residual(T: Array, a: Array, b: Array) -> Array:
    """``Q_a T[n] Q_b`` for unit a, b: the part of T no tensor with these epipoles explains."""
    out: Array = _projector(a)[..., None, :, :] @ T @ _projector(b)[..., None, :, :]
    return out


def _more_starts(T: Array) -> tuple[Array, Array]:
    """Further starting epipoles, (K, 3, 3) each: pairs of singular vectors of the unfoldings
    of T along the u index (view j, where e21 lives) and the v index (view k, e31)."""
    U = np.linalg.svd(np.moveaxis(T, -2, -1).reshape(T.shape[:-3] + (9, 3)))[2]
    V = np.linalg.svd(T.reshape(T.shape[:-3] + (9, 3)))[2]
    return U[..., ::-1, :], V[..., ::-1, :]


def _moments(T: Array) -> Array:
    """NS (K, 4, 6, 6): NS[:, 0] = N = -blockdiag(A, B) and NS[:, 1 + n] = S_n."""
    NS = np.zeros((T.shape[0], 4, 6, 6))
    NS[:, 1:, :3, 3:] = T
    NS[:, 1:, 3:, :3] = T.swapaxes(-1, -2)
    NS[:, 0, :3, :3] = -np.einsum("knuv,knwv->kuw", T, T)
    NS[:, 0, 3:, 3:] = -np.einsum("knuv,knuw->kvw", T, T)
    return NS


def _at(NS: Array, x: Array) -> tuple[Array, Array]:
    """W (K, 4, 6) with W[:, 0] = N x and W[:, 1 + n] = Z_n, and cc (K, 4) = (1, c)."""
    W: Array = (NS @ x[:, None, :, None])[..., 0]
    cc: Array = (W[:, :, :3] @ x[:, :3, None])[..., 0]
    cc[:, 0] = 1.0
    return W, cc


def _newton_matrix(NS: Array, cc: Array, ZZ: Array) -> Array:
    """Half the Hessian of f in R^6, ``N + sum_n (Z_n Z_n^T + c_n S_n)`` (K, 6, 6), from
    ``ZZ = sum_n Z_n Z_n^T``."""
    k = NS.shape[0]
    out: Array = (cc[:, None, :] @ NS.reshape(k, 4, 36)).reshape(k, 6, 6) + ZZ
    return out


def _residual_at(T: Array, x: Array, W: Array, cc: Array) -> Array:
    """``Q_a T_n Q_b = T_n - a (T_n^T a - c_n b)^T - (T_n b) b^T`` from W and cc, (K, 3, 3, 3)."""
    a, b = x[:, None, :3], x[:, None, 3:]
    out: Array = (T - a[..., :, None] * (W[:, 1:, None, 3:] - cc[:, 1:, None, None]
                                         * b[..., None, :])
                  - W[:, 1:, :3, None] * b[..., None, :])
    return out


def _sum_squares(R: Array) -> Array:
    out: Array = np.einsum("knuv,knuv->k", R, R)
    return out


def _retract(x: Array, d: Array) -> Array:
    """(unit(a + d_a), unit(b + d_b))."""
    y = x + d
    out: Array = y / np.sqrt((y * y) @ _BLOCKS)
    return out


def _negligible(step2: Array, pred: Array, f: Array) -> Array:
    out: Array = (step2 <= 1e-24) | ((pred >= 0) & (pred <= PRED_TOL * f))
    return out


def _levenberg_marquardt(T: Array, a: Array, b: Array, max_iter: int, deadline: float | None
                         ) -> tuple[Array, Array, Array, Array, Array, Array]:
    """Batched damped Newton over (a, b) on S^2 x S^2. T (K, 3, 3, 3); a, b (K, 3).

    Returns a, b, f, converged, iterations and the residual R (K, 3, 3, 3) at (a, b), with
    ``f = |R|^2``.
    """
    K = T.shape[0]
    NS = NS_all = _moments(T)
    T_all = T
    x_out = np.concatenate([a, b], axis=-1)
    conv_out = np.zeros(K, dtype=bool)
    its_out = np.zeros(K, dtype=np.int64)
    # the items still iterating, and their state at their current point x
    idx: Array = np.arange(K)
    x = x_out
    W, cc = _at(NS, x)
    f = _sum_squares(_residual_at(T, x, W, cc))
    mu = np.full(K, 1e-3)                  # Levenberg-Marquardt damping of Gauss-Newton steps
    newton: Array = f <= NEAR              # the next step is a Newton step
    radius = np.full(K, SWITCH ** 2)       # squared Gauss-Newton step that switches to Newton
    done = f <= 1e-30
    chord: Array | None = None             # inverse of the last step's matrix, while valid
    for it in range(max_iter + 1):
        ndone = np.count_nonzero(done)
        if ndone == idx.size:
            x_out[idx], conv_out[idx], its_out[idx] = x, True, it
            break
        if ndone:
            di = idx[done]
            x_out[di], conv_out[di], its_out[di] = x[done], True, it
            keep = ~done
            idx, NS, T, x, W, cc, f, mu, newton, radius = (
                v[keep] for v in (idx, NS, T, x, W, cc, f, mu, newton, radius))
        if it == max_iter:
            x_out[idx], its_out[idx] = x, it
            break
        if deadline is not None and time.monotonic() > deadline:
            raise DeadlineExceeded("the distance computation ran past the request deadline")
        k = idx.size
        g6 = (cc[:, None, :] @ W)[:, 0]
        XX = x[:, :, None] * x[:, None, :] * _BLOCKS
        P = _EYE6 - XX
        g = (P @ g6[..., None])[..., 0]
        if chord is not None:
            # every item's last step was a short Newton step: the Hessian has hardly changed
            d = -(chord @ g[..., None])[..., 0]
            step2 = np.einsum("ks,ks->k", d, d)
            final = _negligible(step2, 0.5 * (NEWTON_MU * step2 - np.einsum("ks,ks->k", g, d)),
                                f)
            if np.count_nonzero(final) == k:
                x, done = _retract(x, d), final
                continue
            chord = None
        s6 = -(g6 * x) @ _BLOCKS           # (s_a, s_a, s_a, s_b, s_b, s_b)
        Z = W[:, 1:]
        ZZ = Z.swapaxes(1, 2) @ Z
        nnewton = np.count_nonzero(newton)
        damp: Array | float
        if nnewton == k:
            M = _newton_matrix(NS, cc, ZZ)
            damp = NEWTON_MU
        else:
            M = (NS[:, 0] + ZZ) * _GAUSS_NEWTON
            if nnewton:
                M = np.where(newton[:, None, None], _newton_matrix(NS, cc, ZZ), M)
            # mu times trace(J^T J) / 4 = (s_a + s_b + f) / 2, as the optimiser always did
            damp = np.where(newton, NEWTON_MU, mu * ((s6[:, 0] + s6[:, 3] + f) / 2))[:, None]
        M.reshape(k, 36)[:, ::7] += s6 + damp
        # P (M + D) P on the tangent space, the identity on its complement
        if nnewton == k and k <= CHORD_ITEMS:
            inverse = np.linalg.inv(P @ M @ P + XX)
            d = -(inverse @ g[..., None])[..., 0]
        else:
            inverse = None
            d = -np.linalg.solve(P @ M @ P + XX, g[..., None])[..., 0]
        step2 = np.einsum("ks,ks->k", d, d)
        # the decrease of f/2 the model predicts: -(g.d + d^T H d / 2), H d = -g - damp d
        pred = 0.5 * (np.ravel(damp) * step2 - np.einsum("ks,ks->k", g, d))
        final = _negligible(step2, pred, f)
        xn = _retract(x, d)
        if np.count_nonzero(final) == k:
            x, done = xn, final
            continue
        blind = final | (newton & (CUBIC * step2 * np.sqrt(step2) <= pred))
        Wn, ccn = _at(NS, xn)
        if np.count_nonzero(blind) == k:
            x, W, cc, done = xn, Wn, ccn, final
            if not np.count_nonzero(final):
                chord = inverse
            continue
        fn = _sum_squares(_residual_at(T, xn, Wn, ccn))
        better = fn < f
        take = better | blind
        x = np.where(take[:, None], xn, x)
        W = np.where(take[:, None, None], Wn, W)
        cc = np.where(take[:, None], ccn, cc)
        f = np.where(take, fn, f)
        mu = np.where(newton, mu, np.where(better, np.maximum(mu / 3, 1e-12), mu * 4))
        # a Newton step that failed: back to Gauss-Newton until the steps are 10x shorter
        radius = np.where(newton & ~take, radius * 1e-2, radius)
        newton = take & (newton | (step2 <= radius))
        done = final | (f <= 1e-30) | (mu > 1e12)
    W, cc = _at(NS_all, x_out)
    R = _residual_at(T_all, x_out, W, cc)
    return x_out[:, :3], x_out[:, 3:], _sum_squares(R), conv_out, its_out, R


# --- one tensor ---------------------------------------------------------------------------
#
# A request checks one tensor, and over one tensor each numpy call costs more than its
# arithmetic: the loop below is ``_levenberg_marquardt`` for K = 1 with the masks, gathers and
# per-item bookkeeping replaced by Python floats and branches, (6,) and (4, 6) arrays in place
# of (K, 6) and (K, 4, 6), and matmul in place of einsum. It takes the same steps (a test
# compares it with the batched loop on every kind of tensor).

def _moments_one(T: Array) -> tuple[Array, Array]:
    """NS (4, 6, 6) of ``_moments`` for one tensor T (3, 3, 3), and its (4, 36) view; N from
    ``sum_n S_n S_n = blockdiag(A, B)``."""
    flat = np.zeros((4, 36))
    flat[1:, _S_DST] = T.reshape(3, 9)[:, _S_SRC]
    NS = flat.reshape(4, 6, 6)
    S = NS[1:]
    NS[0] = -np.add.reduce(S @ S)
    return NS, flat


def _at_one(NS: Array, x: Array) -> tuple[Array, Array, Array, Array]:
    """``_at`` for one tensor, W (4, 6) and cc (4,), with XX = blockdiag(a a^T, b b^T) and
    the tangent projector P = I - XX (6, 6) at x."""
    W: Array = NS @ x
    cc: Array = W[:, :3] @ x[:3]
    cc[0] = 1.0
    XX: Array = np.multiply.outer(x, x) * _BLOCKS
    return W, cc, XX, _EYE6 - XX


def _residual_one(T: Array, P: Array) -> Array:
    """``residual`` for one tensor from the projector P at x: Q_a T[n] Q_b, (3, 3, 3)."""
    out: Array = P[:3, :3] @ T @ P[3:, 3:]
    return out


def _sum_squares_one(R: Array) -> float:
    r = R.reshape(27)
    return float(r @ r)


def _retract_one(x: Array, d: list[float]) -> Array:
    """``_retract`` of one x by the step d, on Python floats."""
    y0, y1, y2, y3, y4, y5 = (u + v for u, v in zip(x.tolist(), d, strict=True))
    na = math.sqrt(y0 * y0 + y1 * y1 + y2 * y2)
    nb = math.sqrt(y3 * y3 + y4 * y4 + y5 * y5)
    return np.array([y0 / na, y1 / na, y2 / na, y3 / nb, y4 / nb, y5 / nb])


def _step_one(factors: _LU, g: Array) -> tuple[list[float], float, float]:
    """The step d = -A^-1 g from A's factors, |d|^2 and g . d, on Python floats."""
    gl = g.tolist()
    d = [-v for v in _lu_solve_one(factors, gl)]
    return (d, d[0] * d[0] + d[1] * d[1] + d[2] * d[2] + d[3] * d[3] + d[4] * d[4] + d[5] * d[5],
            sum([u * v for u, v in zip(gl, d, strict=True)]))


def _negligible_one(step2: float, pred: float, f: float) -> bool:
    return step2 <= 1e-24 or 0 <= pred <= PRED_TOL * f


_LU = tuple[list[list[float]], list[int]]


def _lu_one(A: list[list[float]]) -> _LU:
    """The LU factors of a 6x6 matrix by Gaussian elimination with partial pivoting (what
    LAPACK's getrf does for so small a matrix): the rows in pivot order with the multipliers
    below the diagonal, and that order. On Python floats: inside the server a cold LAPACK
    call costs a request several times its arithmetic. Raises LinAlgError on a zero pivot,
    as np.linalg.inv and solve do."""
    a = [row[:] for row in A]
    order = [0, 1, 2, 3, 4, 5]
    for k in range(6):
        p, big = k, abs(a[k][k])
        for i in range(k + 1, 6):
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
        rest = range(k + 1, 6)
        for i in rest:
            ri = a[i]
            m = ri[k] / pivot
            ri[k] = m
            for j in rest:
                ri[j] -= m * rk[j]
    return a, order


def _lu_solve_one(factors: _LU, b: list[float]) -> list[float]:
    """x with A x = b from ``_lu_one(A)``."""
    lu, order = factors
    y0, y1, y2, y3, y4, y5 = (b[i] for i in order)
    r1, r2, r3, r4, r5 = lu[1], lu[2], lu[3], lu[4], lu[5]
    y1 -= r1[0] * y0
    y2 -= r2[0] * y0 + r2[1] * y1
    y3 -= r3[0] * y0 + r3[1] * y1 + r3[2] * y2
    y4 -= r4[0] * y0 + r4[1] * y1 + r4[2] * y2 + r4[3] * y3
    y5 -= r5[0] * y0 + r5[1] * y1 + r5[2] * y2 + r5[3] * y3 + r5[4] * y4
    r0 = lu[0]
    y5 /= r5[5]
    y4 = (y4 - r4[5] * y5) / r4[4]
    y3 = (y3 - r3[4] * y4 - r3[5] * y5) / r3[3]
    y2 = (y2 - r2[3] * y3 - r2[4] * y4 - r2[5] * y5) / r2[2]
    y1 = (y1 - r1[2] * y2 - r1[3] * y3 - r1[4] * y4 - r1[5] * y5) / r1[1]
    y0 = (y0 - r0[1] * y1 - r0[2] * y2 - r0[3] * y3 - r0[4] * y4 - r0[5] * y5) / r0[0]
    return [y0, y1, y2, y3, y4, y5]


def _levenberg_marquardt_one(T: Array, x: Array, max_iter: int, deadline: float | None
                             ) -> tuple[Array, float, bool, int, Array, Array, Array]:
    """``_levenberg_marquardt`` for one tensor T (3, 3, 3) from x = (a, b) (6,).

    Returns x, f, converged, iterations, and at x the residual R (3, 3, 3), W (4, 6) and the
    projector P (6, 6).
    """
    NS, NS36 = _moments_one(T)
    W, cc, XX, P = _at_one(NS, x)
    f = _sum_squares_one(_residual_one(T, P))
    mu = 1e-3
    newton = f <= NEAR
    radius = SWITCH ** 2
    done = f <= 1e-30
    conv, its = False, max_iter
    chord: _LU | None = None               # factors of the last Newton step's matrix
    for it in range(max_iter + 1):
        if done:
            conv, its = True, it
            break
        if it == max_iter:
            break
        if deadline is not None and time.monotonic() > deadline:
            raise DeadlineExceeded("the distance computation ran past the request deadline")
        g6 = cc @ W
        g = P @ g6
        if chord is not None:
            d, step2, gd = _step_one(chord, g)
            if _negligible_one(step2, 0.5 * (NEWTON_MU * step2 - gd), f):
                x, done = _retract_one(x, d), True
                continue
            chord = None
        s6 = -(g6 * x) @ _BLOCKS
        Z = W[1:]
        ZZ = Z.T @ Z
        if newton:
            M = (cc @ NS36).reshape(6, 6) + ZZ
            damp = NEWTON_MU
        else:
            M = (NS[0] + ZZ) * _GAUSS_NEWTON
            s = s6.tolist()
            damp = mu * ((s[0] + s[3] + f) / 2)
        M += _EYE6 * (s6 + damp)
        factors = _lu_one((P @ M @ P + XX).tolist())
        d, step2, gd = _step_one(factors, g)
        pred = 0.5 * (damp * step2 - gd)
        xn = _retract_one(x, d)
        if _negligible_one(step2, pred, f):
            x, done = xn, True
            continue
        state = _at_one(NS, xn)
        if newton and CUBIC * step2 * math.sqrt(step2) <= pred:
            x, (W, cc, XX, P), chord = xn, state, factors
            continue
        fn = _sum_squares_one(_residual_one(T, state[3]))
        better = fn < f
        if better:
            x, (W, cc, XX, P), f = xn, state, fn
        elif newton:
            # a Newton step that failed: back to Gauss-Newton until the steps are 10x shorter
            radius *= 1e-2
        if not newton:
            mu = max(mu / 3, 1e-12) if better else mu * 4
        newton = better and (newton or step2 <= radius)
        done = f <= 1e-30 or mu > 1e12
    W, _, _, P = _at_one(NS, x)
    R = _residual_one(T, P)
    return x, _sum_squares_one(R), conv, its, R, W, P


def _cameras_one(x: Array, W: Array, P: Array) -> Array:
    """``canonical_cameras(T - R, a, b)`` at the end x of the optimiser, from W and P there:
    the columns T*[n] b = T[n] b and T*[n]^T a = T[n]^T a (R b = 0, R^T a = 0), and
    b b^T - I = -Q_b, (3, 3, 4)."""
    cams = np.empty((3, 3, 4))
    cams[0] = _EYE34
    cams[1:, :, 3] = x.reshape(2, 3)
    cams[1, :, :3] = W[1:, :3].T
    cams[2, :, :3] = -(P[3:, 3:] @ W[1:, 3:].T)
    return cams


def nearest_trifocal(T: Array, *, max_iter: int = MAX_ITERATIONS,
                     deadline: float | None = None, nl: NullLines | None = None,
                     restart_above: float = RESTART_ABOVE) -> Projection:
    """The trifocal tensor nearest to each unit tensor T (..., 3, 3, 3), with its distance.

    ``distance = min |T - T*|_F`` over trifocal T* of any scale and sign (T of unit norm), in
    [0, 1]. The optimiser starts from the decomposition's epipoles; a tensor left farther than
    ``restart_above`` from the manifold is restarted from three more pairs and the best end
    kept. Raises DeadlineExceeded when ``time.monotonic()`` passes ``deadline``.
    """
    batch = T.shape[:-3]
    flat = T.reshape((-1, 3, 3, 3))
    start = (common_points_one(nl) if flat.shape[0] == 1 and nl is not None
             and not some(nl.rank_one) else None)
    if start is None:
        e21, e31 = epipoles_from_tensor(flat) if nl is None else epipoles_from_null_lines(T, nl)
    if flat.shape[0] == 1:
        x0 = (np.array(start) if start is not None
              else np.concatenate((e21.reshape(3), e31.reshape(3))))
        x1, f1, c1, i1, R1, W1, P1 = _levenberg_marquardt_one(flat[0], x0, max_iter, deadline)
        if f1 <= restart_above ** 2:
            nearest1, cams1 = flat[0] - R1, _cameras_one(x1, W1, P1)
            e21, e31 = x1[:3], x1[3:]
            dist1, conv1 = np.array(math.sqrt(min(f1, 1.0))), np.array(c1)
            its1 = np.array(i1, dtype=np.int64)
            if batch:
                dist1, conv1 = dist1.reshape(batch), conv1.reshape(batch)
                its1 = its1.reshape(batch)
                nearest1, cams1 = nearest1.reshape(T.shape), cams1.reshape(batch + (3, 3, 4))
                e21, e31 = e21.reshape(batch + (3,)), e31.reshape(batch + (3,))
            return Projection(distance=dist1, nearest=nearest1, cameras=cams1,
                              epipoles=(e21, e31), converged=conv1, iterations=its1)
        # far: the restarts below compare their f with this one, both summed by einsum
        a, b, R = x1[None, :3].copy(), x1[None, 3:].copy(), R1[None]
        f, conv, its = _sum_squares(R), np.array([c1]), np.array([i1], dtype=np.int64)
    else:
        a, b, f, conv, its, R = _levenberg_marquardt(flat, e21.reshape(-1, 3),
                                                     e31.reshape(-1, 3), max_iter, deadline)
    far = np.flatnonzero(f > restart_above ** 2)
    if far.size:
        ua, vb = _more_starts(flat[far])
        S = ua.shape[-2]
        ra, rb, rf, rc, ri, rR = _levenberg_marquardt(
            np.repeat(flat[far], S, axis=0), ua.reshape(-1, 3), vb.reshape(-1, 3),
            max_iter, deadline)
        rf = rf.reshape(-1, S)
        best = np.argmin(rf, axis=-1)
        pick = np.arange(far.size) * S + best
        better = rf[np.arange(far.size), best] < f[far]
        take = far[better]
        a[take], b[take], f[take] = ra[pick][better], rb[pick][better], rf.min(-1)[better]
        conv[take], its[take] = rc[pick][better], its[take] + ri[pick][better]
        R[take] = rR[pick][better]
    dist = np.sqrt(np.minimum(f, 1.0))
    nearest = flat - R
    cameras = canonical_cameras(nearest, a, b)
    return Projection(distance=dist.reshape(batch), nearest=nearest.reshape(batch + (3, 3, 3)),
                      cameras=cameras.reshape(batch + (3, 3, 4)),
                      epipoles=(a.reshape(batch + (3,)), b.reshape(batch + (3,))),
                      converged=conv.reshape(batch), iterations=its.reshape(batch))
