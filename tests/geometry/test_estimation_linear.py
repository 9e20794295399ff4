"""The linear and algebraic estimates (docs/conventions.md §4): exact on noise-free data, the
counting rule, the degenerate configurations by name, invariance to a similarity of one view's
pixels."""

import numpy as np
import pytest

from app.geometry.errors import DegenerateCorrespondencesError, TooFewCorrespondencesError
from app.geometry.estimation import linear as L
from app.geometry.estimation.algebraic import algebraic_solution
from app.geometry.manifold import nearest_trifocal
from app.geometry.trifocal import tensor_from_cameras
from tests.geometry.estimation_scenes import scene
from tests.geometry.helpers import proportional_error


def _estimate(points=None, lines=None, segments=None, algebraic=False):
    c = L.correspondences(points, lines, segments)
    n = L.normalise(c)
    sol = L.linear_solution(c, n)
    if algebraic:
        alg = algebraic_solution(sol.system, sol.tensor)
        return n.nm.tensor_to_pixels(alg.tensor), alg, n
    return n.nm.tensor_to_pixels(sol.tensor), sol, n


def _err(T, truth):
    return float(proportional_error(T.ravel(), truth.ravel()))


class TestLinearSolution:
    @pytest.mark.parametrize("algebraic", [False, True])
    @pytest.mark.parametrize("points, lines, kind", [
        (7, 0, None), (30, 0, None), (0, 13, "lines"), (0, 13, "segments"),
        (5, 3, "lines"), (5, 3, "segments"), (6, 1, "segments"), (2, 9, "lines")])
    def test_noise_free_data_gives_the_true_tensor(self, rng, points, lines, kind, algebraic):
        sc = scene(rng, points, lines)
        T, _, _ = _estimate(sc.points if points else None,
                            sc.lines if kind == "lines" else None,
                            sc.segments if kind == "segments" else None, algebraic=algebraic)
        assert _err(T, sc.tensor) < 1e-9

    def test_lines_and_segments_together(self, rng):
        sc = scene(rng, 3, 8)
        T, _, _ = _estimate(sc.points, sc.lines[:4], sc.segments[4:])
        assert _err(T, sc.tensor) < 1e-9

    def test_algebraic_lies_on_the_manifold_and_linear_does_not_under_noise(self, rng):
        sc = scene(rng, 40, 0, noise=1.0)
        T_lin, _, _ = _estimate(sc.points)
        T_alg, alg, n = _estimate(sc.points, algebraic=True)
        d_lin = float(nearest_trifocal((T_lin / np.linalg.norm(T_lin))[None]).distance[0])
        d_alg = float(nearest_trifocal((T_alg / np.linalg.norm(T_alg))[None]).distance[0])
        assert d_alg < 1e-12 < d_lin
        # its cameras reproduce its tensor, P1 = [I|0]
        P = alg.cameras
        assert np.allclose(P[0], np.eye(3, 4))
        assert proportional_error(tensor_from_cameras(*P).ravel(), alg.tensor.ravel()) < 1e-12
        # it does not increase the algebraic error much over the unconstrained minimum
        c = L.correspondences(sc.points)
        sol = L.linear_solution(c, n)
        lin_err = np.linalg.norm(sol.system @ sol.tensor.ravel())
        assert lin_err <= alg.error < 3 * lin_err

    @pytest.mark.parametrize("algebraic", [False, True])
    def test_a_similarity_of_one_view_transforms_the_answer_as_the_tensor(self, rng, algebraic):
        sc = scene(rng, 25, 0, noise=0.5)
        T, _, _ = _estimate(sc.points, algebraic=algebraic)
        a, s = 0.7, 2.5
        S = np.array([[s * np.cos(a), -s * np.sin(a), 300.0], [s * np.sin(a), s * np.cos(a), -80.0],
                      [0, 0, 1]])
        moved = sc.points.copy()
        h = np.concatenate([moved[:, 1], np.ones((25, 1))], axis=1) @ S.T
        moved[:, 1] = h[:, :2]
        T2, _, _ = _estimate(moved, algebraic=algebraic)
        # view 2's points by S: its lines by S^-T, so T[n] -> S T[n] (l_2 = S^T l'_2)
        expected = np.einsum("ua,nav->nuv", S, T)
        assert _err(T2, expected) < 1e-9

    def test_too_few_correspondences_says_how_many(self, rng):
        sc = scene(rng, 6, 0)
        with pytest.raises(TooFewCorrespondencesError, match="give 24 linear equations") as e:
            _estimate(sc.points)
        assert e.value.given == {"points": 6, "lines": 0, "segments": 0}
        assert e.value.needed == 26
        sc = scene(rng, 0, 12)
        with pytest.raises(TooFewCorrespondencesError, match="12 segment"):
            _estimate(segments=sc.segments)

    def test_repeated_points_are_degenerate(self, rng):
        sc = scene(rng, 6, 0)
        pts = np.concatenate([sc.points, sc.points[:2]])
        with pytest.raises(DegenerateCorrespondencesError, match="repeated points") as e:
            _estimate(pts)
        assert e.value.code == "degenerate_configuration"

    def test_points_on_one_plane_without_lines_are_degenerate(self, rng):
        sc = scene(rng, 20, 0, planar=True)
        with pytest.raises(DegenerateCorrespondencesError,
                           match="one plane and there are no lines"):
            _estimate(sc.points)

    def test_points_on_one_line_are_degenerate(self, rng):
        sc = scene(rng, 0, 0)
        t = np.linspace(0, 1, 12)
        A, B = np.array([-1.0, 0.5, 6, 1]), np.array([1.5, -0.5, 8, 1])
        X = A[None] + t[:, None] * (B - A)[None]
        m = np.einsum("vab,nb->nva", sc.cameras, X)
        with pytest.raises(DegenerateCorrespondencesError, match="on one line in view 1"):
            _estimate(m[..., :2] / m[..., 2:])


class TestCorrespondences:
    def test_invalid_measurements_are_refused(self, rng):
        sc = scene(rng, 8, 2)
        bad = sc.points.copy()
        bad[3, 1, 0] = np.nan
        with pytest.raises(ValueError, match=r"points\[3\] has a non-finite entry"):
            L.correspondences(bad)
        with pytest.raises(ValueError, match=r"shape \(N, 3, 2\)"):
            L.correspondences(sc.points[0])
        seg = sc.segments.copy()
        seg[1, 2, 2:] = seg[1, 2, :2]
        with pytest.raises(ValueError, match=r"segments\[1\]\[2\] has zero length"):
            L.correspondences(segments=seg)
        lines = sc.lines.copy()
        lines[0, 0] = 0
        with pytest.raises(ValueError, match=r"lines\[0\]"):
            L.correspondences(lines=lines)


class TestLineTransferResiduals:
    def test_line_transfer_residuals_vanish_for_true_lines_only(self, rng):
        sc = scene(rng, 7, 5)
        c = L.correspondences(sc.points, sc.lines)
        n = L.normalise(c)
        Tn = n.nm.tensor_to_normalised(sc.tensor)
        assert np.max(L.line_transfer_residuals(Tn, n.lines)) < 1e-10
        wrong = n.lines.copy()
        wrong[:, 0] = wrong[::-1, 0]
        assert np.min(L.line_transfer_residuals(Tn, wrong)[[0, 4]]) > 1e-3
