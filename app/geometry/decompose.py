"""Decomposition of a trifocal tensor (Props. 18-20; SPEC §1, Hartley & Zisserman Alg. 15.1).

For the tensor of view i with views (j, k) = (2, 3) when i = 1: the left null vectors of the
T[n] are lines of view j through e_ji = e21, the right null vectors lines of view k through
e_ki = e31.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._arrays import Array, norm, skew, unit
from .trifocal import canonical_tensor, tensor_from_cameras

# A T[n] whose second singular value is below this fraction of the first has rank 1 (Remark 1).
RANK_ONE_TOL = 1e-8


@dataclass(frozen=True)
class NullLines:
    left: Array     # (..., 3, 3): row n is the unit left null vector of T[n] (a line of view j)
    right: Array    # (..., 3, 3): row n is the unit right null vector of T[n] (view k)
    left2: Array    # second-smallest left singular vectors (null too where T[n] has rank 1)
    right2: Array
    singular: Array  # (..., 3, 3): singular values of each T[n], largest first
    rank_one: Array  # (..., 3): T[n] has rank 1


def null_lines(T: Array) -> NullLines:
    u, s, vt = np.linalg.svd(T)
    rank_one = s[..., 1] <= RANK_ONE_TOL * s[..., 0]
    return NullLines(left=u[..., :, :, 2], right=vt[..., :, 2, :], left2=u[..., :, :, 1],
                     right2=vt[..., :, 1, :], singular=s, rank_one=rank_one)


def _common_point(last: Array, second: Array, w_last: Array, w_second: Array) -> Array:
    """Unit point on every null line: smallest eigenvector of sum_n w l_n l_n^T."""
    m = (np.einsum("...ni,...nj->...ij", last * w_last[..., None], last)
         + np.einsum("...ni,...nj->...ij", second * w_second[..., None], second))
    _, vecs = np.linalg.eigh(m)
    out: Array = vecs[..., :, 0]
    return out


def _epipoles(T: Array, nl: NullLines) -> tuple[Array, Array]:
    """(e21, e31) from the null lines, minding the rank-1 slices of Remark 1.

    A rank-1 slice ``x y^T`` arises when X[:, n] ~ e21 (then every left null line passes
    through e21, but its right null lines need not pass through e31) or when Y[:, n] ~ e31
    (the other way round). For such slices both readings are tried and the one whose canonical
    cameras reproduce T best is kept.
    """
    one = nl.rank_one.astype(float)
    ones, zeros = np.ones_like(one), np.zeros_like(one)
    e21 = _common_point(nl.left, nl.left2, ones, zeros)
    e31 = _common_point(nl.right, nl.right2, ones, zeros)
    if not bool(np.any(nl.rank_one)):
        return e21, e31
    best = rebuild_error(T, canonical_cameras(T, e21, e31))
    for choice in range(8):
        left_side = np.array([(choice >> n) & 1 for n in range(3)], dtype=float)
        wl = one * left_side                    # rank-1 slices read on the left
        wr = one * (1.0 - left_side)            # rank-1 slices read on the right
        a = _common_point(nl.left, nl.left2, 1.0 - wr, wl)
        b = _common_point(nl.right, nl.right2, 1.0 - wl, wr)
        err = rebuild_error(T, canonical_cameras(T, a, b))
        better = err < best
        e21 = np.where(better[..., None], a, e21)
        e31 = np.where(better[..., None], b, e31)
        best = np.minimum(err, best)
    return e21, e31


def epipoles_from_null_lines(T: Array, nl: NullLines) -> tuple[Array, Array]:
    """(e21, e31) from null lines already computed for T."""
    return _epipoles(T, nl)


def epipoles_from_tensor(T: Array) -> tuple[Array, Array]:
    """(e21, e31) of unit norm: the common points of the left and of the right null lines."""
    return _epipoles(T, null_lines(T))


def columns(T: Array, v: Array) -> Array:
    """The 3x3 matrix whose column n is T[n] v, (..., 3, 3)."""
    out: Array = np.swapaxes(np.einsum("...nuv,...v->...nu", T, v), -1, -2)
    return out


def columns_t(T: Array, v: Array) -> Array:
    """The 3x3 matrix whose column n is T[n]^T v."""
    out: Array = np.swapaxes(np.einsum("...nuv,...u->...nv", T, v), -1, -2)
    return out


def fundamentals_from_tensor(T: Array, e21: Array, e31: Array) -> tuple[Array, Array]:
    """``F_12 = [e21]x [T[n] e31]_n`` and ``F_13 = [e31]x [T[n]^T e21]_n``, unit norm."""
    F12 = skew(e21) @ columns(T, e31)
    F13 = skew(e31) @ columns_t(T, e21)
    return unit(F12, 2), unit(F13, 2)


def canonical_cameras(T: Array, e21: Array, e31: Array) -> Array:
    """P1 = [I|0], P2 = [[T[n] e31] | e21], P3 = [(e31 e31^T - I)[T[n]^T e21] | e31].

    With unit epipoles these reproduce T exactly through eq. 22 (Hartley & Zisserman 15.1).
    Returns (..., 3, 3, 4).
    """
    batch = T.shape[:-3]
    P1 = np.broadcast_to(np.eye(3, 4), batch + (3, 4))
    X = columns(T, e31)
    Y = (e31[..., :, None] * e31[..., None, :] - np.eye(3)) @ columns_t(T, e21)
    P2 = np.concatenate([X, e21[..., :, None]], axis=-1)
    P3 = np.concatenate([Y, e31[..., :, None]], axis=-1)
    return np.stack([P1, P2, P3], axis=-3)


@dataclass(frozen=True)
class Decomposition:
    e21: Array          # (..., 3)
    e31: Array          # (..., 3)
    F12: Array          # (..., 3, 3)
    F13: Array          # (..., 3, 3)
    cameras: Array      # (..., 3, 3, 4): canonical P1, P2, P3
    null: NullLines
    rebuild_error: Array  # (...): |T - T(cameras)| / |T| up to scale and sign


def decompose(T: Array) -> Decomposition:
    """Epipoles, fundamental matrices and canonical cameras of a unit tensor (..., 3, 3, 3)."""
    nl = null_lines(T)
    e21, e31 = _epipoles(T, nl)
    F12, F13 = fundamentals_from_tensor(T, e21, e31)
    P = canonical_cameras(T, e21, e31)
    return Decomposition(e21=e21, e31=e31, F12=F12, F13=F13, cameras=P, null=nl,
                         rebuild_error=rebuild_error(T, P))


def rebuild_error(T: Array, P: Array) -> Array:
    """``min_s |T - s T(P)| / |T|``: how well the cameras P (..., 3, 3, 4) reproduce T."""
    R = tensor_from_cameras(P[..., 0, :, :], P[..., 1, :, :], P[..., 2, :, :])
    t = T / norm(T, 3)[..., None, None, None]
    r = unit(R, 3)
    c = np.sum(t * r, axis=(-1, -2, -3))
    return norm(t - c[..., None, None, None] * r, 3)


def tensors_of_other_views(P: Array) -> tuple[Array, Array]:
    """Unit tensors of views 2 and 3 (orders (2, 3, 1) and (3, 1, 2)) from cameras."""
    P1, P2, P3 = P[..., 0, :, :], P[..., 1, :, :], P[..., 2, :, :]
    return unit(tensor_from_cameras(P2, P3, P1), 3), unit(tensor_from_cameras(P3, P1, P2), 3)


__all__ = ["Decomposition", "NullLines", "canonical_cameras", "canonical_tensor", "decompose",
           "epipoles_from_tensor", "fundamentals_from_tensor", "null_lines", "rebuild_error",
           "tensors_of_other_views"]
