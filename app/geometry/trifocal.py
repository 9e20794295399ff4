"""Three cameras: the trifocal tensor and its uses (paper section 5; docs/conventions.md §1).

A tensor is a (..., 3, 3, 3) array with ``T[n][u][v]`` = entry (u, v) of the paper's G^(n+1).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from ._arrays import (
    ARRAYS,
    FLOATS,
    Array,
    Lanes,
    as_array,
    condition,
    cross,
    norm,
    unit,
    unit4_lanes,
    unit_lanes,
    unit_tensor_of_floats,
    validated_unit,
)
from ._kernels import SMALL, chunks
from .camera import optical_centre, validate_cameras
from .errors import InvalidInputError
from .two_view import (
    COINCIDENT_TOL,
    camera_lanes,
    camera_minors,
    centre_of_flat,
    conditioned_floats,
    fundamental_from_cameras,
    fundamental_lanes,
    images_of_centres,
    join_minors_flat,
    lapack_singular,
    points_coincide,
)

# (i, j, k), 0-based, for the tensor of each view (docs/conventions.md §1: cyclic orders).
VIEW_ORDERS: dict[int, tuple[int, int, int]] = {1: (0, 1, 2), 2: (1, 2, 0), 3: (2, 0, 1)}
COLLINEAR_TOL = 1e-10
EPIPOLE_KEYS = ("12", "13", "21", "23", "31", "32")
FUNDAMENTAL_KEYS = ("12", "13", "23")


def tensor_from_cameras(Pi: Array, Pj: Array, Pk: Array) -> Array:
    """``T[n][u][v] = det[P_i[PAIRS[n]]; P_j[u]; P_k[v]]`` (eq. 22), unnormalised.

    Each determinant is, by Prop. 4, the inner product of the n-th projection ray of P_i with
    the meet of the planes P_j[u] and P_k[v] (``_tensor_lanes``, over lanes: Python floats for
    one triple, arrays block by block for many). Shapes (..., 3, 4) -> (..., 3, 3, 3).
    """
    Ps = [np.asarray(P, dtype=np.float64) for P in (Pi, Pj, Pk)]
    batch = np.broadcast_shapes(*(P.shape[:-2] for P in Ps))
    m = math.prod(batch)
    flat = [np.broadcast_to(P, batch + (3, 4)).reshape((m, 12)) for P in Ps]
    out = np.empty((m, 27))
    if m < SMALL:   # one triple, and each of a few, as floats, as three_views does (one
        # triple: 33 us; as arrays of one item, where every lane operation is a numpy call:
        # 150-280 us)
        for i, (pi, pj, pk) in enumerate(zip(*(P.tolist() for P in flat), strict=True)):
            out[i] = _tensor_lanes(camera_minors(pi), pj, pk)
        return out.reshape(batch + (3, 3, 3))
    for start, stop in chunks(m):
        pi, pj, pk = (list(np.ascontiguousarray(P[start:stop].T)) for P in flat)
        out[start:stop] = np.array(_tensor_lanes(camera_minors(pi), pj, pk)).T
    return out.reshape(batch + (3, 3, 3))


def _tensor_lanes(mi: Sequence[Sequence[Any]], pj: Sequence[Any], pk: Sequence[Any]) -> list[Any]:
    """The 27 entries [n][u][v] of eq. 22 from the minors ``mi`` of P_i (``_camera_minors``)
    and the flat cameras pj, pk (12 lanes each).

    Written out (with a helper call per 4x4 determinant it took 1.15x the time, 69 against
    60 us back to back): T[n][u][v] = q . P_k[v] with q the point where the planes of the
    rows (a, b) = P_i[PAIRS[n]] and c = P_j[u] meet (the cofactors of det[a; b; c; x] along
    x, from the minors of a and b)."""
    rows_j = (pj[0:4], pj[4:8], pj[8:12])
    rows_k = (pk[0:4], pk[4:8], pk[8:12])
    q = [(m4 * c2 - m3 * c3 - m5 * c1, m1 * c3 - m2 * c2 + m5 * c0,
          m2 * c1 - m0 * c3 - m4 * c0, m0 * c2 - m1 * c1 + m3 * c0)
         for m0, m1, m2, m3, m4, m5 in mi for c0, c1, c2, c3 in rows_j]
    return [q0 * x0 + q1 * x1 + q2 * x2 + q3 * x3
            for q0, q1, q2, q3 in q for x0, x1, x2, x3 in rows_k]


def canonical_tensor(X: Array, e21: Array, Y: Array, e31: Array) -> Array:
    """Hartley's form (Prop. 16, sign of docs/conventions.md):
    ``T[n] = X[:, n] e31^T - e21 Y[:, n]^T``.

    This is eq. 22 for P1 = [I|0], P2 = [X|e21], P3 = [Y|e31]. X, Y (..., 3, 3); e (..., 3).
    """
    Xn = np.swapaxes(X, -1, -2)[..., :, :, None] * e31[..., None, None, :]
    Yn = e21[..., None, :, None] * np.swapaxes(Y, -1, -2)[..., :, None, :]
    out: Array = Xn - Yn
    return out


def pairs_coincide(C: Array) -> Array:
    """(..., 3) booleans for the pairs (1,2), (1,3), (2,3), from centres (..., 3, 4)."""
    return points_coincide(C[..., [0, 0, 1], :], C[..., [1, 2, 2], :])


def centres_collinear(P: Array, tol: float = COLLINEAR_TOL) -> Array:
    """True where the three optical centres lie on a line (rank of [C1 C2 C3] below 3)."""
    return _collinear(optical_centre(P), tol)


def _collinear(C: Array, tol: float = COLLINEAR_TOL) -> Array:
    return _collinear_unit(unit(C), tol)


def _collinear_unit(Cu: Array, tol: float = COLLINEAR_TOL) -> Array:
    """s3 <= tol s1 for the matrices (..., 3, 4) of three unit centres (LAPACK's)."""
    s = np.linalg.svd(Cu, compute_uv=False)
    out: Array = s[..., 2] <= tol * s[..., 0]
    return out


@dataclass(frozen=True)
class ThreeViews:
    """Tensor of one view and the two-view objects of a camera triple, each of unit norm."""

    tensor: Array                    # (..., 3, 3, 3)
    views: tuple[int, int, int]      # (i, j, k), 1-based
    epipoles: dict[str, Array]       # "ab": e_ab, image in view a of centre b, (..., 3)
    fundamentals: dict[str, Array]   # "ab": F_ab, m_b^T F_ab m_a = 0, (..., 3, 3)
    coincident: Array                # (..., 3) for the pairs (1,2), (1,3), (2,3)
    collinear: Array                 # (...)
    condition: Array                 # (..., 3) sigma_1/sigma_3 of each conditioned camera


def validate_camera_triples(cameras: Any, name: str = "cameras") -> tuple[Array, Array]:
    """Conditioned camera triples (..., 3, 3, 4) and their singular values (..., 3, 3)."""
    P = as_array(cameras, (3, 3, 4), name)
    return validate_cameras(P, name, with_singular_values=True)


def trifocal_from_cameras(cameras: Any, view: int = 1) -> ThreeViews:
    """The trifocal tensor of ``view`` (1, 2 or 3) and the epipolar geometry of three cameras.

    cameras : array_like, shape (..., 3, 3, 4): P_1, P_2, P_3. The tensor uses the order
    (i, j, k) = VIEW_ORDERS[view]. Every output is divided by its norm (a positive factor).

    One formula per quantity, ``_three_views_lanes``, over lanes: a request's one triple, and
    each triple of a batch of fewer than ``_arrays.SMALL``, as Python floats (inside the server
    a numpy call on a tiny array costs 2-3x its micro-benchmark time and plain Python about
    1.3x, bench/inflation_bench.py); a larger batch as arrays of ``_arrays.CHUNK`` items.
    LAPACK (np.linalg.svd) only where the closed forms leave the singular values or the
    collinearity to it. The same operations on floats and on arrays: a batch equals a loop
    bit for bit.
    """
    if view not in VIEW_ORDERS:
        raise InvalidInputError(f"view must be 1, 2 or 3; got {view!r}", field="view")
    i, j, k = VIEW_ORDERS[view]
    P = conditioned_floats(cameras, 3)              # a request's one triple, nested floats
    if P is not None:
        values, cond, coincident, collinear = _three_views_floats(P, view, cameras)
        return ThreeViews(
            tensor=values[:27].reshape(3, 3, 3), views=(i + 1, j + 1, k + 1),
            epipoles=dict(zip(EPIPOLE_KEYS, values[54:].reshape(6, 3), strict=True)),
            fundamentals=dict(zip(FUNDAMENTAL_KEYS, values[27:54].reshape(3, 3, 3),
                                  strict=True)),
            coincident=np.array(coincident), collinear=np.array(collinear),
            condition=np.array(cond))
    raw = as_array(cameras, (3, 3, 4), "cameras")
    batch = raw.shape[:-3]
    m = math.prod(batch)
    if m >= SMALL:
        return _three_views_arrays(raw, view)
    items = condition(raw.reshape((m, 3, 3, 4)), 2, "cameras", allow_zero=True)
    ones = [_three_views_floats(p, view, raw) for p in items.reshape((m, 3, 12)).tolist()]
    out = (np.array([x[0] for x in ones]) if m else np.empty((0, 72))).reshape(batch + (72,))
    return ThreeViews(
        tensor=out[..., :27].reshape(batch + (3, 3, 3)), views=(i + 1, j + 1, k + 1),
        epipoles={key: out[..., 54 + 3 * n:57 + 3 * n] for n, key in enumerate(EPIPOLE_KEYS)},
        fundamentals={key: out[..., 27 + 9 * n:36 + 9 * n].reshape(batch + (3, 3))
                      for n, key in enumerate(FUNDAMENTAL_KEYS)},
        coincident=np.array([x[2] for x in ones], dtype=bool).reshape(batch + (3,)),
        collinear=np.array([x[3] for x in ones], dtype=bool).reshape(batch),
        condition=np.array([x[1] for x in ones], dtype=np.float64).reshape(batch + (3,)))


def _three_views_floats(P: list[list[float]], view: int, cameras: Any
                        ) -> tuple[Array, list[float], list[bool], bool]:
    """``_three_views_lanes`` of one triple of conditioned flat cameras as Python floats: the
    72 values (the tensor, the F's, the epipoles), the condition numbers, the coincident
    pairs and the collinearity, LAPACK's where the closed forms leave them
    (``two_view.lapack_singular``, which refuses, naming it, a camera of ``cameras`` of rank
    < 3, and ``_collinear_where_undecided``)."""
    r = _three_views_lanes(P, view, FLOATS)
    sv = [c[2] for c in r.cameras]
    cond = [s1 / s3 for s1, _, s3, _ in sv]
    if not (sv[0][3] and sv[1][3] and sv[2][3]):
        s = lapack_singular(np.array(P).reshape(3, 3, 4), np.array([x[3] for x in sv]),
                            np.array([x[:3] for x in sv]), cameras, "cameras")
        cond = (s[:, 0] / s[:, 2]).tolist()
    collinear = False if r.not_collinear else bool(_collinear_where_undecided(
        np.array([False]), np.array(r.unit_centres).reshape(1, 3, 4))[0])
    return np.array(_values(r, FLOATS)), cond, r.coincident, collinear


def _values(r: _Lanes, lanes: Lanes) -> list[Any]:
    """The 72 lanes of the tensor, F_12, F_13, F_23 and the epipoles in EPIPOLE_KEYS' order
    (F_13 = F_31^T: swapping the two row pairs of eq. 15's determinant is even)."""
    f12, f23, f31 = lanes.members(r.fundamentals)
    f13 = [f31[i] for i in (0, 3, 6, 1, 4, 7, 2, 5, 8)]
    return [*r.tensor, *f12, *f13, *f23, *r.epipoles]


_CENTRE_PAIRS = ((0, 1), (0, 2), (1, 2))
_E_CAMERAS = tuple((int(key[0]) - 1, int(key[1]) - 1) for key in EPIPOLE_KEYS)
# the members of the (camera, row pair) minors for F_ab[x][y]: x of P_b's, y of P_a's


class _Lanes(NamedTuple):
    """The per-triple outputs of ``_three_views_lanes`` (groups: ``_arrays.Lanes``)."""

    tensor: list[Any]              # 27, unit
    fundamentals: Any              # a group of F_12, F_23, F_31, 9 each (row by row), unit
    epipoles: list[Any]            # 18: e_ab as EPIPOLE_KEYS, each unit
    cameras: Any                   # the group of ``two_view.camera_lanes`` of the 3 cameras
    unit_centres: list[Any]        # 12
    not_collinear: Any             # certainly not collinear (``_not_collinear``)
    coincident: list[Any]          # 3: the pairs (1, 2), (1, 3), (2, 3)


def _three_views_lanes(P: Any, view: int, lanes: Lanes) -> _Lanes:
    """The tensor (eq. 22), the F's (eq. 15), the epipoles e_ab = P_a C_b (Prop. 14), the
    cameras' singular values, the coincidence of the centres and the screen of their
    collinearity, over lanes, from the group P of three conditioned flat cameras (12
    components each: ``_arrays.Lanes``): what is computed for each camera, once for the
    group (``two_view.camera_lanes``), the rest from its members.

    F_ab[x][y] = det[P_a[PAIRS[y]]; P_b[PAIRS[x]]] by Laplace from the minors of the two row
    pairs; C_c the signed 3x3 minors of P_c (``two_view.centre_of_flat``); two centres
    coincide when the join of the unit centres has norm |a v b| = sin(angle) <=
    COINCIDENT_TOL."""
    i, j, k = VIEW_ORDERS[view]
    cams = lanes.each(camera_lanes, P)
    cam, p = lanes.members(cams), lanes.members(P)
    Cu = lanes.members(lanes.each(unit4_lanes, lanes.field(cams, 1)))
    T = unit_lanes(_tensor_lanes(cam[i][0], p[j], p[k]), lanes)
    # the pairs (c, c + 1) of the cameras taken cyclically, (1, 2), (2, 3), (3, 1): the
    # second of each from the group rotated by one
    minors = lanes.field(cams, 0)
    F = lanes.each(fundamental_lanes, minors, lanes.rotate(minors, 1))
    C = [c[1] for c in cam]
    E = images_of_centres(p, C, _E_CAMERAS, lanes)
    centres = [*Cu[0], *Cu[1], *Cu[2]]
    certain = _not_collinear(centres)
    # a pair whose unit centres have a join |a v b| = sin(angle) <= COINCIDENT_TOL makes the
    # smallest singular value of the matrix of the three unit centres at most
    # sin(angle) / sqrt(1 + cos(angle)^2) (about sin(angle) / sqrt(2) there), while its
    # largest is at least 1: such a triple is collinear (s3 <= COLLINEAR_TOL s1, with
    # COLLINEAR_TOL >= COINCIDENT_TOL) with a margin far beyond rounding, so none that is
    # certainly not collinear has a coincident pair, and the joins are needed only where some
    # lane is not certain (and are masked by it)
    coincident = [certain & False] * 3
    if not lanes.every(certain):
        joins = [join_minors_flat(Cu[a], 0, Cu[b], 0) for a, b in _CENTRE_PAIRS]
        coincident = [(lanes.sqrt(sum([x * x for x in jn])) <= COINCIDENT_TOL)
                      & (certain ^ True) for jn in joins]
    return _Lanes(tensor=T, fundamentals=F, epipoles=E, cameras=cams, unit_centres=centres,
                  not_collinear=certain, coincident=coincident)


def _three_views_arrays(raw: Array, view: int) -> ThreeViews:
    """``trifocal_from_cameras`` of a batch raw (..., 3, 3, 4) (finite): ``_three_views_lanes``
    over blocks of ``_arrays.CHUNK`` items, each camera conditioned as ``condition`` does."""
    batch = raw.shape[:-3]
    m = math.prod(batch)
    flat = raw.reshape((m, 3, 12))
    out = np.empty((m, 72))                         # the tensor, the F's, the epipoles
    sv, sv_ok = np.empty((m, 3, 3)), np.empty((m, 3), dtype=bool)
    certain, coincident = np.empty(m, dtype=bool), np.empty((m, 3), dtype=bool)
    Cu = np.empty((m, 12))
    for start, stop in chunks(m):
        cols = np.ascontiguousarray(flat[start:stop].transpose(2, 1, 0))   # [entry, camera, item]
        _, e = np.frexp(np.maximum.reduce(np.abs(cols), axis=0))   # as ``condition``
        cols = np.ldexp(cols, -e)
        with np.errstate(all="ignore"):             # the lanes that ``ok`` drops
            r = _three_views_lanes(list(cols), view, ARRAYS)
        out[start:stop] = np.array(_values(r, ARRAYS)).T
        singular = r.cameras[2]
        sv[start:stop] = np.array(singular[:3]).transpose(2, 1, 0)
        sv_ok[start:stop] = singular[3].T
        certain[start:stop] = r.not_collinear
        coincident[start:stop] = np.array(r.coincident).T
        Cu[start:stop] = np.array(r.unit_centres).T
    s = lapack_singular(raw.reshape((m * 3, 3, 4)), sv_ok.reshape(-1), sv.reshape((-1, 3)),
                        raw, "cameras").reshape((m, 3, 3))
    cond = s[..., 0] / s[..., 2]
    collinear = _collinear_where_undecided(certain, Cu.reshape((m, 3, 4)))
    i, j, k = VIEW_ORDERS[view]
    return ThreeViews(
        tensor=out[:, :27].reshape(batch + (3, 3, 3)), views=(i + 1, j + 1, k + 1),
        epipoles={key: out[:, 54 + 3 * n:57 + 3 * n].reshape(batch + (3,))
                  for n, key in enumerate(EPIPOLE_KEYS)},
        fundamentals={key: out[:, 27 + 9 * n:36 + 9 * n].reshape(batch + (3, 3))
                      for n, key in enumerate(FUNDAMENTAL_KEYS)},
        coincident=coincident.reshape(batch + (3,)), collinear=collinear.reshape(batch),
        condition=cond.reshape(batch + (3,)))


def _collinear_where_undecided(certain: Array, Cu: Array) -> Array:
    """The collinearity (m,) of the unit centres Cu (m, 3, 4): False where ``certain`` (not
    collinear, ``_not_collinear``), LAPACK's (``_collinear_unit``) elsewhere."""
    collinear = np.zeros(certain.shape, dtype=bool)
    undecided = np.flatnonzero(~certain)
    if undecided.size:
        collinear[undecided] = _collinear_unit(Cu[undecided])
    return collinear


# c0 = det(Cu Cu^T) of three unit centres above this makes them certainly not collinear
# (``_not_collinear``): sigma_3 / sigma_1 above 1e3 COLLINEAR_TOL
_NOT_COLLINEAR_C0 = 7.0 * (1e3 * COLLINEAR_TOL) ** 2


def _not_collinear(flat: Sequence[Any]) -> Any:
    """True when the three unit centres (the rows of a 3x4 matrix, 12 lanes) are certainly
    not collinear (``_collinear``: s3 <= COLLINEAR_TOL s1), with a margin beyond the error of
    either side; False when np.linalg.svd must decide.

    Of the squared singular values, l1 l2 <= (c2 / 2)^2 and l1 <= c2 = |Cu|_F^2 <= 3 (1 + 6u),
    so l3 / l1 = c0 / (l1^2 l2) >= 4 c0 / c2^3 >= 4 c0 / 27.000001 with c0 = l1 l2 l3, the sum
    of the squares of the four 3x3 minors. Above _NOT_COLLINEAR_C0 that makes s3 / s1 >
    1.01e3 COLLINEAR_TOL (given that c0 errs by less than 1e-8 relative there: its minors,
    of size at least 2.6e-7, err by less than 8u), and np.linalg.svd's s3, within 16u s1 of
    the exact one, far above COLLINEAR_TOL s1 too. (Each row of Cu has norm 1 within 2u, and
    a zero centre, which only a camera of rank < 3 has, gives c0 = 0: undecided.)"""
    w0, w1, w2, w3 = centre_of_flat(flat, join_minors_flat(flat, 0, flat, 4))
    return (w0 * w0 + w1 * w1) + (w2 * w2 + w3 * w3) > _NOT_COLLINEAR_C0


def validate_tensor(T: Any, name: str = "tensor") -> Array:
    """Check shape and finiteness, refuse the zero tensor; return T / ||T||_F."""
    one = unit_tensor_of_floats(T)              # a request's one tensor, as nested floats
    return one if one is not None else validated_unit(T, (3, 3, 3), name)


def validate_vectors(v: Any, name: str) -> Array:
    """Homogeneous 3-vectors (..., 3): finite, non-zero, returned with unit norm."""
    return validated_unit(v, (3,), name)


def bilinear(T: Array, lj: Array, lk: Array) -> Array:
    """``l_i = (l_j^T T[n] l_k)_n`` (eq. 21). T (..., 3, 3, 3), l (..., 3) -> (..., 3)."""
    out: Array = np.einsum("...nuv,...u,...v->...n", T, lj, lk)
    return out


def contract_point(T: Array, mi: Array) -> Array:
    """``sum_n m_i[n] T[n]``, shape (..., 3, 3)."""
    out: Array = np.einsum("...n,...nuv->...uv", mi, T)
    return out


def epipolar_transfer_points(P: Array, m1: Array, m2: Array) -> tuple[Array, Array]:
    """``m_3 = (F13 m_1) x (F23 m_2)`` (section 5.1) and the relative size of the product.

    Returns (m3 of unit norm or zero, |m3| / (|F13 m1| |F23 m2|)).
    """
    F13 = unit(fundamental_from_cameras(P[..., 0, :, :], P[..., 2, :, :]), 2)
    F23 = unit(fundamental_from_cameras(P[..., 1, :, :], P[..., 2, :, :]), 2)
    l1 = np.einsum("...ij,...j->...i", F13, m1)
    l2 = np.einsum("...ij,...j->...i", F23, m2)
    m3 = cross(unit(l1), unit(l2))
    return unit(m3), norm(m3)
