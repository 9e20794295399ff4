"""Distance to the manifold of trifocal tensors, and the nearest trifocal tensor.

Every tensor of the form ``T[n] = X[:, n] b^T - a Y[:, n]^T`` is trifocal (Definition 1, SPEC
sign), so for fixed epipoles (a, b) = (e21, e31) the trifocal tensors form a linear space whose
orthogonal complement is ``{N : a^T N[n] = 0, N[n] b = 0}``. The least-squares residual of a
unit tensor against that space is therefore ``R[n] = Q_a T[n] Q_b`` with ``Q_x = I - x x^T``,
and

    distance(T)^2 = min over unit a, b of  sum_n |Q_a T[n] Q_b|^2,

a nonlinear least-squares problem in the four degrees of freedom of the epipoles, the other 14
of the 18-dimensional manifold (X, Y up to gauge, and scale) being eliminated exactly (variable
projection). It is solved by Levenberg-Marquardt on the two spheres, batched over tensors and
over several starting points (the decomposition's epipoles, and pairs built from the singular
vectors of the tensor's unfoldings) so that it does not stop in a poor local minimum.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ._arrays import Array, cross, unit
from .decompose import NullLines, canonical_cameras, epipoles_from_null_lines, epipoles_from_tensor
from .errors import DeadlineExceeded

MAX_ITERATIONS = 100
# Tensors this close to the manifold converge from the decomposition's epipoles; farther ones
# are restarted from more points (a test compares with 30 random starts over all 24 camera
# parameters).
RESTART_ABOVE = 1e-3
_EYE = np.eye(3)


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


def _tangent_basis(x: Array) -> Array:
    """Two unit vectors orthogonal to unit x and to each other, (..., 2, 3)."""
    axis = np.argmin(np.abs(x), axis=-1)
    e = np.eye(3)[axis]
    u = unit(cross(x, e))
    v = cross(x, u)
    return np.stack([u, v], axis=-2)


def _objective(T: Array, a: Array, b: Array) -> Array:
    r = residual(T, a, b)
    out: Array = np.sum(r * r, axis=(-1, -2, -3))
    return out


def _more_starts(T: Array) -> tuple[Array, Array]:
    """Further starting epipoles, (K, 3, 3) each: pairs of singular vectors of the unfoldings
    of T along the u index (view j, where e21 lives) and the v index (view k, e31)."""
    U = np.linalg.svd(np.moveaxis(T, -2, -1).reshape(T.shape[:-3] + (9, 3)))[2]
    V = np.linalg.svd(T.reshape(T.shape[:-3] + (9, 3)))[2]
    return U[..., ::-1, :], V[..., ::-1, :]


def _jacobian(T: Array, a: Array, b: Array, Ba: Array, Bb: Array) -> Array:
    """d vec(Q_a T Q_b) / d(alpha, beta) for a -> a + Ba^T alpha, b -> b + Bb^T beta."""
    Qa, Qb = _projector(a), _projector(b)
    TQb = T @ Qb[..., None, :, :]
    QaT = Qa[..., None, :, :] @ T
    cols = []
    for i in range(2):
        u = Ba[..., i, :]
        dQ = u[..., :, None] * a[..., None, :] + a[..., :, None] * u[..., None, :]
        cols.append(-(dQ[..., None, :, :] @ TQb))
    for i in range(2):
        v = Bb[..., i, :]
        dQ = v[..., :, None] * b[..., None, :] + b[..., :, None] * v[..., None, :]
        cols.append(-(QaT @ dQ[..., None, :, :]))
    J = np.stack(cols, axis=-1)  # (..., 3, 3, 3, 4)
    return J.reshape(J.shape[:-4] + (27, 4))


def _levenberg_marquardt(T: Array, a: Array, b: Array, max_iter: int,
                         deadline: float | None) -> tuple[Array, Array, Array, Array, Array]:
    """Batched LM over (a, b) on S^2 x S^2. T (K, 3, 3, 3); a, b (K, 3)."""
    K = T.shape[0]
    f = _objective(T, a, b)
    mu = np.full(K, 1e-3)
    converged = f <= 1e-30
    iterations = np.zeros(K, dtype=np.int64)
    eye4 = np.eye(4)
    for _ in range(max_iter):
        if deadline is not None and time.monotonic() > deadline:
            raise DeadlineExceeded("the distance computation ran past the request deadline")
        act = np.flatnonzero(~converged)
        if act.size == 0:
            break
        Ta, aa, bb, ff, mm = T[act], a[act], b[act], f[act], mu[act]
        Ba, Bb = _tangent_basis(aa), _tangent_basis(bb)
        r = residual(Ta, aa, bb).reshape(-1, 27)
        J = _jacobian(Ta, aa, bb, Ba, Bb)
        H = np.einsum("kri,krj->kij", J, J)
        g = np.einsum("kri,kr->ki", J, r)
        scale = np.trace(H, axis1=-2, axis2=-1) / 4 + 1e-300
        step = -np.linalg.solve(H + (mm * scale)[:, None, None] * eye4, g[..., None])[..., 0]
        na = unit(aa + np.einsum("ki,kij->kj", step[:, :2], Ba))
        nb = unit(bb + np.einsum("ki,kij->kj", step[:, 2:], Bb))
        nf = _objective(Ta, na, nb)
        better = nf < ff
        iterations[act] += 1
        a[act] = np.where(better[:, None], na, aa)
        b[act] = np.where(better[:, None], nb, bb)
        f[act] = np.where(better, nf, ff)
        mu[act] = np.where(better, np.maximum(mm / 3, 1e-12), mm * 4)
        gain = (ff - nf) / np.maximum(ff, 1e-300)
        tiny_step = np.sqrt(np.sum(step * step, axis=-1)) <= 1e-12
        done = ((better & (gain <= 1e-13)) | (np.minimum(nf, ff) <= 1e-30) | tiny_step
                | (mm > 1e12))
        converged[act] = done
    return a, b, f, converged, iterations


def nearest_trifocal(T: Array, *, max_iter: int = MAX_ITERATIONS,
                     deadline: float | None = None, nl: NullLines | None = None,
                     restart_above: float = RESTART_ABOVE) -> Projection:
    """The trifocal tensor nearest to each unit tensor T (..., 3, 3, 3), with its distance.

    ``distance = min |T - T*|_F`` over trifocal T* of any scale and sign (T of unit norm), in
    [0, 1]. LM starts from the decomposition's epipoles; a tensor left farther than
    ``restart_above`` from the manifold is restarted from three more pairs and the best end
    kept. Raises DeadlineExceeded when ``time.monotonic()`` passes ``deadline``.
    """
    batch = T.shape[:-3]
    flat = T.reshape((-1, 3, 3, 3))
    if nl is None:
        a0, b0 = epipoles_from_tensor(flat)
    else:
        a0, b0 = (e.reshape(-1, 3) for e in epipoles_from_null_lines(T, nl))
    a, b, f, conv, its = _levenberg_marquardt(flat, a0.copy(), b0.copy(), max_iter, deadline)
    far = np.flatnonzero(f > restart_above ** 2)
    if far.size:
        ua, vb = _more_starts(flat[far])
        S = ua.shape[-2]
        ra, rb, rf, rc, ri = _levenberg_marquardt(
            np.repeat(flat[far], S, axis=0), ua.reshape(-1, 3).copy(), vb.reshape(-1, 3).copy(),
            max_iter, deadline)
        rf = rf.reshape(-1, S)
        best = np.argmin(rf, axis=-1)
        pick = np.arange(far.size) * S + best
        better = rf[np.arange(far.size), best] < f[far]
        take = far[better]
        a[take], b[take], f[take] = ra[pick][better], rb[pick][better], rf.min(-1)[better]
        conv[take], its[take] = rc[pick][better], its[take] + ri[pick][better]
    dist = np.sqrt(np.clip(f, 0.0, 1.0))
    nearest = flat - residual(flat, a, b)
    cameras = canonical_cameras(nearest, a, b)
    return Projection(distance=dist.reshape(batch), nearest=nearest.reshape(batch + (3, 3, 3)),
                      cameras=cameras.reshape(batch + (3, 3, 4)),
                      epipoles=(a.reshape(batch + (3,)), b.reshape(batch + (3,))),
                      converged=conv.reshape(batch), iterations=its.reshape(batch))
