"""Julià & Monasse's synthetic three-view scene (../shared/data/README.md) for the tests of the
measures and the gold standard: cameras in mm and pixels, points in a 400 mm cube, segments
whose end points differ per view."""

from __future__ import annotations

import numpy as np


def look_at(C: np.ndarray, f: float = 2500.0, pp: tuple[float, float] = (900.0, 600.0)):
    z = -C / np.linalg.norm(C)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    R = np.stack([x, np.cross(z, x), z])
    K = np.array([[f, 0, pp[0]], [0, f, pp[1]], [0, 0, 1]])
    return K @ np.hstack([R, -R @ C[:, None]])


def cameras() -> np.ndarray:
    """Julià & Monasse's synthetic cameras (mm, pixels)."""
    return np.stack([look_at(np.array(c)) for c in
                     ([0, -1400, 400.0], [-400, -1000, 0.0], [600, -800, -200.0])])


def project(P: np.ndarray, Y: np.ndarray) -> np.ndarray:
    w = np.einsum("vij,nj->nvi", P, np.hstack([Y, np.ones((len(Y), 1))]))
    return w[..., :2] / w[..., 2:]


def scene_points(rng: np.random.Generator, n: int):
    P = cameras()
    Y = rng.uniform(-200, 200, size=(n, 3))
    return P, Y, project(P, Y)


def scene_segments(rng: np.random.Generator, n: int):
    P = cameras()
    A, B = rng.uniform(-200, 200, size=(2, n, 3))
    segs = np.empty((n, 3, 4))
    for v in range(3):
        t1, t2 = rng.uniform(0, 0.3, (n, 1)), rng.uniform(0.7, 1, (n, 1))
        segs[:, v, :2] = project(P, A + t1 * (B - A))[:, v]
        segs[:, v, 2:] = project(P, A + t2 * (B - A))[:, v]
    Ah, Bh = np.hstack([A, np.ones((n, 1))]), np.hstack([B, np.ones((n, 1))])
    L = np.stack([Ah[:, i] * Bh[:, j] - Ah[:, j] * Bh[:, i]
                  for i, j in ((0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3))], axis=-1)
    return P, L / np.linalg.norm(L, axis=1, keepdims=True), segs
