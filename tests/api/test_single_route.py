"""The fixed-size JSON routes answer the same bytes whether a request goes the short way
(app/routers/_single.py: the model validated from the body's bytes) or FastAPI's."""

from __future__ import annotations

import json
import warnings
from collections.abc import Iterator
from typing import Any

import pytest

with warnings.catch_warnings():
    warnings.filterwarnings("ignore", message="Using `httpx` with `starlette.testclient`")
    from fastapi.testclient import TestClient

from app.main import create_app
from app.routers import _single
from app.routers._single import SingleBodyRoute, single_body_model
from app.settings import Settings
from tests.api.api_examples import EXAMPLES


def _app_routes(app: Any) -> list[str]:
    return sorted(r.path for r in app.routes
                  if isinstance(r, SingleBodyRoute) and single_body_model(r) is not None)


SHORT = _app_routes(create_app(Settings()))


@pytest.fixture(scope="module")
def both() -> Iterator[tuple[TestClient, TestClient]]:
    short = create_app(Settings())
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(_single, "single_body_model", lambda route: None)
        long = create_app(Settings())
    with TestClient(short, raise_server_exceptions=False) as a, \
            TestClient(long, raise_server_exceptions=False) as b:
        yield a, b


def test_the_fixed_size_routes_go_the_short_way() -> None:
    assert SHORT == ["/v1/fundamental/compatible", "/v1/fundamental/from-cameras",
                     "/v1/lines/inner", "/v1/lines/join",
                     "/v1/lines/meet", "/v1/trifocal/check", "/v1/trifocal/decompose",
                     "/v1/trifocal/from-cameras"]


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


@pytest.mark.parametrize("path", SHORT)
def test_both_ways_answer_the_same_bytes(both: tuple[TestClient, TestClient],
                                         path: str) -> None:
    short, long = both
    for name, raw, ctype in _variants(EXAMPLES[path]):
        headers = {"content-type": ctype} if ctype else {}
        a = short.post(path, content=raw, headers=headers)
        b = long.post(path, content=raw, headers=headers)
        assert (a.status_code, a.content) == (b.status_code, b.content), name
        assert a.headers.get("content-type") == b.headers.get("content-type"), name


def test_every_route_path_is_looked_up_not_searched() -> None:
    from app.routers._index import IndexedRouter, index_routes

    app = create_app(Settings())
    assert isinstance(app.router, IndexedRouter)
    assert app.router.middleware_stack.__func__ is IndexedRouter.app     # the one called
    indexed = set(index_routes(app.router.routes))
    assert set(create_app(Settings()).openapi()["paths"]) <= indexed
    assert not any(path.startswith("/docs/assets") for path in indexed)   # the Mount's


TRANSFERS = ("/v1/trifocal/transfer/lines", "/v1/trifocal/transfer/points",
             "/v1/epipolar/transfer")


PAD = b" " * (70 * 1024)     # past the size the transfers validate on the event loop


@pytest.mark.parametrize("path", TRANSFERS)
def test_small_transfers_answer_the_same_as_large_ones(path: str) -> None:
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
