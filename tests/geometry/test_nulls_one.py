"""The null vectors of one tensor on Python floats (_nulls_one) are the block path's
(_kernels.Nulls): the same items flagged, the same vectors to rounding, LAPACK's to rounding;
and null_lines / the epipoles of one tensor take them only where those criteria hold."""

from __future__ import annotations

import numpy as np
import pytest

from app.geometry import _kernels as K
from app.geometry._nulls_one import common_point, left_right_nulls, slice_null_lines
from app.geometry.decompose import (
    NullLines,
    _null_lines_svd,
    epipoles_from_null_lines,
    epipoles_from_tensor,
    null_lines,
)
from app.geometry.trifocal import trifocal_from_cameras, validate_tensor
from tests.geometry.scenes import rank_one_slice, special
from tests.reference import sign_free

EPS = float(np.finfo(float).eps)


def matrices(rng: np.random.Generator) -> np.ndarray:
    """3x3 matrices (M, 3, 3) of norm at most about 1 (the slices of unit tensors, the
    kernels' domain): rank 2 with noise from 0 to 1, exactly rank 2, rank 1, zero, tiny,
    nearly rank 1, and with a zero row or column."""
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
    return np.concatenate(out)


def test_left_right_nulls_are_the_block_paths(rng):
    A = matrices(rng)
    nulls = K.Nulls(np.moveaxis(A, 0, -1))                # A[i, j, item]
    ok = nulls.ok.tolist()
    assert 0.3 < np.mean(ok) < 0.95                       # both kinds are in the sample
    u_svd, s, vt = np.linalg.svd(A)
    cond = s[:, 0] / np.where(s[:, 1] > s[:, 2], s[:, 1] - s[:, 2], 1.0)
    for i, a in enumerate(A):
        got = left_right_nulls(a.reshape(9).tolist())
        assert (got is not None) == ok[i], i
        if got is None:
            continue
        u, v = np.array(got[0]), np.array(got[1])
        assert sign_free(u, nulls.left[:, i]) <= 8 * EPS
        assert sign_free(v, nulls.right[:, i]) <= 8 * EPS
        # LAPACK's own error is about eps s1 / (s2 - s3); 100 eps times that
        assert sign_free(v, vt[i, 2]) <= 100 * EPS * cond[i]
        assert sign_free(u, u_svd[i, :, 2]) <= 100 * EPS * cond[i]


def test_left_right_nulls_refuse_what_the_block_path_refuses():
    assert left_right_nulls([0.0] * 9) is None
    assert left_right_nulls([1.0, 2.0, 3.0, 2.0, 4.0, 6.0, -1.0, -2.0, -3.0]) is None   # rank 1
    assert left_right_nulls([1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]) is None      # rank 3
    got = left_right_nulls([1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0])               # rank 2
    assert got is not None
    assert sign_free(np.array(got[1]), np.array([0.0, 0.0, 1.0])) == 0.0
    assert sign_free(np.array(got[0]), np.array([0.0, 0.0, 1.0])) == 0.0


def test_common_points_are_the_block_paths(rng):
    T = trifocal_from_cameras(rng.normal(size=(40, 3, 3, 4))).tensor
    T = np.concatenate([T, validate_tensor(T + 1e-3 * rng.normal(size=T.shape)),
                        validate_tensor(rng.normal(size=(10, 3, 3, 3)))])
    nl = _null_lines_svd(T)
    # _kernels takes [component, n, b]: left[b, n, component] -> (component, n, b)
    a, b, ok = K.common_points(nl.left.transpose(2, 1, 0), nl.right.transpose(2, 1, 0))
    okl = ok.tolist()
    assert 0.5 < np.mean(okl) < 1.0
    for i in range(len(T)):
        for side, lines, want in ((0, nl.left[i], a[:, i]), (1, nl.right[i], b[:, i])):
            got = common_point(lines.tolist())
            assert (got is not None) == okl[side][i]
            if got is not None:
                assert sign_free(np.array(got), want) <= 8 * EPS


def test_nearly_parallel_lines_go_to_eigh(rng):
    line = rng.normal(size=3)
    lines = line + 1e-4 * rng.normal(size=(3, 3))
    lines /= np.linalg.norm(lines, axis=-1, keepdims=True)
    assert common_point(lines.tolist()) is None


@pytest.mark.parametrize("noise", (0.0, 1e-9, 1e-6, 1e-3))
def test_null_lines_of_one_tensor_are_the_svds(rng, noise):
    used = 0
    for _ in range(20):
        T = trifocal_from_cameras(rng.normal(size=(3, 3, 4))).tensor
        T = validate_tensor(T + noise * rng.normal(size=T.shape))
        for t in (T, T[None]):
            fast, ref = null_lines(t), _null_lines_svd(t)
            python = slice_null_lines(t.reshape(27).tolist()) is not None
            used += python
            assert isinstance(fast, NullLines) and ("singular" not in fast.__dict__) == python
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


def test_one_tensor_with_a_rank_one_slice_takes_the_svd(rng):
    t = rank_one_slice(rng, 1)
    assert slice_null_lines(t.reshape(27).tolist()) is None
    nl = null_lines(t)
    assert "singular" in nl.__dict__ and bool(nl.rank_one[1])        # _null_lines_svd's
    ref = _null_lines_svd(t)
    np.testing.assert_array_equal(nl.left, ref.left)
    np.testing.assert_array_equal(nl.right, ref.right)


def test_the_special_tensors_keep_their_epipoles(rng):
    # rank-1 slices (Remark 1) and degenerate null lines: the paths that are not ok give the
    # numpy path's answers exactly
    for t in special(rng)[:3]:
        a, b = epipoles_from_tensor(t)
        ra, rb = epipoles_from_null_lines(t, _null_lines_svd(t))
        np.testing.assert_array_equal(a, ra)
        np.testing.assert_array_equal(b, rb)
