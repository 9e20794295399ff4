"""Robust estimation: MSAC over minimal samples (Torr & Zisserman 2000), vectorised in batches.

A hypothesis is the linear tensor of a minimal sample: 7 point triplets (28 equations for the
26 needed), or, with fewer than 7 points, all of them and enough line triplets to reach 26.
Hypotheses are made and scored a batch at a time, every step an array operation over the
batch (lanes), with no Python loop over hypotheses or correspondences:

1. the samples' systems A (B, K, 27), and their null vectors by one step of inverse iteration
   from a fixed vector b: ``(A^T A + D) t = b`` (one batched LAPACK solve; the shift D, the
   diagonal of A^T A times 27e-12, about 1e-12 of the trace, keeps it regular), t then lies
   within about that shift / sigma_25^2 of the null vector;
2. preemption: every hypothesis's algebraic residuals on a fixed random subset of 64
   correspondences (the largest |row . t| of each, rows of unit norm), and the FULL hypotheses
   whose residual at the first quartile is smallest go on (no cameras needed so far; the
   quartile ranks by the inliers as long as a quarter of the subset is);
3. their cameras from their tensors' epipoles (``decompose``), in the normalised frame with
   P1 = [I|0], and the score of MSAC over every correspondence, ``sum min(e^2, t^2)``, with
   e the reprojection error in pixels (RMS over the three views, docs/conventions.md §4) to first
   order: the space point is started on the ray of m_1 at the depth that best fits views 2 and 3
   (linear in the inverse depth), one Gauss-Newton step over (x, y, inverse depth) is taken,
   and the error is that of the point it reaches (an upper bound of the optimal error, equal
   to it up to terms of second order in the noise). Lines are scored by the algebraic
   transfer residual of view 1 read as a distance there (over LINE_SLACK).

A new best hypothesis is improved by LO-RANSAC's step (the linear tensors of its inliers at
4, 2 and 1 times the threshold, each kept when it scores better). Sampling stops when the
number of samples reaches the one that confidence asks for at the best inlier ratio so far,
``log(1 - confidence) / log(1 - w^m)``, or ``max_iterations``. The caller refits on the
inliers with the method asked for and reclassifies every correspondence by the reprojection
measure of its cameras.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from .._arrays import Array
from ..decompose import canonical_cameras, epipoles_from_tensor
from ..errors import DeadlineExceeded, InvalidInputError, NoConsensusError
from .linear import (
    NEEDED_EQUATIONS,
    Correspondences,
    Normalised,
    line_rows,
    line_transfer_residuals,
    point_rows,
    segment_rows,
    solve,
)
from .measures import segment_residuals

# Hypotheses per batch: the first small (easy data stop after a few samples), then larger
# (fewer numpy calls per hypothesis).
FIRST_BATCH = 64
BATCH = 256
SUBSET = 64           # points (and lines) on which every hypothesis of a batch is ranked
RANK_QUANTILE = 4     # ranked by the residual at this fraction (1/4) of the subset
FULL = 4              # hypotheses of each batch then scored on every point
LO_SCHEDULE = (4.0, 2.0, 1.0, 1.0)   # LO's thresholds, in units of the threshold
RIDGE = 1e-12         # shift of the normal matrix, relative to its trace (keeps it regular)
# A line's transfer into view 1 magnifies the noise of its images in views 2 and 3 (up to some
# tenfold in the rigs of the tests, at 0.2 px on the end points): a line triplet is scored by
# its transfer residual, read as a distance in view 1, divided by this before the threshold.
LINE_SLACK = 10.0
# Point inliers worth at least this many equations (10 points) fix cameras well enough to judge
# the segments by their reprojection residuals (see robust_inliers)
CHECK_EQUATIONS = 40
# ... and when their system's second-smallest singular value exceeds the smallest this many
# times (10-50 for points in general position at 0.3 px of noise, 1-1.5 on a plane)
DETERMINED = 3.0
# The right-hand side of the inverse iteration: fixed, and of no special direction (a null
# vector orthogonal to it is as likely as to any other fixed vector: never in practice)
_START = np.random.default_rng(27).normal(size=(27, 1))


@dataclass(frozen=True)
class RobustOptions:
    """``threshold`` (px), ``confidence`` in (0, 1), ``max_iterations`` (samples), ``seed``."""

    threshold: float = 1.0
    confidence: float = 0.999
    max_iterations: int = 10000
    seed: int = 0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.threshold) and self.threshold > 0):
            raise InvalidInputError("robust.threshold must be a positive number of pixels",
                                    field="robust")
        if not 0 < self.confidence < 1:
            raise InvalidInputError("robust.confidence must lie strictly between 0 and 1",
                                    field="robust")
        if self.max_iterations < 1:
            raise InvalidInputError("robust.max_iterations must be at least 1", field="robust")


@dataclass(frozen=True)
class RobustFound:
    point_inliers: Array     # (N,) bool
    line_inliers: Array      # (M + K,) bool: lines, then segments
    samples: int


def sample_tensors(A: Array) -> Array:
    """The tensors (B, 27) of minimal samples: unit approximate null vectors of their systems
    A (B, K, 27), K >= 26 (see the module's docstring, step 1)."""
    M = np.matmul(np.swapaxes(A, 1, 2), A)
    diagonal = M.reshape(-1, 729)[:, ::28]                    # a view of each M's diagonal
    M.reshape(-1, 729)[:, ::28] = diagonal * (1.0 + RIDGE * 27) + 1e-300
    t = np.linalg.solve(M, np.repeat(_START[None], A.shape[0], axis=0))[..., 0]
    out: Array = t / np.sqrt(np.einsum("bi,bi->b", t, t))[:, None]
    return out


def point_errors(P: Array, m: Array, scale: Array) -> Array:
    """First-order reprojection errors in px (H, S) of normalised points m (S, 3, 2) under
    normalised cameras P (H, 3, 3, 4) with P1 = [I|0]; ``scale`` (3,) px -> normalised."""
    A2, e2 = P[:, 1, :, :3], P[:, 1, :, 3]
    A3, e3 = P[:, 2, :, :3], P[:, 2, :, 3]
    x, y = m[None, :, 0, 0], m[None, :, 0, 1]
    obs = [(m[None, :, v, 0], m[None, :, v, 1]) for v in range(3)]
    cams = [(A2, e2), (A3, e3)]

    def image(A: Array, e: Array, x: Array, y: Array, rho: Array) -> list[Array]:
        return [A[:, i, 0, None] * x + A[:, i, 1, None] * y + A[:, i, 2, None]
                + e[:, i, None] * rho for i in range(3)]

    # inverse depth rho on the ray of m_1 best fitting views 2 and 3 (cross products, linear)
    num, den = np.zeros((P.shape[0], m.shape[0])), np.zeros((P.shape[0], m.shape[0]))
    zero = np.zeros((P.shape[0], m.shape[0]))
    for (A, e), (u, w) in zip(cams, obs[1:], strict=True):
        c = image(A, e, x, y, zero)
        ee = [e[:, i, None] for i in range(3)]
        for a, b in ((u * c[2] - c[0], u * ee[2] - ee[0]), (w * c[2] - c[1], w * ee[2] - ee[1])):
            num += a * b
            den += b * b
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        rho = -num / np.where(den > 0, den, 1.0)
        # one Gauss-Newton step over (x, y, rho): residuals and Jacobian rows per view
        rows: list[tuple[Array, Array, Array, Array]] = []
        s1 = scale[0]
        rows.append(((x - obs[0][0]) / s1 + zero, 1 / s1 + zero, zero, zero))
        rows.append(((y - obs[0][1]) / s1 + zero, zero, 1 / s1 + zero, zero))
        for v, ((A, e), (u, w)) in enumerate(zip(cams, obs[1:], strict=True), start=1):
            p = image(A, e, x, y, rho)
            iz = 1.0 / p[2]
            sv = scale[v]
            for i, o in ((0, u), (1, w)):
                q = p[i] * iz
                d = [(A[:, i, j, None] - q * A[:, 2, j, None]) * iz / sv for j in range(2)]
                d.append((e[:, i, None] - q * e[:, 2, None]) * iz / sv)
                rows.append(((q - o) / sv, d[0], d[1], d[2]))
        H = [[sum(r[1 + a] * r[1 + b] for r in rows) for b in range(3)] for a in range(3)]
        g = [sum(r[0] * r[1 + a] for r in rows) for a in range(3)]
        c00 = H[1][1] * H[2][2] - H[1][2] * H[2][1]
        c01 = H[1][2] * H[2][0] - H[1][0] * H[2][2]
        c02 = H[1][0] * H[2][1] - H[1][1] * H[2][0]
        c11 = H[0][0] * H[2][2] - H[0][2] * H[2][0]
        c12 = H[0][1] * H[2][0] - H[0][0] * H[2][1]
        c22 = H[0][0] * H[1][1] - H[0][1] * H[1][0]
        det = H[0][0] * c00 + H[0][1] * c01 + H[0][2] * c02
        idet = 1.0 / np.where(det != 0, det, 1.0)
        dx = -(c00 * g[0] + c01 * g[1] + c02 * g[2]) * idet
        dy = -(c01 * g[0] + c11 * g[1] + c12 * g[2]) * idet
        dr = -(c02 * g[0] + c12 * g[1] + c22 * g[2]) * idet
        x1, y1, r1 = x + dx, y + dy, rho + dr
        err2 = ((x1 - obs[0][0]) / s1) ** 2 + ((y1 - obs[0][1]) / s1) ** 2
        for v, ((A, e), (u, w)) in enumerate(zip(cams, obs[1:], strict=True), start=1):
            p = image(A, e, x1, y1, r1)
            err2 = err2 + ((p[0] / p[2] - u) / scale[v]) ** 2 + ((p[1] / p[2] - w)
                                                                 / scale[v]) ** 2
        out: Array = np.sqrt(err2 / 3.0)
    return np.where(np.isfinite(out), out, np.inf)


def line_errors(T: Array, lines: Array, scale: float) -> Array:
    """Transfer residuals (H, M) of unit normalised line triplets (M, 3, 3) under tensors T
    (H, 3, 3, 3), read as a distance in px of view 1 (a sine in normalised units over its
    scale) and divided by LINE_SLACK, so that the point threshold applies."""
    with np.errstate(invalid="ignore", over="ignore"):
        out: Array = line_transfer_residuals(T, lines) / (scale * LINE_SLACK)
    return np.where(np.isfinite(out), out, np.inf)


def _samples(rng: np.random.Generator, count: int, size: int, k: int) -> Array:
    """(count, k) indices into range(size), distinct within each row."""
    if k == 0:
        return np.empty((count, 0), dtype=np.intp)
    if k >= size:
        return np.broadcast_to(np.arange(size), (count, size))
    if size <= 4 * k:
        return np.argsort(rng.random((count, size)), axis=1)[:, :k]
    idx = rng.integers(0, size, size=(count, k))
    while True:
        s = np.sort(idx, axis=1)
        bad = np.any(s[:, 1:] == s[:, :-1], axis=1)
        if not bad.any():
            return idx
        idx[bad] = rng.integers(0, size, size=(int(bad.sum()), k))


def _local_optimisation(score: float, errors: tuple[Array, Array], Ap: Array, Al: Array,
                        pts: Array, lines: Array, scale: Array, opts: RobustOptions
                        ) -> tuple[float, tuple[Array, Array]]:
    """LO-RANSAC's step (Chum, Matas & Kittler 2003; the threshold schedule of Lebeda, Matas
    & Chum 2012): the linear tensor of the inliers of a new best hypothesis at thresholds
    going down from LO_SCHEDULE[0] times the threshold to the threshold, each kept when it
    scores better (MSAC at the threshold). A minimal sample's tensor, noisy, has few inliers
    at a threshold near the noise level; the wider first sets hold most genuine ones, whose
    fit then finds them, so the inlier ratio that the stopping rule uses is the real one."""
    t = opts.threshold
    current = errors
    fitted: tuple[Array, Array] | None = None
    for factor in LO_SCHEDULE:
        p_in, l_in = current[0] <= factor * t, current[1] <= factor * t
        if 4 * int(p_in.sum()) + 2 * int(l_in.sum()) < NEEDED_EQUATIONS:
            continue
        if fitted is not None and np.array_equal(p_in, fitted[0]) and np.array_equal(
                l_in, fitted[1]):
            continue            # the set just fitted: the same tensor again
        fitted = (p_in, l_in)
        A = np.concatenate([Ap[p_in].reshape(-1, 27), Al[l_in].reshape(-1, 27)])
        T = solve(A).tensor[None]
        e21, e31 = epipoles_from_tensor(T)
        P = canonical_cameras(T, e21, e31)
        ep = point_errors(P, pts, scale)[0] if len(pts) else np.zeros(0)
        el = line_errors(T, lines, scale[0])[0] if len(lines) else np.zeros(0)
        new = float(np.minimum(ep ** 2, t * t).sum() + np.minimum(el ** 2, t * t).sum())
        current = (ep, el)
        if new < score:
            score, errors = new, current
    return score, errors


def _judge_segments(c: Correspondences, n: Normalised, Ap: Array, inliers: Array,
                    threshold: float) -> None:
    """Segments' inliership (in place, ``inliers`` (K,)) by their reprojection residuals under
    the cameras of the linear tensor of the point inliers' rows Ap, when those determine it.

    A segment's transfer residual is a loose test: a segment moved 30 px nearly along the
    epipolar lines passes it, and a fit that takes it in bends to it. Cameras that it did not
    pull judge it instead, when the points fix them: not when they are (nearly) on a plane, the
    second-smallest singular value of their system then close to the smallest."""
    sol = solve(Ap.reshape(-1, 27))
    s = sol.singular_values
    if not s[-2] > DETERMINED * s[-1]:
        return
    T = sol.tensor[None]
    e21, e31 = epipoles_from_tensor(T)
    P = n.nm.cameras_to_pixels(canonical_cameras(T, e21, e31))[0]
    with np.errstate(all="ignore"):
        sr = np.asarray(segment_residuals(P, c.segments), dtype=np.float64)
    inliers[:] = sr <= threshold


def robust_inliers(c: Correspondences, n: Normalised, opts: RobustOptions, *,
                   deadline: float | None = None) -> RobustFound:
    """The inliers of the best MSAC hypothesis (see the module's docstring)."""
    rng = np.random.default_rng(opts.seed)
    N = len(c.points)
    lines_all = np.concatenate([n.lines, n.segment_lines])  # segments scored as their lines
    Lc = len(lines_all)
    kp = min(N, 7)
    kl = max(0, -(-(NEEDED_EQUATIONS - 4 * kp) // 2))
    Ap = point_rows(n.points)                             # (N, 4, 27)
    Al = np.concatenate([line_rows(n.lines), segment_rows(n.ends, n.segment_lines)])
    pts = n.points[..., :2]
    scale = n.nm.scale
    t2 = opts.threshold ** 2
    # the rows of a fixed random subset of the correspondences, on which every hypothesis is
    # ranked by its algebraic residuals (no cameras needed)
    ps = (np.sort(rng.choice(N, size=SUBSET, replace=False)) if N > SUBSET else np.arange(N))
    ls = (np.sort(rng.choice(Lc, size=SUBSET, replace=False)) if Lc > SUBSET
          else np.arange(Lc))
    ranked = [(r / np.maximum(np.sqrt(np.einsum("sqk,sqk->sq", r, r)), 1e-300)[..., None]
               ).reshape(-1, 27) for r in (Ap[ps], Al[ls]) if len(r)]
    per_item = [4] * (len(ps) > 0) + [2] * (len(ls) > 0)
    rank_k = max(1, (len(ps) + len(ls)) // RANK_QUANTILE)
    best_score, best_e = math.inf, None
    samples = 0
    needed = opts.max_iterations
    while samples < min(needed, opts.max_iterations):
        if deadline is not None and time.monotonic() > deadline:
            raise DeadlineExceeded("robust estimation")
        # no more than the stopping rule still asks for (at 70% inliers 81 samples: the
        # first batch and 17 more, not a full batch)
        b = min(FIRST_BATCH if samples == 0 else BATCH, min(needed, opts.max_iterations)
                - samples)
        ip = _samples(rng, b, N, kp)
        il = _samples(rng, b, Lc, kl)
        A = np.concatenate([Ap[ip].reshape(b, -1, 27), Al[il].reshape(b, -1, 27)], axis=1)
        t = sample_tensors(A)
        samples += b
        # preemption: the hypotheses whose algebraic residuals on the subset are smallest at
        # the RANK_QUANTILE-th quantile go on to be scored by the reprojection error
        res = np.concatenate([np.abs(t @ r.T).reshape(b, -1, q).max(axis=2)
                              for r, q in zip(ranked, per_item, strict=True)], axis=1)
        if b > FULL:
            top = np.argsort(np.partition(res, rank_k - 1, axis=1)[:, rank_k - 1])[:FULL]
        else:
            top = np.arange(b)
        T = t[top].reshape(-1, 3, 3, 3)
        e21, e31 = epipoles_from_tensor(T)
        P = canonical_cameras(T, e21, e31)
        ep = point_errors(P, pts, scale) if N else np.zeros((len(top), 0))
        el = (line_errors(T, lines_all, scale[0]) if Lc else np.zeros((len(top), 0)))
        score = np.minimum(ep ** 2, t2).sum(axis=1) + np.minimum(el ** 2, t2).sum(axis=1)
        j = int(np.argmin(score))
        if score[j] < best_score:
            best_score, best_e = _local_optimisation(
                float(score[j]), (ep[j], el[j]), Ap, Al, pts, lines_all, scale, opts)
            best_count = int((best_e[0] <= opts.threshold).sum()
                             + (best_e[1] <= opts.threshold).sum())
            w = best_count / max(N + Lc, 1)
            p_good = w ** (kp + kl)
            if p_good >= 1.0:
                needed = samples
            elif p_good > 0:
                needed = math.ceil(math.log(1 - opts.confidence) / math.log1p(-p_good))
    assert best_e is not None
    p_in = best_e[0] <= opts.threshold
    l_in = best_e[1] <= opts.threshold
    if len(c.segments) and 4 * int(p_in.sum()) >= CHECK_EQUATIONS:
        _judge_segments(c, n, Ap[p_in], l_in[len(n.lines):], opts.threshold)
    if 4 * int(p_in.sum()) + 2 * int(l_in.sum()) < NEEDED_EQUATIONS:
        raise NoConsensusError(
            f"no consensus: the best of {samples} samples has {int(p_in.sum())} point and "
            f"{int(l_in.sum())} line inliers at {opts.threshold:g} px, fewer than a minimal "
            "set (7 points, 13 lines, or a mix worth 26 equations)")
    return RobustFound(point_inliers=p_in, line_inliers=l_in, samples=samples)
