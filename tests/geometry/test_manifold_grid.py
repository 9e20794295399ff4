"""The starts of far tensors (manifold.grid._grid_starts): the distance minimised over a in closed
form for each b of a grid of directions, its two least directions apart, and what they find."""

import numpy as np
import pytest

from app.geometry import manifold
from app.geometry._sym3 import largest_eigenvalue
from app.geometry.manifold import nearest_trifocal
from app.geometry.trifocal import trifocal_from_cameras
from tests.geometry import manifold_model as model
from tests.geometry.scenes import unit
from tests.reference import least_over_a
from tests.reference import objective_ab as objective


def test_hemisphere_is_unit_and_covers_every_direction_up_to_sign(rng):
    H = manifold.grid._hemisphere(manifold.grid.GRID_POINTS)
    assert H.shape == (manifold.grid.GRID_POINTS, 3)
    np.testing.assert_allclose(np.linalg.norm(H, axis=1), 1.0, atol=1e-15)
    assert np.all(H[:, 2] > 0)
    # every direction within 18 degrees of a grid point or its opposite (measured: 15.1 on
    # 400,000 directions; 60 equal caps tiling the half sphere would have a radius of 10.5)
    d = unit(rng.normal(size=(20000, 3, 1, 1)))[:, :, 0, 0]
    assert np.min(np.max(np.abs(d @ H.T), axis=1)) > np.cos(np.radians(18))


@pytest.mark.parametrize("case", ["random", "repeated", "scalar", "rank_one", "zero"])
def test_lambda_max_is_the_largest_eigenvalue(rng, case):
    K = 500
    if case == "random":
        M = rng.normal(size=(K, 3, 3))
        C = M + M.swapaxes(1, 2)
    else:
        Q = np.linalg.qr(rng.normal(size=(K, 3, 3)))[0]
        w = {"repeated": [1.0, 1.0, 2.0], "scalar": [3.0, 3.0, 3.0], "rank_one": [0.0, 0.0, 1.0],
             "zero": [0.0, 0.0, 0.0]}[case]
        C = np.einsum("kij,j,klj->kil", Q, np.array(w), Q)
    got = largest_eigenvalue([C[:, 0, 0], C[:, 1, 1], C[:, 2, 2], C[:, 0, 1], C[:, 0, 2],
                              C[:, 1, 2]])
    want = np.linalg.eigvalsh(C)[:, -1]
    scale = np.max(np.abs(np.linalg.eigvalsh(C)), axis=1) + 1e-300
    assert np.all(np.isfinite(got))
    # a double largest eigenvalue ("scalar") puts the cubic's solution where arccos has an
    # infinite slope: there it is good to about sqrt(eps) (a start needs no more)
    assert np.max(np.abs(got - want) / scale) < (1e-7 if case == "scalar" else 1e-12)


@pytest.mark.parametrize("case", ["random", "scalar", "zero"])
def test_lambda_max_in_float32_as_the_grid_ranks(rng, case):
    # the grid's values are float32 (manifold.grid._GRID32): a scalar or zero matrix has p = 0,
    # where a floor of 1e-100 would be 0 in float32 and make the cubic 0 / 0
    K = 300
    M = rng.normal(size=(K, 3, 3))
    C = {"random": M + M.swapaxes(1, 2), "scalar": np.broadcast_to(2.5 * np.eye(3), (K, 3, 3)),
         "zero": np.zeros((K, 3, 3))}[case]
    entries = [C[:, 0, 0], C[:, 1, 1], C[:, 2, 2], C[:, 0, 1], C[:, 0, 2], C[:, 1, 2]]
    got = largest_eigenvalue([e.astype(np.float32) for e in entries])
    assert got.dtype == np.float32 and np.all(np.isfinite(got))
    want = np.linalg.eigvalsh(C)[:, -1]
    scale = np.max(np.abs(np.linalg.eigvalsh(C)), axis=1) + 1.0
    assert np.max(np.abs(got - want) / scale) < 1e-5


def test_starts_minimise_over_a_and_over_the_grid(rng):
    T = unit(rng.normal(size=(200, 3, 3, 3)))
    a, b = manifold.grid._grid_starts(T)
    assert a.shape == b.shape == (200, 2, 3)
    np.testing.assert_allclose(np.linalg.norm(a, axis=-1), 1.0, atol=1e-14)
    G = manifold.grid._hemisphere(manifold.grid.GRID_POINTS)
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
    close = np.abs(np.einsum("ku,gu->kg", b[:, 0], G)) >= manifold.grid.GRID_APART
    assert np.all(np.abs(np.sum(b[:, 0] * b[:, 1], axis=1)) < manifold.grid.GRID_APART)
    np.testing.assert_allclose(objective(T, a[:, 1], b[:, 1]),
                               np.where(close, np.inf, g).min(axis=1), rtol=1e-9)


def test_far_tensors_reach_the_best_of_many_starts(rng):
    """Random tensors (far at the decomposition's epipoles, so run from the grid's two starts
    alone) against the best end of 12 further runs each: from the 6 least directions of a
    grid of 1,000 that are 26 degrees apart and 6 random pairs. At most 1 in 100 may end in a
    poorer minimum (2 in 2,000 did when the grid was chosen), and none by much."""
    K = 300
    T = unit(rng.normal(size=(K, 3, 3, 3)))
    ours = nearest_trifocal(T).distance ** 2
    fine = manifold.grid._hemisphere(1000)
    a0, b0 = (np.empty((K, 12, 3)) for _ in range(2))
    for k in range(K):
        b = fine[np.argsort(least_over_a(np.broadcast_to(T[k], (1000, 3, 3, 3)), fine))]
        picked = [b[0]]
        for v in b[1:]:
            if len(picked) == 6:
                break
            if np.all(np.abs(np.array(picked) @ v) < manifold.grid.GRID_APART):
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


def test_near_tensors_do_not_run_from_the_grid(rng, monkeypatch):
    """Near tensors run from the decomposition's epipoles alone; a far one from the grid."""
    near = trifocal_from_cameras(rng.normal(size=(40, 3, 3, 4))).tensor
    near = unit(near + 1e-6 * rng.normal(size=near.shape))
    seen = []
    search = manifold.grid._grid_search
    monkeypatch.setattr(manifold.grid, "_grid_search",
                        lambda T, with_c: seen.append(len(T)) or search(T, with_c))
    nearest_trifocal(near)
    assert seen == []
    nearest_trifocal(np.concatenate([near, unit(rng.normal(size=(1, 3, 3, 3)))]))
    assert seen == [1]
    nearest_trifocal(unit(rng.normal(size=(3, 3, 3))))         # one tensor alone
    assert seen == [1, 1]
