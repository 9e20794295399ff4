"""The closed-form derivatives and the step kinds of the distance optimiser (geometry/manifold/).

The optimiser takes Gauss-Newton steps far from a minimum and Newton steps near one, some
without evaluating f, and a chord step at the end; each path is compared here with an
independent computation (the model in R^6 of tests/geometry/manifold_model.py) or with another
path.
"""

import numpy as np
import pytest
from scipy.optimize import least_squares

from app.geometry import manifold
from app.geometry.decompose import epipoles_from_tensor, rebuild_error
from app.geometry.manifold import lm, nearest_trifocal, objective, residual
from tests.geometry import manifold_model as model
from tests.geometry.helpers import assert_proportional
from tests.geometry.scenes import mixed, noisy, unit
from tests.reference import ab_residual


def unit_pair(rng, n):
    x = rng.normal(size=(n, 2, 3))
    return (x / np.linalg.norm(x, axis=-1, keepdims=True)).reshape(n, 6)


def objective_of(T, x):
    r = residual(T, x[..., :3], x[..., 3:])
    return np.sum(r * r, axis=(-1, -2, -3))


def retract(x, d):
    y = (x + d).reshape(x.shape[:-1] + (2, 3))
    return (y / np.linalg.norm(y, axis=-1, keepdims=True)).reshape(x.shape)


def tangent_model(T, x, kind):
    """Half the gradient and half the Hessian (Newton or Gauss-Newton) of f on S^2 x S^2, in
    R^6 (the reference model, tests/geometry/manifold_model.py)."""
    _, g, M, s6 = model.tangent_model(T, x, kind)
    XX = x[:, :, None] * x[:, None, :] * model.BLOCKS
    P = np.eye(6) - XX
    return g, P @ (M + np.eye(6) * s6[:, None, :]) @ P


def tangent_directions(rng, x):
    XX = x[:, :, None] * x[:, None, :] * model.BLOCKS
    d = ((np.eye(6) - XX) @ rng.normal(size=x.shape + (1,)))[..., 0]
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


class TestModel:
    """The reference model in R^6 (manifold_model) the steps are compared with, and the bound
    behind lm.CUBIC."""

    def test_gradient_and_hessian_match_finite_differences(self, rng):
        T = np.concatenate([unit(rng.normal(size=(4, 3, 3, 3))), noisy(rng, 4, 1e-2)])
        x = unit_pair(rng, 8)
        g, H = tangent_model(T, x, "newton")
        d = tangent_directions(rng, x)
        h = 1e-4
        fp, f0, fm = (objective_of(T, retract(x, h * d)), objective_of(T, x),
                      objective_of(T, retract(x, -h * d)))
        np.testing.assert_allclose((fp - fm) / (2 * h), 2 * np.sum(g * d, -1), atol=1e-7)
        np.testing.assert_allclose((fp - 2 * f0 + fm) / h ** 2,
                                   2 * np.einsum("ks,kst,kt->k", d, H, d), atol=1e-5)

    def test_gauss_newton_matrix_is_jtj_of_the_residual(self, rng):
        T = unit(rng.normal(size=(5, 3, 3, 3)))
        x = unit_pair(rng, 5)
        _, H = tangent_model(T, x, "gauss-newton")
        for k in range(5):
            XX = np.outer(x[k], x[k]) * model.BLOCKS
            basis = np.linalg.eigh(np.eye(6) - XX)[1][:, 2:]      # the tangent space, 6 x 4
            h = 1e-6
            J = np.stack([(residual(T[k], *np.split(retract(x[k], h * e), 2))
                           - residual(T[k], *np.split(retract(x[k], -h * e), 2))).ravel() / (2 * h)
                          for e in basis.T], axis=1)
            np.testing.assert_allclose(basis.T @ H[k] @ basis, J.T @ J, atol=1e-6)

    @pytest.mark.parametrize("length", [1e-1, 1e-2, 1e-3])
    def test_cubic_remainder_bound_behind_unevaluated_steps(self, rng, length):
        """|f(x + d) - f - 2 g.d - d^T H d| <= 6 |d|^3 for unit tensors: CUBIC = 100 leaves a margin
        of 16 before a step taken without evaluation could raise f."""
        T = np.concatenate([unit(rng.normal(size=(200, 3, 3, 3))), noisy(rng, 200, 1e-3)])
        x = unit_pair(rng, 400)
        g, H = tangent_model(T, x, "newton")
        d = length * tangent_directions(rng, x)
        model = objective_of(T, x) + 2 * np.sum(g * d, -1) + np.einsum("ks,kst,kt->k", d, H, d)
        assert np.max(np.abs(objective_of(T, retract(x, d)) - model)) <= 6 * length ** 3
        assert manifold.lm.CUBIC >= 16 * 6


class TestNearestTrifocal:
    """nearest_trifocal: one tensor on floats and a batch on arrays take the same steps."""

    @pytest.mark.parametrize("extra", [0, 128])
    def test_one_tensor_equals_its_item_of_a_batch(self, rng, extra):
        """One tensor runs on Python floats; a batch iterates across its items
        (``solve.factor4`` over arrays, LAPACK for the indefinite), hands its last few items
        on to floats, mixes Newton and Gauss-Newton items, and restarts the tensors far at
        their start in the same run as their first starts (the others after it)."""
        T = mixed(rng)
        if extra:
            T = np.concatenate([T, noisy(rng, extra, 1e-4)])
        a0, b0 = epipoles_from_tensor(T)
        start = objective_of(T, np.concatenate([a0, b0], axis=-1)) > manifold.EARLY_RESTART ** 2
        batch = nearest_trifocal(T)
        late = ~start & (batch.distance > manifold.RESTART_ABOVE)
        assert np.any(start) and np.any(late)             # both ways of restarting are taken
        assert len(T) > lm.HAND_OFF
        for n in range(len(T)):
            one = nearest_trifocal(T[n])
            assert one.distance == pytest.approx(batch.distance[n], rel=1e-10, abs=1e-14)
            np.testing.assert_allclose(one.nearest, batch.nearest[n], atol=1e-10)
            # the epipoles are defined up to sign (and so are the columns of the cameras); f
            # is flat at its minimum, so two ends from different starts agree to about
            # sqrt(eps)
            for e, eb in zip(one.epipoles, batch.epipoles, strict=True):
                assert_proportional(e, eb[n], tol=1e-7)
            assert rebuild_error(unit(one.nearest), one.cameras) < 1e-9
            assert bool(one.converged) == bool(batch.converged[n])

    @pytest.mark.parametrize("n", [2, lm.HAND_OFF, lm.HAND_OFF + 1, 24])
    def test_small_batches_equal_single_tensors(self, rng, n):
        T = np.concatenate([noisy(rng, n - 1, 1e-6), unit(rng.normal(size=(1, 3, 3, 3)))])
        batch = nearest_trifocal(T)
        single = np.array([float(nearest_trifocal(t).distance) for t in T])
        np.testing.assert_allclose(single, batch.distance, rtol=1e-10, atol=1e-14)

    @pytest.mark.parametrize("block", [1, 7, 20])
    def test_blocks_of_a_large_batch_equal_the_whole(self, rng, monkeypatch, block):
        """A batch over DISTANCE_BLOCK tensors runs in balanced blocks, each with its own
        restarts (mixed(): the random and far tensors are in the later blocks): the same ends
        as one block."""
        T = mixed(rng)
        whole = nearest_trifocal(T)
        monkeypatch.setattr(manifold.driver, "DISTANCE_BLOCK", block)
        calls = []
        closed = manifold.driver.closed_form          # once per block, at its starts

        def counted(ten, pt):
            f = closed(ten, pt)
            calls.append(np.size(f))
            return f

        monkeypatch.setattr(manifold.driver, "closed_form", counted)
        parts = nearest_trifocal(T)
        assert sum(calls) == len(T) and max(calls) <= block and max(calls) - min(calls) <= 1
        np.testing.assert_allclose(parts.distance, whole.distance, rtol=1e-10, atol=1e-14)
        np.testing.assert_allclose(parts.nearest, whole.nearest, atol=1e-10)
        np.testing.assert_array_equal(parts.converged, whole.converged)
        assert rebuild_error(unit(parts.nearest), parts.cameras).max() < 1e-9

    @pytest.mark.parametrize("max_iter", [1, 3])
    def test_iteration_limit_stops_batch_and_single_tensors_alike(self, rng, max_iter):
        """With few iterations allowed, far tensors stop unconverged where one tensor alone
        stops, in the batched loop itself (more items than HAND_OFF still iterating)."""
        T = mixed(rng)
        batch = nearest_trifocal(T, max_iter=max_iter)
        far = ~batch.converged
        assert np.count_nonzero(far) > lm.HAND_OFF
        for n in range(len(T)):
            one = nearest_trifocal(T[n], max_iter=max_iter)
            assert bool(one.converged) == bool(batch.converged[n])
            assert one.distance == pytest.approx(batch.distance[n], rel=1e-9, abs=1e-14)
        # stopped at the limit, and restarted: the first run's iterations, and the best
        # restart's where that one is kept
        assert np.all((batch.iterations[far] == max_iter)
                      | (batch.iterations[far] == 2 * max_iter))

    @pytest.mark.parametrize("noise", [1e-8, 1e-6, 1e-4])
    def test_newton_end_equals_a_tightly_converged_reference(self, rng, noise):
        """Near the manifold two or three iterations reach the minimum scipy's LM reaches
        from the same start with tolerances at machine precision."""
        T = noisy(rng, 20, noise)
        p = nearest_trifocal(T)
        assert np.all(p.converged)
        assert np.all(p.iterations <= 3)
        a0, b0 = epipoles_from_tensor(T)
        for n in range(20):
            ref = least_squares(ab_residual, np.concatenate([a0[n], b0[n]]), args=(T[n],),
                                method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15)
            assert p.distance[n] == pytest.approx(np.linalg.norm(ref.fun), rel=1e-9,
                                                  abs=1e-16)
            one = nearest_trifocal(T[n])
            assert float(one.distance) == pytest.approx(np.linalg.norm(ref.fun), rel=1e-9,
                                                        abs=1e-16)

    def test_the_end_is_a_local_minimum(self, rng):
        """At the end the gradient vanishes and the Newton Hessian is positive semi-definite."""
        T = np.concatenate([unit(rng.normal(size=(30, 3, 3, 3))), noisy(rng, 30, 1e-2)])
        p = nearest_trifocal(T)
        assert np.all(p.converged)
        x = np.concatenate(p.epipoles, axis=-1)
        g, H = tangent_model(T, x, "newton")
        assert np.max(np.linalg.norm(g, axis=-1)) < 1e-7
        XX = x[:, :, None] * x[:, None, :] * model.BLOCKS
        assert np.min(np.linalg.eigvalsh(H + XX)) > -1e-9

    @pytest.mark.parametrize("n", [1, 3, 40])
    def test_deadline_is_checked_on_every_path(self, rng, n):
        import time

        from app.geometry import DeadlineExceeded

        with pytest.raises(DeadlineExceeded, match="ran past the request deadline"):
            nearest_trifocal(noisy(rng, n, 1e-6), deadline=time.monotonic() - 1)

    @pytest.mark.parametrize("hand_off", [0, 10 ** 9])
    def test_the_hand_off_to_floats_changes_no_bit(self, rng, monkeypatch, hand_off):
        """The batched loops hand their last few items on to Python floats: the same
        operations on the other kind of lane, so every item the loop over (a, b) takes to its
        end ends where it ends on arrays to the last bit, whether the arrays go on to the end
        (0) or every item runs on floats (10^9). The far tensors' runs in b alone differ by
        rounding: lambda_1 takes ``_sym3``'s float and array spellings, np.cos and math.cos,
        which may differ in the last bit."""
        T = mixed(rng)
        usual = nearest_trifocal(T)
        monkeypatch.setattr(manifold.lm, "HAND_OFF", hand_off)
        other = nearest_trifocal(T)
        a0, b0 = epipoles_from_tensor(T)
        near = (objective_of(T, np.concatenate([a0, b0], axis=-1)) <= manifold.EARLY_RESTART ** 2
                ) & (usual.distance <= manifold.RESTART_ABOVE)
        assert near.sum() >= 10 and (~near).sum() >= 10
        np.testing.assert_array_equal(other.distance[near], usual.distance[near])
        np.testing.assert_array_equal(other.nearest[near], usual.nearest[near])
        np.testing.assert_array_equal(other.cameras[near], usual.cameras[near])
        np.testing.assert_array_equal(other.iterations[near], usual.iterations[near])
        np.testing.assert_allclose(other.distance, usual.distance, rtol=1e-11, atol=1e-16)
        np.testing.assert_allclose(other.nearest, usual.nearest, rtol=0, atol=1e-12)


class TestLevenbergMarquardt:
    """lm.levenberg_marquardt, the loop over (a, b), on lanes of floats and of arrays."""

    @pytest.mark.parametrize("noise", [1e-8, 1e-6, 1e-4])
    def test_chords_part_ways_as_one_tensor_alone(self, rng, noise, monkeypatch):
        """An item whose Newton step was taken unevaluated goes on with that step's matrix
        while its chord steps stay short, in a batch as alone, whatever the other items do:
        the same iterations and ends item by item, bit for bit, and near the manifold one
        Newton matrix per tensor, not the two or three that a batch made when its chord had
        to hold for all."""
        T = noisy(rng, 400, noise)
        e21, e31 = epipoles_from_tensor(T)
        built = []
        factor = manifold.lm.factor4

        def counted(rows):
            built.append(np.size(rows[0][0]))
            return factor(rows)

        monkeypatch.setattr(manifold.lm, "HAND_OFF", 0)
        monkeypatch.setattr(manifold.lm, "factor4", counted)
        batch = model.run_lm(T, e21, e31)
        monkeypatch.undo()
        ten = objective.tensor_lanes(T[0])
        assert all(type(v) is float for v in ten.t + ten.A + ten.B)
        for n in range(len(T)):
            ten = objective.tensor_lanes(T[n])
            x0 = tuple(e21[n].tolist() + e31[n].tolist())
            pt = objective.point(ten, x0)
            x, conv, its = lm.levenberg_marquardt(ten, x0, pt, lm.objective(ten, x0, pt),
                                                  100, None)
            assert list(x) == [*batch[0][n].tolist(), *batch[1][n].tolist()]
            assert (conv, its) == (batch[3][n], batch[4][n])
        if noise <= 1e-6:
            assert sum(built) <= 1.2 * len(T)

    def test_unevaluated_steps_reach_the_end_of_evaluated_ones(self, rng, monkeypatch):
        """Near the manifold one Newton matrix takes the loop to the end (the steps after the
        first reuse it, a chord); with CUBIC too large for any step to go unevaluated the
        loop makes more matrices for the same end."""
        T = noisy(rng, 12, 1e-6)
        e21, e31 = epipoles_from_tensor(T)
        usual = model.run_lm(T, e21, e31)
        monkeypatch.setattr(manifold.lm, "CUBIC", 1e30)
        evaluated = model.run_lm(T, e21, e31)
        assert np.all(usual[3]) and np.all(evaluated[3])
        assert np.all(usual[4] <= evaluated[4]) and np.any(usual[4] < evaluated[4])
        np.testing.assert_allclose(np.sqrt(evaluated[2]), np.sqrt(usual[2]), rtol=1e-9,
                                   atol=1e-16)


class TestStep:
    """lm.Step, one step's matrix in the tangent space, on lanes of both kinds."""

    @pytest.mark.parametrize("K", [1, 7, 131])
    def test_state_and_steps_are_the_model(self, rng, K):
        """The point (Z, c, g6), the residual, the tangent bases and the steps of Newton and
        Gauss-Newton items are the model's in R^6 (tests/geometry/manifold_model.py), for
        indefinite Newton matrices too (left to LAPACK by ``solve.factor4``); K = 1 on
        floats."""
        T = unit(rng.normal(size=(K, 3, 3, 3)))
        one = K == 1
        if not one:
            T[:K // 2] = noisy(rng, K // 2, 1e-3)
        x = rng.normal(size=(K, 2, 3))
        x = (x / np.linalg.norm(x, axis=-1, keepdims=True)).reshape(K, 6)
        ten = objective.tensor_lanes(T[0] if one else T)
        xl = tuple(x[0].tolist()) if one else tuple(x.T.copy())

        def items(v):                            # lanes to (K, len(v))
            return np.array(v, dtype=float).reshape(len(v), -1).T

        NS = model.moments(T)
        W, cc = model.at(NS, x)
        np.testing.assert_allclose(items(ten.A)[:, [0, 1, 2, 3, 4, 5]],
                                   -NS[:, 0, :3, :3].reshape(K, 9)[:, [0, 1, 2, 4, 5, 8]],
                                   atol=1e-15)
        pt = objective.point(ten, xl)
        np.testing.assert_allclose(items(pt[18:21]), cc[:, 1:], atol=1e-15)
        R = items(objective.residual_lanes(ten, xl, pt)).reshape(K, 3, 3, 3)
        np.testing.assert_allclose(R, model.residual_at(T, x, W, cc), atol=1e-14)
        newton = rng.random(K) < 0.5
        if one:
            newton[0] = True
        gn = model.tangent_model(T, x, "gauss-newton")
        nt = model.tangent_model(T, x, "newton")
        g6, g, _, s6 = nt
        np.testing.assert_allclose(items(pt[21:]), g6, atol=1e-14)
        M = np.where(newton[:, None, None], nt[2], gn[2])
        damp = np.where(newton, 1e-12, 0.37 * rng.random(K))
        full = model.step_system(x, M, s6, damp)
        lane = (lambda v: float(v[0])) if one else (lambda v: v)
        mask = bool(newton[0]) if one else newton
        step = lm.Step(ten, xl, pt, mask, lane(s6[:, 0] + damp), lane(s6[:, 3] + damp))
        if not one:
            # some Newton matrices at these points are indefinite: those items go to LAPACK
            assert not np.all(step.ok) and np.all(newton[~step.ok])
        E = items(step.E).reshape(K, 4, 3)
        np.testing.assert_allclose(np.einsum("kiu,kju->kij", E[:, :2], E[:, :2]),
                                   np.broadcast_to(np.eye(2), (K, 2, 2)), atol=1e-15)
        np.testing.assert_allclose(np.einsum("kiu,ku->ki", E[:, :2], x[:, :3]), 0, atol=1e-15)
        np.testing.assert_allclose(np.einsum("kiu,ku->ki", E[:, 2:], x[:, 3:]), 0, atol=1e-15)
        want = -np.linalg.solve(full, g[..., None])[..., 0]
        d, step2, gd = step.step(pt[21:])
        d = items(d)
        scale = np.max(np.abs(want), axis=-1, keepdims=True)
        cond = np.linalg.cond(full)[:, None]
        assert np.all(np.abs(d - want) <= 1e-13 * cond * scale)
        np.testing.assert_allclose(items([step2])[:, 0], np.sum(want * want, -1),
                                   rtol=1e-9 * np.max(cond))
        np.testing.assert_allclose(items([gd])[:, 0], np.sum(g * want, -1),
                                   rtol=1e-9 * np.max(cond), atol=1e-15)
        # the chord: this step's matrix applied to any g at another point
        v = rng.normal(size=(K, 6))
        want = -np.linalg.solve(full, v[..., None])[..., 0]
        d, step2, gd = step.chord(tuple(v[0].tolist()) if one else tuple(v.T.copy()))
        d = items(d)
        scale = np.max(np.abs(want), axis=-1, keepdims=True)
        assert np.all(np.abs(d - want) <= 1e-13 * cond * scale)
