"""Two cameras (section 4): eq. 15, Prop. 14, Prop. 15, and the compatibility of eq. 17."""

import numpy as np
import pytest

from app.geometry import DegenerateConfigurationError, two_views
from app.geometry.camera import optical_centre, project_points
from app.geometry.two_view import (
    compatibility_residuals,
    fundamental_from_cameras,
)
from tests.geometry.helpers import assert_proportional
from tests.reference import epipoles_from_cameras, is_affine_form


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
