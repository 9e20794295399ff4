"""Configurations shared by the geometry tests: unit tensors near and far from the manifold,
tensors with rank-1 slices (Remark 1), collinear centres, and the special tensors of the
algebraic check."""

from __future__ import annotations

import numpy as np

from app.geometry.camera import optical_centre
from app.geometry.trifocal import canonical_tensor, trifocal_from_cameras, validate_tensor


def unit(T):
    return T / np.linalg.norm(T.reshape(T.shape[:-3] + (-1,)), axis=-1)[..., None, None, None]


def noisy(rng, n, noise):
    T = unit(trifocal_from_cameras(rng.normal(size=(n, 3, 3, 4))).tensor)
    N = rng.normal(size=T.shape)
    return unit(T + noise * N / np.linalg.norm(N.reshape(n, -1), axis=1)[:, None, None, None])


def rank_one_unit(rng):
    """Remark 1: X[:, 0] = e21 makes T[0] = e21 (e31 - Y[:, 0])^T of rank 1."""
    X, Y = rng.normal(size=(2, 3, 3))
    e21, e31 = rng.normal(size=(2, 3))
    X[:, 0] = e21
    return unit(canonical_tensor(X, e21, Y, e31))


def mixed(rng):
    """Exact, near, far and random tensors, and one with a rank-1 slice, 7 of each kind."""
    parts = [unit(trifocal_from_cameras(rng.normal(size=(7, 3, 3, 4))).tensor)]
    parts += [noisy(rng, 7, noise) for noise in (1e-9, 1e-6, 1e-3, 3e-2)]
    parts += [unit(rng.normal(size=(7, 3, 3, 3)))]
    parts += [np.stack([unit(rank_one_unit(rng) + 1e-6 * rng.normal(size=(3, 3, 3)))
                        for _ in range(7)])]
    return np.concatenate(parts)


def collinear_cameras(rng):
    P = rng.normal(size=(3, 3, 4))
    C = optical_centre(P[:2])
    target = 0.3 * C[0] + 0.7 * C[1]          # a point on the line C1 C2
    # move camera 3 so that its centre is target: P3' = P3 with the 4th column adjusted
    A = P[2, :, :3]
    P[2, :, 3] = -A @ (target[:3] / target[3])
    return P


CORRECTED_PROP27 = np.array([[[0, 0, 0], [1, 1, 0], [1, 0, 1]],
                             [[-1, -1, 0], [0, 0, 0], [0, 1, 0]],
                             [[1, 0, 1], [0, 1, 0], [0, 0, 0]]], dtype=float)


def tensors(rng: np.random.Generator, shape: tuple[int, ...], noise: float) -> np.ndarray:
    T = trifocal_from_cameras(rng.normal(size=shape + (3, 3, 4))).tensor
    return validate_tensor(T + noise * rng.normal(size=T.shape)) if noise else T


def rank_one_slice(rng: np.random.Generator, n: int = 0) -> np.ndarray:
    """Remark 1: canonical cameras with X[:, n] = e21 make T[n] of rank 1."""
    X, Y = rng.normal(size=(2, 3, 3))
    e21, e31 = rng.normal(size=(2, 3))
    X[:, n] = e21
    return validate_tensor(canonical_tensor(X, e21, Y, e31))


def special(rng: np.random.Generator) -> np.ndarray:
    """Rank-1 slices (Remark 1) on each side, random tensors, Prop. 27 as corrected (null
    lines of the identity), and a tensor with two equal slices (degenerate null lines)."""
    X, Y = rng.normal(size=(2, 3, 3))
    e21, e31 = rng.normal(size=(2, 3))
    Y[:, 2] = e31                                     # T[2] of rank 1 read on the right
    equal = tensors(rng, (), 0.0)
    equal[1] = equal[0]
    return np.stack([rank_one_slice(rng, 0), rank_one_slice(rng, 1),
                     validate_tensor(canonical_tensor(X, e21, Y, e31)),
                     validate_tensor(rng.normal(size=(3, 3, 3))),
                     validate_tensor(CORRECTED_PROP27), validate_tensor(equal)])
