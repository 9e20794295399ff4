"""One camera (section 3): centre, rays, line projection, optical ray, back-projection."""

import numpy as np
import pytest

from app.geometry import RankDeficientCameraError, analyze_camera
from app.geometry import camera as cam
from app.geometry.lines import inner, join
from tests.geometry.helpers import assert_proportional
from tests.reference import meet_line_plane, optical_ray


@pytest.fixture
def P(rng):
    return rng.normal(size=(20, 3, 4))


class TestOpticalCentre:
    def test_centre_is_the_null_vector(self, P):
        C = cam.optical_centre(P)
        np.testing.assert_allclose(np.einsum("nij,nj->ni", P, C), 0, atol=1e-12)


class TestProjectionRays:
    def test_projection_rays_pass_through_the_centre(self, P, rng):
        C = cam.optical_centre(P)
        rays = cam.projection_rays(P)
        # a line through C meets any plane in a point; the point C lies on every ray: the
        # ray's matrix applied to any plane gives a point on the ray, and C lies on the join
        # of two such points -- simpler: [ray | join(C, X)] = 0 for any X (coplanar lines).
        X = rng.normal(size=(20, 4))
        for n in range(3):
            np.testing.assert_allclose(inner(rays[:, n], join(C, X)), 0, atol=1e-10)


class TestProjectLine:
    def test_line_projection_matches_cross_product_of_projected_points(self, P, rng):
        M1, M2 = rng.normal(size=(2, 20, 4))
        got = cam.project_line(P, join(M1, M2))
        expected = np.cross(cam.project_points(P, M1), cam.project_points(P, M2))
        np.testing.assert_allclose(got, expected, rtol=1e-10, atol=1e-12)


class TestProjectPoints:
    def test_optical_ray_contains_centre_and_space_point(self, P, rng):
        M = rng.normal(size=(20, 4))
        m = cam.project_points(P, M)
        ray = optical_ray(P, m)
        assert_proportional(ray, join(cam.optical_centre(P), M))


class TestBackprojectLine:
    def test_backprojected_plane_contains_the_centre_and_the_line(self, P, rng):
        M1, M2 = rng.normal(size=(2, 20, 4))
        line = np.cross(cam.project_points(P, M1), cam.project_points(P, M2))
        plane = cam.backproject_line(P, line)
        for X in (cam.optical_centre(P), M1, M2):
            dots = (np.sum(plane * X, -1)
                    / (np.linalg.norm(plane, axis=-1) * np.linalg.norm(X, axis=-1)))
            np.testing.assert_allclose(dots, 0, atol=1e-10)


class TestFocalPlane:
    def test_focal_plane_points_project_to_infinity(self, P, rng):
        theta = cam.focal_plane(P)
        L = join(rng.normal(size=(20, 4)), rng.normal(size=(20, 4)))
        X = meet_line_plane(L, theta)  # a point of the focal plane
        np.testing.assert_allclose(cam.project_points(P, X)[:, 2], 0, atol=1e-10)


class TestIsAffine:
    def test_affine_camera_detected(self):
        affine = np.array([[1.0, 2, 3, 4], [0, 1, 5, 2], [0, 0, 0, 7]])
        assert cam.is_affine(affine)
        assert not cam.is_affine(affine + np.array([[0, 0, 0, 0], [0, 0, 0, 0],
                                                    [1e-3, 0, 0, 0]]))


class TestAnalyzeCamera:
    def test_rank_deficient_camera_is_refused_by_name(self):
        P = np.array([[1.0, 0, 0, 0], [0, 1, 0, 0], [1, 1, 0, 0]])
        with pytest.raises(RankDeficientCameraError, match="rank < 3"):
            analyze_camera(P)
        batch = np.stack([np.eye(3, 4), P])
        with pytest.raises(RankDeficientCameraError, match=r"camera\[1\]"):
            cam.validate_cameras(batch)

    @pytest.mark.parametrize("scale", [1e-150, 1e150, 2.0**-1000, 1e300])
    def test_extreme_magnitudes_give_the_same_normalised_results(self, rng, scale):
        P = rng.normal(size=(3, 4))
        ref, big = analyze_camera(P), analyze_camera(P * scale)
        for field in ("center", "planes", "rays", "line_projection"):
            np.testing.assert_allclose(getattr(big, field), getattr(ref, field), rtol=1e-12,
                                       atol=1e-14)


class TestLineProjectionMatrix:
    def test_batch_equals_loop(self, P):
        rays = cam.line_projection_matrix(P)
        for n in range(len(P)):
            np.testing.assert_array_equal(rays[n], cam.line_projection_matrix(P[n]))
