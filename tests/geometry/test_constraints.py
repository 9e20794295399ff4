"""The 42 constraints (docs/conventions.md §2), Theorems 4 and 5 with their hypotheses, and
invariances."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from app.geometry import check_tensors
from app.geometry import constraints as C
from app.geometry.constraints import FAMILY_SIZES, UNORDERED, constraint_residuals
from app.geometry.decompose import (
    NullLines,
    epipoles_from_null_lines,
    epipoles_from_tensor,
    null_lines,
)
from app.geometry.trifocal import trifocal_from_cameras
from tests import reference as R
from tests.geometry.helpers import first_batched_size
from tests.geometry.scenes import special, tensors
from tests.reference import (
    eigh_common_point,
    extended_rank_residuals,
    q_expression,
    svd_null_lines,
)

# the large-batch paths run from this many items (app.geometry._arrays.SMALL)
SMALL = first_batched_size()

CORRECTED_PROP27 = np.array([[[0, 0, 0], [1, 1, 0], [1, 0, 1]],
                             [[-1, -1, 0], [0, 0, 0], [0, 1, 0]],
                             [[1, 0, 1], [0, 1, 0], [0, 0, 0]]], dtype=float)
TRANSCRIBED_PROP27 = np.array([[[0, 0, 0], [1, -1, 0], [1, 0, 1]],
                               [[-1, -1, 0], [0, 0, 0], [0, 1, 0]],
                               [[1, 0, 1], [0, -1, 0], [0, 0, 0]]], dtype=float)


def unit(T):
    return T / np.linalg.norm(T.reshape(T.shape[:-3] + (-1,)), axis=-1)[..., None, None, None]


def genuine(rng, n=()):
    shape = (n,) if isinstance(n, int) else n
    return trifocal_from_cameras(rng.normal(size=shape + (3, 3, 4))).tensor


def verdicts(T):
    r = check_tensors(T)
    return (bool(r.is_trifocal), {k: bool(v) for k, v in r.algebraic.satisfied.items()},
            bool(r.algebraic.theorem4.certified), bool(r.algebraic.theorem5.certified))


seeds = st.integers(min_value=0, max_value=2**32 - 1)
scales = st.one_of(st.floats(min_value=1e-200, max_value=1e200),
                   st.floats(min_value=-1e200, max_value=-1e-200))


def well_conditioned_homography(rng):
    """A homography with singular values in [0.5, 2]: the tolerance of a verdict is relative,
    so a nearly singular change of coordinates could move a residual across it."""
    q1, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    q2, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return q1 @ np.diag(rng.uniform(0.5, 2.0, size=3)) @ q2


def transform(T, Hi, Hj, Hk):
    """Covariant change of image coordinates: l' = H^-T l in each view."""
    return np.einsum("nm,mab,ua,vb->nuv", np.linalg.inv(Hi).T, T, Hj, Hk)


NOISES = (0.0, 1e-12, 1e-9, 1e-6, 1e-3, 1e-1)


SHAPES = ((), (1,), (2,), (7,), (2, 3), (SMALL - 1,))


EPS = float(np.finfo(float).eps)


def reference_residuals(T: np.ndarray) -> dict[str, np.ndarray]:
    """The 42 residuals by the trailing-axis formulas of docs/conventions.md §2."""
    return R.all_residuals(T, svd_null_lines(T))


def assert_residuals_equal(got: dict[str, np.ndarray], want: dict[str, np.ndarray]) -> None:
    for f in C.FAMILIES:
        assert got[f].shape == want[f].shape, f
        # unit tensors: the residuals are at most of order one, so 1e-15 absolute is rounding;
        # the epipolar ones carry the null lines' error (LAPACK's in the reference, the
        # closed-form SVD's of SMALL tensors or more in the service: eps times the slice's
        # condition, up to about 1e-14 at noise 1e-3)
        atol = 1e-13 if f == "epipolar" else 1e-15
        np.testing.assert_allclose(got[f], want[f], rtol=1e-12, atol=atol, err_msg=f)


def reference_check(T: np.ndarray, tol: float) -> dict[str, object]:
    nl = svd_null_lines(T)
    res = reference_residuals(T)
    mx = {f: np.max(v, axis=-1) for f, v in res.items()}
    ok = {f: v <= tol for f, v in mx.items()}
    s = np.linalg.svd(np.stack([nl.left, nl.right], axis=-3), compute_uv=False)
    lines_two = s[..., 1] / np.where(s[..., 0] == 0, 1.0, s[..., 0]) > C.HYPOTHESIS_TOL
    slices_two = nl.singular[..., 1] > C.HYPOTHESIS_TOL * nl.singular[..., 0]
    hyp = slices_two.all(-1) & lines_two.all(-1)
    eq4 = ok["rank"] & ok["epipolar"] & ok["vertical"]
    eq5 = ok["extended_rank"] & ok["epipolar"]
    return {"max": mx, "ok": ok, "lines_two": lines_two, "slices_two": slices_two,
            "theorem4": (eq4, hyp, eq4 & hyp), "theorem5": (eq5, hyp, eq5 & hyp)}


def assert_check_equal(check: C.AlgebraicCheck, ref: dict[str, object]) -> None:
    for f in C.FAMILIES:
        np.testing.assert_allclose(check.max[f], ref["max"][f], rtol=1e-12, atol=1e-15)
        np.testing.assert_array_equal(check.satisfied[f], ref["ok"][f])
    np.testing.assert_array_equal(check.null_lines_rank_two, ref["lines_two"])
    np.testing.assert_array_equal(check.slice_rank_two, ref["slices_two"])
    for name in ("theorem4", "theorem5"):
        thm = getattr(check, name)
        for got, want in zip((thm.satisfied, thm.hypotheses_hold, thm.certified), ref[name],
                             strict=True):
            np.testing.assert_array_equal(got, want)


def unit_rows(a: np.ndarray) -> np.ndarray:
    return a / np.linalg.norm(a, axis=-1, keepdims=True)


def reference_epipoles(T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    nl = svd_null_lines(T)
    return eigh_common_point(nl.left), eigh_common_point(nl.right)


def assert_same_points(got: np.ndarray, want: np.ndarray, lines: np.ndarray) -> None:
    """Unit points on the triples of lines ``lines`` (..., 3, 3), equal to rounding up to
    sign where the triple fixes its point (s3 / s2 <= 1e-2); elsewhere (Prop. 27's lines of
    the identity) any smallest eigenvector of sum l l^T will do, and got must be one."""
    got, want = got.reshape(-1, 3), want.reshape(-1, 3)
    M = np.einsum("kni,knj->kij", lines.reshape(-1, 3, 3), lines.reshape(-1, 3, 3))
    lam = np.linalg.eigvalsh(M)
    fixed = lam[:, 0] <= 1e-4 * lam[:, 1]             # (s3 / s2)^2
    np.testing.assert_allclose(np.linalg.norm(got, axis=-1), 1.0, rtol=0, atol=4 * EPS)
    np.testing.assert_allclose(np.einsum("ki,kij,kj->k", got, M, got), lam[:, 0], rtol=0,
                               atol=16 * EPS)
    err = np.minimum(np.linalg.norm(got - want, axis=-1), np.linalg.norm(got + want, axis=-1))
    assert np.all(err[fixed] <= 1e-12)


class TestConstraintResiduals:
    """The 42 residuals against the spec formulas of tests/reference.py, small and large batches."""

    def test_family_sizes_add_up_to_42(self, rng):
        res = constraint_residuals(genuine(rng))
        assert {k: v.shape[-1] for k, v in res.items()} == FAMILY_SIZES
        assert sum(FAMILY_SIZES.values()) == 42

    def test_all_42_vanish_on_tensors_of_random_cameras(self, rng):
        res = constraint_residuals(genuine(rng, 200))
        for family, r in res.items():
            assert np.max(r) < 1e-12, family

    def test_none_vanish_on_random_tensors(self, rng):
        res = constraint_residuals(unit(rng.normal(size=(200, 3, 3, 3))))
        for family, r in res.items():
            # every random tensor violates every family clearly
            assert np.min(np.max(r, axis=-1)) > 1e-5, family

    def test_degree_six_families_follow_the_spec_definitions(self, rng):
        T = rng.normal(size=(3, 3, 3))
        T /= np.linalg.norm(T)
        vertical = [q_expression(T[:, k2, k3], T[:, l2, k3], T[:, k2, l3], T[:, l2, l3])
                    for k2, l2 in UNORDERED for k3, l3 in UNORDERED]
        row = [q_expression(T[k1, :, k3], T[l1, :, k3], T[k1, :, l3], T[l1, :, l3])
               for k1, l1 in UNORDERED for k3, l3 in UNORDERED]
        column = [q_expression(T[k1, k2, :], T[l1, k2, :], T[k1, l2, :], T[l1, l2, :])
                  for k1, l1 in UNORDERED for k2, l2 in UNORDERED]
        got = constraint_residuals(T)
        np.testing.assert_allclose(got["vertical"], np.abs(vertical), rtol=1e-12)
        np.testing.assert_allclose(got["row"], np.abs(row), rtol=1e-12)
        np.testing.assert_allclose(got["column"], np.abs(column), rtol=1e-12)

    @pytest.mark.parametrize("noise", NOISES)
    @pytest.mark.parametrize("shape", SHAPES)
    def test_small_residuals_equal_the_spec_formulas(self, rng, shape, noise):
        T = tensors(rng, shape, noise)
        assert_residuals_equal(C.constraint_residuals(T), reference_residuals(T))

    def test_small_residuals_of_special_tensors(self, rng):
        T = special(rng)
        assert null_lines(T).rank_one[:3].any(axis=-1).all()
        assert_residuals_equal(C.constraint_residuals(T), reference_residuals(T))
        for t in T:
            assert_residuals_equal(C.constraint_residuals(t), reference_residuals(t))

    def test_large_batch_residuals_alone_equal_the_reference_and_the_check(self, rng):
        # constraint_residuals over a large batch skips the maxima and rank-2 tests: its
        # residuals must still be the formulas of docs/conventions.md, special tensors (rank-1
        # slices, SVD fallbacks) included, and the same numbers as the full check's
        T = np.concatenate([tensors(rng, (40,), noise) for noise in NOISES] + [special(rng)] * 5)
        assert len(T) >= SMALL and null_lines(T).rank_one.any()
        got, want = C.constraint_residuals(T), reference_residuals(T)
        for f in C.FAMILIES:     # the block path's tolerance (the null lines: cofactors vs SVD)
            np.testing.assert_allclose(got[f], want[f], rtol=1e-10, atol=1e-13, err_msg=f)
        full = C.check_algebraic(T).residuals
        for f in C.FAMILIES:
            np.testing.assert_array_equal(got[f], full[f])


class TestQExpression:
    """tests/reference.py's vertical expression against the paper's value."""

    def test_vertical_check_value_of_the_paper(self):
        e = np.eye(3)
        assert q_expression(e[0], e[1], e[2], np.ones(3)) == pytest.approx(-2.0)


class TestExtendedRankResiduals:
    """tests/reference.py's extended-rank coefficients against Prop. 27 and the cubic."""

    def test_transcribed_prop27_fails_the_extended_rank_constraints(self):
        coeffs = extended_rank_residuals(TRANSCRIBED_PROP27)
        # order: cubes, then l1^2 l2, l1^2 l3, l2^2 l1, l2^2 l3, l3^2 l1, l3^2 l2, l1 l2 l3
        assert coeffs[3] == pytest.approx(2.0)
        assert coeffs[9] == pytest.approx(2.0)

    def test_extended_rank_coefficients_equal_the_cubic(self, rng):
        T = rng.normal(size=(3, 3, 3))
        c = extended_rank_residuals(T)
        monomials = [(3, 0, 0), (0, 3, 0), (0, 0, 3), (2, 1, 0), (2, 0, 1), (1, 2, 0), (0, 2, 1),
                     (1, 0, 2), (0, 1, 2), (1, 1, 1)]
        for _ in range(5):
            lam = rng.normal(size=3)
            direct = np.linalg.det(np.einsum("n,nuv->uv", lam, T))
            poly = sum(ci * np.prod(lam ** np.array(m)) for ci, m in zip(c, monomials, strict=True))
            assert direct == pytest.approx(poly, rel=1e-10)


class TestCheckTensors:
    """Verdicts of check_tensors, and their invariance under scale, world and image changes."""

    def test_corrected_prop27_is_reported_not_trifocal_because_epipolar_fails(self):
        r = check_tensors(CORRECTED_PROP27)
        a = r.algebraic
        assert a.max["extended_rank"] < 1e-15 and a.max["vertical"] < 1e-15
        assert np.all(a.slice_rank_two)
        np.testing.assert_allclose(np.abs(null_lines(unit(CORRECTED_PROP27)).left), np.eye(3),
                                   atol=1e-12)
        assert a.max["epipolar"] == pytest.approx(1.0)
        assert not bool(a.theorem4.satisfied) and not bool(a.theorem5.satisfied)
        assert not bool(r.is_trifocal)
        assert r.projection.distance > 1e-2
        assert "epipolar" in r.theorem_detail(5) and "not satisfied" in r.theorem_detail(5)

    def test_equations_without_hypotheses_are_not_certified(self, rng):
        # Remark 1: a genuine tensor with a rank-1 slice satisfies the equations, but the
        # theorems' proofs assume rank 2: report it, and let the distance decide.
        from app.geometry.trifocal import canonical_tensor
        X, Y = rng.normal(size=(2, 3, 3))
        e21, e31 = rng.normal(size=(2, 3))
        X[:, 1] = e21
        r = check_tensors(canonical_tensor(X, e21, Y, e31))
        thm = r.algebraic.theorem4
        assert bool(thm.satisfied) and not bool(thm.hypotheses_hold)
        assert not bool(r.algebraic.theorem4.certified)
        assert "does not certify" in r.theorem_detail(4)
        assert bool(r.is_trifocal)

    def test_genuine_tensor_verdicts(self, rng):
        r = check_tensors(genuine(rng))
        assert bool(r.algebraic.theorem4.certified) and bool(r.algebraic.theorem5.certified)
        assert bool(r.is_trifocal)
        assert "hypotheses hold" in r.theorem_detail(4)

    @settings(max_examples=25, deadline=None)
    @given(seed=seeds, s=scales, trifocal=st.booleans())
    def test_scale_leaves_residuals_and_verdicts_unchanged(self, seed, s, trifocal):
        rng = np.random.default_rng(seed)
        T = genuine(rng) if trifocal else rng.normal(size=(3, 3, 3))
        a, b = check_tensors(T), check_tensors(s * T)
        for fam in a.algebraic.residuals:
            np.testing.assert_allclose(b.algebraic.residuals[fam], a.algebraic.residuals[fam],
                                       rtol=1e-9, atol=1e-13)
        assert b.projection.distance == pytest.approx(a.projection.distance, rel=1e-8, abs=1e-13)
        assert verdicts(T) == verdicts(s * T)

    @settings(max_examples=20, deadline=None)
    @given(seed=seeds)
    def test_world_change_leaves_the_tensor_unchanged(self, seed):
        rng = np.random.default_rng(seed)
        P = rng.normal(size=(3, 3, 4))
        H = rng.normal(size=(4, 4)) + 2 * np.eye(4)
        T, TH = trifocal_from_cameras(P).tensor, trifocal_from_cameras(P @ H).tensor
        c = np.sum(T * TH)
        np.testing.assert_allclose(TH, np.sign(c) * T, atol=1e-9)
        assert verdicts(T) == verdicts(TH)

    @settings(max_examples=20, deadline=None)
    @given(seed=seeds, trifocal=st.booleans())
    def test_image_homographies_leave_verdicts_unchanged(self, seed, trifocal):
        rng = np.random.default_rng(seed)
        Hs = [well_conditioned_homography(rng) for _ in range(3)]
        P = rng.normal(size=(3, 3, 4))
        T = trifocal_from_cameras(P).tensor if trifocal else rng.normal(size=(3, 3, 3))
        T2 = transform(T, *Hs)
        if trifocal:  # the transformed tensor is the tensor of the transformed cameras
            T3 = trifocal_from_cameras(np.stack([H @ p for H, p in zip(Hs, P, strict=True)])).tensor
            c = np.sum(unit(T2) * T3)
            np.testing.assert_allclose(unit(T2), np.sign(c) * T3, atol=1e-9)
        assert verdicts(T) == verdicts(T2)

    @settings(max_examples=20, deadline=None)
    @given(seed=seeds, trifocal=st.booleans())
    def test_permuting_views_j_and_k(self, seed, trifocal):
        rng = np.random.default_rng(seed)
        T = genuine(rng) if trifocal else rng.normal(size=(3, 3, 3))
        swapped = -np.swapaxes(T, -1, -2)
        a, b = check_tensors(T), check_tensors(swapped)
        # transposition is orthogonal: the distance is exactly invariant
        assert b.projection.distance == pytest.approx(a.projection.distance, rel=1e-7, abs=1e-13)
        assert verdicts(T) == verdicts(swapped)

    def test_tensors_of_every_view_are_trifocal(self, rng):
        P = rng.normal(size=(5, 3, 3, 4))
        for view in (1, 2, 3):
            r = check_tensors(trifocal_from_cameras(P, view).tensor)
            assert np.all(r.is_trifocal)


class TestCheckAlgebraic:
    """check_algebraic on small batches against the reference and one tensor at a time."""

    @pytest.mark.parametrize("noise", NOISES)
    def test_small_check_equals_the_reference(self, rng, noise):
        T = np.concatenate([tensors(rng, (5,), noise), special(rng)])
        for tol in (1e-8, 1e-4):
            assert_check_equal(C.check_algebraic(T, tol), reference_check(T, tol))
            for t in T:
                assert_check_equal(C.check_algebraic(t, tol), reference_check(t, tol))

    def test_one_tensor_gives_numpy_scalars_as_before(self, rng):
        check = C.check_algebraic(tensors(rng, (), 1e-6))
        for f in C.FAMILIES:
            assert type(check.max[f]) is np.float64
            assert type(check.satisfied[f]) is np.bool_
            assert check.residuals[f].shape == (C.FAMILY_SIZES[f],)
        assert check.slice_rank_two.shape == (3,) and check.null_lines_rank_two.shape == (2,)
        assert check.theorem4.hypotheses_hold.shape == ()

    def test_small_batch_equals_loop(self, rng):
        T = np.concatenate([tensors(rng, (8,), 1e-7), special(rng)]).reshape(2, 7, 3, 3, 3)
        batch = C.check_algebraic(T)
        for idx in np.ndindex(2, 7):
            one = C.check_algebraic(T[idx])
            for f in C.FAMILIES:
                # one tensor alone reads its null lines on Python floats (_nulls_one), the batch
                # by SVD: to rounding, as the block path (test_kernels.test_check_batch_equals_loop)
                np.testing.assert_allclose(batch.residuals[f][idx], one.residuals[f], rtol=1e-12,
                                           atol=1e-13)
                assert bool(batch.satisfied[f][idx]) == bool(one.satisfied[f])
            np.testing.assert_array_equal(batch.null_lines_rank_two[idx], one.null_lines_rank_two)
            assert C.theorem_detail(batch, 4, idx) == C.theorem_detail(one, 4)

    def test_empty_batch(self, rng):
        check = C.check_algebraic(np.zeros((0, 3, 3, 3)))
        assert check.residuals["column"].shape == (0, 9) and check.max["rank"].shape == (0,)
        assert check.null_lines_rank_two.shape == (0, 2)

    def test_null_lines_rank_two_near_the_threshold_on_the_small_path(self, rng):
        # triples of unit lines spread by `angle` about one direction: certain verdicts from the
        # bounds, the undecided band from the SVD, always the SVD's verdict
        n = SMALL - 1
        T = tensors(rng, (n,), 1e-6)
        svd = svd_null_lines(T)
        d = unit_rows(rng.normal(size=(n, 1, 3)))
        angle = np.geomspace(1e-8, 1e-4, n)[:, None, None]
        left = unit_rows(d + angle * rng.normal(size=(n, 3, 3)))
        nl = NullLines(left=left, right=svd.right, left2=svd.left2, right2=svd.right2,
                       singular=svd.singular, rank_one=svd.rank_one)
        got = C.check_algebraic(T, nl=nl).null_lines_rank_two
        s = np.linalg.svd(left, compute_uv=False)
        np.testing.assert_array_equal(got[:, 0], s[:, 1] / s[:, 0] > C.HYPOTHESIS_TOL)
        assert got[:, 0].any() and not got[:, 0].all()
        # some items in the band where the cheap bounds on s2 / s1 (within 3 sqrt(3) of it, see
        # _constraint_kernels.rank_two_bounds) cannot decide, on both sides: those take the SVD
        ratio, tol, factor = s[:, 1] / s[:, 0], C.HYPOTHESIS_TOL, 3.0 * np.sqrt(3.0)
        assert np.any((ratio > tol) & (ratio < factor * tol))
        assert np.any((ratio <= tol) & (ratio > tol / factor))


class TestEpipolesFromTensor:
    @pytest.mark.parametrize("shape", SHAPES)
    def test_epipoles_of_small_batches_equal_the_eigh_of_each_side(self, rng, shape):
        # one tensor alone is read on Python floats (_nulls_one) where the block path's criteria
        # hold, a batch of a few by eigh of null lines from LAPACK (or from the closed-form SVD
        # of SMALL tensors or more): the points of LAPACK's null lines to rounding (not bit for
        # bit: the service's eigh takes both sides in one stacked call)
        def check(t: np.ndarray, got: tuple[np.ndarray, ...], want: tuple[np.ndarray, ...]) -> None:
            nl = svd_null_lines(t)
            for g, w, lines in zip(got, want, (nl.left, nl.right), strict=True):
                assert g.shape == w.shape
                assert_same_points(g, w, lines)

        for noise in (0.0, 1e-6, 1e-1):
            T = tensors(rng, shape, noise)
            check(T, epipoles_from_tensor(T), reference_epipoles(T))
        T = special(rng)[3:]                                    # no rank-1 slice
        for t in [T, *T]:
            check(t, epipoles_from_null_lines(t, null_lines(t)), reference_epipoles(t))


class TestTheoremSummaries:
    def test_theorem_summaries_of_one_tensor_are_theorem_detail(self, rng):
        T = np.concatenate([tensors(rng, (3,), 0.0), tensors(rng, (2,), 1e-6), special(rng)])
        for tol in (1e-9, 1e-3):
            for t in T:
                check = C.check_algebraic(t, tol)
                summaries = C.theorem_summaries(check)
                assert len(summaries) == 2
                for got, (number, thm) in zip(summaries, ((4, check.theorem4),
                                                          (5, check.theorem5)), strict=True):
                    want = (bool(thm.satisfied), bool(thm.hypotheses_hold), bool(thm.certified),
                            C.theorem_detail(check, number))
                    assert got == want
                    assert all(type(x) is bool for x in got[:3])


class TestTheoremDetails:
    """theorem_details and theorem_detail against one by one and the plain wording."""

    def test_batched_theorem_details_equal_one_by_one(self, rng):
        from app.geometry.constraints import check_algebraic, theorem_detail, theorem_details
        from app.geometry.trifocal import canonical_tensor
        X, Y = rng.normal(size=(2, 3, 3))
        e21, e31 = rng.normal(size=(2, 3))
        X[:, 1] = e21                                   # rank-1 slice: hypotheses fail
        T = np.concatenate([genuine(rng, 3), unit(rng.normal(size=(3, 3, 3, 3))),
                            unit(canonical_tensor(X, e21, Y, e31))[None], CORRECTED_PROP27[None]])
        check = check_algebraic(unit(T))
        for number in (4, 5):
            assert theorem_details(check, number) == [theorem_detail(check, number, (i,))
                                                      for i in range(len(T))]

    def test_theorem_details_say_what_fails_and_why(self, rng):
        T = np.concatenate([tensors(rng, (3,), 0.0), special(rng)])
        check = C.check_algebraic(T)
        # the cases reach the branches: genuine tensors, failing families, slices of rank 1
        assert check.theorem4.certified.any() and not check.theorem4.satisfied.all()
        assert not check.slice_rank_two.all()
        for number in (4, 5):
            fams = C.THEOREM_FAMILIES[number]
            thm = check.theorem4 if number == 4 else check.theorem5
            for i in range(len(T)):
                text = C.theorem_detail(check, number, (i,))
                names = " + ".join(f.replace("_", " ") for f in fams)
                assert text.startswith(f"Theorem {number} ({names}): "), text
                failing = [f for f in fams if not check.satisfied[f][i]]
                if failing:
                    assert "not satisfied; failing: " in text, text
                    for f in failing:
                        assert f"{f.replace('_', ' ')} (max " in text, (f, text)
                else:
                    assert "all equations hold within" in text, text
                slices = [n for n, ok in enumerate(check.slice_rank_two[i]) if not ok]
                sides = [side for side, ok in zip(("left", "right"),
                                                  check.null_lines_rank_two[i], strict=True)
                         if not ok]
                for n in slices:
                    assert f"T[{n}]" in text, (n, text)
                for side in sides:
                    assert f"{side}" in text and "null lines of rank below 2" in text, text
                if slices or sides:
                    assert "hypotheses fail (" in text, text
                    assert text.endswith("does not certify this tensor") == bool(
                        thm.satisfied[i]), text
                else:
                    assert text.endswith(": trifocal") == bool(thm.satisfied[i]), text
