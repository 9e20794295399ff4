"""MSAC over minimal samples: deterministic for a seed, finds the inliers, says when it cannot,
stops when its confidence is reached; the first-order reprojection error it scores with; and
the robust estimate, the fit of the inliers it reports."""

import importlib.util
import math
import time
from pathlib import Path

import numpy as np
import pytest

from app.geometry.errors import DeadlineExceeded, NoConsensusError
from app.geometry.estimation import estimate_trifocal
from app.geometry.estimation import linear as L
from app.geometry.estimation.robust import (
    FIRST_BATCH,
    RobustOptions,
    point_errors,
    robust_inliers,
    sample_tensors,
)
from tests.geometry.estimation_scenes import scene
from tests.geometry.helpers import proportional_error


def _with_outliers(rng, n, fraction, noise=0.3):
    sc = scene(rng, n, 0, noise=noise)
    out = rng.random(n) < fraction
    sc.points[out] += rng.uniform(-150, 150, size=(int(out.sum()), 3, 2))
    return sc, out


def _canonical(P):
    H = np.vstack([P[0], np.linalg.svd(P[0])[2][-1]])
    return P @ np.linalg.inv(H)


def _model_house():
    """Model-House (0, 1, 2) of the shared real data (../shared/data), or skip."""
    root = Path(__file__).resolve().parents[2]
    found = [p for p in (root.parent / "shared" / "data", Path("/work/shared/data"))
             if (p / "load.py").is_file()]
    if not found:
        pytest.skip("the shared real data (../shared/data) is not beside the repository")
    spec = importlib.util.spec_from_file_location("shared_load", found[0] / "load.py")
    assert spec is not None and spec.loader is not None
    load = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(load)
    return load.load_triplet("Model-House", (0, 1, 2), root=str(found[0]))


class TestPointErrors:
    def test_zero_on_exact_points_and_tracks_the_noise(self, rng):
        sc = scene(rng, 200, 0)
        c = L.correspondences(sc.points)
        n = L.normalise(c)
        Pn = n.nm.cameras_to_normalised(_canonical(sc.cameras))[None]
        assert np.max(point_errors(Pn, n.points[..., :2], n.nm.scale)) < 1e-9
        # with noise sigma per coordinate, the optimal error's mean square is sigma^2 (6 - 3) / 3
        noisy = sc.points + 0.5 * rng.normal(size=sc.points.shape)
        m = n.nm.points(noisy)
        e = point_errors(Pn, m, n.nm.scale)[0]
        assert 0.8 * 0.5 < np.sqrt(np.mean(e ** 2)) < 1.2 * 0.5


class TestSampleTensors:
    def test_they_are_the_null_vectors_of_minimal_systems(self, rng):
        sc = scene(rng, 7, 0)
        n = L.normalise(L.correspondences(sc.points))
        A = L.point_rows(n.points).reshape(1, 28, 27)
        t = sample_tensors(np.repeat(A, 3, axis=0))
        Tn = n.nm.tensor_to_normalised(sc.tensor)
        # one step of inverse iteration with the ridge: within ridge / sigma_25^2 of the truth,
        # enough for a hypothesis (the refit on the inliers solves the full system)
        assert np.max(proportional_error(t, Tn.reshape(1, 27))) < 1e-5
        other = scene(rng, 7, 0)
        assert np.min(proportional_error(t, other.tensor.reshape(1, 27))) > 1e-2


class TestRobustInliers:
    def test_same_seed_same_answer_and_the_inliers_are_found(self, rng):
        sc, out = _with_outliers(rng, 300, 0.4)
        c = L.correspondences(sc.points)
        n = L.normalise(c)
        a = robust_inliers(c, n, RobustOptions(threshold=1.5, seed=5))
        b = robust_inliers(c, n, RobustOptions(threshold=1.5, seed=5))
        assert np.array_equal(a.point_inliers, b.point_inliers) and a.samples == b.samples
        recall = (a.point_inliers & ~out).sum() / (~out).sum()
        precision = (a.point_inliers & ~out).sum() / a.point_inliers.sum()
        assert recall > 0.97 and precision > 0.99

    @pytest.mark.parametrize("fraction", [0.3, 0.45])
    def test_it_stops_at_the_samples_its_confidence_asks_for(self, rng, fraction):
        # not a whole further batch: at most the count that 99.9% confidence needs at the
        # inlier ratio found (at least the first batch), and far fewer than max_iterations
        sc, _ = _with_outliers(rng, 200, fraction)
        c = L.correspondences(sc.points)
        found = robust_inliers(c, L.normalise(c), RobustOptions(threshold=1.5, seed=2))
        w = found.point_inliers.mean()
        needed = math.ceil(math.log(1 - 0.999) / math.log1p(-w ** 7))
        assert found.samples <= max(FIRST_BATCH, needed)
        more = robust_inliers(c, L.normalise(c), RobustOptions(threshold=1.5, seed=2,
                                                                confidence=0.999999))
        assert more.samples > found.samples

    def test_no_consensus_when_nothing_agrees(self, rng):
        pts = rng.uniform(0, 1000, size=(40, 3, 2))
        c = L.correspondences(pts)
        with pytest.raises(NoConsensusError, match="fewer than a minimal set"):
            robust_inliers(c, L.normalise(c), RobustOptions(threshold=0.01, max_iterations=300))


class TestRobustOptions:
    def test_options_are_checked(self):
        with pytest.raises(ValueError, match="threshold"):
            RobustOptions(threshold=0)
        with pytest.raises(ValueError, match="confidence"):
            RobustOptions(confidence=1.0)
        with pytest.raises(ValueError, match="max_iterations"):
            RobustOptions(max_iterations=0)


class TestEstimateTrifocalRobust:
    def test_lines_alone_are_sampled_and_their_outliers_found(self, rng):
        sc = scene(rng, 0, 40, noise=0.2)
        sc.segments[:5, 2] += rng.uniform(60, 100, size=(5, 4))
        # the sampler ranks segments by their lines' transfer (loosely); they are classified
        # by the distances of their end points to the reprojected optimal lines
        r = estimate_trifocal(segments=sc.segments, method="algebraic",
                              robust=RobustOptions(threshold=2.0))
        assert not r.line_inliers[:5].any() and r.line_inliers[5:].mean() > 0.9
        assert r.distance < 1e-12

    def test_a_segment_moved_along_the_epipolar_lines_is_not_absorbed(self):
        # Model-House's segment 0 is nearly horizontal, as the epipolar lines are: moved 30 px
        # across its direction in view 3 it passes the loose transfer test, and a fit that
        # takes it in bends to it (its residual 0.09 px, the RMS of the rest 0.13 -> 0.31 px);
        # with the cameras of the other correspondences its residual is 7 px
        _, points, segments = _model_house()
        chosen = points[np.random.default_rng(3).choice(len(points), 24, replace=False)]
        chosen[:4, 2] += [45.0, -35.0]           # moved in view 3: no longer triplets
        segments = segments[:8].copy()
        segments[0, 2] += [0.0, 30.0, 0.0, 30.0]
        got = estimate_trifocal(chosen, segments=segments,
                                robust=RobustOptions(threshold=2.0, seed=1))
        assert not got.point_inliers[:4].any() and got.point_inliers[4:].all()
        assert not got.line_inliers[0] and got.line_inliers[1:].all()
        assert got.line_residuals[0] > 2.0
        clean = estimate_trifocal(chosen[4:], segments=segments[1:])
        assert got.rms == pytest.approx(clean.rms, rel=1e-6)

    @pytest.mark.parametrize("seed", [1, 4])
    def test_segments_beside_points_on_a_plane_are_kept(self, seed):
        # points on a plane do not fix the cameras: the segments are not judged by the
        # cameras of the points alone (which would throw most genuine ones out)
        sc = scene(np.random.default_rng(seed), 30, 20, noise=0.3, planar=True)
        sc.segments[:3, 2] += 40.0
        got = estimate_trifocal(sc.points, segments=sc.segments,
                                robust=RobustOptions(threshold=1.5, seed=0))
        assert got.point_inliers.all()
        assert not got.line_inliers[:3].any() and got.line_inliers[3:].all()

    def test_a_passed_deadline_stops_the_sampler_and_the_optimiser(self, rng):
        sc = scene(rng, 50, 0, noise=0.5)
        past = time.monotonic() - 1.0
        for kw in ({"method": "algebraic"}, {"method": "linear", "robust": RobustOptions()}):
            with pytest.raises(DeadlineExceeded):
                estimate_trifocal(sc.points, deadline=past, **kw)

    @pytest.mark.parametrize("seed", [3, 4])
    def test_the_answer_is_the_fit_of_the_inliers_it_reports(self, seed):
        # a threshold near the noise puts many genuine points at the boundary, so the set moves
        # after a refit: the cameras returned must still be the fit of the set reported
        rng = np.random.default_rng(seed)
        sc, _ = _with_outliers(rng, 200, 0.3, noise=0.6)
        got = estimate_trifocal(sc.points, robust=RobustOptions(threshold=1.0, seed=seed))
        refit = estimate_trifocal(sc.points[got.point_inliers])
        assert got.rms == pytest.approx(refit.rms, rel=1e-9)
        assert np.max(proportional_error(got.tensor, refit.tensor)) < 1e-7
