"""Two cameras (paper section 4, Props. 13-15; SPEC §1 naming of F_ab and e_ab)."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ._arrays import Array, condition, norm, unit
from .camera import (
    PAIRS,
    RANK_TOL,
    centre_index,
    optical_centre,
    project_points,
    projection_rays,
    validate_cameras,
)
from .lines import INNER, join, minor_index, minors_at, minors_index

COINCIDENT_TOL = 1e-10


def fundamental_from_cameras(P: Array, Pp: Array) -> Array:
    """F with ``m'^T F m = 0``: ``F[a][b] = det[P[PAIRS[b]]; P'[PAIRS[a]]]`` (eq. 15).

    By Prop. 4 each 4x4 determinant is the inner product of a projection ray of P with one
    of P', so F = rays(P') W rays(P)^T. For P = P_1, P' = P_2 this is F_12.
    P, Pp : (..., 3, 4) -> (..., 3, 3).
    """
    out: Array = projection_rays(Pp) @ INNER @ np.swapaxes(projection_rays(P), -1, -2)
    return out


class CameraPair(NamedTuple):
    """The two-view objects of camera pairs (..., 2, 3, 4), each of unit norm."""

    F: Array            # (..., 3, 3): F_12 (eq. 15)
    epipoles: Array     # (..., 2, 3): e_12 = P_1 C_2, e_21 = P_2 C_1 (Prop. 14)
    coincident: Array   # (...) the centres coincide (``centres_coincide``)
    singular: Array     # (..., 2, 3) singular values of each conditioned camera
    affine: Array       # (..., 2) Theta proportional to (0, 0, 0, 1) (``camera.is_affine``)


def _pair_index() -> Array:
    """Columns of ``minors_at`` for a flat camera pair (24,): the join minors of the row pairs
    of P_2 (3, 6), the meets of those of P_1 transposed (6, 3), and the matrices S of each
    camera (2, 4, 4) whose product with its third row is its centre (``camera.centre_index``)."""
    def pair(c: int, n: int, kind: str) -> list[tuple[int, int, int, int]]:
        a, b = PAIRS[n]
        return minor_index(12 * c + 4 * a, 12 * c + 4 * b, kind)

    left = [x for n in range(3) for x in pair(1, n, "join")]
    right = [pair(0, n, "meet")[t] for t in range(6) for n in range(3)]
    centres = [x for c in range(2) for x in centre_index(12 * c, 12 * c + 4)]
    return minors_index(np.array(left + right + centres).T)


_PAIR_INDEX = _pair_index()
_CENTRE_JOIN = minors_index(np.array(minor_index(0, 4, "join")).T)
# The flat outputs of camera_pairs, (45,): F (9), e_12, e_21 (3 each), the centres (4 each),
# the join of the centres (6), the focal planes Theta (4 each) and their first three
# coordinates (3 each): 10 items, whose norms np.add.reduceat over _PAIR_STARTS gives row by
# row (so that a batch equals a loop); _UNIT_OF spreads those of F, e_12, e_21 back.
_PAIR_STARTS = np.array([0, 9, 12, 15, 19, 23, 29, 33, 37, 40])
_UNIT_OF = np.array([0] * 9 + [1] * 3 + [2] * 3)
# Theta of each camera, then its first three coordinates, in the flat camera pair (24,).
_THETA = np.array([12 * c + 8 + x for c in range(2) for x in range(4)]
                  + [12 * c + 8 + x for c in range(2) for x in range(3)])
_TINY = float(np.finfo(np.float64).smallest_subnormal)
AFFINE_TOL = 1e-12


def camera_pairs(raw: Array, name: str = "cameras",
                 conditioned: Array | None = None) -> CameraPair:
    """F_12, e_12, e_21, the coincidence of the centres and the singular values of camera pairs
    raw (..., 2, 3, 4) (finite, as from ``as_array``), conditioned as ``validate_cameras`` does
    and refused by it when a camera has rank < 3.

    Made for a request's one pair: every 2x2 minor from one ``minors_at``, and the norms of
    the outputs, of the join of the centres and of the focal planes from one product. Equal,
    to rounding, to ``fundamental_from_cameras``, ``epipoles_from_cameras``,
    ``centres_coincide`` (|C1 v C2| / (|C1| |C2|), which is the join of the unit centres) and
    ``camera.is_affine`` on the conditioned cameras. ``conditioned`` is
    ``raw`` conditioned, when the caller has it (``as_conditioned``); the rank test reads the
    singular values in plain Python (the same IEEE comparisons).
    """
    batch = raw.shape[:-3]
    m = math.prod(batch)
    P = (condition(raw.reshape((m, 2, 3, 4)), 2, name, allow_zero=True)
         if conditioned is None else conditioned.reshape((m, 2, 3, 4)))
    flat = P.reshape((m, 24))
    M = minors_at(flat, _PAIR_INDEX)
    F = M[:, :18].reshape((m, 3, 6)) @ M[:, 18:36].reshape((m, 6, 3))       # eq. 15
    C = (P[:, :, 2:, :] @ M[:, 36:].reshape((m, 2, 4, 4))).reshape((m, 8))
    e = P @ C.reshape((m, 2, 4, 1))[:, ::-1]                                # Prop. 14
    out = np.concatenate([F.reshape((m, 9)), e.reshape((m, 6)), C,
                          minors_at(C, _CENTRE_JOIN), flat.take(_THETA, axis=1)], axis=1)
    size = np.sqrt(np.maximum(np.add.reduceat(out * out, _PAIR_STARTS, axis=1), _TINY))
    unit_out = out[:, :15] / size.take(_UNIT_OF, axis=1)               # zero items stay zero
    # the tests on the sizes, in plain Python (the same IEEE products and comparisons)
    sizes = size.tolist()
    coincident = np.array([x[5] <= COINCIDENT_TOL * x[3] * x[4] for x in sizes],
                          dtype=bool).reshape(batch)
    affine = np.array([(x[8] <= AFFINE_TOL * x[6], x[9] <= AFFINE_TOL * x[7]) for x in sizes],
                      dtype=bool).reshape(batch + (2,))
    s = np.linalg.svd(P, compute_uv=False)
    if any(x[2] <= RANK_TOL * x[0] for item in s.tolist() for x in item):
        validate_cameras(raw, name)                           # raises, naming the camera
    return CameraPair(F=unit_out[:, :9].reshape(batch + (3, 3)),
                      epipoles=unit_out[:, 9:].reshape(batch + (2, 3)),
                      coincident=coincident, singular=s.reshape(batch + (2, 3)), affine=affine)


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
