"""The registry of the core's remaining size switches: each public function at the sizes
where it changes path (one item as nested floats, just below, at and just above each
threshold), with every batch equal to a loop of one-item calls (which take the floats paths).

A new threshold in the core is added to THRESHOLDS; a test fails when one changes value
without the registry knowing (the sizes below are computed from the values)."""

from __future__ import annotations

import numpy as np
import pytest

from app.geometry import (
    check_tensors,
    lines_transfer,
    points_transfer,
    three_views,
    two_views,
)
from app.geometry._arrays import CHUNK, SMALL
from app.geometry.decompose import decompose, null_lines
from app.geometry.manifold import lm, nearest_trifocal
from tests.geometry.scenes import collinear_cameras, mixed, unit

# name -> (value, what switches there)
THRESHOLDS = {
    "SMALL": (SMALL, "one item's lanes as floats, item by item, below; as arrays from there"),
    "CHUNK": (CHUNK, "the one memory block size: a batch is walked CHUNK items at a time"),
    "HAND_OFF": (lm.HAND_OFF, "the distance's loops go on in floats for this few items"),
}


def around(value: int) -> list[int]:
    return sorted({1, max(1, value - 1), value, value + 1})


def test_the_registry_knows_every_threshold():
    assert {k: v[0] for k, v in THRESHOLDS.items()} == {
        "SMALL": 24, "CHUNK": 4096, "HAND_OFF": 6}


def close(a, b, rtol=1e-12, atol=1e-14):
    np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=rtol, atol=atol)


def _triples(rng, n):
    P = rng.normal(size=(n, 3, 3, 4)) * 10.0 ** rng.uniform(-50, 50, size=(n, 3, 1, 1))
    P[n // 2] = collinear_cameras(rng)
    return P


@pytest.mark.parametrize("n", around(SMALL) + around(CHUNK)[1:])
def test_three_views_at_the_switches(rng, n):
    P = _triples(rng, n)
    batch = three_views(P).views
    for i in sorted({0, n // 2, n - 1} | (set(range(n)) if n <= SMALL + 1 else set())):
        one = three_views(P[i].tolist()).views         # nested floats: one item's lanes
        np.testing.assert_array_equal(batch.tensor[i], one.tensor)
        np.testing.assert_array_equal(batch.condition[i], one.condition)
        for key, e in one.epipoles.items():
            np.testing.assert_array_equal(batch.epipoles[key][i], e)
        for key, f in one.fundamentals.items():
            np.testing.assert_array_equal(batch.fundamentals[key][i], f)
        np.testing.assert_array_equal(batch.collinear[i], one.collinear)
        np.testing.assert_array_equal(batch.coincident[i], one.coincident)


@pytest.mark.parametrize("n", around(SMALL) + around(CHUNK)[1:])
def test_two_views_at_the_switches(rng, n):
    P = rng.normal(size=(n, 2, 3, 4))
    batch = two_views(P)
    worst = [0.0, 0.0]
    for i in range(n):
        if n > SMALL + 1 and i not in (0, n // 2, n - 1):
            continue
        one = two_views(P[i].tolist())
        np.testing.assert_array_equal(batch.F[i], one.F)
        np.testing.assert_array_equal(batch.e12[i], one.e12)
        np.testing.assert_array_equal(batch.e21[i], one.e21)
        worst = [max(w, one.diagnostics.condition[f"camera_{c + 1}"]) for c, w in
                 enumerate(worst)]
    if n <= SMALL + 1:  # a batch reports the worst condition of each camera, as three_views
        assert [batch.diagnostics.condition["camera_1"],
                batch.diagnostics.condition["camera_2"]] == worst


@pytest.mark.parametrize("n", [6, SMALL] + around(CHUNK)[1:])
def test_algebraic_check_at_the_block_sizes(rng, n):
    T = unit(three_views(rng.normal(size=(n, 3, 3, 4))).views.tensor)
    T[::5] = unit(rng.normal(size=T[::5].shape))
    batch = check_tensors(T, with_distance=False)
    for i in (0, 5, n // 2, n - 1):
        one = check_tensors(T[i], with_distance=False)
        for family, r in one.algebraic.residuals.items():
            close(batch.algebraic.residuals[family][i], r, rtol=1e-9, atol=1e-15)
        assert bool(batch.is_trifocal[i]) == bool(one.is_trifocal)


@pytest.mark.parametrize("n", around(SMALL))
def test_decomposition_at_the_switches(rng, n):
    # fewer than SMALL tensors: floats one by one or LAPACK; from SMALL on the block path
    T = unit(three_views(rng.normal(size=(n, 3, 3, 4))).views.tensor)
    batch = decompose(T)
    for i in range(n):
        one = decompose(T[i])
        for a, b in ((batch.e21[i], one.e21), (batch.e31[i], one.e31)):
            assert min(np.abs(a - b).max(), np.abs(a + b).max()) <= 1e-10


@pytest.mark.parametrize("n", around(SMALL))
def test_null_lines_of_the_items_the_block_path_hands_on(rng, n):
    # random tensors (no slice of rank 2): every item to the SVD, of fewer than SMALL tensors
    # by LAPACK, from SMALL on by the closed form (_sym3.svd3): to rounding and up to sign
    T = rng.normal(size=(SMALL + n, 3, 3, 3))
    T[n:] = unit(three_views(rng.normal(size=(SMALL, 3, 3, 4))).views.tensor)
    nl = null_lines(T)
    assert nl.fallback().size == n
    _, S, VT = np.linalg.svd(T[:n])
    close(nl.singular[:n], S, rtol=1e-13, atol=1e-15)
    right = nl.right[:n]
    sign = np.sign(np.einsum("...i,...i->...", right, VT[..., 2, :]))[..., None]
    close(right * sign, VT[..., 2, :], rtol=0, atol=1e-11)


@pytest.mark.parametrize("n", sorted(set(around(SMALL) + around(lm.HAND_OFF))))
def test_check_with_the_distance_at_the_switches(rng, n):
    T = mixed(rng)[:n] if n <= 42 else unit(rng.normal(size=(n, 3, 3, 3)))
    batch = check_tensors(T)
    for i in range(n):
        one = check_tensors(T[i].tolist())
        close(batch.projection.distance[i], one.projection.distance, rtol=1e-10)
        close(batch.projection.nearest[i], one.projection.nearest, rtol=0, atol=1e-10)
        for family, r in one.algebraic.residuals.items():
            close(batch.algebraic.residuals[family][i], r, rtol=1e-9, atol=1e-15)
        assert bool(batch.is_trifocal[i]) == bool(one.is_trifocal)


@pytest.mark.parametrize("n", around(SMALL) + around(CHUNK)[1:])
@pytest.mark.parametrize("tensors", ["one", "each"])
def test_line_transfer_at_the_switches(rng, n, tensors):
    # one lanes formula: on floats line by line for a request's fewer than SMALL lines given
    # as nested lists, on arrays of CHUNK lines for lines given as arrays (the sums one matrix
    # product: the same to rounding)
    P = rng.normal(size=(3, 3, 4) if tensors == "one" else (n, 3, 3, 4))
    T = three_views(P).views.tensor
    lj, lk = rng.normal(size=(2, n, 3))
    arrays = lines_transfer(T, lj, lk).transfer
    if tensors == "one" and n < SMALL:
        lists = lines_transfer(T.tolist(), lj.tolist(), lk.tolist()).transfer
        close(lists.values, arrays.values, rtol=0, atol=1e-15)
        close(lists.conditioning, arrays.conditioning, rtol=1e-14)
        assert lists.warnings == arrays.warnings
        # a large body's decoding gives the lines as arrays beside the tensor's lists: the
        # same path as the nested lists, so the same answer bit for bit
        decoded = lines_transfer(T.tolist(), lj, lk).transfer
        assert np.array_equal(decoded.values, lists.values)
        assert np.array_equal(decoded.conditioning, lists.conditioning)
    for i in sorted({0, n // 2, n - 1} | (set(range(n)) if n <= SMALL + 1 else set())):
        if tensors == "one":       # a request's one line, nested floats
            one = lines_transfer(T.tolist(), lj[i:i + 1].tolist(), lk[i:i + 1].tolist()).transfer
        else:                      # the item's tensor validated alone: the same unit tensor
            one = lines_transfer(T[i], lj[i:i + 1], lk[i:i + 1]).transfer
        close(arrays.values[i], one.values[0], rtol=0, atol=1e-15)
        close(arrays.conditioning[i], one.conditioning[0], rtol=1e-14)
        assert bool(arrays.defined[i]) == bool(one.defined[0])


@pytest.mark.parametrize("n", around(SMALL))
def test_point_transfer_at_the_switch(rng, n):
    T = three_views(rng.normal(size=(3, 3, 4))).views.tensor
    mi, mj = rng.normal(size=(2, n, 3))
    batch = points_transfer(T, mi, mj).transfer
    for i in range(n):
        one = points_transfer(T, mi[i:i + 1], mj[i:i + 1]).transfer
        close(batch.values[i], one.values[0], rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("n", around(lm.HAND_OFF))
def test_nearest_trifocal_at_the_hand_off(rng, n):
    T = mixed(rng)[::7][:n]
    batch = nearest_trifocal(T)
    for i in range(len(T)):
        one = nearest_trifocal(T[i])
        close(batch.distance[i], one.distance, rtol=1e-10)
        close(batch.nearest[i], one.nearest, rtol=0, atol=1e-10)
