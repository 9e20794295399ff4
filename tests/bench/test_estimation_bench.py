"""The estimation benchmark's own tools (bench/estimation): the scene is Julià & Monasse's, the
scipy measures are optimal, the reference fit reaches the maximum-likelihood optimum.

Small and fast: a handful of scenes of at most 40 points.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import least_squares

from bench.estimation import measures as m
from bench.estimation.reference import reference_fit, to_first_canonical
from bench.estimation.scene import CENTRES, HEIGHT, WIDTH, calibration, cameras, synthetic_scene


def tensor(P: np.ndarray) -> np.ndarray:
    """Eq. 22, written here again so that this file needs nothing from app/."""
    pairs = [(1, 2), (2, 0), (0, 1)]
    T = np.empty((3, 3, 3))
    for n, (a, b) in enumerate(pairs):
        for u in range(3):
            for v in range(3):
                T[n, u, v] = np.linalg.det(np.stack([P[0][a], P[0][b], P[1][u], P[2][v]]))
    return T / np.linalg.norm(T)


def same_up_to_sign(a: np.ndarray, b: np.ndarray) -> float:
    a, b = a.ravel() / np.linalg.norm(a), b.ravel() / np.linalg.norm(b)
    return float(min(np.linalg.norm(a - b), np.linalg.norm(a + b)))


def test_scene_has_julia_monasse_parameters() -> None:
    P = cameras()
    K = calibration()
    assert np.allclose(K, [[2500, 0, 900], [0, 2500, 600], [0, 0, 1]])
    for Pv, C in zip(P, CENTRES, strict=True):
        assert np.allclose(Pv @ np.append(C, 1.0), 0, atol=1e-6)  # centre
        u = Pv @ np.array([0.0, 0.0, 0.0, 1.0])
        assert np.allclose(u[:2] / u[2], [900, 600])  # looks at the origin
        M = Pv[:, :3]
        R = np.linalg.solve(K, M)
        assert np.allclose(R @ R.T, np.eye(3), atol=1e-12) and np.linalg.det(R) > 0
        assert (R @ (-C))[2] > 0  # the origin is in front
    s = synthetic_scene(40, sigma=1.0, seed=3)
    assert s.points.shape == (40, 3, 2) and (np.abs(s.X) <= 200).all()
    x = s.points
    assert ((x[..., 0] >= 0) & (x[..., 0] <= WIDTH) & (x[..., 1] >= 0)
            & (x[..., 1] <= HEIGHT)).all()
    noise = (s.points - s.points_true).ravel()
    assert 0.6 < noise.std() < 1.4  # sigma = 1 px per coordinate
    again = synthetic_scene(40, sigma=1.0, seed=3)
    assert np.array_equal(again.points, s.points)
    assert not np.array_equal(synthetic_scene(40, sigma=1.0, seed=4).points, s.points)


def test_outliers_are_gross_and_counted() -> None:
    s = synthetic_scene(40, sigma=0.3, seed=1, outlier_fraction=0.5)
    assert s.outlier.sum() == 20
    far = np.linalg.norm(s.points - s.points_true, axis=-1).min(axis=1)
    assert (far[s.outlier] > 20).all() and (far[~s.outlier] < 5).all()
    inl = m.reference_inliers(s.P, s.points, 1.0)
    assert not inl[s.outlier].any() and inl[~s.outlier].mean() > 0.9


def test_optimal_triangulation_is_each_points_own_minimum() -> None:
    s = synthetic_scene(12, sigma=2.0, seed=5)
    X = m.triangulate_optimal(s.P, s.points)
    for i in range(len(X)):  # one dense least_squares per point, from the answer moved away
        def r(y: np.ndarray, i: int = i) -> np.ndarray:
            u = np.einsum("vij,j->vi", s.P, np.append(y, 1.0))
            return (u[:, :2] / u[:, 2:] - s.points[i]).ravel()
        y0 = X[i, :3] / X[i, 3] + 5.0
        ref = least_squares(r, y0, method="lm", xtol=1e-15, ftol=1e-15)
        ours = r(X[i, :3] / X[i, 3])
        assert np.sum(ours ** 2) <= 2 * ref.cost * (1 + 1e-9) + 1e-18


def test_measures_vanish_without_noise_and_see_noise() -> None:
    s = synthetic_scene(20, sigma=0.0, seed=2)
    pm = m.point_measure(s.P, s.points, s.points_true)
    assert pm.rms < 1e-9 and pm.rms_true is not None and pm.rms_true < 1e-9
    noisy = synthetic_scene(2000, sigma=1.0, seed=2)
    pm = m.point_measure(noisy.P, noisy.points, noisy.points_true)
    # true cameras: 3 of the 6 coordinates per point are left, so RMS ~ sigma
    assert 0.95 < pm.rms < 1.05 and pm.rms_true is not None and 0.95 < pm.rms_true < 1.05


def _segments(P: np.ndarray, rng: np.random.Generator, k: int, sigma: float) -> np.ndarray:
    A = rng.uniform(-150, 150, (k, 3))
    B = A + rng.uniform(-80, 80, (k, 3))
    from bench.estimation.scene import project
    a, b = project(P, A), project(P, B)
    seg = np.concatenate([a, b], axis=-1)
    return seg + sigma * rng.standard_normal(seg.shape)


def test_segment_measure_zero_for_exact_lines_and_minimal_otherwise() -> None:
    rng = np.random.default_rng(0)
    P = cameras()
    seg = _segments(P, rng, 15, 0.0)
    # end points anywhere on the lines: slide them along their image lines
    assert m.segment_measure(P, seg).rms < 1e-8
    noisy = _segments(P, rng, 15, 1.0)
    best = m.segment_measure(P, noisy)
    A, B, c = m.triangulate_lines(P, noisy)
    U = m.line_tangent(A, B)
    for _ in range(5):  # any other line pair does worse
        A2, B2 = m.move_lines(A, B, U, 1e-3 * rng.standard_normal(4 * len(A)))
        d = m.segment_distances(c.P, A2, B2, c.x, c.scale)
        assert np.sqrt(np.mean(d ** 2)) >= best.rms - 1e-12


def test_reference_fit_recovers_a_noise_free_scene() -> None:
    s = synthetic_scene(12, sigma=0.0, seed=7)
    Pc, _ = to_first_canonical(s.P)
    rng = np.random.default_rng(1)
    start = Pc.copy()
    start[1:] *= 1 + 1e-4 * rng.standard_normal((2, 3, 4))
    fit = reference_fit(start, s.points)
    assert fit.point_rms is not None and fit.point_rms < 1e-8
    assert np.allclose(fit.P[0], np.hstack([np.eye(3), np.zeros((3, 1))]))
    assert same_up_to_sign(tensor(fit.P), tensor(s.P)) < 1e-8


def test_reference_fit_is_the_optimum_and_beats_the_true_cameras() -> None:
    s = synthetic_scene(25, sigma=1.0, seed=11)
    fit = reference_fit(s.P, s.points)
    true_rms = m.point_measure(s.P, s.points).rms
    ours = m.point_measure(fit.P, s.points)
    assert fit.point_rms is not None
    assert ours.rms == pytest.approx(fit.point_rms, rel=1e-7)  # the measure agrees
    assert fit.point_rms < true_rms
    # about sigma sqrt(1 - 6/N) (conventions §4): loose, one scene
    assert 0.6 < fit.point_rms / np.sqrt(1 - 6 / 25) < 1.4
    # from another start, the same optimum
    rng = np.random.default_rng(2)
    Pc, _ = to_first_canonical(s.P)
    start = Pc.copy()
    start[1:] *= 1 + 1e-3 * rng.standard_normal((2, 3, 4))
    again = reference_fit(start, s.points)
    assert again.point_rms == pytest.approx(fit.point_rms, rel=1e-6)


def test_reference_fit_with_segments_reduces_the_end_point_distances() -> None:
    rng = np.random.default_rng(4)
    P = cameras()
    seg = _segments(P, rng, 20, 1.0)
    s = synthetic_scene(10, sigma=1.0, seed=4)
    true_seg = m.segment_measure(P, seg).rms
    fit = reference_fit(P, s.points, seg)
    assert fit.segment_rms is not None and fit.segment_rms < true_seg
    assert m.segment_measure(fit.P, seg).rms == pytest.approx(fit.segment_rms, rel=1e-4)
    only = reference_fit(P, None, seg)
    assert only.segment_rms is not None and only.segment_rms <= fit.segment_rms + 1e-9


def test_variable_projection_reaches_the_joint_optimum() -> None:
    s = synthetic_scene(30, sigma=1.0, seed=13)
    joint = reference_fit(s.P, s.points, joint=True)
    varpro = reference_fit(s.P, s.points, joint=False)
    assert joint.point_rms is not None and varpro.point_rms is not None
    assert varpro.point_rms == pytest.approx(joint.point_rms, rel=1e-10)
    assert same_up_to_sign(tensor(varpro.P), tensor(joint.P)) < 1e-6
