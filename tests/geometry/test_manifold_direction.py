"""Newton in the direction b alone (manifold.direction), which far tensors run from the grid's
directions: the closed form g(b) = tr C - lambda_1(C) of the objective minimised over a, its
derivatives, the top eigenvector, the loop on arrays and on floats, and the lower bound by
which tensors far from rank 2 skip the epipoles. One class per public function."""

import numpy as np
import pytest

from app.geometry import check_tensors, manifold
from app.geometry.decompose import null_lines
from app.geometry.manifold import direction, grid, nearest_trifocal, objective
from app.geometry.trifocal import trifocal_from_cameras
from tests.geometry import manifold_model as model
from tests.geometry.scenes import unit
from tests.reference import least_over_a, objective_ab


def state(T, b):
    """(the tensors' lanes, the Direction at unit b (K, 3)) for tensors T (K, 3, 3, 3), on
    arrays."""
    ten = objective.tensor_lanes(T)
    return ten, direction.direction(ten, tuple(b.T.copy()))


def items(v):
    """Lanes (a tuple of arrays (K,)) as an array (len(v), K)."""
    return np.stack(v)


def random_units(rng, shape):
    v = rng.normal(size=shape + (3,))
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


class TestDirection:
    """direction.direction: the state at b, g(b) and its a."""

    def test_closed_form_is_the_objective_minimised_over_a(self, rng):
        """g(b) and its a: the least objective over a (LAPACK's eigenvalues), reached at a;
        one tensor on floats gives its item's numbers."""
        T = unit(rng.normal(size=(300, 3, 3, 3)))
        b = random_units(rng, (300,))
        _, st = state(T, b)
        want = least_over_a(T, b)
        np.testing.assert_allclose(st.g, want, rtol=1e-10, atol=1e-14)
        a = items(st.a)
        np.testing.assert_allclose(objective_ab(T, a.T, b), want, rtol=1e-10, atol=1e-14)
        np.testing.assert_allclose(np.linalg.norm(a, axis=0), 1.0, atol=1e-14)
        one = direction.direction(objective.tensor_lanes(T[7]), tuple(b[7].tolist()))
        assert type(one.g) is float
        assert one.g == pytest.approx(st.g[7], rel=1e-12, abs=1e-15)
        np.testing.assert_allclose(one.a, a[:, 7], atol=1e-12)


    def test_closed_form_loses_a_near_tensor_distance(self, rng):
        """Why it is for far tensors only: near the manifold tr C - lambda_1 cancels. Against
        the residual at the same (a, b), its relative error is over 1e-6 for some tensors
        with noise 1e-8 (f about 1e-16), and under 1e-10 for random tensors."""
        near = trifocal_from_cameras(rng.normal(size=(200, 3, 3, 4))).tensor
        near = unit(unit(near) + 1e-8 * rng.normal(size=near.shape))
        far = unit(rng.normal(size=(200, 3, 3, 3)))
        for T, worst in ((near, None), (far, 1e-10)):
            b = grid.grid_directions(T)[:, 0]
            bn = model.run_direction(T, b)[1]
            _, st = state(T, bn)
            f = objective_ab(T, items(st.a).T, bn)
            err = np.max(np.abs(st.g - f) / f)
            if worst is None:
                assert err > 1e-6
            else:
                assert err < worst


def numeric_model(T, b, E, h):
    """g/2 along the retraction unit(b + t0 E0 + t1 E1): the gradient's coordinates (2,) and the
    Hessian (2, 2) by fourth-order central differences with step h (one tensor)."""

    def g(t0, t1):
        x = b + t0 * E[0] + t1 * E[1]
        x = x / np.linalg.norm(x)
        return 0.5 * least_over_a(T[None], x[None])[0]

    def d1(f):
        return (8 * (f(h) - f(-h)) - (f(2 * h) - f(-2 * h))) / (12 * h)

    def d2(f):
        return (16 * (f(h) + f(-h)) - (f(2 * h) + f(-2 * h)) - 30 * f(0.0)) / (12 * h * h)

    grad = np.array([d1(lambda t: g(t, 0.0)), d1(lambda t: g(0.0, t))])
    h00, h11 = d2(lambda t: g(t, 0.0)), d2(lambda t: g(0.0, t))
    hpp = d2(lambda t: g(t, t))              # (1, 1) H (1, 1) = h00 + 2 h01 + h11
    return grad, np.array([[h00, (hpp - h00 - h11) / 2], [(hpp - h00 - h11) / 2, h11]])


def model_of(T, b):
    """(E (K, 2, 3), the gradient's coordinates (2, K), the Hessian's entries (3, K), st) of
    ``direction_model`` at b."""
    ten, st = state(T, b)
    E, grad, H = direction.direction_model(ten, st)
    return items(E).T.reshape(-1, 2, 3), items(grad), items(H), st


class TestDirectionModel:
    """direction.direction_model: the closed-form derivatives of g/2 on the sphere."""

    def test_gradient_and_hessian_match_finite_differences(self, rng):
        """Against differences of LAPACK's g."""
        T = unit(rng.normal(size=(12, 3, 3, 3)))
        b = random_units(rng, (12,))
        E, grad, H, _ = model_of(T, b)
        for k in range(12):
            want_g, want_H = numeric_model(T[k], b[k], E[k], 1e-3)
            scale = np.abs(want_H).max()
            np.testing.assert_allclose(grad[:, k], want_g, atol=1e-9 * scale)
            got_H = np.array([[H[0, k], H[1, k]], [H[1, k], H[2, k]]])
            np.testing.assert_allclose(got_H, want_H, atol=1e-7 * scale)

    def test_model_error_is_cubic_where_lambda_1_is_simple_and_not_where_it_is_double(self,
                                                                                      rng):
        """The quadratic model's error at 2t and t is eightfold where lambda_1 is simple.
        Where it is double (T_0 = e0 e0^T, T_1 = e1 e1^T at b = e2: C = diag(1, 1, 0) / 2) g
        has a kink in the angle, its Hessian is not defined, and the error does not fall
        with t."""
        T = unit(rng.normal(size=(20, 3, 3, 3)))
        b = random_units(rng, (20,))
        d = random_units(rng, (20,))[:, :2]
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        ratio = model_error(T, b, d, 2e-3) / model_error(T, b, d, 1e-3)
        assert np.all((ratio > 6) & (ratio < 10))
        kink = np.zeros((1, 3, 3, 3))
        kink[0, 0, 0, 0] = kink[0, 1, 1, 1] = 2 ** -0.5
        e2, d = np.array([[0.0, 0.0, 1.0]]), np.array([[0.8, 0.6]])
        ratio = model_error(kink, e2, d, 2e-3) / model_error(kink, e2, d, 1e-3)
        assert ratio < 2


def model_error(T, b, d, t):
    """|g/2 - its quadratic model at b| at unit(b + t (d0 E0 + d1 E1)), (K,)."""
    E, grad, H, st = model_of(T, b)
    x = b + t * (d[:, :1] * E[:, 0] + d[:, 1:] * E[:, 1])
    x = x / np.linalg.norm(x, axis=1, keepdims=True)
    quad = st.g / 2 + t * (grad[0] * d[:, 0] + grad[1] * d[:, 1]) + 0.5 * t * t * (
        H[0] * d[:, 0] ** 2 + 2 * H[1] * d[:, 0] * d[:, 1] + H[2] * d[:, 1] ** 2)
    return np.abs(least_over_a(T, x) / 2 - quad)


class TestTopEigenpair:
    """direction.top_eigenpair: lambda_1 and a unit top eigenvector."""

    @pytest.mark.parametrize("top", ["simple", "double", "triple"])
    def test_top_eigenvector(self, rng, top):
        """A unit top eigenvector of each symmetric matrix, by cross products of the rows of
        C - lambda_1 I where lambda_1 is simple, and LAPACK where it is not; on floats as on
        arrays."""
        K = 400
        Q = np.linalg.qr(rng.normal(size=(K, 3, 3)))[0]
        w = {"simple": rng.normal(size=(K, 3)), "double": np.tile([0.5, 2.0, 2.0], (K, 1)),
             "triple": np.tile([1.5, 1.5, 1.5], (K, 1))}[top]
        C = np.einsum("kij,kj,klj->kil", Q, w, Q)
        C6 = tuple(np.ascontiguousarray(C[:, u, v]) for u, v in
                   ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)))
        lam, a = direction.top_eigenpair(C6)
        a = items(a)
        np.testing.assert_allclose(lam, np.linalg.eigvalsh(C)[:, -1], rtol=1e-12,
                                   atol=1e-6 * np.abs(w).max())
        np.testing.assert_allclose(np.linalg.norm(a, axis=0), 1.0, atol=1e-12)
        resid = np.einsum("kuv,vk->uk", C, a) - lam * a
        tol = 1e-12 if top == "simple" else 1e-6       # lambda_max itself: sqrt(eps) there
        assert np.abs(resid).max() < tol * np.abs(w).max()
        if top == "simple":
            v = np.linalg.eigh(C)[1][..., -1]
            np.testing.assert_allclose(np.abs(np.einsum("ku,uk->k", v, a)), 1.0, atol=1e-10)
        for k in (0, 1, 2):
            lk, ak = direction.top_eigenpair(tuple(c[k].item() for c in C6))
            assert type(lk) is float
            assert lk == pytest.approx(lam[k], rel=1e-12, abs=1e-14)
            assert np.abs(np.asarray(C[k]) @ ak - lk * np.asarray(ak)).max() < tol * np.abs(
                w).max()


class TestDirectionNewton:
    """direction.direction_newton: the loop in b alone, on arrays and on floats."""

    @pytest.mark.parametrize("max_iter", [1, 3, 100])
    def test_arrays_and_floats_take_the_same_steps(self, rng, monkeypatch, max_iter):
        """The loop on arrays to the end (no hand-off) and every item on floats take the
        same steps: the same ends to rounding, convergence and iterations, also when stopped
        at the limit (lambda_1's last step is np.cos on arrays and math.cos on floats)."""
        T = np.repeat(unit(rng.normal(size=(150, 3, 3, 3))), 2, axis=0)
        b = grid.grid_directions(T[::2]).reshape(-1, 3)
        monkeypatch.setattr(manifold.lm, "HAND_OFF", 0)
        batch = model.run_direction(T, b, max_iter)
        monkeypatch.setattr(manifold.lm, "HAND_OFF", 10 ** 9)
        floats = model.run_direction(T, b, max_iter)
        monkeypatch.undo()
        np.testing.assert_allclose(batch[2], floats[2], rtol=1e-10, atol=1e-14)
        np.testing.assert_array_equal(batch[3], floats[3])
        np.testing.assert_array_equal(batch[4], floats[4])
        mixed = model.run_direction(T, b, max_iter)        # with the hand-off
        np.testing.assert_allclose(mixed[2], floats[2], rtol=1e-10, atol=1e-14)
        np.testing.assert_array_equal(mixed[4], floats[4])
        if max_iter == 100:
            assert batch[3].all()

    def test_ends_are_minima_over_a_and_b_and_those_of_the_loop_over_both(self, rng):
        """From the grid's starts it reaches the minima that the loop over (a, b) reaches
        from the same starts (for at least 99 in 100 random tensors, and never a poorer one
        by more than 1.5x), and the loop over (a, b) started at its ends does not improve
        them."""
        K = 300
        T = unit(rng.normal(size=(K, 3, 3, 3)))
        ua, vb = model.grid_starts(T)
        T2 = np.repeat(T, 2, axis=0)
        ours = model.run_direction(T2, vb.reshape(-1, 3))
        loop = model.run_lm(T2, ua.reshape(-1, 3), vb.reshape(-1, 3))
        f, g = ours[2].reshape(K, 2).min(axis=1), loop[2].reshape(K, 2).min(axis=1)
        assert np.sum(np.abs(f - g) > 1e-10 * g) <= K // 100
        assert np.all(f <= 1.5 * g + 1e-12)
        again = model.run_lm(T2, ours[0], ours[1])
        assert np.all(again[2] >= ours[2] * (1 - 1e-10))
        assert ours[3].all()


class TestDirectionStep:
    """direction.direction_step: the shifted, bounded Newton step in b."""

    def test_steps_are_bounded(self, rng):
        """No step turns b by more than its radius, and a full Newton step is taken within
        it."""
        T = unit(rng.normal(size=(300, 3, 3, 3)))
        b = random_units(rng, (300,))
        ten, st = state(T, b)
        radius = rng.uniform(1e-3, 1.0, size=300)
        bn, step2, _ = direction.direction_step(ten, st, radius)
        bn = items(bn)
        ok = np.isfinite(step2)
        assert ok.mean() > 0.99
        assert np.all(np.sqrt(step2[ok]) <= radius[ok] * (1 + 1e-12))
        turn = np.arctan(np.sqrt(step2[ok]))          # b + t E normalised: |t| = tan(turn)
        np.testing.assert_allclose(
            np.arccos(np.clip(np.abs(np.einsum("uk,uk->k", bn, b.T))[ok], 0, 1)), turn,
            atol=1e-6)
        free, free2, _ = direction.direction_step(ten, st, np.full(300, np.inf))
        free = items(free)
        short = ok & (free2 < 0.99 * radius ** 2)
        long = ok & (free2 > 1.01 * radius ** 2)
        assert short.sum() > 30 and long.sum() > 30
        np.testing.assert_allclose(bn[:, short], free[:, short], atol=1e-14)
        np.testing.assert_allclose(step2[long], radius[long] ** 2, rtol=1e-12)


class TestNearestTrifocalFar:
    """nearest_trifocal on tensors far from the manifold (they run in b alone)."""

    def test_rank_two_bound_is_below_the_distance_and_skipping_changes_nothing(self, rng):
        """sum_n sigma_3(T_n)^2 of the tensors whose null lines came from the SVD is at most their
        squared distance; check_tensors, which skips the epipoles of those over EARLY_RESTART^2,
        gives the distances that nearest_trifocal gives without the null lines."""
        near = trifocal_from_cameras(rng.normal(size=(60, 3, 3, 4))).tensor
        near = unit(unit(near) + 1e-6 * rng.normal(size=near.shape))
        T = np.concatenate([near, unit(rng.normal(size=(60, 3, 3, 3))),
                            unit(unit(near[:20]) + 0.05 * rng.normal(size=(20, 3, 3, 3)))])
        nl = null_lines(T)
        items, bound = nl.off_rank_two()
        alone = nearest_trifocal(T)
        assert np.all(bound <= alone.distance[items] ** 2 + 1e-14)
        skipped = items[bound > manifold.EARLY_RESTART ** 2]
        assert skipped.size >= 40 and np.all(skipped >= 60)
        got = check_tensors(T).projection
        np.testing.assert_allclose(got.distance, alone.distance, rtol=1e-10, atol=1e-14)
        np.testing.assert_array_equal(got.converged, alone.converged)

    def test_a_double_top_eigenvalue_gives_a_finite_distance(self, rng):
        """T_n = I / sqrt(3) has lambda_1 double at every b (C = (I - b b^T) / 3): the closed form
        has a kink everywhere. The distance is still finite, in [0, 1], and no larger than the loop
        over (a, b) finds from the grid's starts (alone and in a batch)."""
        eye = np.broadcast_to(np.eye(3) / 3, (1, 3, 3, 3)).copy()
        eye /= np.linalg.norm(eye)
        T = np.concatenate([eye, unit(rng.normal(size=(10, 3, 3, 3))), eye])
        with np.errstate(all="raise"):
            batch = nearest_trifocal(T)
            one = nearest_trifocal(eye[0])
        ua, vb = model.grid_starts(eye)
        ref = model.run_lm(np.repeat(eye, 2, axis=0), ua[0], vb[0])[2]
        for d in (batch.distance[0], batch.distance[-1], one.distance):
            assert np.isfinite(d) and 0 <= d <= 1
            assert d ** 2 <= ref.min() + 1e-12
