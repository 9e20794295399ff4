"""The measures of docs/conventions.md §4: optimal triangulation of point triplets and of segment
triplets, and the residuals in pixels that the routes report, robust scoring uses and the benchmarks
compare.

**Points.** For cameras P_v and an observed point x_v in each view, the optimal 3D point is

    X* = argmin over X in P^3 of  sum_v |pi(P_v X) - x_v|^2,   pi(w) = (w_0 / w_2, w_1 / w_2),

the maximum-likelihood point under isotropic Gaussian pixel noise; the point residual is
``sqrt(sum_v |pi(P_v X*) - x_v|^2 / 3)`` (RMS over the views, of distances in pixels).

*Conditioning.* Each view is moved by Hartley's similarity ``H_v`` (``_normalise``): a point to
``s_v x + t_v``, a camera to ``H_v P_v`` (then divided by its norm: the scale of a camera is
no parameter). A similarity scales distances by ``s_v``, so the residual in pixels is the
normalised one divided by ``s_v``: every residual below is ``r_v = (pi(P'_v X) - x'_v) / s_v``,
the exact pixel residual computed from conditioned numbers. The world frame is not changed.

*Start (DLT).* The rows ``x P_v[2] - P_v[0]`` and ``y P_v[2] - P_v[1]`` of the six linear
equations give the normal matrix ``N = A^T A`` (4x4). Its adjugate is
``sum_k (prod_{j != k} lambda_j) v_k v_k^T``: where the least eigenvalue is well apart from the
others, every non-zero column of adj(N) is along the least eigenvector, the DLT solution. A
column of the adjugate is the generalised cross product of the other three columns of N (the
signed 3x3 minors), computed for all four columns at once by Laplace's expansion along the
row pairs (0, 1) and (2, 3) (twelve 2x2 minors, each cofactor three products of an entry and
a minor): arithmetic over lanes; the longest of the four is taken.
When all four vanish relative to |N|^3, N has rank <= 2: the rays of the three views are one
line (collinear centres and a point on their line) and the point is not determined.

*Refinement.* Gauss-Newton with Levenberg's damping on X, on the unit sphere of R^4. With
``w = P_v X`` and ``a_v = 1 / (s_v w_2)``, the Jacobian of the two residuals of view v is

    J_v = a_v [P_v[0] - pi_0 P_v[2] ; P_v[1] - pi_1 P_v[2]]       (2x4),

and ``J_v X = 0`` (the residual is homogeneous of degree 0 in X). Hence with ``V = sum J_v^T
J_v`` and ``g = sum J_v^T r_v`` (both orthogonal to X), the damped step of the 3 parameters of
the tangent space, ``delta = -B (B^T V B + mu I)^-1 B^T g`` for an orthonormal basis B of X's
complement, equals ``-(V + mu I + tau X X^T)^-1 g`` for any tau > 0: X is an eigenvector of
that matrix and g is orthogonal to it, so the solution is too. The 4x4 positive definite
system is solved over lanes (``lanes4.spd_solve``); the point is retracted as
``unit(X + delta)``. Each lane (point) keeps its own mu, by Nielsen's rule on the gain ratio
(actual over predicted decrease; ``gold``'s docstring), and a step that does not lower its
cost is refused. A lane has converged when the model predicts, or a step taken makes, a
decrease of at most ``REL_TOL`` times its cost, or the cost is below ``ABS_TOL`` (squared
pixels); the loop ends when every lane has, or after ``max_iterations``. Converged lanes
leave the loop once they are half of those in it (``_refine``): the slow ones (outliers)
then iterate alone, to the same answers.

**Segments.** For end points e_{v,1}, e_{v,2} (homogeneous, pixels) of the segment in view v
and a 3D line L with image ``l_v`` in view v, the distance of e to the image line is
``d = e . l_v / |(l_v0, l_v1)|``; the optimal line minimises ``sum_{v,e} d^2`` and the
segment residual is ``sqrt(sum_{v,e} d^2 / 6)``.

*Image of a line.* With L's antisymmetric 4x4 matrix ``M`` (``M_ij = L_ij``, M = A B^T - B A^T
for L the join of A, B), ``l_v[n] = P_r^T M P_s`` for the rows (r, s) = PAIRS[n], i.e.
``l = (P A) x (P B)``, linear in L: ``l_v = R_v L`` with ``R_v`` the 2x2 row minors of P_v
(``_kernels.row_minors``, eq. 12-14). ``d(l.e/|l|)/dl = (e - d (l_0, l_1, 0) / rho) / rho``,
rho = |(l_0, l_1)|; with respect to the camera, ``dd/dP = [g]_x P M`` (g = dd/dl): from
``dl = (dP A) x (P B) + (P A) x (dP B)``.

*Parametrisation*: Bartoli & Sturm's orthonormal representation (``plucker``).
*Start:* each segment's image line back-projects to the plane
``P_v^T l_v``; the line that best lies in the three planes is spanned by the two least right
singular vectors of the 3x4 matrix of the planes (one LAPACK call over all lines). When its
second singular value vanishes the three planes are one: the line is not determined.
Refinement as for points, with 4x4 blocks and no null direction.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from .. import _kernels as _k
from .._arrays import Array, as_array
from ..camera import validate_cameras
from ..errors import DegenerateConfigurationError, InvalidInputError
from ._normalise import Normalisation, normalisation
from .lanes4 import least_eigenvector4, spd_solve
from .plucker import cross_lanes, orthonormal, plucker, plucker_tangent, rotate_line, unit_lanes

# Gauss-Newton steps of the triangulations; converged when a step lowers the cost by at most
# REL_TOL of it (or the cost is below ABS_TOL squared pixels); REL_TOL is the gold standard's:
# the step that meets it is taken, so the cost is then within about REL_TOL^2 of its minimum
MAX_ITERATIONS = 50
REL_TOL = 1e-10
ABS_TOL = 1e-26
# The first damping, times tr(V) / 4. A point's depth is constrained far less than its image
# position (V's least tangent eigenvalue is 1e-5 - 1e-6 of its trace in Julia's scene), so
# 1e-6 damped the depth steps until mu had shrunk by 1/3 a step: 6 steps from the DLT to
# 1e-12 at N = 100. At 1e-9 the DLT's Gauss-Newton steps converge quadratically: cost above
# its minimum 0.18, 2e-8, 1e-15 (median over the points), 3 steps.
MU_START = 1e-9
MU_MAX = 1e16            # times tr(V): the lane stops
# converged lanes leave the loop once they are at least this fraction of those in it and
# this many: compacting costs about 15 numpy calls, and below a few hundred lanes an
# iteration's cost is its calls', not its lanes' (at N = 100, linear: 1.03x with any number)
COMPACT, COMPACT_LANES = 0.5, 64
# the adjugate's longest column over |N|^3 below this: N has rank <= 2
RANK_TOL = 1e-13
# a segment's three back-projected planes with sigma_2 / sigma_1 below this are one plane
PLANES_TOL = 1e-10


@dataclass(frozen=True)
class PointFit:
    """Optimal triangulation of point triplets."""

    points3d: Array     # (..., N, 4), unit
    reprojected: Array  # (..., N, 3, 2), pixels
    residuals: Array    # (..., N), RMS over the three views, pixels
    converged: Array    # (..., N) bools: the point's refinement met its stopping rule


@dataclass(frozen=True)
class SegmentFit:
    """Optimal 3D lines of segment triplets."""

    lines3d: Array      # (..., M, 6), Plücker (the order of docs/conventions.md §1), unit
    image_lines: Array  # (..., M, 3, 3), the reprojected lines in pixels, unit
    residuals: Array    # (..., M), RMS of the six end-point distances, pixels
    converged: Array    # (..., M) bools: the line's refinement met its stopping rule


# --- the point terms (also the gold standard's) ----------------------------------------------


def project(P: Array, X: Array, x: Array, wv: Array) -> tuple[Array, Array, Array]:
    """Residuals in pixels of conditioned points.

    P: cameras (3, 3, 4, *lanes) (lane axes of size 1 where shared), conditioned; X (4, *lanes);
    x: conditioned observations (3, 2, *lanes); wv = 1 / s_v (3, *lanes) (broadcasting).
    Returns r (3, 2, *lanes) = (pi(P_v X) - x_v) / s_v, a = 1 / (s_v w_2) (3, *lanes) and the
    projections pi (3, 2, *lanes). A projection on the line at infinity (w_2 = 0) is given a
    tiny w_2, so the numbers stay finite; callers check it."""
    w = np.einsum("vrc...,c...->vr...", P, X)
    w2 = w[:, 2]
    w2 = np.where(np.abs(w2) > 1e-300, w2, 1e-300)
    inv = 1.0 / w2
    proj = w[:, :2] * inv[:, None]
    r = (proj - x) * wv[:, None]
    return r, wv * inv, proj


def point_terms(P: Array, X: Array, x: Array, wv: Array
                ) -> tuple[Array, Array, Array, Array]:
    """``project``'s r, a and pi, and J (3, 2, 4, *lanes) = dr/dX (module docstring), in the
    order r, J, a, pi."""
    r, a, proj = project(P, X, x, wv)
    J = (P[:, :2] - proj[:, :, None] * P[:, 2:3]) * a[:, None, None]
    return r, J, a, proj


def _sum_squares(r: Array) -> Array:
    """sum over the first two axes of r^2, (*lanes)."""
    out: Array = np.einsum("vk...,vk...->...", r, r)
    return out


# --- the line terms (also the gold standard's) ------------------------------------------------


def line_projections(P: Array) -> Array:
    """R (3 views, 3, 6, *lanes): the image ``l_v = R_v L`` of a line L (6, *lanes) in each
    camera P (3, 3, 4, *lanes) (module docstring, ``_kernels.row_minors``)."""
    return np.stack([_k.row_minors(P[v]) for v in range(3)])


def line_terms(R: Array, L: Array, e: Array, wv: Array) -> tuple[Array, Array, Array]:
    """End-point distances in pixels and their derivative with respect to the image lines.

    R: line projections (3 views, 3, 6, *lanes) (``line_projections`` of the conditioned
    cameras); L (6, *lanes); e: conditioned homogeneous end points (3, 2, 3, *lanes);
    wv = 1 / s_v (3, *lanes). Returns r (3, 2, *lanes), G = dr/dl (3, 2, 3, *lanes) and the
    image lines l (3, 3, *lanes)."""
    l = np.einsum("vnj...,j...->vn...", R, L)  # noqa: E741
    rho2 = l[:, 0] * l[:, 0] + l[:, 1] * l[:, 1]
    rho = np.sqrt(np.where(rho2 > 1e-300, rho2, 1e-300))
    inv = 1.0 / rho
    d = np.einsum("vek...,vk...->ve...", e, l) * inv[:, None]
    r = d * wv[:, None]
    foot = l[:, :2] * inv[:, None]                              # (3, 2, *lanes)
    G = np.array(np.broadcast_to(e, e.shape[:3] + d.shape[2:]))
    G[:, :, :2] -= d[:, :, None] * foot[:, None]
    G *= (inv * wv)[:, None, None]
    return r, G, l


# --- the refinement loop over lanes ----------------------------------------------------------


Terms = Callable[[tuple[Array, ...], tuple[Array, ...]], tuple[Array, Array]]


def _refine(state: tuple[Array, ...], data: tuple[Array, ...], terms: Terms,
            move: Callable[[tuple[Array, ...], Array], tuple[Array, ...]],
            null: Callable[[tuple[Array, ...]], Array | None],
            max_iterations: int) -> tuple[tuple[Array, ...], Array, Array]:
    """Levenberg-Marquardt over independent lanes (module docstring): state is a tuple of
    arrays (k_i, *lanes), data a tuple of arrays whose last axes broadcast with the lanes,
    terms(state, data) -> (r (a, b, *lanes), J (a, b, p, *lanes)), move(state, step
    (p, *lanes)) -> state, null(state) -> a direction (p, *lanes) along which J vanishes, or
    None. Returns the final state, the residuals r and the lanes that converged (*lanes).

    A lane that has converged keeps its state; once at least ``COMPACT`` of the lanes still
    in the loop have, they leave it (``_Lanes``): their answers are stored and the loop goes
    on over the others alone, so that the few slow points (outliers, points near a focal
    plane) no longer carry the whole batch through their iterations. Each lane's arithmetic
    is the same in or out of a compacted batch (to the order of einsum's sums: 1e-15)."""
    r, J = terms(state, data)
    f = _sum_squares(r)
    p = J.shape[2]
    mu: Array | None = None
    nu: Array = np.full(f.shape, 2.0)
    done = f <= ABS_TOL
    lanes = _Lanes(f.shape)
    eye = np.eye(p).reshape((p, p) + (1,) * f.ndim)
    for _ in range(max_iterations):
        if done.all():
            break
        leaving = int(np.count_nonzero(done))
        if leaving >= COMPACT_LANES and leaving >= COMPACT * done.size:
            state, data, r, J, f, nu, done = (lanes.flat(x)
                                              for x in (state, data, r, J, f, nu, done))
            mu = None if mu is None else lanes.flat(mu)
            keep = lanes.leave(done, state, r)
            state, data, r, J, f, nu, done = (_take(x, keep)
                                              for x in (state, data, r, J, f, nu, done))
            mu = None if mu is None else _take(mu, keep)
            eye = np.eye(p)[..., None]
        V = np.einsum("vkp...,vkq...->pq...", J, J)
        g = np.einsum("vkp...,vk...->p...", J, r)
        trace = np.einsum("pp...->...", V)
        if mu is None:
            mu = MU_START * trace / p
        A = V + mu * eye
        n = null(state)
        if n is not None:
            A = A + trace * (n[:, None] * n[None, :])
        step = -spd_solve(A, g)
        # the decrease of f = |r|^2 its model predicts: -2 g.d - d.V d = -g.d + mu |d|^2
        pred = np.einsum("p...,p...->...", step, mu * step - g)
        trial = move(state, step)
        rt, Jt = terms(trial, data)
        ft = _sum_squares(rt)
        better = (ft < f) & ~done
        decrease, small, ceiling = f - ft, REL_TOL * f, MU_MAX * trace
        done = done | (pred <= small) | (better & (decrease <= small)) | (ft <= ABS_TOL)
        state = tuple(np.where(better, b, a) for a, b in zip(state, trial, strict=True))
        r = np.where(better, rt, r)
        J = np.where(better, Jt, J)
        # Nielsen's rule on the gain ratio (the gold standard's, module gold)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            gain = np.where(pred > 0, decrease / pred, 0.0)
            shrink = np.maximum(1.0 / 3.0, 1.0 - (2.0 * np.minimum(gain, 1.0) - 1.0) ** 3)
        f = np.where(better, ft, f)
        mu = np.where(better, mu * shrink, np.minimum(mu * nu, ceiling))
        nu = np.where(better, 2.0, np.minimum(nu * 2.0, 1e6))
        # a lane refused again and again: steps of this damping move nothing any more
        done = done | (mu >= ceiling)
    return lanes.result(state, r, done)


def _take(x: Any, keep: Array) -> Any:
    """The lanes ``keep`` of a flat array, or of each of a tuple of them."""
    if isinstance(x, tuple):
        return tuple(_take(y, keep) for y in x)
    return x[..., keep]


class _Lanes:
    """The bookkeeping of ``_refine``'s compaction: which lanes of the batch are still in the
    loop (flat indices; None while all are, in the batch's own shape) and the answers (state,
    residuals, converged) of those that left it, flat."""

    def __init__(self, shape: tuple[int, ...]) -> None:
        self.shape, self.size = shape, math.prod(shape)
        self.index: Array | None = None
        self.state: list[Array] = []
        self.r = self.done = np.empty(0)

    def flat(self, x: Any) -> Any:
        """x (an array (core, *lanes broadcasting with the batch), or a tuple of them) with
        its lanes as one axis (as it is once they are)."""
        if isinstance(x, tuple):
            return tuple(self.flat(y) for y in x)
        if self.index is not None:
            return x
        core = x.shape[:x.ndim - len(self.shape)]
        return np.broadcast_to(x, core + self.shape).reshape(core + (self.size,))

    def leave(self, done: Array, state: tuple[Array, ...], r: Array) -> Array:
        """Store the answers of the lanes ``done`` (flat arrays), which leave the loop, and
        return the mask of those that stay."""
        if self.index is None:
            index = np.arange(self.size)
            self.state = [np.empty(x.shape[:-1] + (self.size,)) for x in state]
            self.r = np.empty(r.shape[:-1] + (self.size,))
            self.done = np.zeros(self.size, dtype=bool)
        else:
            index = self.index
        out = index[done]
        for store, x in zip(self.state, state, strict=True):
            store[..., out] = x[..., done]
        self.r[..., out] = r[..., done]
        self.done[out] = True
        keep = ~done
        self.index = index[keep]
        return keep

    def result(self, state: tuple[Array, ...], r: Array, done: Array
               ) -> tuple[tuple[Array, ...], Array, Array]:
        """The answers of every lane in the batch's shape (those still in the loop with
        theirs)."""
        if self.index is None:
            return state, r, done
        i = self.index
        for store, x in zip(self.state, state, strict=True):
            store[..., i] = x
        self.r[..., i] = r
        self.done[i] = done

        def shaped(x: Array) -> Array:
            return x.reshape(x.shape[:-1] + self.shape)

        return tuple(shaped(x) for x in self.state), shaped(self.r), shaped(self.done)


# --- conditioning and layout ------------------------------------------------------------------


def _layout(cameras: Any, obs: Any, core: tuple[int, int], name: str
            ) -> tuple[Array, Array, Array, tuple[int, ...], Array, Array]:
    """Validate and condition: the cameras' rows for the lanes (3, 3, 4, B, 1), the conditioned
    observations (3, core[1], B', K) (B' = 1 when shared), wv = 1 / s_v (3, B', 1), the batch
    shape, the pixel observations (B', K, 3, core[1]) and Hartley's similarities
    (B', 3, 3, 3)."""
    P = validate_cameras(as_array(cameras, (3, 3, 4), "cameras"), "cameras")
    m = as_array(obs, core, name)
    if m.ndim < 3:
        raise InvalidInputError(f"{name} must have shape (..., K, {core[0]}, {core[1]}); got "
                                f"{m.shape}", field=name)
    batch = np.broadcast_shapes(P.shape[:-3], m.shape[:-3])
    B = int(np.prod(batch)) if batch else 1
    P = np.broadcast_to(P, batch + (3, 3, 4)).reshape(B, 3, 3, 4)
    shared = m.ndim == 3
    mm = m[None] if shared else np.broadcast_to(m, batch + m.shape[-3:]).reshape(
        (B,) + m.shape[-3:])
    H = np.empty((mm.shape[0], 3, 3, 3))
    s = np.empty((mm.shape[0], 3))
    for b in range(mm.shape[0]):
        nz = (normalisation(points=mm[b]) if core[1] == 2 else normalisation(segments=mm[b]))
        H[b], s[b] = nz.H, nz.scale
    Pn, xn, wv = _conditioned(P, H, s, mm)
    return Pn, xn, wv, batch, mm, H


def _conditioned(P: Array, H: Array, s: Array, mm: Array) -> tuple[Array, Array, Array]:
    """Cameras P (B, 3, 3, 4) and observations mm (B', K, 3, c) in pixels conditioned by
    Hartley's similarities H (B', 3, 3, 3) of scales s (B', 3) (B' = 1 when shared): the
    cameras' rows for the lanes (3, 3, 4, B, 1), the observations (3, c, B', K) and
    wv = 1 / s_v (3, B', 1)."""
    Pn = np.einsum("bvij,bvjk->bvik", np.broadcast_to(H, P.shape[:1] + H.shape[1:]), P)
    Pn = Pn / np.sqrt(np.einsum("bvij,bvij->bv", Pn, Pn))[..., None, None]
    ends = mm.reshape(mm.shape[:-1] + (mm.shape[-1] // 2, 2))    # (B', K, 3, e, 2)
    xn = ends * s[:, None, :, None, None] + H[:, None, :, None, :2, 2]
    xn = xn.reshape(mm.shape)
    return (np.ascontiguousarray(Pn.transpose(1, 2, 3, 0)[..., None]),
            np.ascontiguousarray(np.moveaxis(xn, (0, 1), (-2, -1))), (1.0 / s).T[:, :, None])


def _sizes(P: Array, pix: Array, batch: tuple[int, ...], *cores: tuple[int, ...]
           ) -> tuple[tuple[int, int], list[Array] | None]:
    """(lanes of cameras, items) of a layout, and the empty answer's arrays when there are no
    items (of the cores, then the residuals and the converged flags)."""
    K = pix.shape[-3]
    if K:
        return (P.shape[-2], K), None
    return (P.shape[-2], 0), ([np.empty(batch + (0,) + c) for c in cores]
                              + [np.empty(batch + (0,)), np.empty(batch + (0,), dtype=bool)])


# --- points -----------------------------------------------------------------------------------


def _dlt(P: Array, x: Array) -> tuple[Array, Array]:
    """The DLT start (4, *lanes) and its rank measure (*lanes) (module docstring)."""
    rows = x[:, :, None] * P[:, 2:3] - P[:, :2]                   # (3, 2, 4, *lanes)
    N = np.einsum("vkp...,vkq...->pq...", rows, rows)
    return least_eigenvector4(N)


def dlt_lanes(P: Array, x: Array) -> Array:
    """The DLT points (4, *lanes) of conditioned cameras P (3, 3, 4, *lanes) and observations
    x (3, 2, *lanes), each with an image in every view (module docstring); raises
    DegenerateConfigurationError for a point whose rays are one line or that has no image."""
    X, rank = _dlt(P, x)
    bad = rank <= RANK_TOL
    if bad.any():
        i = tuple(int(v) for v in np.argwhere(bad)[0])
        raise DegenerateConfigurationError(
            f"point {i[-1]} cannot be triangulated: its rays in the three views are one line "
            "(collinear centres and a point on their line)", field="points", index=i)
    _imaged(P, X)
    return X


def _imaged(P: Array, X: Array, r: Array | None = None) -> None:
    """Raise for a point (4, *lanes) on a focal plane of P (or with residuals r not finite)."""
    w2 = np.einsum("vc...,c...->v...", P[:, 2], X)
    bad = (np.abs(w2) <= 1e-12).any(axis=0)
    if r is not None:
        bad = bad | ~np.isfinite(r).all(axis=(0, 1))
    if bad.any():
        i = tuple(int(v) for v in np.argwhere(bad)[0])
        raise DegenerateConfigurationError(
            f"point {i[-1]} triangulates onto a focal plane: it has no image in some view",
            field="points", index=i)


def triangulate_lanes(P: Array, x: Array, wv: Array, max_iterations: int
                 ) -> tuple[Array, Array, Array]:
    """X (4, *lanes), the residuals (3, 2, *lanes) in pixels and the converged lanes, for
    conditioned cameras P (3, 3, 4, *lanes) and observations x (3, 2, *lanes)."""
    X0 = dlt_lanes(P, x)

    def terms(st: tuple[Array, ...], data: tuple[Array, ...]) -> tuple[Array, Array]:
        r, J, _, _ = point_terms(data[0], st[0], data[1], data[2])
        return r, J

    (X,), r, done = _refine((X0,), (P, x, wv), terms, lambda st, d: (unit_lanes(st[0] + d),),
                            lambda st: st[0], max_iterations)
    _imaged(P, X, r)
    return X, r, done


def point_fit(cameras: Any, points: Any, *, max_iterations: int = MAX_ITERATIONS) -> PointFit:
    """Optimal triangulation (least reprojection error in pixels) of point triplets.

    Parameters
    ----------
    cameras : array_like, shape (..., 3, 3, 4)
        P_1, P_2, P_3 in pixels.
    points : array_like, shape (..., N, 3, 2)
        The observed points x_v (pixels) of each triplet; batch dimensions broadcast with the
        cameras' (shared points are conditioned once).
    """
    P, x, wv, batch, pix, _ = _layout(cameras, points, (3, 2), "points")
    (B, N), nothing = _sizes(P, pix, batch, (4,), (3, 2))
    if nothing is not None:
        return PointFit(*nothing)
    X, r, done = triangulate_lanes(P, x, wv, max_iterations)          # (4, B, N), (3, 2, B, N)
    X = np.broadcast_to(X, (4, B, N))
    r = np.broadcast_to(r, (3, 2, B, N))
    res = np.sqrt(_sum_squares(r) / 3.0)
    reproj = np.moveaxis(r, (0, 1), (-2, -1)) + pix             # pixels: x + r
    return PointFit(np.moveaxis(X, 0, -1).reshape(batch + (N, 4)),
                    np.broadcast_to(reproj, (B, N, 3, 2)).reshape(batch + (N, 3, 2)),
                    res.reshape(batch + (N,)),
                    np.broadcast_to(done, (B, N)).reshape(batch + (N,)))


def triangulate_points(cameras: Any, points: Any, *,
                       max_iterations: int = MAX_ITERATIONS) -> Array:
    """The optimal 3D points (..., N, 4), unit, of point triplets (``point_fit``)."""
    return point_fit(cameras, points, max_iterations=max_iterations).points3d


def point_residuals(cameras: Any, points: Any, *,
                    conditioning: Normalisation | None = None) -> Array:
    """docs/conventions.md §4's point residual (..., N): RMS over the three views of the pixel
    distance from each observed point to the reprojection of its optimal 3D point.

    ``conditioning``: Hartley's normalisation of the problem when the caller (an estimator)
    has it, for one problem, cameras (3, 3, 4) and points (N, 3, 2) it has validated: they
    are conditioned by it as ``point_fit`` conditions them (the same numbers when it is the
    points' own), without validating or normalising again and without the reprojections."""
    if conditioning is None:
        return point_fit(cameras, points).residuals
    P, x, wv = _conditioned(np.asarray(cameras)[None], conditioning.H[None],
                            conditioning.scale[None], np.asarray(points)[None])
    _, r, _ = triangulate_lanes(P, x, wv, MAX_ITERATIONS)
    out: Array = np.sqrt(_sum_squares(r) / 3.0).reshape(-1)
    return out


# --- segments ---------------------------------------------------------------------------------


def segment_points(e: Array) -> Array:
    """Homogeneous end points (3, 2, 3, *lanes) of conditioned segments (3, 4, *lanes)."""
    one = np.ones_like(e[:, 0])
    return np.stack([np.stack([e[:, 0], e[:, 1], one], axis=1),
                     np.stack([e[:, 2], e[:, 3], one], axis=1)], axis=1)


def _line_start(P: Array, e: Array) -> Array:
    """The start L (6, *lanes) of each segment triplet (module docstring)."""
    l = cross_lanes(np.moveaxis(e[:, 0], 1, 0), np.moveaxis(e[:, 1], 1, 0))  # noqa: E741  (3, 3v, ...)
    size = np.sqrt(l[0] * l[0] + l[1] * l[1])
    if (size <= 1e-12).any():
        i = tuple(int(v) for v in np.argwhere((size <= 1e-12).any(axis=0))[0])
        raise DegenerateConfigurationError(
            f"segment {i[-1]} has zero length in some view: it defines no line",
            field="segments", index=i)
    l = l / size                                                  # noqa: E741
    planes = np.einsum("vrc...,rv...->vc...", P, l)                # (3, 4, *lanes): P_v^T l_v
    planes = np.broadcast_to(planes, planes.shape[:2]
                             + np.broadcast_shapes(planes.shape[2:], e.shape[3:]))
    items = np.moveaxis(planes, (0, 1), (-2, -1))                # (*lanes, 3, 4)
    _, sv, vt = np.linalg.svd(items)
    if (sv[..., 1] <= PLANES_TOL * sv[..., 0]).any():
        i = tuple(int(v) for v in np.argwhere(sv[..., 1] <= PLANES_TOL * sv[..., 0])[0])
        raise DegenerateConfigurationError(
            f"segment {i[-1]} cannot be triangulated: its three back-projected planes are one "
            "plane", field="segments", index=i)
    A, Bv = np.moveaxis(vt[..., 2, :], -1, 0), np.moveaxis(vt[..., 3, :], -1, 0)
    L = np.stack([A[i] * Bv[j] - A[j] * Bv[i]
                  for i, j in ((0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3))])
    return unit_lanes(L)


def fit_lines_lanes(P: Array, e: Array, wv: Array, max_iterations: int,
                    start: tuple[Array, Array] | None = None
                    ) -> tuple[Array, Array, Array, Array]:
    """L (6, *lanes), residuals (3, 2, *lanes), image lines (3, 3, *lanes) and the converged
    lanes, for conditioned cameras P (3, 3, 4, *lanes) and homogeneous end points e
    (3, 2, 3, *lanes); from the orthonormal representations ``start`` if given, otherwise
    from the planes' start (module docstring)."""
    R = line_projections(P)
    U0, w0 = orthonormal(_line_start(P, e)) if start is None else start

    def terms(st: tuple[Array, ...], data: tuple[Array, ...]) -> tuple[Array, Array]:
        (U, w), (Rd, ed, wd) = st, data
        r, G, _ = line_terms(Rd, plucker(U, w), ed, wd)
        J = np.einsum("vek...,vkj...,jp...->vep...", G, Rd, plucker_tangent(U, w))
        return r, J

    (U, w), r, done = _refine((U0, w0), (R, e, wv), terms,
                              lambda st, d: rotate_line(st[0], st[1], d), lambda st: None,
                              max_iterations)
    L = plucker(U, w)
    _, _, lines = line_terms(R, L, e, wv)
    return L, r, lines, done


def segment_fit(cameras: Any, segments: Any, *,
                max_iterations: int = MAX_ITERATIONS) -> SegmentFit:
    """Optimal 3D lines of segment triplets: least sum of squared orthogonal distances (pixels)
    of the end points to the lines' images.

    Parameters
    ----------
    cameras : array_like, shape (..., 3, 3, 4)
    segments : array_like, shape (..., M, 3, 4)
        End points (x, y, x', y') in pixels of each segment in views 1, 2, 3.
    """
    P, s, wv, batch, pix, H = _layout(cameras, segments, (3, 4), "segments")
    (B, M), nothing = _sizes(P, pix, batch, (6,), (3, 3))
    if nothing is not None:
        return SegmentFit(*nothing)
    e = segment_points(s)
    L, r, lines, done = fit_lines_lanes(P, e, wv, max_iterations)
    L = np.broadcast_to(L, (6, B, M))
    r = np.broadcast_to(r, (3, 2, B, M))
    res = np.sqrt(_sum_squares(r) / 6.0)
    # image lines back in pixels: l_pix = H_v^T l_norm (incidence kept), unit
    lp = np.einsum("bvij,vibm->bmvj", np.broadcast_to(H, (B, 3, 3, 3)),
                   np.broadcast_to(lines, (3, 3, B, M)))
    lp = lp / np.sqrt(np.einsum("...j,...j->...", lp, lp))[..., None]
    return SegmentFit(np.moveaxis(L, 0, -1).reshape(batch + (M, 6)),
                      lp.reshape(batch + (M, 3, 3)), res.reshape(batch + (M,)),
                      np.broadcast_to(done, (B, M)).reshape(batch + (M,)))


def segment_residuals(cameras: Any, segments: Any) -> Array:
    """docs/conventions.md §4's segment residual (..., M): RMS of the six orthogonal distances
    (pixels) of the end points to the projections of the optimal 3D line."""
    return segment_fit(cameras, segments).residuals
