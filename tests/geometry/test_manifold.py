"""Distance to the manifold of trifocal tensors and the nearest tensor (docs/conventions.md §2)."""

import time

import numpy as np
import pytest
from scipy.optimize import least_squares

from app.geometry import DeadlineExceeded, check_tensors
from app.geometry.constraints import constraint_residuals
from app.geometry.decompose import rebuild_error
from app.geometry.manifold import nearest_trifocal
from app.geometry.trifocal import canonical_tensor, trifocal_from_cameras
from tests.geometry.manifold_model import pixel_cameras
from tests.geometry.scenes import unit


def camera_residual(x, T):
    """T - T(P1=[I|0], P2=[A|a], P3=[B|b]) over the 24 camera parameters."""
    A, a, B, b = x[:9].reshape(3, 3), x[9:12], x[12:21].reshape(3, 3), x[21:]
    return (canonical_tensor(A, a, B, b) - T).ravel()


class TestNearestTrifocal:
    """nearest_trifocal: the distance, the nearest tensor and its cameras."""

    def test_distance_is_zero_for_exact_tensors(self, rng):
        T = trifocal_from_cameras(rng.normal(size=(100, 3, 3, 4))).tensor
        p = nearest_trifocal(T)
        assert np.max(p.distance) < 1e-12
        assert np.all(p.converged)

    @pytest.mark.parametrize("coordinates", ["normalised", "pixel"])
    def test_exact_tensors_stop_at_once(self, rng, coordinates):
        """A tensor on the manifold to rounding (built from cameras) stops within a few steps,
        alone and in a batch: its steps soon predict no more than the gradient's rounding."""
        P = (rng.normal(size=(100, 3, 3, 4)) if coordinates == "normalised"
             else pixel_cameras(rng, 100))
        T = unit(trifocal_from_cameras(P).tensor)
        batch = nearest_trifocal(T, witnesses=False)
        assert np.all(batch.converged)
        assert np.max(batch.iterations) <= 2
        assert np.max(batch.distance) < 1e-11
        for X in T[:20]:
            one = nearest_trifocal(X, witnesses=False)
            assert bool(one.converged) and int(one.iterations) <= 2

    @pytest.mark.parametrize("noise", [1e-6, 1e-5, 1e-4, 1e-3, 1e-2])
    def test_distance_is_of_the_order_of_the_noise(self, rng, noise):
        T = trifocal_from_cameras(rng.normal(size=(50, 3, 3, 4))).tensor
        N = rng.normal(size=T.shape)
        N *= noise / np.linalg.norm(N.reshape(50, -1), axis=1)[:, None, None, None]
        noisy = unit(T + N)
        d = nearest_trifocal(noisy).distance
        # the exact tensor is a candidate, so the minimum is at most the perturbation; the normal
        # space has 27 - 19 = 8 of 27 dimensions, so about sqrt(8/27) = 0.54 of it remains
        true_gap = np.linalg.norm((noisy - unit(T) * np.sum(noisy * unit(T), axis=(1, 2, 3))
                                   [:, None, None, None]).reshape(50, -1), axis=1)
        assert np.all(d <= true_gap * (1 + 1e-6))
        assert 0.35 < np.median(d / noise) < 0.75

    def test_nearest_tensor_is_trifocal_and_its_cameras_reproduce_it(self, rng):
        T = unit(rng.normal(size=(20, 3, 3, 3)))
        p = nearest_trifocal(T)
        res = constraint_residuals(unit(p.nearest))
        for fam, r in res.items():
            assert np.max(r) < 1e-9, fam
        assert np.max(rebuild_error(unit(p.nearest), p.cameras)) < 1e-9
        np.testing.assert_allclose(np.linalg.norm((T - p.nearest).reshape(20, -1), axis=1),
                                   p.distance, rtol=1e-9)
        assert np.all((p.distance > 0) & (p.distance <= 1))

    def test_batch_equals_loop(self, rng):
        T = unit(np.concatenate([rng.normal(size=(5, 3, 3, 3)),
                                 trifocal_from_cameras(rng.normal(size=(5, 3, 3, 4))).tensor
                                 + 1e-3 * rng.normal(size=(5, 3, 3, 3))]))
        batch = nearest_trifocal(T)
        for n in range(len(T)):
            one = nearest_trifocal(T[n])
            assert one.distance == pytest.approx(batch.distance[n], rel=1e-10, abs=1e-15)
            np.testing.assert_allclose(one.nearest, batch.nearest[n], atol=1e-10)

    def test_no_better_minimum_from_many_random_starts(self, rng):
        """Global check: LM over all 24 camera parameters from 30 random starts never beats us."""
        for _ in range(6):
            T = unit(rng.normal(size=(3, 3, 3)))
            ours = float(nearest_trifocal(T).distance)
            best = min(np.linalg.norm(least_squares(camera_residual, rng.normal(size=24),
                                                    args=(T,), method="lm").fun)
                       for _ in range(30))
            assert ours <= best + 1e-9

    def test_deadline_stops_the_optimiser(self, rng):
        T = unit(rng.normal(size=(50, 3, 3, 3)))
        with pytest.raises(DeadlineExceeded):
            nearest_trifocal(T, deadline=time.monotonic() - 1)

    @pytest.mark.parametrize("noise", [3e-4, 2e-3])
    def test_restarting_every_tensor_finds_nothing_better(self, rng, noise):
        """Tensors near the manifold are not restarted; restarting them all would not help."""
        T = trifocal_from_cameras(rng.normal(size=(300, 3, 3, 4))).tensor
        N = rng.normal(size=T.shape)
        N /= np.linalg.norm(N.reshape(300, -1), axis=1)[:, None, None, None]
        noisy = unit(T + noise * N)
        staged = nearest_trifocal(noisy).distance
        always = nearest_trifocal(noisy, restart_above=0.0).distance
        assert np.all(staged <= always + 1e-12)

    @pytest.mark.parametrize("count", [1, 12])
    def test_without_witnesses_the_same_distances_and_no_cameras(self, rng, count):
        """check/batch asks for no cameras, nearest tensors or epipoles: the rest of the
        projection is the same, bit for bit."""
        T = unit(np.concatenate([trifocal_from_cameras(rng.normal(size=(count, 3, 3, 4))).tensor,
                                 rng.normal(size=(count, 3, 3, 3))]))[count - 1:]
        for X in (T, T[0]):
            full, bare = nearest_trifocal(X), nearest_trifocal(X, witnesses=False)
            assert full.cameras is not None and full.cameras.shape == X.shape[:-3] + (3, 3, 4)
            assert bare.cameras is None
            np.testing.assert_array_equal(bare.distance, full.distance)
            np.testing.assert_array_equal(bare.nearest, full.nearest)
            lean = nearest_trifocal(X, witnesses=False, nearest=False)
            assert lean.nearest is None and lean.epipoles is None and lean.cameras is None
            for got, want in ((lean.distance, full.distance), (lean.converged, full.converged),
                              (lean.iterations, full.iterations)):
                assert got.shape == want.shape
                np.testing.assert_array_equal(got, want)
        r = check_tensors(T, witnesses=False)
        assert r.projection is not None and r.projection.cameras is None
        assert r.projection.nearest is None and r.projection.epipoles is None
        np.testing.assert_array_equal(r.projection.distance, check_tensors(T).projection.distance)


class TestCheckTensors:
    """check_tensors: the verdict from the distance and its tolerance."""

    def test_is_trifocal_follows_the_tolerance(self, rng):
        T = trifocal_from_cameras(rng.normal(size=(3, 3, 4))).tensor
        noisy = T + 1e-6 * rng.normal(size=T.shape)
        assert not bool(check_tensors(noisy).is_trifocal)
        assert bool(check_tensors(noisy, tolerance=1e-4).is_trifocal)

    def test_check_without_distance_falls_back_on_theorem4(self, rng):
        T = trifocal_from_cameras(rng.normal(size=(4, 3, 3, 4))).tensor
        r = check_tensors(np.concatenate([T, rng.normal(size=(2, 3, 3, 3))]), with_distance=False)
        assert r.projection is None
        assert r.is_trifocal.tolist() == [True] * 4 + [False] * 2


class TestObjective:
    """objective: the lanes of the residual and of f's closed form."""

    def test_the_objective_at_the_starts_is_the_residuals_squared_norm(self, rng):
        # the closed form that decides which tensors restart early, against |Q_a T[n] Q_b|^2
        from app.geometry.manifold import objective, residual

        T = unit(np.concatenate([trifocal_from_cameras(rng.normal(size=(40, 3, 3, 4))).tensor,
                                 rng.normal(size=(40, 3, 3, 3))]))
        a, b = (x / np.linalg.norm(x, axis=1)[:, None] for x in rng.normal(size=(2, 80, 3)))
        R = residual(T, a, b)
        want = np.einsum("knuv,knuv->k", R, R)
        ten = objective.tensor_lanes(T)
        x = tuple(np.concatenate([a, b], axis=1).T.copy())
        pt = objective.point(ten, x)
        assert np.max(np.abs(objective.closed_form(ten, pt) - want)) < 1e-14
        # and the residual's lanes are the residual
        lanes = np.stack(objective.residual_lanes(ten, x, pt)).T.reshape(R.shape)
        np.testing.assert_allclose(lanes, R, rtol=0, atol=1e-15)
        assert np.ptp(want) > 0.1                    # the starts are good and poor alike
        # one tensor's lanes are Python floats, and the same numbers
        one = objective.point(objective.tensor_lanes(T[3]), tuple(np.stack(x)[:, 3].tolist()))
        assert all(type(v) is float for v in one)
        assert list(one) == np.stack(pt)[:, 3].tolist()
