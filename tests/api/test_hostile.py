"""Hostile input: every error is problem+json with the right status, never a 500 or NaN."""

from __future__ import annotations

import dataclasses
import json
import math
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient

from app import geometry
from tests.api.api_examples import EXAMPLES, GEOMETRY_PATHS, body_numbers
from tests.api.conftest import MakeClient
from tests.api.problems import problem

JSON = {"content-type": "application/json"}
CAMERA = json.dumps(EXAMPLES["/v1/cameras/analyze"])  # its first number is 1.0


def no_non_finite(text: str) -> None:
    def refuse(name: str) -> None:
        raise AssertionError(f"{name} in a response")

    json.loads(text, parse_constant=refuse)


class TestRequestBodies:
    """What every route does with bodies that are not its model."""

    @pytest.mark.parametrize("literal", ["NaN", "Infinity", "-Infinity", "1e999", "-1e400"])
    def test_non_finite_numbers_are_422_naming_the_field(self, client: TestClient,
                                                         literal: str) -> None:
        raw = CAMERA.replace("1.0", literal, 1)
        body = problem(client.post("/v1/cameras/analyze", content=raw, headers=JSON), 422,
                       "invalid_input")
        assert body["errors"] == [{"loc": ["body", "camera", 0, 0],
                                   "msg": "Input should be a finite number"}]
        assert "camera[0][0]" in body["detail"]

    @pytest.mark.parametrize("value", ['"1"', '"1.0"', "true", "false", "null", "[]", "{}"])
    def test_non_numbers_are_422(self, client: TestClient, value: str) -> None:
        raw = CAMERA.replace("1.0", value, 1)
        body = problem(client.post("/v1/cameras/analyze", content=raw, headers=JSON), 422,
                       "invalid_input")
        assert body["errors"][0]["loc"] == ["body", "camera", 0, 0]

    def test_integers_are_numbers(self, client: TestClient) -> None:
        r = client.post("/v1/cameras/analyze", json={"camera": [[1, 0, 0, 1], [0, 1, 0, 1],
                                                                [0, 0, 1, 0]]})
        assert r.status_code == 200

    @pytest.mark.parametrize(("body", "loc"), [
        ({"camera": [[1, 0, 0, 0], [0, 1, 0, 0]]}, ["body", "camera"]),
        ({"camera": [[1, 0, 0], [0, 1, 0], [0, 0, 1]]}, ["body", "camera", 0]),
        ({"camera": [[1, 0, 0, 0, 0], [0, 1, 0, 0, 0], [0, 0, 1, 0, 0]]}, ["body", "camera", 0]),
        ({"camera": [1, 0, 0, 0]}, ["body", "camera"]),
        ({"camera": 1}, ["body", "camera"]),
        ({}, ["body", "camera"]),
        ({"cam": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0]]}, ["body", "camera"]),
    ])
    def test_wrong_shapes_are_422(self, client: TestClient, body: Any, loc: list[Any]) -> None:
        got = problem(client.post("/v1/cameras/analyze", json=body), 422, "invalid_input")
        assert loc in [e["loc"] for e in got["errors"]]

    def test_unknown_fields_are_422(self, client: TestClient) -> None:
        body = {**EXAMPLES["/v1/cameras/analyze"], "extra": 1}
        got = problem(client.post("/v1/cameras/analyze", json=body), 422, "invalid_input")
        assert got["errors"] == [{"loc": ["body", "extra"],
                                  "msg": "Extra inputs are not permitted"}]

    @pytest.mark.parametrize("path", GEOMETRY_PATHS)
    def test_empty_body_is_422(self, client: TestClient, path: str) -> None:
        got = problem(client.post(path, content=b"", headers=JSON), 422, "invalid_input")
        assert got["errors"] == [{"loc": ["body"], "msg": "A JSON object body is required"}]

    @pytest.mark.parametrize("raw", ["[]", "[1, 2]", "1", '"camera"', "null", "true"])
    def test_a_body_that_is_not_an_object_is_422(self, client: TestClient, raw: str) -> None:
        got = problem(client.post("/v1/cameras/analyze", content=raw, headers=JSON), 422)
        assert got["errors"][0]["loc"] == ["body"]

    @pytest.mark.parametrize("raw", [b"{", b'{"camera": [[1, 0, 0, 0]', b"{camera: 1}", b"\xff\xfe",
                                     b"[" * 100_000 + b"]" * 100_000,
                                     b'{"camera": [[1' + b"0" * 5000 + b', 0, 0, 0]]}'])
    def test_malformed_json_is_400(self, client: TestClient, raw: bytes) -> None:
        problem(client.post("/v1/cameras/analyze", content=raw, headers=JSON), 400,
                "malformed_json")

    @pytest.mark.parametrize("content_type", ["text/plain", "application/x-www-form-urlencoded",
                                              None])
    def test_body_not_sent_as_json_is_415(self, client: TestClient,
                                          content_type: str | None) -> None:
        headers = {"content-type": content_type} if content_type else {}
        got = problem(client.post("/v1/cameras/analyze", content=CAMERA, headers=headers), 415,
                      "unsupported_media_type")
        assert "application/json" in got["detail"]

    @pytest.mark.parametrize("path, content_type", [
        ("/v1/cameras/analyze", "application/json"),
        ("/v1/trifocal/check/batch", "application/x-npy")])
    def test_compressed_bodies_are_415_not_malformed(self, client: TestClient, path: str,
                                                     content_type: str) -> None:
        """A gzip body is refused for its encoding, not answered as malformed JSON or .npy."""
        import gzip
        r = client.post(path, content=gzip.compress(CAMERA.encode()),
                        headers={"content-type": content_type, "content-encoding": "gzip"})
        got = problem(r, 415, "unsupported_media_type")
        assert "Content-Encoding gzip" in got["detail"]
        assert r.headers["accept-encoding"] == "identity"

    def test_identity_encoding_is_read(self, client: TestClient) -> None:
        r = client.post("/v1/cameras/analyze", content=CAMERA,
                        headers={"content-type": "application/json",
                                 "content-encoding": "identity"})
        assert r.status_code == 200

    def test_json_with_charset_is_json(self, client: TestClient) -> None:
        r = client.post("/v1/cameras/analyze", content=CAMERA,
                        headers={"content-type": "application/json; charset=utf-8"})
        assert r.status_code == 200


# Routes whose inputs are pixels, not homogeneous vectors: scaling them changes the answer.
PIXEL_INPUTS = ("/v1/trifocal/estimate",)


def _scaled(body: Any, factor: float) -> Any:
    """Every number of ``body`` times ``factor`` / (largest magnitude in the body)."""
    numbers = [abs(x) for x in body_numbers(body)]
    top = max(numbers) or 1.0

    def walk(x: Any) -> Any:
        if isinstance(x, bool) or x is None:
            return x
        if isinstance(x, int | float):
            return float(x) / top * factor
        if isinstance(x, list):
            return [walk(v) for v in x]
        if isinstance(x, dict):
            return {k: (v if k in ("view", "tolerance") else walk(v)) for k, v in x.items()}
        return x

    return walk(body)


class TestEveryRoute:
    """Every route at the edges of the doubles."""

    @pytest.mark.parametrize("factor", [1e308, -1.7e308, 1e-300, 5e-324])
    @pytest.mark.parametrize("path", GEOMETRY_PATHS)
    def test_extreme_magnitudes_give_a_finite_answer_or_a_clear_422(self,
        client: TestClient, path: str, factor: float
    ) -> None:
        body = _scaled(EXAMPLES[path], factor)
        assert all(math.isfinite(x) for x in body_numbers(body))
        r = client.post(path, json=body)
        no_non_finite(r.text)
        if r.status_code != 200:
            problem(r, 422)
        elif abs(factor) > 1e-300 and path not in PIXEL_INPUTS:
            # Homogeneous inputs: the answer is the one of the unscaled example.
            want = client.post(path, json=EXAMPLES[path]).json()
            assert _close(r.json(), want, sign=factor > 0), path


def _close(got: Any, want: Any, sign: bool) -> bool:
    a, b = np.asarray(body_numbers(got)), np.asarray(body_numbers(want))
    return a.shape == b.shape and bool(
        np.allclose(np.abs(a), np.abs(b), rtol=1e-6, atol=1e-9) if not sign
        else np.allclose(a, b, rtol=1e-6, atol=1e-9))


class TestCamerasAnalyze:
    """POST /v1/cameras/analyze with cameras at the edges."""

    def test_entries_of_1e308_in_a_camera(self, client: TestClient) -> None:
        camera = [[1e308, 1e308, 1e308, 1e308], [1e308, -1e308, 1e308, 1.0], [0, 0, 1e308, 0]]
        r = client.post("/v1/cameras/analyze", json={"camera": camera})
        assert r.status_code == 200, r.text
        no_non_finite(r.text)

    @pytest.mark.parametrize("camera", [
        [[1, 2, 3, 4], [2, 4, 6, 8], [0, 0, 1, 0]],
        [[1, 0, 0, 0], [0, 1, 0, 0], [1, 1, 0, 0]],
        [[0, 0, 0, 0], [0, 0, 0, 0], [0, 0, 0, 0]],
    ])
    def test_rank_deficient_camera_is_422(self, client: TestClient,
                                          camera: list[list[float]]) -> None:
        got = problem(client.post("/v1/cameras/analyze", json={"camera": camera}), 422,
                      "rank_deficient_camera")
        assert got["errors"][0]["loc"] == ["body", "camera"]
        assert "rank" in got["detail"]


class TestDegenerateInputs:
    """Each degenerate input, refused by name."""

    def test_coincident_centres_are_422(self, client: TestClient) -> None:
        p = EXAMPLES["/v1/fundamental/from-cameras"]["cameras"][0]
        q = [[2 * x for x in row] for row in p]
        q[0][0] = 3.0  # another camera with the same centre (0, 0, 0, 1)
        problem(client.post("/v1/fundamental/from-cameras", json={"cameras": [p, q]}), 422,
                "coincident_centres")

    @pytest.mark.parametrize(("path", "body"), [
        ("/v1/lines/join", {"a": [0, 0, 0, 0], "b": [1, 2, 3, 1]}),
        ("/v1/lines/inner", {"a": [0] * 6, "b": [1, 0, 0, 0, 0, 0]}),
        ("/v1/trifocal/check", {"tensor": [[[0] * 3] * 3] * 3}),
        ("/v1/trifocal/transfer/lines", {**EXAMPLES["/v1/trifocal/transfer/lines"],
                                         "lines_j": [[0, 0, 0], [1, 2, 3]]}),
    ])
    def test_zero_vectors_are_422(self, client: TestClient, path: str, body: Any) -> None:
        problem(client.post(path, json=body), 422, "zero_vector")

    def test_coincident_points_are_422(self, client: TestClient) -> None:
        problem(client.post("/v1/lines/join", json={"a": [1, 2, 3, 4], "b": [-2, -4, -6, -8]}),
                422, "coincident_points")


class TestBatchLimits:
    """The batch routes' lists: lengths, emptiness, TRIFOCAL_MAX_BATCH_ITEMS."""

    def test_batches_of_different_lengths_are_422(self, client: TestClient) -> None:
        body = {**EXAMPLES["/v1/trifocal/transfer/points"]}
        body["points_j"] = body["points_j"][:1]
        got = problem(client.post("/v1/trifocal/transfer/points", json=body), 422)
        assert got["errors"][0]["loc"] == ["body", "points_j"]

    def test_empty_batches_are_422(self, client: TestClient) -> None:
        got = problem(client.post("/v1/trifocal/check/batch", json={"tensors": []}), 422)
        assert got["errors"][0]["loc"] == ["body", "tensors"]

    def test_batch_over_the_configured_limit_is_422(self, make_client: MakeClient) -> None:
        client = make_client(max_batch_items=3)
        body = {**EXAMPLES["/v1/epipolar/transfer"]}
        body["points_1"] = body["points_1"] * 2
        body["points_2"] = body["points_2"] * 2
        got = problem(client.post("/v1/epipolar/transfer", json=body), 422, "too_many_items")
        assert got["errors"][0]["loc"] == ["body", "points_1"]
        assert "at most 3" in got["detail"]

    def test_batch_over_the_default_limit_is_too_many_items(self, client: TestClient) -> None:
        # One limit, one code: the JSON body is counted against TRIFOCAL_MAX_BATCH_ITEMS, as
        # the .npy one, not refused by the schema's maxItems with another code.
        lines = [[1.0, 2.0, 3.0]] * 100_001
        body = {"tensor": EXAMPLES["/v1/trifocal/check"]["tensor"], "lines_j": lines,
                "lines_k": lines}
        got = problem(client.post("/v1/trifocal/transfer/lines", json=body), 422, "too_many_items")
        assert got["errors"][0]["loc"] == ["body", "lines_j"]

    def test_many_invalid_items_list_at_most_100(self, client: TestClient) -> None:
        lines = [[1.0, 2.0, "x"]] * 1000
        body = {"tensor": EXAMPLES["/v1/trifocal/check"]["tensor"], "lines_j": lines,
                "lines_k": lines}
        got = problem(client.post("/v1/trifocal/transfer/lines", json=body), 422)
        assert len(got["errors"]) == 100
        assert "2000 invalid values" in got["detail"]


class TestTrifocalCheck:
    """POST /v1/trifocal/check with bad tolerances."""

    @pytest.mark.parametrize("tolerance", [0, -1, 2, "1e-3", True])
    def test_bad_tolerance_is_422(self, client: TestClient, tolerance: Any) -> None:
        body = {**EXAMPLES["/v1/trifocal/check"], "tolerance": tolerance}
        got = problem(client.post("/v1/trifocal/check", json=body), 422)
        assert got["errors"][0]["loc"] == ["body", "tolerance"]


class TestTrifocalFromCameras:
    """POST /v1/trifocal/from-cameras with bad cameras and views."""

    def test_rank_deficient_camera_in_a_list_names_its_index(self, client: TestClient) -> None:
        cams = EXAMPLES["/v1/trifocal/from-cameras"]["cameras"]
        bad = [cams[0], cams[1], [[1, 2, 3, 4], [2, 4, 6, 8], [0, 0, 1, 0]]]
        got = problem(client.post("/v1/trifocal/from-cameras", json={"cameras": bad}), 422,
                      "rank_deficient_camera")
        assert got["errors"][0]["loc"] == ["body", "cameras", 2]

    @pytest.mark.parametrize("view", [0, 4, "1", 1.0, True])
    def test_bad_view_is_422(self, client: TestClient, view: Any) -> None:
        body = {**EXAMPLES["/v1/trifocal/from-cameras"], "view": view}
        got = problem(client.post("/v1/trifocal/from-cameras", json=body), 422)
        assert got["errors"][0]["loc"][:2] == ["body", "view"]


class TestRouting:
    """Unknown routes and methods."""

    def test_unknown_route_is_404(self, client: TestClient) -> None:
        for r in (client.get("/nope"), client.post("/v1/trifocal/nope", json={}),
                  client.get("/v2/trifocal/check")):
            got = problem(r, 404, "not_found")
            assert "nope" not in got["detail"]

    def test_wrong_method_is_405_with_allow(self, client: TestClient) -> None:
        r = client.get("/v1/trifocal/check")
        problem(r, 405, "method_not_allowed")
        assert r.headers["allow"] == "POST"
        r = client.post("/healthz", json={})
        problem(r, 405, "method_not_allowed")
        assert r.headers["allow"] == "GET"


class TestBodyLimits:
    """TRIFOCAL_MAX_BODY_BYTES and TRIFOCAL_MAX_SINGLE_BODY_BYTES."""

    def test_oversized_body_is_413(self, make_client: MakeClient) -> None:
        client = make_client(max_single_body_bytes=1000)
        body = {**EXAMPLES["/v1/cameras/analyze"], "pad": "x" * 2000}
        problem(client.post("/v1/cameras/analyze", json=body), 413, "body_too_large")

    def test_batch_routes_take_the_larger_limit(self, make_client: MakeClient) -> None:
        # the fixed-size routes take max_single_body_bytes, the batch routes max_body_bytes
        client = make_client(max_single_body_bytes=1000, max_body_bytes=100_000)
        body = {**EXAMPLES["/v1/trifocal/transfer/lines"]}
        body["lines_j"] = body["lines_j"] * 100
        body["lines_k"] = body["lines_k"] * 100
        assert client.post("/v1/trifocal/transfer/lines", json=body).status_code == 200
        body["lines_j"] = body["lines_j"] * 100
        body["lines_k"] = body["lines_k"] * 100
        problem(client.post("/v1/trifocal/transfer/lines", json=body), 413, "body_too_large")

    def test_oversized_chunked_body_is_413(self, make_client: MakeClient) -> None:
        client = make_client(max_single_body_bytes=1000)

        def chunks() -> Any:
            for _ in range(10):
                yield b" " * 300

        r = client.post("/v1/cameras/analyze", content=chunks(), headers=JSON)
        problem(r, 413, "body_too_large")

    def test_chunked_body_under_the_limit_is_read(self, make_client: MakeClient) -> None:
        client = make_client(max_single_body_bytes=1000)
        raw = CAMERA.encode()

        def chunks() -> Any:
            yield raw[:10]
            yield raw[10:]

        assert client.post("/v1/cameras/analyze", content=chunks(), headers=JSON).status_code == 200


class TestErrors:
    """Failures of the core: problems, never internals."""

    def test_non_finite_result_is_a_422_not_a_500(self,
        client: TestClient, monkeypatch: pytest.MonkeyPatch
    ) -> None:
        # Should the core ever overflow, the response model refuses the NaN and says why.
        def overflowing(a: Any, b: Any) -> Any:
            return geometry.operations.LineResult(np.full(6, np.nan), geometry.Diagnostics())

        monkeypatch.setattr(geometry, "join_points", overflowing)
        r = client.post("/v1/lines/join", json=EXAMPLES["/v1/lines/join"])
        problem(r, 422, "non_finite_result")
        no_non_finite(r.text)

    def test_unexpected_error_is_a_500_without_internals(self,
        client: TestClient, monkeypatch: pytest.MonkeyPatch
    ) -> None:
        def broken(camera: Any) -> Any:
            raise RuntimeError("secret detail from /srv/app/geometry.py")

        monkeypatch.setattr(geometry, "analyze_camera", broken)
        r = client.post("/v1/cameras/analyze", json=EXAMPLES["/v1/cameras/analyze"])
        got = problem(r, 500, "internal_error")
        assert "secret" not in r.text and "/srv" not in r.text and "Traceback" not in r.text
        assert set(got) == {"type", "title", "status", "detail", "code"}
        assert r.headers["x-content-type-options"] == "nosniff"


NAN, INF = float("nan"), float("inf")
JOIN = "/v1/lines/join"


def _joined(monkeypatch: pytest.MonkeyPatch, line: list[float],
            diagnostics: geometry.Diagnostics | None = None) -> None:
    """/v1/lines/join's core made to give ``line`` (and ``diagnostics``)."""
    real = geometry.join_points

    def fake(a: Any, b: Any) -> Any:
        r = real(a, b)
        return dataclasses.replace(r, line=np.asarray(line),
                                   diagnostics=diagnostics or r.diagnostics)

    monkeypatch.setattr(geometry, "join_points", fake)


class TestLinesJoinNonFinite:
    """The routes write their answers with orjson, which would turn NaN into null: a number
    that is not finite, wherever orjson would write its null, is refused."""

    @pytest.mark.parametrize("line", [[NAN, 0, 0, 0, 0, 1.0], [1.0, 0, 0, 0, 0, INF],
                                      [1.0, 0, NAN, 0, 0, 0]])
    def test_a_number_of_the_answer(self, client: TestClient,
                                    monkeypatch: pytest.MonkeyPatch, line: list[float]) -> None:
        _joined(monkeypatch, line)
        r = client.post(JOIN, json=EXAMPLES[JOIN])
        assert r.status_code == 422 and r.json()["code"] == "non_finite_result"

    def test_a_condition_number(self, client: TestClient,
                                monkeypatch: pytest.MonkeyPatch) -> None:
        _joined(monkeypatch, [1.0, 0, 0, 0, 0, 0], geometry.Diagnostics(condition={"a": INF}))
        r = client.post(JOIN, json=EXAMPLES[JOIN])
        assert r.status_code == 422 and r.json()["code"] == "non_finite_result"

    def test_the_words_null_lines_are_no_refusal(self, client: TestClient,
                                                 monkeypatch: pytest.MonkeyPatch) -> None:
        _joined(monkeypatch, [1.0, 0, 0, 0, 0, 0],
                geometry.Diagnostics(warnings=["of null lines", "null"]))
        r = client.post(JOIN, json=EXAMPLES[JOIN])
        assert r.status_code == 200
        assert r.json()["diagnostics"]["warnings"] == ["of null lines", "null"]


class TestLinesInnerNonFinite:
    """A field whose value is a number (orjson's null after a colon)."""

    def test_a_scalar_value(self, client: TestClient, monkeypatch: pytest.MonkeyPatch) -> None:
        real = geometry.inner_product
        monkeypatch.setattr(geometry, "inner_product",
                            lambda a, b: dataclasses.replace(real(a, b), value=NAN))
        r = client.post("/v1/lines/inner", json=EXAMPLES["/v1/lines/inner"])
        assert r.status_code == 422 and r.json()["code"] == "non_finite_result"


class TestTransferLinesNonFinite:
    """A transfer answer holds one null per item by design (its vector where undefined, its
    degeneracy where defined): a non-finite number beyond those is refused all the same."""

    LINES = "/v1/trifocal/transfer/lines"

    def _transferred(self, monkeypatch: pytest.MonkeyPatch, bad: list[int],
                     undefined: list[int]) -> None:
        real = geometry.lines_transfer

        def fake(*args: Any) -> Any:
            r = real(*args)
            t = r.transfer
            values, defined = t.values.copy(), t.defined.copy()
            codes = t.codes.copy()
            values[bad] = NAN
            values[undefined] = 0.0
            defined[undefined] = False
            codes[undefined] = 2                        # epipolar_lines_of_view_i
            return dataclasses.replace(r, transfer=dataclasses.replace(
                t, values=values, defined=defined, codes=codes))

        monkeypatch.setattr(geometry, "lines_transfer", fake)

    @pytest.mark.parametrize(("bad", "undefined", "status"), [
        ([], [], 200), ([], [0], 200), ([], [0, 1], 200),
        ([0], [], 422), ([1], [0], 422), ([0], [1], 422)])
    def test_nulls_beyond_the_designed_ones(self, client: TestClient,
                                            monkeypatch: pytest.MonkeyPatch, bad: list[int],
                                            undefined: list[int], status: int) -> None:
        body = dict(EXAMPLES[self.LINES])
        body["lines_j"] = body["lines_j"][:1] * 2
        body["lines_k"] = body["lines_k"][:1] * 2
        self._transferred(monkeypatch, bad, undefined)
        r = client.post(self.LINES, json=body)
        assert r.status_code == status, r.text
        no_non_finite(r.text)
        if status == 200:
            lines = r.json()["lines_i"]
            assert [x is None for x in lines] == [i in undefined for i in range(2)]
            assert [c is None for c in r.json()["degeneracies"]] == [
                i not in undefined for i in range(2)]
        else:
            assert r.json()["code"] == "non_finite_result"
