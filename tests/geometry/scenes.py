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


# --- single cameras of every kind, for the singular values (camera.RANK_TOL and the closed
# forms' acceptance) -------------------------------------------------------------------------

def with_values(rng: np.random.Generator, s: list[float]) -> np.ndarray:
    """A 3x4 matrix with singular values s, random singular vectors."""
    u, _, vt = np.linalg.svd(rng.normal(size=(3, 4)), full_matrices=False)
    return np.asarray(u @ np.diag(s) @ vt)


def krt(rng: np.random.Generator, focal: float) -> np.ndarray:
    K = np.array([[focal, 0.0, rng.uniform(0.2, 0.4) * focal],
                  [0.0, focal, rng.uniform(0.15, 0.3) * focal], [0.0, 0.0, 1.0]])
    R = np.linalg.qr(rng.normal(size=(3, 3)))[0]
    return np.asarray(K @ np.c_[R, rng.normal(size=3) * [1.0, 1.0, 5.0]])


def affine_camera(rng: np.random.Generator) -> np.ndarray:
    P = rng.normal(size=(3, 4))
    P[2, :3] = 0.0
    return P


CAMERA_KINDS = {
    "normal": lambda rng: rng.normal(size=(3, 4)),
    "scaled": lambda rng: rng.normal(size=(3, 4)) * 10.0 ** rng.integers(-120, 120),
    "uniform": lambda rng: rng.uniform(-1.0, 1.0, size=(3, 4)),
    "integers": lambda rng: rng.integers(-3, 4, size=(3, 4)).astype(float),
    "affine": affine_camera,
    "krt_1e3": lambda rng: krt(rng, 1e3),
    "krt_2": lambda rng: krt(rng, 2.0),
    "graded": lambda rng: with_values(rng, [1.0, 10.0 ** -rng.uniform(0, 1),
                                            10.0 ** -rng.uniform(0, 3)]),
    "close": lambda rng: with_values(rng, list(rng.permutation(
        [1.0, 1.0 + 10.0 ** -rng.uniform(0, 8), rng.uniform(0.05, 1.0)]))),
    "nearly_rank_2": lambda rng: with_values(rng, [1.0, 0.5, 10.0 ** -rng.uniform(8, 16)]),
}


def centres_off_a_line(rng: np.random.Generator, offset: float) -> np.ndarray:
    """Camera triples whose centres are off a line by ``offset`` (relative), at any scale."""
    c = [rng.normal(size=3) for _ in range(2)]
    t = rng.uniform(-2.0, 3.0)
    c.append(c[0] + t * (c[1] - c[0]) + offset * rng.normal(size=3))
    P = np.stack([rng.normal(size=(3, 3)) @ np.c_[np.eye(3), -x] for x in c])
    return np.asarray(P * 10.0 ** rng.uniform(-100, 100, size=(3, 1, 1)))
