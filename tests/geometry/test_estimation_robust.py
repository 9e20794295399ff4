"""MSAC over minimal samples: deterministic for a seed, finds the inliers, says when it cannot;
and the first-order reprojection error it scores with."""

import numpy as np
import pytest

from app.geometry.errors import NoConsensusError
from app.geometry.estimation import estimate_trifocal
from app.geometry.estimation import linear as L
from app.geometry.estimation.robust import (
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


def test_first_order_error_is_zero_on_exact_points_and_tracks_the_noise(rng):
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


def test_sample_tensors_are_the_null_vectors_of_minimal_systems(rng):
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


def test_same_seed_same_answer_and_the_inliers_are_found(rng):
    sc, out = _with_outliers(rng, 300, 0.4)
    c = L.correspondences(sc.points)
    n = L.normalise(c)
    a = robust_inliers(c, n, RobustOptions(threshold=1.5, seed=5))
    b = robust_inliers(c, n, RobustOptions(threshold=1.5, seed=5))
    assert np.array_equal(a.point_inliers, b.point_inliers) and a.samples == b.samples
    recall = (a.point_inliers & ~out).sum() / (~out).sum()
    precision = (a.point_inliers & ~out).sum() / a.point_inliers.sum()
    assert recall > 0.97 and precision > 0.99


def test_no_consensus_when_nothing_agrees(rng):
    pts = rng.uniform(0, 1000, size=(40, 3, 2))
    c = L.correspondences(pts)
    with pytest.raises(NoConsensusError, match="fewer than a minimal set"):
        robust_inliers(c, L.normalise(c), RobustOptions(threshold=0.01, max_iterations=300))


def test_options_are_checked():
    with pytest.raises(ValueError, match="threshold"):
        RobustOptions(threshold=0)
    with pytest.raises(ValueError, match="confidence"):
        RobustOptions(confidence=1.0)


def test_lines_alone_are_sampled_and_their_outliers_found(rng):
    sc = scene(rng, 0, 40, noise=0.2)
    sc.segments[:5, 2] += rng.uniform(60, 100, size=(5, 4))
    # the sampler scores segments as lines (loosely); the fit classifies them by the distances
    # of their end points to the reprojected optimal lines
    r = estimate_trifocal(segments=sc.segments, method="algebraic",
                          robust=RobustOptions(threshold=2.0))
    assert not r.line_inliers[:5].any() and r.line_inliers[5:].mean() > 0.9
    assert r.distance < 1e-12


def test_a_passed_deadline_stops_the_sampler_and_the_optimiser(rng):
    import time

    from app.geometry.errors import DeadlineExceeded
    sc = scene(rng, 50, 0, noise=0.5)
    past = time.monotonic() - 1.0
    for kw in ({"method": "algebraic"}, {"method": "linear", "robust": RobustOptions()}):
        with pytest.raises(DeadlineExceeded):
            estimate_trifocal(sc.points, deadline=past, **kw)


@pytest.mark.parametrize("seed", [3, 4])
def test_the_answer_is_the_fit_of_the_inliers_it_reports(seed):
    # a threshold near the noise puts many genuine points at the boundary, so the set moves
    # after a refit: the cameras returned must still be the fit of the set reported
    rng = np.random.default_rng(seed)
    sc, _ = _with_outliers(rng, 200, 0.3, noise=0.6)
    got = estimate_trifocal(sc.points, robust=RobustOptions(threshold=1.0, seed=seed))
    refit = estimate_trifocal(sc.points[got.point_inliers])
    assert got.rms == pytest.approx(refit.rms, rel=1e-9)
    assert np.max(proportional_error(got.tensor, refit.tensor)) < 1e-7
