"""check/batch in .npy says what it takes and answers the same fields as JSON (issue 28,
item 6): every input form the OpenAPI lists is read as its float64 values, every form it
refuses is refused, and the answer's fields do not depend on the options."""

from __future__ import annotations

import io
from typing import Any

import numpy as np
import pytest

from app.geometry.trifocal import trifocal_from_cameras
from app.main import create_app
from tests.api.npy_bodies import npy

NPY = "application/x-npy"
URL = "/v1/trifocal/check/batch"
T = trifocal_from_cameras(np.random.default_rng(8).normal(size=(3, 3, 3, 4))).tensor


def _answer(client: Any, body: bytes, query: str = "") -> np.ndarray:
    r = client.post(URL + query, content=body, headers={"content-type": NPY, "accept": NPY})
    assert r.status_code == 200, r.text
    out: np.ndarray = np.load(io.BytesIO(r.content), allow_pickle=False)
    return out


def _same_values(dtype: str) -> np.ndarray:
    """T in ``dtype``, and T as the service must read it (the same values in float64)."""
    if np.dtype(dtype).kind in "iu":
        return np.round(T * 100).astype(dtype)
    return T.astype(dtype)


class TestTrifocalCheckBatch:
    """The .npy forms check/batch's OpenAPI says it reads, and its answer's fields."""

    @pytest.mark.parametrize("dtype", ["<f8", ">f8", "<f4", ">f4", "<f2", "<i2", ">i4", "<u8",
                                       "i1"])
    @pytest.mark.parametrize("fortran", [False, True])
    def test_each_listed_form_reads_as_its_float64_values(self, client: Any, dtype: str,
                                                          fortran: bool) -> None:
        sent = _same_values(dtype)
        body = npy(np.asfortranarray(sent) if fortran else np.ascontiguousarray(sent))
        reference = _answer(client, npy(sent.astype(np.float64)))
        np.testing.assert_array_equal(_answer(client, body), reference)

    @pytest.mark.parametrize("array", [np.ones((1, 3, 3, 3), bool), np.ones((1, 3, 3, 3), complex),
                                       np.zeros((1, 3, 3, 3), [("a", "<f8")])])
    def test_each_refused_form_is_refused(self, client: Any, array: np.ndarray) -> None:
        r = client.post(URL, content=npy(array), headers={"content-type": NPY})
        assert r.status_code == 422
        assert r.json()["code"] == "invalid_input"

    def test_the_openapi_lists_what_is_read(self) -> None:
        spec = create_app().openapi()["paths"]
        for path in (URL, "/v1/trifocal/transfer/lines", "/v1/trifocal/transfer/points",
                     "/v1/epipolar/transfer"):
            words = spec[path]["post"]["requestBody"]["content"][NPY]["schema"]["description"]
            for form in ("float16, float32, float64", "signed or unsigned integers",
                         "little- or big-endian", "Fortran order", "Refused: bool, complex"):
                assert form in words, (path, form)
            assert "float64 array" not in spec[path]["post"]["description"]

    def test_the_fields_do_not_depend_on_the_distance_option(self, client: Any) -> None:
        with_distance = _answer(client, npy(T))
        without = _answer(client, npy(T), "?distance=false")
        assert with_distance.dtype == without.dtype
        assert np.isfinite(with_distance["distance"]).all()
        assert np.isnan(without["distance"]).all()          # JSON says null
        r = client.post(URL, json={"tensors": T.tolist(), "distance": False})
        assert [x["distance"] for x in r.json()["results"]] == [None] * len(T)
        words = create_app().openapi()["paths"][URL]["post"]["responses"]["200"]["content"][NPY]
        assert "distance is NaN where it was not computed" in words["schema"]["description"]
