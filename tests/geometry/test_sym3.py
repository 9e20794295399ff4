"""The closed forms for 3x3 matrices, through the public functions that use them: the SVD of
many slices (null_lines of a batch whose items the block path hands on: the slices of SMALL
tensors or more go to the closed form) against LAPACK, and the top eigenpair of symmetric
3x3 matrices (manifold.direction.top_eigenpair, on floats and on arrays) against LAPACK,
including the repeated and nearly repeated eigenvalues."""

import numpy as np
import pytest

from app.geometry._arrays import SMALL
from app.geometry.decompose import null_lines
from app.geometry.manifold.direction import top_eigenpair
from app.geometry.trifocal import trifocal_from_cameras

ENTRIES = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))


def entries(C):
    """The six lanes (c00, c11, c22, c01, c02, c12) of symmetric matrices C (K, 3, 3)."""
    return tuple(C[:, u, v] for u, v in ENTRIES)


def aligned_error(got, want):
    """max |got - want| over vectors (..., 3) compared up to sign."""
    sign = np.sign(np.einsum("...i,...i->...", got, want))[..., None]
    return np.abs(got * sign - want).max()


def rotations(rng, n):
    return np.linalg.qr(rng.normal(size=(n, 3, 3)))[0]


def with_first_slice_random(rng, slices):
    """Tensors (K, 3, 3, 3) whose slices 1 and 2 are ``slices`` (2K, 3, 3) and slice 0 a
    random rank-3 matrix, which makes the block path hand every item to the SVD."""
    K = len(slices) // 2
    T = np.empty((K, 3, 3, 3))
    T[:, 0] = rng.normal(size=(K, 3, 3))
    T[:, 1:] = slices.reshape(K, 2, 3, 3)
    return T


class TestNullLinesSVD:
    @pytest.mark.parametrize("scale", [1.0, 1e-150, 1e150])
    def test_equal_lapack_to_rounding_and_up_to_sign(self, rng, scale):
        T = scale * rng.normal(size=(1000, 3, 3, 3))       # no slice of rank 2: all handed on
        nl = null_lines(T)
        assert nl.fallback().size == len(T) >= SMALL
        U, S, VT = np.linalg.svd(T)
        # to eps times the largest, as any backward-stable SVD (a small sigma_3 has no more)
        assert np.all(np.abs(nl.singular - S) <= 1e-14 * S[..., :1])
        # each singular vector up to sign: gaps of at least GAP on the squares bound the
        # eigenvectors' error by some eps / GAP
        assert aligned_error(nl.left, U[..., 2]) < 1e-12
        assert aligned_error(nl.right, VT[..., 2, :]) < 1e-12
        assert aligned_error(nl.left2, U[..., 1]) < 1e-12
        assert aligned_error(nl.right2, VT[..., 1, :]) < 1e-12
        np.testing.assert_allclose(np.einsum("...i,...i->...", nl.left, nl.left), 1.0,
                                   atol=1e-14)
        # the null vectors are null to sigma_3: |T[n] right| = sigma_3
        np.testing.assert_allclose(np.linalg.norm(np.einsum("...ij,...j->...i", T, nl.right),
                                                  axis=-1), S[..., 2], rtol=1e-10,
                                   atol=1e-13 * scale)

    @pytest.mark.parametrize("values", [(1.0, 1.0, 0.5), (1.0, 0.5, 0.5), (1.0, 0.0, 0.0),
                                        (1.0, 0.5, 0.0), (1.0, 0.5, 1e-9), (0.0, 0.0, 0.0),
                                        (1.0, 0.999, 0.5)])
    def test_close_or_vanishing_singular_values_are_lapacks_bit_for_bit(self, rng, values):
        """Where two squared singular values are within GAP of the largest, or the least below
        FLOOR of it, the eigenvectors of M^T M are not accurate: those slices are LAPACK's
        own."""
        n = 100
        M = np.einsum("fij,j,fkj->fik", rotations(rng, n), np.array(values), rotations(rng, n))
        T = with_first_slice_random(rng, M)
        nl = null_lines(T)
        f = nl.fallback()                  # nearly all: those are the closed form's items
        assert f.size >= max(SMALL, 0.9 * len(T))
        U, S, VT = np.linalg.svd(T[f, 1:])
        np.testing.assert_array_equal(nl.singular[f, 1:], S)
        np.testing.assert_array_equal(nl.left[f, 1:], U[..., 2])
        np.testing.assert_array_equal(nl.right[f, 1:], VT[..., 2, :])
        np.testing.assert_array_equal(nl.left2[f, 1:], U[..., 1])
        np.testing.assert_array_equal(nl.right2[f, 1:], VT[..., 1, :])

    def test_a_batch_mixes_both_and_each_item_is_its_own(self, rng):
        """Slices given to LAPACK and to the closed form in one batch, with trifocal tensors
        the block path keeps; each item's answer does not depend on the others (the same in
        any order)."""
        bad = np.einsum("fij,j,fkj->fik", rotations(rng, 40), np.array([1.0, 1.0, 0.2]),
                        rotations(rng, 40))
        T = np.concatenate([with_first_slice_random(rng, bad),
                            rng.normal(size=(30, 3, 3, 3)),
                            trifocal_from_cameras(rng.normal(size=(30, 3, 3, 4))).tensor])
        nl = null_lines(T)
        assert SMALL <= nl.fallback().size < len(T)
        order = rng.permutation(len(T))
        again = null_lines(T[order])
        for name in ("left", "right", "left2", "right2", "singular"):
            np.testing.assert_array_equal(getattr(again, name), getattr(nl, name)[order])
        assert all(np.all(np.isfinite(getattr(nl, name))) for name in ("left", "singular"))


class TestTopEigenpair:
    @staticmethod
    def check(C, lam, v, lam_tol=1e-12):
        want_vals, want_vecs = np.linalg.eigh(C)
        scale = np.abs(want_vals).max(axis=-1)
        np.testing.assert_allclose(lam, want_vals[:, -1], rtol=0, atol=lam_tol * scale.max())
        # C v = lambda_1 v to rounding: the vector is an eigenvector of the top eigenvalue
        # even where that is repeated (and so not unique)
        resid = np.einsum("kij,kj->ki", C, v) - want_vals[:, -1:] * v
        assert np.abs(resid).max() <= 1e-12 * scale.max()
        np.testing.assert_allclose(np.linalg.norm(v, axis=-1), 1.0, atol=1e-14)
        return want_vecs[..., -1], want_vals

    def test_against_lapack_on_arrays_and_floats(self, rng):
        M = rng.normal(size=(400, 3, 3))
        C = M + M.swapaxes(1, 2)
        lam, v = top_eigenpair(entries(C))
        lam, v = np.asarray(lam), np.stack(v, axis=-1)
        want, vals = self.check(C, lam, v)
        gap = vals[:, -1] - vals[:, -2]
        assert np.all(np.abs(np.abs(np.einsum("ki,ki->k", v, want)) - 1.0)
                      <= 1e-10 / np.minimum(gap, 1.0))
        for k in range(0, 400, 7):        # one matrix on floats: the arrays' values
            lk, vk = top_eigenpair(tuple(float(c[k]) for c in entries(C)))
            assert isinstance(lk, float)
            assert lk == pytest.approx(lam[k], rel=1e-14, abs=1e-14)
            np.testing.assert_allclose(vk, v[k], rtol=0, atol=1e-13)

    @pytest.mark.parametrize("values", [(3.0, 3.0, 1.0), (3.0, 3.0 - 1e-9, 1.0),
                                        (3.0, 3.0 - 1e-13, 1.0), (2.0, 2.0, 2.0),
                                        (3.0, 1.0, 1.0), (3.0, 0.0, 0.0), (0.0, 0.0, 0.0),
                                        (1.0, -1.0, -1.0)])
    def test_repeated_and_nearly_repeated_eigenvalues(self, rng, values):
        """lambda_1 double or nearly: the eigenvalue to about sqrt(eps) |C| (the trigonometric
        form's accuracy there, see _sym3) and still a unit vector that C maps to lambda_1
        times itself to rounding (LAPACK's, where the cross products cannot give it)."""
        Q = rotations(rng, 100)
        C = np.einsum("kij,j,klj->kil", Q, np.array(values), Q)
        tol = 4 * np.sqrt(np.finfo(float).eps)
        lam, v = top_eigenpair(entries(C))
        self.check(C, np.asarray(lam), np.stack(v, axis=-1), tol)
        for k in range(0, 100, 9):
            lk, vk = top_eigenpair(tuple(float(c[k]) for c in entries(C)))
            self.check(C[k:k + 1], np.array([lk]), np.array([vk]), tol)

    def test_takes_the_longest_cross_product(self, rng):
        """A top eigenvector within 1e-7 of e0 makes the first row of C - lambda I tiny, and
        with it the two cross products that use it; the third, long one gives the vector to
        rounding (a short one would carry its rounding, about eps / 1e-7, into the vector)."""
        K = 200
        w = rng.normal(scale=1e-7, size=(K, 3))
        Q = np.linalg.qr(np.eye(3) + np.array([[0, -1, 1], [1, 0, -1], [-1, 1, 0]])
                         * w[:, :1, None] + rng.normal(scale=1e-7, size=(K, 3, 3)))[0]
        C = np.einsum("kij,j,klj->kil", Q, np.array([3.0, 1.0, 0.5]), Q)
        _, v = top_eigenpair(entries(C))
        want = np.linalg.eigh(C)[1][..., -1]
        assert aligned_error(np.stack(v, axis=-1), want) < 1e-12
