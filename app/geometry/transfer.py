"""Transfer of lines and points through a tensor, and epipolar transfer, with each degenerate
case of Theorem 1 and section 5.1 detected and named (docs/conventions.md §3 codes).

Every function broadcasts: a tensor (..., 3, 3, 3) against vectors (..., 3). Degeneracies are
returned as small integers indexing TRANSFER_CODES (0: none).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import _kernels as _k
from ._arrays import (
    ARRAYS,
    FLOATS,
    SMALL,
    Array,
    Lanes,
    cross,
    norm,
    some,
    unit,
    unit_floats_of_tensor,
    unit_floats_of_vectors,
)
from ._nulls_one import common_point, slice_null_lines
from .camera import backproject_line
from .decompose import canonical_cameras, epipoles_from_tensor
from .lines import join
from .trifocal import centres_collinear, contract_point, epipolar_transfer_points

TRANSFER_CODES: tuple[str | None, ...] = (None, "corresponding_epipolar_lines",
                                          "epipolar_lines_of_view_i", "point_on_epipolar_line",
                                          "trifocal_plane", "collinear_centres")
_CODE = {c: i for i, c in enumerate(TRANSFER_CODES)}
# A transferred vector smaller than this, relative to the product of the norms of what made
# it, is zero: the transfer is undefined.
TRANSFER_TOL = 1e-10
# A tensor whose decomposition does not reproduce it to this relative error is not trifocal,
# and the names of the degenerate cases may not apply.
NOT_TRIFOCAL_TOL = 1e-6


@dataclass(frozen=True)
class Transfer:
    values: Array               # (..., 3) unit vectors; zero where undefined
    defined: NDArray[np.bool_]  # (...)
    codes: NDArray[np.int8]     # (...) index into TRANSFER_CODES
    conditioning: Array         # (...) relative size of the transferred vector (1 = best)
    warnings: list[str]

    def degeneracies(self) -> list[str | None]:
        """The code of each item of a one-dimensional batch, None where defined."""
        return [TRANSFER_CODES[c] for c in self.codes.reshape(-1).tolist()]


def _epipoles_and_warnings(T: Array) -> tuple[Array, Array, list[str]]:
    """e21, e31 of each tensor, and a warning when a tensor is visibly not trifocal: the part
    of T that no tensor with these epipoles explains (an upper bound of the distance to the
    manifold, zero for a trifocal tensor) exceeds NOT_TRIFOCAL_TOL."""
    e21, e31 = epipoles_from_tensor(T)
    m = T.size // 27
    if m == 0:
        return e21, e31, []
    # the largest Frobenius norm, as the square root of the largest sum of squares (the same
    # value: the square root is correctly rounded and increasing), block by block
    # (lanes of floats item by item below SMALL tensors, of arrays from there)
    t, a, b = T.reshape((m, 27)), e21.reshape((m, 3)), e31.reshape((m, 3))
    if m < _k.SMALL:
        f2 = max(_off_the_form(item)
                 for item in zip(t.tolist(), a.tolist(), b.tolist(), strict=True))
    else:
        f2 = 0.0
        for start, stop in _k.chunks(m):
            f = _off_the_form([list(np.ascontiguousarray(x[start:stop].T)) for x in (t, a, b)])
            f2 = max(f2, float(np.maximum.reduce(f, axis=None)))
    worst = math.sqrt(f2)
    if worst > NOT_TRIFOCAL_TOL:
        return e21, e31, _not_trifocal_warnings(worst)
    return e21, e31, []


def _vec(M: Array, v: Array) -> Array:
    out: Array = np.einsum("...uv,...v->...u", M, v)
    return out


def _lines_lanes(t9: Any, u: Any, v: Any, lanes: Lanes) -> tuple[list[Any], Any]:
    """Eq. 21 once per lane: ``l_i[n] = sum_k T9[n, k] p[k]`` with ``p[3 a + b] =
    l_j[a] l_k[b]`` and T9 the tensor as a 3 x 9 matrix (``T9[n, 3 a + b] = T[n, a, b]``);
    returns l_i / |l_i| (zero where l_i is) and |l_i|. Floats (``_arrays.FLOATS``): T9 three
    lists of 9 floats, u and v three floats. Arrays (``_arrays.ARRAYS``): T9 (3, 9) for one
    tensor or (3, 9, B) for one per lane, u and v (3, B)."""
    l0, l1, l2 = lanes.combine(t9, lanes.products(u, v))
    size = lanes.sqrt((l0 * l0 + l1 * l1) + l2 * l2)
    s = size + (size == 0.0)                    # 1 for zero, size itself (exactly) otherwise
    return [l0 / s, l1 / s, l2 / s], size


def _rows9(t: list[float]) -> list[list[float]]:
    return [t[0:9], t[9:18], t[18:27]]


def _lines(T: Array, lj: Array, lk: Array) -> tuple[Array, Array]:
    """``_lines_lanes`` of tensors T (M, 27) or (27,) and lines (M, 3) on arrays of CHUNK
    items, the batch axis last (every step a plain array operation, the sums one matrix
    product per block): about 15 numpy calls a block, so that a few lines given as arrays
    cost about what one does (line by line on floats, 3-4 us a line, 23 lines had taken 1.6x
    the time of fa37710's einsum). The lines' blocks are copied contiguous first: read
    through their transposed views, 100,000 lines took 1.4x the time. Returns the unit l_i
    (M, 3) and |l_i| (M,)."""
    m = lj.shape[0]
    values, size = np.empty((m, 3)), np.empty(m)
    T9 = T.reshape((3, 9)) if T.ndim == 1 else None
    for start, stop in _k.chunks(m):
        t9 = T9 if T9 is not None else _k.to_cm(T, start, stop, (3, 9))
        li, s = _lines_lanes(t9, np.ascontiguousarray(lj[start:stop].T),
                             np.ascontiguousarray(lk[start:stop].T), ARRAYS)
        size[start:stop] = s
        values[start:stop] = np.array(li).T
    return values, size


def transfer_lines(T: Array, lj: Array, lk: Array, tol: float = TRANSFER_TOL) -> Transfer:
    """``l_i = (l_j^T T[n] l_k)_n`` (eq. 21) for unit tensors and unit lines.

    Where the result vanishes (Theorem 1.1) the case is named: ``corresponding_epipolar_lines``
    when the planes back-projected from l_j and l_k coincide (1b, checked on the tensor's
    canonical cameras), otherwise ``epipolar_lines_of_view_i`` (1a: l_j through e_ji and l_k
    through e_ki).
    """
    T, lj, lk = np.asarray(T), np.asarray(lj), np.asarray(lk)
    if lj.shape == lk.shape and (T.ndim == 3 or T.shape[:-3] == lj.shape[:-1]):
        batch = lj.shape[:-1]                  # the usual case: nothing to broadcast
    else:
        batch = np.broadcast_shapes(T.shape[:-3], lj.shape[:-1], lk.shape[:-1])
        lj, lk = np.broadcast_to(lj, batch + (3,)), np.broadcast_to(lk, batch + (3,))
    lj, lk = lj.astype(np.float64, copy=False), lk.astype(np.float64, copy=False)
    flat = (T.reshape(27) if T.size == 27 else
            np.broadcast_to(T, batch + (3, 3, 3)).reshape((-1, 27))).astype(np.float64,
                                                                            copy=False)
    unit_li, size = _lines(flat, lj.reshape((-1, 3)), lk.reshape((-1, 3)))
    unit_li, size = unit_li.reshape(batch + (3,)), size.reshape(batch)
    zero = size <= tol
    e21, e31, warnings = _epipoles_and_warnings(T)
    if not some(zero):
        # the usual case: every transfer defined (size > tol > 0)
        return Transfer(values=unit_li, defined=~zero,
                        codes=np.zeros(zero.shape, dtype=np.int8), conditioning=size,
                        warnings=warnings)
    codes = np.zeros(zero.shape, dtype=np.int8)
    if zero.any():
        P = canonical_cameras(T, e21, e31)
        pj = unit(backproject_line(P[..., 1, :, :], lj))
        pk = unit(backproject_line(P[..., 2, :, :], lk))
        planes_apart = norm(join(pj, pk))
        off_epipoles = np.maximum(np.abs(np.sum(lj * e21, -1)), np.abs(np.sum(lk * e31, -1)))
        corresponding = planes_apart <= np.maximum(off_epipoles, 1e-6)
        codes = np.where(zero, np.where(corresponding, _CODE["corresponding_epipolar_lines"],
                                        _CODE["epipolar_lines_of_view_i"]), 0).astype(np.int8)
    values = np.where(zero[..., None], 0.0, unit_li)
    return Transfer(values=values, defined=~zero, codes=codes, conditioning=size,
                    warnings=warnings)


def _off_the_form(lanes: Any) -> Any:
    """|Q_a T Q_b|_F^2 = sum_n |Q_a T_n Q_b|_F^2 (``manifold.residual``: the part of T that no
    tensor with the unit epipoles a, b explains), over lanes (``_arrays.Lanes``): the 27
    entries of T, then a and b. Q_a T_n Q_b = T_n - a (T_n^T a - c b)^T - (T_n b) b^T with
    c = a^T T_n b."""
    T, (a0, a1, a2), (b0, b1, b2) = lanes
    f: Any = 0.0
    for n in range(3):
        t0, t1, t2, t3, t4, t5, t6, t7, t8 = T[9 * n:9 * n + 9]
        x0 = t0 * b0 + t1 * b1 + t2 * b2
        x1 = t3 * b0 + t4 * b1 + t5 * b2
        x2 = t6 * b0 + t7 * b1 + t8 * b2
        c = a0 * x0 + a1 * x1 + a2 * x2
        y0 = a0 * t0 + a1 * t3 + a2 * t6 - c * b0
        y1 = a0 * t1 + a1 * t4 + a2 * t7 - c * b1
        y2 = a0 * t2 + a1 * t5 + a2 * t8 - c * b2
        # the rows u of Q_a T_n Q_b, written out (indexed in an inner loop: 1.4x the
        # instructions on floats, 53.4k against 38.0k)
        r0, r1, r2 = t0 - a0 * y0 - x0 * b0, t1 - a0 * y1 - x0 * b1, t2 - a0 * y2 - x0 * b2
        f = f + (r0 * r0 + r1 * r1 + r2 * r2)
        r0, r1, r2 = t3 - a1 * y0 - x1 * b0, t4 - a1 * y1 - x1 * b1, t5 - a1 * y2 - x1 * b2
        f = f + (r0 * r0 + r1 * r1 + r2 * r2)
        r0, r1, r2 = t6 - a2 * y0 - x2 * b0, t7 - a2 * y1 - x2 * b1, t8 - a2 * y2 - x2 * b2
        f = f + (r0 * r0 + r1 * r1 + r2 * r2)
    return f


def _not_trifocal_floats(T: list[float]) -> tuple[list[str], bool]:
    """``_epipoles_and_warnings``'s warnings for one unit tensor (27 floats), and whether the
    epipoles were read here (False: the array path must decide)."""
    lines = slice_null_lines(T)
    if lines is None:
        return [], False
    a, b = common_point(lines[0]), common_point(lines[1])
    if a is None or b is None:
        return [], False
    f = _off_the_form((T, a, b))
    worst = math.sqrt(f)
    return (_not_trifocal_warnings(worst) if worst > NOT_TRIFOCAL_TOL else []), True


def _not_trifocal_warnings(worst: float) -> list[str]:
    return [f"the tensor is not trifocal (at least {worst:.3g} of it, relative, is off the "
            "form of Definition 1 for its own epipoles); transfers and the names of "
            "degenerate cases assume a trifocal tensor: see /v1/trifocal/check for the "
            "nearest one"]


def transfer_lines_scalar(tensor: object, lines_j: object, lines_k: object,
                          tol: float = TRANSFER_TOL) -> Transfer | None:
    """``transfer_lines`` of one tensor and fewer than SMALL line pairs given as nested
    Python floats (a request's body: inside the server each numpy call on tiny arrays costs
    2-3x its micro-benchmark time, LAPACK's most, plain Python about 1.3x,
    bench/inflation_bench.py), validated and normalised as the array path does, by the same
    lanes formula on floats; None for anything else, or where a transfer is undefined (Theorem
    1's cases, which the array path names) or the epipoles need LAPACK."""
    T = unit_floats_of_tensor(tensor)
    if T is None:
        return None
    lj = unit_floats_of_vectors(lines_j, SMALL - 1)
    lk = unit_floats_of_vectors(lines_k, SMALL - 1)
    if lj is None or lk is None or len(lj) != len(lk):
        return None
    t9 = _rows9(T)
    values, sizes = [], []
    for u, v in zip(lj, lk, strict=True):
        li, size = _lines_lanes(t9, u, v, FLOATS)
        if not size > tol:
            return None                       # Theorem 1's cases: the array path names them
        values.append(li)
        sizes.append(size)
    warnings, read = _not_trifocal_floats(T)
    if not read:
        return None
    m = len(values)
    # (np.array of a list of bools: a third of np.ones' time, which is Python)
    return Transfer(values=np.array(values), defined=np.array([True] * m),
                    codes=np.zeros(m, dtype=np.int8), conditioning=np.array(sizes),
                    warnings=warnings)


def perpendicular_through(m: Array, line: Array) -> Array:
    """The line through m perpendicular to ``line`` (Hartley & Zisserman 15.3): the join of
    m with the point at infinity (a, b, 0) of the line's normal; where m is that very point,
    the line through m parallel to ``line`` instead."""
    zero = np.zeros(line.shape[:-1] + (1,))
    normal = np.concatenate([line[..., :2], zero], -1)
    along = np.concatenate([-line[..., 1:2], line[..., 0:1], zero], -1)
    first, second = cross(m, normal), cross(m, along)
    use_first = norm(first) > 1e-12 * norm(normal)
    return unit(np.where(use_first[..., None], first, second))


def _one_tensor(T: Array, *vectors: Array) -> tuple[Array, tuple[int, ...]] | None:
    """(T as (3, 3, 3), the batch shape) when one tensor meets at least ``_k.SMALL`` vectors:
    the case of the transfer routes, computed with a few small matrix products."""
    if T.size != 27 or max(vectors[0].size, vectors[1].size) < 3 * _k.SMALL:
        return None
    batch = np.broadcast_shapes(T.shape[:-3], *(v.shape[:-1] for v in vectors))
    return T.reshape((3, 3, 3)).astype(np.float64, copy=False), batch


def _points_one_tensor(T: Array, e21: Array, e31: Array, mi: Array, mj: Array,
                       tol: float) -> tuple[Array, Array, Array, Array]:
    """transfer_points for one tensor T (3, 3, 3) and points (M, 3), block by block with the
    components first: the epipolar line e = F m_i (F[:, n] = e21 x T[n] e31), the scale
    |sum_n m_i[n] T[n]|_F = sqrt(m_i^T G m_i) (G the Gram matrix of the slices) and
    m_k = T9^T (m_i (x) l_j) are small matrix products. The perpendicular line and m_k are
    computed from e and l_j unnormalised (their norms divide out), which is the same arithmetic
    as the general path up to rounding. Returns values (M, 3), zero (M,), size, lsize."""
    m = mi.shape[0]
    FG = np.concatenate([cross(e21, np.einsum("nuv,v->nu", T, e31)).T,      # F[k, n]
                         np.einsum("nuv,muv->nm", T, T)])                   # G
    T9 = np.ascontiguousarray(T.reshape((9, 3)).T)            # T9[v, 3 n + u]
    values, size, lsize = np.empty((m, 3)), np.empty(m), np.empty(m)
    for start, stop in _k.chunks(m):
        x = _k.to_cm(mi, start, stop, (3,))
        y = _k.to_cm(mj, start, stop, (3,))
        ez = FG @ x
        e, z = ez[:3], ez[3:]
        scale = np.maximum(np.sqrt(_k.dot0(x, z)), 1e-300)
        n01 = e[0] * e[0] + e[1] * e[1]
        lsize[start:stop] = np.sqrt(n01 + e[2] * e[2]) / scale
        # perpendicular_through(m_j, e): m_j x (e0, e1, 0), or m_j x (-e1, e0, 0) where the
        # first vanishes (relative to the normal, as there)
        f = np.empty(x.shape)
        np.multiply(y[2], e[1], out=f[0])
        np.negative(f[0], out=f[0])
        np.multiply(y[2], e[0], out=f[1])
        np.multiply(y[0], e[1], out=f[2])
        f[2] -= y[1] * e[0]
        nf2 = _k.dot0(f, f)
        use = nf2 > 1e-24 * n01
        if not bool(np.all(use)):
            second = np.stack([-y[2] * e[0], -y[2] * e[1], y[0] * e[0] + y[1] * e[1]])
            f = np.where(use, f, second)
            nf2 = np.where(use, nf2, _k.dot0(second, second))
        mk = T9 @ (x[:, None] * f[None, :]).reshape((9, -1))  # m_k |f|
        nk2 = _k.dot0(mk, mk)
        with np.errstate(divide="ignore", invalid="ignore"):
            size[start:stop] = np.where(nf2 > 0, np.sqrt(nk2 / nf2), 0.0) / scale
            _k.from_cm(values, start, mk / np.where(nk2 > 0, np.sqrt(nk2), 1.0))
    zero = (size <= tol) | (lsize <= tol)
    values[zero] = 0.0
    return values, zero, size, lsize


def transfer_points(T: Array, mi: Array, mj: Array, tol: float = TRANSFER_TOL) -> Transfer:
    """``m_k = (sum_n m_i[n] T[n])^T l_j``, l_j through m_j perpendicular to the epipolar line
    of m_i in view j (docs/conventions.md §1). Unit tensors, unit points.

    ``point_on_epipolar_line`` where m_i is the epipole e_ij (its epipolar line vanishes) or
    the chosen l_j is the epipolar line of m_i (the result vanishes).
    """
    T, mi, mj = np.asarray(T), np.asarray(mi), np.asarray(mj)
    e21, e31, warnings = _epipoles_and_warnings(T)
    one = _one_tensor(T, mi, mj)
    if one is not None:
        T0, batch = one
        values, zero, size, lsize = _points_one_tensor(
            T0, e21.reshape(3), e31.reshape(3),
            np.broadcast_to(mi, batch + (3,)).reshape((-1, 3)).astype(np.float64, copy=False),
            np.broadcast_to(mj, batch + (3,)).reshape((-1, 3)).astype(np.float64, copy=False),
            tol)
        codes = np.where(zero, _CODE["point_on_epipolar_line"], 0).astype(np.int8)
        return Transfer(values=values.reshape(batch + (3,)), defined=~zero.reshape(batch),
                        codes=codes.reshape(batch),
                        conditioning=np.minimum(size, lsize).reshape(batch), warnings=warnings)
    M = contract_point(T, mi)                                   # (..., 3, 3)
    scale = np.maximum(norm(M, 2), 1e-300)
    epiline = cross(e21, _vec(M, e31))                          # F_ij m_i, in view j
    lsize = norm(epiline) / scale
    lj = perpendicular_through(mj, unit(epiline))
    mk = np.einsum("...uv,...u->...v", M, lj)
    size = norm(mk) / scale
    zero = (size <= tol) | (lsize <= tol)
    codes = np.where(zero, _CODE["point_on_epipolar_line"], 0).astype(np.int8)
    return Transfer(values=np.where(zero[..., None], 0.0, unit(mk)), defined=~zero,
                    codes=codes, conditioning=np.minimum(size, lsize), warnings=warnings)


def epipolar_transfer(P: Array, m1: Array, m2: Array, tol: float = TRANSFER_TOL) -> Transfer:
    """``m_3 = (F13 m_1) x (F23 m_2)`` (section 5.1): undefined for every point when the
    centres are collinear (``collinear_centres``), and for points of the trifocal plane
    (``trifocal_plane``). P (..., 3, 3, 4) conditioned cameras; unit points (..., 3).
    """
    m3, size = epipolar_transfer_points(P, m1, m2)
    collinear = np.broadcast_to(centres_collinear(P), size.shape)
    zero = collinear | (size <= tol)
    codes = np.where(collinear, _CODE["collinear_centres"],
                     np.where(zero, _CODE["trifocal_plane"], 0)).astype(np.int8)
    return Transfer(values=np.where(zero[..., None], 0.0, m3), defined=~zero, codes=codes,
                    conditioning=size, warnings=[])
