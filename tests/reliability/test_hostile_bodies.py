"""Hostile bodies beyond tests/api/test_hostile.py: .npy bodies of every wrong kind, odd
encodings and content types, query options; each answer checked against the contract."""

from __future__ import annotations

import io
import json
import warnings
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest

with warnings.catch_warnings():
    warnings.filterwarnings("ignore", message="Using `httpx` with `starlette.testclient`")
    from fastapi.testclient import TestClient

from app.main import create_app
from app.settings import Settings
from tests.api.npy_bodies import claiming as npy_claiming
from tests.reliability.contract import openapi, parse_finite, validator

BATCH = "/v1/trifocal/check/batch"
TENSOR = openapi()["components"]["schemas"]["TensorCheckRequest"]["examples"][0]["tensor"]
JSON_BODY = json.dumps({"tensors": [TENSOR]}).encode()
JSON = "application/json"
NPY = "application/x-npy"


@pytest.fixture(scope="module")
def client() -> Iterator[TestClient]:
    settings = Settings(api_key=None, cors_origins=[], request_timeout_s=30.0)
    with TestClient(create_app(settings), raise_server_exceptions=False) as c:
        yield c


def npy(array: Any) -> bytes:
    buffer = io.BytesIO()
    np.save(buffer, array, allow_pickle=False)
    return buffer.getvalue()


T1 = np.array(TENSOR, dtype=float)[None]


def claiming(n: int) -> bytes:
    """T1's data under an .npy header that says it holds n tensors."""
    return npy_claiming(n, T1)

# (name, body, content-type, accept, query, status, code)
CASES: list[tuple[str, bytes, str | None, str | None, str, int, str | None]] = [
    ("npy float64", npy(T1), NPY, None, "", 200, None),
    ("npy float16", npy(T1.astype(np.float16)), NPY, None, "", 200, None),
    ("npy big-endian", npy(T1.astype(">f8")), NPY, None, "", 200, None),
    ("npy Fortran order", npy(np.asfortranarray(T1)), NPY, None, "", 200, None),
    ("npy int8", npy(np.ones((1, 3, 3, 3), np.int8)), NPY, None, "", 200, None),
    ("npy uint64 max", npy(np.full((1, 3, 3, 3), 2**64 - 1, np.uint64)), NPY, None, "", 200,
     None),
    ("npy times 1e308", npy(T1 * 1e308), NPY, None, "", 200, None),
    ("npy subnormal", npy(T1 * 5e-324), NPY, None, "", 200, None),
    ("npy no distance", npy(T1), NPY, None, "?distance=false", 200, None),
    ("npy NaN", npy(np.full((1, 3, 3, 3), np.nan)), NPY, None, "", 422, "invalid_input"),
    ("npy Infinity", npy(np.full((1, 3, 3, 3), -np.inf)), NPY, None, "", 422, "invalid_input"),
    ("npy longdouble past float64", npy(T1.astype(np.longdouble) * 1e308 * 1e10), NPY, None,
     "", 422, "invalid_input"),
    ("npy zero tensor", npy(np.zeros((1, 3, 3, 3))), NPY, None, "", 422, "zero_vector"),
    ("npy no tensor", npy(np.zeros((0, 3, 3, 3))), NPY, None, "", 422, "invalid_input"),
    ("npy wrong shape", npy(np.ones((3, 3, 3))), NPY, None, "", 422, "invalid_input"),
    ("npy bool", npy(np.ones((1, 3, 3, 3), bool)), NPY, None, "", 422, "invalid_input"),
    ("npy complex", npy(np.ones((1, 3, 3, 3), complex)), NPY, None, "", 422, "invalid_input"),
    ("npy structured", npy(np.zeros((1, 3, 3, 3), [("a", "f8")])), NPY, None, "", 422,
     "invalid_input"),
    ("npy truncated", npy(T1)[:-8], NPY, None, "", 400, "malformed_npy"),
    ("npy bytes after the data", npy(T1) + b"\0" * 216, NPY, None, "", 400, "malformed_npy"),
    ("npy header claiming 10^11 tensors", claiming(10**11), NPY, None, "", 400,
     "malformed_npy"),
    ("npy header claiming the item limit", claiming(100_000), NPY, None, "", 400,
     "malformed_npy"),
    ("npy magic only", b"\x93NUMPY", NPY, None, "", 400, "malformed_npy"),
    ("npy bad header", b"\x93NUMPY\x03\x00\x10\x00\x00\x00{'descr': 1}    \n", NPY, None, "",
     400, "malformed_npy"),
    ("JSON sent as npy", JSON_BODY, NPY, None, "", 400, "malformed_npy"),
    ("empty npy body", b"", NPY, None, "", 400, "malformed_npy"),
    ("tolerance NaN in the query", npy(T1), NPY, None, "?tolerance=nan", 422, "invalid_input"),
    ("tolerance 0 in the query", npy(T1), NPY, None, "?tolerance=0", 422, "invalid_input"),
    ("distance not a boolean", JSON_BODY, JSON, None, "?distance=maybe", 422, "invalid_input"),
    ("JSON out as npy", JSON_BODY, JSON, NPY, "", 200, None),
    ("+json content type", JSON_BODY, "application/vnd.trifocal+json", None, "", 200, None),
    ("JSON with a BOM", b"\xef\xbb\xbf" + JSON_BODY, JSON, None, "", 200, None),
    ("JSON in UTF-16", json.dumps({"tensors": [TENSOR]}).encode("utf-16"),
     "application/json; charset=utf-16", None, "", 200, None),
    ("JSON as text, npy wanted", JSON_BODY, "text/plain", NPY, "", 415,
     "unsupported_media_type"),
    ("no content type, npy wanted", JSON_BODY, None, NPY, "", 415, "unsupported_media_type"),
    ("malformed JSON, npy wanted", b"{", JSON, NPY, "", 400, "malformed_json"),
    ("wrong JSON, npy wanted", b'{"tensors": 1}', JSON, NPY, "", 422, "invalid_input"),
]


class TestCheckBatchBodies:
    @pytest.mark.parametrize(("name", "body", "content_type", "accept", "query", "status", "code"),
                             CASES, ids=[c[0] for c in CASES])
    def test_check_batch_bodies(self, client: TestClient, name: str, body: bytes,
                                content_type: str | None, accept: str | None, query: str,
                                status: int, code: str | None) -> None:
        headers = {k: v for k, v in (("content-type", content_type), ("accept", accept)) if v}
        r = client.post(BATCH + query, content=body, headers=headers)
        assert r.status_code == status, r.text[:400]
        media = r.headers["content-type"]
        if status == 200 and accept == NPY:
            assert media == NPY
            out = np.load(io.BytesIO(r.content), allow_pickle=False)
            assert out.shape == (1,) and bool(out["is_trifocal"][0])
            return
        parsed = parse_finite(r.content)
        assert not list(validator(BATCH, status, media).iter_errors(parsed))
        if code is not None:
            assert parsed["code"] == code

