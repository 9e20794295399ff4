"""4x4 systems over lanes (component axes first, lanes last), for the measures and the gold
standard: straight-line arithmetic, a few numpy calls for any number of lanes.

- ``adjugate4``: adj(A) of 4x4 matrices, by Laplace's expansion along row pairs.
- ``spd_solve``: A x = B for symmetric positive definite A, as adj(A) B / det(A) (the points'
  and lines' 4x4 blocks of the triangulation and of the gold standard's Schur complement).
- ``least_eigenvector4``: the DLT's solution, the longest column of adj(N) (measures'
  docstring, *Start*).
"""

from __future__ import annotations

import numpy as np

from .._arrays import Array

# adj(N) of a 4x4 matrix by Laplace's expansion along rows (0, 1) and (2, 3): its 12 2x2
# minors ``m[a] m[b] - m[c] m[d]`` (entries of the flattened matrix; (0, 1) then (2, 3), the
# column pairs 01 02 03 12 13 23), then each cofactor ``sign (m[e0] k[0] - m[e1] k[1] + m[e2]
# k[2])`` with k the minors of the other pair of rows and the columns other than its own
_PAIRS = np.array([[0, 1], [0, 2], [0, 3], [1, 2], [1, 3], [2, 3]])


def _adjugate_tables() -> tuple[Array, Array, Array, Array]:
    pair = {tuple(p): k for k, p in enumerate(_PAIRS.tolist())}
    a = np.concatenate([_PAIRS[:, 0], 8 + _PAIRS[:, 0]])           # m[row0, col a]
    b = np.concatenate([4 + _PAIRS[:, 1], 12 + _PAIRS[:, 1]])      # m[row1, col b]
    minors = np.stack([a, b, a + 4, b - 4])                        # m[a] m[b] - m[c] m[d]
    entry = np.empty((3, 4, 4), dtype=np.intp)                     # [term, i, c]
    which = np.empty((3, 4, 4), dtype=np.intp)
    sign = np.empty((4, 4))
    for r in range(4):                         # cofactor C[r, col] = adj[col, r]
        for col in range(4):
            other = [q for q in range(4) if q != col]
            # row r's partner in its pair of rows expands the 3x3 minor; the other pair's
            # 2x2 minors over the remaining columns
            partner = r ^ 1
            base = 6 if r < 2 else 0
            for t, q in enumerate(other):
                rest = tuple(x for x in other if x != q)
                entry[t, col, r] = 4 * partner + q
                which[t, col, r] = base + pair[rest]
            # sign of the cofactor, of the partner's position among the remaining rows, and
            # (-1)^r, so that column r is the null vector least_eigenvector4 always took
            rows = [x for x in range(4) if x != r]
            sign[col, r] = ((-1) ** (r + col)) * ((-1) ** rows.index(partner)) * (-1) ** r
    return minors, entry, which, sign


_MINORS, _ENTRY, _WHICH, _SIGN = _adjugate_tables()
# the cofactor signs alone: _SIGN without the (-1)^r of the candidates' orientation
_ALTERNATE = (-1.0) ** np.arange(4)
_ADJUGATE_SIGN = _SIGN * _ALTERNATE


def adjugate4(A: Array) -> Array:
    """adj(A) (4, 4, *lanes) of matrices A (4, 4, *lanes): A adj(A) = det(A) I."""
    m = A.reshape((16,) + A.shape[2:])
    k = m[_MINORS[0]] * m[_MINORS[1]] - m[_MINORS[2]] * m[_MINORS[3]]     # (12, *lanes)
    t = m[_ENTRY] * k[_WHICH]                                             # (3, 4, 4, *lanes)
    tail = (slice(None), slice(None)) + (None,) * (A.ndim - 2)
    out: Array = (t[0] - t[1] + t[2]) * _ADJUGATE_SIGN[tail]
    return out


def spd_solve(A: Array, B: Array) -> Array:
    """Solve ``A x = B`` for symmetric positive definite A (4, 4, *lanes), B (4, *lanes) or
    (4, r, *lanes): x = adj(A) B / det(A), det(A) = A[0] . adj(A)[:, 0] (Cramer's rule), then
    one step of iterative refinement: a dozen numpy calls for any number of lanes against
    Cholesky's 50. At 100 lanes, where the calls are the cost, 39 us with one right-hand side
    and 49 with seven against 65 and 102 (in turns, loaded host); at 2,000 lanes it does
    2.3x Cholesky's instructions with seven (the adjugate's gathers), 240 and 522 us against
    362 and 670 in the same turns, and gold_standard at N = 2,000 takes 1.05x the time it
    takes with Cholesky (0.95x at N = 100). A determinant that is not positive (A singular
    to rounding) is replaced by a tiny positive one, so the answer stays finite; callers
    decide degeneracy elsewhere."""
    # lanes last in memory too (a sum of einsum outputs may keep their operands' order: the
    # refinement's product with a lanes-first A took 8x the time at 2,000 lanes)
    A = np.ascontiguousarray(A)
    adj = adjugate4(A)
    det = np.einsum("c...,c...->...", A[0], adj[:, 0])
    size = np.einsum("ii...->...", A)
    floor = 1e-32 * (size * size) * (size * size) + 1e-300
    det = np.where(det > floor, det, floor)
    inv = adj / det
    form = "ij...,j...->i..." if B.ndim == A.ndim - 1 else "ij...,jr...->ir..."
    x: Array = np.einsum(form, inv, B)
    # one step of iterative refinement: Cramer's rule alone loses up to cond(A)^2 eps in x
    # (eigenvalues 1 .. 1e-8: 7e-5 relative, Cholesky 6e-9); its correction from the
    # residual B - A x brings it to Cholesky's
    x += np.einsum(form, inv, B - np.einsum(form, A, x))
    return x


def least_eigenvector4(N: Array) -> tuple[Array, Array]:
    """For symmetric N (4, 4, *lanes): the longest column of adj(N), as a unit vector
    (4, *lanes), and its length over |N|_F^3 (*lanes) (0 when N has rank <= 2)."""
    tail = (slice(None), slice(None)) + (None,) * (N.ndim - 2)
    cand = adjugate4(N) * _ALTERNATE[tail[1:]]           # (4, 4 candidates, *lanes)
    n2 = np.einsum("ic...,ic...->c...", cand, cand)      # (4 candidates, *lanes)
    # the longest candidate of each lane, by flat indices (np.take_along_axis's two calls
    # cost more than the rest of the selection at 100 lanes)
    lanes = n2.shape[1:]
    flat = n2.reshape(4, -1)
    best = np.argmax(flat, axis=0)
    every = np.arange(flat.shape[1])
    v = cand.reshape(4, 4, -1)[:, best, every].reshape((4,) + lanes)
    top = flat[best, every].reshape(lanes)
    size = np.einsum("ij...,ij...->...", N, N)           # |N|_F^2
    with np.errstate(divide="ignore", invalid="ignore"):
        rel = np.sqrt(top) / np.maximum(size, 1e-300) ** 1.5
        out = v / np.sqrt(np.where(top > 0, top, 1.0))
    return out, np.where(np.isfinite(rel), rel, 0.0)
