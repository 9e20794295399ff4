"""The 42 residuals of docs/conventions.md §2 over blocks of tensors in the component-major
layout of ``_kernels`` (the core dimensions first, the items last): the degree-six families from
tables of pair products, the degree-three ones from the cofactors of the slices, and the rank-2
tests of the null lines by bounds (``constraints`` walks a batch block by block and calls them)."""

from __future__ import annotations

import math

import numpy as np

from ._arrays import Array
from ._kernels import _N1, _N2, det0, dot0

UNORDERED = ((0, 1), (0, 2), (1, 2))


def _factor_views(V: Array, W: Array) -> tuple[Array, Array]:
    """The views V[4 - i - alpha, 4 - j - beta] (2, 2, 3, 3, 3, b) and W[3 - i + alpha, 2 - j]
    (2, 3, 3, 3, b) of the C-contiguous V (5, 5, 3, b) and W (5, 3, 3, b) whose entries repeat
    cyclically (the table ``F`` below), read only by the einsum. Made by the ndarray
    constructor, about 1.5 us a view (``as_strided`` costs about 9)."""
    v0, v1, v2, v3 = V.strides
    w0, w1, w2, w3 = W.strides
    Vv: Array = np.ndarray((2, 2, 3, 3) + V.shape[2:], V.dtype, buffer=V,
                           offset=4 * v0 + 4 * v1, strides=(-v0, -v1, -v0, -v1, v2, v3))
    Wv: Array = np.ndarray((2, 3, 3) + W.shape[2:], W.dtype, buffer=W,
                           offset=3 * w0 + 2 * w1, strides=(w0, -w0, -w1, w2, w3))
    return Vv, Wv


# The nine residuals of a family, pair (k, l) over s outer, (k', l') over t inner (both in
# UNORDERED order), are Q = (d.Z)(a.W) - (c.W)(b.Z) with the dot products
# E[s, t, s', m] = V[s][t] . W[s'][m] of docs/conventions.md §2 (a = V[k][k'], b = V[l][k'],
# c = V[k][l'], d = V[l][l'], W[s'][m] the cofactor vectors, m the index not in (k', l')):
# d.Z = E[l, l', k, m], a.W = E[k, k', l, m], c.W = E[k, l', l, m], b.Z = E[l, k', k, m].
# Written with the pairs as cyclic pairs (p, p + 1), p = 3 - i for the i-th of UNORDERED
# (so (0, 2) as (2, 0), whose residual is the negative: swapping k and l, or k' and l',
# negates Q), the four factors are the blocks F[alpha, beta] of one table
#   F[alpha, beta, i, j] = V[4 - i - alpha][4 - j - beta] . W[3 - i + alpha][2 - j]
# (indices of V mod 3 from repeated entries): Q = F[0, 0] F[1, 1] - F[1, 0] F[0, 1], with
# the rows of i or j = 1 but not both negated. All 36 dot products between different
# slices are used once, each residual's four factors are contiguous blocks of nine rows:
# one einsum over strided views, three products and one negation at every size, no gather.
# sum_t T[b, t] . cofS[a, t] is the coefficient of l_a^2 l_b (a != b) of
# det(l1 T[0] + l2 T[1] + l3 T[2]): its off-diagonal entries (a, b) in row order, (0, 1),
# (0, 2), (1, 0), (1, 2), (2, 0), (2, 1), are in the extended rank residuals' order.


def _off_diagonal(A: Array) -> Array:
    """The six off-diagonal entries (2, 3, ...) of a 3x3 table A (3, 3, ...) in row order:
    entries 1, 2, 3 and 5, 6, 7 of the flat table."""
    flat = A.reshape((9,) + A.shape[2:])
    return flat[1:9].reshape((2, 4) + A.shape[2:])[:, :3]


class _Tables:
    """Work arrays of ``_tables_block`` for blocks of up to ``size`` items, reused from family
    to family (fresh arrays each time would leave the L2 cache).

    V holds the vectors V[s][t] of a family repeated cyclically in both indices (5, 5, 3),
    W its cofactor vectors W[s'][m], repeated cyclically in s' (5, 3, 3); F the table of the
    four factors (2, 2, 3, 3) of the nine residuals."""

    def __init__(self, size: int) -> None:     # size = the block's b: the views need C order
        self.F = np.empty((2, 2, 3, 3, size))
        self.tmp = np.empty((3, 3, size))
        self.V = np.empty((5, 5, 3, size))
        self.W = np.empty((5, 3, 3, size))
        self.C = np.empty((3, 3, 3, size))

    def load_V(self, X: Array, b: int) -> None:
        """V[s][t] = X[s, t] for s, t in 0..4 (mod 3)."""
        V = self.V[..., :b]
        np.copyto(V[:3, :3], X)
        V[:3, 3:] = V[:3, :2]
        V[3:] = V[:2]

    def family(self, W: Array, res: Array, b: int) -> None:
        """The nine residuals (9, b) into res of the family whose vectors are in V and whose
        cofactor vectors are W (5, 3, 3, b), repeated cyclically in its first index."""
        V = self.V[..., :b]
        F = self.F[..., :b]
        np.einsum("abijcn,aijcn->abijn", *_factor_views(V, W), out=F)
        r = res.reshape((3, 3, b))
        np.multiply(F[0, 0], F[1, 1], out=r)
        tmp = self.tmp[..., :b]
        np.multiply(F[1, 0], F[0, 1], out=tmp)
        r -= tmp
        flat = res[1:8:2]
        np.negative(flat, out=flat)


def _tables_block(X: Array, cofS: Array, res: Array, work: _Tables) -> None:
    """The degree-six residuals and the l_a^2 l_b coefficients of a few items (``_Tables``):
    column family V[s][t] = T[s, t, :] with the rows of cofS; row family V[s][t] = T[s, :, t]
    with the columns of cofS; vertical V[s][t] = T[:, s, t] with the columns of cof(U[u]),
    U[u][n][v] = T[n, u, v] (W[u, j, i] = cof(U[u])[i, j])."""
    b = X.shape[3]
    W, C = work.W[..., :b], work.C[..., :b]
    work.load_V(X, b)
    work.family(cofS, res[21:30], b)
    tr = work.tmp[..., :b]
    np.einsum("btcn,atcn->abn", X, cofS[:3], out=tr)
    np.copyto(res[33:39].reshape((2, 3, b)), _off_diagonal(tr))
    XT = X.transpose(0, 2, 1, 3)
    work.load_V(XT, b)                                    # V[n, v] = T[n, :, v]
    np.copyto(W[:3], cofS[:3].transpose(0, 2, 1, 3))
    W[3:] = W[:2]
    work.family(W, res[12:21], b)
    # C[i, j, u] = cof(U[u])[i, j]: row i is U[u][i + 1] x U[u][i + 2], crossed over j
    V = work.V[..., :b]
    a, c = V[1:4, :3], V[2:5, :3]
    for j in range(3):
        j1, j2 = _N1[j], _N2[j]
        np.multiply(a[:, j1], c[:, j2], out=C[:, j])
        C[:, j] -= a[:, j2] * c[:, j1]
    np.copyto(W[:3], C.transpose(2, 1, 0, 3))
    W[3:] = W[:2]
    work.load_V(X.transpose(1, 2, 0, 3), b)
    work.family(W, res[3:12], b)


def polynomial_residuals(X: Array, cofS: Array, out: Array | None = None) -> Array:
    """The 40 polynomial residuals (40, B) of X[n, u, v, b] = T[n][u][v], unnormalised, in
    the order rank (3), vertical, row, column (9 each), extended rank (10).

    cofS[n, i, j] = cofactor (i, j) of the slice T[n], from ``slice_cofactors`` (n = 0..4,
    cyclically). The vectors of the column family are the rows of the slices (their cross
    products: rows of cofS), of the row family the columns (columns of cofS), of the vertical
    family the columns of U[u] = T[:, u, :] (columns of cof(U[u])). The extended rank
    constraints, the coefficients of det(l1 T[0] + l2 T[1] + l3 T[2]), come from the
    multilinearity of det in the rows: the coefficient of l_a^2 l_b is sum_t det(T[a] with
    row t replaced by T[b][t]) = sum_t T[b][t] . cofS[a][t], and that of l0 l1 l2 is
    det(T[0] + T[1] + T[2]) less the other nine (their sum at l = (1, 1, 1)).
    """
    b = X.shape[3]
    res: Array = np.empty((40, b)) if out is None else out
    # 36 numbers per item per table, over the caller's block of at most CHUNK items (built
    # 2048 at a time they had been 1.05x faster: not worth a second block size)
    _tables_block(X, cofS, res, _Tables(b))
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
