"""The large-batch paths (the component-major kernels of app.geometry._kernels and
_constraint_kernels, reached through null_lines, check_algebraic, constraint_residuals,
epipoles_from_tensor, decompose, the transfers and the validation) equal the trailing-axis
code (np.linalg.svd, the per-item formulas of tests/reference.py) to rounding.

Large-batch paths start at ``SMALL`` items (blocks of ``CHUNK``): every test here uses batches
at least that large, and compares with the same items computed one at a time (the small path)
or with LAPACK.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from app.geometry import constraints as C
from app.geometry._arrays import CHUNK
from app.geometry.decompose import NullLines, epipoles_from_tensor, null_lines
from app.geometry.trifocal import (
    canonical_tensor,
    tensor_from_cameras,
    trifocal_from_cameras,
    validate_tensor,
    validate_vectors,
)
from tests import reference as R
from tests.geometry.helpers import first_batched_size
from tests.reference import eigh_common_point, sign_free, svd_null_lines

# the large-batch paths run from this many items (app.geometry._arrays.SMALL)
SMALL = first_batched_size()

N = 4 * SMALL + 5
NOISES = (0.0, 1e-12, 1e-8, 1e-5, 1e-3, 1e-1, 1.0)


def tensors(rng: np.random.Generator, n: int, noise: float = 0.0) -> np.ndarray:
    T = trifocal_from_cameras(rng.normal(size=(n, 3, 3, 4))).tensor
    return validate_tensor(T + noise * rng.normal(size=T.shape)) if noise else T


def rank_one_slice(rng: np.random.Generator) -> np.ndarray:
    """Remark 1: canonical cameras with X[:, 0] = e21 make T[0] of rank 1."""
    X, Y = rng.normal(size=(2, 3, 3))
    e21, e31 = rng.normal(size=(2, 3))
    X[:, 0] = e21
    T = canonical_tensor(X, e21, Y, e31)
    return T / np.linalg.norm(T)


def exactly_rank_two(rng: np.random.Generator, n: int) -> np.ndarray:
    """Slices u v^T + w z^T of small integers: rank 2 exactly, det 0 exactly in floating point."""
    a = rng.integers(-4, 5, size=(n, 3, 4, 3)).astype(float)
    T = np.einsum("nsi,nsj->nsij", a[..., 0, :], a[..., 1, :]) + np.einsum(
        "nsi,nsj->nsij", a[..., 2, :], a[..., 3, :])
    keep = np.all(np.linalg.matrix_rank(T) == 2, axis=-1)
    return T[keep]


def loop_check(T: np.ndarray, tol: float = C.DEFAULT_TOLERANCE) -> list[C.AlgebraicCheck]:
    return [C.check_algebraic(t, tol) for t in T]


POLYNOMIAL = ("rank", "vertical", "row", "column", "extended_rank")


def polynomial_residuals(T: np.ndarray) -> np.ndarray:
    """The polynomial families of constraint_residuals (the block path's over a batch)."""
    got = C.constraint_residuals(T)
    return np.concatenate([got[f] for f in POLYNOMIAL], axis=-1)


def spec_of_abs(T: np.ndarray) -> np.ndarray:
    """|the spec polynomials| of T (constraint_residuals' sign)."""
    return np.abs(spec_polynomials(T))


def aligned_cameras(P: np.ndarray, e21: np.ndarray, e31: np.ndarray, r21: np.ndarray,
                    r31: np.ndarray) -> np.ndarray:
    """Cameras P rewritten for the signs of the reference epipoles r21, r31: each epipole is a
    homogeneous vector, and flipping e21 (e31) flips the columns of P3 (P2) built on it."""
    s21 = np.sign(np.sum(e21 * r21, -1))[:, None, None]
    s31 = np.sign(np.sum(e31 * r31, -1))[:, None, None]
    out = P.copy()
    out[:, 1, :, :3] *= s31
    out[:, 1, :, 3:] *= s21
    out[:, 2, :, :3] *= s21
    out[:, 2, :, 3:] *= s31
    return out


def camera_triples(rng: np.random.Generator, n: int) -> np.ndarray:
    """Random triples, with some collinear centres, some coincident pairs, some K[R|t]
    cameras and magnitudes over many orders."""
    P = rng.normal(size=(n, 3, 3, 4))
    for i in range(0, n, 11):                         # collinear centres
        A = rng.normal(size=(2, 4))
        for a in range(3):
            M, c = rng.normal(size=(3, 4)), A[0] + rng.normal() * A[1]
            P[i, a] = M - np.outer(M @ c, c) / (c @ c)
    for i in range(5, n, 13):                         # cameras 1 and 2 share a centre
        P[i, 1] = rng.normal(size=(3, 3)) @ P[i, 0]
    for i in range(3, n, 7):                          # K [R | t], f = 1000 pixels
        R = np.linalg.qr(rng.normal(size=(3, 3)))[0]
        P[i, 2] = np.array([[1e3, 0, 320], [0, 1e3, 240], [0, 0, 1]]) @ np.c_[R, rng.normal(
            size=3)]
    return P * np.exp(3 * rng.normal(size=(n, 3, 1, 1)))


def unit_rows(x):
    return x / np.linalg.norm(x, axis=-1, keepdims=True)


def spec_polynomials(T: np.ndarray) -> np.ndarray:
    return np.concatenate([R.rank_residuals(T), R.vertical_residuals(T), R.row_residuals(T),
                           R.column_residuals(T), R.extended_rank_residuals(T)], axis=-1)


class TestNullLines:
    """null_lines over batches: the block path (cofactors) against LAPACK."""

    @pytest.mark.parametrize("noise", NOISES)
    def test_null_lines_of_a_batch_equal_the_svd(self, rng, noise):
        """The cofactors' null vectors, second singular vectors and singular values (the block
        path's Nulls) against LAPACK, on the items the batch did not hand to the SVD."""
        T = tensors(rng, 500, noise)
        nl = null_lines(T)
        u, s, vt = np.linalg.svd(T)
        ok = np.ones(len(T), dtype=bool)
        ok[nl.fallback()] = False
        if noise <= 1e-5:                 # further off, most items (all at 0.1) go to the SVD
            assert ok.mean() > 0.9
        ok = np.repeat(ok[:, None], 3, axis=1)                    # (b, n)
        # LAPACK's own error is about eps s1 / (s2 - s3); allow 100 eps times that
        cond = s[..., 0] / (s[..., 1] - s[..., 2])
        tol = 100 * np.finfo(float).eps * cond
        assert np.all(sign_free(nl.right, vt[..., 2, :])[ok] <= tol[ok])
        assert np.all(sign_free(nl.left, u[..., :, 2])[ok] <= tol[ok])
        gap = s[..., 0] / (s[..., 0] - s[..., 1]) + cond
        assert np.all(sign_free(nl.right2, vt[..., 1, :])[ok] <= (100 * 2.3e-16 * gap)[ok])
        assert np.all(sign_free(nl.left2, u[..., :, 1])[ok] <= (100 * 2.3e-16 * gap)[ok])
        err = np.abs(nl.singular - s) / s[..., :1]
        assert not ok.any() or np.max(err[ok]) < 1e-13
        # the items handed on: the SVD's (closed form or LAPACK) to rounding
        assert np.all(sign_free(nl.right, vt[..., 2, :])[~ok] <= tol[~ok])
        assert np.all(sign_free(nl.left, u[..., :, 2])[~ok] <= tol[~ok])

    def test_null_lines_on_exactly_rank_two_slices(self, rng):
        T = exactly_rank_two(rng, 300)
        assert len(T) >= SMALL
        nl = null_lines(T)
        ok = np.ones(len(T), dtype=bool)
        ok[nl.fallback()] = False
        assert np.mean(ok) > 0.95
        # exact null vectors: A v = 0 and u^T A = 0 to rounding
        assert np.max(np.abs(np.einsum("bnij,bnj->bni", T, nl.right))[ok]) < 1e-13
        assert np.max(np.abs(np.einsum("bnij,bni->bnj", T, nl.left))[ok]) < 1e-13
        _, _, vt = np.linalg.svd(T)
        assert np.max(sign_free(nl.right, vt[..., 2, :])[ok]) < 1e-12

    def test_null_lines_hand_on_what_the_cofactors_cannot_do(self, rng):
        # a slice with s3 ~ s2 (a random matrix), s2 << s1 (nearly rank 1), rank 1, zero: only
        # rank-2 slices are served by the cofactors, the other items go to the SVD
        T = tensors(rng, N)
        bad = [np.outer(rng.normal(size=3), rng.normal(size=3)) + 1e-6 * rng.normal(size=(3, 3)),
               rng.normal(size=(3, 3)), np.outer(rng.normal(size=3), rng.normal(size=3)),
               np.zeros((3, 3))]
        for item, a in zip((3, 10, 17, 30), bad, strict=True):
            T[item, 1] = a / max(np.linalg.norm(a), 1.0) * np.linalg.norm(T[item, 0])
        nl = null_lines(T)
        assert nl.fallback().tolist() == [3, 10, 17, 30]

    @pytest.mark.parametrize("noise", NOISES)
    def test_null_lines_batch_equals_svd(self, rng, noise):
        T = tensors(rng, N, noise)
        fast, ref = null_lines(T), svd_null_lines(T)
        assert np.max(sign_free(fast.left, ref.left)) < 1e-11
        assert np.max(sign_free(fast.right, ref.right)) < 1e-11
        assert np.array_equal(fast.rank_one, ref.rank_one)
        assert np.array_equal(fast.slice_rank_two(1e-6),
                              ref.singular[..., 1] > 1e-6 * ref.singular[..., 0])
        np.testing.assert_allclose(fast.singular, ref.singular, rtol=0,
                                   atol=1e-14 * np.max(ref.singular))
        gap = ref.singular[..., 0] - ref.singular[..., 1]
        fine = gap > 1e-3 * ref.singular[..., 0]
        assert np.max(sign_free(fast.left2, ref.left2)[fine]) < 1e-10
        assert np.max(sign_free(fast.right2, ref.right2)[fine]) < 1e-10

    def test_null_lines_fall_back_for_rank_one_and_random_slices(self, rng):
        T = tensors(rng, N)
        T[3] = rank_one_slice(rng)
        T[7] = validate_tensor(rng.normal(size=(3, 3, 3)))
        fast, ref = null_lines(T), svd_null_lines(T)
        assert fast.rank_one[3, 0] and not fast.rank_one[7].any()
        # where the cofactors cannot serve: LAPACK's own vectors, bit for bit, for the rank-1 slice
        # (_sym3.svd3 leaves close singular values to LAPACK), and svd3's closed form, equal to them
        # to rounding and up to sign, for the random one (singular values well apart)
        np.testing.assert_array_equal(fast.left[3], ref.left[3])
        np.testing.assert_array_equal(fast.right[3], ref.right[3])
        np.testing.assert_array_equal(fast.left2[3], ref.left2[3])
        np.testing.assert_array_equal(fast.singular[3], ref.singular[3])
        for got, want in ((fast.left, ref.left), (fast.right, ref.right), (fast.left2, ref.left2)):
            assert np.max(sign_free(got[7], want[7])) < 1e-12
        np.testing.assert_allclose(fast.singular[7], ref.singular[7], rtol=1e-14)

    @pytest.mark.parametrize("scale", (1e-20, 1e-36, 1e-60, 1e-100))
    def test_null_lines_of_a_tiny_slice_stay_unit(self, rng, scale):
        # a unit tensor whose slice 1 is tiny: its null lines are still unit vectors, the SVD's
        # (the cofactors' half steps underflowed below |T[n]| ~ 1e-37 and gave zero lines)
        T = tensors(rng, N)
        T[5, 1] *= scale
        T = validate_tensor(T)
        fast, ref = null_lines(T), svd_null_lines(T)
        np.testing.assert_allclose(np.linalg.norm(fast.left[5], axis=-1), 1.0, atol=1e-15)
        np.testing.assert_allclose(np.linalg.norm(fast.right[5], axis=-1), 1.0, atol=1e-15)
        assert np.max(sign_free(fast.left[5], ref.left[5])) < 1e-11
        assert np.max(sign_free(fast.right[5], ref.right[5])) < 1e-11

    @pytest.mark.parametrize("scale", (1e150, 1e300, 1e-150, 1e-300))
    def test_null_lines_at_any_scale_are_the_unit_tensors(self, rng, scale):
        """Tensors of entries about 1e+-300, a batch and one alone: the unit tensors' null
        lines and rank-1 flags, without a floating-point warning (the items whose cofactors
        overflow are LAPACK's, which scales them itself)."""
        T = tensors(rng, N, 1e-6)
        T[3] = rank_one_slice(rng)
        unit_lines = null_lines(T)
        with warnings.catch_warnings():
            warnings.simplefilter("error", RuntimeWarning)
            big = null_lines(T * scale)
            left, right, rank_one = big.left, big.right, big.rank_one
            one = null_lines(T[7] * scale)
            one_left = one.left
        rank_two = np.flatnonzero(~np.any(unit_lines.rank_one, axis=-1))   # unique lines
        assert rank_two.size == N - 1
        assert np.max(sign_free(left[rank_two], unit_lines.left[rank_two])) < 1e-11
        assert np.max(sign_free(right[rank_two], unit_lines.right[rank_two])) < 1e-11
        np.testing.assert_array_equal(rank_one, unit_lines.rank_one)
        assert np.max(sign_free(one_left, unit_lines.left[7])) < 1e-11

    def test_null_lines_keep_leading_dimensions(self, rng):
        T = tensors(rng, 6 * SMALL).reshape(2, 3, SMALL, 3, 3, 3)
        nl, flat = null_lines(T), null_lines(T.reshape(-1, 3, 3, 3))
        assert nl.left.shape == (2, 3, SMALL, 3, 3) and nl.rank_one.shape == (2, 3, SMALL, 3)
        np.testing.assert_array_equal(nl.left.reshape(-1, 3, 3), flat.left)
        np.testing.assert_array_equal(nl.singular.reshape(-1, 3, 3), flat.singular)

    def test_null_lines_across_blocks(self, rng):
        T = tensors(rng, CHUNK + 100, 1e-6)                 # two blocks, the last one short
        T[CHUNK - 1] = rank_one_slice(rng)
        fast, ref = null_lines(T), svd_null_lines(T)
        assert np.max(sign_free(fast.left, ref.left)) < 1e-11
        assert np.max(sign_free(fast.right2, ref.right2)) < 1e-9
        assert np.array_equal(fast.rank_one, ref.rank_one)

    def test_null_lines_pending_then_fused_equal_plain(self, rng):
        from app.geometry.decompose import NullLines, decompose

        T = tensors(rng, N, 1e-7)
        T[4] = rank_one_slice(rng)
        fused = null_lines(T)
        assert fused.pending_for(T)
        check = C.check_algebraic(T, nl=fused)                # computes the lines in its pass
        assert not fused.pending_for(T)
        plain = null_lines(T.copy())
        np.testing.assert_array_equal(fused.left, plain.left)
        np.testing.assert_array_equal(fused.right, plain.right)
        np.testing.assert_array_equal(fused.rank_one, plain.rank_one)
        np.testing.assert_array_equal(fused.singular, plain.singular)
        again = C.check_algebraic(T, nl=plain)                # lines given: a second pass
        for f in C.FAMILIES:
            np.testing.assert_array_equal(check.residuals[f], again.residuals[f])
        a, b = decompose(T), decompose(T.copy())
        np.testing.assert_array_equal(a.e21, b.e21)
        # the keyword constructor of the trailing-axis path still works
        svd = svd_null_lines(T[:3])
        copy = NullLines(left=svd.left, right=svd.right, left2=svd.left2, right2=svd.right2,
                         singular=svd.singular, rank_one=svd.rank_one)
        np.testing.assert_array_equal(copy.rank_one, svd.rank_one)
        assert np.array_equal(copy.slice_rank_two(1e-6),
                              svd.singular[..., 1] > 1e-6 * svd.singular[..., 0])

    def test_svd_lines_reuse_the_fallback_svd_and_equal_lapack(self, rng):
        """The items the trailing-axis code redoes get the SVD's null lines: for the items the
        block path already gave to the SVD (the random tensors here), the very numbers of the
        batch's lines; for the others and for another array, LAPACK's to rounding."""
        T = np.concatenate([trifocal_from_cameras(rng.normal(size=(40, 3, 3, 4))).tensor,
                            rng.normal(size=(30, 3, 3, 3))])[rng.permutation(70)]
        nl = null_lines(T)
        fallback = nl.fallback()
        assert fallback.size >= 30
        others = np.setdiff1d(np.arange(70), fallback)[:5]
        fields = ("left", "right", "left2", "right2", "singular", "rank_one")
        for items in (fallback, fallback[::3]):
            got = nl.svd_lines(T, items)
            for field in fields:
                np.testing.assert_array_equal(getattr(got, field), getattr(nl, field)[items])
        both = np.union1d(fallback[:7], others)
        got, want = nl.svd_lines(T, both), svd_null_lines(T[both])
        np.testing.assert_array_equal(got.rank_one, want.rank_one)
        for field in ("left", "right"):
            assert np.max(sign_free(getattr(got, field), getattr(want, field))) < 1e-11
        kept = np.isin(both, fallback)
        np.testing.assert_array_equal(got.left[kept], nl.left[both[kept]])
        # another array (here a copy with one item changed): nothing is reused
        other = T.copy()
        other[fallback[0]] += 1.0
        got = nl.svd_lines(other, fallback)
        assert np.max(sign_free(got.left, svd_null_lines(other[fallback]).left)) < 1e-11
        assert np.max(sign_free(got.left[0], nl.left[fallback[0]])) > 1e-3

    def test_slice_flags_of_the_block_path_equal_the_svd(self, rng):
        from app.geometry.decompose import null_lines
        from app.geometry.trifocal import canonical_tensor

        T = trifocal_from_cameras(rng.normal(size=(4, SMALL, 3, 3, 4))).tensor
        T[1, 3] = validate_tensor(rng.normal(size=(3, 3, 3)))        # the SVD's, random
        X, Y = rng.normal(size=(2, 3, 3))
        e21, e31 = rng.normal(size=(2, 3))
        X[:, 2] = e21                                                 # T[2] of rank 1
        T[2, 5] = validate_tensor(canonical_tensor(X, e21, Y, e31))
        fast, ref = null_lines(T), svd_null_lines(T)
        assert fast.rank_one.shape == (4, SMALL, 3)
        np.testing.assert_array_equal(fast.rank_one, ref.rank_one)
        assert fast.rank_one[2, 5].tolist() == [False, False, True]
        two = fast.slice_rank_two(C.HYPOTHESIS_TOL)
        np.testing.assert_array_equal(two, ref.singular[..., 1]
                                      > C.HYPOTHESIS_TOL * ref.singular[..., 0])
        np.testing.assert_array_equal(two.all(-1), np.all(np.array(two), axis=-1))


class TestCheckAlgebraic:
    """check_algebraic over batches against one tensor at a time and the SVD's verdicts."""

    def test_residuals_across_blocks(self, rng):
        """Blocks of CHUNK items (the last one short): the residuals and maxima of the block
        path are the one-tensor path's, at the items about the blocks' edges."""
        T = tensors(rng, CHUNK + 60, 1e-6)
        T[CHUNK] = rank_one_slice(rng)
        batch = C.check_algebraic(T)
        alone = C.constraint_residuals(T)
        items = [0, 1, CHUNK - 2, CHUNK - 1, CHUNK, CHUNK + 1, len(T) - 1]
        for i, one in zip(items, loop_check(T[items]), strict=True):
            for f in C.FAMILIES:
                np.testing.assert_allclose(batch.residuals[f][i], one.residuals[f], rtol=1e-10,
                                           atol=1e-13)
                np.testing.assert_allclose(alone[f][i], one.residuals[f], rtol=1e-10, atol=1e-13)
                np.testing.assert_allclose(batch.max[f][i], one.max[f], rtol=1e-10, atol=1e-13)

    @pytest.mark.parametrize("scale", (1e150, 1e300, 1e-150, 1e-300, 3.0))
    def test_check_at_any_scale_is_the_unit_tensors(self, rng, scale):
        """check_algebraic of T * scale, a batch and one tensor: the residuals, maxima and
        verdicts of T itself (at unit norm), without a floating-point warning; a unit tensor
        is not normalised again (its null lines still serve in the same pass)."""
        T = tensors(rng, N, 1e-6)
        want = C.check_algebraic(T)
        with warnings.catch_warnings():
            warnings.simplefilter("error", RuntimeWarning)
            got = C.check_algebraic(T * scale)
            one = C.check_algebraic(T[4] * scale)
        for f in C.FAMILIES:
            np.testing.assert_allclose(got.residuals[f], want.residuals[f], rtol=1e-9,
                                       atol=1e-14)
            np.testing.assert_array_equal(got.satisfied[f], want.satisfied[f])
            np.testing.assert_allclose(one.max[f], want.max[f][4], rtol=1e-9, atol=1e-14)
        np.testing.assert_array_equal(got.theorem4.certified, want.theorem4.certified)
        pending = null_lines(T)
        C.check_algebraic(T, nl=pending)
        assert not pending.pending_for(T)            # computed in check_algebraic's pass

    @pytest.mark.parametrize("noise", (0.0, 1e-9, 1e-5, 1e-2, 1.0))
    def test_check_batch_equals_loop(self, rng, noise):
        T = tensors(rng, N, noise)
        T[5] = rank_one_slice(rng)
        batch = C.check_algebraic(T)
        for i, one in enumerate(loop_check(T)):
            for f in C.FAMILIES:
                np.testing.assert_allclose(batch.residuals[f][i], one.residuals[f], rtol=1e-10,
                                           atol=1e-13)
                np.testing.assert_allclose(batch.max[f][i], one.max[f], rtol=1e-10, atol=1e-13)
            assert np.array_equal(batch.slice_rank_two[i], one.slice_rank_two)
            assert np.array_equal(batch.null_lines_rank_two[i], one.null_lines_rank_two)
            for thm in ("theorem4", "theorem5"):
                a, b = getattr(batch, thm), getattr(one, thm)
                assert bool(a.hypotheses_hold[i]) == bool(b.hypotheses_hold)

    def test_check_verdicts_equal_the_loop_near_the_tolerance(self, rng):
        T = tensors(rng, N, 1e-5)
        tol = float(np.median(C.check_algebraic(T).max["vertical"]))
        batch = C.check_algebraic(T, tol)
        for i, one in enumerate(loop_check(T, tol)):
            for f in C.FAMILIES:
                if abs(float(batch.max[f][i]) - tol) > 1e-12 * tol:
                    assert bool(batch.satisfied[f][i]) == bool(one.satisfied[f])

    def test_null_lines_rank_two_near_the_threshold(self, rng):
        # three unit lines through one point, spread by about `angle` around a common direction
        n = N
        d = rng.normal(size=(n, 3))
        d /= np.linalg.norm(d, axis=-1, keepdims=True)
        angle = np.geomspace(1e-8, 1e-4, n)
        lines = d[:, None, :] + angle[:, None, None] * rng.normal(size=(n, 3, 3))
        lines /= np.linalg.norm(lines, axis=-1, keepdims=True)
        T = tensors(rng, n, 1e-6)
        svd = svd_null_lines(T)
        nl = NullLines(left=lines, right=svd.right, left2=svd.left2, right2=svd.right2,
                       singular=svd.singular)
        got = C.check_algebraic(T, nl=nl).null_lines_rank_two[:, 0]
        s = np.linalg.svd(lines, compute_uv=False)
        ratio = s[:, 1] / s[:, 0]
        np.testing.assert_array_equal(got, ratio > C.HYPOTHESIS_TOL)
        # items on both sides within the band (a factor 3 sqrt 3 about the tolerance) where the
        # cheap bounds (_constraint_kernels.rank_two_bounds) cannot decide: the SVD's verdict
        factor = 3.0 * np.sqrt(3.0)
        assert np.any((ratio > C.HYPOTHESIS_TOL) & (ratio < factor * C.HYPOTHESIS_TOL))
        assert np.any((ratio <= C.HYPOTHESIS_TOL) & (ratio > C.HYPOTHESIS_TOL / factor))

    def test_check_of_random_tensors_falls_back_and_agrees(self, rng):
        T = validate_tensor(rng.normal(size=(N, 3, 3, 3)))
        batch = C.check_algebraic(T)
        for i, one in enumerate(loop_check(T)):
            np.testing.assert_allclose(batch.residuals["epipolar"][i], one.residuals["epipolar"],
                                       rtol=1e-9, atol=1e-14)
            assert np.array_equal(batch.null_lines_rank_two[i], one.null_lines_rank_two)

    def test_rank_two_of_null_line_triples_equals_the_singular_values(self, rng):
        """check_algebraic's rank-2 verdicts on the null lines decide by cheap bounds where they
        are certain and by the SVD elsewhere: the same verdicts as s2 > HYPOTHESIS_TOL s1 from
        np.linalg.svd, on triples of rank 3 and 2, near-rank-1 triples around the tolerance and
        triples spread over 1e-9 to 1 about one direction."""
        base = unit_rows(rng.normal(size=(400, 1, 3)))
        eps = 10.0 ** rng.uniform(-9, -3, size=(400, 1, 1))
        near_one = unit_rows(base + eps * rng.normal(size=(400, 3, 3)))
        ab = unit_rows(rng.normal(size=(200, 2, 3)))
        plane = unit_rows(ab[:, :1] * rng.normal(size=(200, 1, 1)) + ab[:, 1:] * rng.normal(
            size=(200, 1, 1)))
        widths = np.geomspace(1e-9, 1.0, 400)[:, None, None]
        spread = unit_rows(rng.normal(size=(400, 1, 3)) + widths * rng.normal(size=(400, 3, 3)))
        L = np.concatenate([unit_rows(rng.normal(size=(200, 3, 3))), near_one,
                            np.concatenate([ab, plane], axis=1), spread])
        Rt = L[rng.permutation(len(L))]
        T = validate_tensor(rng.normal(size=(len(L), 3, 3, 3)))
        svd = svd_null_lines(T)
        nl = NullLines(left=L, right=Rt, left2=svd.left2, right2=svd.right2, singular=svd.singular)
        got = C.check_algebraic(T, nl=nl).null_lines_rank_two
        s = np.linalg.svd(np.stack([L, Rt], axis=1), compute_uv=False)
        want = s[..., 1] / s[..., 0] > C.HYPOTHESIS_TOL
        assert want.any() and (~want).any()              # both verdicts occur
        np.testing.assert_array_equal(got, want)


    def test_rank_two_near_the_threshold_on_the_svds_null_lines(self, rng):
        """Tensors of 1e-60 (whose slices the cofactors hand on: their lines are the SVD's)
        with exactly rank-2 slices of chosen left null lines, spread by 1e-8 to 1e-4 about
        one direction: the verdicts on the SVD's triples, inside the bounds' undecided band
        too, are s2 > tol s1 of the chosen lines."""
        n = N
        d = unit_rows(rng.normal(size=(n, 1, 3)))
        L = unit_rows(d + np.geomspace(1e-8, 1e-4, n)[:, None, None] * rng.normal(size=(n, 3, 3)))
        Rt = unit_rows(rng.normal(size=(n, 3, 3)))

        def projector(v):
            return np.eye(3) - np.einsum("...i,...j->...ij", v, v)

        T = 1e-60 * np.einsum("bnij,bnjk,bnkl->bnil", projector(L),
                              rng.normal(size=(n, 3, 3, 3)), projector(Rt))
        assert null_lines(T).fallback().size == n
        got = C.check_algebraic(T).null_lines_rank_two
        s = np.linalg.svd(L, compute_uv=False)
        ratio, tol, factor = s[:, 1] / s[:, 0], C.HYPOTHESIS_TOL, 3.0 * np.sqrt(3.0)
        np.testing.assert_array_equal(got[:, 0], ratio > tol)
        assert np.all(got[:, 1])
        assert np.any((ratio > tol) & (ratio < factor * tol))
        assert np.any((ratio <= tol) & (ratio > tol / factor))


class TestConstraintResiduals:
    """constraint_residuals' polynomial families over batches against the spec formulas."""

    @staticmethod
    def _against_the_spec(T):
        """The families of T against the spec's, to 1e-13 of |T|^6; the residuals."""
        got = polynomial_residuals(T)
        want = spec_of_abs(T)
        scale = np.max(np.abs(T), axis=(1, 2, 3))[:, None] ** 6
        np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-15)
        assert np.max(np.abs(got - want) / scale) < 1e-13
        return got

    def test_polynomial_residuals_equal_the_spec_formulas(self, rng):
        T = np.concatenate([tensors(rng, 40), tensors(rng, 40, 1e-3),
                            rng.normal(size=(40, 3, 3, 3))])
        self._against_the_spec(T)

    def test_polynomial_residuals_equal_the_spec_polynomials(self, rng):
        T = trifocal_from_cameras(rng.normal(size=(60, 3, 3, 4))).tensor
        T = np.concatenate([T, validate_tensor(T + 1e-4 * rng.normal(size=T.shape)),
                            rng.normal(size=(41, 3, 3, 3))])
        got = self._against_the_spec(T)
        # an item's numbers whatever the batch it is in (another large batch)
        np.testing.assert_array_equal(got[5:5 + SMALL], polynomial_residuals(T[5:5 + SMALL]))


    def test_both_table_paths_equal_the_spec_polynomials(self, rng):
        """A batch of CHUNK + 60 tensors: a full block and a short one of 60 (the same table
        layout at every block size)."""
        T = tensors(rng, CHUNK + 60, 1e-4)
        T[::5] = validate_tensor(rng.normal(size=T[::5].shape))
        got, want = polynomial_residuals(T), spec_of_abs(T)
        np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-15)


class TestTensorFromCameras:
    def test_tensor_from_cameras_broadcasts(self, rng):
        P = rng.normal(size=(2, SMALL, 3, 4))
        P1 = np.eye(3, 4)                                            # one camera for all
        got = tensor_from_cameras(P1, P[0], P[1])
        want = np.array([tensor_from_cameras(P1, a, b) for a, b in zip(P[0], P[1], strict=True)])
        assert got.shape == (SMALL, 3, 3, 3)
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-14)
        big = rng.normal(size=(3, SMALL, 3, 3, 4))
        got = tensor_from_cameras(big[0], big[1], big[2])
        np.testing.assert_allclose(got.reshape(-1, 3, 3, 3),
                                   tensor_from_cameras(*(b.reshape(-1, 3, 4) for b in big)), atol=0)


class TestTrifocalFromCameras:
    @pytest.mark.parametrize("view", (1, 2, 3))
    def test_three_views_batch_equals_loop(self, rng, view):
        from tests.geometry.helpers import proportional_error

        P = camera_triples(rng, 4 * N)
        batch = trifocal_from_cameras(P, view)
        loop = [trifocal_from_cameras(p, view) for p in P]
        assert batch.views == loop[0].views
        good = ~batch.coincident.any(-1)                  # else epipoles and F are noise
        tensors_one = np.array([x.tensor for x in loop])
        assert np.max(proportional_error(batch.tensor, tensors_one, 3)) < 1e-12
        for key in batch.epipoles:
            want = np.array([x.epipoles[key] for x in loop])
            assert np.max(proportional_error(batch.epipoles[key][good], want[good])) < 1e-11
        for key in batch.fundamentals:
            want = np.array([x.fundamentals[key] for x in loop])
            assert np.max(proportional_error(batch.fundamentals[key][good], want[good], 2)) < 1e-11
        np.testing.assert_array_equal(batch.coincident, [x.coincident for x in loop])
        np.testing.assert_array_equal(batch.collinear, [x.collinear for x in loop])
        assert batch.coincident.any() and batch.collinear.any()
        np.testing.assert_allclose(batch.condition, [x.condition for x in loop], rtol=1e-11)


class TestDecompose:
    @pytest.mark.parametrize("noise", (0.0, 1e-9, 1e-4, 1e-1))
    def test_decompose_batch_equals_loop(self, rng, noise):
        from app.geometry.decompose import decompose
        from tests.geometry.helpers import proportional_error

        T = tensors(rng, N, noise)
        T[9] = rank_one_slice(rng)
        batch = decompose(T)
        loop = [decompose(t) for t in T]
        e21 = np.array([d.e21 for d in loop])
        e31 = np.array([d.e31 for d in loop])
        assert np.max(proportional_error(batch.e21, e21)) < 1e-11
        assert np.max(proportional_error(batch.e31, e31)) < 1e-11
        for f in ("F12", "F13"):
            want = np.array([getattr(d, f) for d in loop])
            assert np.max(proportional_error(getattr(batch, f), want, 2)) < 1e-11
        P = aligned_cameras(batch.cameras, batch.e21, batch.e31, e21, e31)
        np.testing.assert_allclose(P, np.array([d.cameras for d in loop]), rtol=0, atol=1e-10)
        np.testing.assert_allclose(batch.rebuild_error, [d.rebuild_error for d in loop],
                                   rtol=1e-6, atol=1e-12)


class TestEpipolesFromTensor:
    def test_epipoles_and_fundamentals_batch_equal_loop(self, rng):
        from app.geometry.decompose import epipoles_from_tensor, fundamentals_from_tensor
        from tests.geometry.helpers import proportional_error

        T = tensors(rng, N, 1e-6)
        a, b = epipoles_from_tensor(T)
        loop = [epipoles_from_tensor(t) for t in T]
        assert np.max(proportional_error(a, np.array([x[0] for x in loop]))) < 1e-11
        assert np.max(proportional_error(b, np.array([x[1] for x in loop]))) < 1e-11
        F12, F13 = fundamentals_from_tensor(T, a, b)
        for i in range(0, N, 7):
            f12, f13 = fundamentals_from_tensor(T[i], a[i], b[i])
            np.testing.assert_allclose(F12[i], f12, atol=1e-14)
            np.testing.assert_allclose(F13[i], f13, atol=1e-14)

    def test_common_points_fall_back_to_eigh_for_nearly_parallel_lines(self, rng):
        # an item whose three left null lines are within 1e-4 of each other: s2 / s1 of the
        # triple is far below COMMON_SEPARATION, so the block path must hand the item to eigh
        # (two of the lines' intersection would be far from the least-squares point)
        T = tensors(rng, N)
        lines = rng.normal(size=3) + 1e-4 * rng.normal(size=(3, 3))
        lines /= np.linalg.norm(lines, axis=-1, keepdims=True)
        e = rng.normal(size=3)
        for n in range(3):   # T[2, n] of left null line lines[n], right null line through e
            r = np.cross(e, rng.normal(size=3))
            r /= np.linalg.norm(r)
            T[2, n] = ((np.eye(3) - np.outer(lines[n], lines[n])) @ rng.normal(size=(3, 3))
                       @ (np.eye(3) - np.outer(r, r)))
        T[2] /= np.linalg.norm(T[2])
        e21, e31 = epipoles_from_tensor(T)
        ref = svd_null_lines(T)
        assert sign_free(e21[2], eigh_common_point(ref.left[2])) <= 1e-6
        assert sign_free(e31[2], e / np.linalg.norm(e)) <= 1e-12
        assert np.max(sign_free(e21, eigh_common_point(ref.left))) < 1e-6


class TestTransferPoints:
    def test_point_transfer_through_one_tensor_equals_loop(self, rng):
        from app.geometry.camera import project_points
        from app.geometry.transfer import transfer_points

        P = rng.normal(size=(3, 3, 4))
        T = trifocal_from_cameras(P).tensor
        X = rng.normal(size=(N, 4))
        mi = validate_vectors(project_points(P[0], X), "mi")
        mj = validate_vectors(project_points(P[1], X) + 1e-4 * rng.normal(size=(N, 3)), "mj")
        C2 = np.linalg.svd(P[1])[2][-1]
        mi[3] = validate_vectors(project_points(P[0], C2), "e12")   # the epipole: undefined
        mj[4] = np.array([0.6, 0.8, 0.0])                           # a point at infinity
        batch = transfer_points(T, mi, mj)
        loop = [transfer_points(T, a[None], b[None]) for a, b in zip(mi, mj, strict=True)]
        assert batch.codes[3] == 3 and not batch.defined[3]
        np.testing.assert_array_equal(batch.codes, np.concatenate([t.codes for t in loop]))
        cond = np.concatenate([t.conditioning for t in loop])
        ok = batch.defined
        np.testing.assert_allclose(batch.values[ok], np.concatenate([t.values for t in loop])[ok],
                                   atol=1e-15 / np.min(cond[ok]))
        np.testing.assert_allclose(batch.conditioning[ok], cond[ok], rtol=1e-10)
        assert batch.warnings == loop[0].warnings


class TestTransferLines:
    def test_line_transfer_through_one_tensor_equals_loop(self, rng):
        from app.geometry.camera import optical_centre, project_line
        from app.geometry.lines import join
        from app.geometry.transfer import transfer_lines

        P = rng.normal(size=(3, 3, 4))
        T = trifocal_from_cameras(P).tensor
        L = join(rng.normal(size=(N, 4)), rng.normal(size=(N, 4)))
        lj = validate_vectors(project_line(P[1], L), "lj")
        lk = validate_vectors(project_line(P[2], L), "lk")
        # lines through the epipoles e21, e31 (Theorem 1.1a): the transfer vanishes
        C1 = optical_centre(P[0])
        lj[2] = validate_vectors(np.cross(P[1] @ C1, rng.normal(size=3)), "lj")
        lk[2] = validate_vectors(np.cross(P[2] @ C1, rng.normal(size=3)), "lk")
        batch = transfer_lines(T, lj, lk)
        loop = [transfer_lines(T, a[None], b[None]) for a, b in zip(lj, lk, strict=True)]
        assert not batch.defined[2]
        np.testing.assert_array_equal(batch.codes, np.concatenate([t.codes for t in loop]))
        np.testing.assert_allclose(batch.values, np.concatenate([t.values for t in loop]),
                                   atol=1e-12)
        np.testing.assert_allclose(batch.conditioning,
                                   np.concatenate([t.conditioning for t in loop]), rtol=1e-10,
                                   atol=1e-15)


class TestCheckTensors:
    def test_check_tensors_with_distance_reuses_the_null_lines(self, rng):
        from app.geometry import check_tensors

        T = tensors(rng, N, 1e-6)
        batch = check_tensors(T)
        for i in range(0, N, 9):
            one = check_tensors(T[i])
            np.testing.assert_allclose(batch.projection.distance[i], one.projection.distance,
                                       rtol=1e-6, atol=1e-12)
            assert bool(batch.is_trifocal[i]) == bool(one.is_trifocal)


class TestValidateVectors:
    """validate_vectors and validate_tensor over many rows."""

    def test_validation_of_many_vectors_and_tensors_is_the_careful_path_bit_for_bit(self, rng):
        """Over several blocks of CHUNK rows (and a short last one), each divided by its norm:
        the broadcast quotient, bit for bit, in a new array."""
        m = 2 * CHUNK + 17
        for core in ((3,), (3, 3, 3)):
            flat = rng.normal(size=(m,) + core) * np.exp(rng.normal(
                scale=20, size=(m,) + (1,) * len(core)))
            rows = flat.reshape(m, -1)
            want = (rows / np.sqrt(np.einsum("ij,ij->i", rows, rows))[:, None]).reshape(flat.shape)
            got = (validate_vectors(flat, "v") if core == (3,) else validate_tensor(flat))
            np.testing.assert_array_equal(got, want)
            assert not np.shares_memory(got, flat)
