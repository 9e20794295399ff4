"""The reference maximum-likelihood fit (Hartley & Zisserman alg. 16.3, the Gold Standard),
written with scipy.optimize.least_squares so that our estimators are judged against a fit that
does not share their code.

Unknowns: P2, P3 (P1 = [I|0]), every 3D point, and every 3D line of the segments. Minimised:
the squared pixel distances of the observed points to the reprojected points, plus the squared
distances of the segments' end points to the projected lines (conventions §4). The fit starts from
given cameras (the true ones, moved into the frame where P1 = [I|0]) and the optimal
triangulations through them (bench/estimation/measures.py).

Conditioning: each view's image coordinates go through the similarity of measures.condition;
each residual is divided by that similarity's scale, so the cost is in pixels exactly. The
frame is then changed so that the conditioned P1 is [I|0]. The cameras keep 6 directions of
gauge freedom in that frame (4 of the projective transformations fixing P1, and the scales of
P2 and P3); the 24 entries of P2, P3 move only in the 18-dimensional orthogonal complement of
those directions, so the Jacobian has full rank. Points move in the 3-dimensional complement of
their homogeneous start, lines in the 4-dimensional tangent of the plane pair they span.

Jacobian: sparse (jac_sparsity pattern of the blocks): analytic for the points, central
differences for the segments (each line's 4 unknowns perturbed for all lines at once, since
lines do not interact), assembled as a sparse matrix of that block pattern. Solver: MINPACK's
Levenberg-Marquardt (method 'lm', on the densified matrix; 'trf' with lsmr on the sparse one
stalled far from the optimum, see _solve), tolerances 1e-14, run twice (the second time from
the first's optimum with fresh local bases).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares
from scipy.sparse import coo_matrix, csr_matrix

from . import measures as m

TOL = 1e-14



def _to_pixels(Pc: np.ndarray, Hi: np.ndarray, H: np.ndarray) -> np.ndarray:
    """Cameras of the conditioned images (P1 = [I|0] there) back to pixels, in the frame
    where P1 = [I|0] again (the world moved by H_1), each of unit norm."""
    Pp = np.einsum("vij,vjk->vik", Hi, Pc)
    D = np.eye(4)
    D[:3, :3] = H[0]
    Pp = Pp @ D
    Pp = Pp / np.linalg.norm(Pp, axis=(1, 2), keepdims=True)
    Pp[0] = np.hstack([np.eye(3), np.zeros((3, 1))])
    return Pp

def to_first_canonical(P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cameras (3, 3, 4) in the frame where the first is [I|0]: (P @ D, D)."""
    M, p = P[0][:, :3], P[0][:, 3]
    Mi = np.linalg.inv(M)
    D = np.eye(4)
    D[:3, :3] = Mi
    D[:3, 3] = -Mi @ p
    Q = P @ D
    Q[0] = np.hstack([np.eye(3), np.zeros((3, 1))])
    return Q, D


def gauge_complement(P: np.ndarray) -> np.ndarray:
    """(24, 18): orthonormal basis of the moves of (P2, P3) orthogonal to the gauge."""
    dirs = []
    for k in range(4):  # P_v (I + e4 a^T): dP_v = outer(P_v[:, 3], a), a = e_k
        a = np.zeros(4)
        a[k] = 1.0
        dirs.append(np.concatenate([np.outer(P[1][:, 3], a).ravel(),
                                    np.outer(P[2][:, 3], a).ravel()]))
    dirs.append(np.concatenate([P[1].ravel(), np.zeros(12)]))
    dirs.append(np.concatenate([np.zeros(12), P[2].ravel()]))
    q = np.linalg.svd(np.array(dirs), full_matrices=True)[2]
    return q[6:].T


@dataclass(frozen=True)
class Fit:
    P: np.ndarray  # (3, 3, 4) pixels, P1 = [I|0]
    point_rms: float | None
    segment_rms: float | None
    rms: float  # over every residual (points: per image point; segments: per end point)
    nfev: int
    status: int


JOINT_MAX_POINTS = 150


def reference_fit(P0: np.ndarray, points: np.ndarray | None = None,
                  segments: np.ndarray | None = None, *, joint: bool | None = None) -> Fit:
    """ML fit of P2, P3, points (N, 3, 2) and segment lines (M, 3, 4), from cameras P0.

    joint: all unknowns in one LM (the default up to JOINT_MAX_POINTS points, or with
    segments); else the points are eliminated by variable projection (the default for more
    points without segments: the dense joint LM grows as N^3)."""
    pts = np.zeros((0, 3, 2)) if points is None else np.asarray(points, float)
    seg = np.zeros((0, 3, 4)) if segments is None else np.asarray(segments, float)
    if joint is None:
        joint = len(seg) > 0 or len(pts) <= JOINT_MAX_POINTS
    if not joint:
        if len(seg):
            raise ValueError("variable projection is written for points only")
        return _varpro_fit(P0, pts)
    all_xy = [np.concatenate([pts[:, v], seg[:, v, :2], seg[:, v, 2:]]) for v in range(3)]
    H = m.conditioners(all_xy)
    Pc = np.einsum("vij,vjk->vik", H, P0)
    Pc, _ = to_first_canonical(Pc)
    scale = H[:, 0, 0].copy()
    xc = np.stack([m.apply_h(H[v], pts[:, v]) for v in range(3)], axis=1)
    sc = np.stack([np.concatenate([m.apply_h(H[v], seg[:, v, :2]),
                                   m.apply_h(H[v], seg[:, v, 2:])], axis=1)
                   for v in range(3)], axis=1) if len(seg) else np.zeros((0, 3, 4))
    n, k = len(pts), len(seg)
    nfev = 0
    status = 0
    X = m.triangulate_optimal(Pc, xc) if n else np.zeros((0, 4))
    if k:
        A, B = m.line_start(Pc, sc)
        # refine the lines through the starting cameras first
        A, B = _fit_lines_only(Pc, A, B, sc, scale)
    else:
        A = B = np.zeros((0, 4))
    for _ in range(2):
        Pc, X, A, B, sol = _solve(Pc, X, A, B, xc, sc, scale)
        nfev += sol.nfev
        status = sol.status
    r_pts = _point_res(Pc, X, xc, scale) if n else np.zeros(0)
    r_seg = m.segment_distances(Pc, A, B, sc, scale).ravel() if k else np.zeros(0)
    # back to pixels, P1 = [I|0]
    Hi = np.linalg.inv(H)
    Pp = _to_pixels(Pc, Hi, H)
    both = np.concatenate([r_pts, r_seg])
    return Fit(P=Pp,
               point_rms=float(np.sqrt(np.mean(r_pts ** 2) * 2)) if n else None,
               segment_rms=float(np.sqrt(np.mean(r_seg ** 2))) if k else None,
               rms=float(np.sqrt(np.mean(both ** 2))), nfev=nfev, status=status)


def _point_res(P: np.ndarray, X: np.ndarray, xc: np.ndarray, scale: np.ndarray) -> np.ndarray:
    r, _ = m.point_jacobian_blocks(P, X, scale)
    return (r - xc / scale[None, :, None]).ravel()


def _fit_lines_only(P: np.ndarray, A0: np.ndarray, B0: np.ndarray, sc: np.ndarray,
                    scale: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    U = m.line_tangent(A0, B0)
    k = len(A0)
    rows = np.arange(k * 6).reshape(k, 6)
    sparsity = csr_matrix((np.ones(k * 24), (np.repeat(rows, 4, axis=1).ravel(),
                                             np.tile(np.arange(4 * k).reshape(k, 1, 4),
                                                     (1, 6, 1)).ravel())), shape=(6 * k, 4 * k))

    def fun(d: np.ndarray) -> np.ndarray:
        A, B = m.move_lines(A0, B0, U, d)
        return m.segment_distances(P, A, B, sc, scale).ravel()

    sol = least_squares(fun, np.zeros(4 * k), jac="3-point", jac_sparsity=sparsity,
                        method="trf", x_scale="jac", ftol=TOL, xtol=TOL, gtol=TOL)
    return m.move_lines(A0, B0, U, sol.x)


def _solve(P0: np.ndarray, X0: np.ndarray, A0: np.ndarray, B0: np.ndarray, xc: np.ndarray,
           sc: np.ndarray, scale: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                        np.ndarray, object]:
    """One LM over cameras, points and lines. A line's unknowns are its images in views 1 and
    2 (angle and offset of each, conditioned units; its 3D line is the meet of the planes they
    back-project through the current cameras), as in measures.triangulate_lines: a chart of two
    3D points stalled short of the optimum there."""
    n, k = len(X0), len(A0)
    G = gauge_complement(P0)
    X0 = X0 / np.linalg.norm(X0, axis=1, keepdims=True) if n else X0
    Bp = m.complement(X0) if n else np.zeros((0, 4, 3))
    if k:
        la = np.cross(np.einsum("ij,mj->mi", P0[0], A0), np.einsum("ij,mj->mi", P0[0], B0))
        lb = np.cross(np.einsum("ij,mj->mi", P0[1], A0), np.einsum("ij,mj->mi", P0[1], B0))
        t0 = np.concatenate([m._angle_offset(la), m._angle_offset(lb)], axis=1).ravel()
    else:
        t0 = np.zeros(0)
    ncam, npt = 18, 3 * n
    nvar = ncam + npt + 4 * k
    target = xc / scale[None, :, None]

    def unpack(z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        P = P0.copy()
        d = G @ z[:ncam]
        P[1] = P0[1] + d[:12].reshape(3, 4)
        P[2] = P0[2] + d[12:].reshape(3, 4)
        X = X0 + np.einsum("nij,nj->ni", Bp, z[ncam:ncam + npt].reshape(n, 3)) if n else X0
        return P, X, z[ncam + npt:].reshape(k, 4)

    def lines(P: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return m._points_of_image_lines(P, m._line_of(t[:, :2]), m._line_of(t[:, 2:]), 0, 1)

    def seg_res(P: np.ndarray, t: np.ndarray) -> np.ndarray:
        A, B = lines(P, t)
        return m.segment_distances(P, A, B, sc, scale)  # (k, 3, 2)

    def fun(z: np.ndarray) -> np.ndarray:
        P, X, t = unpack(z)
        parts = []
        if n:
            r, _ = m.point_jacobian_blocks(P, X, scale)
            parts.append((r - target).ravel())
        if k:
            parts.append(seg_res(P, t).ravel())
        return np.concatenate(parts)

    # sparsity pattern and row/col indices of the point blocks
    pr = np.arange(n * 6).reshape(n, 3, 2)

    def jac(z: np.ndarray) -> csr_matrix:
        P, X, t = unpack(z)
        rows, cols, vals = [], [], []
        if n:
            _, du = m.point_jacobian_blocks(P, X, scale)  # (n, 3, 2, 3)
            dX = np.einsum("nvab,vbc,ncd->nvad", du, P, Bp)  # (n, 3, 2, 3)
            rows.append(np.repeat(pr.reshape(n, 6), 3, axis=1).ravel())
            cols.append((ncam + np.tile(np.arange(3 * n).reshape(n, 1, 3), (1, 6, 1))).ravel())
            vals.append(dX.ravel())
            for v in (1, 2):
                # du_r / dP_v[r, c] = X_c  ->  dr/dvec(P_v) = du (2x3) kron X
                dP = np.einsum("nab,nc->nabc", du[:, v], X).reshape(n, 2, 12)
                Gv = G[12 * (v - 1):12 * v]  # (12, 18)
                dc = dP @ Gv  # (n, 2, 18)
                rows.append(np.repeat(pr[:, v, :], 18, axis=1).ravel())
                cols.append(np.tile(np.arange(18), (n, 2)).ravel())
                vals.append(dc.ravel())
        if k:
            off = 6 * n
            h = 1e-6
            # cameras: central differences over the 18 directions
            for j in range(ncam):
                e = np.zeros(nvar)
                e[j] = h
                Pp, _, _ = unpack(z + e)
                Pm, _, _ = unpack(z - e)
                col = (seg_res(Pp, t) - seg_res(Pm, t)).ravel() / (2 * h)
                rows.append(off + np.arange(6 * k))
                cols.append(np.full(6 * k, j))
                vals.append(col)
            for j in range(4):  # each line's j-th unknown, all lines at once
                e = np.zeros((k, 4))
                e[:, j] = h
                col = (seg_res(P, t + e) - seg_res(P, t - e)).reshape(k, 6) / (2 * h)
                rows.append(off + np.arange(6 * k))
                cols.append(np.repeat(ncam + npt + 4 * np.arange(k) + j, 6))
                vals.append(col.ravel())
        J = coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                       shape=(6 * n + 6 * k, nvar))
        return J.tocsr()

    # MINPACK's LM on the densified block Jacobian: trf with lsmr on the sparse one stalled
    # (500 evaluations, cost 8.03 where LM reaches 4.62 in 15, N = 12)
    z0 = np.concatenate([np.zeros(ncam + npt), t0])
    sol = least_squares(fun, z0, jac=lambda z: jac(z).toarray(), method="lm",
                        ftol=TOL, xtol=TOL, gtol=TOL, max_nfev=2000)
    P, X, t = unpack(sol.x)
    A, B = lines(P, t) if k else (A0, B0)
    return P, X, A, B, sol


def _varpro_fit(P0: np.ndarray, pts: np.ndarray) -> Fit:
    """The same optimum with the points eliminated (Golub & Pereyra's variable projection):
    the residual of the cameras is that of the optimal triangulation through them
    (measures.triangulate_optimal, warm-started from the last call), its Jacobian the
    cameras' block projected off the points' (per point, J_c - J_X (J_X^T J_X)^-1 J_X^T J_c),
    LM over the 18 camera unknowns."""
    H = m.conditioners([pts[:, v] for v in range(3)])
    Pc, _ = to_first_canonical(np.einsum("vij,vjk->vik", H, P0))
    scale = H[:, 0, 0].copy()
    Hi = np.linalg.inv(H)
    xc = np.stack([m.apply_h(H[v], pts[:, v]) for v in range(3)], axis=1)
    target = xc / scale[None, :, None]
    n = len(pts)
    nfev = 0
    status = 0
    X = m.triangulate_optimal(np.einsum("vij,vjk->vik", Hi, Pc), pts)
    for _ in range(2):
        G = gauge_complement(Pc)
        P_start = Pc.copy()
        state = {"X": X}

        def cams(z: np.ndarray, P_start: np.ndarray = P_start, G: np.ndarray = G) -> np.ndarray:
            P = P_start.copy()
            d = G @ z
            P[1] = P_start[1] + d[:12].reshape(3, 4)
            P[2] = P_start[2] + d[12:].reshape(3, 4)
            return P

        def fun(z: np.ndarray, state: dict[str, np.ndarray] = state) -> np.ndarray:
            P = cams(z)
            state["X"] = m.triangulate_optimal(np.einsum("vij,vjk->vik", Hi, P), pts,
                                               state["X"])
            r, _ = m.point_jacobian_blocks(P, state["X"], scale)
            return (r - target).ravel()

        def jac(z: np.ndarray, state: dict[str, np.ndarray] = state,
                G: np.ndarray = G) -> np.ndarray:
            P = cams(z)
            X = state["X"]
            _, du = m.point_jacobian_blocks(P, X, scale)  # (n, 3, 2, 3)
            B = m.complement(X)
            JX = np.einsum("nvab,vbc,ncd->nvad", du, P, B).reshape(n, 6, 3)
            Jc = np.zeros((n, 3, 2, 18))
            for v in (1, 2):
                dP = np.einsum("nab,nc->nabc", du[:, v], X).reshape(n, 2, 12)
                Jc[:, v] = dP @ G[12 * (v - 1):12 * v]
            Jc = Jc.reshape(n, 6, 18)
            proj = np.linalg.solve(np.einsum("nia,nib->nab", JX, JX),
                                   np.einsum("nia,nic->nac", JX, Jc))
            return (Jc - JX @ proj).reshape(6 * n, 18)

        sol = least_squares(fun, np.zeros(18), jac=jac, method="lm", ftol=TOL, xtol=TOL,
                            gtol=TOL, max_nfev=400)
        fun(sol.x)
        Pc = cams(sol.x)
        X = state["X"]
        nfev += sol.nfev
        status = sol.status
    r = _point_res(Pc, X, xc, scale)
    Pp = _to_pixels(Pc, Hi, H)
    rms = float(np.sqrt(np.mean(r ** 2) * 2))
    return Fit(P=Pp, point_rms=rms, segment_rms=None, rms=float(np.sqrt(np.mean(r ** 2))),
               nfev=nfev, status=status)
