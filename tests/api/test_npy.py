"""check/batch in numpy's .npy format: same verdicts as JSON, strict about what it reads."""

from __future__ import annotations

import io

import numpy as np
import pytest

from app.geometry import check_tensors
from app.geometry.trifocal import trifocal_from_cameras
from tests.api.npy_bodies import claiming, npy

NPY = "application/x-npy"
URL = "/v1/trifocal/check/batch"


@pytest.fixture
def tensors() -> np.ndarray:
    rng = np.random.default_rng(5)
    good = trifocal_from_cameras(rng.normal(size=(4, 3, 3, 4))).tensor
    return np.concatenate([good, rng.normal(size=(3, 3, 3, 3))])


class TestTrifocalCheckBatch:
    """POST /v1/trifocal/check/batch in application/x-npy."""

    def test_npy_in_npy_out_equals_the_core(self, client, tensors):
        r = client.post(URL, content=npy(tensors), headers={"content-type": NPY, "accept": NPY})
        assert r.status_code == 200 and r.headers["content-type"] == NPY
        out = np.load(io.BytesIO(r.content), allow_pickle=False)
        core = check_tensors(tensors)
        np.testing.assert_array_equal(out["is_trifocal"], core.is_trifocal)
        np.testing.assert_array_equal(out["distance"], core.projection.distance)
        for family in core.algebraic.max:
            np.testing.assert_array_equal(out[f"{family}_max"], core.algebraic.max[family])
        np.testing.assert_array_equal(out["theorem4_certified"], core.algebraic.theorem4.certified)

    def test_npy_and_json_bodies_give_the_same_json(self, client, tensors):
        a = client.post(URL, content=npy(tensors), headers={"content-type": NPY})
        b = client.post(URL, json={"tensors": tensors.tolist()})
        assert a.status_code == b.status_code == 200
        assert a.json() == b.json()

    def test_json_body_with_npy_answer_and_query_options(self, client, tensors):
        r = client.post(URL + "?distance=false&tolerance=1e-6", content=npy(tensors),
                        headers={"content-type": NPY, "accept": NPY})
        out = np.load(io.BytesIO(r.content))
        # the same fields with and without the distance: NaN where it was not computed (null
        # in JSON), as the OpenAPI says
        assert "distance" in out.dtype.names
        assert np.isnan(out["distance"]).all()
        np.testing.assert_array_equal(out["is_trifocal"], [True] * 4 + [False] * 3)
        r = client.post(URL, json={"tensors": tensors.tolist(), "distance": False},
                        headers={"accept": NPY})
        assert r.headers["content-type"] == NPY

    @pytest.mark.parametrize("body, status, words", [
        (b"garbage", 400, "not an .npy file"),
        (b"\x93NUMPY\x01\x00garbage", 400, "cannot be read"),
        (npy(np.zeros((2, 3, 3))), 422, "shape (N, 3, 3, 3)"),
        (npy(np.zeros((0, 3, 3, 3))), 422, "N >= 1"),
        (npy(np.array(["a"] * 27).reshape(1, 3, 3, 3)), 422, "real numbers"),
        (npy(np.full((1, 3, 3, 3), np.nan)), 422, "non-finite"),
        (npy(np.zeros((1, 3, 3, 3))), 422, "zero"),
    ])
    def test_bad_npy_bodies_are_problems(self, client, body, status, words):
        r = client.post(URL, content=body, headers={"content-type": NPY})
        assert r.status_code == status
        assert r.headers["content-type"].startswith("application/problem+json")
        assert words in r.json()["detail"]

    @pytest.mark.parametrize("body, what", [
        (claiming(10**11, np.ones((1, 3, 3, 3))),
         "a header claiming 10^11 tensors over the data of one"),
        (claiming(10**4, np.ones((1, 3, 3, 3))),
         "a header claiming 10,000 tensors over the data of one"),
        (npy(np.ones((2, 3, 3, 3)))[:-8], "data cut short"),
        (npy(np.ones((2, 3, 3, 3))) + b"\0" * 8, "bytes after the data"),
    ])
    def test_npy_data_must_match_its_header(self, client, body, what):
        r = client.post(URL, content=body, headers={"content-type": NPY})
        assert r.status_code == 400, what
        assert r.json()["code"] == "malformed_npy"
        assert "bytes of data" in r.json()["detail"]

    def test_npy_layouts_and_dtypes_read_as_the_same_tensors(self, client, tensors):
        """Fortran order, big-endian, float32 and the 2.0 header all give the C-order float64
        answer (float32 with its own rounding)."""
        want = client.post(URL, content=npy(tensors), headers={"content-type": NPY}).json()
        v2 = io.BytesIO()
        np.lib.format.write_array(v2, tensors, version=(2, 0))
        for body in (npy(np.asfortranarray(tensors)), npy(tensors.astype(">f8")), v2.getvalue()):
            r = client.post(URL, content=body, headers={"content-type": NPY})
            assert r.status_code == 200 and r.json() == want
        r = client.post(URL, content=npy(tensors.astype(np.float32)), headers={"content-type": NPY})
        t32 = tensors.astype(np.float32).astype(np.float64)
        assert r.json() == client.post(URL, json={"tensors": t32.tolist()}).json()

    @pytest.mark.parametrize("accept, answer", [
        (NPY, NPY),
        (f"{NPY}, */*", NPY),
        (f"application/json, {NPY}", "application/json"),     # as generated clients send it
        (f"{NPY}, application/json", "application/json"),
        (f"{NPY};q=0.5, application/json", "application/json"),
        (f"application/json;q=0.9, {NPY};q=1.0", NPY),
        (f"{NPY};q=0", "application/json"),
        (f"{NPY};q=0, */*", "application/json"),
        (f"{NPY};q=oops", NPY),
        ("*/*", "application/json"),
        ("", "application/json"),
    ])
    def test_accept_chooses_the_answer_format(self, client, tensors, accept, answer):
        r = client.post(URL, content=npy(tensors), headers={"content-type": NPY, "accept": accept})
        assert r.status_code == 200 and r.headers["content-type"] == answer

    def test_object_arrays_are_never_unpickled(self, client):
        r = client.post(URL, content=npy(np.array([{"x": 1}], dtype=object)),
                        headers={"content-type": NPY})
        assert r.status_code == 400

    def test_npy_batch_limit(self, make_client, tensors):
        c = make_client(max_batch_items=3)
        r = c.post(URL, content=npy(tensors), headers={"content-type": NPY})
        assert r.status_code == 422 and r.json()["code"] == "too_many_items"

    def test_invalid_query_options_are_refused_for_any_body(self, client, tensors):
        r = client.post(URL + "?tolerance=2", json={"tensors": tensors.tolist()})
        assert r.status_code == 422
        assert r.json()["errors"][0]["loc"] == ["query", "tolerance"]

    def test_openapi_declares_both_content_types(self, client):
        op = client.get("/openapi.json").json()["paths"][URL]["post"]
        assert set(op["requestBody"]["content"]) == {"application/json", NPY}
        assert NPY in op["responses"]["200"]["content"]
