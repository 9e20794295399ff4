"""The gold-standard (maximum-likelihood) fit: its blocks against finite differences, its
answer on noise-free and noisy data against a scipy reference, its invariances, its stops."""

from __future__ import annotations

import time
import warnings

import numpy as np
import pytest
from scipy.optimize import least_squares
from scipy.sparse import lil_matrix

from app.geometry.errors import DeadlineExceeded, InvalidInputError, RankDeficientCameraError
from app.geometry.estimation import estimate_trifocal, gold
from app.geometry.estimation import measures as m
from app.geometry.trifocal import tensor_from_cameras
from tests.geometry.helpers import proportional_error
from tests.geometry.julia_scene import cameras, project, scene_segments

IDENTITY = np.hstack([np.eye(3), np.zeros((3, 1))])


def canonical(P: np.ndarray) -> np.ndarray:
    """The same cameras in the frame where P_1 = [I|0], each of unit norm."""
    G = np.linalg.inv(np.vstack([P[0], np.linalg.svd(P[0])[2][-1]]))
    Q = P @ G
    return Q / np.linalg.norm(Q, axis=(1, 2), keepdims=True)


def perturbed(rng: np.random.Generator, P: np.ndarray, size: float) -> np.ndarray:
    Q = canonical(P).copy()
    Q[1:] += size * np.abs(Q[1:]) * rng.normal(size=(2, 3, 4))
    return Q


def tensor(P: np.ndarray) -> np.ndarray:
    return tensor_from_cameras(P[0], P[1], P[2])


def points_scene(rng: np.random.Generator, n: int, sigma: float):
    P = cameras()
    Y = rng.uniform(-200, 200, size=(n, 3))
    x0 = project(P, Y)
    return P, x0, x0 + sigma * rng.normal(size=x0.shape)


def reference_rms(P: np.ndarray, x: np.ndarray) -> float:
    """scipy's least_squares over P2, P3 and the points (X = (y, 1)), sparse Jacobian, from
    the given cameras and their optimal points."""
    N = len(x)
    X0 = m.triangulate_points(P, x)

    def res(p: np.ndarray) -> np.ndarray:
        cams = (P[0], p[:12].reshape(3, 4), p[12:24].reshape(3, 4))
        Xh = np.hstack([p[24:].reshape(N, 3), np.ones((N, 1))])
        out = [(Xh @ c.T)[:, :2] / (Xh @ c.T)[:, 2:] for c in cams]
        return (np.stack(out, 1) - x).ravel()

    sparsity = lil_matrix((6 * N, 24 + 3 * N), dtype=int)
    for i in range(N):
        sparsity[6 * i:6 * i + 6, 24 + 3 * i:27 + 3 * i] = 1
        sparsity[6 * i + 2:6 * i + 4, :12] = 1
        sparsity[6 * i + 4:6 * i + 6, 12:24] = 1
    p0 = np.concatenate([P[1].ravel(), P[2].ravel(), (X0[:, :3] / X0[:, 3:]).ravel()])
    fit = least_squares(res, p0, jac_sparsity=sparsity, x_scale="jac", xtol=1e-15,
                        ftol=1e-15, gtol=1e-15)
    return float(np.sqrt(np.mean(np.sum(fit.fun.reshape(N, 3, 2) ** 2, -1))))


# Julià's scene, N = 7, sigma = 1 (estbench's bench.estimation.scene, seed 7052): the
# algebraic start leads a single fit to a minimum 42% above the optimum
OTHER_MINIMUM_P = np.array([[[
          2.5000000000000000e+03,  8.6537155287674079e+02, -2.4724901510764028e+02,
          1.3104197800704932e+06],
        [ 0.0000000000000000e+00, -1.0988845115895128e+02, -2.5686425458404847e+03,
          8.7361318671366200e+05],
        [ 0.0000000000000000e+00,  9.6152394764082316e-01, -2.7472112789737807e-01,
          1.4560219778561036e+03]],

       [[ 2.4894240225117965e+03, -2.6439943720507909e+01, -9.2847669088525936e+02,
          9.6932966528421070e+05],
        [-6.3923455970477903e+02,  9.0191360073805220e+02, -2.3211917272131482e+03,
          6.4621977685614058e+05],
        [ 3.7139067635410372e-01,  9.2847669088525930e-01,  0.0000000000000000e+00,
          1.0770329614269008e+03]],

       [[ 1.2469909567512689e+03,  1.6706787243316417e+03,  1.6473755351607460e+03,
          9.1782351244670129e+05],
        [ 6.1165159458544781e+02,  1.6844645405527360e+03, -1.8434916702989299e+03,
          6.1188234163113416e+05],
        [-5.8834840541455213e-01,  7.8446454055273618e-01,  1.9611613513818404e-01,
          1.0198039027185570e+03]]])
OTHER_MINIMUM_x = np.array([[[ 988.0148147953978 ,  478.4664348243877 ],
        [ 863.0395637485063 ,  526.9372334855831 ],
        [1164.6972478675807 ,  733.2325442010185 ]],

       [[ 601.3789285279863 ,  788.3344580050872 ],
        [ 552.5622012356173 , 1150.6860285677649 ],
        [ 527.5027316642575 ,  884.5398011742539 ]],

       [[1060.8797844071516 ,  480.8492090827032 ],
        [1061.1896765828812 ,  310.489856895867  ],
        [1132.961056767214  ,  413.1257931340762 ]],

       [[1125.8465176140344 ,  361.50091985771815],
        [ 990.2735351755556 ,  287.60922875916674],
        [1390.2048678146573 ,  587.9459838365451 ]],

       [[ 808.1750419687419 ,  913.376351523061  ],
        [ 990.8862062880211 , 1028.985435122426  ],
        [ 489.06156722208993,  832.8408766102319 ]],

       [[ 761.6523660301427 ,  646.8941552334253 ],
        [ 672.376640818687  ,  881.8167138456918 ],
        [ 811.1204773435556 ,  858.3016371690143 ]],

       [[ 687.8238793252672 ,  756.0319953640058 ],
        [ 681.4323915406949 ,  994.4090515454104 ],
        [ 602.2373954696267 ,  793.793997899457  ]]])


class TestGoldStandard:
    @pytest.mark.parametrize("segments", [0, 6])
    def test_a_few_steps_from_near_the_optimum(self, rng, segments):
        # the closed-form blocks and the Schur complement make the steps Gauss-Newton's: from
        # cameras near the optimum the fit is back in two; a wrong block or coupling takes
        # many more, or stops elsewhere
        P, _, x = points_scene(rng, 20, 1.0)
        segs = None
        if segments:
            _, _, segs = scene_segments(rng, segments)
            segs = segs + rng.normal(size=segs.shape)
        first = gold.gold_standard(perturbed(rng, P, 1e-3), x, segs)
        again = gold.gold_standard(perturbed(rng, first.cameras, 1e-5), x, segs)
        assert first.converged and again.converged and again.iterations <= 3
        assert abs(again.rms - first.rms) <= 1e-9 * first.rms

    def test_the_answer_is_stationary(self, rng):
        # the objective of the cameras alone, the points triangulated optimally (measures):
        # along any direction of P2, P3 its central difference vanishes against its curvature
        P, _, x = points_scene(rng, 15, 1.0)
        fit = gold.gold_standard(perturbed(rng, P, 1e-3), x)

        def f(Q):
            return 3.0 * float(np.sum(m.point_residuals(Q, x) ** 2))

        f0, h = f(fit.cameras), 1e-4
        assert abs(3 * len(x) * fit.rms ** 2 - f0) <= 1e-9 * f0
        for _ in range(4):
            D = np.zeros((3, 3, 4))
            D[1:] = rng.normal(size=(2, 3, 4)) * np.abs(fit.cameras[1:])
            up, down = f(fit.cameras + h * D), f(fit.cameras - h * D)
            assert up > f0 and down > f0
            assert abs(up - down) <= 1e-3 * (up + down - 2 * f0)

    def test_noise_free_gives_the_true_tensor(self, rng):
        P, x0, _ = points_scene(rng, 12, 1.0)
        fit = gold.gold_standard(perturbed(rng, P, 1e-3), x0)
        assert fit.converged
        assert fit.rms < 1e-8 < fit.start_rms
        assert proportional_error(tensor(fit.cameras).ravel(), tensor(P).ravel()) < 1e-9
        assert np.allclose(fit.cameras[0], IDENTITY)

    def test_noise_free_segments_alone_and_mixed(self, rng):
        P, _, segs = scene_segments(rng, 14)
        fit = gold.gold_standard(perturbed(rng, P, 1e-4), None, segs)
        assert fit.converged and fit.rms < 1e-8
        assert proportional_error(tensor(fit.cameras).ravel(), tensor(P).ravel()) < 1e-9
        _, x0, _ = points_scene(rng, 4, 1.0)
        mixed = gold.gold_standard(perturbed(rng, P, 1e-4), x0, segs[:8])
        assert mixed.converged and mixed.rms < 1e-8
        assert proportional_error(tensor(mixed.cameras).ravel(), tensor(P).ravel()) < 1e-9
        assert mixed.point_residuals.shape == (4,) and mixed.segment_residuals.shape == (8,)

    @pytest.mark.parametrize("n", [7, 12, 30])
    def test_equals_the_scipy_reference_fit(self, rng, n):
        P, _, x = points_scene(rng, n, 1.0)
        fit = gold.gold_standard(perturbed(rng, P, 1e-3), x)
        assert fit.converged
        assert fit.rms <= fit.start_rms
        # no worse than scipy from the true cameras, and scipy from ours finds nothing lower
        assert fit.rms <= reference_rms(canonical(P), x) * (1 + 1e-9)
        assert reference_rms(canonical(fit.cameras), x) >= fit.rms * (1 - 1e-9)
        # the reported structure is optimal for the reported cameras (measures agree)
        assert np.allclose(m.point_residuals(fit.cameras, x), fit.point_residuals, rtol=1e-8)

    def test_true_cameras_are_not_the_optimum(self, rng):
        P, _, x = points_scene(rng, 20, 1.0)
        fit = gold.gold_standard(canonical(P), x)
        truth = np.sqrt(np.mean(m.point_residuals(P, x) ** 2))
        assert fit.rms < truth * (1 - 1e-3)
        # the start's points are the DLT's after one Gauss-Newton step: nearly optimal
        assert truth <= fit.start_rms <= truth * (1 + 1e-4)

    def test_projective_change_of_the_start_frame(self, rng):
        P, _, x = points_scene(rng, 15, 1.0)
        start = perturbed(rng, P, 1e-3)
        one = gold.gold_standard(start, x)
        G = np.eye(4)
        G[3] = [0.3, -0.2, 0.5, 1.7]                 # keeps P_1 = [I|0]
        two = gold.gold_standard(start @ G, x)
        H = rng.normal(size=(4, 4))                  # any frame (P_1 no longer [I|0])
        three = gold.gold_standard(start @ H, x)
        for other in (two, three):
            assert abs(other.rms - one.rms) <= 1e-9 * one.rms
            assert proportional_error(tensor(other.cameras).ravel(),
                                      tensor(one.cameras).ravel()) < 1e-7
            assert np.allclose(other.cameras[0], IDENTITY)

    def test_rigid_motion_of_one_view_and_similarity_of_all(self, rng):
        P, _, x = points_scene(rng, 15, 1.0)
        start = perturbed(rng, P, 1e-3)
        one = gold.gold_standard(start, x)
        c, s = np.cos(1.1), np.sin(1.1)
        for view, k in ((1, 1.0), (2, 1.0), (None, 3.5)):
            S = np.array([[k * c, -k * s, 250.0], [k * s, k * c, -40.0], [0, 0, 1]])
            x2, start2 = x.copy(), start.copy()
            for v in ((view,) if view is not None else (0, 1, 2)):
                x2[:, v] = x[:, v] @ S[:2, :2].T + S[:2, 2]
                start2[v] = S @ start[v]
            two = gold.gold_standard(start2, x2)
            # the same fit, moved: rms scaled by k, the tensor by the image maps
            assert abs(two.rms - k * one.rms) <= 1e-9 * k * one.rms
            back = two.cameras.copy()
            for v in ((view,) if view is not None else (0, 1, 2)):
                back[v] = np.linalg.solve(S, two.cameras[v])
            assert proportional_error(tensor(back).ravel(), tensor(one.cameras).ravel()) < 1e-7

    def test_pixels_at_the_edge_of_the_doubles(self, rng):
        # pixels near 1e-298 are conditioned by ~1e298: the start's frame is built without an
        # overflow (each camera brought to unit magnitude first); the fit's cameras in those
        # pixels are then refused by name (their singular values 1 and 1e-295), not by a NaN
        _, _, x = points_scene(rng, 15, 1.0)
        with warnings.catch_warnings():
            warnings.simplefilter("error", RuntimeWarning)
            with pytest.raises(RankDeficientCameraError, match="cameras"):
                estimate_trifocal(points=2.0 ** -990 * x)

    def test_restarts_leave_a_poorer_minimum(self, monkeypatch):
        x = OTHER_MINIMUM_x
        start = estimate_trifocal(points=x, method="algebraic").cameras
        fit = gold.gold_standard(start, x)
        monkeypatch.setattr(gold, "RESTART_BELOW", 0)          # a single fit, no restarts
        single = gold.gold_standard(start, x)
        optimum = reference_rms(canonical(OTHER_MINIMUM_P), x)
        assert single.rms > 1.2 * optimum                  # the case is what it says
        assert fit.converged and fit.rms <= optimum * (1 + 1e-6)

    def test_deadline_raises(self, rng):
        P, _, x = points_scene(rng, 10, 1.0)
        with pytest.raises(DeadlineExceeded):
            gold.gold_standard(perturbed(rng, P, 1e-3), x, deadline=time.monotonic() - 1.0)

    def test_max_iterations_stops_unconverged(self, rng):
        P, _, x = points_scene(rng, 10, 1.0)
        fit = gold.gold_standard(perturbed(rng, P, 1e-2), x, max_iterations=1)
        assert fit.iterations == 1 and not fit.converged
        assert fit.rms <= fit.start_rms

    def test_bad_input_is_refused(self, rng):
        P, _, x = points_scene(rng, 10, 1.0)
        with pytest.raises(InvalidInputError, match="needs points or segments"):
            gold.gold_standard(P)
        with pytest.raises(InvalidInputError, match="cameras0"):
            gold.gold_standard(P[:2], x)
        with pytest.raises(InvalidInputError, match="points"):
            gold.gold_standard(P, x[None])
