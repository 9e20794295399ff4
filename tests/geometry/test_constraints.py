"""The 42 constraints (docs/conventions.md §2), Theorems 4 and 5 with their hypotheses, and
invariances."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from app.geometry import check_tensors
from app.geometry.constraints import FAMILY_SIZES, UNORDERED, constraint_residuals
from app.geometry.decompose import null_lines
from app.geometry.trifocal import trifocal_from_cameras
from tests.reference import extended_rank_residuals, q_expression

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


def test_family_sizes_add_up_to_42(rng):
    res = constraint_residuals(genuine(rng))
    assert {k: v.shape[-1] for k, v in res.items()} == FAMILY_SIZES
    assert sum(FAMILY_SIZES.values()) == 42


def test_all_42_vanish_on_tensors_of_random_cameras(rng):
    res = constraint_residuals(genuine(rng, 200))
    for family, r in res.items():
        assert np.max(r) < 1e-12, family


def test_none_vanish_on_random_tensors(rng):
    res = constraint_residuals(unit(rng.normal(size=(200, 3, 3, 3))))
    for family, r in res.items():
        # every random tensor violates every family clearly
        assert np.min(np.max(r, axis=-1)) > 1e-5, family


def test_degree_six_families_follow_the_spec_definitions(rng):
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


def test_vertical_check_value_of_the_paper():
    e = np.eye(3)
    assert q_expression(e[0], e[1], e[2], np.ones(3)) == pytest.approx(-2.0)


def test_transcribed_prop27_fails_the_extended_rank_constraints():
    coeffs = extended_rank_residuals(TRANSCRIBED_PROP27)
    # order: cubes, then l1^2 l2, l1^2 l3, l2^2 l1, l2^2 l3, l3^2 l1, l3^2 l2, l1 l2 l3
    assert coeffs[3] == pytest.approx(2.0)
    assert coeffs[9] == pytest.approx(2.0)


def test_extended_rank_coefficients_equal_the_cubic(rng):
    T = rng.normal(size=(3, 3, 3))
    c = extended_rank_residuals(T)
    monomials = [(3, 0, 0), (0, 3, 0), (0, 0, 3), (2, 1, 0), (2, 0, 1), (1, 2, 0), (0, 2, 1),
                 (1, 0, 2), (0, 1, 2), (1, 1, 1)]
    for _ in range(5):
        lam = rng.normal(size=3)
        direct = np.linalg.det(np.einsum("n,nuv->uv", lam, T))
        poly = sum(ci * np.prod(lam ** np.array(m)) for ci, m in zip(c, monomials, strict=True))
        assert direct == pytest.approx(poly, rel=1e-10)


def test_corrected_prop27_is_reported_not_trifocal_because_epipolar_fails():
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


def test_equations_without_hypotheses_are_not_certified(rng):
    # Remark 1: a genuine tensor with a rank-1 slice satisfies the equations, but the
    # theorems' proofs assume rank 2: report it, and let the distance decide.
    from app.geometry.trifocal import canonical_tensor
    X, Y = rng.normal(size=(2, 3, 3))
    e21, e31 = rng.normal(size=(2, 3))
    X[:, 1] = e21
    r = check_tensors(canonical_tensor(X, e21, Y, e31))
    assert bool(r.algebraic.theorem4.satisfied) and not bool(r.algebraic.theorem4.hypotheses_hold)
    assert not bool(r.algebraic.theorem4.certified)
    assert "does not certify" in r.theorem_detail(4)
    assert bool(r.is_trifocal)


def test_genuine_tensor_verdicts(rng):
    r = check_tensors(genuine(rng))
    assert bool(r.algebraic.theorem4.certified) and bool(r.algebraic.theorem5.certified)
    assert bool(r.is_trifocal)
    assert "hypotheses hold" in r.theorem_detail(4)


def verdicts(T):
    r = check_tensors(T)
    return (bool(r.is_trifocal), {k: bool(v) for k, v in r.algebraic.satisfied.items()},
            bool(r.algebraic.theorem4.certified), bool(r.algebraic.theorem5.certified))


seeds = st.integers(min_value=0, max_value=2**32 - 1)
scales = st.one_of(st.floats(min_value=1e-200, max_value=1e200),
                   st.floats(min_value=-1e200, max_value=-1e-200))


@settings(max_examples=25, deadline=None)
@given(seed=seeds, s=scales, trifocal=st.booleans())
def test_scale_leaves_residuals_and_verdicts_unchanged(seed, s, trifocal):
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
def test_world_change_leaves_the_tensor_unchanged(seed):
    rng = np.random.default_rng(seed)
    P = rng.normal(size=(3, 3, 4))
    H = rng.normal(size=(4, 4)) + 2 * np.eye(4)
    T, TH = trifocal_from_cameras(P).tensor, trifocal_from_cameras(P @ H).tensor
    c = np.sum(T * TH)
    np.testing.assert_allclose(TH, np.sign(c) * T, atol=1e-9)
    assert verdicts(T) == verdicts(TH)


def well_conditioned_homography(rng):
    """A homography with singular values in [0.5, 2]: the tolerance of a verdict is relative,
    so a nearly singular change of coordinates could move a residual across it."""
    q1, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    q2, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return q1 @ np.diag(rng.uniform(0.5, 2.0, size=3)) @ q2


def transform(T, Hi, Hj, Hk):
    """Covariant change of image coordinates: l' = H^-T l in each view."""
    return np.einsum("nm,mab,ua,vb->nuv", np.linalg.inv(Hi).T, T, Hj, Hk)


@settings(max_examples=20, deadline=None)
@given(seed=seeds, trifocal=st.booleans())
def test_image_homographies_leave_verdicts_unchanged(seed, trifocal):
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
def test_permuting_views_j_and_k(seed, trifocal):
    rng = np.random.default_rng(seed)
    T = genuine(rng) if trifocal else rng.normal(size=(3, 3, 3))
    swapped = -np.swapaxes(T, -1, -2)
    a, b = check_tensors(T), check_tensors(swapped)
    # transposition is orthogonal: the distance is exactly invariant
    assert b.projection.distance == pytest.approx(a.projection.distance, rel=1e-7, abs=1e-13)
    assert verdicts(T) == verdicts(swapped)


def test_tensors_of_every_view_are_trifocal(rng):
    P = rng.normal(size=(5, 3, 3, 4))
    for view in (1, 2, 3):
        r = check_tensors(trifocal_from_cameras(P, view).tensor)
        assert np.all(r.is_trifocal)


def test_batched_theorem_details_equal_one_by_one(rng):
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
