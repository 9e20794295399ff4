"""Component-major kernels for large batches.

The public functions of this package take arrays whose batch dimensions come first and whose
small core dimensions (3, 4, 3x3x3) come last. Over a large batch that layout makes every numpy
call loop over tiny trailing axes. The kernels here take the transpose: the core dimensions
first and the batch as the LAST, contiguous axis, so that each numpy call runs one long SIMD
loop over the items. ``to_cm`` and ``from_cm`` move a block of at most CHUNK items between the
two layouts; callers walk a batch block by block so that the temporaries stay in cache, and
keep their trailing-axis code for batches of fewer than SMALL items (there fewer numpy calls
matter more than long loops).

A block of tensors is held as X[n, u, v, b] = T_b[n][u][v]; ``slices`` views it as the 3x3
matrices A[u, v, n, b] of the slices; a stack of 3x3 matrices in general is an array
A[i, j, ...] with the batch last.

Null vectors of 3x3 matrices are read off the cofactor matrix where that is as accurate as
LAPACK (the results equal ``np.linalg.svd``'s to rounding), and flagged for the SVD where it is
not. For A = U S V^T, cof(A) = det(A) A^-T = U diag(s2 s3, s1 s3, s1 s2) V^T up to the signs of
the columns: its rows, the cross products of pairs of rows of A, are right null vectors of A
when A has rank 2, and its columns (cross products of columns) left null vectors. The column of
largest norm is off u3 by an angle below about sqrt(3) rho, rho = s3 / s2; v = cof^T u / |.|
is off v3 by sqrt(3) rho^2, u = cof v / |.| off u3 by sqrt(3) rho^3, and so on: every item
takes these two half power steps, and the few whose bound sqrt(3) rho^h exceeds STEP_TARGET
take more. rho is bounded from invariants: s1 s2 s3 = |det A|, s1^2 + s2^2 + s3^2 = |A|_F^2,
(s1 s2)^2 + (s1 s3)^2 + (s2 s3)^2 = |cof A|_F^2 (singular values follow the same way, with
s1^2 - s2^2 from A^T A restricted to the plane orthogonal to v3). An item with rho > RHO_MAX,
or with s2 / s1 below a separation (where the cofactors lose relative accuracy), is flagged
(``ok`` False) and its caller takes the SVD's.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from typing import Any

import numpy as np

from ._arrays import Array

# Items per block. Larger blocks mean fewer numpy calls per item, smaller ones keep a block's
# temporaries in the L2 cache. On an Intel Xeon with 2 MB of L2, in-process A/B, calls
# alternating, with malloc as the service sets it (app/allocator.py): against 2048, 4096 took
# 0.93-0.98x the time at N = 100,000 (the 42 constraints 0.958, construction 0.978, epipoles
# and F's 0.930) and 0.93-1.03x at 3,000-10,000 (construction at 10,000 1.027); against 8192,
# 2048 had been about 10% faster for the constraints and 20% for the construction. With
# glibc's default thresholds 4096 was 5-40% slower at 10,000: its blocks were faulted in
# again each time. On an AMD EPYC with 512 KB of L2 (N = 100,000, best of 5 in two runs,
# 4096 against the others): 2048 took 1.08-1.29x the time, 1024 1.34-1.62x, and 8192 was
# 0.88-1.03x for the construction, 0.72-0.97x for the constraints (0.72 against a slow
# turn of 4096) and 0.90-0.93x for the epipoles and F's: CHUNK stays 4096, within about 10%
# of the best on both hosts, where 8192 was 10-20% behind on the Intel one.
# The tables of the degree-six residuals (54 numbers per item each) are built TABLE_BLOCK
# items at a time (4096 there: 1.05x).
CHUNK = 4096
TABLE_BLOCK = 2048
# Batches of fewer items than this keep the trailing-axis code.
SMALL = 24

# Half power steps are taken until sqrt(3) rho ** h <= STEP_TARGET for every item.
STEP_TARGET = 1e-16
# Flagged for the SVD: s3 / s2 above RHO_MAX, or s2 / s1 below the separation.
RHO_MAX = 1e-2
SEPARATION = 1e-4
# |A|_F^2 below this is flagged for the SVD: the first half step's vector cof^T u, of norm
# about |A|_F^4 (at least 1e-8 of it where ok), would have a squared norm that underflows (with
# 1e-140 a slice of norm 1e-60 got zero null lines).
TINY = 1e-70
MAX_STEPS = 8

_N1 = (1, 2, 0)
_N2 = (2, 0, 1)


# --- layout ---------------------------------------------------------------------------------

def chunks(m: int, size: int | None = None) -> list[tuple[int, int]]:
    """(start, stop) of the blocks of at most ``size`` (default CHUNK) of m items."""
    step = CHUNK if size is None else size
    return [(s, min(s + step, m)) for s in range(0, m, step)]


def to_cm(a: Array, start: int, stop: int, core: tuple[int, ...],
          axes: tuple[int, ...] | None = None) -> Array:
    """Items start:stop of a flat batch ``a`` (M, *core) as a contiguous block whose last
    axis is the item; ``axes`` permutes the core axes (default: in order)."""
    block = a[start:stop].reshape((stop - start,) + core)
    order = tuple(1 + i for i in (axes if axes is not None else range(len(core)))) + (0,)
    if math.prod(core) < 24:
        out: Array = np.ascontiguousarray(block.transpose(order))
        return out
    # many components: 512 items at a time, whose strided reads stay in cache
    src = block.transpose(order)
    out = np.empty(src.shape)
    for s in range(0, stop - start, 512):
        np.copyto(out[..., s:s + 512], src[..., s:s + 512])
    return out


def from_cm(out: Array, start: int, block: Array) -> None:
    """Write a (*core, B) block into items start:start+B of a flat (M, *core) array."""
    b = block.shape[-1]
    out[start:start + b] = np.moveaxis(block, -1, 0)


def tensors_block(flat: Array, start: int, stop: int) -> Array:
    """X[n, u, v, b] = T_b[n][u][v] for items start:stop of flat tensors (M, 3, 3, 3)."""
    return to_cm(flat, start, stop, (3, 3, 3))


def slices(X: Array) -> Array:
    """The slices T[n] of a block X[n, u, v, b] as 3x3 matrices A[u, v, n, b] (a view)."""
    return X.transpose(1, 2, 0, 3)


def slice_cofactors(X: Array) -> Array:
    """cofS[n, i, j, b]: the cofactors of the slices of a block X[n, u, v, b], for n = 0..4
    with cofS[3], cofS[4] repeating cofS[0], cofS[1] (the pair tables of
    ``polynomial_residuals`` read the slices cyclically); cofS[:3] are the cofactors."""
    cof = np.empty((5,) + X.shape[1:])
    cofactors(slices(X), out=slices(cof[:3]))
    cof[3:] = cof[:2]
    return cof


# --- small linear algebra over the leading axes --------------------------------------------

def cross0(a: Array, b: Array) -> Array:
    """Cross product over the FIRST axis of (3, ...) arrays."""
    out: Array = np.empty((3,) + np.broadcast_shapes(a.shape[1:], b.shape[1:]))
    np.multiply(a[1], b[2], out=out[0])
    out[0] -= a[2] * b[1]
    np.multiply(a[2], b[0], out=out[1])
    out[1] -= a[0] * b[2]
    np.multiply(a[0], b[1], out=out[2])
    out[2] -= a[1] * b[0]
    return out


def dot0(a: Array, b: Array) -> Array:
    """Sum over the first axis of a * b, for (3, ...) arrays: a[0] b[0] + a[1] b[1] +
    a[2] b[2], in that order (one einsum, the same numbers as the three products)."""
    out: Array = np.einsum("i...,i...->...", a, b)
    return out


def det0(a: Array, b: Array, c: Array) -> Array:
    """d(a, b, c) for (3, ...) arrays: the determinant with columns a, b, c."""
    return dot0(a, cross0(b, c))


def unit0(v: Array) -> Array:
    """v / |v| over the first axis; zero vectors stay zero."""
    n = np.sqrt(np.einsum("i...,i...->...", v, v))
    out: Array = v / np.where(n > 0, n, 1.0)
    return out


def cofactors(A: Array, out: Array | None = None) -> Array:
    """cof(A) of 3x3 matrices A[i, j, ...]: row i is A[i+1] x A[i+2], column j is
    A[:, j+1] x A[:, j+2] (indices mod 3), so that A cof(A)^T = det(A) I. ``out``, when
    given, is a view in which out[i, j] receives entry (i, j)."""
    cof: Array = np.empty((3, 3) + A.shape[2:]) if out is None else out
    for i in range(3):
        i1, i2 = _N1[i], _N2[i]
        for j in range(3):
            j1, j2 = _N1[j], _N2[j]
            c = cof[i, j]
            np.multiply(A[i1, j1], A[i2, j2], out=c)
            c -= A[i1, j2] * A[i2, j1]
    return cof


def largest_column(M: Array, norms: Array) -> Array:
    """Of the columns M[:, j] (3, ...) of 3x3 matrices M[i, j, ...], with squared norms
    norms[j], the largest one (the first of equal ones): M times the indicator of that
    column, one einsum (multiplying by 0 and 1 is exact, and faster than np.where here)."""
    n0, n1, n2 = norms
    t1 = n1 > n0
    t2 = n2 > np.maximum(n0, n1)
    pick = np.empty((3,) + np.shape(n0))
    np.logical_not(t1 | t2, out=pick[0], casting="unsafe")
    np.greater(t1, t2, out=pick[1], casting="unsafe")              # t1 and not t2
    np.copyto(pick[2], t2, casting="unsafe")
    out: Array = np.einsum("ij...,j...->i...", M, pick)
    return out


class Nulls:
    """Unit null vectors of 3x3 matrices A[i, j, ...] from their cofactors.

    right, left : (3, ...)   v3 and u3 (left only when asked for)
    ok          : (...)      False where the caller must take the SVD's instead
    det, p, s3  : (...)      det(A), s1 s2 and s3
    cof         : (3, 3, ...)
    """

    __slots__ = ("A", "cof", "det", "frob2", "left", "ok", "p", "right", "s3")

    def __init__(self, A: Array, *, left: bool = True, separation: float = SEPARATION,
                 cof: Array | None = None, lines: tuple[Array, Array] | None = None) -> None:
        """``lines`` = (u3, v3) already found (for ``singular_and_second`` only)."""
        cof = cofactors(A) if cof is None else cof
        cols = np.einsum("ij...,ij...->j...", cof, cof)   # squared norms of the columns
        cof2 = cols[0] + cols[1] + cols[2]         # |cof|_F^2
        frob2 = np.einsum("ij...,ij...->...", A, A)  # |A|_F^2
        det = dot0(A[0], cof[0])
        adet = np.abs(det)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            # p = s1 s2 solves p^2 = |cof|_F^2 - s3^2 (|A|_F^2 - s3^2) with s3 = |det| / p;
            # from p = |cof|_F the relative error shrinks by about rho^2 per iteration
            # in place: over a block each temporary is a pass through memory
            p = np.sqrt(cof2)
            s3 = np.divide(adet, p)
            t = np.multiply(s3, s3)
            q = np.subtract(frob2, t)
            np.multiply(t, q, out=t)
            np.subtract(cof2, t, out=t)
            np.maximum(t, 0.0, out=t)
            np.sqrt(t, out=p)
            np.divide(adet, p, out=s3)
            # an upper bound of rho = s3 / s2 = s3 s1 / p (s1 <= |A|_F), within sqrt(2)
            rho = np.multiply(s3, s3, out=t)
            np.subtract(frob2, rho, out=rho)
            np.sqrt(rho, out=rho)
            rho *= s3
            rho /= p
            ok = np.greater(frob2, TINY)
            ok &= np.greater(p, np.multiply(frob2, separation, out=q))
            ok &= np.less_equal(rho, RHO_MAX)
            r = float(np.max(rho, where=ok, initial=0.0))
            n = 1
            while n < 1 + MAX_STEPS and r ** (2 * (n + 1)) > STEP_TARGET:
                p = np.sqrt(np.maximum(cof2 - s3 * s3 * (frob2 - s3 * s3), 0.0))
                s3 = adet / p
                n += 1
        if lines is not None:
            self.left, self.right = lines
            self.A, self.cof, self.det, self.frob2, self.p, self.s3, self.ok = (
                A, cof, det, frob2, p, s3, ok)
            return
        # u0, the column of cof of largest norm, is off u3 by an angle below sqrt(3) rho;
        # v1 = cof^T u0 / |.| by sqrt(3) rho^2, u2 = cof v1 / |.| by sqrt(3) rho^3, and so on:
        # half steps alternate until the last two are within STEP_TARGET, all items taking
        # two (enough for rho < 1e-8) and the rest taking theirs on the subset that needs them.
        u = largest_column(cof, cols)
        v = unit0(np.einsum("ij...,i...->j...", cof, u))
        u = unit0(np.einsum("ij...,j...->i...", cof, v))
        if r > 0 and np.sqrt(3.0) * r * r > STEP_TARGET:
            with np.errstate(divide="ignore", invalid="ignore"):
                need = np.where(ok, np.ceil(np.log(STEP_TARGET / np.sqrt(3.0)) / np.log(rho)),
                                0.0)
            h = 2
            while h < MAX_STEPS:
                more = need > h
                count = int(np.count_nonzero(more))
                if count == 0:
                    break
                if 4 * count < more.size:     # few: finish them on their own
                    where = np.nonzero(more)
                    at: tuple[Any, ...] = (slice(None), *where)
                    c = cof[(slice(None),) + at]
                    su, sv = u[at], v[at]
                    for step in range(h, int(min(np.max(need[where]), MAX_STEPS))):
                        if step % 2:
                            su = unit0(np.einsum("ijk,jk->ik", c, sv))
                        else:
                            sv = unit0(np.einsum("ijk,ik->jk", c, su))
                    u[at], v[at] = su, sv
                    break
                if h % 2:
                    u = unit0(np.einsum("ij...,j...->i...", cof, v))
                else:
                    v = unit0(np.einsum("ij...,i...->j...", cof, u))
                h += 1
        self.right = v
        if left:
            self.left = u
        self.A, self.cof, self.det, self.frob2, self.p, self.s3, self.ok = (
            A, cof, det, frob2, p, s3, ok)

    def singular_and_second(self) -> tuple[Array, Array, Array]:
        """Singular values (3, L), largest first, and the second right and left singular
        vectors v2, u2 (3, L) paired as A v2 = s2 u2; needs ``left``."""
        with np.errstate(divide="ignore", invalid="ignore"):   # NaN where not ok
            return self._singular_and_second()

    def _singular_and_second(self) -> tuple[Array, Array, Array]:
        A, v, p, s3 = self.A, self.right, self.p, self.s3
        s12 = self.frob2 - s3 * s3
        # Km = A^T A - m (I - v v^T) - s3^2 v v^T = (D / 2) (v1 v1^T - v2 v2^T), with
        # m = (s1^2 + s2^2) / 2 and D = s1^2 - s2^2 = sqrt(2) |Km|_F: D without cancellation
        Km = np.einsum("ki...,kj...->ij...", A, A)
        m = 0.5 * s12
        Km += (m - s3 * s3) * (v[:, None] * v[None, :])
        for j in range(3):
            Km[j, j] -= m
        D = np.sqrt(2.0 * np.einsum("ij...,ij...->...", Km, Km))
        s1 = np.sqrt(0.5 * (s12 + D))
        s2 = p / s1
        # Km - (D / 2)(I - v v^T) = -D v2 v2^T: its column of largest diagonal entry is v2
        M2 = Km + (0.5 * D) * (v[:, None] * v[None, :])
        for j in range(3):
            M2[j, j] -= 0.5 * D
        v2 = unit0(largest_column(M2, np.abs(np.einsum("jj...->j...", M2))))
        # u2 = +-(u3 x u1) with u1 = A v1 / s1, v1 = v2 x v3, signed so that A v2 = s2 u2
        # (A v2 / s2 itself would lose a factor s1 / s2 in accuracy)
        u1 = unit0(np.einsum("ij...,j...->i...", A, cross0(v2, v)))
        u2 = cross0(self.left, u1)
        sign = np.sign(dot0(np.einsum("ij...,j...->i...", A, v2), u2))
        u2 *= np.where(sign == 0, 1.0, sign)
        return np.stack([s1, s2, s3]), v2, u2


# --- the polynomial constraints of docs/conventions.md §2 ------------------------------------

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
    work = _Tables(min(b, TABLE_BLOCK))
    cof_pairs = _pairs(cofS, 0)
    for start in range(0, b, TABLE_BLOCK):      # 54 numbers per item per table: in blocks
        sl = slice(start, min(start + TABLE_BLOCK, b))
        _tables_block(X[..., sl], cofS[..., sl], cof_pairs[..., sl], res[:, sl], work)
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


# --- construction (eq. 22 of docs/conventions.md) --------------------------------------------

_RA, _RB = [1, 2, 0], [2, 0, 1]          # PAIRS: the rows of the n-th projection ray


def row_minors(P: Array) -> Array:
    """s[n, k, B]: the 2x2 minors s_cd = a_c b_d - a_d b_c, (c, d) in the order
    (01, 02, 03, 12, 13, 23), of the rows (a, b) = PAIRS[n] of cameras P[row, col, B]."""
    s = np.empty((3, 6) + P.shape[2:])
    _minors_into(P, [s[:, k] for k in range(6)])
    return s


def _minors_into(P: Array, out: list[Array]) -> None:
    """Write the k-th row minor of ``row_minors`` into out[k] (3, B)."""
    A, Bm = P[_RA], P[_RB]
    for m, (c, d) in zip(out, _MINOR_PAIRS, strict=True):
        np.multiply(A[:, c], Bm[:, d], out=m)
        m -= A[:, d] * Bm[:, c]


def tensor_block(Pi: Array, Pj: Array, Pk: Array, s: Array | None = None) -> Array:
    """X[n, u, v, B] = det[P_i[PAIRS[n]]; P_j[u]; P_k[v]] for cameras P[row, col, B].

    As in the C floor: the minors s of the n-th pair of rows of P_i and the row c = P_j[u]
    give the point w common to the three planes (the signed 3x3 minors of [a; b; c]), and
    T[n][u][v] = w . P_k[v] expands the 4x4 determinant along its last row. ``s`` may hold
    ``row_minors(Pi)`` already."""
    # w[n, u] = M[n] P_j[u] with M[n] the 4x4 skew matrix of the minors of the n-th ray
    M = _skew_of_rows(Pi) if s is None else _skew_of_minors(s)
    w = np.einsum("ncdb,udb->nucb", M, Pj)
    out: Array = np.einsum("nucb,vcb->nuvb", w, Pk)
    return out


def _skew_of_minors(s: Array) -> Array:
    """M[n, r, c, B]: the skew matrices of the row minors s[n, k, B] (``row_minors``)."""
    M = np.empty((3, 4, 4) + s.shape[2:])
    for k, (r, c) in enumerate(_SKEW_AT):
        M[:, r, c] = s[:, k]
    return _skewed(M)


def _skew_of_rows(P: Array) -> Array:
    """``_skew_of_minors(row_minors(P))``, each minor computed in its place in M (0.81-0.83x
    the time of the construction of 100,000 tensors, in turns: no array of minors, and half
    as many copies)."""
    M = np.empty((3, 4, 4) + P.shape[2:])
    _minors_into(P, [M[:, r, c] for r, c in _SKEW_AT])
    return _skewed(M)


def _skewed(M: Array) -> Array:
    """M with its diagonal zeroed and the negatives of its _SKEW_AT entries transposed."""
    for r in range(4):
        M[:, r, r] = 0.0
    for r, c in _SKEW_AT:
        np.negative(M[:, r, c], out=M[:, c, r])
    return M


# The 2x2 minors s_cd of two rows, in the order of ``row_minors``, and where each stands with
# a plus sign in the skew matrix M (minus at the transposed place) with M x = the point common
# to the two planes and the plane x
_MINOR_PAIRS = ((0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3))
_SKEW_AT = ((3, 2), (1, 3), (2, 1), (3, 0), (0, 2), (1, 0))


# --- decomposition (Props. 18-19, Hartley & Zisserman Alg. 15.1) ----------------------------

# The common point of three null lines is read off their cofactors only where the triple has
# s2 / s1 above this: there the smallest eigenvector of sum l l^T (what eigh gives) agrees
# with it to eps (s1 / s2)^2 <= 1e-12.
COMMON_SEPARATION = 1e-2


def common_points(L: Array, R: Array) -> tuple[Array, Array, Array]:
    """e21, e31 (3, B): unit points on the three left lines L[component, n, B] and on the
    three right lines R; and ``ok`` (2, B), False where the caller must use eigh instead."""
    A = np.stack([L, R], axis=2).transpose(1, 0, 2, 3)    # rows n, columns component
    nulls = Nulls(A, left=False, separation=COMMON_SEPARATION)
    return nulls.right[:, 0], nulls.right[:, 1], nulls.ok


def _unit9(F: Array) -> Array:
    n = np.sqrt(np.einsum("ij...,ij...->...", F, F))
    out: Array = F / np.where(n > 0, n, 1.0)
    return out


def fundamentals_block(X: Array, e21: Array, e31: Array) -> tuple[Array, Array, Array, Array]:
    """F12 = [e21]x [T[n] e31]_n, F13 = [e31]x [T[n]^T e21]_n (unit, [row, column, B]), and
    the columns Xc = [T[n] e31]_n, Yt = [T[n]^T e21]_n, for X[n, u, v, B]."""
    Xc = np.einsum("nuvb,vb->unb", X, e31)
    Yt = np.einsum("nuvb,ub->vnb", X, e21)
    return _unit9(cross0(e21[:, None], Xc)), _unit9(cross0(e31[:, None], Yt)), Xc, Yt


def cameras_block(e21: Array, e31: Array, Xc: Array, Yt: Array) -> tuple[Array, Array]:
    """Canonical cameras [camera, row, column, B] (P1 = [I|0], P2 = [Xc | e21],
    P3 = [(e31 e31^T - I) Yt | e31]) and the Y of P3."""
    Y = e31[:, None] * np.einsum("vnb,vb->nb", Yt, e31)[None] - Yt
    P = np.zeros((3, 3, 4) + e21.shape[1:])
    for r in range(3):
        P[0, r, r] = 1.0
    P[1, :, :3], P[1, :, 3] = Xc, e21
    P[2, :, :3], P[2, :, 3] = Y, e31
    return P, Y


def rebuild_block(X: Array, e21: Array, e31: Array, Xc: Array, Y: Array) -> Array:
    """min_s |T - s T(P)| / |T| (B,) for the canonical cameras, whose tensor is Hartley's form
    T(P)[n] = Xc[:, n] e31^T - e21 Y[:, n]^T (eq. 22 for P1 = [I|0])."""
    Rt = (Xc.transpose(1, 0, 2)[:, :, None] * e31[None, None]
          - e21[None, :, None] * Y.transpose(1, 0, 2)[:, None, :])
    t = X / np.sqrt(np.einsum("nuvb,nuvb->b", X, X))
    r = _unit27(Rt)
    c = np.einsum("nuvb,nuvb->b", t, r)
    d = t - c * r
    out: Array = np.sqrt(np.einsum("nuvb,nuvb->b", d, d))
    return out


def _unit27(X: Array) -> Array:
    n = np.sqrt(np.einsum("nuvb,nuvb->b", X, X))
    out: Array = X / np.where(n > 0, n, 1.0)
    return out


# --- cameras ----------------------------------------------------------------------------

# Singular values of a 3x4 camera from invariants are taken where the roots of its cubic
# are this far apart (relative), and where s1^2 / (s2 s3), which bounds the relative error
# of |C| = s1 s2 s3 in units of eps, is below CAMERA_SPREAD; elsewhere the SVD.
CAMERA_GAP = 1e-3
CAMERA_SPREAD = 1e4


def camera_singular(P: Array, minors: Array, C: Array) -> tuple[Array, Array, Array]:
    """s1, s3 and ``ok`` (cam, B) of cameras P[cam, row, col, B] with their row minors
    minors[n, k, cam, B] and centres C[4, cam, B].

    The eigenvalues l1 >= l2 >= l3 of P P^T are the roots of l^3 - F l^2 + e2 l - c with
    F = |P|_F^2, e2 = the sum of the squared 2x2 minors, c = |C|^2 (Cauchy-Binet): l1 from
    the trigonometric formula refined by two Newton steps (its relative error is about
    3 eps / (gap12 gap13)), then l2 + l3 = (e2 - c / l1) / l1 and l2 l3 = c / l1, so that
    s3 = |C| / (s1 s2) keeps the relative accuracy of |C|.
    """
    F = np.einsum("arcb,arcb->ab", P, P)
    e2 = np.einsum("nkab,nkab->ab", minors, minors)
    c = np.einsum("iab,iab->ab", C, C)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        q = F / 3.0
        p = np.sqrt(np.maximum(F * F - 3.0 * e2, 0.0)) / 3.0
        r = -(((q - F) * q + e2) * q - c) / (2.0 * p * p * p)
        lam = q + 2.0 * p * np.cos(np.arccos(np.clip(r, -1.0, 1.0)) / 3.0)
        for _ in range(2):
            lam = lam - (((lam - F) * lam + e2) * lam - c) / ((3.0 * lam - 2.0 * F) * lam + e2)
        pi = c / lam
        sigma = (e2 - pi) / lam
        D = np.sqrt(np.maximum(sigma * sigma - 4.0 * pi, 0.0))
        l2 = 0.5 * (sigma + D)
        l3 = pi / l2
        ok = ((lam - l2 >= CAMERA_GAP * lam) & (D >= CAMERA_GAP * sigma)
              & (lam <= CAMERA_SPREAD * np.sqrt(l2 * l3)) & (c > 0) & np.isfinite(lam))
    return np.sqrt(lam), np.sqrt(l3), ok
