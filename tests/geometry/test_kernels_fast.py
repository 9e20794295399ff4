"""The reworked pieces of the component-major kernels against the plain formulas they
replaced: the pair tables over several blocks, the selection of the largest column, the dot
products, the block transposition and the rank-2 bounds of the null lines."""

from __future__ import annotations

import numpy as np
import pytest

from app.geometry import _constraint_kernels as CK
from app.geometry import _kernels as K
from app.geometry import constraints as C
from app.geometry.trifocal import trifocal_from_cameras, validate_tensor
from tests import reference as R


def spec_polynomials(T: np.ndarray) -> np.ndarray:
    return np.concatenate([R.rank_residuals(T), R.vertical_residuals(T), R.row_residuals(T),
                           R.column_residuals(T), R.extended_rank_residuals(T)], axis=-1)


def test_polynomial_residuals_equal_the_spec_polynomials(rng):
    T = trifocal_from_cameras(rng.normal(size=(60, 3, 3, 4))).tensor
    T = np.concatenate([T, validate_tensor(T + 1e-4 * rng.normal(size=T.shape)),
                        rng.normal(size=(41, 3, 3, 3))])
    X = K.tensors_block(T, 0, len(T))
    got = CK.polynomial_residuals(X, K.slice_cofactors(X)).T
    want = spec_polynomials(T)
    scale = np.max(np.abs(T), axis=(1, 2, 3))[:, None] ** 6
    np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-15)
    assert np.max(np.abs(got - want) / scale) < 1e-13
    # an item's numbers whatever the block it is in
    Y = K.tensors_block(T[5:9], 0, 4)
    np.testing.assert_array_equal(got[5:9], CK.polynomial_residuals(Y, K.slice_cofactors(Y)).T)


def test_slice_cofactors_repeat_the_first_two_slices(rng):
    X = rng.normal(size=(3, 3, 3, 10))
    cof = K.slice_cofactors(X)
    assert cof.shape == (5, 3, 3, 10)
    np.testing.assert_array_equal(cof[3:], cof[:2])
    np.testing.assert_array_equal(cof[:3], K.cofactors(K.slices(X)).transpose(2, 0, 1, 3))


def test_largest_column_is_the_first_of_largest_norm(rng):
    M = rng.normal(size=(3, 3, 4, 50))
    M[:, 1, 0, :5] = M[:, 0, 0, :5]                    # ties: the first one
    M[:, 2, 1, :5] = M[:, 1, 1, :5]
    norms = np.einsum("ij...,ij...->j...", M, M)
    got = K.largest_column(M, norms)
    pick = np.argmax(norms, axis=0)                    # first maximum, as the kernel
    want = np.take_along_axis(M, pick[None, None], axis=1)[:, 0]
    np.testing.assert_array_equal(got, want)


def test_dot0_is_the_sum_of_three_products_in_order(rng):
    a, b = rng.normal(size=(2, 3, 7, 300))
    np.testing.assert_array_equal(K.dot0(a, b), a[0] * b[0] + a[1] * b[1] + a[2] * b[2])
    np.testing.assert_array_equal(K.dot0(a[:, 0], b), a[0, 0] * b[0] + a[1, 0] * b[1]
                                  + a[2, 0] * b[2])     # broadcasting


@pytest.mark.parametrize("core", ((3,), (3, 4), (3, 3, 3), (3, 3, 4)))
def test_to_cm_is_the_transposition(rng, core):
    a = rng.normal(size=(1500,) + core)
    for start, stop in ((0, 1500), (7, 1300), (100, 101)):
        block = K.to_cm(a, start, stop, core)
        assert block.flags.c_contiguous
        np.testing.assert_array_equal(block, np.moveaxis(a[start:stop], 0, -1))
    if len(core) == 2:
        np.testing.assert_array_equal(K.to_cm(a, 3, 900, core, (1, 0)),
                                      a[3:900].transpose(2, 1, 0))


def test_rank_two_bounds_are_certain(rng):
    n = 4000
    d = rng.normal(size=(n, 1, 3))
    spread = np.geomspace(1e-9, 1.0, n)[:, None, None]
    L = d + spread * rng.normal(size=(n, 3, 3))
    L /= np.linalg.norm(L, axis=-1, keepdims=True)
    G = L @ np.swapaxes(L, -1, -2)
    squares = G[:, 0, 1] ** 2 + G[:, 0, 2] ** 2 + G[:, 1, 2] ** 2
    s = np.linalg.svd(L, compute_uv=False)
    for tol in (1e-6, 1e-3):
        truth = s[:, 1] / s[:, 0] > tol
        yes, no = CK.rank_two_bounds(squares, tol)
        assert not np.any(yes & no)
        assert np.all(truth[yes]) and not np.any(truth[no])
        assert np.mean(yes | no) > 0.9


def test_slice_flags_of_the_block_path_equal_the_svd(rng):
    from app.geometry.decompose import _null_lines_svd, null_lines
    from app.geometry.trifocal import canonical_tensor

    T = trifocal_from_cameras(rng.normal(size=(4, K.SMALL, 3, 3, 4))).tensor
    T[1, 3] = validate_tensor(rng.normal(size=(3, 3, 3)))        # the SVD's, random
    X, Y = rng.normal(size=(2, 3, 3))
    e21, e31 = rng.normal(size=(2, 3))
    X[:, 2] = e21                                                 # T[2] of rank 1
    T[2, 5] = validate_tensor(canonical_tensor(X, e21, Y, e31))
    fast, ref = null_lines(T), _null_lines_svd(T)
    assert fast.rank_one.shape == (4, K.SMALL, 3)
    np.testing.assert_array_equal(fast.rank_one, ref.rank_one)
    assert fast.rank_one[2, 5].tolist() == [False, False, True]
    two = fast.slice_rank_two(C.HYPOTHESIS_TOL)
    np.testing.assert_array_equal(two, ref.singular[..., 1]
                                  > C.HYPOTHESIS_TOL * ref.singular[..., 0])
    np.testing.assert_array_equal(two.all(-1), np.all(np.array(two), axis=-1))


@pytest.mark.parametrize("k", (3, 27))
def test_divide_rows_is_the_broadcast_quotient_bit_for_bit(rng, k):
    from app.geometry import _arrays as A
    m = 2 * A.CHUNK + 17                       # several steps and a short last one
    flat = rng.normal(size=(m, k)) * np.exp(rng.normal(scale=20, size=(m, 1)))
    s = np.sqrt(np.einsum("ij,ij->i", flat, flat))
    got = A._divide_rows(flat, s)
    np.testing.assert_array_equal(got, flat / s[:, None])
    assert not np.shares_memory(got, flat)
