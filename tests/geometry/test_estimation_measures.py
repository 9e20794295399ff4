"""The measures of docs/conventions.md §4: optimal triangulation of points and of segments, and the
residuals."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import least_squares

from app.geometry.errors import DegenerateConfigurationError, InvalidInputError
from app.geometry.estimation import linear
from app.geometry.estimation import measures as m
from app.geometry.estimation import plucker as pl
from app.geometry.estimation.lanes4 import spd_solve
from tests.geometry.julia_scene import cameras, scene_points, scene_segments


def point_cost(P: np.ndarray, X: np.ndarray, x: np.ndarray) -> np.ndarray:
    w = P @ X
    return (w[:, :2] / w[:, 2:] - x).ravel()


def segment_cost(P: np.ndarray, a: np.ndarray, b: np.ndarray, s: np.ndarray) -> np.ndarray:
    out = []
    for v in range(3):
        li = np.cross(P[v] @ a, P[v] @ b)
        li = li / np.hypot(li[0], li[1])
        out += [li @ np.append(s[v, :2], 1), li @ np.append(s[v, 2:], 1)]
    return np.array(out)


def _count_lanes(monkeypatch, name, which):
    """Record the number of lanes of argument ``which`` in every call of measures.<name>."""
    real = getattr(m, name)
    seen: list[int] = []

    def spy(*args):
        seen.append(int(np.prod(np.asarray(args[which]).shape[1:])))
        return real(*args)

    monkeypatch.setattr(m, name, spy)
    return seen


def _with_and_without_compaction(monkeypatch, fit, terms, *args):
    """fit(*args) with every lane carried to the end of the loop, then with the converged
    lanes leaving it as soon as any has, and the lanes of each call of measures.<terms> in
    the second."""
    monkeypatch.setattr(m, "COMPACT", math.inf)
    full = fit(*args)
    lanes = _count_lanes(monkeypatch, terms, 1)
    monkeypatch.setattr(m, "COMPACT", 0.5)
    monkeypatch.setattr(m, "COMPACT_LANES", 1)
    return full, fit(*args), lanes


def _zero_until_moved(rng, residuals, P, measured, view):
    """Noise-free measurements: zero residuals with their cameras, clearly not with one
    camera moved by 1e-3 of its norm."""
    Pp = P.copy()
    Pp[view] += 1e-3 * np.linalg.norm(P[view]) * rng.normal(size=(3, 4))
    assert np.max(residuals(P, measured)) < 1e-9
    assert np.median(residuals(Pp, measured)) > 1e-2


class TestPointFit:
    def test_noise_free_gives_the_points_and_zero_residuals(self, rng):
        P, Y, x = scene_points(rng, 50)
        fit = m.point_fit(P, x)
        X = fit.points3d
        assert np.max(np.abs(X[:, :3] / X[:, 3:] - Y)) < 1e-8
        assert np.max(fit.residuals) < 1e-9
        assert np.max(np.abs(fit.reprojected - x)) < 1e-9

    def test_equals_a_brute_force_minimisation(self, rng):
        P, Y, x = scene_points(rng, 6)
        x = x + rng.normal(size=x.shape)
        fit = m.point_fit(P, x)
        for i in range(6):
            start = Y[i] + 5.0
            ref = least_squares(lambda y, xi: point_cost(P, np.append(y, 1.0), xi), start,
                                args=(x[i],), xtol=1e-15, ftol=1e-15, gtol=1e-15)
            assert abs(np.sqrt(np.sum(ref.fun ** 2) / 3) - fit.residuals[i]) < 1e-8
            X = fit.points3d[i]
            assert np.max(np.abs(X[:3] / X[3] - ref.x)) < 1e-6

    def test_gradient_vanishes_and_beats_the_dlt(self, rng):
        P, _, x = scene_points(rng, 40)
        x = x + 2.0 * rng.normal(size=x.shape)
        fit = m.point_fit(P, x)
        for i in range(40):
            X = fit.points3d[i]
            # the DLT point: least right singular vector of the six equations (pixels)
            A = np.concatenate([x[i, v, :, None] * P[v, 2] - P[v, :2] for v in range(3)])
            dlt = np.linalg.svd(A)[2][-1]
            assert np.sum(point_cost(P, dlt, x[i]) ** 2) >= 3 * fit.residuals[i] ** 2 - 1e-9
            # central differences of the cost in the three tangent directions of X
            basis = np.linalg.svd(X[None])[2][1:]
            h = 1e-6
            grad = [(np.sum(point_cost(P, X + h * b, x[i]) ** 2)
                     - np.sum(point_cost(P, X - h * b, x[i]) ** 2)) / (2 * h) for b in basis]
            scale = np.linalg.norm(P[0]) * np.abs(np.sum(point_cost(P, X, x[i]))) + 1.0
            assert np.max(np.abs(grad)) < 1e-3 * scale

    def test_batch_equals_loop_and_broadcasts(self, rng):
        P, _, x = scene_points(rng, 30)
        xs = np.stack([x + rng.normal(size=x.shape) for _ in range(3)])
        Ps = np.stack([P, P * 2.0, P + 1e-3 * rng.normal(size=P.shape)])
        batch = m.point_fit(Ps, xs)
        for b in range(3):
            one = m.point_fit(Ps[b], xs[b])
            assert np.allclose(batch.residuals[b], one.residuals, rtol=1e-10, atol=1e-12)
            assert np.allclose(np.abs(np.sum(batch.points3d[b] * one.points3d, -1)), 1.0,
                               atol=1e-12)
        shared = m.point_residuals(Ps, xs[0])
        assert shared.shape == (3, 30)
        assert np.allclose(shared[1], m.point_residuals(Ps[1], xs[0]), rtol=1e-10, atol=1e-12)

    def test_converged_points_leave_the_loop_with_the_same_answers(self, rng, monkeypatch):
        # gross outliers converge slowly: once the others have, they iterate alone, and every
        # answer is the one of the loop that carries all the points to the end
        P, _, x = scene_points(rng, 60)
        x = x + 0.5 * rng.normal(size=x.shape)
        x[:15] += 40.0 * rng.normal(size=(15, 3, 2))
        full, out, lanes = _with_and_without_compaction(monkeypatch, m.point_fit, "point_terms",
                                                        P, x)
        assert max(lanes) == 60 and min(lanes) < 15
        assert np.max(np.abs(out.residuals - full.residuals)) < 1e-12
        assert np.array_equal(out.converged, full.converged)
        assert np.allclose(np.abs(np.sum(out.points3d * full.points3d, -1)), 1.0, atol=1e-9)
        assert np.max(np.abs(out.reprojected - full.reprojected)) < 1e-9

    def test_batch_equals_loop_while_points_leave_the_loop(self, rng, monkeypatch):
        monkeypatch.setattr(m, "COMPACT_LANES", 1)
        P, _, x = scene_points(rng, 20)
        xs = np.stack([x + rng.normal(size=x.shape) for _ in range(3)])
        xs[1, :4] += 30.0 * rng.normal(size=(4, 3, 2))
        Ps = np.stack([P, P * 2.0, P + 1e-3 * rng.normal(size=P.shape)])
        batch = m.point_fit(Ps, xs)
        for b in range(3):
            one = m.point_fit(Ps[b], xs[b])
            assert np.allclose(batch.residuals[b], one.residuals, rtol=1e-10, atol=1e-12)
            assert np.array_equal(batch.converged[b], one.converged)

    def test_perturbed_cameras_give_non_zero_residuals(self, rng):
        P, _, x = scene_points(rng, 20)
        _zero_until_moved(rng, m.point_residuals, P, x, view=2)

    def test_residuals_under_the_callers_normalisation_are_the_same(self, rng):
        # an estimator passes its own normalisation: that of these points gives the same bits
        P, _, x = scene_points(rng, 25)
        x = x + rng.normal(size=x.shape)
        own = linear.normalise(linear.correspondences(x, None, None)).nm
        assert np.array_equal(m.point_residuals(P, x, conditioning=own), m.point_residuals(P, x))

    def test_rigid_motion_of_one_view_keeps_the_residuals(self, rng):
        P, _, x = scene_points(rng, 25)
        x = x + rng.normal(size=x.shape)
        c, s = np.cos(0.7), np.sin(0.7)
        S = np.array([[c, -s, 300.0], [s, c, -50.0], [0, 0, 1]])
        x2 = x.copy()
        x2[:, 1] = x[:, 1] @ S[:2, :2].T + S[:2, 2]
        P2 = P.copy()
        P2[1] = S @ P[1]
        assert np.allclose(m.point_residuals(P2, x2), m.point_residuals(P, x), rtol=1e-9)

    def test_collinear_rays_are_refused(self):
        # three cameras on the x axis looking along it: the point (5, 0, 0) lies on the line
        # of the centres and its three rays are that line
        R = np.array([[0.0, 1, 0], [0, 0, 1], [1, 0, 0]])
        P = np.stack([R @ np.hstack([np.eye(3), -np.array([[t], [0.0], [0.0]])])
                      for t in (0.0, 1.0, 2.0)])
        x = np.zeros((2, 3, 2))
        x[0] = [[10.0, 3.0], [-7.0, 1.0], [2.0, 2.0]]
        with pytest.raises(DegenerateConfigurationError, match="point 1 cannot be triangulated"):
            m.point_fit(P, x)

    def test_bad_shapes_are_refused(self):
        with pytest.raises(InvalidInputError, match="points"):
            m.point_fit(cameras(), np.zeros((4, 3, 3)))
        with pytest.raises(InvalidInputError, match="points"):
            m.point_fit(cameras(), np.zeros((3, 2)))

    def test_empty(self):
        assert m.point_residuals(cameras(), np.zeros((0, 3, 2))).shape == (0,)


class TestPointTerms:
    def test_jacobian_against_finite_differences(self, rng):
        P, _, x = scene_points(rng, 5)
        Pn = rng.normal(size=(3, 3, 4, 1))
        X = pl.unit_lanes(rng.normal(size=(4, 5)))
        xn = rng.normal(size=(3, 2, 5))
        wv = np.array([[1.5], [0.7], [2.0]])
        _, J, _, _ = m.point_terms(Pn, X, xn, wv)
        h = 1e-6
        for c in range(4):
            dX = np.zeros((4, 1))
            dX[c] = h
            rp, _, _, _ = m.point_terms(Pn, X + dX, xn, wv)
            rm, _, _, _ = m.point_terms(Pn, X - dX, xn, wv)
            num = (rp - rm) / (2 * h)
            assert np.allclose(J[:, :, c], num, rtol=1e-6, atol=1e-6 * np.abs(num).max())
        # homogeneous of degree 0: J X = 0
        assert np.max(np.abs(np.einsum("vkc...,c...->vk...", J, X))) < 1e-10 * np.abs(J).max()


class TestSpdSolve:
    def test_equals_lapack(self, rng):
        G = rng.normal(size=(7, 4, 4))
        A = G @ G.transpose(0, 2, 1) + np.eye(4)
        b = rng.normal(size=(7, 4, 3))
        x = spd_solve(np.moveaxis(A, 0, -1), np.moveaxis(b, 0, -1))
        assert np.allclose(np.moveaxis(x, -1, 0), np.linalg.solve(A, b), rtol=1e-10)
        one = spd_solve(np.moveaxis(A, 0, -1), np.moveaxis(b[:, :, 0], 0, -1))
        assert np.allclose(one.T, np.linalg.solve(A, b[:, :, :1])[:, :, 0], rtol=1e-10)

    def test_ill_conditioned_to_its_condition(self, rng):
        # eigenvalues 1 .. 1e-8 in a random frame: Cramer's rule alone is off by up to 7e-5
        # here; with its refinement the error stays within cond * eps, as Cholesky's
        Q = np.linalg.qr(rng.normal(size=(200, 4, 4)))[0]
        A = Q @ (np.array([1.0, 1e-2, 1e-5, 1e-8])[:, None] * Q.transpose(0, 2, 1))
        b = rng.normal(size=(200, 4))
        x = spd_solve(np.moveaxis(A, 0, -1), b.T).T
        ref = np.linalg.solve(A, b[..., None])[..., 0]
        err = np.abs(x - ref).max(axis=1) / np.abs(ref).max(axis=1)
        assert err.max() < 1e8 * 1e-15 * 100

    def test_singular_stays_finite(self):
        A = np.zeros((4, 4, 2))
        A[0, 0] = 1.0                  # rank one: no solution, but no NaN or inf either
        x = spd_solve(A, np.ones((4, 2)))
        assert np.isfinite(x).all()


class TestSegmentFit:
    def test_noise_free_gives_the_lines_and_zero_residuals(self, rng):
        P, L, segs = scene_segments(rng, 15)
        fit = m.segment_fit(P, segs)
        assert np.max(np.abs(np.abs(np.sum(fit.lines3d * L, -1)) - 1.0)) < 1e-10
        assert np.max(fit.residuals) < 1e-9
        # the image lines pass through the end points (pixels)
        ends = np.concatenate([segs[..., :2], segs[..., 2:]], 0)
        li = np.concatenate([fit.image_lines] * 2, 0)
        d = np.abs(np.sum(li[..., :2] * ends, -1) + li[..., 2]) / np.hypot(li[..., 0], li[..., 1])
        assert np.max(d) < 1e-8

    def test_equals_a_brute_force_minimisation(self, rng):
        P, _, segs = scene_segments(rng, 5)
        segs = segs + rng.normal(size=segs.shape)
        fit = m.segment_fit(P, segs)
        for i in range(5):
            # two points of the fitted line (its meets with the planes x = -100 and x = 100:
            # the primal matrix maps a plane to the meet), moved, start the reference
            M = pl.line_matrix_lanes(fit.lines3d[i])
            ends = [M @ np.array([1.0, 0.0, 0.0, -c]) for c in (-100.0, 100.0)]
            start = np.concatenate([p[:3] / p[3] for p in ends]) + 1.0
            ref = least_squares(lambda q, si: segment_cost(P, np.append(q[:3], 1.0),
                                                           np.append(q[3:], 1.0), si),
                                start, args=(segs[i],), xtol=1e-15, ftol=1e-15, gtol=1e-15)
            assert abs(np.sqrt(np.sum(ref.fun ** 2) / 6) - fit.residuals[i]) < 1e-8

    def test_batch_equals_loop(self, rng):
        P, _, segs = scene_segments(rng, 8)
        ss = np.stack([segs + rng.normal(size=segs.shape) for _ in range(2)])
        Ps = np.stack([P, 3.0 * P])
        batch = m.segment_fit(Ps, ss)
        for b in range(2):
            one = m.segment_fit(Ps[b], ss[b])
            assert np.allclose(batch.residuals[b], one.residuals, rtol=1e-10, atol=1e-12)

    def test_converged_lines_leave_the_loop_with_the_same_answers(self, rng, monkeypatch):
        P, _, segs = scene_segments(rng, 24)
        segs = segs + 0.5 * rng.normal(size=segs.shape)
        segs[:5] += 25.0 * rng.normal(size=(5, 3, 4))
        full, out, lanes = _with_and_without_compaction(monkeypatch, m.segment_fit,
                                                        "line_terms", P, segs)
        assert max(lanes) == 24 and min(lanes) < 24
        assert np.max(np.abs(out.residuals - full.residuals)) < 1e-12
        assert np.array_equal(out.converged, full.converged)
        assert np.allclose(np.abs(np.sum(out.lines3d * full.lines3d, -1)), 1.0, atol=1e-9)

    def test_shared_segments_broadcast_with_batched_cameras(self, rng):
        P, _, segs = scene_segments(rng, 6)
        segs = segs + rng.normal(size=segs.shape)
        Ps = np.stack([P, 1.5 * P, P + 1e-3 * np.abs(P) * rng.normal(size=P.shape)])
        batch = m.segment_fit(Ps, segs)
        assert batch.residuals.shape == (3, 6) and batch.image_lines.shape == (3, 6, 3, 3)
        for b in range(3):
            one = m.segment_fit(Ps[b], segs)
            assert np.allclose(batch.residuals[b], one.residuals, rtol=1e-10, atol=1e-12)

    def test_perturbed_cameras_give_non_zero_residuals(self, rng):
        P, _, segs = scene_segments(rng, 10)
        _zero_until_moved(rng, m.segment_residuals, P, segs, view=1)

    def test_zero_length_segment_is_refused(self, rng):
        P, _, segs = scene_segments(rng, 3)
        segs[1, 2, 2:] = segs[1, 2, :2]
        with pytest.raises(DegenerateConfigurationError, match="segment 1 has zero length"):
            m.segment_fit(P, segs)

    def test_model_house_lines_and_points_converge_by_default(self):
        load = _shared_data_loader()
        P, points, segments = load.load_triplet("Model-House", (0, 1, 2))
        fit = m.segment_fit(P, segments)
        long = m.segment_fit(P, segments, max_iterations=500)
        assert fit.converged.all()
        assert np.allclose(fit.residuals, long.residuals, rtol=1e-9, atol=1e-12)
        pts = m.point_fit(P, points)
        assert pts.converged.all()
        # the measurements' own noise level (data README: 0.19-0.51 px with these cameras)
        assert 0.05 < np.sqrt(np.mean(pts.residuals ** 2)) < 1.0


class TestLineTerms:
    def test_jacobian_against_finite_differences(self, rng):
        P, L, segs = scene_segments(rng, 4)
        Pn = np.moveaxis(P / np.linalg.norm(P, axis=(1, 2), keepdims=True), 0, 0)[..., None]
        R = m.line_projections(Pn)
        s = np.moveaxis(segs / 1000.0, (0, 1), (-1, -2)).swapaxes(0, 1)   # (3, 4, M)
        e = m.segment_points(s)
        wv = np.array([[2.0], [1.0], [0.5]])
        U, w = pl.orthonormal(np.moveaxis(L, 0, -1))
        r0, G, _ = m.line_terms(R, pl.plucker(U, w), e, wv)
        J = np.einsum("vek...,vkj...,jp...->vep...", G, R, pl.plucker_tangent(U, w))
        h = 1e-6
        for p in range(4):
            d = np.zeros((4, 4))
            d[p] = h
            rp = m.line_terms(R, pl.plucker(*pl.rotate_line(U, w, d)), e, wv)[0]
            rm = m.line_terms(R, pl.plucker(*pl.rotate_line(U, w, -d)), e, wv)[0]
            num = (rp - rm) / (2 * h)
            assert np.allclose(J[:, :, p], num, rtol=1e-5, atol=1e-7 * np.abs(J).max())
        assert r0.shape == (3, 2, 4)


class TestOrthonormal:
    def test_representation_round_trip(self, rng):
        _, L, _ = scene_segments(rng, 6)
        U, w = pl.orthonormal(np.moveaxis(L, 0, -1))
        assert np.allclose(np.einsum("ijm,ikm->jkm", U, U), np.eye(3)[..., None], atol=1e-14)
        back = np.moveaxis(pl.plucker(U, w), 0, -1)
        assert np.allclose(np.abs(np.sum(back * L, -1)), 1.0, atol=1e-14)
        # a line through the origin (m = 0) and one at infinity (d = 0)
        special = np.array([[0, 0, 1.0, 0, 2.0, 0], [1.0, 0, 0, 0, 0, 0]]).T
        U, w = pl.orthonormal(special)
        assert np.allclose(np.abs(np.sum(pl.plucker(U, w) * special, 0))
                           / np.linalg.norm(special, axis=0), 1.0)



def _shared_data_loader():
    """The loader of the shared real data (``../shared/data`` beside the repository), or skip."""
    import importlib.util
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    for where in (root.parent / "shared" / "data", Path("/work/shared/data")):
        if (where / "load.py").exists():
            spec = importlib.util.spec_from_file_location("shared_data_load", where / "load.py")
            assert spec is not None and spec.loader is not None
            module = importlib.util.module_from_spec(spec)
            spec.loader.exec_module(module)
            return module
    pytest.skip("the shared real data is not here")
