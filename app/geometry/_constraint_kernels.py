"""The 42 residuals of docs/conventions.md §2 over blocks of tensors in the component-major
layout of ``_kernels`` (the core dimensions first, the items last): the degree-six families from
tables of pair products, the degree-three ones from the cofactors of the slices, and the rank-2
tests of the null lines by bounds (``constraints`` walks a batch block by block and calls them)."""

from __future__ import annotations

import functools
import math
from collections.abc import Callable

import numpy as np

from ._arrays import Array
from ._kernels import _N1, _N2, det0, dot0

UNORDERED = ((0, 1), (0, 2), (1, 2))


def _pair_index(s: int, t: int, s2: int, m: int) -> int:
    """Flat index of E[s, t, s', m] (s' != s) in a pair table (2, 3, 3, 3): k = s' - s - 1
    (mod 3) first, then s, t, m."""
    return ((((s2 - s) % 3 - 1) * 3 + s) * 3 + t) * 3 + m


def _pair_index36(s: int, t: int, s2: int, m: int) -> int:
    """Flat index of E[s, t, s', m] (s' != s, m != t) in a table of those only (2, 3, 2, 3):
    k = s' - s - 1, s, j = m - t - 1 (mod 3), t."""
    return ((((s2 - s) % 3 - 1) * 3 + s) * 2 + (m - t) % 3 - 1) * 3 + t


def _q_tables(index: Callable[[int, int, int, int], int]) -> Array:
    """Flat indices (4, 9) into a pair table of the four dot products of each degree-six
    residual of a family, in the order of docs/conventions.md §2 (pairs (k, l) over s outer,
    (k', l') over t inner):
    d.Z = E[l, l', k, m], a.W = E[k, k', l, m], c.W = E[k, l', l, m], b.Z = E[l, k', k, m],
    with m the index not in (k', l') (so m != t always)."""
    idx = np.empty((4, 9), dtype=np.intp)
    for c, ((k, l_), (k2, l2)) in enumerate((p, q) for p in UNORDERED for q in UNORDERED):
        m = 3 - k2 - l2
        for slot, (s, t, s2) in enumerate(((l_, l2, k), (k, k2, l_), (k, l2, l_),
                                           (l_, k2, k))):
            idx[slot, c] = index(s, t, s2, m)
    return idx


Rows4 = tuple[tuple[int, int, int, int], ...]


def _q_rows(index: Callable[[int, int, int, int], int]) -> Rows4:
    """``_q_tables`` as the four row indices of each residual."""
    return tuple((int(a), int(b), int(c), int(d)) for a, b, c, d in _q_tables(index).T)


_QI = _q_rows(_pair_index)
_QI36 = _q_rows(_pair_index36)
# Table blocks of at least this many items take their products row by row (``_Tables._q``),
# smaller ones from one gather: against the gather, row by row took 0.90x the time of the
# 42 constraints at N = 10,000 and 1.09-1.13x at N = 30-100 (27 numpy calls for 4).
# Re-measured (bench/thresholds_ab.py, in turns, thread CPU, malloc as the service sets it):
# row by row everywhere 1.06-1.16x at N = 24-511; the gather everywhere 0.92-0.98x at
# 512-1,024, 1.00-1.05x at 2,048-4,096 and 1.03-1.05x at 10,000-100,000. Both sides pay
# beyond the noise (about 3%), so the switch stays; at 512 it is within 5% of the best.
ROW_WISE = 512


@functools.cache
def _gather_index(index: Rows4) -> Array:
    """The rows of ``index`` as the (4, 9) array of a gather, slot first."""
    return np.array(index, dtype=np.intp).T


# E_col[b, t, a, t] summed over t is the coefficient of l_a^2 l_b (a != b) of
# det(l1 T[0] + l2 T[1] + l3 T[2]), in the order of the extended rank residuals.
_SQ = ((0, 1), (0, 2), (1, 0), (1, 2), (2, 0), (2, 1))
_TRACE = tuple(tuple(_pair_index(b, t, a, t) for t in range(3)) for a, b in _SQ)
_TRACE_T = np.array(_TRACE, dtype=np.intp).T                # (3, 6) for one gather


def _pairs(Wx: Array, axis: int) -> Array:
    """The view P[..., k, s, ...] = Wx[..., s + 1 + k, ...] (k = 0, 1; s = 0, 1, 2) of an
    array whose axis ``axis`` (of length 5) repeats its first two entries at the end."""
    st = Wx.strides
    shape = Wx.shape[:axis] + (2, 3) + Wx.shape[axis + 1:]
    strides = st[:axis] + (st[axis], st[axis]) + st[axis + 1:]
    base = Wx[(slice(None),) * axis + (slice(1, None),)]
    out: Array = np.lib.stride_tricks.as_strided(base, shape=shape, strides=strides,
                                                 writeable=False)
    return out


class _Tables:
    """Work arrays of ``_tables_block`` for blocks of up to ``size`` items, reused from block
    to block and from family to family (fresh arrays each time would leave the L2 cache).

    V holds the vectors of the row family, T[n, :, v] as V[n, v, :], with its first two
    slices repeated (V[3:5]), so that V[i + 1], V[i + 2] are the rows i + 1, i + 2 (mod 3)
    of the matrices U[u][n][v] = T[n, u, v] whose cofactors the vertical family uses. W holds
    the cofactor vectors of the row and vertical families, W[s', m], repeated cyclically in
    both indices (5, 5, 3)."""

    def __init__(self, size: int) -> None:
        self.E = np.empty((2, 3, 3, 3, size))
        self.E36 = np.empty((2, 3, 2, 3, size))
        self.tmp = np.empty(size)
        self.V = np.empty((5, 3, 3, size))
        self.W = np.empty((5, 5, 3, size))
        self.C = np.empty((3, 3, 3, size))
        st = self.W.strides           # W_pairs[k, s, j, t] = W[s + 1 + k, t + 1 + j]
        self.W_pairs = np.lib.stride_tricks.as_strided(
            self.W[1:, 1:], shape=(2, 3, 2, 3, 3, size),
            strides=(st[0], st[0], st[1], st[1], st[2], st[3]), writeable=False)

    def family(self, V: Array, pairs: Array, res: Array, b: int) -> Array:
        """The nine residuals of the column family into res (9, b); returns its pair table
        (54, b).

        The pair table is E[k, s, t, m] = sum_c V[s, t, c] W[s + 1 + k, m, c] (indices of W
        mod 3), for V (3, 3, 3, b) and ``pairs`` = _pairs(W with its first two slices
        repeated): the dot products between different slices only (one einsum over a
        strided view; it is fastest with (m, c) of W in C order). For the vectors
        a = V[k][k'], b = V[l][k'], c = V[k][l'], d = V[l][l'] of a residual, Z = a x c and
        W = b x d are (up to one common sign) the cofactor vectors cofV[k][m], cofV[l][m], so
        Q = d(a,c,d) d(a,b,d) - d(b,c,d) d(a,b,c) = (d.Z)(a.W) - (c.W)(b.Z): every residual
        is read off E[s, t, s', m] = V[s][t] . cofV[s'][m] with s' != s (and m != t; the
        column family's table also holds m = t, for the extended rank coefficients).
        """
        E = self.E[..., :b]
        np.einsum("stcb,ksmcb->kstmb", V, pairs, out=E)
        E54 = E.reshape((54, b))
        self._q(E54, _QI, res, b)
        return E54

    def family36(self, V: Array, res: Array, b: int) -> None:
        """The nine residuals of a family whose cofactor vectors are in W (all of it
        written): as ``family`` with the 36 dot products m != t only (two thirds of the
        einsum)."""
        E = self.E36[..., :b]
        np.einsum("stcb,ksjtcb->ksjtb", V, self.W_pairs[..., :b], out=E)
        self._q(E.reshape((36, b)), _QI36, res, b)

    def _q(self, E: Array, index: Rows4, res: Array, b: int) -> None:
        """res[c] = E[i0] E[i1] - E[i2] E[i3] for the rows (i0, i1, i2, i3) = index[c].

        Over blocks of at least ROW_WISE items row by row, without gathering the four factors
        first (a copy of 36 rows that took longer than the products there); over fewer, where
        the number of numpy calls matters more, from one gather."""
        if b < ROW_WISE:
            g = np.take(E, _gather_index(index), axis=0, mode="clip")     # (4, 9, b)
            np.multiply(g[0], g[1], out=res)
            np.multiply(g[2], g[3], out=g[2])
            res -= g[2]
            return
        tmp = self.tmp[:b]
        for r, (i0, i1, i2, i3) in zip(res, index, strict=True):
            np.multiply(E[i0], E[i1], out=r)
            np.multiply(E[i2], E[i3], out=tmp)
            r -= tmp

    def extend_W(self, b: int) -> None:
        """W[s', m] for s', m in 0..4 from its entries 0..2, cyclically."""
        W = self.W[..., :b]
        W[:3, 3:] = W[:3, :2]
        W[3:] = W[:2]


def _tables_block(X: Array, cofS: Array, cof_pairs: Array, res: Array, work: _Tables) -> None:
    """The degree-six residuals and the l_a^2 l_b coefficients of a few items, from the three
    pair tables (``_Tables.family``): column family V[s][t] = T[s, t, :] with the rows of
    cofS (``cof_pairs`` = _pairs(cofS)); row family V[s][t] = T[s, :, t] with the columns of
    cofS; vertical V[s][t] = T[:, s, t] with the columns of cof(U[u]), U[u][n][v] =
    T[n, u, v] (W[u, j, i] = cof(U[u])[i, j])."""
    b = X.shape[3]
    V, W, C = work.V[..., :b], work.W[..., :b], work.C[..., :b]
    E = work.family(X, cof_pairs, res[21:30], b)
    if b < ROW_WISE:
        tr = np.take(E, _TRACE_T, axis=0, mode="clip")
        np.add(tr[0], tr[1], out=res[33:39])
        res[33:39] += tr[2]
    else:
        for r, (i0, i1, i2) in zip(res[33:39], _TRACE, strict=True):
            np.add(E[i0], E[i1], out=r)
            r += E[i2]
    np.copyto(V[:3], X.transpose(0, 2, 1, 3))        # V[n, v, u] = T[n, u, v]
    V[3:] = V[:2]
    np.copyto(W[:3, :3], cofS[:3].transpose(0, 2, 1, 3))
    work.extend_W(b)
    work.family36(V[:3], res[12:21], b)
    # C[i, j, u] = cof(U[u])[i, j]: row i is U[u][i + 1] x U[u][i + 2], crossed over j
    a, c = V[1:4], V[2:5]
    for j in range(3):
        j1, j2 = _N1[j], _N2[j]
        np.multiply(a[:, j1], c[:, j2], out=C[:, j])
        C[:, j] -= a[:, j2] * c[:, j1]
    np.copyto(W[:3, :3], C.transpose(2, 1, 0, 3))
    work.extend_W(b)
    work.family36(X.transpose(1, 2, 0, 3), res[3:12], b)


def polynomial_residuals(X: Array, cofS: Array, out: Array | None = None) -> Array:
    """The 40 polynomial residuals (40, B) of X[n, u, v, b] = T[n][u][v], unnormalised, in
    the order rank (3), vertical, row, column (9 each), extended rank (10).

    cofS[n, i, j] = cofactor (i, j) of the slice T[n], from ``slice_cofactors`` (n = 0..4,
    cyclically). The vectors of the column family are the rows of the slices (their cross
    products: rows of cofS), of the row family the columns (columns of cofS), of the vertical
    family the columns of U[u] = T[:, u, :] (columns of cof(U[u])). The extended rank
    constraints, the coefficients of det(l1 T[0] + l2 T[1] + l3 T[2]), come from the
    multilinearity of det in the rows: the coefficient of l_a^2 l_b is sum_t det(T[a] with
    row t replaced by T[b][t]) = sum_t E_col[b, t, a, t], and that of l0 l1 l2 is
    det(T[0] + T[1] + T[2]) less the other nine (their sum at l = (1, 1, 1)).
    """
    b = X.shape[3]
    res: Array = np.empty((40, b)) if out is None else out
    # 54 numbers per item per table, over the caller's block of at most CHUNK items (built
    # 2048 at a time they had been 1.05x faster: not worth a second block size)
    _tables_block(X, cofS, _pairs(cofS, 0), res, _Tables(b))
    np.einsum("njb,njb->nb", X[:, 0], cofS[:3, 0], out=res[0:3])     # det T[n]
    res[30:33] = res[0:3]
    # l0 l1 l2: det(T[0] + T[1] + T[2]) is the sum of all ten coefficients (l = (1, 1, 1)),
    # so this one is that determinant less the other nine (its rounding error is of order
    # eps |T[0] + T[1] + T[2]|^3, as the six mixed determinants' sum it replaces was of eps |T|^3)
    S = X[0] + X[1]
    S += X[2]
    np.subtract(det0(S[0], S[1], S[2]), np.add.reduce(res[30:39], axis=0), out=res[39])
    return res


def lines_rank_two(L: Array, tol: float) -> tuple[Array, Array]:
    """For triples of unit vectors L[component, n, B] (the rows of 3x3 matrices M):
    (certainly s2 > tol s1, certainly s2 <= tol s1), from ``rank_two_bounds``."""
    c01, c02, c12 = dot0(L[:, 0], L[:, 1]), dot0(L[:, 0], L[:, 2]), dot0(L[:, 1], L[:, 2])
    return rank_two_bounds(c01 * c01 + c02 * c02 + c12 * c12, tol)


def rank_two_bounds(squares: Array, tol: float) -> tuple[Array, Array]:
    """(certainly s2 > tol s1, certainly s2 <= tol s1) for a matrix M of three unit rows
    l_i, from ``squares`` = sum_{i<j} (l_i . l_j)^2.

    The cofactor rows of M are the cross products of pairs of rows, so for unit rows
    e2 = |cof M|_F^2 = (s1 s2)^2 + (s1 s3)^2 + (s2 s3)^2 = 3 - squares, and s1^2 lies in
    [1, 3] (|M|_F^2 = 3), (s1 s2)^2 in [e2 / 3, e2]: s2 / s1 = s1 s2 / s1^2 lies in
    [sqrt(e2 / 3) / 3, sqrt(e2)], with a margin of 1e-3 for the rounding of 1 - c^2 near
    parallel lines. Where neither holds the caller takes the SVD."""
    surely = (3.0 * math.sqrt(3.0) * tol / (1.0 - 1e-3)) ** 2    # e2 above: s2 > tol s1
    never = (tol / (1.0 + 1e-3)) ** 2                             # e2 at most: s2 <= tol s1
    return squares < 3.0 - surely, squares >= 3.0 - never
