"""Two cameras (section 4): eq. 15, Prop. 14, Prop. 15, and the compatibility of eq. 17."""

import numpy as np
import pytest

from app.geometry import (
    DegenerateConfigurationError,
    InvalidInputError,
    RankDeficientCameraError,
    two_views,
)
from app.geometry.camera import optical_centre, project_points
from app.geometry.two_view import (
    camera_pairs,
    compatibility_residuals,
    fundamental_from_cameras,
)
from tests.geometry.helpers import (
    assert_close,
    assert_lists_fail_as_arrays,
    assert_lists_read_as_arrays,
    assert_proportional,
    lapack_singular_values,
    straddling_rank_tol,
)
from tests.geometry.scenes import krt
from tests.reference import epipoles_from_cameras, is_affine_form, reference_two_views


def test_epipolar_constraint_holds_for_corresponding_points(rng):
    P1, P2 = rng.normal(size=(2, 30, 3, 4))
    M = rng.normal(size=(30, 4))
    F = fundamental_from_cameras(P1, P2)
    m1, m2 = project_points(P1, M), project_points(P2, M)
    r = np.einsum("ni,nij,nj->n", m2, F, m1)
    scale = np.linalg.norm(F, axis=(1, 2)) * np.linalg.norm(m1, axis=1) * np.linalg.norm(m2, axis=1)
    assert np.max(np.abs(r) / scale) < 1e-12
    # and fails for points that do not correspond
    m2_wrong = project_points(P2, rng.normal(size=(30, 4)))
    r = np.einsum("ni,nij,nj->n", m2_wrong, F, m1)
    assert np.min(np.abs(r) / scale) > 1e-8


def test_epipoles_are_null_vectors_and_images_of_centres(rng):
    P1, P2 = rng.normal(size=(2, 30, 3, 4))
    F = fundamental_from_cameras(P1, P2)
    e12, e21 = epipoles_from_cameras(P1, P2)
    rel = np.linalg.norm(F, axis=(1, 2))[:, None]
    np.testing.assert_allclose(np.einsum("nij,nj->ni", F, e12) / rel
                               / np.linalg.norm(e12, axis=1)[:, None], 0, atol=1e-12)
    np.testing.assert_allclose(np.einsum("nji,nj->ni", F, e21) / rel
                               / np.linalg.norm(e21, axis=1)[:, None], 0, atol=1e-12)
    assert_proportional(e12, project_points(P1, optical_centre(P2)))
    assert_proportional(e21, project_points(P2, optical_centre(P1)))


def test_matches_brute_force_determinants(rng):
    P, Pp = rng.normal(size=(2, 3, 4))
    pairs = [(1, 2), (2, 0), (0, 1)]
    F = np.array([[np.linalg.det(np.stack([P[pairs[b][0]], P[pairs[b][1]], Pp[pairs[a][0]],
                                           Pp[pairs[a][1]]])) for b in range(3)]
                  for a in range(3)])
    np.testing.assert_allclose(fundamental_from_cameras(P, Pp), F, rtol=1e-10, atol=1e-12)


def test_prop15_affine_cameras(rng):
    P1, P2 = rng.normal(size=(2, 3, 4))
    P1[2], P2[2] = [0, 0, 0, 1], [0, 0, 0, 2]
    assert is_affine_form(fundamental_from_cameras(P1, P2))
    assert not is_affine_form(fundamental_from_cameras(*rng.normal(size=(2, 3, 4))))
    assert "Prop. 15" in " ".join(two_views(np.stack([P1, P2])).diagnostics.warnings)


def test_coincident_centres_make_f_vanish_and_are_refused(rng):
    P1 = rng.normal(size=(3, 4))
    H = rng.normal(size=(3, 3))
    P2 = H @ P1                       # same centre, another image plane
    F = fundamental_from_cameras(P1, P2)
    assert np.linalg.norm(F) <= 1e-12 * np.linalg.norm(P1) ** 2 * np.linalg.norm(P2) ** 2
    with pytest.raises(DegenerateConfigurationError, match="coincide") as info:
        two_views(np.stack([P1, P2]))
    assert info.value.code == "coincident_centres"


def test_eq17_holds_for_fundamentals_of_three_cameras_and_not_for_random(rng):
    P = rng.normal(size=(10, 3, 3, 4))
    F12 = fundamental_from_cameras(P[:, 0], P[:, 1])
    F23 = fundamental_from_cameras(P[:, 1], P[:, 2])
    F31 = fundamental_from_cameras(P[:, 2], P[:, 0])
    assert np.max(compatibility_residuals(F12, F23, F31)) < 1e-12
    # three F's of three *different* triples are each valid but not compatible
    G23 = fundamental_from_cameras(*rng.normal(size=(2, 10, 3, 4)))
    assert np.min(np.max(compatibility_residuals(F12, G23, F31), axis=-1)) > 1e-6


# --- camera_pairs and two_views -----------------------------------------------------------

def _pairs(seed, n):
    rng = np.random.default_rng(seed)
    out = [rng.normal(size=(2, 3, 4)) for _ in range(n)]
    out += [rng.normal(size=(2, 3, 4)) * 10.0 ** rng.integers(-120, 120) for _ in range(n)]
    affine = rng.normal(size=(2, 3, 4))
    affine[:, 2, :3] = 0.0
    out.append(affine)
    out.append(np.stack([krt(rng, 1e3), rng.normal(size=(3, 4))]))     # LAPACK's values
    return out


def _same_pair(a, b, n=None):
    def at(x):
        return x if n is None else x[n]
    for field in ("F", "epipoles", "coincident", "singular", "affine"):
        np.testing.assert_array_equal(getattr(a, field), at(getattr(b, field)))


class TestCameraPairs:
    @pytest.mark.parametrize("seed", range(3))
    def test_equals_the_reference(self, seed):
        for P in _pairs(seed, 20):
            for given in (P, P.tolist()):
                got, ref = camera_pairs(given), reference_two_views(P)
                assert_close(got.F, ref["F"])
                assert_close(got.epipoles[0], ref["e12"])
                assert_close(got.epipoles[1], ref["e21"])
                assert_close(got.singular[:, 0] / got.singular[:, 2], ref["condition"])
                np.testing.assert_allclose(got.singular, lapack_singular_values(P), rtol=1e-12,
                                           atol=0)
                assert bool(got.coincident) == bool(ref["coincident"])
                assert got.affine.tolist() == ref["affine"].tolist()
            _same_pair(camera_pairs(P.tolist()), camera_pairs(P))

    @pytest.mark.parametrize("m", [2, 23, 24, 25, 4097])
    def test_batch_equals_loop_bit_for_bit(self, rng, m):
        P = rng.normal(size=(m, 2, 3, 4)) * 10.0 ** rng.uniform(-100, 100, size=(m, 2, 1, 1))
        P[0, 0] = krt(rng, 1e3)
        P[1, 1, 2, :3] = 0.0                                    # an affine camera
        batch = camera_pairs(P)
        for n in sorted({0, 1, m // 2, m - 1}):
            _same_pair(camera_pairs(P[n]), batch, n)
        assert batch.affine[1].tolist() == [False, True]
        got = camera_pairs(P.reshape((1, m, 2, 3, 4)))
        assert got.F.shape == (1, m, 3, 3) and got.singular.shape == (1, m, 2, 3)

    def test_an_identity_holds(self, rng):
        P = rng.normal(size=(2, 3, 4))
        r = two_views(P.tolist())
        X = rng.normal(size=4)
        m1, m2 = P[0] @ X, P[1] @ X
        assert abs(m2 @ r.F @ m1) <= 1e-12 * np.linalg.norm(m1) * np.linalg.norm(m2)
        assert np.linalg.norm(r.F @ r.e12) <= 1e-12 and np.linalg.norm(r.F.T @ r.e21) <= 1e-12

    def test_the_rank_decision_is_lapacks(self, rng):
        outcomes = set()
        for P, at, s, deficient in straddling_rank_tol(rng, 2, 60):
            outcomes.add(deficient)
            for cams in (P.tolist(), P, np.stack([P] * 30)):
                if deficient:
                    with pytest.raises(RankDeficientCameraError):
                        camera_pairs(cams)
                else:
                    got = camera_pairs(cams).singular.reshape(-1, 2, 3)[0, at]
                    np.testing.assert_array_equal(got, s)      # LAPACK's there, bit for bit
        assert outcomes == {False, True}

    def test_errors(self, rng):
        P = rng.normal(size=(2, 3, 4))
        coincident = P.copy()
        coincident[1] = rng.normal(size=(3, 3)) @ P[0]          # same centre
        for cams in (coincident.tolist(), coincident):
            with pytest.raises(DegenerateConfigurationError) as err:
                two_views(cams)
            assert err.value.code == "coincident_centres"
        flat = P.copy()
        flat[1, 2] = flat[1, 0] + flat[1, 1]                      # rank 2
        assert isinstance(assert_lists_fail_as_arrays(two_views, flat), RankDeficientCameraError)
        zero = P.copy()
        zero[0] = 0.0
        assert_lists_fail_as_arrays(two_views, zero)
        with pytest.raises(InvalidInputError):
            two_views([[[float("inf")] * 4] * 3] * 2)
        big = rng.normal(size=(40, 2, 3, 4))
        big[17, 1, 2] = big[17, 1, 0] + big[17, 1, 1]
        with pytest.raises(RankDeficientCameraError) as err:
            camera_pairs(big)
        assert err.value.index == (17, 1)

    @pytest.mark.parametrize("bad", [
        "not a list", [[[1.0] * 4] * 3], [[[1.0] * 4] * 3] * 3, [[[1.0] * 3] * 3] * 2,
        [[[1] * 4] * 3] * 2, [[[float("nan")] + [1.0] * 3] * 3] * 2, [[[True] * 4] * 3] * 2,
    ])
    def test_lists_are_read_as_arrays(self, bad):
        assert_lists_read_as_arrays(camera_pairs, bad, _same_pair)

    def test_two_views_reports_the_condition_numbers_and_affinity(self, rng):
        for P in _pairs(7, 10):
            a, b = two_views(P.tolist()), two_views(P)
            np.testing.assert_array_equal(a.F, b.F)
            assert a.diagnostics.warnings == b.diagnostics.warnings
            assert a.diagnostics.condition == b.diagnostics.condition
            s = lapack_singular_values(P)
            assert a.diagnostics.condition == pytest.approx(
                {"camera_1": s[0, 0] / s[0, 2], "camera_2": s[1, 0] / s[1, 2]}, rel=1e-12)
        affine = _pairs(7, 0)[-2]
        assert two_views(affine.tolist()).diagnostics.warnings       # the affine case is seen
