"""One camera (paper section 3, Props. 6-12; docs/conventions.md §1).

A camera is a (..., 3, 4) array whose rows are the projection planes Gamma, Lambda, Theta.
"""

from __future__ import annotations

from typing import Any, Literal, overload

import numpy as np

from ._arrays import Array, as_array, condition, unit
from .errors import RankDeficientCameraError
from .lines import INNER, centre_of_rows, meet

# Row pairs of the projection rays: Lambda^Theta, Theta^Gamma, Gamma^Lambda.
PAIRS = ((1, 2), (2, 0), (0, 1))
_PA = np.array([p[0] for p in PAIRS])
_PB = np.array([p[1] for p in PAIRS])

RANK_TOL = 1e-12


def camera_singular_values(P: Array) -> Array:
    """Singular values of each (conditioned) camera, shape (..., 3), largest first."""
    out: Array = np.linalg.svd(P, compute_uv=False)
    return out


@overload
def validate_cameras(P: Any, name: str = ..., *, rank_tol: float = ...,
                     with_singular_values: Literal[False] = ...) -> Array: ...


@overload
def validate_cameras(P: Any, name: str = ..., *, rank_tol: float = ...,
                     with_singular_values: Literal[True]) -> tuple[Array, Array]: ...


def validate_cameras(P: Any, name: str = "camera", *, rank_tol: float = RANK_TOL,
                     with_singular_values: bool = False) -> Array | tuple[Array, Array]:
    """Check shape, finiteness and rank 3; return the cameras conditioned by powers of two.

    P : array_like, shape (..., 3, 4). Raises RankDeficientCameraError naming the first
    offending item when the smallest singular value is below ``rank_tol`` times the largest.
    """
    a = condition(as_array(P, (3, 4), name), 2, name, allow_zero=True)
    s = camera_singular_values(a)
    bad = s[..., 2] <= rank_tol * s[..., 0]
    if bad.any():
        index = tuple(int(i) for i in np.argwhere(bad)[0])
        where = name + "".join(f"[{i}]" for i in index)
        raise RankDeficientCameraError(
            f"{where} has rank < 3 (singular values {np.array2string(s[index], precision=3)}): "
            "it is not a camera", field=name, index=index)
    return (a, s) if with_singular_values else a


def condition_number(P: Array) -> Array:
    """sigma_1 / sigma_3 of each camera."""
    s = camera_singular_values(P)
    out: Array = s[..., 0] / s[..., 2]
    return out


def optical_centre(P: Array) -> Array:
    """Optical centre C = Gamma ^ Lambda ^ Theta, the signed minors of P (Prop. 7): P C = 0."""
    return centre_of_rows(P)


def projection_rays(P: Array) -> Array:
    """Projection rays Lambda^Theta, Theta^Gamma, Gamma^Lambda, shape (..., 3, 6)."""
    P = np.asarray(P, float)
    return meet(P[..., _PA, :], P[..., _PB, :])


def line_projection_matrix(P: Array) -> Array:
    """The 3x6 matrix acting on Plücker coordinates: ``l = rays . W . L`` (eqs. 12-14)."""
    out: Array = projection_rays(P) @ INNER
    return out


def project_points(P: Array, M: Array) -> Array:
    """Image m = P M of space points M (..., 4)."""
    out: Array = np.einsum("...ij,...j->...i", P, M)
    return out


def project_line(P: Array, L: Array) -> Array:
    """Image of a space line: ``l_n = [ray_n | L]`` (eq. 12). L (..., 6) -> (..., 3)."""
    out: Array = np.einsum("...ij,...j->...i", line_projection_matrix(P), L)
    return out


def backproject_line(P: Array, l: Array) -> Array:  # noqa: E741
    """Plane through the optical centre and the image line l: ``P^T l`` (Prop. 9)."""
    out: Array = np.einsum("...ij,...i->...j", P, l)
    return out


def focal_plane(P: Array) -> Array:
    """The focal plane Theta, the third row (Prop. 12)."""
    return np.asarray(P, float)[..., 2, :].copy()


def is_affine(P: Array, tol: float = 1e-12) -> Array:
    """True where Theta is proportional to (0, 0, 0, 1): a parallel projection (section 3.1)."""
    theta = unit(focal_plane(P))
    out: Array = np.sqrt(np.sum(theta[..., :3] ** 2, axis=-1)) <= tol
    return out
