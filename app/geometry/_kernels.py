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

That algorithm is one lanes formula, ``null_vectors`` (docs/architecture.md): each entry a
Python float for one matrix (a request's three slices and two triples of null lines,
``_nulls_one``) or an array over the items of a block (``Nulls``), the extra half steps under
masks, so one tensor's null lines are a batch's bit for bit.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from ._arrays import ARRAYS, FLOATS, Array, Lanes
from ._arrays import CHUNK as CHUNK  # the block size of _arrays, which callers read here
from ._arrays import SMALL as SMALL  # the threshold of _arrays, which callers read here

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


_NORM_SPEC = {1: "i...,i...->...", 2: "ij...,ij...->...", 3: "ijk...,ijk...->..."}


def unit0(v: Array, axes: int = 1) -> Array:
    """v / |v| over the first ``axes`` axes (the core's items last; ``_arrays.unit`` over the
    last axes, items first); zero items stay zero."""
    n = np.sqrt(np.einsum(_NORM_SPEC[axes], v, v))
    out: Array = v / np.where(n > 0, n, 1.0)
    return out


def cofactors(A: Array, out: Array | None = None) -> Array:
    """cof(A) of 3x3 matrices A[i, j, ...]: row i is A[i+1] x A[i+2], column j is
    A[:, j+1] x A[:, j+2] (indices mod 3), so that A cof(A)^T = det(A) I. ``out``, when
    given, is a view in which out[i, j] receives entry (i, j)."""
    cof: Array = np.empty((3, 3) + A.shape[2:]) if out is None else out
    # entries beyond about 1e154 overflow here: those items' null vectors are refused
    # (``null_vectors``: not ok) and taken from LAPACK, which scales them itself
    with np.errstate(over="ignore", invalid="ignore"):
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


# What ``null_vectors`` reads off one 3x3 matrix per lane, a plain tuple (a NamedTuple's
# construction cost a tenth of one matrix's floats): the unit left and right null vectors
# u3, v3 (three lanes each), ok (False where the caller must take the SVD's instead), det(A),
# |A|_F^2, p = s1 s2 and s3.
NullVectors = tuple[tuple[Any, Any, Any], tuple[Any, Any, Any], Any, Any, Any, Any, Any]


def _pick(m: Any, u: tuple[Any, ...], v: tuple[Any, ...]) -> tuple[Any, ...]:
    """Lane by lane, u where the mask m holds and v elsewhere (a selection, spelled per
    kind: np.where on arrays; on a float lane, the one item's choice)."""
    if isinstance(m, np.ndarray):
        return tuple(np.where(m, x, y) for x, y in zip(u, v, strict=True))
    return u if m else v


def null_vectors(a: Sequence[Any], lanes: Lanes = FLOATS, separation: float = SEPARATION,
                 cof: Sequence[Any] | None = None, vectors: bool = True,
                 singular: bool = False, left: bool = True) -> NullVectors:
    """The unit null vectors u3, v3 of 3x3 matrices A read off their cofactors (the module
    docstring), one matrix per lane: ``a`` its nine entries row-major, each a Python float
    (``lanes`` FLOATS) or an array over items (ARRAYS, under ``np.errstate`` for the lanes
    already refused). ``cof``, when given, are its cofactors, row-major. Without ``vectors``
    only ok, det, frob2, p and s3 are computed (the vectors are zeros); p and s3 are refined
    to the accuracy of the vectors (for ``Nulls.singular_and_second``) only if ``singular``.
    Without ``left`` u3 is zeros unless a lane takes more half steps than the first two (the
    second half step, u = cof v / |.|, is then not taken: v3 is the same bits either way).

    One formula for one matrix and for a block of them: the same operations in the same
    order on either kind, so a batch gives the bits of a loop. Masks, not branches: an item
    that needs more half steps (or refinements of p) than another takes them under its mask,
    and the computation stops when no lane needs more, or when every lane is refused (which
    is also what keeps a float lane from dividing by a zero it has refused).
    """
    a0, a1, a2, a3, a4, a5, a6, a7, a8 = a
    if cof is None:
        # cof[i][j] = A[i+1][j+1] A[i+2][j+2] - A[i+1][j+2] A[i+2][j+1] (indices mod 3)
        cof = (a4 * a8 - a5 * a7, a5 * a6 - a3 * a8, a3 * a7 - a4 * a6,
               a7 * a2 - a8 * a1, a8 * a0 - a6 * a2, a6 * a1 - a7 * a0,
               a1 * a5 - a2 * a4, a2 * a3 - a0 * a5, a0 * a4 - a1 * a3)
    c0, c1, c2, c3, c4, c5, c6, c7, c8 = cof
    sqrt, some = lanes.sqrt, lanes.some
    n0 = c0 * c0 + c3 * c3 + c6 * c6            # squared norms of the columns
    n1 = c1 * c1 + c4 * c4 + c7 * c7
    n2 = c2 * c2 + c5 * c5 + c8 * c8
    cof2 = n0 + n1 + n2                         # |cof|_F^2
    frob2 = (a0 * a0 + a1 * a1 + a2 * a2 + a3 * a3 + a4 * a4 + a5 * a5 + a6 * a6 + a7 * a7
             + a8 * a8)
    det = a0 * c0 + a1 * c1 + a2 * c2
    adet = abs(det)
    p = sqrt(cof2)
    zero = 0.0 * frob2
    ok = (frob2 > TINY) & (p > separation * frob2)
    if not some(ok):
        return ((zero, zero, zero), (zero, zero, zero), ok, det, frob2, p, zero)
    # p = s1 s2 solves p^2 = |cof|_F^2 - s3^2 (|A|_F^2 - s3^2) with s3 = |det| / p; from
    # p = |cof|_F the relative error shrinks by about rho^2 per iteration (the refined p is
    # at most the first, so the test of ok on it is the test on both)
    s3 = adet / p
    t = cof2 - s3 * s3 * (frob2 - s3 * s3)
    p = sqrt(t * (t > 0.0))
    ok = ok & (p > separation * frob2)
    if not some(ok):
        return ((zero, zero, zero), (zero, zero, zero), ok, det, frob2, p, zero)
    s3 = adet / p
    # an upper bound of rho = s3 / s2 = s3 s1 / p (s1 <= |A|_F), within sqrt(2)
    rest = frob2 - s3 * s3
    ok = ok & (rest >= 0.0)
    rho = s3 * sqrt(rest * (rest > 0.0)) / p
    ok = ok & (rho <= RHO_MAX)
    # p and s3 refined while rho^(2 (n + 1)) > STEP_TARGET (for the singular values)
    if singular:
        n = 1
        more = ok & (rho ** 4 > STEP_TARGET)
        while n < 1 + MAX_STEPS and some(more):
            t = cof2 - s3 * s3 * (frob2 - s3 * s3)
            pn = sqrt(t * (t > 0.0))
            p, s3 = _pick(more, (pn, adet / pn), (p, s3))
            n += 1
            more = more & (rho ** (2 * (n + 1)) > STEP_TARGET)
    if not vectors or not some(ok):
        return ((zero, zero, zero), (zero, zero, zero), ok, det, frob2, p, s3)
    # u0, the column of cof of largest norm (the first of equal ones), is off u3 by an angle
    # below sqrt(3) rho; v1 = cof^T u0 / |.| by sqrt(3) rho^2, u2 = cof v1 / |.| by
    # sqrt(3) rho^3, and so on: every item takes these two half steps, and those whose
    # sqrt(3) rho^h is still above STEP_TARGET take more, under their mask
    t1 = n1 > n0
    t2 = (n2 > n0) & (n2 > n1)
    if isinstance(t2, np.ndarray):
        u0, u1, u2 = _pick(t2, (c2, c5, c8), _pick(t1, (c1, c4, c7), (c0, c3, c6)))
    else:                    # one float lane: its column
        u0, u1, u2 = (c2, c5, c8) if t2 else (c1, c4, c7) if t1 else (c0, c3, c6)
    # (each unit vector n + (n == 0): n itself, exactly, or 1 for a zero vector)
    v0, v1, v2 = c0 * u0 + c3 * u1 + c6 * u2, c1 * u0 + c4 * u1 + c7 * u2, \
        c2 * u0 + c5 * u1 + c8 * u2
    nv = sqrt(v0 * v0 + v1 * v1 + v2 * v2)
    nv = nv + (nv == 0.0)
    v0, v1, v2 = v0 / nv, v1 / nv, v2 / nv
    more = ok & (_SQRT3 * rho * rho > STEP_TARGET)
    further = some(more)
    if not (left or further):
        return ((zero, zero, zero), (v0, v1, v2), ok, det, frob2, p, s3)
    u0, u1, u2 = c0 * v0 + c1 * v1 + c2 * v2, c3 * v0 + c4 * v1 + c5 * v2, \
        c6 * v0 + c7 * v1 + c8 * v2
    nu = sqrt(u0 * u0 + u1 * u1 + u2 * u2)
    nu = nu + (nu == 0.0)
    u0, u1, u2 = u0 / nu, u1 / nu, u2 / nu
    if further:
        (u0, u1, u2), (v0, v1, v2) = _half_steps(cof, (u0, u1, u2), (v0, v1, v2), rho, more,
                                                 lanes)
    return ((u0, u1, u2), (v0, v1, v2), ok, det, frob2, p, s3)


def _half_steps(cof: Sequence[Any], u: tuple[Any, ...], v: tuple[Any, ...], rho: Any,
                more: Any, lanes: Lanes, h: int = 2, rh: Any = None
                ) -> tuple[tuple[Any, ...], tuple[Any, ...]]:
    """The half steps from the h-th on (``null_vectors``; rh = rho^h), each under the mask
    of the items whose sqrt(3) rho^h is still above STEP_TARGET. Over arrays, once fewer
    than a quarter of the items need more, those go on on their own (the same steps on the
    gathered items: their bits do not depend on it), as most items stop after one or two.
    A float lane is in the loop only if it takes the step: the step is its selection."""
    c0, c1, c2, c3, c4, c5, c6, c7, c8 = cof
    u0, u1, u2 = u
    v0, v1, v2 = v
    sqrt, some = lanes.sqrt, lanes.some
    rh = rho * rho if rh is None else rh
    arrays = isinstance(more, np.ndarray)
    while h < MAX_STEPS and some(more):
        if arrays and 4 * np.count_nonzero(more) < more.size:
            at = np.flatnonzero(more)
            few = [np.ravel(x).take(at) for x in (*cof, u0, u1, u2, v0, v1, v2, rho, rh, more)]
            fu, fv = _half_steps(few[:9], tuple(few[9:12]), tuple(few[12:15]), few[15],
                                 few[17], lanes, h, few[16])
            u, v = (np.array(u0), np.array(u1), np.array(u2)), (np.array(v0), np.array(v1),
                                                                 np.array(v2))
            for x, y in zip(u + v, fu + fv, strict=True):
                x.ravel()[at] = y
            return u, v
        if h % 2:            # u = cof v / |.|
            x, y, z = c0 * v0 + c1 * v1 + c2 * v2, c3 * v0 + c4 * v1 + c5 * v2, \
                c6 * v0 + c7 * v1 + c8 * v2
        else:                # v = cof^T u / |.|
            x, y, z = c0 * u0 + c3 * u1 + c6 * u2, c1 * u0 + c4 * u1 + c7 * u2, \
                c2 * u0 + c5 * u1 + c8 * u2
        n = sqrt(x * x + y * y + z * z)
        n = n + (n == 0.0)
        x, y, z = x / n, y / n, z / n
        if h % 2:
            u0, u1, u2 = _pick(more, (x, y, z), (u0, u1, u2)) if arrays else (x, y, z)
        else:
            v0, v1, v2 = _pick(more, (x, y, z), (v0, v1, v2)) if arrays else (x, y, z)
        h += 1
        rh = rh * rho
        more = more & (_SQRT3 * rh > STEP_TARGET)
    return (u0, u1, u2), (v0, v1, v2)


_SQRT3 = math.sqrt(3.0)
_ENTRIES = tuple((i, j) for i in range(3) for j in range(3))


def _stack3(v: tuple[Any, Any, Any], shape: tuple[int, ...]) -> Array:
    """Three lanes (arrays of ``shape``, or broadcastable) as one (3, *shape) array."""
    out = np.empty((3,) + shape)
    out[0], out[1], out[2] = v
    return out


class Nulls:
    """``null_vectors`` of 3x3 matrices A[i, j, ...] (items last), as arrays.

    right, left : (3, ...)   v3 and u3 (left only when asked for)
    ok          : (...)      False where the caller must take the SVD's instead
    det, p, s3  : (...)      det(A), s1 s2 and s3
    """

    __slots__ = ("A", "det", "frob2", "left", "ok", "p", "right", "s3")

    def __init__(self, A: Array, *, left: bool = True, separation: float = SEPARATION,
                 cof: Array | None = None, lines: tuple[Array, Array] | None = None) -> None:
        """``lines`` = (u3, v3) already found (for ``singular_and_second`` only)."""
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            u, v, ok, det, frob2, p, s3 = null_vectors(
                [A[i, j] for i, j in _ENTRIES], ARRAYS, separation,
                None if cof is None else [cof[i, j] for i, j in _ENTRIES],
                vectors=lines is None, singular=lines is not None, left=left)
        shape = A.shape[2:]
        if lines is not None:
            self.left, self.right = lines
        else:
            self.right = _stack3(v, shape)
            if left:
                self.left = _stack3(u, shape)
        self.A, self.det, self.frob2, self.p, self.s3 = A, det, frob2, p, s3
        self.ok = np.asarray(ok)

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


# --- construction (eq. 22, docs/conventions.md) ----------------------------------------------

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


# The 2x2 minors s_cd of two rows, in the order of ``row_minors``
_MINOR_PAIRS = ((0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3))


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



def fundamentals_block(X: Array, e21: Array, e31: Array) -> tuple[Array, Array, Array, Array]:
    """F12 = [e21]x [T[n] e31]_n, F13 = [e31]x [T[n]^T e21]_n (unit, [row, column, B]), and
    the columns Xc = [T[n] e31]_n, Yt = [T[n]^T e21]_n, for X[n, u, v, B]."""
    Xc = np.einsum("nuvb,vb->unb", X, e31)
    Yt = np.einsum("nuvb,ub->vnb", X, e21)
    return unit0(cross0(e21[:, None], Xc), 2), unit0(cross0(e31[:, None], Yt), 2), Xc, Yt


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
    r = unit0(Rt, 3)
    c = np.einsum("nuvb,nuvb->b", t, r)
    d = t - c * r
    out: Array = np.sqrt(np.einsum("nuvb,nuvb->b", d, d))
    return out

