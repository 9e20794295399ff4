"""The measures of docs/conventions.md §4, computed in bench/ with scipy, independently of
app/geometry.

- point residual: the RMS over the three views of the pixel distance from each observed point
  to the reprojection of the 3D point triangulated optimally (least reprojection error)
  through the given cameras; ``rms`` is the RMS over all image points of the chosen set;
- segment residual: the RMS of the orthogonal distances of the six end points (two per view)
  to the projections of the 3D line that minimises them.

Optimal triangulation is one scipy.optimize.least_squares call per batch whose Jacobian is
block diagonal (3 unknowns per point, declared sparse), so every point is minimised on its own;
it starts from the normalised linear (DLT) triangulation. Each point is a homogeneous 4-vector
moved in the 3-dimensional complement of its start, so points near the plane at infinity of a
projective frame are no special case. Lines are pairs of homogeneous points moved in the
by their images in two views (angle and offset of each: the 4 degrees of freedom of a line, in
units of the measurements). Images are conditioned
by a similarity per view (centroid to the origin, mean distance sqrt 2) and every residual is
divided by that similarity's scale, so the minimised quantities are pixels.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares
from scipy.sparse import csr_matrix

TOL = 1e-14


def similarity(x: np.ndarray) -> np.ndarray:
    """Hartley's conditioning of points x (M, 2): 3x3 H with H x centred, mean norm sqrt 2."""
    c = x.mean(axis=0)
    d = np.linalg.norm(x - c, axis=1).mean()
    s = np.sqrt(2.0) / d if d > 0 else 1.0
    return np.array([[s, 0.0, -s * c[0]], [0.0, s, -s * c[1]], [0.0, 0.0, 1.0]])


def conditioners(pixels_per_view: list[np.ndarray]) -> np.ndarray:
    """One similarity per view, shape (V, 3, 3)."""
    return np.stack([similarity(p.reshape(-1, 2)) for p in pixels_per_view])


def apply_h(H: np.ndarray, x: np.ndarray) -> np.ndarray:
    """H (3, 3) on points x (..., 2)."""
    y = x @ H[:2, :2].T + H[:2, 2]
    return y


def complement(v: np.ndarray) -> np.ndarray:
    """Orthonormal bases of the complements of the rows of v: (N, 4) -> (N, 4, 3)."""
    q = np.linalg.svd(v[:, None, :] if v.ndim == 2 else v, full_matrices=True)[2]
    return np.swapaxes(q[:, 1:, :], 1, 2)


def dlt(P: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Linear triangulation, P (V, 3, 4) conditioned cameras, x (N, V, 2) conditioned points ->
    homogeneous (N, 4) of unit norm."""
    A = np.concatenate([x[:, :, 0:1] * P[None, :, 2, :] - P[None, :, 0, :],
                        x[:, :, 1:2] * P[None, :, 2, :] - P[None, :, 1, :]], axis=1)
    return np.linalg.svd(A)[2][:, -1, :]


def _proj(P: np.ndarray, X: np.ndarray) -> np.ndarray:
    """P (V, 3, 4), X (N, 4) -> u (N, V, 3)."""
    return np.einsum("vij,nj->nvi", P, X)


def point_jacobian_blocks(P: np.ndarray, X: np.ndarray, scale: np.ndarray) -> tuple[
        np.ndarray, np.ndarray]:
    """Residuals r (N, V, 2) = (u_xy / u_z - x) / scale_v, without x, and dr/du (N, V, 2, 3)."""
    u = _proj(P, X)
    w = u[..., 2]
    s = scale[None, :]
    du = np.zeros(u.shape[:2] + (2, 3))
    du[..., 0, 0] = 1.0 / (w * s)
    du[..., 1, 1] = 1.0 / (w * s)
    du[..., 0, 2] = -u[..., 0] / (w * w * s)
    du[..., 1, 2] = -u[..., 1] / (w * w * s)
    return u[..., :2] / w[..., None] / s[..., None], du


@dataclass(frozen=True)
class Conditioned:
    """Cameras and points in conditioned image coordinates; ``scale`` (V,) turns conditioned
    distances into pixels (divide by it)."""

    P: np.ndarray
    x: np.ndarray
    scale: np.ndarray
    H: np.ndarray
    W: np.ndarray  # world frame of P (conditioned) = W^-1 (frame of the input cameras)


def condition(P: np.ndarray, x: np.ndarray, H: np.ndarray | None = None) -> Conditioned:
    if H is None:
        H = conditioners([x[:, v] for v in range(x.shape[1])])
    Pc, W = balanced(np.einsum("vij,vjk->vik", H, P))
    xc = np.stack([apply_h(H[v], x[:, v]) for v in range(x.shape[1])], axis=1)
    return Conditioned(P=Pc, x=xc, scale=H[:, 0, 0].copy(), H=H, W=W)


def balanced(P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The cameras in a world frame where their stacked (3V, 4) matrix has orthonormal columns:
    (P W, W) with W = R^-1 of its QR factorisation. Starts and steps are then the same in
    every projective frame of the input (up to a rotation), instead of depending on the
    column scales of, e.g., the frame where P1 = [I|0] in pixels."""
    R = np.linalg.qr(P.reshape(-1, 4))[1]
    W = np.linalg.inv(R)
    return P @ W, W


def triangulate_optimal(P: np.ndarray, x: np.ndarray, X0: np.ndarray | None = None,
                        H: np.ndarray | None = None) -> np.ndarray:
    """The 3D points of least reprojection error through cameras P (V, 3, 4) for image points
    x (N, V, 2) in pixels; homogeneous (N, 4), in the frame of P. X0: optional starts."""
    c = condition(P, x, H)
    n, V = x.shape[:2]
    X0 = dlt(c.P, c.x) if X0 is None else np.linalg.solve(c.W, np.asarray(X0).T).T
    X0 = X0 / np.linalg.norm(X0, axis=1, keepdims=True)
    B = complement(X0)
    target = c.x / c.scale[None, :, None]
    rows = np.arange(n * V * 2).reshape(n, V * 2)
    jr = np.repeat(rows, 3, axis=1).ravel()
    jc = np.tile(np.arange(3 * n).reshape(n, 1, 3), (1, V * 2, 1)).ravel()

    def X_of(d: np.ndarray) -> np.ndarray:
        return X0 + np.einsum("nij,nj->ni", B, d.reshape(n, 3))

    def fun(d: np.ndarray) -> np.ndarray:
        r, _ = point_jacobian_blocks(c.P, X_of(d), c.scale)
        return (r - target).ravel()

    def jac(d: np.ndarray) -> csr_matrix:
        _, du = point_jacobian_blocks(c.P, X_of(d), c.scale)
        dX = np.einsum("nvab,vbc,ncd->nvad", du, c.P, B)  # (N, V, 2, 3)
        return csr_matrix((dX.ravel(), (jr, jc)), shape=(n * V * 2, 3 * n))

    sol = least_squares(fun, np.zeros(3 * n), jac=jac, method="trf", tr_solver="lsmr",
                        x_scale="jac", ftol=TOL, xtol=TOL, gtol=TOL, max_nfev=200)
    X = X_of(sol.x) @ c.W.T  # back to the input cameras' frame
    return X / np.linalg.norm(X, axis=1, keepdims=True)


def reproject(P: np.ndarray, X: np.ndarray) -> np.ndarray:
    """P (V, 3, 4), homogeneous X (N, 4) -> pixels (N, V, 2)."""
    u = _proj(P, X)
    return u[..., :2] / u[..., 2:3]


@dataclass(frozen=True)
class PointMeasure:
    residuals: np.ndarray  # (N,) RMS over the views of the pixel distances
    rms: float  # RMS over all image points
    rms_true: float | None  # the same against the noise-free points, when given
    X: np.ndarray  # (N, 4)


def point_measure(P: np.ndarray, x: np.ndarray, x_true: np.ndarray | None = None,
                  X0: np.ndarray | None = None) -> PointMeasure:
    """§4's point residuals of cameras P (3, 3, 4) for observations x (N, 3, 2) px."""
    X = triangulate_optimal(P, x, X0)
    y = reproject(P, X)
    d2 = ((y - x) ** 2).sum(axis=-1)  # (N, V)
    res = np.sqrt(d2.mean(axis=1))
    rms_true = None
    if x_true is not None:
        rms_true = float(np.sqrt(((y - x_true) ** 2).sum(axis=-1).mean()))
    return PointMeasure(residuals=res, rms=float(np.sqrt(d2.mean())), rms_true=rms_true, X=X)


# ------------------------------------------------------------------------ segments

def segment_distances(P: np.ndarray, A: np.ndarray, B: np.ndarray, seg: np.ndarray,
                      scale: np.ndarray) -> np.ndarray:
    """Signed distances (M, V, 2) in pixels of the end points seg (M, V, 4) (conditioned) to
    the projections through P (V, 3, 4) of the lines through A, B (M, 4) each."""
    a = _proj(P, A)
    b = _proj(P, B)
    lines = np.cross(a, b)  # (M, V, 3)
    norm = np.linalg.norm(lines[..., :2], axis=-1)
    e0 = np.concatenate([seg[..., 0:2], np.ones(seg.shape[:2] + (1,))], axis=-1)
    e1 = np.concatenate([seg[..., 2:4], np.ones(seg.shape[:2] + (1,))], axis=-1)
    d = np.stack([(lines * e0).sum(-1), (lines * e1).sum(-1)], axis=-1) / norm[..., None]
    return d / scale[None, :, None]


def condition_segments(P: np.ndarray, seg: np.ndarray,
                       H: np.ndarray | None = None) -> Conditioned:
    ends = seg.reshape(seg.shape[0], seg.shape[1], 2, 2)
    if H is None:
        H = conditioners([ends[:, v].reshape(-1, 2) for v in range(seg.shape[1])])
    Pc, W = balanced(np.einsum("vij,vjk->vik", H, P))
    sc = np.stack([apply_h(H[v], ends[:, v]).reshape(-1, 4) for v in range(seg.shape[1])],
                  axis=1)
    return Conditioned(P=Pc, x=sc, scale=H[:, 0, 0].copy(), H=H, W=W)


def line_start(P: np.ndarray, seg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Linear start: the 2-dimensional least null space of the back-projected planes."""
    ones = np.ones(seg.shape[:2] + (1,))
    im = np.cross(np.concatenate([seg[..., :2], ones], -1),
                  np.concatenate([seg[..., 2:], ones], -1))
    im /= np.linalg.norm(im[..., :2], axis=-1, keepdims=True)
    planes = np.einsum("vij,mvi->mvj", P, im)
    planes /= np.linalg.norm(planes, axis=-1, keepdims=True)
    V = np.linalg.svd(planes, full_matrices=True)[2]
    return V[:, -2, :], V[:, -1, :]


def line_tangent(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """(M, 4, 2): orthonormal complement of span(A, B)."""
    q = np.linalg.svd(np.stack([A, B], axis=1), full_matrices=True)[2]
    return np.swapaxes(q[:, 2:, :], 1, 2)


def move_lines(A: np.ndarray, B: np.ndarray, U: np.ndarray, d: np.ndarray) -> tuple[
        np.ndarray, np.ndarray]:
    d = d.reshape(-1, 4)
    return (A + np.einsum("mij,mj->mi", U, d[:, :2]),
            B + np.einsum("mij,mj->mi", U, d[:, 2:]))


def _points_of_image_lines(P: np.ndarray, la: np.ndarray, lb: np.ndarray, a: int,
                           b: int) -> tuple[np.ndarray, np.ndarray]:
    """Two homogeneous points spanning the meet of the planes back-projected from image
    lines la of view a and lb of view b, (M, 3) each -> (M, 4) twice."""
    planes = np.stack([la @ P[a], lb @ P[b]], axis=1)
    V = np.linalg.svd(planes, full_matrices=True)[2]
    return V[:, 2, :], V[:, 3, :]


def _angle_offset(lines: np.ndarray) -> np.ndarray:
    """(M, 3) image lines -> (M, 2): angle of the normal and offset, l = (cos, sin, -offset)."""
    n = np.linalg.norm(lines[:, :2], axis=1)
    return np.stack([np.arctan2(lines[:, 1], lines[:, 0]), -lines[:, 2] / n], axis=1)


def _line_of(t: np.ndarray) -> np.ndarray:
    return np.stack([np.cos(t[:, 0]), np.sin(t[:, 0]), -t[:, 1]], axis=1)


def _refine_lines(c: Conditioned, la: np.ndarray, lb: np.ndarray, a: int, b: int) -> tuple[
        np.ndarray, np.ndarray, np.ndarray]:
    """Levenberg-Marquardt over the 3D lines parametrised by their images in views a and b
    (angle and offset of each, in conditioned image units: 4 unknowns per line, of the scale
    of the measurements, so the problem is well conditioned whatever the projective frame);
    block-diagonal Jacobian by central differences. Returns A, B and each line's sum of
    squared distances."""
    m = len(la)
    V = c.x.shape[1]
    t0 = np.concatenate([_angle_offset(la), _angle_offset(lb)], axis=1)  # (m, 4)
    rows = np.arange(m * V * 2).reshape(m, V * 2)
    jr = np.repeat(rows, 4, axis=1).ravel()
    jc = np.tile(np.arange(4 * m).reshape(m, 1, 4), (1, V * 2, 1)).ravel()

    def points(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        t = t.reshape(m, 4)
        return _points_of_image_lines(c.P, _line_of(t[:, :2]), _line_of(t[:, 2:]), a, b)

    def fun(t: np.ndarray) -> np.ndarray:
        A, B = points(t)
        return segment_distances(c.P, A, B, c.x, c.scale).ravel()

    def jac(t: np.ndarray) -> np.ndarray:
        cols = []
        h = 1e-6
        for j in range(4):
            e = np.zeros((m, 4))
            e[:, j] = h
            cols.append((fun(t + e.ravel()) - fun(t - e.ravel())).reshape(m, V * 2) / (2 * h))
        vals = np.stack(cols, axis=-1)  # (m, 2V, 4)
        return csr_matrix((vals.ravel(), (jr, jc)), shape=(m * V * 2, 4 * m)).toarray()

    sol = least_squares(fun, t0.ravel(), jac=jac, method="lm", ftol=TOL, xtol=TOL,
                        gtol=TOL, max_nfev=400)
    A, B = points(sol.x)
    r = segment_distances(c.P, A, B, c.x, c.scale)
    return A, B, (r ** 2).reshape(m, -1).sum(axis=1)


def triangulate_lines(P: np.ndarray, seg: np.ndarray) -> tuple[np.ndarray, np.ndarray,
                                                                Conditioned]:
    """The 3D lines (two homogeneous points each, (M, 4) twice, in the balanced frame of the
    returned Conditioned: world = W @ these) minimising the end-point distances of segments
    seg (M, V, 4). Levenberg-Marquardt three times, over the images in views (1, 2), (1, 3) and
    (2, 3), each started from the lines through the segments of those views; the best kept
    per line (a line in an epipolar plane of one pair is then still well parametrised)."""
    c = condition_segments(P, seg)
    ones = np.ones(seg.shape[:2] + (1,))
    im = np.cross(np.concatenate([c.x[..., :2], ones], -1),
                  np.concatenate([c.x[..., 2:], ones], -1))
    best = None
    for a, b in ((0, 1), (0, 2), (1, 2)):
        A, B, cost = _refine_lines(c, im[:, a], im[:, b], a, b)
        if best is None:
            best = [A, B, cost]
        else:
            better = cost < best[2]
            best[0][better], best[1][better], best[2][better] = A[better], B[better], cost[better]
    assert best is not None
    return best[0], best[1], c


@dataclass(frozen=True)
class SegmentMeasure:
    residuals: np.ndarray  # (M,) RMS of the six end-point distances
    rms: float


def segment_measure(P: np.ndarray, seg: np.ndarray) -> SegmentMeasure:
    """§4's segment residuals of cameras P (3, 3, 4) for segments seg (M, 3, 4) px."""
    A, B, c = triangulate_lines(P, seg)
    d = segment_distances(c.P, A, B, c.x, c.scale)
    return SegmentMeasure(residuals=np.sqrt((d ** 2).reshape(len(seg), -1).mean(axis=1)),
                          rms=float(np.sqrt((d ** 2).mean())))


# ------------------------------------------------------------------------ inlier sets

def reference_inliers(P: np.ndarray, x: np.ndarray, threshold: float = 1.0) -> np.ndarray:
    """Julià & Monasse's inlier test (experiments_real.m, as load.filter_points does): every
    coordinate of every view within `threshold` px of the reprojection of the linear
    triangulation through the reference cameras P."""
    c = condition(P, x)
    X = dlt(c.P, c.x) @ c.W.T
    res = reproject(P, X) - x
    return np.asarray((np.abs(res) <= threshold).all(axis=(1, 2)))


def precision_recall(found: np.ndarray, truth: np.ndarray) -> tuple[float, float]:
    tp = float(np.sum(found & truth))
    precision = tp / max(1.0, float(np.sum(found)))
    recall = tp / max(1.0, float(np.sum(truth)))
    return precision, recall
