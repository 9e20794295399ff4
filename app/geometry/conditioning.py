"""Conditioned image coordinates: a normalising homography per view, and how tensors, cameras,
points and lines change with it (docs/conventions.md §1).

Why. The distance to the manifold and the algebraic residuals are Frobenius measures of the
27 entries of ``T / ||T||``. In pixel coordinates (x, y of a few hundred, z = 1) the entries
that multiply z are inflated by the image's size, and they dominate both measures: for a
Model-House tensor estimated from its points, the distance to the true tensor is 0.69 in
pixels and 0.03 once each view's coordinates are centred and scaled, for the same transfer
errors. Measured in conditioned coordinates, the numbers mean the same for every image size.

The transform of a view. With image points mapped as ``m' = H m`` (lines ``l' = H^-T l``,
cameras ``P' = H P``), the tensor of views (i, j, k) becomes

    T'[n] = sum_n' (H_i^-T)[n, n'] H_j T[n'] H_k^T

Proof: ``l_j'^T T'[n] l_k' = sum_n' (H_i^-T)[n, n'] l_j^T T[n'] l_k = (H_i^-T l_i)[n] = l_i'[n]``
by eq. 21, and eq. 22 gives the same up to the scale ``det H_i`` (the rows Λ_i∧Θ_i, ... change
by the cofactor matrix ``det(H_i) H_i^-T``). Hartley & Zisserman's normalisation of section 16.1
is this rule with the three views' point normalisations.

From an image's size (width w, height h): ``H = [[s, 0, -s w/2], [0, s, -s h/2], [0, 0, 1]]``
with ``s = sqrt(24 / (w^2 + h^2))``: the image centre goes to the origin, and points spread
uniformly over the image have an RMS distance sqrt(2) from it (their mean square distance from
the centre is (w^2 + h^2) / 12), as Hartley's normalisation of the points would give them.

This module is the one place for the rule; estimation's Hartley normalisation (from the
points themselves) produces an ``H`` per view and can use the same functions.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ._arrays import Array
from .errors import DegenerateConfigurationError, InvalidInputError

# A normalising transform with sigma_1 / sigma_3 above this loses the digits it should save.
MAX_CONDITION = 1e12


def from_image_sizes(sizes: Any, name: str = "image_sizes") -> Array:
    """The normalising homographies of images of the given sizes, each scaled to unit
    Frobenius norm (a homography is homogeneous: this keeps every size's entries finite).

    sizes : array_like, shape (..., 2), (width, height) in pixels, each > 0.
    Returns H, shape (..., 3, 3).
    """
    wh = np.asarray(sizes, dtype=np.float64)
    if wh.ndim < 1 or wh.shape[-1] != 2:
        raise InvalidInputError(f"{name} must hold (width, height) pairs; got shape {wh.shape}",
                                field=name)
    if not np.all(np.isfinite(wh)) or not np.all(wh > 0):
        raise InvalidInputError(f"{name}: widths and heights must be finite and > 0",
                                field=name)
    # [[s, 0, -s w/2], [0, s, -s h/2], [0, 0, 1]] divided by s c, with 1/s = hypot(w, h) /
    # sqrt(24) and c = max(w, h, 1): every entry at most 1, whatever the sizes
    c = np.maximum(np.max(wh, axis=-1), 1.0)
    w, h = wh[..., 0] / c, wh[..., 1] / c
    H = np.zeros((*wh.shape[:-1], 3, 3))
    H[..., 0, 0] = H[..., 1, 1] = 1.0 / c
    H[..., 0, 2] = -w / 2
    H[..., 1, 2] = -h / 2
    H[..., 2, 2] = np.hypot(w, h) / np.sqrt(24.0)
    return validate_transforms(H, name)


def validate_transforms(H: Any, name: str = "normalisations") -> Array:
    """Finite, well-conditioned 3x3 homographies, shape (..., 3, 3), scaled to unit Frobenius
    norm (the same transforms, entries of moderate size whatever the caller's scale)."""
    M = np.asarray(H, dtype=np.float64)
    if M.ndim < 2 or M.shape[-2:] != (3, 3):
        raise InvalidInputError(f"{name} must hold 3x3 matrices; got shape {M.shape}",
                                field=name)
    if not np.all(np.isfinite(M)):
        raise InvalidInputError(f"{name} must hold finite numbers", field=name)
    top = np.max(np.abs(M), axis=(-2, -1), keepdims=True)
    M = M / np.where(top > 0, top, 1.0)            # no overflow in the norm below
    M = M / np.sqrt(np.sum(M * M, axis=(-2, -1), keepdims=True) + (top == 0))
    s = np.linalg.svd(M, compute_uv=False)
    if not np.all(s[..., 2] > s[..., 0] * (1 / MAX_CONDITION)):
        raise DegenerateConfigurationError(
            f"{name}: a transform is singular or nearly so (sigma_1 / sigma_3 above "
            f"{MAX_CONDITION:.0e}); it must be invertible", field=name)
    out: Array = M
    return out


def transform_tensor(T: Array, H: Array) -> Array:
    """The tensor in the coordinates ``m' = H_a m`` of its views (rule in the docstring).

    T : shape (..., 3, 3, 3), the tensor of views (i, j, k).
    H : shape (..., 3, 3, 3), [H_i, H_j, H_k], each acting on the points of its view.
    Returns T', shape (..., 3, 3, 3) (not normalised).
    """
    Hi_inv_t = np.swapaxes(np.linalg.inv(H[..., 0, :, :]), -1, -2)
    out: Array = np.einsum("...an,...uj,...njk,...vk->...auv", Hi_inv_t, H[..., 1, :, :], T,
                           H[..., 2, :, :])
    return out


def transform_cameras(P: Array, H: Array) -> Array:
    """``P_a' = H_a P_a``. P : (..., 3, 3, 4), H : (..., 3, 3, 3) -> (..., 3, 3, 4)."""
    out: Array = H @ P
    return out


def transform_points(m: Array, H: Array) -> Array:
    """``m' = H m``. m : (..., 3), H : (3, 3) or broadcasting (..., 3, 3) -> (..., 3)."""
    out: Array = np.einsum("...uv,...v->...u", H, m)
    return out


def transform_lines(l: Array, H: Array) -> Array:  # noqa: E741 - a line is l
    """``l' = H^-T l``, so that ``l'·m' = l·m``. l : (..., 3), H : (..., 3, 3) -> (..., 3)."""
    out: Array = np.einsum("...vu,...v->...u", np.linalg.inv(H), l)
    return out


def inverse(H: Array) -> Array:
    """The inverse transforms, shape as H."""
    out: Array = np.linalg.inv(H)
    return out
