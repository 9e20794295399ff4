"""Three cameras: the trifocal tensor and its uses (paper section 5; docs/conventions.md §1).

A tensor is a (..., 3, 3, 3) array with ``T[n][u][v]`` = entry (u, v) of the paper's G^(n+1).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from . import _kernels as _k
from ._arrays import (
    Array,
    as_array,
    as_conditioned,
    condition,
    cross,
    norm,
    unit,
    unit_tensor_of_floats,
    validated_unit,
)
from ._singular import singular_values
from .camera import (
    PAIRS,
    RANK_TOL,
    centre_index,
    optical_centre,
    projection_rays,
    validate_cameras,
)
from .errors import InvalidInputError, RankDeficientCameraError
from .lines import INNER, meet, minor_index, minors_at, minors_index
from .two_view import (
    COINCIDENT_TOL,
    PAIR_OFFSETS,
    SMALLEST_SUBNORMAL,
    centre_of_flat,
    conditioned_floats,
    fundamental_from_cameras,
    join_minors_flat,
    points_coincide,
    size_or_one,
)

# (i, j, k), 0-based, for the tensor of each view (docs/conventions.md §1: cyclic orders).
VIEW_ORDERS: dict[int, tuple[int, int, int]] = {1: (0, 1, 2), 2: (1, 2, 0), 3: (2, 0, 1)}
COLLINEAR_TOL = 1e-10
EPIPOLE_KEYS = ("12", "13", "21", "23", "31", "32")
FUNDAMENTAL_KEYS = ("12", "13", "23")


def tensor_from_cameras(Pi: Array, Pj: Array, Pk: Array) -> Array:
    """``T[n][u][v] = det[P_i[PAIRS[n]]; P_j[u]; P_k[v]]`` (eq. 22), unnormalised.

    Each determinant is, by Prop. 4, the inner product of the n-th projection ray of P_i with
    the meet of the planes P_j[u] and P_k[v]. Shapes (..., 3, 4) -> (..., 3, 3, 3).
    """
    Pi, Pj, Pk = np.asarray(Pi), np.asarray(Pj), np.asarray(Pk)
    if max(Pi.size, Pj.size, Pk.size) < 12 * _k.SMALL:
        rays = projection_rays(Pi) @ INNER
        lines = meet(Pj[..., :, None, :], Pk[..., None, :, :])
        small: Array = np.einsum("...na,...uva->...nuv", rays, lines)
        return small
    Pi, Pj, Pk = (P.astype(np.float64, copy=False) for P in (Pi, Pj, Pk))
    batch = np.broadcast_shapes(Pi.shape[:-2], Pj.shape[:-2], Pk.shape[:-2])
    m = math.prod(batch)
    flat = [np.broadcast_to(P, batch + (3, 4)).reshape((m, 3, 4)) for P in (Pi, Pj, Pk)]
    out = np.empty((m, 3, 3, 3))
    for start, stop in _k.chunks(m):
        blocks = [_k.to_cm(P, start, stop, (3, 4)) for P in flat]
        _k.from_cm(out, start, _k.tensor_block(*blocks))
    return out.reshape(batch + (3, 3, 3))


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
    s = np.linalg.svd(unit(C), compute_uv=False)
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
    """
    if view not in VIEW_ORDERS:
        raise InvalidInputError(f"view must be 1, 2 or 3; got {view!r}", field="view")
    one = _three_views_scalar(cameras, view)         # a request's one triple, nested floats
    if one is not None:
        return one
    raw, P = as_conditioned(cameras, (3, 3, 4), "cameras", _k.SMALL)
    if math.prod(raw.shape[:-3]) >= _k.SMALL:
        return _three_views_blocks(raw, view)
    return _three_views_small(raw, view, P)


def _camera_rows(c: int, u: int) -> int:
    """Position of row u of camera c in a flat camera triple (36,)."""
    return 12 * c + 4 * u


_PAIR_CAMERAS = tuple((int(key[0]) - 1, int(key[1]) - 1) for key in FUNDAMENTAL_KEYS)


def _triple_index(view: int) -> Array:
    """Columns (a, b, c, d) of ``minors_at`` for a flat camera triple, in three blocks: the
    left factors (4, 3, 6), the join minors of the row pairs of P_i and, for each F_ab, of P_b;
    the right factors (4, 6, 9), the meets of the P_j[u] with the P_k[v] and, for each F_ab,
    those of the row pairs of P_a padded with six zero columns, so that one product gives T
    (eq. 22) and the F_ab (eq. 15) as (4, 3, 9); and the matrices S of each camera (3, 4, 4)
    whose product with its third row is its centre (``camera.centre_index``)."""
    i, j, k = VIEW_ORDERS[view]

    def pair(c: int, n: int, kind: str) -> list[tuple[int, int, int, int]]:
        a, b = PAIRS[n]
        return minor_index(_camera_rows(c, a), _camera_rows(c, b), kind)

    rays_i = [x for n in range(3) for x in pair(i, n, "join")]
    lines = [minor_index(_camera_rows(j, u), _camera_rows(k, v), "meet")[t]
             for t in range(6) for u in range(3) for v in range(3)]
    f_left = [x for _, b in _PAIR_CAMERAS for n in range(3) for x in pair(b, n, "join")]
    zero = (0, 0, 0, 0)                                  # x[0] x[0] - x[0] x[0] = 0 exactly
    f_right = [pair(a, n, "meet")[t] if n < 3 else zero for a, _ in _PAIR_CAMERAS
               for t in range(6) for n in range(9)]
    centres = [x for c in range(3) for x in centre_index(_camera_rows(c, 0),
                                                         _camera_rows(c, 1))]
    return minors_index(np.array(rays_i + f_left + lines + f_right + centres).T)


_TRIPLE_INDEX = {view: _triple_index(view) for view in VIEW_ORDERS}
# The pairs (1, 2), (1, 3), (2, 3) of centres, and the joins of their unit centres from the
# flat (12,).
_CENTRE_PAIRS = ((0, 1), (0, 2), (1, 2))
_CENTRE_JOINS = minors_index(np.array([x for a, b in _CENTRE_PAIRS
                                      for x in minor_index(4 * a, 4 * b, "join")]).T)
# The products of _three_views_small, (147,): the tensor (27), F_12, F_13, F_23 (27 each, as
# (3, 9) with six zero columns), the images P_a C_b as [a][b] (3 each) and the centres (4
# each): 16 items, whose norms np.add.reduceat over _STARTS gives (row by row, so a batch
# equals a loop). _KEEP picks the (93,) outputs without the zero columns, the tensor, the
# F's (9 each), the images and the centres, and _ITEM_OF spreads the norms over them.
_STARTS = np.array([0, 27, 54, 81] + list(range(108, 135, 3)) + list(range(135, 147, 4)))
_KEEP = np.array(list(range(27)) + [27 + 9 * r + v for r in range(9) for v in range(3)]
                 + list(range(108, 147)))
_ITEM_OF = np.searchsorted(_STARTS, _KEEP, side="right") - 1
_CENTRES_AT = 81
_IMAGE_OF = {key: 3 * int(key[0]) + int(key[1]) - 4 for key in EPIPOLE_KEYS}
# Rank tests on the singular values of the three cameras and of the matrix of unit centres.
_SVD_TOL_LIST = (RANK_TOL, RANK_TOL, RANK_TOL, COLLINEAR_TOL)
# _three_views_small joins the centres only in collinear triples, which needs COINCIDENT_TOL
# <= COLLINEAR_TOL (see there; a test holds it).


def _three_views_small(raw: Array, view: int, conditioned: Array | None = None) -> ThreeViews:
    """trifocal_from_cameras below ``_k.SMALL`` triples (a request's one), in few numpy calls:
    every 2x2 minor that the tensor, the F's and the centres need from one ``minors_at``, every
    output normalised in one pass over its segments, one np.linalg.svd for the cameras and the
    matrices of unit centres (collinearity). The same conditioning and tests as the definitions
    it stands for (``tensor_from_cameras``, ``fundamental_from_cameras``, ``optical_centre``,
    ``pairs_coincide``, ``_collinear``), equal to them to rounding; every item is computed by
    the same operations whatever the batch, so a batch equals a loop exactly. ``conditioned``
    is ``raw`` conditioned, when the caller has it (``as_conditioned``).

    The centres are joined (the coincidence test) only when a triple is collinear: a pair
    whose unit centres have a join |a v b| = sin(angle) <= COINCIDENT_TOL makes the smallest
    singular value of the matrix of the three unit centres at most
    sin(angle) / sqrt(1 + cos(angle)^2) (about sin(angle) / sqrt(2) there), while its largest
    is at least 1, so the triple is collinear (s3 <= COLLINEAR_TOL s1, with COLLINEAR_TOL >=
    COINCIDENT_TOL) with a margin far beyond rounding; a triple that is not has no coincident
    pair. The rank flags and the condition numbers of a single triple are read in plain
    Python from the singular values (the same IEEE comparisons and quotients)."""
    batch = raw.shape[:-3]
    m = math.prod(batch)
    P = (condition(raw.reshape((m, 3, 3, 4)), 2, "cameras", allow_zero=True)
         if conditioned is None else conditioned.reshape((m, 3, 3, 4)))
    M = minors_at(P.reshape((m, 36)), _TRIPLE_INDEX[view])
    TF = M[:, :72].reshape((m, 4, 3, 6)) @ M[:, 72:288].reshape((m, 4, 6, 9))  # eqs. 22, 15
    C = P[:, :, 2:, :] @ M[:, 288:].reshape((m, 3, 4, 4))                # (m, 3, 1, 4)
    E = C.reshape((m, 1, 3, 4)) @ P.mT                                  # [m, a, b]: P_a C_b
    out = np.concatenate([TF.reshape((m, 108)), E.reshape((m, 27)), C.reshape((m, 12))],
                         axis=1)
    size = np.sqrt(np.maximum(np.add.reduceat(out * out, _STARTS, axis=1), SMALLEST_SUBNORMAL))
    out = out.take(_KEEP, axis=1) / size.take(_ITEM_OF, axis=1)         # zero items stay zero
    Cu = out[:, _CENTRES_AT:]
    s = np.linalg.svd(np.concatenate([P, Cu.reshape((m, 1, 3, 4))], axis=1),
                      compute_uv=False).tolist()
    # [item][camera 1, 2, 3, centres]: s3 <= tol * s1, and sigma_1 / sigma_3 of each camera
    below = [[x[2] <= tol * x[0] for x, tol in zip(item, _SVD_TOL_LIST, strict=True)]
             for item in s]
    if any(b[0] or b[1] or b[2] for b in below):
        validate_cameras(raw, "cameras")                      # raises, naming the camera
    collinear = [b[3] for b in below]
    if any(collinear):
        joins = minors_at(Cu, _CENTRE_JOINS).reshape((m, 3, 6))
        coincident = (norm(joins) <= COINCIDENT_TOL).reshape(batch + (3,))
    else:
        coincident = np.zeros(batch + (3,), dtype=bool)
    i, j, k = VIEW_ORDERS[view]
    images = _side_by_side(out[:, 54:81], batch, 9, (3,))     # P_a C_b, [a][b] with b fastest
    Fs = _side_by_side(out[:, 27:54], batch, 3, (3, 3))
    cond = [[x[0] / x[2] for x in item[:3]] for item in s]
    return ThreeViews(
        tensor=np.ascontiguousarray(out[:, :27]).reshape(batch + (3, 3, 3)),
        views=(i + 1, j + 1, k + 1),
        epipoles={key: images[at] for key, at in _IMAGE_OF.items()},
        fundamentals=dict(zip(FUNDAMENTAL_KEYS, Fs, strict=True)),
        coincident=coincident,
        collinear=(np.array(collinear[0]) if not batch
                   else np.array(collinear, dtype=bool).reshape(batch)),
        condition=(np.array(cond[0]) if not batch
                   else np.array(cond, dtype=np.float64).reshape(batch + (3,))))


_E_CAMERAS = tuple((int(key[0]) - 1, int(key[1]) - 1) for key in EPIPOLE_KEYS)


# c0 = det(Cu Cu^T) of three unit centres above this makes them certainly not collinear
# (``_not_collinear``): sigma_3 / sigma_1 above 1e3 COLLINEAR_TOL
_NOT_COLLINEAR_C0 = 7.0 * (1e3 * COLLINEAR_TOL) ** 2


def _not_collinear(Cu: list[list[float]]) -> bool:
    """True when the three unit centres Cu (rows of a 3x4 matrix) are certainly not collinear
    (``_collinear``: s3 <= COLLINEAR_TOL s1), with a margin beyond the error of either side;
    False when np.linalg.svd must decide.

    Of the squared singular values, l1 l2 <= (c2 / 2)^2 and l1 <= c2 = |Cu|_F^2 <= 3 (1 + 6u),
    so l3 / l1 = c0 / (l1^2 l2) >= 4 c0 / c2^3 >= 4 c0 / 27.000001 with c0 = l1 l2 l3, the sum
    of the squares of the four 3x3 minors. Above _NOT_COLLINEAR_C0 that makes s3 / s1 >
    1.01e3 COLLINEAR_TOL (given that c0 errs by less than 1e-8 relative there: its minors,
    of size at least 2.6e-7, err by less than 8u), and np.linalg.svd's s3, within 16u s1 of
    the exact one, far above COLLINEAR_TOL s1 too."""
    flat = Cu[0] + Cu[1] + Cu[2]
    w0, w1, w2, w3 = centre_of_flat(flat, join_minors_flat(flat, 0, flat, 4))
    return (w0 * w0 + w1 * w1) + (w2 * w2 + w3 * w3) > _NOT_COLLINEAR_C0


def _three_views_scalar(cameras: object, view: int) -> ThreeViews | None:
    """``_three_views_small`` of one triple given as nested Python floats (a request's body),
    in plain Python, the singular values too but where np.linalg.svd's might differ
    (``_singular.singular_values``, ``_not_collinear``; then one np.linalg.svd, the cameras'
    and the unit centres'): inside the server a numpy call on a tiny array costs 2-3x its
    micro-benchmark time and plain Python about 1.3x (bench/inflation_bench.py). None for
    anything else, or when a camera has rank < 3 (the array path then raises, naming it).
    The same formulas, conditioning and tests; equal to the array path to rounding
    (tests/geometry/test_three_views_scalar.py).

    Written out (with a helper call per 4x4 determinant it took 1.15x the time, 69 against
    60 us back to back): T[n][u][v] = q . P_k[v] with q the point where the planes of the
    rows (a, b) = P_i[PAIRS[n]] and c = P_j[u] meet (the cofactors of det[a; b; c; x] along
    x, from the minors of a and b, as ``_kernels.tensor_block``), and F_ab[x][y] =
    det[P_a[PAIRS[y]]; P_b[PAIRS[x]]] by Laplace from the minors of the two row pairs."""
    P = conditioned_floats(cameras, 3)
    if P is None:
        return None
    i, j, k = VIEW_ORDERS[view]
    m = [[join_minors_flat(Q, a, Q, b) for a, b in PAIR_OFFSETS] for Q in P]   # rows of P_c but n
    C = [centre_of_flat(Q, mq[2]) for Q, mq in zip(P, m, strict=True)]    # PAIRS[2] = (0, 1)
    Cu = [[x / size_or_one(c) for x in c] for c in C]
    fast = [singular_values(Q, mq, c) for Q, mq, c in zip(P, m, C, strict=True)]
    if None not in fast and _not_collinear(Cu):
        sv: list[Any] = fast
        collinear = False
    else:                                     # LAPACK's, as _three_views_small has them
        sv = np.linalg.svd(np.array(P + [[x for c in Cu for x in c]]).reshape(4, 3, 4),
                           compute_uv=False).tolist()
        collinear = sv[3][2] <= COLLINEAR_TOL * sv[3][0]
    if any(x[2] <= RANK_TOL * x[0] for x in sv[:3]):
        return None
    Pj, Pk = P[j], P[k]
    rows_j = (Pj[0:4], Pj[4:8], Pj[8:12])
    rows_k = (Pk[0:4], Pk[4:8], Pk[8:12])
    q = [(m4 * c2 - m3 * c3 - m5 * c1, m1 * c3 - m2 * c2 + m5 * c0,
          m2 * c1 - m0 * c3 - m4 * c0, m0 * c2 - m1 * c1 + m3 * c0)
         for m0, m1, m2, m3, m4, m5 in m[i] for c0, c1, c2, c3 in rows_j]
    T = [q0 * x0 + q1 * x1 + q2 * x2 + q3 * x3
         for q0, q1, q2, q3 in q for x0, x1, x2, x3 in rows_k]                     # eq. 22
    # F_ab[x][y] (eq. 15, fundamental_from_cameras), by Laplace from the minors y, x
    F = [[y0 * x5 - y1 * x4 + y2 * x3 + y3 * x2 - y4 * x1 + y5 * x0
          for x0, x1, x2, x3, x4, x5 in m[b] for y0, y1, y2, y3, y4, y5 in m[a]]
         for a, b in _PAIR_CAMERAS]
    E: list[list[float]] = []
    for a, b in _E_CAMERAS:                   # e_ab = P_a C_b
        p, (c0, c1, c2, c3) = P[a], C[b]
        E.append([p[0] * c0 + p[1] * c1 + p[2] * c2 + p[3] * c3,
                  p[4] * c0 + p[5] * c1 + p[6] * c2 + p[7] * c3,
                  p[8] * c0 + p[9] * c1 + p[10] * c2 + p[11] * c3])
    coincident = ([math.hypot(*join_minors_flat(Cu[a], 0, Cu[b], 0)) <= COINCIDENT_TOL
                   for a, b in _CENTRE_PAIRS] if collinear else [False, False, False])
    t, fs, es = size_or_one(T), [size_or_one(f) for f in F], [size_or_one(e) for e in E]
    values = np.array([x / t for x in T]
                      + [x / n for f, n in zip(F, fs, strict=True) for x in f]
                      + [x / n for e, n in zip(E, es, strict=True) for x in e])
    Fs = values[27:54].reshape(3, 3, 3)
    Es = values[54:].reshape(6, 3)
    return ThreeViews(
        tensor=values[:27].reshape(3, 3, 3), views=(i + 1, j + 1, k + 1),
        epipoles=dict(zip(EPIPOLE_KEYS, Es, strict=True)),
        fundamentals=dict(zip(FUNDAMENTAL_KEYS, Fs, strict=True)),
        coincident=np.array(coincident), collinear=np.array(collinear),
        condition=np.array([x[0] / x[2] for x in sv[:3]]))


def _side_by_side(x: Array, batch: tuple[int, ...], n: int, core: tuple[int, ...]) -> list[Array]:
    """The n items of shape ``core`` laid side by side in each row of x (m, n * size), as n
    arrays of shape batch + core (views; for one row, contiguous ones)."""
    if x.shape[0] != 1:
        x = x.reshape((x.shape[0], n, -1)).transpose(1, 0, 2)
    return list(x.reshape((n,) + batch + core))


_RAYS = np.array([5, 4, 3, 2, 1, 0])              # meet = (s23, -s13, s12, s03, -s02, s01)
_RAY_SIGN = np.array([1.0, -1.0, 1.0, 1.0, -1.0, 1.0])[:, None, None]
_JOIN = ((0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3))


def _centres_block(r: Array, s: Array) -> Array:
    """Signed 3x3 minors C[c] = (-1)^c det(rows without column c) from the third rows
    r[col, ...] and the minors s[k, ...] (01, 02, 03, 12, 13, 23) of the first two rows."""
    C = np.empty((4,) + r.shape[1:])
    C[0] = r[1] * s[5] - r[2] * s[4] + r[3] * s[3]
    C[1] = r[2] * s[2] - r[0] * s[5] - r[3] * s[1]
    C[2] = r[0] * s[4] - r[1] * s[2] + r[3] * s[0]
    C[3] = r[1] * s[1] - r[0] * s[3] - r[2] * s[0]
    return C



def _three_views_blocks(raw: Array, view: int) -> ThreeViews:
    """trifocal_from_cameras over a large batch, block by block with the batch last: the
    camera conditioning, their singular values (from invariants, ``_k.camera_singular``,
    np.linalg.svd where those are not as accurate), the tensor, centres, epipoles and
    fundamental matrices, and the coincidence and collinearity tests (bounds from the joins
    of the centres, np.linalg.svd where undecided). Equal to ``_three_views_small`` to
    rounding."""
    batch = raw.shape[:-3]
    m = math.prod(batch)
    flat = raw.reshape((m, 3, 3, 4))
    i, j, k = VIEW_ORDERS[view]
    T, cond = np.empty((m, 3, 3, 3)), np.empty((m, 3))
    epipoles = {key: np.empty((m, 3)) for key in EPIPOLE_KEYS}   # e_ab = P_a C_b
    F = {key: np.empty((m, 3, 3)) for key in FUNDAMENTAL_KEYS}
    coincident, collinear = np.empty((m, 3), dtype=bool), np.empty(m, dtype=bool)
    svd_cams = np.zeros((m, 3), dtype=bool)
    undecided = np.zeros(m, dtype=bool)
    for start, stop in _k.chunks(m):
        Pb = _k.to_cm(flat, start, stop, (3, 3, 4))              # [camera, row, col, b]
        top = np.max(np.abs(Pb), axis=(1, 2))
        if not bool(np.all(np.isfinite(top))):
            validate_cameras(raw, "cameras")                     # raises, naming the item
        _, e = np.frexp(np.where(top == 0, 1.0, top))
        Pb = np.ldexp(Pb, -e[:, None, None])
        minors = _k.row_minors(Pb.transpose(1, 2, 0, 3))        # [n, k, camera, b]
        C = _centres_block(Pb[:, 2].transpose(1, 0, 2), minors[2])   # [4, camera, b]
        s1, s3, ok = _k.camera_singular(Pb, minors, C)
        cond[start:stop] = (s1 / np.where(ok, s3, 1.0)).T
        svd_cams[start:stop] = ~ok.T
        X = _k.tensor_block(Pb[i], Pb[j], Pb[k], s=minors[:, :, i])
        _k.from_cm(T, start, _k.unit0(X, 3))
        for key in EPIPOLE_KEYS:
            a, b = int(key[0]) - 1, int(key[1]) - 1
            _k.from_cm(epipoles[key], start,
                       _k.unit0(np.einsum("rcb,cb->rb", Pb[a], C[:, b])))
        rays = minors[:, _RAYS] * _RAY_SIGN                     # [n, 6, camera, b]
        for key in FUNDAMENTAL_KEYS:                             # F_ab = rays_b W rays_a^T
            a, b = int(key[0]) - 1, int(key[1]) - 1
            f = np.einsum("ukb,vkb->uvb", minors[:, :, b], rays[:, :, a])
            _k.from_cm(F[key], start, _k.unit0(f, 2))
        # centres: coincident pairs and collinear triples (the joins of the unit centres give
        # both; s3 / s1 of the 3x4 matrix of unit centres lies in [|plane| / sqrt(3 e2),
        # sqrt(3) |plane| / sqrt(e2)] with e2 the sum of the squared joins)
        Cu = _k.unit0(C)
        joins = []
        for pair, (a, b) in enumerate(((0, 1), (0, 2), (1, 2))):
            jn = np.stack([Cu[x, a] * Cu[y, b] - Cu[y, a] * Cu[x, b] for x, y in _JOIN])
            joins.append(jn)
            coincident[start:stop, pair] = np.sqrt(np.sum(jn * jn, axis=0)) <= COINCIDENT_TOL
        e2 = sum(np.sum(jn * jn, axis=0) for jn in joins)
        plane = _centres_block(Cu[:, 2], joins[0])
        size = np.sqrt(np.sum(plane * plane, axis=0))
        with np.errstate(divide="ignore", invalid="ignore"):
            low = size / np.sqrt(3.0 * e2) * (1.0 - 1e-9)
            high = np.sqrt(3.0) * size / np.sqrt(e2) * (1.0 + 1e-9)
        collinear[start:stop] = high <= COLLINEAR_TOL
        undecided[start:stop] = ~((high <= COLLINEAR_TOL) | (low > COLLINEAR_TOL))
    cams = np.flatnonzero(svd_cams.reshape(-1))
    if cams.size:                                                # the SVD's, and the rank test
        sub = condition(flat.reshape((-1, 3, 4))[cams], 2, "cameras", allow_zero=True)
        sv = np.linalg.svd(sub, compute_uv=False)
        bad = sv[:, 2] <= RANK_TOL * sv[:, 0]
        if bad.any():
            first = int(cams[np.argmax(bad)])
            index = tuple(int(x) for x in np.unravel_index(first, batch + (3,)))
            where = "cameras" + "".join(f"[{x}]" for x in index)
            raise RankDeficientCameraError(
                f"{where} has rank < 3 (singular values "
                f"{np.array2string(sv[int(np.argmax(bad))], precision=3)}): it is not a camera",
                field="cameras", index=index)
        cond.reshape(-1)[cams] = sv[:, 0] / sv[:, 2]
    redo = np.flatnonzero(undecided)
    if redo.size:
        sub = condition(flat[redo], 2, "cameras", allow_zero=True)
        collinear[redo] = _collinear(optical_centre(sub))
    return ThreeViews(tensor=T.reshape(batch + (3, 3, 3)), views=(i + 1, j + 1, k + 1),
                      epipoles={key: e.reshape(batch + (3,)) for key, e in epipoles.items()},
                      fundamentals={key: f.reshape(batch + (3, 3)) for key, f in F.items()},
                      coincident=coincident.reshape(batch + (3,)),
                      collinear=collinear.reshape(batch), condition=cond.reshape(batch + (3,)))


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
