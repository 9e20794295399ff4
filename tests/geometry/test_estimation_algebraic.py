"""The algebraic estimate (Hartley & Zisserman alg. 16.2, docs/conventions.md §4): a minimum of
the algebraic error over trifocal tensors, reached in few steps by its closed-form Jacobian,
and batch == loop."""

import numpy as np
import pytest

from app.geometry.decompose import canonical_cameras, epipoles_from_tensor
from app.geometry.errors import DeadlineExceeded
from app.geometry.estimation import linear as L
from app.geometry.estimation.algebraic import algebraic_solution, basis, with_epipoles
from app.geometry.trifocal import tensor_from_cameras
from tests.geometry.estimation_scenes import scene
from tests.geometry.helpers import proportional_error


def _system(rng, n=40, noise=1.0):
    sc = scene(rng, n, 0, noise=noise)
    c = L.correspondences(sc.points)
    sol = L.linear_solution(c, L.normalise(c))
    return sol.system, sol.tensor


def _error(R, e21, e31):
    """The algebraic error at these epipoles: the least singular value of R E (by the SVD)."""
    return float(np.linalg.svd(R @ basis(e21[None], e31[None])[0], compute_uv=False)[-1])


def _moved(e, d):
    """e moved by the tangent step d (2,) in a basis of its own complement."""
    q = np.linalg.svd(e[None])[2][1:]
    out = e + d @ q
    return out / np.linalg.norm(out)


class TestAlgebraicSolution:
    def test_the_answer_is_a_minimum_of_the_algebraic_error(self, rng):
        R, T0 = _system(rng)
        alg = algebraic_solution(R, T0, tolerance=1e-14)
        assert bool(alg.converged)
        f0 = _error(R, alg.e21, alg.e31)
        assert abs(f0 - float(alg.error)) <= 1e-12 * f0
        h = 1e-5
        for k in range(4):
            d = np.zeros(4)
            d[k] = h
            up = _error(R, _moved(alg.e21, d[:2]), _moved(alg.e31, d[2:]))
            down = _error(R, _moved(alg.e21, -d[:2]), _moved(alg.e31, -d[2:]))
            assert up >= f0 * (1 - 1e-12) and down >= f0 * (1 - 1e-12)
            # the central difference of f^2 (the gradient) vanishes against its curvature
            assert abs(up * up - down * down) <= 1e-3 * abs(up * up + down * down - 2 * f0 * f0)

    def test_the_closed_form_jacobian_converges_in_few_steps(self, rng):
        # Gauss-Newton with the exact derivative of the variable-projection residual: about
        # quadratic from the linear epipoles; a wrong Jacobian takes many more steps or stops
        # short of the minimum of the test above
        for _ in range(5):
            R, T0 = _system(rng, noise=2.0)
            alg = algebraic_solution(R, T0)
            assert bool(alg.converged) and int(alg.iterations) <= 6

    def test_its_cameras_give_its_tensor_on_the_manifold(self, rng):
        R, T0 = _system(rng)
        alg = algebraic_solution(R, T0)
        P = alg.cameras
        assert np.allclose(P[0], np.eye(3, 4))
        assert proportional_error(tensor_from_cameras(*P).ravel(), alg.tensor.ravel()) < 1e-12
        assert abs(np.linalg.norm(alg.tensor) - 1.0) < 1e-12

    def test_a_batch_is_the_loop_over_its_problems(self, rng):
        problems = [_system(rng, n) for n in (8, 20, 60)]
        R = np.stack([np.linalg.qr(r, mode="r") for r, _ in problems])
        T0 = np.stack([t for _, t in problems])
        batch = algebraic_solution(R, T0)
        assert batch.tensor.shape == (3, 3, 3, 3) and batch.iterations.shape == (3,)
        for i, (r, t) in enumerate(problems):
            one = algebraic_solution(r, t)
            # the same minimum; the lanes' rounding differs from the loop's, and so, within
            # the flat valley of a barely constrained problem (8 points: 2.7e-9), the point
            # where the stopping test holds
            assert abs(float(batch.error[i]) - float(one.error)) <= 1e-12 * float(one.error)
            assert float(proportional_error(batch.tensor[i].ravel(), one.tensor.ravel())) < 1e-7
            assert abs(int(batch.iterations[i]) - int(one.iterations)) <= 1
            assert bool(batch.converged[i]) and bool(one.converged)

    def test_noise_free_data_stops_at_the_true_tensor(self, rng):
        sc = scene(rng, 12, 0)
        c = L.correspondences(sc.points)
        n = L.normalise(c)
        sol = L.linear_solution(c, n)
        alg = algebraic_solution(sol.system, sol.tensor)
        assert bool(alg.converged) and float(alg.error) < 1e-12
        T = n.nm.tensor_to_pixels(alg.tensor)
        assert float(proportional_error(T.ravel(), sc.tensor.ravel())) < 1e-9

    def test_the_deadline_is_respected(self, rng):
        R, T0 = _system(rng)
        with pytest.raises(DeadlineExceeded):
            algebraic_solution(R, T0, deadline=0.0)


class TestWithEpipoles:
    def test_least_algebraic_error_among_the_tensors_of_these_epipoles(self, rng):
        R, T0 = _system(rng, noise=2.0)
        e21, e31 = epipoles_from_tensor(T0)
        t, P = with_epipoles(R, e21, e31)
        assert abs(np.linalg.norm(t) - 1.0) < 1e-12
        # a trifocal tensor with these epipoles: its cameras give it, their last columns
        assert proportional_error(tensor_from_cameras(*P).ravel(), t.ravel()) < 1e-12
        assert np.allclose(P[0], np.eye(3, 4))
        assert np.allclose(P[1][:, 3], e21) and np.allclose(P[2][:, 3], e31)
        err = np.linalg.norm(R @ t.ravel())
        assert abs(err - _error(R, e21, e31)) <= 1e-12 * err
        # Hartley & Zisserman 15.1's completion of the same epipoles satisfies the equations
        # less well (it is the tensor's own, off the manifold)
        Tc = tensor_from_cameras(*canonical_cameras(T0, e21, e31))
        assert err < np.linalg.norm(R @ (Tc / np.linalg.norm(Tc)).ravel())

    def test_noise_free_data_gives_the_true_tensor(self, rng):
        sc = scene(rng, 9, 0)
        c = L.correspondences(sc.points)
        n = L.normalise(c)
        sol = L.linear_solution(c, n)
        t, _ = with_epipoles(sol.system, *epipoles_from_tensor(sol.tensor))
        T = n.nm.tensor_to_pixels(t)
        assert float(proportional_error(T.ravel(), sc.tensor.ravel())) < 1e-9

    def test_a_batch_is_the_loop(self, rng):
        problems = [_system(rng, n) for n in (10, 30)]
        R = np.stack([np.linalg.qr(r, mode="r") for r, _ in problems])
        e21, e31 = epipoles_from_tensor(np.stack([t for _, t in problems]))
        tb, Pb = with_epipoles(R, e21, e31)
        for i in range(2):
            t, P = with_epipoles(R[i], e21[i], e31[i])
            assert float(proportional_error(tb[i].ravel(), t.ravel())) < 1e-12
