"""The closed forms of app.geometry._sym3: the eigenvalues of symmetric 3x3 matrices and the SVD
of 3x3 matrices (svd3), against LAPACK."""

import numpy as np
import pytest

from app.geometry import _sym3


def entries(C):
    return np.array([C[:, u, v] for u, v in _sym3.ENTRIES])


def aligned_error(got, want):
    """max |got - want| over vectors (..., 3) compared up to sign."""
    sign = np.sign(np.einsum("...i,...i->...", got, want))[..., None]
    return np.abs(got * sign - want).max()


def test_eigenvalues_against_lapack(rng):
    M = rng.normal(size=(2000, 3, 3))
    C = M + M.swapaxes(1, 2)
    got = np.stack(_sym3.eigenvalues(entries(C)), axis=-1)
    want = np.linalg.eigvalsh(C)[:, ::-1]
    scale = np.abs(want).max(axis=1, keepdims=True)
    assert np.abs(got - want).max() / scale.min() < 1e-12
    np.testing.assert_allclose(_sym3.largest_eigenvalue(entries(C)), want[:, 0], rtol=0,
                               atol=1e-12 * scale.max())


@pytest.mark.parametrize("scale", [1.0, 1e-150, 1e150])
def test_svd3_equals_lapack_to_rounding_and_up_to_sign(rng, scale):
    M = scale * rng.normal(size=(3000, 3, 3))
    u, s, vt = _sym3.svd3(M)
    U, S, VT = np.linalg.svd(M)
    # to eps times the largest, as any backward-stable SVD (a small sigma_3 has no more)
    assert np.all(np.abs(s - S) <= 1e-14 * S[:, :1])
    # each singular pair up to a common sign: gaps of at least GAP on the squares bound the
    # eigenvectors' error by some eps / GAP
    for i in range(3):
        assert aligned_error(u[:, :, i], U[:, :, i]) < 1e-12
        assert aligned_error(vt[:, i], VT[:, i]) < 1e-12
    np.testing.assert_allclose(np.einsum("fij,fj,fjk->fik", u, s, vt), M, rtol=0,
                               atol=1e-13 * scale)
    np.testing.assert_allclose(np.einsum("fji,fjk->fik", u, u),
                               np.broadcast_to(np.eye(3), u.shape), atol=1e-14)
    det = np.linalg.det(u) * np.linalg.det(vt) * np.prod(s / scale, axis=1)
    assert np.all(np.abs(det - np.linalg.det(M / scale)) <= 1e-13 * (S[:, 0] / scale) ** 3)


def rotations(rng, n):
    q = np.linalg.qr(rng.normal(size=(n, 3, 3)))[0]
    return q


@pytest.mark.parametrize("values", [(1.0, 1.0, 0.5), (1.0, 0.5, 0.5), (1.0, 0.0, 0.0),
                                    (1.0, 0.5, 0.0), (1.0, 0.5, 1e-9), (0.0, 0.0, 0.0),
                                    (1.0, 0.999, 0.5)])
def test_close_or_vanishing_singular_values_are_lapacks_bit_for_bit(rng, values):
    """Where two squared singular values are within GAP of the largest, or the least below
    FLOOR of it, the eigenvectors of M^T M are not accurate: those items are LAPACK's own."""
    n = 50
    M = np.einsum("fij,j,fkj->fik", rotations(rng, n), np.array(values), rotations(rng, n))
    u, s, vt = _sym3.svd3(M)
    U, S, VT = np.linalg.svd(M)
    np.testing.assert_array_equal(u, U)
    np.testing.assert_array_equal(s, S)
    np.testing.assert_array_equal(vt, VT)


def test_a_batch_mixes_both_and_each_item_is_its_own(rng):
    """Items given to LAPACK and to the closed form in one batch; each item's answer does not
    depend on the others (the same as alone in a batch of its kind)."""
    good = rng.normal(size=(40, 3, 3))
    bad = np.einsum("fij,j,fkj->fik", rotations(rng, 10), np.array([1.0, 1.0, 0.2]),
                    rotations(rng, 10))
    M = np.concatenate([good, bad])[rng.permutation(50)]
    u, s, vt = _sym3.svd3(M)
    for i in range(50):
        ui, si, vti = _sym3.svd3(np.repeat(M[i:i + 1], 2, axis=0))
        np.testing.assert_array_equal(ui[0], u[i])
        np.testing.assert_array_equal(si[0], s[i])
        np.testing.assert_array_equal(vti[0], vt[i])
    assert np.all(np.isfinite(u)) and np.all(np.isfinite(s)) and np.all(np.isfinite(vt))


def test_the_one_matrix_forms_equal_the_batched_ones(rng):
    """largest_eigenvalue_one and eigenvector_one on floats: the batched forms' values."""
    M = rng.normal(size=(200, 3, 3))
    C = M + M.swapaxes(1, 2)
    C6 = entries(C)
    lam = _sym3.largest_eigenvalue(C6)
    v, top, rows2 = _sym3.eigenvector(C6, lam)
    for k in range(200):
        c = C6[:, k].tolist()
        lk = _sym3.largest_eigenvalue_one(c)
        assert lk == pytest.approx(lam[k], rel=1e-14, abs=1e-14)
        vk, tk, rk = _sym3.eigenvector_one(c, float(lam[k]))
        np.testing.assert_allclose(vk, v[:, k], rtol=0, atol=1e-14)
        assert tk == pytest.approx(top[k], rel=1e-14) and rk == pytest.approx(rows2[k], rel=1e-14)


def test_eigenvector_takes_the_longest_cross_product(rng):
    """A top eigenvector within 1e-7 of e0 makes the first row of C - lambda I tiny, and with
    it the two cross products that use it; the third, long one gives the vector to rounding
    (a short one would carry its rounding, about eps / 1e-7, into the vector)."""
    K = 200
    w = rng.normal(scale=1e-7, size=(K, 3))
    Q = np.linalg.qr(np.eye(3) + np.array([[0, -1, 1], [1, 0, -1], [-1, 1, 0]]) * w[:, :1, None]
                     + rng.normal(scale=1e-7, size=(K, 3, 3)))[0]
    C = np.einsum("kij,j,klj->kil", Q, np.array([3.0, 1.0, 0.5]), Q)
    C6 = entries(C)
    v, _, _ = _sym3.eigenvector(C6, _sym3.largest_eigenvalue(C6))
    want = np.linalg.eigh(C)[1][..., -1]
    assert aligned_error(v.T, want) < 1e-12
