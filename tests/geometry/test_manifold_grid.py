"""The starts of far tensors (manifold.grid.grid_directions): the distance minimised over a in
closed form for each b of a grid of directions, its two least directions apart, and what they
find. One class per public function."""

import numpy as np

from app.geometry import manifold
from app.geometry._arrays import CHUNK
from app.geometry.manifold import grid, nearest_trifocal
from app.geometry.trifocal import trifocal_from_cameras
from tests.geometry import manifold_model as model
from tests.geometry.scenes import unit
from tests.reference import least_over_a
from tests.reference import objective_ab as objective

G = model.fibonacci_hemisphere(grid.GRID_POINTS)


class TestGridDirections:
    """grid.grid_directions: two starting directions per tensor from a grid of 60."""

    def test_the_grid_is_unit_and_covers_every_direction_up_to_sign(self, rng):
        """The starts are points of a Fibonacci lattice of GRID_POINTS on the half sphere:
        every direction is within 18 degrees of one of them or its opposite (measured: 15.1
        on 400,000 directions; 60 equal caps tiling the half sphere would have a radius of
        10.5). An exact tensor's least direction is its epipole e31 (the objective over a is
        0 there): its first start is the lattice point nearest to +-e31."""
        np.testing.assert_allclose(np.linalg.norm(G, axis=1), 1.0, atol=1e-15)
        assert np.all(G[:, 2] > 0)
        d = unit(rng.normal(size=(20000, 3, 1, 1)))[:, :, 0, 0]
        assert np.min(np.max(np.abs(d @ G.T), axis=1)) > np.cos(np.radians(18))
        P = rng.normal(size=(200, 3, 3, 4))
        P[:, 0] = np.eye(3, 4)
        T = unit(trifocal_from_cameras(P).tensor)
        e31 = P[:, 2, :, 3] / np.linalg.norm(P[:, 2, :, 3], axis=1, keepdims=True)
        b = grid.grid_directions(T)
        on_lattice = np.max(b[:, 0] @ G.T, axis=1)
        np.testing.assert_allclose(on_lattice, 1.0, atol=1e-15)
        assert np.all(np.abs(np.sum(b[:, 0] * e31, axis=1)) > np.cos(np.radians(18)))

    def test_degenerate_grid_values_give_finite_starts(self):
        """The grid ranks in float32: where C is scalar or zero at every direction (p = 0 in
        lambda_max's cubic, where a floor of 1e-100 would be 0 in float32 and make it 0 / 0)
        the starts are still unit lattice points."""
        zero = np.zeros((2, 3, 3, 3))
        scalar = np.zeros((2, 3, 3, 3))
        scalar[:, 0], scalar[:, 1], scalar[:, 2] = np.eye(3)[:, :, None] * np.eye(3)[:, None]
        with np.errstate(all="raise"):
            for T in (zero, scalar):
                b = grid.grid_directions(T)
                assert np.all(np.isfinite(b))
                np.testing.assert_allclose(np.max(b.reshape(-1, 3) @ G.T, axis=1), 1.0,
                                           atol=1e-15)

    def test_a_batch_across_the_block_is_its_tensors_alone(self, rng):
        """The grid is ranked CHUNK tensors at a time: a batch one past the block gives each
        tensor the starts it gets alone (batch == loop)."""
        T = unit(rng.normal(size=(CHUNK + 1, 3, 3, 3)))
        b = grid.grid_directions(T)
        for i in (0, CHUNK - 1, CHUNK):
            np.testing.assert_array_equal(b[i], grid.grid_directions(T[i:i + 1])[0])

    def test_starts_minimise_over_a_and_over_the_grid(self, rng):
        T = unit(rng.normal(size=(200, 3, 3, 3)))
        a, b = model.grid_starts(T)
        assert a.shape == b.shape == (200, 2, 3)
        np.testing.assert_allclose(np.linalg.norm(a, axis=-1), 1.0, atol=1e-14)
        # the least over a, per grid direction, by LAPACK: (200, G)
        g = np.stack([least_over_a(T, np.broadcast_to(v, (200, 3))) for v in G], axis=1)
        for s in range(2):
            f = objective(T, a[:, s], b[:, s])
            # a is the best a for its b, and b is a grid direction
            np.testing.assert_allclose(f, least_over_a(T, b[:, s]), rtol=1e-10, atol=1e-14)
            rand = unit(rng.normal(size=(200, 50, 3, 1, 1)))[:, :, :, 0, 0]
            other = np.stack([objective(T, rand[:, j], b[:, s]) for j in range(50)], axis=1)
            assert np.all(other >= f[:, None] - 1e-12)
            assert np.max(np.min(np.abs(b[:, s] @ G.T - 1.0), axis=1)) < 1e-15
        # the first start is the grid's least direction; the second the least one apart from it
        np.testing.assert_allclose(objective(T, a[:, 0], b[:, 0]), g.min(axis=1), rtol=1e-9)
        close = np.abs(np.einsum("ku,gu->kg", b[:, 0], G)) >= grid.GRID_APART
        assert np.all(np.abs(np.sum(b[:, 0] * b[:, 1], axis=1)) < grid.GRID_APART)
        np.testing.assert_allclose(objective(T, a[:, 1], b[:, 1]),
                                   np.where(close, np.inf, g).min(axis=1), rtol=1e-9)


class TestNearestTrifocalFromTheGrid:
    """nearest_trifocal on far tensors, which run from the grid's starts."""

    def test_far_tensors_reach_the_best_of_many_starts(self, rng):
        """Random tensors (far at the decomposition's epipoles, so run from the grid's two starts
        alone) against the best end of 12 further runs each: from the 6 least directions of a
        grid of 1,000 that are 26 degrees apart and 6 random pairs. At most 1 in 100 may end in a
        poorer minimum (2 in 2,000 did when the grid was chosen), and none by much."""
        K = 300
        T = unit(rng.normal(size=(K, 3, 3, 3)))
        ours = nearest_trifocal(T).distance ** 2
        fine = model.fibonacci_hemisphere(1000)
        a0, b0 = (np.empty((K, 12, 3)) for _ in range(2))
        for k in range(K):
            b = fine[np.argsort(least_over_a(np.broadcast_to(T[k], (1000, 3, 3, 3)), fine))]
            picked = [b[0]]
            for v in b[1:]:
                if len(picked) == 6:
                    break
                if np.all(np.abs(np.array(picked) @ v) < grid.GRID_APART):
                    picked.append(v)
            b0[k, :6] = picked
        b0[:, 6:] = unit(rng.normal(size=(K, 6, 3, 1, 1)))[..., 0, 0]
        w = np.einsum("knuv,ksv->ksnu", T, b0)
        C = np.einsum("knuv,knwv->kuw", T, T)[:, None] - np.einsum("ksnu,ksnw->ksuw", w, w)
        a0 = np.linalg.eigh(C)[1][..., -1]
        a0[:, 6:] = unit(rng.normal(size=(K, 6, 3, 1, 1)))[..., 0, 0]
        runs = model.run_lm(np.repeat(T, 12, axis=0), a0.reshape(-1, 3), b0.reshape(-1, 3))
        best = runs[2].reshape(K, 12).min(axis=1)
        poorer = ours > best + 1e-9
        assert poorer.sum() <= K // 100
        assert np.all(ours <= 1.5 * best + 1e-9)
        assert np.sum(best > ours + 1e-9) <= K // 10       # the reference is not itself poor


    def test_near_tensors_do_not_run_from_the_grid(self, rng, monkeypatch):
        """Near tensors run from the decomposition's epipoles alone; a far one from the grid."""
        near = trifocal_from_cameras(rng.normal(size=(40, 3, 3, 4))).tensor
        near = unit(near + 1e-6 * rng.normal(size=near.shape))
        seen = []
        search = manifold.driver.grid_directions
        monkeypatch.setattr(manifold.driver, "grid_directions",
                            lambda T: seen.append(len(T)) or search(T))
        nearest_trifocal(near)
        assert seen == []
        nearest_trifocal(np.concatenate([near, unit(rng.normal(size=(1, 3, 3, 3)))]))
        assert seen == [1]
        nearest_trifocal(unit(rng.normal(size=(3, 3, 3))))         # one tensor alone
        assert seen == [1, 1]
