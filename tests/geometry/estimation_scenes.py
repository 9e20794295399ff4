"""Synthetic three-view scenes for the estimation tests: cameras of a plausible rig (focal
800 px, principal point (640, 480)), points in front of them, lines and segments, in pixels."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from app.geometry.trifocal import tensor_from_cameras


@dataclass
class Scene:
    cameras: np.ndarray        # (3, 3, 4), pixels
    X: np.ndarray              # (N, 4) space points
    points: np.ndarray         # (N, 3, 2)
    lines: np.ndarray          # (M, 3, 3) homogeneous image lines
    segments: np.ndarray       # (M, 3, 4) end points (different per view)

    @property
    def tensor(self) -> np.ndarray:
        P = self.cameras
        T = tensor_from_cameras(P[0], P[1], P[2])
        return T / np.linalg.norm(T)


def _rotation(rng, angle):
    w = rng.normal(size=3)
    w *= angle / np.linalg.norm(w)
    K = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
    th = np.linalg.norm(w)
    K /= th
    return np.eye(3) + np.sin(th) * K + (1 - np.cos(th)) * K @ K


def cameras(rng) -> np.ndarray:
    K = np.array([[800.0, 0, 640], [0, 800.0, 480], [0, 0, 1]])
    centres = np.array([[-1.0, 0, 0], [0.1, 0.4, 0.2], [1.0, -0.1, 0.3]])
    centres += 0.1 * rng.normal(size=(3, 3))
    P = []
    for c in centres:
        R = _rotation(rng, 0.1)
        P.append(K @ R @ np.hstack([np.eye(3), -c[:, None]]))
    return np.array(P)


def project(P, X):
    m = np.einsum("vab,nb->nva", P, X)
    return m[..., :2] / m[..., 2:]


def space_points(rng, n, planar=False):
    X = np.column_stack([rng.uniform(-2, 2, n), rng.uniform(-1.5, 1.5, n),
                         rng.uniform(5, 9, n), np.ones(n)])
    if planar:
        X[:, 2] = 7.0 + 0.3 * X[:, 0] - 0.2 * X[:, 1]
    return X


def scene(rng, n_points=0, n_lines=0, noise=0.0, planar=False) -> Scene:
    P = cameras(rng)
    X = space_points(rng, n_points, planar)
    pts = project(P, X) + noise * rng.normal(size=(n_points, 3, 2))
    A, B = space_points(rng, n_lines), space_points(rng, n_lines)
    # each view sees its own piece of the line: end points at different parameters
    segs = []
    for v in range(3):
        s, t = rng.uniform(-0.3, 0.4, n_lines), rng.uniform(0.6, 1.3, n_lines)
        E0 = A + s[:, None] * (B - A)
        E1 = A + t[:, None] * (B - A)
        e0 = project(P[v:v + 1], E0)[:, 0]
        e1 = project(P[v:v + 1], E1)[:, 0]
        segs.append(np.concatenate([e0, e1], axis=-1))
    segs = np.stack(segs, axis=1) + noise * rng.normal(size=(n_lines, 3, 4))
    one = np.ones((n_lines, 3, 1))
    lines = np.cross(np.concatenate([segs[..., :2], one], -1),
                     np.concatenate([segs[..., 2:], one], -1))
    return Scene(cameras=P, X=X, points=pts, lines=lines, segments=segs)
