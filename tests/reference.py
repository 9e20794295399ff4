"""Plain formulas of docs/conventions.md and the paper, as a reference for the tests: each
written the obvious way, for (..., core) arrays, with no care for speed. The service computes
the same quantities by its own (faster) routes; tests compare the two."""

from __future__ import annotations

import numpy as np

from app.geometry import camera as cam
from app.geometry.camera import optical_centre, project_points, projection_rays, validate_cameras
from app.geometry.constraints import EXTENDED_MONOMIALS, UNORDERED
from app.geometry.decompose import NullLines, null_lines
from app.geometry.lines import INNER, PLUCKER_PAIRS, meet
from app.geometry.manifold import residual
from app.geometry.trifocal import (
    EPIPOLE_KEYS,
    FUNDAMENTAL_KEYS,
    VIEW_ORDERS,
    pairs_coincide,
)
from app.geometry.two_view import fundamental_from_cameras, points_coincide

Array = np.ndarray
COLLINEAR_TOL = 1e-10


# --- plain numpy ------------------------------------------------------------------------

def norm(a: Array, ncore: int = 1) -> Array:
    return np.sqrt(np.sum(a * a, axis=tuple(range(-ncore, 0))))


def unit(a: Array, ncore: int = 1) -> Array:
    """Each item over its last ``ncore`` axes divided by its norm; zero items stay zero."""
    n = norm(a, ncore)[(...,) + (None,) * ncore]
    return a / np.where(n == 0, 1.0, n)


def cross(a: Array, b: Array) -> Array:
    return np.cross(a, b)


def det3(m: Array) -> Array:
    return (m[..., 0, 0] * (m[..., 1, 1] * m[..., 2, 2] - m[..., 1, 2] * m[..., 2, 1])
            - m[..., 0, 1] * (m[..., 1, 0] * m[..., 2, 2] - m[..., 1, 2] * m[..., 2, 0])
            + m[..., 0, 2] * (m[..., 1, 0] * m[..., 2, 1] - m[..., 1, 1] * m[..., 2, 0]))


def det3_cols(a: Array, b: Array, c: Array) -> Array:
    """d(a, b, c): the determinant with columns a, b, c (docs/conventions.md §2)."""
    return np.sum(a * cross(b, c), axis=-1)


def collinear_centres(C: Array, tol: float = COLLINEAR_TOL) -> Array:
    """Three centres (..., 3, 4) on a line: s3 <= tol s1 of the matrix of the unit centres."""
    s = np.linalg.svd(unit(C), compute_uv=False)
    return s[..., 2] <= tol * s[..., 0]


def power_of_two_conditioned(a: Array, ncore: int) -> Array:
    """Each item scaled by the power of two that puts its largest |entry| in [0.5, 1)."""
    _, e = np.frexp(np.max(np.abs(a), axis=tuple(range(-ncore, 0)), keepdims=True))
    return np.ldexp(a, -e)


# --- the 42 constraints, family by family (docs/conventions.md §2) --------------------------

def q_expression(l1: Array, l2: Array, l3: Array, l4: Array) -> Array:
    """``Q = d(l1,l3,l4) d(l1,l2,l4) - d(l2,l3,l4) d(l1,l2,l3)`` (eqs. 24-25)."""
    return (det3_cols(l1, l3, l4) * det3_cols(l1, l2, l4)
            - det3_cols(l2, l3, l4) * det3_cols(l1, l2, l3))


def rank_residuals(T: Array) -> Array:
    """``det T[n]``, n = 0, 1, 2 (Prop. 21). (..., 3, 3, 3) -> (..., 3)."""
    return det3(T)


def epipolar_residuals(T: Array, nl: NullLines | None = None) -> Array:
    """d of the three unit left null vectors, then of the three right ones (Prop. 21); a
    rank-1 slice's null line is the one of its null plane through the point where the other
    two null lines meet (Remark 1)."""
    nl = null_lines(T) if nl is None else nl
    sides = []
    for last, second in ((nl.left, nl.left2), (nl.right, nl.right2)):
        lines = last.copy()
        for n in range(3):
            p = cross(last[..., (n + 1) % 3, :], last[..., (n + 2) % 3, :])
            v = (np.einsum("...i,...i->...", p, second[..., n, :])[..., None] * last[..., n, :]
                 - np.einsum("...i,...i->...", p, last[..., n, :])[..., None] * second[..., n, :])
            use = nl.rank_one[..., n] & (norm(v) > 1e-12 * np.maximum(norm(p), 1e-300))
            lines[..., n, :] = np.where(use[..., None], unit(v), last[..., n, :])
        sides.append(det3(lines))
    return np.stack(sides, axis=-1)


def _family(T: Array, fixed_axis: int) -> Array:
    """The nine Q expressions of a family (..., 9): the vectors run along ``fixed_axis`` (0
    vertical, 1 row, 2 column), the pairs over the other two axes, first pair outer."""
    Tm = np.moveaxis(T, -3 + fixed_axis, -1)        # (..., x, y, 3): the vectors last
    out = [q_expression(Tm[..., k, k2, :], Tm[..., l_, k2, :], Tm[..., k, l2, :],
                        Tm[..., l_, l2, :])
           for k, l_ in UNORDERED for k2, l2 in UNORDERED]
    return np.stack(out, axis=-1)


def vertical_residuals(T: Array) -> Array:
    """For (k2,l2), (k3,l3) in UNORDERED: Q(T[:,k2,k3], T[:,l2,k3], T[:,k2,l3], T[:,l2,l3])."""
    return _family(T, 0)


def row_residuals(T: Array) -> Array:
    """For (k1,l1), (k3,l3): Q(T[k1,:,k3], T[l1,:,k3], T[k1,:,l3], T[l1,:,l3]) (Theorem 3)."""
    return _family(T, 1)


def column_residuals(T: Array) -> Array:
    """For (k1,l1), (k2,l2): Q(T[k1,k2,:], T[l1,k2,:], T[k1,l2,:], T[l1,l2,:]) (Theorem 3)."""
    return _family(T, 2)


def extended_rank_residuals(T: Array) -> Array:
    """The 10 coefficients of ``det(l1 T[0] + l2 T[1] + l3 T[2])`` (Prop. 22, eqs. 29-35), in
    the order of EXTENDED_MONOMIALS: the determinant is multilinear in the columns, so the
    coefficient of a monomial is the sum of D[a, b, c] = d(T[a][:,0], T[b][:,1], T[c][:,2])
    over the distinct orderings of its factors."""
    out = []
    for mono in EXTENDED_MONOMIALS:
        orders = {(mono[p[0]], mono[p[1]], mono[p[2]]) for p in
                  ((0, 1, 2), (0, 2, 1), (1, 0, 2), (1, 2, 0), (2, 0, 1), (2, 1, 0))}
        out.append(sum(det3_cols(T[..., a, :, 0], T[..., b, :, 1], T[..., c, :, 2])
                       for a, b, c in sorted(orders)))
    return np.stack(out, axis=-1)


def all_residuals(T: Array, nl: NullLines | None = None) -> dict[str, Array]:
    """The 42 residuals by family, as absolute values (``constraint_residuals``' form)."""
    return {"rank": np.abs(rank_residuals(T)), "epipolar": np.abs(epipolar_residuals(T, nl)),
            "vertical": np.abs(vertical_residuals(T)), "row": np.abs(row_residuals(T)),
            "column": np.abs(column_residuals(T)),
            "extended_rank": np.abs(extended_rank_residuals(T))}


# --- one camera, lines of P^3 ---------------------------------------------------------------

def optical_ray(P: Array, m: Array) -> Array:
    """Optical ray of pixel m: ``x Lambda^Theta + y Theta^Gamma + z Gamma^Lambda`` (Prop. 8)."""
    return np.einsum("...i,...ij->...j", m, projection_rays(P))


def line_matrix(line: Array) -> Array:
    """The 4x4 skew matrix ``A B^T - B A^T`` of the line ``A v B``, from its coordinates."""
    line = np.asarray(line, float)
    m = np.zeros(line.shape[:-1] + (4, 4))
    for k, (i, j) in enumerate(PLUCKER_PAIRS):
        m[..., i, j], m[..., j, i] = line[..., k], -line[..., k]
    return m


def meet_line_plane(line: Array, plane: Array) -> Array:
    """Point where a line meets a plane: ``(B.p) A - (A.p) B`` for the line ``A v B``.

    line : (..., 6); plane : (..., 4); returns (..., 4), zero when the line lies in the plane.
    """
    return np.einsum("...ij,...j->...i", line_matrix(line), np.asarray(plane, float))


# --- two and three views --------------------------------------------------------------------

def epipoles_from_cameras(P: Array, Pp: Array) -> tuple[Array, Array]:
    """(e, e'): ``e = P C'`` and ``e' = P' C`` (Prop. 14); for P = P_1, P' = P_2 these are
    e_12 (F e = 0) and e_21 (F^T e' = 0)."""
    return project_points(P, optical_centre(Pp)), project_points(Pp, optical_centre(P))


def is_affine_form(F: Array, tol: float = 1e-12) -> Array:
    """Prop. 15: the top-left 2x2 block of F is zero for two affine cameras."""
    f = unit(F, 2)
    return np.max(np.abs(f[..., :2, :2]), axis=(-1, -2)) <= tol


def skew(v: Array) -> Array:
    """[v]x (..., 3, 3): [v]x w = v x w."""
    z = np.zeros(v.shape[:-1])
    return np.stack([np.stack([z, -v[..., 2], v[..., 1]], -1),
                     np.stack([v[..., 2], z, -v[..., 0]], -1),
                     np.stack([-v[..., 1], v[..., 0], z], -1)], -2)


def trilinearities(T: Array, mi: Array, mj: Array, mk: Array) -> Array:
    """``[m_j]x (sum_n m_i[n] T[n]) [m_k]x``, zero for corresponding points, (..., 3, 3)."""
    return skew(mj) @ np.einsum("...n,...nuv->...uv", mi, T) @ skew(mk)


def point_of_planes(p: Array, q: Array, r: Array) -> Array:
    """The point common to three planes (..., 4): ``X_c = (-1)^c det(rows without column c)``
    (Prop. 7), zero when the planes share a line."""
    m = np.stack(np.broadcast_arrays(p, q, r), axis=-2)
    cols = [[1, 2, 3], [0, 2, 3], [0, 1, 3], [0, 1, 2]]
    return np.stack([(-1) ** c * np.linalg.det(m[..., :, cols[c]]) for c in range(4)], -1)


# --- the distance's objective --------------------------------------------------------------

def least_over_a(T, b):
    """min over unit a of the objective at b, (K,): the two smallest eigenvalues of
    sum_n T_n Q_b T_n^T, by LAPACK."""
    Qb = np.eye(3) - b[:, :, None] * b[:, None, :]
    C = np.einsum("knuv,kvw,knxw->kux", T, Qb, T)
    return np.linalg.eigvalsh(C)[:, :2].sum(axis=1)


def objective_ab(T, a, b):
    """|Q_a T[n] Q_b|^2 summed, by 3x3 products: (K,) for T (K, 3, 3, 3), a, b (K, 3)."""
    R = residual(T, a, b)
    return np.einsum("knuv,knuv->k", R, R)


def ab_residual(y, T):
    a, b = y[:3] / np.linalg.norm(y[:3]), y[3:] / np.linalg.norm(y[3:])
    return residual(T, a, b).ravel()


# --- null lines and common points by LAPACK ----------------------------------------------

def svd_null_lines(T: Array) -> NullLines:
    """The null lines of each slice T[..., n, :, :] (..., 3, 3, 3) as np.linalg.svd gives
    them: left and right the last singular vectors, left2 and right2 the second."""
    u, s, vt = np.linalg.svd(np.asarray(T, dtype=np.float64))
    return NullLines(left=u[..., :, :, 2], right=vt[..., :, 2, :], left2=u[..., :, :, 1],
                     right2=vt[..., :, 1, :], singular=s)


def eigh_common_point(lines: Array) -> Array:
    """The unit point nearest the lines (..., 3, 3) in least squares: the smallest
    eigenvector of sum_n l_n l_n^T by np.linalg.eigh."""
    return np.linalg.eigh(np.einsum("...ni,...nj->...ij", lines, lines))[1][..., :, 0]


# --- vectors up to sign -------------------------------------------------------------------

def sign_free(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """min(|a - b|, |a + b|) over the last axis: vectors equal up to sign."""
    return np.minimum(np.linalg.norm(a - b, axis=-1), np.linalg.norm(a + b, axis=-1))


# --- the previous trailing-axis implementations of the one-request paths ----------------

def reference_three_views(cameras, view=1):
    P, s = validate_cameras(np.asarray(cameras, dtype=float), "cameras",
                            with_singular_values=True)
    i, j, k = VIEW_ORDERS[view]
    rays = projection_rays(P)
    lines = meet(P[..., j, :, None, :], P[..., k, None, :, :])
    RW = rays @ INNER
    T = unit(np.einsum("...na,...uva->...nuv", RW[..., i, :, :], lines), 3)
    C = optical_centre(P)
    images = unit(np.einsum("...aij,...bj->...abi", P, C))
    epipoles = {key: images[..., int(key[0]) - 1, int(key[1]) - 1, :] for key in EPIPOLE_KEYS}
    Fs = unit(np.einsum("...bua,...cva->...cbuv", RW, rays), 2)
    fundamentals = {key: Fs[..., int(key[0]) - 1, int(key[1]) - 1, :, :]
                    for key in FUNDAMENTAL_KEYS}
    return dict(tensor=T, epipoles=epipoles, fundamentals=fundamentals,
                coincident=pairs_coincide(C), collinear=collinear_centres(C),
                condition=s[..., 0] / s[..., 2])


def reference_two_views(cameras):
    P, s = validate_cameras(np.asarray(cameras, dtype=float), "cameras",
                            with_singular_values=True)
    C = optical_centre(P)
    coincident = points_coincide(C[..., 0, :], C[..., 1, :])
    e = unit(np.einsum("...aij,...aj->...ai", P, C[..., ::-1, :]))
    F = unit(fundamental_from_cameras(P[..., 0, :, :], P[..., 1, :, :]), 2)
    return dict(F=F, e12=e[..., 0, :], e21=e[..., 1, :], coincident=coincident,
                condition=s[..., 0] / s[..., 2], affine=cam.is_affine(P))


def careful_unit(x, core, name):
    """The careful path of ``trifocal.validate_tensor`` and ``validate_vectors``: conditioned
    by powers of two, then divided by the norm."""
    a = np.asarray(x, dtype=np.float64)
    return unit(power_of_two_conditioned(a, len(core)), len(core))
