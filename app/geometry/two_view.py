"""Two cameras (paper section 4, Props. 13-15; docs/conventions.md §1 naming of F_ab and e_ab)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

from ._arrays import FLOATS, Array, condition, norm, unit
from ._singular import singular_values
from .camera import (
    PAIRS,
    RANK_TOL,
    centre_index,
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
    coincident: Array   # (...) the centres coincide (``points_coincide`` of the centres)
    singular: Array     # (..., 2, 3) singular values of each conditioned camera
    affine: Array       # (..., 2) Theta proportional to (0, 0, 0, 1) (``camera.is_affine``)


def _pair_columns() -> Array:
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


_PAIR_COLUMNS = _pair_columns()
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
SMALLEST_SUBNORMAL = float(np.finfo(np.float64).smallest_subnormal)
AFFINE_TOL = 1e-12


def camera_pairs(raw: Array, name: str = "cameras",
                 conditioned: Array | None = None) -> CameraPair:
    """F_12, e_12, e_21, the coincidence of the centres and the singular values of camera pairs
    raw (..., 2, 3, 4) (finite, as from ``as_array``), conditioned as ``validate_cameras`` does
    and refused by it when a camera has rank < 3.

    Made for a request's one pair: every 2x2 minor from one ``minors_at``, and the norms of
    the outputs, of the join of the centres and of the focal planes from one product. Equal,
    to rounding, to ``fundamental_from_cameras``, the epipoles P C' and P' C (Prop. 14),
    ``points_coincide`` of the centres (|C1 v C2| / (|C1| |C2|), the join of the unit centres) and
    ``camera.is_affine`` on the conditioned cameras. ``conditioned`` is
    ``raw`` conditioned, when the caller has it (``as_conditioned``); the rank test reads the
    singular values in plain Python (the same IEEE comparisons).
    """
    batch = raw.shape[:-3]
    m = math.prod(batch)
    P = (condition(raw.reshape((m, 2, 3, 4)), 2, name, allow_zero=True)
         if conditioned is None else conditioned.reshape((m, 2, 3, 4)))
    flat = P.reshape((m, 24))
    M = minors_at(flat, _PAIR_COLUMNS)
    F = M[:, :18].reshape((m, 3, 6)) @ M[:, 18:36].reshape((m, 6, 3))       # eq. 15
    C = (P[:, :, 2:, :] @ M[:, 36:].reshape((m, 2, 4, 4))).reshape((m, 8))
    e = P @ C.reshape((m, 2, 4, 1))[:, ::-1]                                # Prop. 14
    out = np.concatenate([F.reshape((m, 9)), e.reshape((m, 6)), C,
                          minors_at(C, _CENTRE_JOIN), flat.take(_THETA, axis=1)], axis=1)
    size = np.sqrt(np.maximum(np.add.reduceat(out * out, _PAIR_STARTS, axis=1), SMALLEST_SUBNORMAL))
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


def points_coincide(c: Array, cp: Array, tol: float = COINCIDENT_TOL) -> Array:
    """True where two points of P^3 coincide: their join vanishes relative to |c||c'|."""
    out: Array = norm(join(unit(c), unit(cp))) <= tol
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


# --- one pair in plain Python ----------------------------------------------------------------
# Inside the server a numpy call on a tiny array costs 2-3x its micro-benchmark time, plain
# Python arithmetic about 1.3x (bench/inflation_bench.py); a request's one pair is some 400
# multiplications, so it is computed here on Python floats, the singular values too
# (``_singular``) but where np.linalg.svd's might differ. Equal to camera_pairs to rounding
# (tests/geometry/test_two_view_scalar.py).

PAIR_OFFSETS = tuple((4 * a, 4 * b) for a, b in PAIRS)   # PAIRS as row offsets in a flat camera


def join_minors_flat(p: Sequence[Any], i: int, q: Sequence[Any], j: int) -> tuple[Any, ...]:
    """The join minors (01, 02, 03, 12, 13, 23) of the row at offset i of the flat camera p
    and the row at offset j of q (lanes: ``_arrays.Lanes``)."""
    a0, a1, a2, a3 = p[i:i + 4]
    b0, b1, b2, b3 = q[j:j + 4]
    return (a0 * b1 - a1 * b0, a0 * b2 - a2 * b0, a0 * b3 - a3 * b0,
            a1 * b2 - a2 * b1, a1 * b3 - a3 * b1, a2 * b3 - a3 * b2)


def centre_of_flat(p: Sequence[Any], s: tuple[Any, ...]) -> tuple[Any, Any, Any, Any]:
    """The signed 3x3 minors of a flat camera p (lanes) from the minors s of its first two
    rows: P C = 0, the optical centre (Prop. 7)."""
    r0, r1, r2, r3 = p[8:12]
    return (r1 * s[5] - r2 * s[4] + r3 * s[3], r2 * s[2] - r0 * s[5] - r3 * s[1],
            r0 * s[4] - r1 * s[2] + r3 * s[0], r1 * s[1] - r0 * s[3] - r2 * s[0])


def image_of_flat(p: Sequence[Any], c: tuple[Any, ...]) -> list[Any]:
    """P c for a flat camera p (lanes)."""
    c0, c1, c2, c3 = c
    return [p[k] * c0 + p[k + 1] * c1 + p[k + 2] * c2 + p[k + 3] * c3 for k in (0, 4, 8)]


def conditioned_floats(cameras: object, count: int) -> list[list[float]] | None:
    """``count`` cameras as flat lists of 12 Python floats, each scaled by the power of two
    ``condition`` uses, when ``cameras`` is a nested list of count x 3 x 4 finite floats;
    None for anything else (or a sum that overflows: the array path then decides)."""
    if type(cameras) is not list or len(cameras) != count:
        return None
    out = []
    for P in cameras:
        if type(P) is not list or len(P) != 3:
            return None
        r0, r1, r2 = P
        if not (type(r0) is list and type(r1) is list and type(r2) is list
                and len(r0) == len(r1) == len(r2) == 4):
            return None
        flat = r0 + r1 + r2
        if set(map(type, flat)) != {float} or not math.isfinite(sum(flat)):
            return None                   # a NaN or inf makes the sum so
        e = math.frexp(max(map(abs, flat)))[1]
        # x * 2^-e is ldexp(x, -e), both correctly rounded, where 2^-e is a float (not for a
        # largest entry below 2^-1000)
        s = math.ldexp(1.0, -e) if e > -1000 else 0.0
        out.append([x * s for x in flat] if s else [math.ldexp(x, -e) for x in flat])
    return out


def size_or_one(v: Any) -> float:
    """|v|, or 1 for zero (so that zero stays zero, as in ``camera_pairs``)."""
    return math.hypot(*v) or 1.0


def camera_pair_scalar(cameras: object) -> CameraPair | None:
    """``camera_pairs`` of one pair given as nested Python floats (a request's body), in plain
    Python (np.linalg.svd only where ``_singular.singular_values`` leaves the singular values
    to it); None when ``cameras`` is anything else, or when a camera has rank < 3
    (``camera_pairs`` then raises, naming it)."""
    P = conditioned_floats(cameras, 2)
    if P is None:
        return None
    P1, P2 = P
    m1 = [join_minors_flat(P1, i, P1, j) for i, j in PAIR_OFFSETS]   # rows of P_1 but n
    m2 = [join_minors_flat(P2, i, P2, j) for i, j in PAIR_OFFSETS]
    C1, C2 = centre_of_flat(P1, m1[2]), centre_of_flat(P2, m2[2])              # PAIRS[2] = (0, 1)
    fast = [singular_values(P1, m1, C1, FLOATS), singular_values(P2, m2, C2, FLOATS)]
    sv: list[Any] = ([s[:3] for s in fast] if fast[0][3] and fast[1][3]  # else LAPACK's
                     else np.linalg.svd(np.array(P).reshape(2, 3, 4), compute_uv=False).tolist())
    if any(x[2] <= RANK_TOL * x[0] for x in sv):
        return None
    # F[a][b] = det[P_1[PAIRS[b]]; P_2[PAIRS[a]]] (eq. 15), by Laplace from the minors y of
    # P_1's row pair and x of P_2's
    F = [y0 * x5 - y1 * x4 + y2 * x3 + y3 * x2 - y4 * x1 + y5 * x0
         for x0, x1, x2, x3, x4, x5 in m2 for y0, y1, y2, y3, y4, y5 in m1]
    e12, e21 = image_of_flat(P1, C2), image_of_flat(P2, C1)                  # Prop. 14
    join = join_minors_flat([*C1, *C2], 0, [*C1, *C2], 4)
    coincident = math.hypot(*join) <= COINCIDENT_TOL * math.hypot(*C1) * math.hypot(*C2)
    affine = [math.hypot(*Q[8:11]) <= AFFINE_TOL * math.hypot(*Q[8:12]) for Q in P]
    f, a, b = size_or_one(F), size_or_one(e12), size_or_one(e21)
    values = np.array([x / f for x in F] + [x / a for x in e12] + [x / b for x in e21])
    return CameraPair(F=values[:9].reshape(3, 3), epipoles=values[9:].reshape(2, 3),
                      coincident=np.array(coincident), singular=np.array(sv),
                      affine=np.array(affine))
