"""Every route through the app: status 200, the response schema, and the core's numbers."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from fastapi.routing import APIRoute
from fastapi.testclient import TestClient
from pydantic import BaseModel

import api_schemas as s
from app import geometry
from app.main import create_app
from app.settings import Settings
from tests.api.api_examples import BASELINE_EXAMPLES, EXAMPLES, GEOMETRY_PATHS
from tests.api.conftest import MakeClient


def _response_models() -> dict[str, type[Any]]:
    """path -> the response model each POST route of the OpenAPI declares (its
    ``response_model=``, which the OpenAPI publishes and the answers must match)."""
    return {r.path: r.response_model for r in create_app(Settings()).routes
            if isinstance(r, APIRoute) and r.include_in_schema and "POST" in r.methods
            and r.response_model is not None}


RESPONSE_MODELS = _response_models()


def same(got: Any, want: Any) -> None:
    np.testing.assert_array_equal(np.asarray(got, dtype=float), np.asarray(want, dtype=float))


def diagnostics_of(d: geometry.Diagnostics) -> dict[str, Any]:
    return {"condition_numbers": d.condition, "degeneracies": d.degeneracies,
            "warnings": d.warnings}


def post(client: TestClient, path: str, body: dict[str, Any]) -> dict[str, Any]:
    r = client.post(path, json=body)
    assert r.status_code == 200, r.text
    assert r.headers["content-type"] == "application/json"
    out: dict[str, Any] = r.json()
    return out


class TestBaselineEchoes:
    """The benchmark's echo routes under /v1/_baseline."""

    @pytest.mark.parametrize("path", sorted(BASELINE_EXAMPLES))
    def test_baseline_echoes_its_body(self, make_client: MakeClient, path: str) -> None:
        client = make_client(benchmark_routes=True)
        body = post(client, path, BASELINE_EXAMPLES[path])
        want = dict(BASELINE_EXAMPLES[path])
        for key, value in body.items():
            if key not in want:  # defaults are filled in
                want[key] = value
        assert body == want
        # the same request model as its route: what the route refuses, the echo refuses
        bad = {**BASELINE_EXAMPLES[path], "unknown_field": 1}
        assert client.post(path, json=bad).status_code == 422

    @pytest.mark.parametrize("path", sorted(BASELINE_EXAMPLES))
    def test_baseline_routes_are_off_by_default(self, client: TestClient, path: str) -> None:
        assert client.post(path, json=BASELINE_EXAMPLES[path]).status_code == 404

    def test_baseline_routes_are_never_in_the_openapi(self, make_client: MakeClient) -> None:
        on = make_client(benchmark_routes=True).get("/openapi.json").json()
        off = make_client().get("/openapi.json").json()
        assert on == off
        assert not [p for p in on["paths"] if p.startswith("/v1/_baseline")]
        assert "baseline" not in {t["name"] for t in on.get("tags", [])}


class TestHealthz:
    """GET /healthz."""

    def test_healthz(self, client: TestClient) -> None:
        r = client.get("/healthz")
        assert r.status_code == 200
        assert r.json() == {"status": "ok"}


class TestCamerasAnalyze:
    """POST /v1/cameras/analyze."""

    def test_cameras_analyze(self, client: TestClient) -> None:
        req = EXAMPLES["/v1/cameras/analyze"]
        got = post(client, "/v1/cameras/analyze", req)
        want = geometry.analyze_camera(req["camera"])
        for key in ("center", "planes", "rays", "line_projection"):
            same(got[key], getattr(want, key))
        assert got["is_affine"] is want.is_affine
        assert got["diagnostics"] == diagnostics_of(want.diagnostics)


class TestLinesJoinAndMeet:
    """POST /v1/lines/join and /v1/lines/meet."""

    @pytest.mark.parametrize(("path", "operation"), [("/v1/lines/join", geometry.join_points),
                                                     ("/v1/lines/meet", geometry.meet_planes)])
    def test_lines_join_and_meet(self, client: TestClient, path: str, operation: Any) -> None:
        req = EXAMPLES[path]
        got = post(client, path, req)
        want = operation(req["a"], req["b"])
        same(got["line"], want.line)
        assert got["diagnostics"] == diagnostics_of(want.diagnostics)


class TestLinesInner:
    """POST /v1/lines/inner."""

    def test_lines_inner(self, client: TestClient) -> None:
        req = {"a": [1.0, 2.0, 0.0, 0.0, 0.0, 3.0], "b": [0.0, 0.0, 0.0, 0.0, 0.0, 1.0]}
        got = post(client, "/v1/lines/inner", req)
        want = geometry.inner_product(req["a"], req["b"])
        assert got["value"] == want.value
        assert got["coplanar"] is want.coplanar
        assert got["is_line"] == {"a": want.is_line[0], "b": want.is_line[1]}
        assert got["diagnostics"] == diagnostics_of(want.diagnostics)
        assert got["is_line"]["a"] is False  # [a|a] = 2 * 1 * 3 != 0


class TestFundamentalFromCameras:
    """POST /v1/fundamental/from-cameras."""

    def test_fundamental_from_cameras(self, client: TestClient) -> None:
        req = EXAMPLES["/v1/fundamental/from-cameras"]
        got = post(client, "/v1/fundamental/from-cameras", req)
        want = geometry.two_views(req["cameras"])
        same(got["F"], want.F)
        same(got["epipoles"]["12"], want.e12)
        same(got["epipoles"]["21"], want.e21)
        assert got["diagnostics"] == diagnostics_of(want.diagnostics)


class TestTrifocalCheck:
    """POST /v1/trifocal/check."""

    def test_trifocal_check(self, client: TestClient) -> None:
        req = EXAMPLES["/v1/trifocal/check"]
        got = post(client, "/v1/trifocal/check", req)
        want = geometry.check_tensors(req["tensor"])
        alg, proj = want.algebraic, want.projection
        assert proj is not None
        assert list(got["constraints"]) == list(s.Constraints.model_fields)
        for family, verdict in got["constraints"].items():
            same(verdict["residuals"], alg.residuals[family])
            assert verdict["max"] == float(alg.max[family])
            assert verdict["satisfied"] is bool(alg.satisfied[family])
        assert got["theorem4"]["detail"] == want.theorem_detail(4)
        assert got["theorem5"]["hypotheses_hold"] is bool(alg.theorem5.hypotheses_hold)
        assert got["distance"] == float(proj.distance)
        same(got["nearest"]["tensor"], proj.nearest)
        same(got["nearest"]["cameras"], proj.cameras)
        assert got["is_trifocal"] is True

    def test_trifocal_check_tolerance_and_a_non_trifocal_tensor(self, client: TestClient) -> None:
        # docs/conventions.md §2 erratum: satisfies extended rank and vertical, but is not trifocal.
        tensor = [[[0, 0, 0], [1, 1, 0], [1, 0, 1]], [[-1, -1, 0], [0, 0, 0], [0, 1, 0]],
                  [[1, 0, 1], [0, 1, 0], [0, 0, 0]]]
        got = post(client, "/v1/trifocal/check", {"tensor": tensor, "tolerance": 1e-6})
        assert got["is_trifocal"] is False
        assert got["constraints"]["extended_rank"]["satisfied"] is True
        assert got["constraints"]["epipolar"]["satisfied"] is False
        assert 0 < got["distance"] <= 1


class TestTrifocalCheckBatch:
    """POST /v1/trifocal/check/batch."""

    def test_trifocal_check_batch_equals_single_checks(self, client: TestClient) -> None:
        rng = np.random.default_rng(3)
        tensors = ([EXAMPLES["/v1/trifocal/check"]["tensor"]]
                   + rng.normal(size=(3, 3, 3, 3)).tolist())
        got = post(client, "/v1/trifocal/check/batch", {"tensors": tensors, "tolerance": 1e-6})
        assert len(got["results"]) == len(tensors)
        for item, tensor in zip(got["results"], tensors, strict=True):
            single = post(client, "/v1/trifocal/check", {"tensor": tensor, "tolerance": 1e-6})
            assert item["is_trifocal"] is single["is_trifocal"]
            assert item["distance"] == pytest.approx(single["distance"], rel=1e-9, abs=1e-12)
            for family, verdict in item["constraints"].items():
                assert verdict["max"] == pytest.approx(single["constraints"][family]["max"],
                                                       rel=1e-9, abs=1e-15)
            assert item["theorem4"]["satisfied"] is single["theorem4"]["satisfied"]
        assert got["results"][0]["is_trifocal"] is True
        assert [r["is_trifocal"] for r in got["results"][1:]] == [False] * 3


class TestTrifocalDecompose:
    """POST /v1/trifocal/decompose."""

    def test_trifocal_decompose(self, client: TestClient) -> None:
        req = EXAMPLES["/v1/trifocal/decompose"]
        got = post(client, "/v1/trifocal/decompose", req)
        want = geometry.decompose_tensor(req["tensor"]).decomposition
        same(got["epipoles"]["21"], want.e21)
        same(got["epipoles"]["31"], want.e31)
        same(got["fundamentals"]["12"], want.F12)
        same(got["fundamentals"]["13"], want.F13)
        same(got["cameras"], want.cameras)


def _transfer(client: TestClient, path: str, operation: Any, fields: tuple[str, ...],
              out: str) -> None:
    req = EXAMPLES[path]
    got = post(client, path, req)
    want = operation(*(req[f] for f in fields))
    t = want.transfer
    assert got["degeneracies"] == t.degeneracies()
    for item, value, defined in zip(got[out], t.values, t.defined, strict=True):
        assert defined
        same(item, value)
    assert got["diagnostics"] == diagnostics_of(want.diagnostics)


class TestTrifocalTransferPoints:
    """POST /v1/trifocal/transfer/points."""

    def test_trifocal_transfer_points(self, client: TestClient) -> None:
        _transfer(client, "/v1/trifocal/transfer/points", geometry.points_transfer,
                  ("tensor", "points_i", "points_j"), "points_k")


class TestTransfers:
    """The three transfers' examples."""

    def test_examples_transfer_to_the_documented_answers(self, client: TestClient) -> None:
        # api_schemas/examples.py says what the examples give; hold it to that, up to scale.
        def proportional(got: list[float], want: list[float]) -> None:
            g, w = np.asarray(got), np.asarray(want, float)
            assert np.linalg.norm(np.cross(g, w)) <= 1e-12 * np.linalg.norm(w)

        lines = post(client, "/v1/trifocal/transfer/lines",
                     EXAMPLES["/v1/trifocal/transfer/lines"])
        for got, want in zip(lines["lines_i"], [[0, -10, 5], [6, 11, -7]], strict=True):
            proportional(got, want)
        for path, key in (("/v1/trifocal/transfer/points", "points_k"),
                          ("/v1/epipolar/transfer", "points_3")):
            points = post(client, path, EXAMPLES[path])
            for got, want in zip(points[key], [[1, 3, 5], [3, 0, 2]], strict=True):
                proportional(got, want)


class TestTrifocalFromCameras:
    """POST /v1/trifocal/from-cameras."""

    @pytest.mark.parametrize("view", [1, 2, 3])
    def test_trifocal_from_cameras(self, client: TestClient, view: int) -> None:
        req = {**EXAMPLES["/v1/trifocal/from-cameras"], "view": view}
        got = post(client, "/v1/trifocal/from-cameras", req)
        want = geometry.three_views(req["cameras"], view)
        same(got["tensor"], want.views.tensor)
        assert got["views"] == list(want.views.views)
        assert sorted(got["epipoles"]) == ["12", "13", "21", "23", "31", "32"]
        for key, e in want.views.epipoles.items():
            same(got["epipoles"][key], e)
        assert sorted(got["fundamentals"]) == ["12", "13", "23"]
        for key, f in want.views.fundamentals.items():
            same(got["fundamentals"][key], f)
        assert got["diagnostics"] == diagnostics_of(want.diagnostics)

    def test_trifocal_from_cameras_default_view_is_1(self, client: TestClient) -> None:
        req = {"cameras": EXAMPLES["/v1/trifocal/from-cameras"]["cameras"]}
        assert post(client, "/v1/trifocal/from-cameras", req)["views"] == [1, 2, 3]

    def test_example_tensor_is_the_tensor_of_the_example_cameras(self, client: TestClient) -> None:
        cameras = EXAMPLES["/v1/trifocal/from-cameras"]["cameras"]
        tensor = np.asarray(post(client, "/v1/trifocal/from-cameras",
                                 {"cameras": cameras})["tensor"])
        example = np.asarray(EXAMPLES["/v1/trifocal/check"]["tensor"], float)
        same(tensor, example / np.linalg.norm(example))


class TestTrifocalTransferLines:
    """POST /v1/trifocal/transfer/lines."""

    def test_trifocal_transfer_lines(self, client: TestClient) -> None:
        _transfer(client, "/v1/trifocal/transfer/lines", geometry.lines_transfer,
                  ("tensor", "lines_j", "lines_k"), "lines_i")

    def test_transfer_reports_degenerate_items_as_null(self, client: TestClient) -> None:
        req = EXAMPLES["/v1/trifocal/transfer/lines"]
        tensor = np.asarray(req["tensor"], float)
        # A line of view j through e_21 and a line of view k through e_31: Theorem 1.1a.
        dec = geometry.decompose_tensor(tensor).decomposition
        lj = np.cross(dec.e21, [1.0, 2.0, 3.0]).tolist()
        lk = np.cross(dec.e31, [3.0, -1.0, 2.0]).tolist()
        got = post(client, "/v1/trifocal/transfer/lines",
                   {"tensor": req["tensor"], "lines_j": [req["lines_j"][0], lj],
                    "lines_k": [req["lines_k"][0], lk]})
        assert got["lines_i"][0] is not None
        assert got["lines_i"][1] is None
        assert got["degeneracies"] == [None, "epipolar_lines_of_view_i"]
        assert [d["code"] for d in got["diagnostics"]["degeneracies"]] == [
            "epipolar_lines_of_view_i"]


class TestEpipolarTransfer:
    """POST /v1/epipolar/transfer."""

    def test_epipolar_transfer(self, client: TestClient) -> None:
        _transfer(client, "/v1/epipolar/transfer", geometry.points_epipolar_transfer,
                  ("cameras", "points_1", "points_2"), "points_3")

    def test_epipolar_transfer_collinear_centres(self, client: TestClient) -> None:
        cams = [[[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0]],
                [[1, 0, 0, 1], [0, 1, 0, 0], [0, 0, 1, 0]],
                [[1, 0, 0, 2], [0, 1, 0, 0], [0, 0, 1, 0]]]
        got = post(client, "/v1/epipolar/transfer",
                   {"cameras": cams, "points_1": [[1, 2, 4]], "points_2": [[2, 2, 4]]})
        assert got["points_3"] == [None]
        assert got["degeneracies"] == ["collinear_centres"]


class TestEveryRoute:
    """Every POST route of the OpenAPI, by its example."""

    def test_every_route_declares_a_response_model(self) -> None:
        assert sorted(RESPONSE_MODELS) == GEOMETRY_PATHS
        assert all(issubclass(m, BaseModel) for m in RESPONSE_MODELS.values())

    @pytest.mark.parametrize("path", GEOMETRY_PATHS)
    def test_example_works_and_matches_the_response_schema(self, client: TestClient,
                                                           path: str) -> None:
        r = client.post(path, json=EXAMPLES[path])
        assert r.status_code == 200, r.text
        model = RESPONSE_MODELS[path].model_validate_json(r.content)
        # The routes write their answers without the model: the bytes must still be exactly the
        # model's own serialisation (its field order, aliases, every field present).
        assert model.model_dump_json(by_alias=True).encode() == r.content
        assert r.json()["diagnostics"]["degeneracies"] == []

    def test_same_request_same_bytes(self, client: TestClient) -> None:
        for path in GEOMETRY_PATHS:
            a = client.post(path, json=EXAMPLES[path]).content
            b = client.post(path, json=EXAMPLES[path]).content
            assert a == b, path
