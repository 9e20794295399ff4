"""The fixed-size JSON routes validate a JSON body straight from its bytes and leave every body
their model refuses to FastAPI, which words the refusal (app/routers/_single.py): whichever
way a request goes, its answer is that of FastAPI's own reading of the body (json.loads,
then the model). The transfers likewise, a small body against the same body padded past
the size they validate on the event loop. And every route is found as Starlette would
find it (app/routers/_index.py looks the literal paths up)."""

from __future__ import annotations

import json
import warnings
from collections.abc import Iterator
from typing import Any, get_type_hints

import pytest
from fastapi.routing import APIRoute
from pydantic import BaseModel, ValidationError

with warnings.catch_warnings():
    warnings.filterwarnings("ignore", message="Using `httpx` with `starlette.testclient`")
    from fastapi.testclient import TestClient

from app.main import create_app
from app.settings import Settings
from tests.api.api_examples import EXAMPLES

FIXED_SIZE = ["/v1/fundamental/compatible", "/v1/fundamental/from-cameras",
              "/v1/lines/inner", "/v1/lines/join", "/v1/lines/meet", "/v1/trifocal/check",
              "/v1/trifocal/decompose", "/v1/trifocal/from-cameras"]
TRANSFERS = ("/v1/trifocal/transfer/lines", "/v1/trifocal/transfer/points",
             "/v1/epipolar/transfer")
# path -> the request model of its endpoint
REQUEST_MODELS = {r.path: get_type_hints(r.endpoint)["body"] for r in create_app(Settings()).routes
                  if isinstance(r, APIRoute) and r.path in FIXED_SIZE}


def _strings(x: Any) -> Any:
    """``x`` with each number written as a string."""
    if isinstance(x, list):
        return [_strings(v) for v in x]
    return str(x) if isinstance(x, int | float) and not isinstance(x, bool) else x


def _variants(example: dict[str, Any]) -> Iterator[tuple[str, bytes, str]]:
    good = json.dumps(example).encode()
    yield "example", good, "application/json"
    yield "charset", good, "application/json; charset=utf-8"
    yield "+json", good, "application/problem+json"
    yield "no type", good, ""
    yield "text", good, "text/plain"
    yield "empty", b"", "application/json"
    yield "not JSON", b"{", "application/json"
    yield "BOM", b"\xef\xbb\xbf" + good, "application/json"
    yield "NaN", good.replace(b"1", b"NaN", 1), "application/json"
    yield "1e400", good.replace(b"1", b"1e400", 1), "application/json"
    yield "array", b"[1, 2]", "application/json"
    yield "extra field", json.dumps({**example, "pad": 1}).encode(), "application/json"
    key = next(iter(example))
    yield "strings", json.dumps({**example, key: _strings(example[key])}).encode(), \
        "application/json"
    yield "missing", json.dumps({k: v for k, v in example.items() if k != key}).encode(), \
        "application/json"
    yield "duplicate key", good[:-1] + b", " + json.dumps({key: example[key]}).encode()[1:], \
        "application/json"
    yield "big integer", good.replace(b"1", b"1" + b"0" * 30, 1), "application/json"


def fastapis_reading(model: type[BaseModel], raw: bytes, ctype: str) -> BaseModel | None:
    """The body FastAPI reads from ``raw`` sent as ``ctype``; None where it refuses it."""
    media = ctype.split(";")[0].strip()
    if not (media == "application/json" or media.endswith("+json")):
        return None
    try:
        return model.model_validate(json.loads(raw))
    except (ValueError, ValidationError):
        return None


class TestFixedSizeRoutes:
    """Each fixed-size route, every variant of its example."""

    @pytest.mark.parametrize("path", FIXED_SIZE)
    def test_answers_are_those_of_fastapis_reading(self, client: TestClient,
                                                   path: str) -> None:
        for name, raw, ctype in _variants(EXAMPLES[path]):
            headers = {"content-type": ctype} if ctype else {}
            r = client.post(path, content=raw, headers=headers)
            read = fastapis_reading(REQUEST_MODELS[path], raw, ctype)
            if read is None:
                assert 400 <= r.status_code < 500, name
                assert r.headers["content-type"] == "application/problem+json", name
                continue
            same = client.post(path, content=read.model_dump_json(),
                               headers={"content-type": "application/json"})
            assert (r.status_code, r.content) == (same.status_code, same.content), name
            assert r.headers["content-type"] == same.headers["content-type"], name


class TestRouting:
    """Every path of the OpenAPI, an unknown one, and the docs' assets (a Mount)."""

    def test_every_path_is_found_with_its_methods(self, client: TestClient) -> None:
        paths = client.get("/openapi.json").json()["paths"]
        for path, operations in paths.items():
            for method in ("get", "post", "put"):
                r = client.request(method, path, json=EXAMPLES.get(path, {}))
                if method in operations:
                    assert r.status_code == 200, (method, path)
                else:
                    assert r.status_code == 405, (method, path)
        assert client.post("/v1/nowhere", json={}).status_code == 404
        assert client.get("/docs/assets/swagger-ui.css").status_code == 200


PAD = b" " * (70 * 1024)     # past the size the transfers validate on the event loop


class TestTransfers:
    """The three transfers, small bodies against large ones."""

    @pytest.mark.parametrize("path", TRANSFERS)
    def test_small_transfers_answer_the_same_as_large_ones(self, path: str) -> None:
        """A small body is validated from its bytes on the event loop; the same body padded with
        whitespace past 64 KiB is parsed and validated in the thread pool, its errors capped."""
        example = EXAMPLES[path]
        first, second = (k for k in example if isinstance(example[k], list)
                         and k not in ("tensor", "cameras"))
        bodies = [(name, raw, ctype) for name, raw, ctype in _variants(example)
                  if raw.lstrip()[:1] == b"{" and name != "not JSON"]   # (its error's position)
        four = {**example, first: example[first] * 2, second: example[second] * 2}
        bodies.append(("over the limit", json.dumps(four).encode(), "application/json"))
        uneven = {**example, first: example[first][:1]}
        bodies.append(("lengths differ", json.dumps(uneven).encode(), "application/json"))
        with TestClient(create_app(Settings(max_batch_items=3)),
                        raise_server_exceptions=False) as client:
            for name, raw, ctype in bodies:
                headers = {"content-type": ctype} if ctype else {}
                a = client.post(path, content=raw, headers=headers)
                b = client.post(path, content=raw + PAD, headers=headers)
                assert (a.status_code, a.content) == (b.status_code, b.content), name


BATCH_ROUTES = ("/v1/trifocal/check/batch", "/v1/trifocal/estimate", *TRANSFERS)


class TestBatchRoutes:
    """check/batch, estimate and the transfers: a body FastAPI reads itself (UTF-16, a
    byte-order mark) reaches the same endpoint as the route class's own reading."""

    @pytest.mark.parametrize("path", BATCH_ROUTES)
    def test_odd_encodings_answer_the_same_bytes(self, client: TestClient, path: str) -> None:
        text = json.dumps(EXAMPLES[path])
        headers = {"content-type": "application/json"}
        plain = client.post(path, content=text.encode(), headers=headers)
        assert plain.status_code == 200
        for raw in (text.encode("utf-16"), b"\xef\xbb\xbf" + text.encode()):
            other = client.post(path, content=raw, headers=headers)
            assert (other.status_code, other.content) == (plain.status_code, plain.content)
            assert other.headers["content-type"] == plain.headers["content-type"]
