"""Two cameras (paper section 4, Props. 13-15; SPEC §1 naming of F_ab and e_ab)."""

from __future__ import annotations

import numpy as np

from ._arrays import Array, norm, unit
from .camera import optical_centre, project_points, projection_rays
from .lines import INNER, join

COINCIDENT_TOL = 1e-10


def fundamental_from_cameras(P: Array, Pp: Array) -> Array:
    """F with ``m'^T F m = 0``: ``F[a][b] = det[P[PAIRS[b]]; P'[PAIRS[a]]]`` (eq. 15).

    By Prop. 4 each 4x4 determinant is the inner product of a projection ray of P with one
    of P', so F = rays(P') W rays(P)^T. For P = P_1, P' = P_2 this is F_12.
    P, Pp : (..., 3, 4) -> (..., 3, 3).
    """
    out: Array = projection_rays(Pp) @ INNER @ np.swapaxes(projection_rays(P), -1, -2)
    return out


def epipoles_from_cameras(P: Array, Pp: Array) -> tuple[Array, Array]:
    """(e, e'): ``e_a = det[P[a]; P']`` = P C' and ``e'_a = det[P'[a]; P]`` = P' C (Prop. 14).

    For P = P_1, P' = P_2 these are e_12 (F e = 0) and e_21 (F^T e' = 0).
    """
    return project_points(P, optical_centre(Pp)), project_points(Pp, optical_centre(P))


def centres_coincide(P: Array, Pp: Array, tol: float = COINCIDENT_TOL) -> Array:
    """True where the optical centres coincide: their join vanishes relative to |C||C'|."""
    return points_coincide(optical_centre(P), optical_centre(Pp), tol)


def points_coincide(c: Array, cp: Array, tol: float = COINCIDENT_TOL) -> Array:
    """True where two points of P^3 coincide: their join vanishes relative to |c||c'|."""
    out: Array = norm(join(unit(c), unit(cp))) <= tol
    return out


def is_affine_form(F: Array, tol: float = 1e-12) -> Array:
    """Prop. 15: the top-left 2x2 block of F is zero for two affine cameras."""
    f = unit(F, 2)
    out: Array = np.max(np.abs(f[..., :2, :2]), axis=(-1, -2)) <= tol
    return out


def null_vectors(F: Array) -> tuple[Array, Array]:
    """Unit right and left null vectors of (..., 3, 3) matrices (last singular vectors)."""
    u, _, vt = np.linalg.svd(F)
    return vt[..., 2, :], u[..., :, 2]


def compatibility_residuals(F12: Array, F23: Array, F31: Array) -> Array:
    """The three constraints of eq. 17, on unit F's and unit epipoles, shape (..., 3).

    ``e23^T F12 e13``, ``e31^T F23 e21``, ``e12^T F31 e32`` with each epipole read off the null
    vectors of the F's: F_ab e_ab = 0 and F_ab^T e_ba = 0.
    """
    f12, f23, f31 = unit(F12, 2), unit(F23, 2), unit(F31, 2)
    e12, e21 = null_vectors(f12)
    e23, e32 = null_vectors(f23)
    e31, e13 = null_vectors(f31)

    def form(x: Array, f: Array, y: Array) -> Array:
        out: Array = np.einsum("...i,...ij,...j->...", x, f, y)
        return out

    out: Array = np.abs(np.stack([form(e23, f12, e13), form(e31, f23, e21),
                                  form(e12, f31, e32)], axis=-1))
    return out
