"""Two cameras (paper section 4, Props. 13-15; docs/conventions.md §1 naming of F_ab and e_ab)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

from ._arrays import (
    ARRAYS,
    FLOATS,
    SMALL,
    Array,
    Lanes,
    as_array,
    condition,
    norm,
    unit,
    unit_lanes,
)
from ._kernels import chunks
from ._singular import singular_values
from .camera import (
    RANK_TOL,
    projection_rays,
    validate_cameras,
)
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


class CameraPair(NamedTuple):
    """The two-view objects of camera pairs (..., 2, 3, 4), each of unit norm."""

    F: Array            # (..., 3, 3): F_12 (eq. 15)
    epipoles: Array     # (..., 2, 3): e_12 = P_1 C_2, e_21 = P_2 C_1 (Prop. 14)
    coincident: Array   # (...) the centres coincide (``points_coincide`` of the centres)
    singular: Array     # (..., 2, 3) singular values of each conditioned camera
    affine: Array       # (..., 2) Theta proportional to (0, 0, 0, 1) (``camera.is_affine``)


AFFINE_TOL = 1e-12


def camera_pairs(cameras: Any, name: str = "cameras") -> CameraPair:
    """F_12, e_12, e_21, the coincidence of the centres, the singular values and the
    affinity of camera pairs (..., 2, 3, 4), conditioned as ``validate_cameras`` does and
    refused by it when a camera has rank < 3 (naming it).

    One formula per quantity, ``_two_views_lanes``, over lanes (``_arrays.Lanes``): a
    request's one pair, and each pair of a batch of fewer than ``_arrays.SMALL``, as Python
    floats; a larger batch as arrays of ``_arrays.CHUNK`` items; LAPACK only where the closed
    forms leave the singular values to it (``lapack_singular``). A batch equals a loop bit for
    bit. Equal, to rounding, to ``fundamental_from_cameras``, the epipoles P C' and P' C
    (Prop. 14), ``points_coincide`` of the centres and ``camera.is_affine``.
    """
    P = conditioned_floats(cameras, 2)              # a request's one pair, nested floats
    if P is not None:
        values, sv, coincident, affine = _pair_of_floats(P, cameras, name)
        return CameraPair(F=values[:9].reshape(3, 3), epipoles=values[9:].reshape(2, 3),
                          coincident=np.array(coincident), singular=np.array(sv),
                          affine=np.array(affine))
    raw = as_array(cameras, (2, 3, 4), name)
    batch = raw.shape[:-3]
    m = math.prod(batch)
    if m >= SMALL:
        return _pairs_of_arrays(raw, name)
    items = condition(raw.reshape((m, 2, 3, 4)), 2, name, allow_zero=True)
    ones = [_pair_of_floats(p, raw, name) for p in items.reshape((m, 2, 12)).tolist()]
    out = np.array([x[0] for x in ones]) if m else np.empty((0, 15))
    return CameraPair(F=out[:, :9].reshape(batch + (3, 3)),
                      epipoles=out[:, 9:].reshape(batch + (2, 3)),
                      coincident=np.array([x[2] for x in ones], dtype=bool).reshape(batch),
                      singular=np.array([x[1] for x in ones], dtype=np.float64
                                        ).reshape(batch + (2, 3)),
                      affine=np.array([x[3] for x in ones], dtype=bool).reshape(batch + (2,)))


class _PairLanes(NamedTuple):
    values: list[Any]           # 15: F_12 (9), e_12, e_21, each unit
    cameras: Any                # the group (``_arrays.Lanes``) of ``camera_lanes`` of the two
    coincident: Any
    affine: list[Any]           # 2


def _two_views_lanes(P: Any, lanes: Lanes) -> _PairLanes:
    """F_12 (eq. 15), e_12 = P_1 C_2 and e_21 = P_2 C_1 (Prop. 14), the singular values, the
    coincidence of the centres (|C1 v C2| <= COINCIDENT_TOL |C1| |C2|) and the affinity of each
    camera (|Theta_123| <= AFFINE_TOL |Theta|), over lanes, from the group P of two conditioned
    flat cameras (12 components each: ``_arrays.Lanes``). F[a][b] = det[P_1[PAIRS[b]];
    P_2[PAIRS[a]]] by Laplace from the minors y of P_1's row pair and x of P_2's."""
    cams = lanes.each(camera_lanes, P)
    (c1, c2), (P1, P2) = lanes.members(cams), lanes.members(P)
    C1, C2 = c1[1], c2[1]
    values = fundamental_lanes(c1[0], c2[0], lanes) + images_of_centres(
        (P1, P2), (C1, C2), ((0, 1), (1, 0)), lanes)
    sqrt = lanes.sqrt
    j0, j1, j2, j3, j4, j5 = join_minors_flat(C1, 0, C2, 0)
    a0, a1, a2, a3 = C1
    b0, b1, b2, b3 = C2
    coincident = (sqrt((((j0 * j0 + j1 * j1) + j2 * j2) + (j3 * j3 + j4 * j4)) + j5 * j5)
                  <= COINCIDENT_TOL * sqrt(((a0 * a0 + a1 * a1) + a2 * a2) + a3 * a3)
                  * sqrt(((b0 * b0 + b1 * b1) + b2 * b2) + b3 * b3))
    affine = []
    for Q in (P1, P2):                            # Theta = Q[8:12]
        t0, t1, t2, t3 = Q[8], Q[9], Q[10], Q[11]
        t = (t0 * t0 + t1 * t1) + t2 * t2
        affine.append(sqrt(t) <= AFFINE_TOL * sqrt(t + t3 * t3))
    return _PairLanes(values=values, cameras=cams, coincident=coincident, affine=affine)


def _pair_of_floats(P: list[list[float]], cameras: Any, name: str
                    ) -> tuple[Array, list[list[float]], bool, list[bool]]:
    """``_two_views_lanes`` of one pair of conditioned flat cameras as Python floats: the 15
    values (F_12, e_12, e_21), the singular values (LAPACK's where the closed forms leave
    them: ``lapack_singular``, which refuses a camera of rank < 3), the coincidence and the
    affinity."""
    r = _two_views_lanes(P, FLOATS)
    sv = [list(c[2][:3]) for c in r.cameras]
    if not (r.cameras[0][2][3] and r.cameras[1][2][3]):
        sv = lapack_singular(np.array(P).reshape(2, 3, 4), np.array(
            [c[2][3] for c in r.cameras]), np.array(sv), cameras, name).tolist()
    return np.array(r.values), sv, r.coincident, r.affine


def _pairs_of_arrays(raw: Array, name: str) -> CameraPair:
    """``camera_pairs`` of a batch raw (..., 2, 3, 4) (finite): ``_two_views_lanes`` over
    blocks of ``_arrays.CHUNK`` items, each camera conditioned as ``condition`` does."""
    batch = raw.shape[:-3]
    m = math.prod(batch)
    flat = raw.reshape((m, 2, 12))
    out, sv = np.empty((m, 15)), np.empty((m, 2, 3))
    ok, affine = np.empty((m, 2), dtype=bool), np.empty((m, 2), dtype=bool)
    coincident = np.empty(m, dtype=bool)
    for start, stop in chunks(m):
        cols = np.ascontiguousarray(flat[start:stop].transpose(2, 1, 0))   # [entry, camera, item]
        _, e = np.frexp(np.maximum.reduce(np.abs(cols), axis=0))   # as ``condition``
        cols = np.ldexp(cols, -e)
        with np.errstate(all="ignore"):             # the lanes that ``ok`` drops
            r = _two_views_lanes(list(cols), ARRAYS)
        out[start:stop] = np.array(r.values).T
        singular = r.cameras[2]
        sv[start:stop] = np.array(singular[:3]).transpose(2, 1, 0)
        ok[start:stop] = singular[3].T
        coincident[start:stop] = r.coincident
        affine[start:stop] = np.array(r.affine).T
    sv = lapack_singular(raw.reshape((m * 2, 3, 4)), ok.reshape(-1), sv.reshape((-1, 3)),
                         raw, name)
    return CameraPair(F=out[:, :9].reshape(batch + (3, 3)),
                      epipoles=out[:, 9:].reshape(batch + (2, 3)),
                      coincident=coincident.reshape(batch), singular=sv.reshape(batch + (2, 3)),
                      affine=affine.reshape(batch + (2,)))


def lapack_singular(P: Array, ok: Array, values: Array, cameras: Any, name: str) -> Array:
    """The singular values (k, 3) of cameras P (k, 3, 4) (finite): ``values`` where ``ok``,
    np.linalg.svd's of P conditioned elsewhere (the one LAPACK fallback of the closed forms,
    ``_singular``), with the rank test there: ``validate_cameras(cameras, name)`` raises,
    naming the first camera of rank < 3."""
    values = np.array(values, dtype=np.float64)
    redo = np.flatnonzero(~ok)
    if redo.size:
        s = np.linalg.svd(condition(P[redo], 2, name, allow_zero=True), compute_uv=False)
        if bool(np.any(s[:, 2] <= RANK_TOL * s[:, 0])):
            validate_cameras(cameras, name)               # raises, naming the camera
        values[redo] = s
    return values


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


# --- the per-camera pieces over lanes (``_arrays.Lanes``) -----------------------------------

def camera_minors(p: Sequence[Any]) -> list[tuple[Any, ...]]:
    """The join minors (01, 02, 03, 12, 13, 23) of the row pairs PAIRS[n] = (1, 2), (2, 0),
    (0, 1) of a flat camera (12 lanes): ``join_minors_flat`` of each, written out."""
    a0, a1, a2, a3, b0, b1, b2, b3, c0, c1, c2, c3 = p
    return [(b0 * c1 - b1 * c0, b0 * c2 - b2 * c0, b0 * c3 - b3 * c0,
             b1 * c2 - b2 * c1, b1 * c3 - b3 * c1, b2 * c3 - b3 * c2),
            (c0 * a1 - c1 * a0, c0 * a2 - c2 * a0, c0 * a3 - c3 * a0,
             c1 * a2 - c2 * a1, c1 * a3 - c3 * a1, c2 * a3 - c3 * a2),
            (a0 * b1 - a1 * b0, a0 * b2 - a2 * b0, a0 * b3 - a3 * b0,
             a1 * b2 - a2 * b1, a1 * b3 - a3 * b1, a2 * b3 - a3 * b2)]


def camera_lanes(p: Sequence[Any], lanes: Lanes
                 ) -> tuple[list[tuple[Any, ...]], tuple[Any, ...], tuple[Any, ...]]:
    """Of one flat camera p (12 lanes, conditioned): the join minors of its row pairs
    (``camera_minors``, three sextuples), its centre (``centre_of_flat``, 4) and its
    singular values with their mask (``_singular.singular_values``: s1, s2, s3, ok)."""
    minors = camera_minors(p)
    centre = centre_of_flat(p, minors[2])                       # PAIRS[2] = (0, 1)
    return minors, centre, singular_values(p, minors, centre, lanes)


def images_of_centres(P: Sequence[Sequence[Any]], C: Sequence[Sequence[Any]],
                      pairs: Sequence[tuple[int, int]], lanes: Lanes) -> list[Any]:
    """P_a C_b / |P_a C_b| for each (a, b) of ``pairs``, flat cameras P and centres C
    (lanes), the squares summed as ``unit3_lanes`` sums them."""
    out: list[Any] = []
    sqrt = lanes.sqrt
    for a, b in pairs:
        p0, p1, p2, p3, p4, p5, p6, p7, p8, p9, p10, p11 = P[a]
        w0, w1, w2, w3 = C[b]
        x = p0 * w0 + p1 * w1 + p2 * w2 + p3 * w3
        y = p4 * w0 + p5 * w1 + p6 * w2 + p7 * w3
        z = p8 * w0 + p9 * w1 + p10 * w2 + p11 * w3
        n = sqrt((x * x + y * y) + z * z)
        n = n + (n == 0.0)
        out += (x / n, y / n, z / n)
    return out


def fundamental_lanes(a: Sequence[Any], b: Sequence[Any], lanes: Lanes) -> list[Any]:
    """F_ab / |F_ab|, F_ab[x][y] = det[P_a[PAIRS[y]]; P_b[PAIRS[x]]] (eq. 15) by Laplace from
    the join minors of the row pairs of P_a and of P_b (a and b, ``camera_minors``), each
    entry y0 x5 - y1 x4 + y2 x3 + y3 x2 - y4 x1 + y5 x0 of the minors y of P_a's row pair y
    and x of P_b's row pair x, written out (as a comprehension over the row pairs, 1.5x the
    time on floats)."""
    (a0, a1, a2, a3, a4, a5), (a6, a7, a8, a9, a10, a11), (a12, a13, a14, a15, a16, a17) = a
    (b0, b1, b2, b3, b4, b5), (b6, b7, b8, b9, b10, b11), (b12, b13, b14, b15, b16, b17) = b
    return unit_lanes([
        a0 * b5 - a1 * b4 + a2 * b3 + a3 * b2 - a4 * b1 + a5 * b0,
        a6 * b5 - a7 * b4 + a8 * b3 + a9 * b2 - a10 * b1 + a11 * b0,
        a12 * b5 - a13 * b4 + a14 * b3 + a15 * b2 - a16 * b1 + a17 * b0,
        a0 * b11 - a1 * b10 + a2 * b9 + a3 * b8 - a4 * b7 + a5 * b6,
        a6 * b11 - a7 * b10 + a8 * b9 + a9 * b8 - a10 * b7 + a11 * b6,
        a12 * b11 - a13 * b10 + a14 * b9 + a15 * b8 - a16 * b7 + a17 * b6,
        a0 * b17 - a1 * b16 + a2 * b15 + a3 * b14 - a4 * b13 + a5 * b12,
        a6 * b17 - a7 * b16 + a8 * b15 + a9 * b14 - a10 * b13 + a11 * b12,
        a12 * b17 - a13 * b16 + a14 * b15 + a15 * b14 - a16 * b13 + a17 * b12], lanes)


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
