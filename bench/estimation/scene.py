"""Julià & Monasse's synthetic three-view scene, and gross outliers.

The parameters are those of ``generateSyntheticScene.m`` in their TFT_vs_Fund code (listed in
../shared/data/README.md): a 36x24 mm sensor at 50 px/mm (1800x1200 px), f = 50 mm
(2500 px), principal point (900, 600); centres C1 = (0, -1400, 400), C2 = (-400, -1000, 0),
C3 = (600, -800, -200) mm, each camera rotated so that its optical axis passes through the
origin; points uniform in the 400 mm cube centred at the origin, kept when their noisy
projections fall inside all three images (drawn again until N are kept); Gaussian noise of
sigma px on each image coordinate. Random numbers come from numpy's default_rng(seed), not
MATLAB's, so the scenes are theirs in distribution, not draw for draw.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

WIDTH, HEIGHT = 1800.0, 1200.0
FOCAL_PX = 2500.0
PRINCIPAL = (900.0, 600.0)
CENTRES = np.array([[0.0, -1400.0, 400.0], [-400.0, -1000.0, 0.0], [600.0, -800.0, -200.0]])
HALF_CUBE = 200.0


@dataclass(frozen=True)
class Scene:
    """One synthetic triplet: cameras (3, 3, 4), noisy and noise-free image points (N, 3, 2),
    the space points (N, 3), and which correspondences are gross outliers (N bools)."""

    P: np.ndarray
    points: np.ndarray
    points_true: np.ndarray
    X: np.ndarray
    outlier: np.ndarray
    sigma: float
    seed: int


def calibration() -> np.ndarray:
    return np.array([[FOCAL_PX, 0.0, PRINCIPAL[0]], [0.0, FOCAL_PX, PRINCIPAL[1]],
                     [0.0, 0.0, 1.0]])


def rotation_taking(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """The rotation about the axis u x v that takes the direction of u to that of v
    (Rodrigues' formula); for a centre C, R = rotation_taking(C, -z) makes the camera's axis
    +z point from C to the origin."""
    u = u / np.linalg.norm(u)
    v = v / np.linalg.norm(v)
    w = np.cross(u, v)
    s, c = np.linalg.norm(w), float(u @ v)
    k = w / s
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return c * np.eye(3) + s * kx + (1.0 - c) * np.outer(k, k)


def cameras() -> np.ndarray:
    """The three cameras K R_i [I | -C_i], shape (3, 3, 4)."""
    K = calibration()
    out = []
    for C in CENTRES:
        R = rotation_taking(C, np.array([0.0, 0.0, -1.0]))
        out.append(K @ R @ np.hstack([np.eye(3), -C[:, None]]))
    return np.stack(out)


def project(P: np.ndarray, X: np.ndarray) -> np.ndarray:
    """P (V, 3, 4), X (N, 3) -> image points (N, V, 2)."""
    u = np.einsum("vij,nj->nvi", P[..., :3], X) + P[None, :, :, 3]
    return u[..., :2] / u[..., 2:3]


def inside(x: np.ndarray) -> np.ndarray:
    """(N, V, 2) -> (N,) True where every view's point lies in the 1800x1200 image."""
    return ((x[..., 0] >= 0) & (x[..., 0] <= WIDTH) & (x[..., 1] >= 0)
            & (x[..., 1] <= HEIGHT)).all(axis=1)


def synthetic_scene(n: int, sigma: float = 1.0, seed: int = 0,
                    outlier_fraction: float = 0.0) -> Scene:
    """Julià & Monasse's scene with n correspondences, of which round(outlier_fraction * n)
    (the first ones after a seeded shuffle) are replaced by gross outliers: independent
    uniform points in each of the three images, drawn again while one lies within 20 px of
    the true track (so an "outlier" is never a genuine match by chance)."""
    rng = np.random.default_rng(seed)
    P = cameras()
    X = np.zeros((0, 3))
    x = np.zeros((0, 3, 2))
    xt = np.zeros((0, 3, 2))
    while len(X) < n:
        m = n - len(X)
        Xm = rng.uniform(-HALF_CUBE, HALF_CUBE, size=(m, 3))
        tm = project(P, Xm)
        nm = tm + sigma * rng.standard_normal(tm.shape)
        keep = inside(nm)
        X, x, xt = (np.concatenate([X, Xm[keep]]), np.concatenate([x, nm[keep]]),
                    np.concatenate([xt, tm[keep]]))
    outlier = np.zeros(n, dtype=bool)
    k = int(round(outlier_fraction * n))
    if k:
        idx = rng.permutation(n)[:k]
        outlier[idx] = True
        for i in idx:
            while True:
                cand = rng.uniform([0.0, 0.0], [WIDTH, HEIGHT], size=(3, 2))
                if np.linalg.norm(cand - xt[i], axis=1).min() > 20.0:
                    break
            x[i] = cand
    return Scene(P=P, points=x, points_true=xt, X=X, outlier=outlier, sigma=sigma, seed=seed)
