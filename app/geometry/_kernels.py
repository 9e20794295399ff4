"""Component-major kernels for large batches.

The public functions of this package take arrays whose batch dimensions come first and whose
small core dimensions (3, 4, 3x3x3) come last. Over a large batch that layout makes every numpy
call loop over tiny trailing axes. The kernels here take the transpose: the core dimensions
first and the batch as the LAST, contiguous axis, e.g. a block of tensors of shape
(3, 3, 3, B), so that each numpy call runs one long SIMD loop over B items. ``to_cm`` and
``from_cm`` move a block of at most CHUNK items between the two layouts; callers walk a batch
block by block so that the temporaries stay in cache, and keep their trailing-axis code for
batches of fewer than SMALL items, where fewer numpy calls matter more than long loops.

Null vectors of 3x3 matrices are read off the cofactor matrix where that is as accurate as
LAPACK (the results equal ``np.linalg.svd``'s to rounding), and flagged for the SVD where it is
not. For A = U S V^T, cof(A) = det(A) A^-T = U diag(s2 s3, s1 s3, s1 s2) V^T up to the signs of
the columns: its rows, the cross products of pairs of rows of A, are right null vectors of A
when A has rank 2, and its columns (cross products of columns) left null vectors. The row of
largest norm is off v3 by an angle below about sqrt(3) rho, rho = s3 / s2, and each power step
with cof^T cof multiplies that error by rho^2; a block takes the fewest steps that bring
sqrt(3) rho^(2k+1) below STEP_TARGET for all its items. The singular values come from
invariants: s1 s2 s3 = |det A|, s1^2 + s2^2 + s3^2 = |A|_F^2, and
(s1 s2)^2 + (s1 s3)^2 + (s2 s3)^2 = |cof A|_F^2. An item with rho > RHO_MAX, or with
s2 / s1 < SEPARATION (where the cofactors lose relative accuracy), is flagged (``ok`` False).
"""

from __future__ import annotations

import numpy as np

from ._arrays import Array

# Items per block: the temporaries of a block of CHUNK tensors stay within a 2 MB L2.
CHUNK = 2048
# Batches of fewer items than this keep the trailing-axis code.
SMALL = 24

# Power steps are taken until sqrt(3) rho ** (2 k + 1) <= STEP_TARGET for every item.
STEP_TARGET = 1e-16
# Flagged for the SVD: s3 / s2 above RHO_MAX, or s2 / s1 below SEPARATION.
RHO_MAX = 1e-2
SEPARATION = 1e-4
# |A|_F^2 below this is treated as zero (the squares of the cofactors would underflow).
TINY = 1e-140
MAX_STEPS = 8


def to_cm(a: Array, start: int, stop: int, core: tuple[int, ...]) -> Array:
    """Items start:stop of a flat batch (M, *core) as a contiguous (*core, B) block."""
    block = a[start:stop].reshape(stop - start, -1)
    out: Array = np.ascontiguousarray(block.T).reshape(core + (stop - start,))
    return out


def from_cm(out: Array, start: int, block: Array) -> None:
    """Write a (*core, B) block into items start:start+B of a flat (M, *core) array."""
    b = block.shape[-1]
    out[start:start + b].reshape(b, -1)[...] = block.reshape(-1, b).T


def chunks(m: int, size: int = CHUNK) -> list[tuple[int, int]]:
    return [(s, min(s + size, m)) for s in range(0, m, size)]


def cross0(a: Array, b: Array) -> Array:
    """Cross product over the FIRST axis of (3, ...) arrays."""
    out: Array = np.empty(np.broadcast_shapes(a.shape, b.shape))
    np.multiply(a[1], b[2], out=out[0])
    out[0] -= a[2] * b[1]
    np.multiply(a[2], b[0], out=out[1])
    out[1] -= a[0] * b[2]
    np.multiply(a[0], b[1], out=out[2])
    out[2] -= a[1] * b[0]
    return out


def det0(a: Array, b: Array, c: Array) -> Array:
    """d(a, b, c) for (3, ...) arrays: the determinant with columns a, b, c."""
    out: Array = (a[0] * (b[1] * c[2] - b[2] * c[1]) + a[1] * (b[2] * c[0] - b[0] * c[2])
                  + a[2] * (b[0] * c[1] - b[1] * c[0]))
    return out


def cofactors(A: Array) -> Array:
    """cof(A) of stacked matrices A (K, 3, 3, B): row i is A[i+1] x A[i+2], column j is
    A[:, j+1] x A[:, j+2] (indices mod 3), so that A cof(A)^T = det(A) I."""
    cof = np.empty(A.shape)
    for i in range(3):
        i1, i2 = (i + 1) % 3, (i + 2) % 3
        for j in range(3):
            j1, j2 = (j + 1) % 3, (j + 2) % 3
            c = cof[:, i, j]
            np.multiply(A[:, i1, j1], A[:, i2, j2], out=c)
            c -= A[:, i1, j2] * A[:, i2, j1]
    return cof


def _unit1(v: Array) -> Array:
    """Normalise (K, 3, B) vectors along axis 1; zero vectors stay zero."""
    n = np.sqrt(np.einsum("kib,kib->kb", v, v))
    out: Array = v / np.where(n > 0, n, 1.0)[:, None]
    return out


def _largest(vectors: tuple[Array, Array, Array], norms2: Array) -> Array:
    """The unit vector of largest norm of three (K, 3, B) candidates with squared norms
    norms2 (K, 3, B)."""
    n0, n1, n2 = norms2[:, 0], norms2[:, 1], norms2[:, 2]
    take1 = n1 > n0
    best = np.maximum(n0, n1)
    v = np.where(take1[:, None], vectors[1], vectors[0])
    take2 = n2 > best
    best = np.maximum(best, n2)
    v = np.where(take2[:, None], vectors[2], v)
    out: Array = v / np.sqrt(np.where(best > 0, best, 1.0))[:, None]
    return out


def _steps(rho: Array, usable: Array) -> int:
    r = float(np.max(rho, where=usable, initial=0.0))
    k = 0
    while k < MAX_STEPS and np.sqrt(3.0) * r ** (2 * k + 1) > STEP_TARGET:
        k += 1
    return k


class Nulls:
    """Unit null vectors of stacked 3x3 matrices A (K, 3, 3, B) from their cofactors.

    right, left : (K, 3, B)   v3 and u3 (left only when asked for)
    ok          : (K, B)      False where the caller must take the SVD's instead
    det, p      : (K, B)      det(A), and s1 s2
    """

    __slots__ = ("A", "det", "frob2", "left", "ok", "p", "right", "s3")

    def __init__(self, A: Array, *, left: bool = True) -> None:
        cof = cofactors(A)
        rows = np.einsum("kijb,kijb->kib", cof, cof)          # squared norms of the rows
        cols = np.einsum("kijb,kijb->kjb", cof, cof)          # and of the columns
        cof2 = rows[:, 0] + rows[:, 1] + rows[:, 2]           # |cof|_F^2
        frob2 = np.einsum("kijb,kijb->kb", A, A)              # |A|_F^2
        det = np.einsum("kjb,kjb->kb", A[:, 0], cof[:, 0])
        adet = np.abs(det)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            # p = s1 s2 solves p^2 = |cof|_F^2 - s3^2 (|A|_F^2 - s3^2) with s3 = |det| / p;
            # from p = |cof|_F the relative error shrinks by about rho^2 per iteration
            p = np.sqrt(cof2)
            s3 = adet / p
            for _ in range(2):
                p = np.sqrt(np.maximum(cof2 - s3 * s3 * (frob2 - s3 * s3), 0.0))
                s3 = adet / p
            s12 = frob2 - s3 * s3
            # s1 to within a factor sqrt(2) (enough for rho)
            rho = s3 * np.sqrt(s12) / p
            # after n iterations the relative error of p is about rho^(2 (n + 1))
            r = min(float(np.max(rho, where=np.isfinite(rho), initial=0.0)), 0.5)
            n = 2
            while n < 2 + MAX_STEPS and r ** (2 * (n + 1)) > STEP_TARGET:
                p = np.sqrt(np.maximum(cof2 - s3 * s3 * (frob2 - s3 * s3), 0.0))
                s3 = adet / p
                n += 1
        ok = (frob2 > TINY) & (p > SEPARATION * frob2) & (rho <= RHO_MAX)
        k = _steps(rho, ok)
        v = _largest((cof[:, 0], cof[:, 1], cof[:, 2]), rows)
        for _ in range(k):
            v = _unit1(np.einsum("kijb,kib->kjb", cof, np.einsum("kijb,kjb->kib", cof, v)))
        self.right = v
        if left:
            u = _largest((cof[:, :, 0], cof[:, :, 1], cof[:, :, 2]), cols)
            for _ in range(k):
                u = _unit1(np.einsum("kijb,kjb->kib", cof,
                                     np.einsum("kijb,kib->kjb", cof, u)))
            self.left = u
        self.A, self.det, self.frob2, self.p, self.s3, self.ok = A, det, frob2, p, s3, ok

    def singular_and_second(self) -> tuple[Array, Array, Array]:
        """Singular values (K, 3, B), largest first, and the second right and left singular
        vectors v2, u2 (K, 3, B) paired as A v2 = s2 u2; needs ``left``."""
        A, v, p, s3 = self.A, self.right, self.p, self.s3
        s12 = self.frob2 - s3 * s3
        # Km = A^T A - m (I - v v^T) - s3^2 v v^T = (D / 2) (v1 v1^T - v2 v2^T), with
        # m = (s1^2 + s2^2) / 2 and D = s1^2 - s2^2 = sqrt(2) |Km|_F: D without cancellation
        H = np.empty(A.shape)
        for i in range(3):
            for j in range(i, 3):
                np.sum(A[:, :, i] * A[:, :, j], axis=1, out=H[:, i, j])
                if j > i:
                    H[:, j, i] = H[:, i, j]
        m = 0.5 * s12
        vv = v[:, :, None, :] * v[:, None, :, :]
        Km = H + (m - s3 * s3)[:, None, None, :] * vv
        for j in range(3):
            Km[:, j, j] -= m
        D = np.sqrt(2.0 * np.sum(Km * Km, axis=(1, 2)))
        with np.errstate(divide="ignore", invalid="ignore"):
            s1 = np.sqrt(0.5 * (s12 + D))
            s2 = p / s1
        # Km - (D / 2)(I - v v^T) = -D v2 v2^T: its column of largest diagonal entry is v2
        M2 = Km + (0.5 * D)[:, None, None, :] * vv
        for j in range(3):
            M2[:, j, j] -= 0.5 * D
        diag = np.abs(np.stack([M2[:, 0, 0], M2[:, 1, 1], M2[:, 2, 2]], axis=1))
        v2 = _unit1(_largest((M2[:, :, 0], M2[:, :, 1], M2[:, :, 2]), diag))
        # u2 = +-(u3 x u1) with u1 = A v1 / s1, v1 = v2 x v3, signed so that A v2 = s2 u2
        # (A v2 / s2 itself would lose a factor s1 / s2 in accuracy)
        u1 = _unit1(_matvec(A, _cross1(v2, v)))
        u2 = _cross1(self.left, u1)
        sign = np.sign(np.sum(_matvec(A, v2) * u2, axis=1))
        u2 *= np.where(sign == 0, 1.0, sign)[:, None]
        return np.stack([s1, s2, s3], axis=1), v2, u2


def _cross1(a: Array, b: Array) -> Array:
    """Cross product over axis 1 of (K, 3, B) arrays."""
    return np.stack([a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1], a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2],
                     a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]], axis=1)


def _matvec(A: Array, v: Array) -> Array:
    """A v for A (K, 3, 3, B), v (K, 3, B)."""
    out: Array = np.sum(A * v[:, None, :, :], axis=2)
    return out


# --- the polynomial constraints of SPEC section 2 -------------------------------------------

def _q_gather() -> Array:
    """(4, 27, 3) flat indices into T (27) of the four vectors of the 27 degree-six
    residuals: vertical, row, column (SPEC section 2), each family's pairs first pair outer."""
    idx = np.empty((4, 27, 3), dtype=np.intp)
    for fixed in range(3):
        others = [a for a in range(3) if a != fixed]
        for c, ((k, l_), (k2, l2)) in enumerate((p, q) for p in UNORDERED for q in UNORDERED):
            for slot, (x, y) in enumerate(((k, k2), (l_, k2), (k, l2), (l_, l2))):
                for r in range(3):
                    pos = [0, 0, 0]
                    pos[fixed], pos[others[0]], pos[others[1]] = r, x, y
                    idx[slot, 9 * fixed + c, r] = pos[0] * 9 + pos[1] * 3 + pos[2]
    return idx


UNORDERED = ((0, 1), (0, 2), (1, 2))
Q_GATHER = _q_gather()


def degree_six(T27: Array) -> Array:
    """The vertical, row and column residuals (27, B) of tensors T27 (27, B), in that order.

    With a, b, c, d the four vectors of a residual, X = a x b and Y = c x d:
    Q = d(a,c,d) d(a,b,d) - d(b,c,d) d(a,b,c) = (a.Y)(d.X) - (b.Y)(c.X).
    """
    G = T27[Q_GATHER]                                       # (4, 27, 3, B): a, b, c, d
    a, b, c, d = G
    X = _cross_mid(a, b)
    Y = _cross_mid(c, d)
    AY = np.einsum("sqcb,qcb->sqb", G[0:2], Y)              # a.Y, b.Y
    CX = np.einsum("sqcb,qcb->sqb", G[2:4], X)              # c.X, d.X
    out: Array = AY[0] * CX[1] - AY[1] * CX[0]
    return out


def _cross_mid(a: Array, b: Array) -> Array:
    """Cross product over axis 1 of (Q, 3, B) arrays."""
    out: Array = np.empty(a.shape)
    np.multiply(a[:, 1], b[:, 2], out=out[:, 0])
    out[:, 0] -= a[:, 2] * b[:, 1]
    np.multiply(a[:, 2], b[:, 0], out=out[:, 1])
    out[:, 1] -= a[:, 0] * b[:, 2]
    np.multiply(a[:, 0], b[:, 1], out=out[:, 2])
    out[:, 2] -= a[:, 1] * b[:, 0]
    return out


def _extended_matrix() -> Array:
    """(10, 27): row m sums D[a, b, c] over the distinct orderings of monomial m's factors."""
    monomials = ((0, 0, 0), (1, 1, 1), (2, 2, 2), (0, 0, 1), (0, 0, 2), (1, 1, 0),
                 (1, 1, 2), (2, 2, 0), (2, 2, 1), (0, 1, 2))
    m = np.zeros((10, 27))
    for row, mono in enumerate(monomials):
        for p in ((0, 1, 2), (0, 2, 1), (1, 0, 2), (1, 2, 0), (2, 0, 1), (2, 1, 0)):
            a, b, c = mono[p[0]], mono[p[1]], mono[p[2]]
            m[row, a * 9 + b * 3 + c] = 1.0
    return m


EXTENDED = _extended_matrix()


def mixed_determinants(T: Array) -> Array:
    """D[a, b, c] = d(T[a][:, 0], T[b][:, 1], T[c][:, 2]), (27, B) for T (3, 3, 3, B).

    det(l1 T[0] + l2 T[1] + l3 T[2]) = sum D[a, b, c] l_a l_b l_c (multilinearity in the
    columns); D[n, n, n] = det T[n].
    """
    X = cross0(T[:, :, 1][:, None].swapaxes(0, 2), T[:, :, 2][None].swapaxes(0, 2))
    # X (u, b, c, B) = T[b][:, 1] x T[c][:, 2]
    out: Array = np.einsum("aub,ucdb->acdb", T[:, :, 0], X)
    return out.reshape((27,) + T.shape[3:])


def extended_rank(D: Array) -> Array:
    """The 10 coefficients of det(l1 T[0] + l2 T[1] + l3 T[2]) from D (27, B)."""
    out: Array = EXTENDED @ D
    return out
