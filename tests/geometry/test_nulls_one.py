"""The null lines and epipoles of one tensor (on Python floats) are the batch's (the block
path) and LAPACK's to rounding; one tensor takes the floats only where they are as accurate,
and LAPACK (bit for bit) elsewhere. Through the public functions: null_lines and
epipoles_from_tensor of one tensor against the same tensors in a batch of many."""

from __future__ import annotations

import numpy as np
import pytest

from app.geometry.decompose import (
    NullLines,
    epipoles_from_null_lines,
    epipoles_from_tensor,
    null_lines,
)
from app.geometry.trifocal import trifocal_from_cameras, validate_tensor
from tests.geometry.scenes import rank_one_slice, special
from tests.reference import eigh_common_point, sign_free, svd_null_lines

EPS = float(np.finfo(float).eps)


def matrices(rng: np.random.Generator) -> np.ndarray:
    """3x3 matrices (M, 3, 3) of norm at most about 1 (the slices of unit tensors, the
    kernels' domain): rank 2 with noise from 0 to 1, exactly rank 2, rank 1, zero, tiny,
    nearly rank 1, and with a zero row or column; M a multiple of 3."""
    T = trifocal_from_cameras(rng.normal(size=(60, 3, 3, 4))).tensor.reshape(-1, 3, 3)
    T /= np.abs(T).max()
    out = [T]
    for noise in (1e-12, 1e-8, 1e-5, 1e-3, 1e-2, 3e-2, 1e-1, 1.0):
        out.append(T[:30] + noise * rng.normal(size=(30, 3, 3)) * np.abs(T[:30]).max())
    u, v = rng.normal(size=(2, 10, 3))
    out.append(u[:, :, None] * v[:, None, :])                          # rank 1
    near = u[:, :, None] * v[:, None, :] + 1e-6 * rng.normal(size=(10, 3, 3))
    out += [near, np.zeros((1, 3, 3)), T[:5] * 1e-75, T[:5] * 1e-60, T[:5] * 1e-30]
    zero_row = T[:5].copy()
    zero_row[:, 1] = 0.0
    zero_col = T[5:10].copy()
    zero_col[:, :, 2] = 0.0
    out += [zero_row, zero_col]
    A = np.concatenate(out)
    return A[rng.permutation(len(A))][: len(A) // 3 * 3]


def tensor_with_slice(rng: np.random.Generator, slice0: list[float]) -> np.ndarray:
    """A trifocal tensor whose first slice is replaced by slice0 (row-major)."""
    T = trifocal_from_cameras(rng.normal(size=(3, 3, 4))).tensor.copy()
    T[0] = np.reshape(slice0, (3, 3))
    return T


class TestNullLines:
    def test_one_tensor_is_the_batch_and_lapack(self, rng):
        """Each triple of matrices as the slices of one tensor: null_lines of it alone (the
        floats) is null_lines of all in one batch (the block path: the same lanes formula on
        arrays) bit for bit where the batch did not hand the item to LAPACK, and LAPACK's to
        its own accuracy everywhere."""
        T = matrices(rng).reshape(-1, 3, 3, 3)
        batch = null_lines(T)
        lapack = np.linalg.svd(T)
        fallback = set(batch.fallback().tolist())
        assert 0.05 < len(fallback) / len(T) < 0.95            # both kinds in the sample
        u_svd, s, vt = lapack
        cond = s[..., 0] / np.where(s[..., 1] > s[..., 2], s[..., 1] - s[..., 2], 1.0)
        floats = 0
        for i, t in enumerate(T):
            one = null_lines(t)
            floats += "singular" not in one.__dict__
            if i not in fallback:
                np.testing.assert_array_equal(one.left, batch.left[i])
                np.testing.assert_array_equal(one.right, batch.right[i])
            if not np.any(batch.rank_one[i]):
                # LAPACK's own error is about eps s1 / (s2 - s3); 100 eps times that
                assert np.all(sign_free(one.right, vt[i, :, 2]) <= 100 * EPS * cond[i])
                assert np.all(sign_free(one.left, u_svd[i, :, :, 2]) <= 100 * EPS * cond[i])
        assert 0 < floats < len(T)

    @pytest.mark.parametrize("slice0", [
        [0.0] * 9,
        [1.0, 2.0, 3.0, 2.0, 4.0, 6.0, -1.0, -2.0, -3.0],                     # rank 1
        [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],                        # rank 3
    ])
    def test_a_slice_the_floats_refuse_gives_lapack_bit_for_bit(self, rng, slice0):
        T = tensor_with_slice(rng, slice0)
        got, want = null_lines(T), svd_null_lines(T)
        assert "singular" in got.__dict__
        np.testing.assert_array_equal(got.left, want.left)
        np.testing.assert_array_equal(got.right, want.right)

    def test_an_exactly_rank_two_slice_gives_its_exact_nulls(self, rng):
        T = tensor_with_slice(rng, [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0])
        got = null_lines(T)
        assert "singular" not in got.__dict__                  # the floats took it
        assert sign_free(got.right[0], np.array([0.0, 0.0, 1.0])) == 0.0
        assert sign_free(got.left[0], np.array([0.0, 0.0, 1.0])) == 0.0

    @pytest.mark.parametrize("noise", (0.0, 1e-9, 1e-6, 1e-3))
    def test_null_lines_of_one_tensor_are_the_svds(self, rng, noise):
        used = 0
        for _ in range(20):
            T = trifocal_from_cameras(rng.normal(size=(3, 3, 4))).tensor
            T = validate_tensor(T + noise * rng.normal(size=T.shape))
            for t in (T, T[None]):
                fast, ref = null_lines(t), svd_null_lines(t)
                python = "singular" not in fast.__dict__
                used += python
                assert isinstance(fast, NullLines)
                assert np.max(sign_free(fast.left, ref.left)) < 1e-11
                assert np.max(sign_free(fast.right, ref.right)) < 1e-11
                assert fast.left.shape == ref.left.shape == t.shape[:-3] + (3, 3)
                assert np.array_equal(fast.rank_one, ref.rank_one)
                assert np.array_equal(fast.slice_rank_two(1e-6),
                                      ref.singular[..., 1] > 1e-6 * ref.singular[..., 0])
                # asked for, the rest comes from the block path
                np.testing.assert_allclose(fast.singular, ref.singular, rtol=0,
                                           atol=1e-14 * np.max(ref.singular))
                a, b = epipoles_from_null_lines(t, fast)
                ra, rb = epipoles_from_null_lines(t, ref)
                assert a.shape == ra.shape == t.shape[:-3] + (3,)
                assert np.max(sign_free(a, ra)) < 1e-11 and np.max(sign_free(b, rb)) < 1e-11
        if noise <= 1e-6:
            assert used == 40               # near the manifold the Python path is the only one

    def test_one_tensor_with_a_rank_one_slice_takes_the_svd(self, rng):
        t = rank_one_slice(rng, 1)
        nl = null_lines(t)
        assert "singular" in nl.__dict__ and bool(nl.rank_one[1])
        ref = svd_null_lines(t)
        np.testing.assert_array_equal(nl.left, ref.left)
        np.testing.assert_array_equal(nl.right, ref.right)


class TestEpipolesFromTensor:
    def test_one_tensor_is_the_batch(self, rng):
        """The common points of one tensor's null lines (on floats where they are sure, else
        eigh) are the batch's (the block path's, else eigh) to rounding, and the least-squares
        point of LAPACK's null lines."""
        T = trifocal_from_cameras(rng.normal(size=(40, 3, 3, 4))).tensor
        T = np.concatenate([T, validate_tensor(T + 1e-3 * rng.normal(size=T.shape))])
        a, b = epipoles_from_tensor(T)
        ref = svd_null_lines(T)
        ra, rb = eigh_common_point(ref.left), eigh_common_point(ref.right)
        for i, t in enumerate(T):
            one = epipoles_from_tensor(t)
            assert sign_free(one[0], a[i]) <= 1e-12 and sign_free(one[1], b[i]) <= 1e-12
            assert sign_free(one[0], ra[i]) <= 1e-10 and sign_free(one[1], rb[i]) <= 1e-10

    def test_nearly_parallel_lines_go_to_eigh(self, rng):
        """Null lines within 1e-4 of one another meet nowhere near a point: the floats'
        intersection of two of them is not the answer, the least-squares point of all three
        (eigh) is."""
        line = rng.normal(size=3)
        lines = line + 1e-4 * rng.normal(size=(3, 3))
        lines /= np.linalg.norm(lines, axis=-1, keepdims=True)
        e = rng.normal(size=3)
        e /= np.linalg.norm(e)
        T = np.empty((3, 3, 3))
        for n in range(3):   # T[n] of left null line lines[n], right null line r through e
            r = np.cross(e, rng.normal(size=3))
            r /= np.linalg.norm(r)
            T[n] = ((np.eye(3) - np.outer(lines[n], lines[n])) @ rng.normal(size=(3, 3))
                    @ (np.eye(3) - np.outer(r, r)))
        T /= np.linalg.norm(T)
        e21, e31 = epipoles_from_tensor(T)
        want = eigh_common_point(svd_null_lines(T).left)
        assert sign_free(e21, want) <= 1e-6
        assert sign_free(e31, e) <= 1e-12

    def test_the_special_tensors_keep_their_epipoles(self, rng):
        # rank-1 slices (Remark 1) and degenerate null lines: the paths that are not ok give
        # LAPACK's null lines' answers exactly
        for t in special(rng)[:3]:
            a, b = epipoles_from_tensor(t)
            ra, rb = epipoles_from_null_lines(t, svd_null_lines(t))
            np.testing.assert_array_equal(a, ra)
            np.testing.assert_array_equal(b, rb)
