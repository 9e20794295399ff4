"""POST /v1/trifocal/estimate and /v1/fundamental/compatible through the app (docs/conventions.md
§4)."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import api_schemas as s
from app.geometry.two_view import fundamental_from_cameras
from tests.api.conftest import MakeClient
from tests.geometry.estimation_scenes import scene
from tests.geometry.helpers import proportional_error

ESTIMATE = "/v1/trifocal/estimate"
COMPATIBLE = "/v1/fundamental/compatible"


def _ok(client: TestClient, path: str, body: dict[str, Any]) -> dict[str, Any]:
    r = client.post(path, json=body)
    assert r.status_code == 200, r.text
    model = (s.EstimateResponse if path == ESTIMATE else s.CompatibleResponse)
    assert model.model_validate_json(r.content).model_dump_json(by_alias=True).encode() \
        == r.content
    out: dict[str, Any] = r.json()
    return out


def _problem(client: TestClient, body: dict[str, Any], code: str) -> dict[str, Any]:
    r = client.post(ESTIMATE, json=body)
    assert r.status_code == 422, r.text
    assert r.headers["content-type"] == "application/problem+json"
    got: dict[str, Any] = r.json()
    assert got["code"] == code, got
    return got


FIXTURE = [HealthCheck.function_scoped_fixture]
_coord = st.floats(-1e4, 1e4, allow_nan=False, allow_infinity=False)


def _fs(P: np.ndarray) -> dict[str, Any]:
    return {"F12": fundamental_from_cameras(P[0], P[1]).tolist(),
            "F23": fundamental_from_cameras(P[1], P[2]).tolist(),
            "F31": fundamental_from_cameras(P[2], P[0]).tolist()}


class TestFundamentalCompatible:
    """POST /v1/fundamental/compatible."""

    def test_compatible_for_three_cameras_and_not_with_one_perturbed(self,
                                                                     client: TestClient) -> None:
        P = np.random.default_rng(12).normal(size=(3, 3, 4))
        got = _ok(client, COMPATIBLE, _fs(P))
        assert got["compatible"] and max(got["residuals"]) < 1e-10
        from app.geometry.trifocal import tensor_from_cameras
        assert proportional_error(np.array(got["tensor"]).ravel(),
                                  tensor_from_cameras(*P).ravel()) < 1e-9
        body = _fs(P)
        F = np.array(body["F23"])
        u, sv, vt = np.linalg.svd(F)
        rot = np.linalg.qr(np.eye(3) + 0.05 * np.random.default_rng(1).normal(size=(3, 3)))[0]
        body["F23"] = (u @ rot @ np.diag(sv) @ vt).tolist()
        got = _ok(client, COMPATIBLE, body)
        assert not got["compatible"] and got["tensor"] is None and got["cameras"] is None
        r = client.post(COMPATIBLE, json={**body, "F12": [[0, 0, 0], [0, 0, 0], [0, 0, 0]]})
        assert r.status_code == 422 and r.json()["code"] == "zero_vector"


class TestTrifocalEstimate:
    """POST /v1/trifocal/estimate."""

    @pytest.mark.parametrize("method", ["linear", "algebraic", "gold_standard"])
    def test_noise_free_points_and_segments_give_the_true_tensor(self, client: TestClient,
                                                                  method: str) -> None:
        rng = np.random.default_rng(3)
        sc = scene(rng, 9, 6)
        got = _ok(client, ESTIMATE, {"points": sc.points.tolist(),
                                      "segments": sc.segments.tolist(), "method": method})
        T = np.array(got["tensor"])
        assert proportional_error(T.ravel(), sc.tensor.ravel()) < 1e-9
        assert got["method"] == method
        assert np.allclose(np.array(got["cameras"])[0], np.eye(3, 4))
        assert got["rms"] < 1e-6 and max(got["residuals"]["points"]) < 1e-6
        assert len(got["residuals"]["lines"]) == 6
        assert all(got["inliers"]["points"]) and all(got["inliers"]["lines"])
        if method != "linear":
            assert got["distance"] < 1e-12

    def test_noisy_gold_standard_is_on_the_manifold_and_fits_at_least_as_well(self,
            client: TestClient) -> None:
        rng = np.random.default_rng(4)
        sc = scene(rng, 60, 0, noise=1.0)
        body = {"points": sc.points.tolist()}
        out = {m: _ok(client, ESTIMATE, {**body, "method": m})
               for m in ("linear", "algebraic", "gold_standard")}
        assert out["gold_standard"]["distance"] < 1e-12 and out["algebraic"]["distance"] < 1e-12
        assert out["linear"]["distance"] > 1e-12
        assert out["gold_standard"]["rms"] <= out["algebraic"]["rms"] + 1e-9
        assert 0.7 < out["gold_standard"]["rms"] < 1.2

    def test_robust_fit_is_deterministic_and_reports_inliers(self, client: TestClient) -> None:
        rng = np.random.default_rng(5)
        sc = scene(rng, 150, 0, noise=0.3)
        out = rng.random(150) < 0.3
        sc.points[out] += rng.uniform(-200, 200, size=(int(out.sum()), 3, 2))
        body = {"points": sc.points.tolist(), "robust": {"threshold": 2.0, "seed": 11}}
        a = client.post(ESTIMATE, json=body)
        b = client.post(ESTIMATE, json=body)
        assert a.status_code == 200, a.text
        assert a.content == b.content
        inl = np.array(a.json()["inliers"]["points"])
        assert (inl & ~out).sum() >= 0.97 * (~out).sum() and not (inl & out).any()
        assert _ok(client, ESTIMATE, {"points": sc.points.tolist(), "robust": {}})["inliers"]

    def test_too_few_correspondences_gives_the_counts(self, client: TestClient) -> None:
        sc = scene(np.random.default_rng(6), 6, 0)
        got = _problem(client, {"points": sc.points.tolist()}, "too_few_correspondences")
        assert "6 point, 0 line and 0 segment triplets give 24 linear equations" in got["detail"]
        assert "26 are needed" in got["detail"]
        _problem(client, {}, "too_few_correspondences")

    def test_degenerate_configurations_have_their_code(self, client: TestClient) -> None:
        sc = scene(np.random.default_rng(7), 20, 0, planar=True)
        got = _problem(client, {"points": sc.points.tolist()}, "degenerate_configuration")
        assert "one plane" in got["detail"]
        sc = scene(np.random.default_rng(7), 6, 0)
        pts = np.concatenate([sc.points, sc.points[:3]])
        got = _problem(client, {"points": pts.tolist()}, "degenerate_configuration")
        assert "repeated points" in got["detail"]

    def test_no_consensus(self, client: TestClient) -> None:
        pts = np.random.default_rng(8).uniform(0, 1000, size=(30, 3, 2))
        _problem(client, {"points": pts.tolist(), "robust": {"threshold": 0.01,
                                                              "max_iterations": 200}},
                 "no_consensus")

    @pytest.mark.parametrize("mutate, where", [
        (lambda b: b["points"][0][1].__setitem__(0, float("nan")), None),
        (lambda b: b["points"][0].pop(), ["body", "points", 0]),
        (lambda b: b["points"][2][0].append(1.0), ["body", "points", 2, 0]),
        (lambda b: b.__setitem__("method", "best"), ["body", "method"]),
        (lambda b: b.__setitem__("robust", {"threshold": -1}), ["body", "robust", "threshold"]),
        (lambda b: b.__setitem__("robust", {"confidence": 1}), ["body", "robust", "confidence"]),
    ])
    def test_invalid_bodies_are_422(self, client: TestClient, mutate: Any, where: Any) -> None:
        sc = scene(np.random.default_rng(9), 8, 0)
        body: dict[str, Any] = {"points": sc.points.tolist()}
        if where is None:       # NaN is not JSON: send it as the non-standard token
            import json
            raw = json.dumps(body).replace(str(body["points"][0][1][0]), "NaN", 1)
            r = client.post(ESTIMATE, content=raw, headers={"content-type": "application/json"})
            assert r.status_code in (400, 422)
            return
        mutate(body)
        r = client.post(ESTIMATE, json=body)
        assert r.status_code == 422, r.text
        assert any(e["loc"][:len(where)] == where for e in r.json()["errors"])

    def test_zero_length_segment_is_422(self, client: TestClient) -> None:
        sc = scene(np.random.default_rng(10), 7, 3)
        seg = sc.segments.tolist()
        seg[1][2][2:] = seg[1][2][:2]
        got = _problem(client, {"points": sc.points.tolist(), "segments": seg}, "coincident_points")
        assert got["errors"][0]["loc"] == ["body", "segments", 1, 2]
        assert "zero length" in got["detail"]

    def test_too_many_correspondences(self, make_client: MakeClient) -> None:
        client = make_client(max_correspondences=10)
        sc = scene(np.random.default_rng(11), 12, 0)
        r = client.post(ESTIMATE, json={"points": sc.points.tolist()})
        assert r.status_code == 422 and r.json()["code"] == "too_many_items"
        assert "at most 10" in r.json()["detail"]

    def test_invalid_values_are_counted_not_all_listed(self, client: TestClient) -> None:
        # 20,000 triplets whose 120,000 coordinates are strings: the route is a batch route, so its
        # validation errors are capped before they are built (the first 100 listed, all counted)
        body = {"points": [[["1", "2"]] * 3] * 20_000}
        r = client.post(ESTIMATE, json=body)
        assert r.status_code == 422, r.text
        got = r.json()
        assert got["detail"].startswith("120000 invalid values")
        assert len(got["errors"]) == 100
        assert got["errors"][0]["loc"] == ["body", "points", 0, 0, 0]

    def test_a_large_body_is_taken_up_to_the_batch_limit(self, client: TestClient) -> None:
        # 3,000 triplets written out with every digit: over TRIFOCAL_MAX_SINGLE_BODY_BYTES, which
        # bounds the fixed-size routes, and within the batch routes' TRIFOCAL_MAX_BODY_BYTES
        sc = scene(np.random.default_rng(12), 3_000, noise=1.0)
        r = client.post(ESTIMATE, json={"points": sc.points.tolist(), "method": "linear"})
        assert len(r.request.content) > 256 * 1024
        assert r.status_code == 200, r.text
        assert len(r.json()["residuals"]["points"]) == 3_000

    @settings(max_examples=40, deadline=None, suppress_health_check=FIXTURE)
    @given(points=st.lists(st.lists(st.lists(_coord, min_size=2, max_size=2), min_size=3,
                                    max_size=3), min_size=0, max_size=12),
           method=st.sampled_from(["linear", "algebraic", "gold_standard"]),
           robust=st.booleans())
    def test_arbitrary_scenes_never_get_a_5xx(self, client: TestClient, points: Any, method: str,
                                              robust: bool) -> None:
        body: dict[str, Any] = {"points": points, "method": method}
        if robust:
            body["robust"] = {"max_iterations": 50}
        r = client.post(ESTIMATE, json=body)
        assert r.status_code in (200, 422), r.text
        assert "NaN" not in r.text and "Infinity" not in r.text

    @settings(max_examples=25, deadline=None, suppress_health_check=FIXTURE)
    @given(seed=st.integers(0, 2**32 - 1), n=st.integers(7, 30), noise=st.floats(0, 3),
           outliers=st.floats(0, 0.6))
    def test_random_scenes_with_outliers_never_get_a_5xx(self, client: TestClient, seed: int,
                                                         n: int, noise: float,
                                                         outliers: float) -> None:
        rng = np.random.default_rng(seed)
        sc = scene(rng, n, 3, noise=noise)
        bad = rng.random(n) < outliers
        sc.points[bad] += rng.uniform(-300, 300, size=(int(bad.sum()), 3, 2))
        r = client.post(ESTIMATE, json={"points": sc.points.tolist(),
                                        "segments": sc.segments.tolist(),
                                        "robust": {"max_iterations": 100, "seed": seed % 1000}})
        assert r.status_code in (200, 422), r.text

    @pytest.mark.parametrize("method", ["linear", "algebraic", "gold_standard"])
    def test_a_rigid_motion_of_one_view_moves_the_answer_by_that_map(self, client: TestClient,
                                                                      method: str) -> None:
        # a similarity of one view's pixels maps the tensor by that similarity (T[n] -> S T[n] for
        # view 2); with scale 1 the gold standard's cost is unchanged too, so its optimum moves
        rng = np.random.default_rng(13)
        sc = scene(rng, 30, 0, noise=0.7)
        got = _ok(client, ESTIMATE, {"points": sc.points.tolist(), "method": method})
        a = 0.6
        S = np.array([[np.cos(a), -np.sin(a), 250.0], [np.sin(a), np.cos(a), -40.0], [0, 0, 1]])
        moved = sc.points.copy()
        moved[:, 1] = (np.c_[moved[:, 1], np.ones(30)] @ S.T)[:, :2]
        again = _ok(client, ESTIMATE, {"points": moved.tolist(), "method": method})
        expected = np.einsum("ua,nav->nuv", S, np.array(got["tensor"]))
        assert proportional_error(np.array(again["tensor"]).ravel(), expected.ravel()) < 1e-7
        assert abs(again["rms"] - got["rms"]) < 1e-7 * got["rms"]

    def test_robust_estimation_stops_at_the_request_deadline(self, make_client: MakeClient) -> None:
        import time
        client = make_client(request_timeout_s=0.05)
        rng = np.random.default_rng(14)
        pts = rng.uniform(0, 1000, size=(3000, 3, 2))          # no consensus: it would sample on
        start = time.monotonic()
        r = client.post(ESTIMATE, json={"points": pts.tolist(), "method": "algebraic",
                                        "robust": {"max_iterations": 1_000_000, "threshold": 0.1}})
        assert r.status_code == 503, (r.status_code, r.headers, r.content[:200])
        assert r.headers["content-type"] == "application/problem+json", (r.headers, r.content)
        assert r.json()["code"] == "deadline_exceeded", r.text
        assert time.monotonic() - start < 5

    def test_lines_without_end_points_fall_back_to_the_algebraic_fit_and_say_so(self,
            client: TestClient) -> None:
        sc = scene(np.random.default_rng(15), 0, 14)
        got = _ok(client, ESTIMATE, {"lines": sc.lines.tolist()})
        assert proportional_error(np.array(got["tensor"]).ravel(), sc.tensor.ravel()) < 1e-9
        assert got["rms"] is None and got["distance"] < 1e-12 and got["method"] == "gold_standard"
        assert any("lines without end points have no reprojection error" in w
                   for w in got["diagnostics"]["warnings"])
        assert max(got["residuals"]["lines"]) < 1e-9

    @settings(max_examples=40, deadline=None, suppress_health_check=FIXTURE)
    @given(lines=st.lists(st.lists(st.lists(_coord, min_size=3, max_size=3), min_size=3,
                                   max_size=3), max_size=16),
           segments=st.lists(st.lists(st.lists(_coord, min_size=4, max_size=4), min_size=3,
                                      max_size=3), max_size=16),
           method=st.sampled_from(["linear", "algebraic", "gold_standard"]),
           robust=st.booleans())
    def test_arbitrary_lines_and_segments_never_get_a_5xx(self, client: TestClient, lines: Any,
                                                          segments: Any, method: str,
                                                          robust: bool) -> None:
        body: dict[str, Any] = {"lines": lines, "segments": segments, "method": method}
        if robust:
            body["robust"] = {"max_iterations": 30}
        r = client.post(ESTIMATE, json=body)
        assert r.status_code in (200, 422), r.text
