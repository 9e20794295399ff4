"""The normalised linear estimate of the trifocal tensor (Hartley & Zisserman, alg. 16.1).

Every correspondence gives equations linear in the 27 entries of T, all of one form. A point x
of view 1, a line a of view 2 and a line b of view 3 that are images of one point and two
lines through it satisfy the point-line-line incidence (docs/conventions.md §1, line transfer and
trilinearities)

    sum_{n,u,v} x[n] a[u] b[v] T[n][u][v] = 0,

so each equation is the row ``x ⊗ a ⊗ b`` of a matrix A with ``A t = 0``:

- a point triplet (m1, m2, m3): x = m1, a one of two lines through m2, b one of two through m3
  (the rows x = const and y = const of [m2]x and [m3]x): 4 independent equations;
- a line triplet (l1, l2, l3): x one of two points of l1, a = l2, b = l3: 2 equations (the two
  points span l1's points, since l1 = (l2^T T[n] l3)_n must vanish on them);
- a segment triplet: the same with x its two end points in view 1 and a, b the lines through
  its end points in views 2 and 3.

Points are taken in Hartley's normalised coordinates (``_normalise``), so that A's entries are
of order one; t is the right singular vector of A of the smallest singular value. The system
fixes T when its null space has dimension one: 26 independent equations are needed (7 points,
13 lines or segments, or a mix) and the next singular value must stay away from zero; the
ratio of the largest singular value to it is the system's condition number.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .._arrays import Array, as_array, condition, cross
from ..errors import (
    DegenerateConfigurationError,
    DegenerateCorrespondencesError,
    InvalidInputError,
    TooFewCorrespondencesError,
)
from ._normalise import Normalisation, normalisation

NEEDED_EQUATIONS, EQUATIONS_PER_POINT, EQUATIONS_PER_LINE = 26, 4, 2
# The tolerances, in normalised coordinates (the measurements' spread is about 1.4):
# - NULL_TOL: sigma_25 / sigma_0 at or below it, the null space has dimension above one (exact
#   data of a degenerate configuration leaves it at 1e-16..1e-14, of a general one at 1e-3 and
#   more);
# - SHORT_SEGMENT: a segment shorter than it gives no line;
# - REPEAT_TOL: two point triplets closer than it (in each view) are the same point;
# - FLAT_TOL: points whose relative spread about their best line or plane is below it lie on it.
NULL_TOL, SHORT_SEGMENT, REPEAT_TOL, FLAT_TOL = 1e-10, 1e-12, 1e-9, 1e-9


@dataclass(frozen=True)
class Correspondences:
    """Validated measurements of one problem, in pixels: ``points`` (N, 3, 2), ``lines``
    (M, 3, 3) homogeneous, ``segments`` (K, 3, 4) end points; empty arrays when absent."""

    points: Array
    lines: Array
    segments: Array

    @property
    def counts(self) -> dict[str, int]:
        return {"points": len(self.points), "lines": len(self.lines),
                "segments": len(self.segments)}

    @property
    def equations(self) -> int:
        return (EQUATIONS_PER_POINT * len(self.points)
                + EQUATIONS_PER_LINE * (len(self.lines) + len(self.segments)))


@dataclass(frozen=True)
class Normalised:
    """The same measurements in normalised coordinates, as the equations use them: points
    homogeneous (N, 3, 3); lines (M, 3, 3) of unit norm; segments' end points homogeneous
    (K, 3, 2, 3) and their lines (K, 3, 3) of unit norm."""

    nm: Normalisation
    points: Array
    lines: Array
    ends: Array
    segment_lines: Array


def normalise(c: Correspondences) -> Normalised:
    nm = normalisation(points=c.points, lines=c.lines, segments=c.segments)
    pts = nm.points_h(c.points) if len(c.points) else np.empty((0, 3, 3))
    lines = nm.lines(c.lines) if len(c.lines) else np.empty((0, 3, 3))
    if len(c.segments):
        s = nm.segments(c.segments)
        one = np.ones(s.shape[:-1] + (1,))
        ends = np.stack([np.concatenate([s[..., :2], one], -1),
                         np.concatenate([s[..., 2:], one], -1)], axis=-2)
        seg_lines = cross(ends[..., 0, :], ends[..., 1, :])
        length = np.sqrt(np.einsum("...a,...a->...", seg_lines, seg_lines))
        # end points distinct in pixels but not after the normalisation's rounding (a segment
        # some 1e-16 of the image's extent): no line at this precision
        short = ~(length > SHORT_SEGMENT)
        if short.any():
            i, v = (int(k) for k in np.argwhere(short)[0])
            raise DegenerateConfigurationError(
                f"segments[{i}][{v}] is too short, against the spread of the measurements, to "
                "give a line", field="segments", index=(i, v), code="coincident_points")
        seg_lines /= length[..., None]
    else:
        ends, seg_lines = np.empty((0, 3, 2, 3)), np.empty((0, 3, 3))
    return Normalised(nm=nm, points=pts, lines=lines, ends=ends, segment_lines=seg_lines)


def correspondences(points: object = None, lines: object = None,
                    segments: object = None) -> Correspondences:
    """Validate the measurements of one problem (shapes, finite numbers, non-zero lines,
    segments of non-zero length in every view) and return them as float64 arrays."""
    def take(x: object, core: tuple[int, ...], name: str) -> Array:
        if x is None or (isinstance(x, list | tuple) and len(x) == 0):
            return np.empty((0,) + core)          # none given, or an empty list of them
        a = as_array(x, core, name)
        if a.ndim != len(core) + 1:
            raise InvalidInputError(
                f"{name} must have shape (N, {', '.join(map(str, core))}); got {a.shape}",
                field=name)
        return a

    pts = take(points, (3, 2), "points")
    lns = take(lines, (3, 3), "lines")
    seg = take(segments, (3, 4), "segments")
    if len(lns):
        lns = condition(lns, 1, "lines")     # each line by a power of two; a zero one raises
        at_infinity = (lns[..., 0] == 0) & (lns[..., 1] == 0)
        if at_infinity.any():
            i, v = (int(k) for k in np.argwhere(at_infinity)[0])
            raise DegenerateConfigurationError(
                f"lines[{i}][{v}] is the line at infinity, which no image shows",
                field="lines", index=(i, v))
    if len(seg):
        d = seg[..., 2:] - seg[..., :2]
        zero = (d[..., 0] == 0) & (d[..., 1] == 0)
        if zero.any():
            i, v = (int(k) for k in np.argwhere(zero)[0])
            raise DegenerateConfigurationError(
                f"segments[{i}][{v}] has zero length: its end points coincide, so it gives "
                "no line", field="segments", index=(i, v), code="coincident_points")
    return Correspondences(points=pts, lines=lns, segments=seg)


def _outer(x: Array, a: Array, b: Array) -> Array:
    """Rows x ⊗ a ⊗ b of shape (..., 27) from (..., 3) factors."""
    prod = x[..., :, None, None] * a[..., None, :, None] * b[..., None, None, :]
    out: Array = prod.reshape(prod.shape[:-3] + (27,))
    return out


def _lines_through(m: Array) -> Array:
    """The two lines x = m_x and y = m_y through finite points m (3, *lanes) with m_z = 1:
    rows 1 and 0 of [m]x, up to sign, shape (2, 3, *lanes)."""
    out = np.zeros((2, 3) + m.shape[1:])
    out[0, 0] = out[1, 1] = 1.0
    out[0, 2], out[1, 2] = -m[0], -m[1]
    return out


def complement_basis(v: Array) -> Array:
    """Two orthonormal vectors (..., 2, 3) orthogonal to each unit vector v (..., 3): the
    points of a line, or the tangent plane of a unit vector (``algebraic``).

    They are the first two columns of the Householder reflection ``I - k w w^T`` with
    w = v + s e_z, s = sign(v_z), k = 2 / |w|^2 = 1 / (1 + |v_z|) (between 1/2 and 1), which
    maps e_z to -s v: straight-line arithmetic on lanes, no division by a small number."""
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    s = np.copysign(1.0, z)
    k = 1.0 / (1.0 + np.abs(z))
    kx = k * x
    out = np.empty(v.shape[:-1] + (2, 3))
    out[..., 0, 0] = 1.0 - kx * x
    out[..., 0, 1] = out[..., 1, 0] = -kx * y
    out[..., 0, 2] = -s * x
    out[..., 1, 1] = 1.0 - k * y * y
    out[..., 1, 2] = -s * y
    return out


def point_rows(pts: Array) -> Array:
    """The 4 equations of each point triplet (..., 3, 3) -> (..., 4, 27): x ⊗ a ⊗ b for the
    two lines a through the point of view 2 and the two b through that of view 3, products
    in ``_outer``'s order, (x a) b. They are formed with the points as the last axis (numpy's
    inner loops then run over the points, not over 3 components) and laid out as rows by one
    2D transpose: 0.93 -> 0.45 ms at N = 2,000, the same matrix bit for bit."""
    lead = pts.shape[:-2]
    p = np.moveaxis(pts, (-2, -1), (0, 1)).reshape(3, 3, -1)      # (3 views, 3, points)
    a, b = _lines_through(p[1]), _lines_through(p[2])              # (2, 3, points)
    xa = a[:, None] * p[0][None, :, None]                          # (2 i, 3 x, 3 a, points)
    prod = xa[:, None, :, :, None] * b[None, :, None, None]        # (i, j, x, a, b, points)
    out: Array = prod.reshape(108, -1).T.reshape(lead + (4, 27))
    return out


def line_rows(lines: Array) -> Array:
    """The 2 equations of each line triplet (..., 3, 3) of unit lines -> (..., 2, 27)."""
    x = complement_basis(lines[..., 0, :])
    return _outer(x, lines[..., None, 1, :], lines[..., None, 2, :])


def segment_rows(ends: Array, seg_lines: Array) -> Array:
    """The 2 equations of each segment triplet: end points (..., 3, 2, 3) of view 1 with the
    lines (..., 3, 3) of views 2 and 3 -> (..., 2, 27)."""
    return _outer(ends[..., 0, :, :], seg_lines[..., None, 1, :], seg_lines[..., None, 2, :])


def system(n: Normalised) -> Array:
    """The whole matrix A (K, 27) of one problem (the rows of the kinds it has)."""
    parts = [rows(*args).reshape(-1, 27) for rows, args, count in (
        (point_rows, (n.points,), len(n.points)), (line_rows, (n.lines,), len(n.lines)),
        (segment_rows, (n.ends, n.segment_lines), len(n.ends))) if count]
    return parts[0] if len(parts) == 1 else np.concatenate(parts, axis=0)


def check_count(c: Correspondences) -> None:
    """Raise TooFewCorrespondencesError when the counting rule of docs/conventions.md §4 fails."""
    if c.equations >= NEEDED_EQUATIONS:
        return
    counts = c.counts
    raise TooFewCorrespondencesError(
        f"{counts['points']} point, {counts['lines']} line and {counts['segments']} segment "
        f"triplets give {c.equations} linear equations (4 per point, 2 per line or segment); "
        f"{NEEDED_EQUATIONS} are needed: 7 points, 13 lines or segments, or a mix such as "
        "6 points and 1 line", given=counts, needed=NEEDED_EQUATIONS)


@dataclass(frozen=True)
class LinearSolution:
    """The linear estimate in normalised coordinates: ``tensor`` (3, 3, 3) of unit norm,
    the singular values of A (27,), the condition number sigma_0 / sigma_25, and ``system``:
    A, or its triangular factor R (A = QR, |A t| = |R t|) when A is tall."""

    tensor: Array
    singular_values: Array
    condition: float
    system: Array = field(repr=False)


def solve(A: Array) -> LinearSolution:
    """The unit null vector of A (K, 27) with K >= 26, as a tensor, and its conditioning."""
    if A.shape[0] < 27:
        A = np.concatenate([A, np.zeros((27 - A.shape[0], 27))], axis=0)
    # the right singular vectors of A are those of R (A = QR): the SVD of a 27x27 matrix
    R = np.asarray(np.linalg.qr(A, mode="r")) if A.shape[0] > 2 * 27 else A
    _, s, vt = np.linalg.svd(R)
    cond = float(s[0] / s[-2]) if s[-2] > 0 else math.inf
    return LinearSolution(tensor=vt[-1].reshape(3, 3, 3), singular_values=s, condition=cond,
                          system=R)


def null_dimension_exceeded(s: Array) -> bool:
    return bool(s[-2] <= NULL_TOL * s[0])


def degeneracy_reason(n: Normalised) -> str:
    """Why the system of these measurements leaves a null space of dimension above one."""
    pts = n.points
    lines = len(n.lines) + len(n.ends)
    if len(pts):
        flat = pts[..., :2].reshape(len(pts), 6)
        distinct = _distinct(flat)
        if distinct < len(pts) and 4 * distinct + 2 * lines < NEEDED_EQUATIONS:
            return (f"repeated points: only {distinct} of the {len(pts)} point triplets are "
                    "distinct")
        for v in range(3):
            if _collinear(pts[:, v, :2]):
                return f"all points lie on one line in view {v + 1}"
        if lines == 0 and _planar(pts):
            return ("all points lie on one plane and there are no lines: the views are "
                    "related by homographies, which leave the tensor undetermined")
    return ("the equations leave a null space of dimension above one: the correspondences "
            "do not determine the tensor (e.g. all lines in one plane or through one point)")


def _distinct(flat: Array) -> int:
    scale = max(float(np.abs(flat).max()), 1.0)
    keys = np.round(flat / (REPEAT_TOL * scale))
    return int(np.unique(keys, axis=0).shape[0])


def _collinear(xy: Array) -> bool:
    if len(xy) < 3:
        return True
    s = np.linalg.svd(xy - xy.mean(axis=0), compute_uv=False)
    return bool(s[-1] <= FLAT_TOL * max(float(s[0]), 1e-300))


def _planar(pts: Array) -> bool:
    """True when views 2 and 3 are images of view 1 by homographies (DLT, normalised)."""
    for v in (1, 2):
        x, y = pts[:, 0], pts[:, v]
        z = np.zeros_like(x)
        rows = np.concatenate([
            np.concatenate([z, -y[:, 2:3] * x, y[:, 1:2] * x], axis=1),
            np.concatenate([y[:, 2:3] * x, z, -y[:, 0:1] * x], axis=1)], axis=0)
        s = np.linalg.svd(rows, compute_uv=False)
        if len(s) < 9 or s[-1] > FLAT_TOL * s[0]:
            return False
    return True


def linear_solution(c: Correspondences, n: Normalised | None = None) -> LinearSolution:
    """The normalised linear estimate of one problem, in normalised coordinates.

    Raises TooFewCorrespondencesError (counting rule) or DegenerateCorrespondencesError (null
    space of dimension above one, with the reason in words).
    """
    check_count(c)
    n = n if n is not None else normalise(c)
    sol = solve(system(n))
    if null_dimension_exceeded(sol.singular_values):
        reason = degeneracy_reason(n)
        raise DegenerateCorrespondencesError(
            f"degenerate configuration: {reason}", reason=reason)
    return sol


def line_transfer_residuals(T: Array, lines: Array) -> Array:
    """The algebraic residual of each line triplet (M, 3, 3) of unit normalised lines under
    tensors T (..., 3, 3, 3) of normalised coordinates: the sine of the angle between l_1 and
    the transferred ``(l_2^T T[n] l_3)_n`` (docs/conventions.md §1), 1 where the transfer
    vanishes; (..., M)."""
    t = np.einsum("mu,...nuv,mv->...mn", lines[:, 1], T, lines[:, 2])
    tn = np.sqrt(np.einsum("...mn,...mn->...m", t, t))
    c = cross(lines[:, 0], t)
    s = np.sqrt(np.einsum("...mn,...mn->...m", c, c))
    out: Array = np.where(tn > 0, s / np.where(tn > 0, tn, 1.0), 1.0)
    return out
