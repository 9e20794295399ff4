"""Estimation of the trifocal tensor from point, line and segment correspondences
(docs/conventions.md §4).

The measurements are pixels of views 1, 2, 3; every estimator works in Hartley's normalised
coordinates (``_normalise``) and reports back in pixels. The steps, each of its module:

- ``linear``: the normalised linear solution (Hartley & Zisserman alg. 16.1), the counting
  rule and the degeneracy test;
- ``algebraic``: the algebraic error minimised over tensors of Hartley's form (alg. 16.2), so on
  the manifold;
- ``gold``: the maximum-likelihood fit (alg. 16.3), with ``measures`` for the optimal
  triangulation and the residuals of docs/conventions.md §4;
- ``robust``: MSAC over minimal samples of 7 points, then the chosen method on the inliers.

``estimate_trifocal`` chains them; ``fundamental_compatible`` tests three F's against eq. 17.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._arrays import Array, as_array, condition, cross, skew, unit
from ..decompose import epipoles_from_tensor
from ..errors import (
    DegenerateConfigurationError,
    GeometryError,
    InvalidInputError,
    NoConsensusError,
)
from ..manifold import nearest_trifocal, residual
from ..operations import Diagnostics
from ..trifocal import ThreeViews, tensor_from_cameras, trifocal_from_cameras
from ..two_view import compatibility_residuals, null_vectors
from .algebraic import TOLERANCE as ALGEBRAIC_TOLERANCE
from .algebraic import algebraic_solution, with_epipoles
from .gold import gold_standard
from .linear import (
    NEEDED_EQUATIONS,
    Correspondences,
    Normalised,
    check_count,
    correspondences,
    line_transfer_residuals,
    linear_solution,
    normalise,
)
from .measures import point_residuals, segment_residuals
from .robust import LINE_SLACK, RobustOptions, robust_inliers

METHODS = ("linear", "algebraic", "gold_standard")
# Fewer equations than this many times the 26 needed: say the estimate is barely constrained.
BARELY = 1.5
# A normalised system whose condition number exceeds this is close to degenerate.
ILL_CONDITIONED = 1e8
COMPATIBLE_TOLERANCE = 1e-8
# The algebraic fit that starts the gold standard stops once its model promises less than
# START_TOLERANCE^2 (1%) of the algebraic error: the gold standard only needs its basin.
# From the linear tensor's epipoles that is usually at once (their best tensor, alg. 16.2's
# first iterate), and the gold standard then takes the same steps as from the algebraic
# minimum: Julia's scene, 40 trials per N = 7-100 and 5 at 2,000, RMS within 5e-11
# (relative) of the fit started at 1e-4, 2.0 instead of 3.0 iterations in all at N = 100.
START_TOLERANCE = 0.1
# A robust fit refits on the inliers of its own cameras at most this many times after the
# first, until its inlier set changes by at most SETTLED of its size (a few correspondences at
# the threshold move the estimate by a small fraction of its own uncertainty).
REFITS = 3
SETTLED = 0.01
# Epipoles e31, e32 (unit) closer than this (|e31 x e32|): the centres are collinear.
COLLINEAR_EPIPOLES = 1e-8


@dataclass(frozen=True)
class EstimateResult:
    """An estimated tensor with its cameras and measures, in the input's pixel coordinates.

    ``tensor`` (3, 3, 3) unit, of view 1 with (2, 3) (docs/conventions.md §1); ``cameras`` (3, 3,
    4) with P1 = [I|0]; ``epipoles`` and ``fundamentals`` as from-cameras gives them; ``distance``
    of the tensor to the manifold; ``rms`` (px) over the inliers' image points and segment end
    points (None when only homogeneous lines were given); ``point_residuals`` (N,) px;
    ``line_residuals`` (M,): the lines' algebraic residuals, then the segments' in px;
    ``point_inliers`` (N,), ``line_inliers`` (M,) booleans, in the same order.
    """

    tensor: Array
    cameras: Array
    epipoles: dict[str, Array]
    fundamentals: dict[str, Array]
    distance: float
    rms: float | None
    point_residuals: Array
    line_residuals: Array
    point_inliers: Array
    line_inliers: Array
    iterations: int
    converged: bool
    method: str
    diagnostics: Diagnostics = field(default_factory=Diagnostics)


@dataclass(frozen=True)
class _Fit:
    cameras: Array           # pixels, P1 = [I|0]
    tensor: Array            # pixels, unit
    iterations: int
    converged: bool
    # the gold standard's own residuals of the points and segments it was fitted to (px):
    # optimal for its cameras at convergence, so the measures need not triangulate again
    fitted: tuple[Array, Array] | None = None
    # the epipolar geometry of the cameras, when the tensor is theirs (it is computed with it)
    views: ThreeViews | None = None


def _subset(c: Correspondences, p: Array, l: Array) -> Correspondences:  # noqa: E741
    nl = len(c.lines)
    return Correspondences(points=c.points[p], lines=c.lines[l[:nl]],
                           segments=c.segments[l[nl:]])


def _fit(c: Correspondences, n: Normalised, method: str, d: Diagnostics,
         deadline: float | None) -> _Fit:
    lin = linear_solution(c, n)
    d.condition["normalised_system"] = lin.condition
    if lin.condition > ILL_CONDITIONED:
        d.warnings.append(f"the normalised linear system is ill-conditioned (condition number "
                          f"{lin.condition:.3g}): the configuration is close to degenerate")
    nm = n.nm
    if method == "linear":
        # the tensor as it is; the cameras of the tensor with its epipoles that best
        # satisfies the equations (``algebraic.with_epipoles``)
        e21, e31 = epipoles_from_tensor(lin.tensor)
        cams = nm.cameras_to_pixels(with_epipoles(lin.system, e21, e31)[1])
        return _Fit(cams, unit(nm.tensor_to_pixels(lin.tensor), 3), 0, True)
    # as the gold standard's start the algebraic fit need only be in its basin: it stops at
    # a looser relative decrease there (START_TOLERANCE; the gold standard then polishes the
    # same cameras)
    alg = algebraic_solution(lin.system, lin.tensor, deadline=deadline,
                             tolerance=(START_TOLERANCE if method == "gold_standard"
                                        else ALGEBRAIC_TOLERANCE))
    cams = nm.cameras_to_pixels(alg.cameras)
    alg_iterations, alg_converged = int(alg.iterations), bool(alg.converged)
    if method == "algebraic":
        return _of_cameras(cams, alg_iterations, alg_converged)
    geometric = 4 * len(c.points) + 2 * len(c.segments)
    if geometric < NEEDED_EQUATIONS:
        d.warnings.append(
            "lines without end points have no reprojection error: the gold-standard fit needs "
            f"point and segment triplets worth {NEEDED_EQUATIONS} equations and has "
            f"{geometric}, so the algebraic estimate is returned")
        return _of_cameras(cams, alg_iterations, alg_converged)
    if len(c.lines):
        d.warnings.append("the gold-standard fit uses the points and segments; lines without "
                          "end points only enter the linear and algebraic steps that start it")
    # the normalisation of the points and segments is the gold standard's: with lines it was
    # computed from those only when there are neither points nor segments
    gs = gold_standard(cams, c.points, c.segments, deadline=deadline, conditioning=nm,
                       checked=True)
    return _of_cameras(gs.cameras, alg_iterations + gs.iterations, gs.converged,
                       (gs.point_residuals, gs.segment_residuals))


def _consensus(p_in: Array, l_in: Array, robust: RobustOptions) -> None:
    if 4 * int(p_in.sum()) + 2 * int(l_in.sum()) < NEEDED_EQUATIONS:
        raise NoConsensusError(
            f"no consensus: the refitted estimate has {int(p_in.sum())} point and "
            f"{int(l_in.sum())} line inliers at {robust.threshold:g} px, fewer than a "
            "minimal set (7 points, 13 lines, or a mix worth 26 equations)")


def _checked(fit: _Fit) -> _Fit:
    if not (np.isfinite(fit.cameras).all() and np.isfinite(fit.tensor).all()):
        raise GeometryError(
            "the estimate in the input's pixel coordinates is out of floating-point range "
            "(coordinates too near the ends of the exponent range)", code="non_finite_result")
    return fit


def _of_cameras(cams: Array, iterations: int, converged: bool,
                fitted: tuple[Array, Array] | None = None) -> _Fit:
    """The fit of cameras (P1 = [I|0]) with their tensor and epipolar geometry (one
    ``trifocal_from_cameras``, which the answer needs anyway), checked finite first."""
    _checked(_Fit(cams, np.zeros(0), iterations, converged))
    views = trifocal_from_cameras(cams)
    return _Fit(cams, views.tensor, iterations, converged, fitted, views)


def _tensor_of(P: Array) -> Array:
    return unit(tensor_from_cameras(P[0], P[1], P[2]), 3)


def _residuals(c: Correspondences, n: Normalised, fit: _Fit, all_fitted: bool = False
               ) -> tuple[Array, Array, Array]:
    """Point residuals (N,), segment residuals (K,) px and line residuals (M,) of every
    correspondence of c; the fit's own when it was fitted to all of them."""
    if fit.fitted is not None and fit.converged and all_fitted:
        pr, sr = fit.fitted
    else:
        pr = (point_residuals(fit.cameras, c.points, conditioning=n.nm) if len(c.points)
              else np.empty(0))
        sr = (segment_residuals(fit.cameras, c.segments) if len(c.segments) else np.empty(0))
    lr = (line_transfer_residuals(n.nm.tensor_to_normalised(fit.tensor), n.lines)
          if len(c.lines) else np.empty(0))
    return np.asarray(pr, dtype=np.float64), np.asarray(sr, dtype=np.float64), lr


def _distance(fit: _Fit, method: str, deadline: float | None) -> float:
    """The distance of the fit's tensor to the manifold (the check's ``distance``).

    Every method but ``linear`` builds its tensor from cameras with P1 = [I|0]: it is of
    Hartley's form for the epipoles e21, e31 = the last columns of P2, P3, so the minimum over
    (e21, e31) of the projection residual ``|Q_a T[n] Q_b|`` (``manifold``) is reached there
    (0 in exact arithmetic), and that residual, evaluated at these epipoles, is the distance:
    the rounding of the construction, no search (from the tensor's own decomposition the
    search took 69-100 steps on the ill-scaled pixel tensor to reach 2e-14 at N = 100). The
    linear tensor is projected by ``nearest_trifocal``."""
    if method == "linear":
        proj = nearest_trifocal(fit.tensor, deadline=deadline, witnesses=False)
        return float(proj.distance)
    e21, e31 = unit(fit.cameras[1, :, 3], 1), unit(fit.cameras[2, :, 3], 1)
    R = residual(fit.tensor, e21, e31)
    return min(float(np.sqrt(np.sum(R * R))), 1.0)


def _rms(pr: Array, sr: Array, p_in: Array, s_in: Array) -> float | None:
    count = 3 * int(p_in.sum()) + 6 * int(s_in.sum())
    if count == 0:
        return None
    total = 3 * float(np.sum(pr[p_in] ** 2)) + 6 * float(np.sum(sr[s_in] ** 2))
    return math.sqrt(total / count)


def estimate_trifocal(points: Any = None, lines: Any = None, segments: Any = None, *,
                      method: str = "gold_standard", robust: RobustOptions | None = None,
                      deadline: float | None = None) -> EstimateResult:
    """The trifocal tensor of view 1 with (2, 3) estimated from correspondences
    (docs/conventions.md §4).

    Parameters
    ----------
    points : array_like, shape (N, 3, 2), optional
        Point triplets: (x, y) in pixels of views 1, 2, 3.
    lines : array_like, shape (M, 3, 3), optional
        Line triplets, homogeneous (pixel coordinates).
    segments : array_like, shape (K, 3, 4), optional
        Segment triplets, end points (x, y, x', y') in pixels; the end points need not
        correspond between views.
    method : {"linear", "algebraic", "gold_standard"}
    robust : RobustOptions, optional
        MSAC from minimal samples, then ``method`` on the inliers.
    deadline : float, optional
        A ``time.monotonic()`` value; DeadlineExceeded is raised past it.

    Raises TooFewCorrespondencesError, DegenerateCorrespondencesError, NoConsensusError,
    InvalidInputError.
    """
    try:
        return _estimate(points, lines, segments, method, robust, deadline)
    except np.linalg.LinAlgError as exc:
        # LAPACK refusing a matrix (an SVD that does not converge on a configuration at the
        # edge of degeneracy) is a property of the input, not a failure of the service
        raise DegenerateConfigurationError(
            f"degenerate configuration: the linear algebra of the estimation failed ({exc}); "
            "the correspondences are numerically degenerate") from exc


def _estimate(points: Any, lines: Any, segments: Any, method: str,
              robust: RobustOptions | None, deadline: float | None) -> EstimateResult:
    if method not in METHODS:
        raise InvalidInputError(f"method must be one of {', '.join(METHODS)}; got {method!r}",
                                field="method")
    c = correspondences(points, lines, segments)
    check_count(c)
    n = normalise(c)
    d = Diagnostics()
    p_in = np.ones(len(c.points), dtype=bool)
    l_in = np.ones(len(c.lines) + len(c.segments), dtype=bool)
    if robust is None:
        fit = _checked(_fit(c, n, method, d, deadline))
        pr, sr, lr = _residuals(c, n, fit, all_fitted=True)
    else:
        found = robust_inliers(c, n, robust, deadline=deadline)
        p_in, l_in = found.point_inliers, found.line_inliers
        # refit on the inliers and reclassify, until the set stays the same or has settled
        # (then one more fit, on the set reported): the answer is always the fit of the
        # inliers it names (a set reclassified after its last fit gave 0.426 px on Herz-Jesu
        # (4, 6, 7) where the fit of that same set gave 0.377)
        last = False
        for refit in range(REFITS + 1):
            _consensus(p_in, l_in, robust)
            sub = _subset(c, p_in, l_in)
            fit_d = Diagnostics()
            fit = _checked(_fit(sub, normalise(sub), method, fit_d, deadline))
            pr, sr, lr = _residuals(c, n, fit)
            if last or refit == REFITS:
                break
            # the inliers of the refitted cameras, by the reprojection error (lines without
            # end points: their transfer residual read as a distance in view 1, as sampled)
            new_p = pr <= robust.threshold
            new_l = np.concatenate([lr <= robust.threshold * n.nm.scale[0] * LINE_SLACK,
                                    sr <= robust.threshold])
            changed = int((new_p != p_in).sum() + (new_l != l_in).sum())
            if changed == 0:
                break
            last = changed <= SETTLED * max(int(new_p.sum() + new_l.sum()), 1)
            p_in, l_in = new_p, new_l
        d.condition.update(fit_d.condition)
        d.degeneracies += fit_d.degeneracies
        d.warnings += fit_d.warnings
        d.warnings.append(
            f"robust fit: {int(p_in.sum())} of {len(p_in)} point and "
            f"{int(l_in.sum())} of {len(l_in)} line triplets are inliers at "
            f"{robust.threshold:g} px after {found.samples} samples")
    nl = len(c.lines)
    rms = _rms(pr, sr, p_in, l_in[nl:])
    eq = 4 * int(p_in.sum()) + 2 * int(l_in.sum())
    if eq < BARELY * NEEDED_EQUATIONS:
        d.warnings.append(
            f"only {int(p_in.sum())} points and {int(l_in.sum())} lines ({eq} equations for "
            f"the {NEEDED_EQUATIONS} needed): the estimate is barely constrained")
    distance = _distance(fit, method, deadline)
    views = fit.views if fit.views is not None else trifocal_from_cameras(fit.cameras)
    if bool(views.collinear):
        d.degenerate("collinear_centres", "the three estimated optical centres are collinear")
    if not fit.converged:
        d.warnings.append(f"the {method} optimiser did not converge within its iteration limit")
    return EstimateResult(
        tensor=fit.tensor, cameras=fit.cameras, epipoles=views.epipoles,
        fundamentals=views.fundamentals, distance=distance, rms=rms,
        point_residuals=pr, line_residuals=np.concatenate([lr, sr]),
        point_inliers=p_in, line_inliers=l_in, iterations=fit.iterations,
        converged=fit.converged, method=method, diagnostics=d)


@dataclass(frozen=True)
class CompatibleResult:
    """Eq. 17 for three F's: ``residuals`` (3,), ``compatible``, and when they are, the
    ``tensor`` (3, 3, 3) of view 1 with (2, 3) and ``cameras`` (3, 3, 4), P1 = [I|0]."""

    residuals: Array
    compatible: bool
    tensor: Array | None
    cameras: Array | None
    diagnostics: Diagnostics


# Space points at which the epipolar constraint of views 2 and 3 fixes the third camera: any
# points in general position do (the constraint is linear in P3); fixed, so the answer is too.
_PROBES = np.random.default_rng(17).normal(size=(12, 4))


def _cameras_from_fundamentals(F12: Array, F13: Array, F23: Array) -> Array:
    """Cameras P1 = [I|0], P2 = [[e21]x F12 | e21], P3 = [[e31]x F13 + e31 v^T | s e31]
    (Hartley & Zisserman 9.14, for F12 and F13 of the pairs with view 1) with (v, s) fixed by
    F23: ``(P3 X)^T F23 (P2 X) = 0`` for every space point X, linear in (v, s). The F's fix
    the cameras only when the centres are not collinear (Hartley & Zisserman, section 15.4):
    the caller checks that first."""
    _, e21 = null_vectors(F12)                   # F12^T e21 = 0: e21 in view 2
    _, e31 = null_vectors(F13)
    P2 = np.column_stack([skew(e21) @ F12, e21])
    A3 = skew(e31) @ F13
    w = (F23 @ P2 @ _PROBES.T).T                 # epipolar lines in view 3 of the probes
    we = w @ e31
    M = we[:, None] * _PROBES                    # coefficients of (v, s)
    rhs = -np.einsum("ka,ab,kb->k", w, A3, _PROBES[:, :3])
    coef, *_ = np.linalg.lstsq(M, rhs, rcond=None)
    P3 = np.column_stack([A3 + np.outer(e31, coef[:3]), coef[3] * e31])
    return np.stack([np.eye(3, 4), P2, P3])


def fundamental_compatible(F12: Any, F23: Any, F31: Any, *,
                           tolerance: float = COMPATIBLE_TOLERANCE) -> CompatibleResult:
    """Whether three fundamental matrices come from three cameras (eq. 17), and if so the
    tensor and cameras they determine (P1 = [I|0]).

    F_ab maps a point of view a to its epipolar line in view b (docs/conventions.md §1): m_b^T F_ab
    m_a = 0. Each must have rank 2 (second singular value above ``tolerance`` times the first, third
    at most that) and the three residuals of eq. 17 must be at most ``tolerance``. The F's do
    not fix the tensor when the three centres are collinear (the epipoles then coincide in
    pairs): compatible, but no tensor.
    """
    Fs = [as_array(F, (3, 3), name) for F, name in ((F12, "F12"), (F23, "F23"), (F31, "F31"))]
    for F, name in zip(Fs, ("F12", "F23", "F31"), strict=True):
        if F.ndim != 2:
            raise InvalidInputError(f"{name} must have shape (3, 3); got {F.shape}", field=name)
    Fs = [unit(condition(F, 2, name), 2) for F, name in zip(Fs, ("F12", "F23", "F31"),
                                                           strict=True)]
    d = Diagnostics()
    s = np.stack([np.linalg.svd(F, compute_uv=False) for F in Fs])
    d.condition.update({f"F{k}_rank": float(s[i, 2] / s[i, 0])
                        for i, k in enumerate(("12", "23", "31"))})
    res = compatibility_residuals(Fs[0], Fs[1], Fs[2])
    rank_two = bool(np.all(s[:, 2] <= tolerance * s[:, 0])
                    and np.all(s[:, 1] > tolerance * s[:, 0]))
    if not rank_two:
        d.warnings.append("a fundamental matrix does not have rank 2 (sigma_3 / sigma_1 above "
                          "the tolerance, or sigma_2 / sigma_1 below it)")
    ok = rank_two and bool(np.all(res <= tolerance))
    tensor = cameras = None
    if ok:
        e31, _ = null_vectors(Fs[2])             # F31 e31 = 0: e31 in view 3
        _, e32 = null_vectors(Fs[1])             # F23^T e32 = 0: e32 in view 3
        if float(np.linalg.norm(cross(e31, e32))) <= COLLINEAR_EPIPOLES:
            d.degenerate("collinear_centres", "the epipoles of the three pairs are those of "
                         "collinear centres: the F's do not determine the tensor")
        else:
            cameras = _cameras_from_fundamentals(Fs[0], Fs[2].T, Fs[1])
            tensor = _tensor_of(cameras)
    return CompatibleResult(residuals=res, compatible=ok, tensor=tensor, cameras=cameras,
                            diagnostics=d)


__all__ = ["METHODS", "CompatibleResult", "EstimateResult", "RobustOptions",
           "estimate_trifocal", "fundamental_compatible"]
