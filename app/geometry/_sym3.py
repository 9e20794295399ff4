"""Closed forms for symmetric 3x3 eigenproblems, batched with the items as the last axis, and
the SVD of 3x3 matrices built on them.

A symmetric C is given by its entries C6 = (c00, c11, c22, c01, c02, c12), each (K,). Its
eigenvalues are the roots of the characteristic cubic, in trigonometric form: with
q = tr C / 3, p = |C - q I|_F / sqrt(6) and r = det(C - q I) / (2 p^3) in [-1, 1],
lambda_k = q + 2 p cos(acos(r) / 3 + 2 pi k / 3), k = 0 (largest), 2 (least), 1 (middle).
Near a double eigenvalue acos has an infinite slope: there the roots are good to about
sqrt(eps) |C|, which is why callers test the gaps before trusting what follows from them.

For a simple eigenvalue lambda the rows of C - lambda I span the plane orthogonal to its
eigenvector, so the longest cross product of two of them is along it (``eigenvector``); it
is accurate to about eps |C| / gap, gap the distance to the other eigenvalues.

``svd3`` uses them on M^T M: there one np.linalg.svd of a 3x3 matrix costs some 5 us over a
batch (a LAPACK call with its workspace query per matrix), the closed form a fraction of one.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from . import _kernels as _k
from ._arrays import Array

# the entries C6 (6, K), or six arrays (K,)
Entries = Array | Sequence[Array]
# the pairs (i, j) of the entries C6, in order
ENTRIES = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))
_THIRD = 2.0 * math.pi / 3.0
# svd3 keeps its closed form where the squared singular values are apart by at least GAP
# times the largest and the least is at least FLOOR times it; LAPACK has the others
GAP = 1e-2
FLOOR = 1e-8


def _invariants(C6: Entries | Sequence[float]) -> tuple[Any, Any, Any]:
    """q, p^2 and det(C - q I) of the trigonometric form, by arithmetic alone (for arrays of
    entries and for six floats alike)."""
    c00, c11, c22, c01, c02, c12 = C6
    q = (c00 + c11 + c22) / 3.0
    d0, d1, d2 = c00 - q, c11 - q, c22 - q
    p2 = (d0 * d0 + d1 * d1 + d2 * d2 + 2.0 * (c01 * c01 + c02 * c02 + c12 * c12)) / 6.0
    det = d0 * (d1 * d2 - c12 * c12) - c01 * (c01 * d2 - c12 * c02) + c02 * (c01 * c12 - d1 * c02)
    return q, p2, det


def _cubic(C6: Entries) -> tuple[Array, Array, Array]:
    """q, p and acos(r) / 3 of the trigonometric form (above)."""
    q, p2, det = _invariants(C6)
    p = np.sqrt(p2)
    # (p = 0: C = q I, r taken as 0; the floor's cube stays a normal number in either type)
    pm = np.maximum(p, 1e-100 if p.dtype != np.float32 else 1e-12)
    r = det / (2.0 * pm * pm * pm)
    np.clip(r, -1.0, 1.0, out=r)
    return q, p, np.arccos(r) / 3.0


def largest_eigenvalue(C6: Entries) -> Array:
    """The largest eigenvalue (K,) of each symmetric matrix of entries C6 (6, K)."""
    q, p, phi = _cubic(C6)
    out: Array = q + 2.0 * p * np.cos(phi)
    return out


def largest_eigenvalue_one(c: Sequence[float]) -> float:
    """``largest_eigenvalue`` of one matrix of entries c (six floats)."""
    q, p2, det = _invariants(c)
    p = math.sqrt(p2)
    r = min(1.0, max(-1.0, det / (2.0 * max(p, 1e-100) ** 3)))
    return float(q + 2.0 * p * math.cos(math.acos(r) / 3.0))


def eigenvalues(C6: Entries) -> tuple[Array, Array, Array]:
    """The eigenvalues l1 >= l2 >= l3, (K,) each, of each symmetric matrix of entries C6."""
    q, p, phi = _cubic(C6)
    l1 = q + 2.0 * p * np.cos(phi)
    l3 = q + 2.0 * p * np.cos(phi + _THIRD)
    return l1, 3.0 * q - l1 - l3, l3


def symmetric(C6: Entries | Sequence[float]) -> Array:
    """The symmetric matrices (3, 3, ...) of entries C6 (six arrays of one shape, or six
    floats: then (3, 3))."""
    c00, c11, c22, c01, c02, c12 = C6
    out: Array = np.array([[c00, c01, c02], [c01, c11, c12], [c02, c12, c22]])
    return out


def _shifted_norm2(C6: Entries | Sequence[float], lam: Any) -> Any:
    """|C - lam I|_F^2, by arithmetic alone (arrays or floats)."""
    c00, c11, c22, c01, c02, c12 = C6
    d0, d1, d2 = c00 - lam, c11 - lam, c22 - lam
    return d0 * d0 + d1 * d1 + d2 * d2 + 2.0 * (c01 * c01 + c02 * c02 + c12 * c12)


def eigenvector(C6: Entries, lam: Array) -> tuple[Array, Array, Array]:
    """For eigenvalues lam (K,) of the matrices C6: the unit eigenvectors (3, K) as the longest
    column of the cofactor matrix of C - lam I (``_kernels.cofactors``: the cross products of
    pairs of its rows, which span the other eigenvectors when lam is simple), that column's
    squared length and |C - lam I|_F^2 (K,): where the first is not well above the second
    squared (lam double, or nearly) the vector is not determined by the rows, and the caller
    must decide."""
    c00, c11, c22, c01, c02, c12 = C6
    D = np.array([[c00 - lam, c01, c02], [c01, c11 - lam, c12], [c02, c12, c22 - lam]])
    cof = _k.cofactors(D)
    cols = np.einsum("ij...,ij...->j...", cof, cof)
    top = np.max(cols, axis=0)
    v = _k.largest_column(cof, cols)
    v /= np.sqrt(np.maximum(top, 1e-300))
    return v, top, _shifted_norm2(C6, lam)


def eigenvector_one(c: Sequence[float], lam: float) -> tuple[list[float], float, float]:
    """``eigenvector`` of one matrix of entries c, on floats: the same cofactors, and the
    first of equal longest columns, as ``_kernels.largest_column`` picks."""
    c00, c11, c22, c01, c02, c12 = c
    D = ((c00 - lam, c01, c02), (c01, c11 - lam, c12), (c02, c12, c22 - lam))
    cols = [[D[(i + 1) % 3][(j + 1) % 3] * D[(i + 2) % 3][(j + 2) % 3]
             - D[(i + 1) % 3][(j + 2) % 3] * D[(i + 2) % 3][(j + 1) % 3] for i in range(3)]
            for j in range(3)]
    norms = [x[0] * x[0] + x[1] * x[1] + x[2] * x[2] for x in cols]
    top = max(norms)
    x = cols[norms.index(top)]
    s = 1.0 / math.sqrt(max(top, 1e-300))
    return [x[0] * s, x[1] * s, x[2] * s], top, float(_shifted_norm2(c, lam))


def svd3(M: Array) -> tuple[Array, Array, Array]:
    """np.linalg.svd of matrices M (F, 3, 3): u (F, 3, 3), s (F, 3), vt (F, 3, 3) with
    M = u diag(s) vt, s descending, equal to LAPACK's to rounding and up to the signs of the
    pairs (u[:, :, i], vt[:, i, :]).

    From M^T M's eigenvalues and eigenvectors (``eigenvalues``, ``eigenvector``): v1 and v3
    from their eigenvalues, v2 = unit(v3 x v1) and v3 again as v1 x v2 (orthonormal), for M
    scaled by its largest entry; then
    s_i = |M v_i|, u_i = M v_i / s_i for i = 1, 2 and u3 = u1 x u2, with its sign and s3 from
    u3 . M v3 (>= 0). Where two squared singular values are closer than GAP times the largest,
    or the least is below FLOOR times it (the eigenvectors are then not accurate), LAPACK's.
    """
    F = M.shape[0]
    if F == 0:
        u0, s0, vt0 = np.linalg.svd(M)
        return u0, s0, vt0
    X = np.ascontiguousarray(M.transpose(1, 2, 0))                # X[i, j, f] = M_f[i, j]
    # scaled by the largest entry (M^T M neither overflows nor underflows), s scaled back
    scale = np.abs(X).reshape((9, F)).max(axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):       # items left to LAPACK below
        X /= scale
        G = np.einsum("ijf,ikf->jkf", X, X).reshape((9, F))[[0, 4, 8, 1, 2, 5]]   # M^T M
        l1, l2, l3 = eigenvalues(G)
        v1, t1, r1 = eigenvector(G, l1)
        v3, t3, r3 = eigenvector(G, l3)
        v2 = _k.unit0(_k.cross0(v3, v1))
        v3 = _k.cross0(v1, v2)
        w1, w2, w3 = (np.einsum("ijf,jf->if", X, v) for v in (v1, v2, v3))
        s1 = np.sqrt(np.einsum("if,if->f", w1, w1))
        s2 = np.sqrt(np.einsum("if,if->f", w2, w2))
        u1, u2 = w1 / s1, w2 / s2
        u3 = _k.cross0(u1, u2)
        s3 = np.einsum("if,if->f", u3, w3)
        sign = np.where(s3 < 0, -1.0, 1.0)
        u3 *= sign
        s3 *= sign
        good = ((l1 - l2 >= GAP * l1) & (l2 - l3 >= GAP * l1) & (l3 >= FLOOR * l1)
                & (t1 > 1e-8 * r1 * r1) & (t3 > 1e-8 * r3 * r3))
    u = np.stack([u1, u2, u3], axis=1).transpose(2, 0, 1)      # columns u_i
    vt = np.stack([v1, v2, v3], axis=0).transpose(2, 0, 1)     # rows v_i
    s = np.stack([s1, s2, s3], axis=-1) * scale[:, None]
    bad = np.flatnonzero(~good)
    if bad.size:
        u[bad], s[bad], vt[bad] = np.linalg.svd(M[bad])
    return np.ascontiguousarray(u), s, np.ascontiguousarray(vt)
