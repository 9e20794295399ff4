"""Three cameras: the trifocal tensor and its uses (paper section 5; SPEC §1).

A tensor is a (..., 3, 3, 3) array with ``T[n][u][v]`` = entry (u, v) of the paper's G^(n+1).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from . import _kernels as _k
from ._arrays import Array, as_array, cross, norm, unit, validated_unit
from .camera import optical_centre, projection_rays, validate_cameras
from .errors import InvalidInputError
from .lines import INNER, meet
from .two_view import fundamental_from_cameras, points_coincide

# (i, j, k), 0-based, for the tensor of each view (SPEC: cyclic orders).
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
    """Hartley's form (Prop. 16, SPEC sign): ``T[n] = X[:, n] e31^T - e21 Y[:, n]^T``.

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
    P, s = validate_camera_triples(cameras)
    i, j, k = VIEW_ORDERS[view]
    rays = projection_rays(P)                                  # (..., 3 cameras, 3, 6)
    lines = meet(P[..., j, :, None, :], P[..., k, None, :, :])  # (..., 3, 3, 6)
    RW = rays @ INNER
    T = unit(np.einsum("...na,...uva->...nuv", RW[..., i, :, :], lines), 3)
    C = optical_centre(P)                                      # (..., 3, 4)
    # e_ab = P_a C_b for every ordered pair at once; F_ab = rays_b W rays_a^T (eq. 15)
    images = np.einsum("...aij,...bj->...abi", P, C)
    epipoles = {key: unit(images[..., int(key[0]) - 1, int(key[1]) - 1, :])
                for key in EPIPOLE_KEYS}
    fundamentals = {key: unit(RW[..., int(key[1]) - 1, :, :]
                              @ np.swapaxes(rays[..., int(key[0]) - 1, :, :], -1, -2), 2)
                    for key in FUNDAMENTAL_KEYS}
    return ThreeViews(tensor=T, views=(i + 1, j + 1, k + 1), epipoles=epipoles,
                      fundamentals=fundamentals, coincident=pairs_coincide(C),
                      collinear=_collinear(C), condition=s[..., 0] / s[..., 2])


def validate_tensor(T: Any, name: str = "tensor") -> Array:
    """Check shape and finiteness, refuse the zero tensor; return T / ||T||_F."""
    return validated_unit(T, (3, 3, 3), name)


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


def trilinearities(T: Array, mi: Array, mj: Array, mk: Array) -> Array:
    """``[m_j]x (sum_n m_i[n] T[n]) [m_k]x``, zero for corresponding points, (..., 3, 3)."""
    from ._arrays import skew

    out: Array = skew(mj) @ contract_point(T, mi) @ skew(mk)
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
