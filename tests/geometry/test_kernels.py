"""The component-major kernels (app.geometry._kernels) and the large-batch paths built on them
equal the trailing-axis code (np.linalg.svd, the per-item formulas) to rounding.

Large-batch paths start at ``_kernels.SMALL`` items: every test here uses batches at least that
large, and compares with the same items computed one at a time (the small path) or with LAPACK.
"""

from __future__ import annotations

import numpy as np
import pytest

from app.geometry import _constraint_kernels as CK
from app.geometry import _kernels as K
from app.geometry import constraints as C
from app.geometry import decompose as D
from app.geometry.decompose import _null_lines_svd, null_lines
from app.geometry.trifocal import (
    canonical_tensor,
    tensor_from_cameras,
    trifocal_from_cameras,
    validate_tensor,
    validate_vectors,
)
from tests import reference as R
from tests.reference import sign_free

N = 4 * K.SMALL + 5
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


# --- null vectors of 3x3 matrices -----------------------------------------------------------

@pytest.mark.parametrize("noise", NOISES)
def test_nulls_equal_the_svd(rng, noise):
    T = tensors(rng, 500, noise)
    X = K.tensors_block(T, 0, len(T))
    nulls = K.Nulls(K.slices(X))
    s_fast, v2, u2 = nulls.singular_and_second()
    u, s, vt = np.linalg.svd(T)
    ok = nulls.ok.T                                   # (b, n)
    assert ok.mean() > (0.9 if noise <= 1e-5 else 0.0)
    right, left = nulls.right.transpose(2, 1, 0), nulls.left.transpose(2, 1, 0)
    # LAPACK's own error is about eps s1 / (s2 - s3); allow 100 eps times that
    cond = s[..., 0] / (s[..., 1] - s[..., 2])
    tol = 100 * np.finfo(float).eps * cond
    assert np.all(sign_free(right, vt[..., 2, :])[ok] <= tol[ok])
    assert np.all(sign_free(left, u[..., :, 2])[ok] <= tol[ok])
    gap = s[..., 0] / (s[..., 0] - s[..., 1]) + cond
    assert np.all(sign_free(v2.transpose(2, 1, 0), vt[..., 1, :])[ok] <= (100 * 2.3e-16 * gap)[ok])
    assert np.all(sign_free(u2.transpose(2, 1, 0), u[..., :, 1])[ok] <= (100 * 2.3e-16 * gap)[ok])
    err = np.abs(s_fast.transpose(2, 1, 0) - s) / s[..., :1]
    assert np.max(err[ok]) < 1e-13


def test_nulls_on_exactly_rank_two_slices(rng):
    T = exactly_rank_two(rng, 300)
    X = K.tensors_block(T, 0, len(T))
    nulls = K.Nulls(K.slices(X))
    assert np.all(nulls.det == 0) and np.mean(nulls.ok) > 0.95
    # exact null vectors: A v = 0 and u^T A = 0 to rounding
    v, u = nulls.right.transpose(2, 1, 0), nulls.left.transpose(2, 1, 0)
    ok = nulls.ok.T
    assert np.max(np.abs(np.einsum("bnij,bnj->bni", T, v))[ok]) < 1e-13
    assert np.max(np.abs(np.einsum("bnij,bni->bnj", T, u))[ok]) < 1e-13
    _, _, vt = np.linalg.svd(T)
    assert np.max(sign_free(v, vt[..., 2, :])[ok]) < 1e-12


def test_nulls_flag_what_they_cannot_do(rng):
    # s3 ~ s2 (a random matrix), s2 << s1 (nearly rank 1), rank 1, zero, and rank 2: only the
    # last is served by the cofactors
    A = np.empty((5, 3, 3))
    A[0] = rng.normal(size=(3, 3))
    A[1] = np.outer(rng.normal(size=3), rng.normal(size=3)) + 1e-6 * rng.normal(size=(3, 3))
    A[2] = np.outer(rng.normal(size=3), rng.normal(size=3))
    A[3] = 0.0
    A[4] = np.outer(rng.normal(size=3), rng.normal(size=3)) + np.outer(rng.normal(size=3),
                                                                      rng.normal(size=3))
    nulls = K.Nulls(np.moveaxis(A, 0, -1))
    assert nulls.ok.tolist() == [False, False, False, False, True]


def test_cofactors_are_the_adjugate_transposed(rng):
    A = rng.normal(size=(3, 3, 50))
    cof = K.cofactors(A)
    for b in range(50):
        a = A[..., b]
        np.testing.assert_allclose(a @ cof[..., b].T, np.linalg.det(a) * np.eye(3), atol=1e-12)


# --- null_lines: the batch path against the per-item SVD ------------------------------------

@pytest.mark.parametrize("noise", NOISES)
def test_null_lines_batch_equals_svd(rng, noise):
    T = tensors(rng, N, noise)
    fast, ref = null_lines(T), _null_lines_svd(T)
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


def test_null_lines_fall_back_for_rank_one_and_random_slices(rng):
    T = tensors(rng, N)
    T[3] = rank_one_slice(rng)
    T[7] = validate_tensor(rng.normal(size=(3, 3, 3)))
    fast, ref = null_lines(T), _null_lines_svd(T)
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
def test_null_lines_of_a_tiny_slice_stay_unit(rng, scale):
    # a unit tensor whose slice 1 is tiny: its null lines are still unit vectors, the SVD's
    # (the cofactors' half steps underflowed below |T[n]| ~ 1e-37 and gave zero lines)
    T = tensors(rng, N)
    T[5, 1] *= scale
    T = validate_tensor(T)
    fast, ref = null_lines(T), _null_lines_svd(T)
    np.testing.assert_allclose(np.linalg.norm(fast.left[5], axis=-1), 1.0, atol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(fast.right[5], axis=-1), 1.0, atol=1e-15)
    assert np.max(sign_free(fast.left[5], ref.left[5])) < 1e-11
    assert np.max(sign_free(fast.right[5], ref.right[5])) < 1e-11


def test_null_lines_keep_leading_dimensions(rng):
    T = tensors(rng, 6 * K.SMALL).reshape(2, 3, K.SMALL, 3, 3, 3)
    nl, flat = null_lines(T), null_lines(T.reshape(-1, 3, 3, 3))
    assert nl.left.shape == (2, 3, K.SMALL, 3, 3) and nl.rank_one.shape == (2, 3, K.SMALL, 3)
    np.testing.assert_array_equal(nl.left.reshape(-1, 3, 3), flat.left)
    np.testing.assert_array_equal(nl.singular.reshape(-1, 3, 3), flat.singular)


def test_null_lines_across_blocks(rng, monkeypatch):
    monkeypatch.setattr(K, "CHUNK", 32)
    T = tensors(rng, 100, 1e-6)
    T[40] = rank_one_slice(rng)
    fast, ref = null_lines(T), _null_lines_svd(T)
    assert np.max(sign_free(fast.left, ref.left)) < 1e-11
    assert np.max(sign_free(fast.right2, ref.right2)) < 1e-9
    assert np.array_equal(fast.rank_one, ref.rank_one)


@pytest.mark.parametrize("chunk", [32, 40])
def test_residuals_across_blocks(rng, monkeypatch, chunk):
    """Blocks of ``chunk`` items (the last one short): the residuals and maxima of the block
    path are the one-tensor path's."""
    monkeypatch.setattr(K, "CHUNK", chunk)
    T = tensors(rng, 100, 1e-6)
    T[40] = rank_one_slice(rng)
    batch = C.check_algebraic(T)
    alone = C.constraint_residuals(T)
    for i, one in enumerate(loop_check(T)):
        for f in C.FAMILIES:
            np.testing.assert_allclose(batch.residuals[f][i], one.residuals[f], rtol=1e-10,
                                       atol=1e-13)
            np.testing.assert_allclose(alone[f][i], one.residuals[f], rtol=1e-10, atol=1e-13)
            np.testing.assert_allclose(batch.max[f][i], one.max[f], rtol=1e-10, atol=1e-13)


# --- the algebraic check --------------------------------------------------------------------

def loop_check(T: np.ndarray, tol: float = C.DEFAULT_TOLERANCE) -> list[C.AlgebraicCheck]:
    return [C.check_algebraic(t, tol) for t in T]


@pytest.mark.parametrize("noise", (0.0, 1e-9, 1e-5, 1e-2, 1.0))
def test_check_batch_equals_loop(rng, noise):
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


def test_check_verdicts_equal_the_loop_near_the_tolerance(rng):
    T = tensors(rng, N, 1e-5)
    tol = float(np.median(C.check_algebraic(T).max["vertical"]))
    batch = C.check_algebraic(T, tol)
    for i, one in enumerate(loop_check(T, tol)):
        for f in C.FAMILIES:
            if abs(float(batch.max[f][i]) - tol) > 1e-12 * tol:
                assert bool(batch.satisfied[f][i]) == bool(one.satisfied[f])


def test_polynomial_residuals_equal_the_spec_formulas(rng):
    T = np.concatenate([tensors(rng, 40), tensors(rng, 40, 1e-3), rng.normal(size=(40, 3, 3, 3))])
    X = K.tensors_block(T, 0, len(T))
    got = CK.polynomial_residuals(X, K.slice_cofactors(X)).T
    want = np.concatenate([R.rank_residuals(T), R.vertical_residuals(T), R.row_residuals(T),
                           R.column_residuals(T), R.extended_rank_residuals(T)], axis=-1)
    scale = np.max(np.abs(T), axis=(1, 2, 3))[:, None] ** 6
    np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-15)
    assert np.max(np.abs(got - want) / scale) < 1e-13


def test_null_lines_rank_two_near_the_threshold(rng):
    # three unit lines through one point, spread by about `angle` around a common direction
    n = N
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    angle = np.geomspace(1e-8, 1e-4, n)
    lines = d[:, None, :] + angle[:, None, None] * rng.normal(size=(n, 3, 3))
    lines /= np.linalg.norm(lines, axis=-1, keepdims=True)
    L = np.moveaxis(lines, 0, -1).transpose(1, 0, 2)          # [component, n, b]
    yes, no = CK.lines_rank_two(L, C.HYPOTHESIS_TOL)
    s = np.linalg.svd(lines, compute_uv=False)
    truth = s[:, 1] / s[:, 0] > C.HYPOTHESIS_TOL
    assert not np.any(yes & no)
    assert np.all(truth[yes]) and not np.any(truth[no])
    assert 0 < np.sum(~(yes | no)) < n / 2      # an undecided band, for the SVD


def test_check_of_random_tensors_falls_back_and_agrees(rng):
    T = validate_tensor(rng.normal(size=(N, 3, 3, 3)))
    batch = C.check_algebraic(T)
    for i, one in enumerate(loop_check(T)):
        np.testing.assert_allclose(batch.residuals["epipolar"][i], one.residuals["epipolar"],
                                   rtol=1e-9, atol=1e-14)
        assert np.array_equal(batch.null_lines_rank_two[i], one.null_lines_rank_two)


# --- construction ---------------------------------------------------------------------------

def test_tensor_from_cameras_broadcasts(rng):
    P = rng.normal(size=(2, K.SMALL, 3, 4))
    P1 = np.eye(3, 4)                                            # one camera for all
    got = tensor_from_cameras(P1, P[0], P[1])
    want = np.array([tensor_from_cameras(P1, a, b) for a, b in zip(P[0], P[1], strict=True)])
    assert got.shape == (K.SMALL, 3, 3, 3)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-14)
    big = rng.normal(size=(3, K.SMALL, 3, 3, 4))
    got = tensor_from_cameras(big[0], big[1], big[2])
    np.testing.assert_allclose(got.reshape(-1, 3, 3, 3),
                               tensor_from_cameras(*(b.reshape(-1, 3, 4) for b in big)), atol=0)


# --- decomposition --------------------------------------------------------------------------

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


@pytest.mark.parametrize("noise", (0.0, 1e-9, 1e-4, 1e-1))
def test_decompose_batch_equals_loop(rng, noise):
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


def test_epipoles_and_fundamentals_batch_equal_loop(rng):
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


def test_common_points_fall_back_to_eigh_for_nearly_parallel_lines(rng):
    # three null lines within 1e-4 of each other: s2 / s1 of the triple is far below
    # COMMON_SEPARATION, so the block path must hand the item to eigh
    L = np.moveaxis(rng.normal(size=(5, 3, 3)), 0, -1)           # [component, n, b]
    L[:, 1, 2] = L[:, 0, 2] + 1e-4 * rng.normal(size=3)
    L[:, 2, 2] = L[:, 0, 2] + 1e-4 * rng.normal(size=3)
    L /= np.linalg.norm(L, axis=0)
    _, _, ok = K.common_points(L, L)
    assert not ok[0, 2] and not ok[1, 2]


# --- transfers through one tensor -----------------------------------------------------------

def test_point_transfer_through_one_tensor_equals_loop(rng):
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


def test_line_transfer_through_one_tensor_equals_loop(rng):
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


# --- three views from cameras ---------------------------------------------------------------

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


@pytest.mark.parametrize("view", (1, 2, 3))
def test_three_views_batch_equals_loop(rng, view):
    from tests.geometry.helpers import proportional_error

    P = camera_triples(rng, 4 * N)
    batch = trifocal_from_cameras(P, view)
    loop = [trifocal_from_cameras(p, view) for p in P]
    assert batch.views == loop[0].views
    good = ~batch.coincident.any(-1)                  # else epipoles and F are noise
    assert np.max(proportional_error(batch.tensor, np.array([x.tensor for x in loop]), 3)) < 1e-12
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


# --- null lines computed on first use -------------------------------------------------------

def test_null_lines_pending_then_fused_equal_plain(rng):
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
    svd = _null_lines_svd(T[:3])
    copy = NullLines(left=svd.left, right=svd.right, left2=svd.left2, right2=svd.right2,
                     singular=svd.singular, rank_one=svd.rank_one)
    np.testing.assert_array_equal(copy.rank_one, svd.rank_one)
    assert np.array_equal(copy.slice_rank_two(1e-6),
                          svd.singular[..., 1] > 1e-6 * svd.singular[..., 0])


def test_check_tensors_with_distance_reuses_the_null_lines(rng):
    from app.geometry import check_tensors

    T = tensors(rng, N, 1e-6)
    batch = check_tensors(T)
    for i in range(0, N, 9):
        one = check_tensors(T[i])
        np.testing.assert_allclose(batch.projection.distance[i], one.projection.distance,
                                   rtol=1e-6, atol=1e-12)
        assert bool(batch.is_trifocal[i]) == bool(one.is_trifocal)


def test_svd_lines_reuse_the_fallback_svd_and_equal_lapack(rng, monkeypatch):
    """The items the trailing-axis code redoes get the null lines of ``_null_lines_svd``, bit
    for bit, without a second SVD for the items the block path already gave to it (the
    random tensors here), and with one over only the others."""
    T = np.concatenate([trifocal_from_cameras(rng.normal(size=(40, 3, 3, 4))).tensor,
                        rng.normal(size=(30, 3, 3, 3))])[rng.permutation(70)]
    nl = null_lines(T)
    fallback = nl.fallback()
    assert fallback.size >= 30
    others = np.setdiff1d(np.arange(70), fallback)[:5]
    calls = []
    svd = D._svd

    def counted(a):
        calls.append(a.shape[0])
        return svd(a)

    for items, lapack in ((fallback, []), (fallback[::3], []),
                          (np.union1d(fallback[:7], others), [others.size])):
        want = _null_lines_svd(T[items])
        monkeypatch.setattr(D, "_svd", counted)
        got = nl.svd_lines(T, items)
        monkeypatch.undo()
        assert calls == lapack
        calls.clear()
        for field in ("left", "right", "left2", "right2", "singular", "rank_one"):
            np.testing.assert_array_equal(getattr(got, field), getattr(want, field))
    # another array (here a copy): nothing is reused, whatever its values
    other = T.copy()
    other[fallback[0]] += 1.0
    monkeypatch.setattr(D, "_svd", counted)
    got = nl.svd_lines(other, fallback)
    monkeypatch.undo()
    assert calls == [fallback.size]
    np.testing.assert_array_equal(got.left, _null_lines_svd(other[fallback]).left)


def test_rank_two_of_null_line_triples_equals_the_singular_values(rng):
    """constraints._rank_two decides by cheap bounds where they are certain and by the SVD
    elsewhere: the same verdicts as s2 > HYPOTHESIS_TOL s1 from np.linalg.svd, on triples of
    rank 3 and 2 and on near-rank-1 triples around the tolerance."""
    from app.geometry.decompose import NullLines

    def unit_rows(x):
        return x / np.linalg.norm(x, axis=-1, keepdims=True)

    base = unit_rows(rng.normal(size=(400, 1, 3)))
    eps = 10.0 ** rng.uniform(-9, -3, size=(400, 1, 1))
    near_one = unit_rows(base + eps * rng.normal(size=(400, 3, 3)))
    ab = unit_rows(rng.normal(size=(200, 2, 3)))
    plane = unit_rows(ab[:, :1] * rng.normal(size=(200, 1, 1)) + ab[:, 1:] * rng.normal(
        size=(200, 1, 1)))
    L = np.concatenate([unit_rows(rng.normal(size=(200, 3, 3))), near_one,
                        np.concatenate([ab, plane], axis=1)])
    R = L[rng.permutation(len(L))]
    nl = NullLines(left=L, right=R)
    want = C._ratios(nl).T > C.HYPOTHESIS_TOL
    assert want.any() and (~want).any()              # both verdicts occur
    yes, no = CK.lines_rank_two(L.transpose(2, 1, 0), C.HYPOTHESIS_TOL)
    assert np.any(yes) and np.any(no) and np.any(~(yes | no))   # bounds, and the SVD too
    np.testing.assert_array_equal(C._rank_two(nl), want)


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
