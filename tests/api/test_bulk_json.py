"""The transfer routes parse their JSON bodies with orjson (``_bulk.loads``): the same values
as json.loads, which FastAPI uses, on every document orjson reads, and json.loads itself on
the rest, so that the answers, refusals included, are those of FastAPI's own parse."""

from __future__ import annotations

import json
import struct
from typing import Any

import pytest
from fastapi.testclient import TestClient
from hypothesis import given, settings
from hypothesis import strategies as st

from app.routers import _bulk
from tests.api.api_examples import EXAMPLES

TRANSFERS = ["/v1/trifocal/transfer/lines", "/v1/trifocal/transfer/points",
             "/v1/epipolar/transfer"]


def same_value(a: Any, b: Any) -> bool:
    """Equal as JSON values, floats to the bit (the sign of zero included)."""
    if isinstance(a, float) or isinstance(b, float):
        return (type(a) is type(b) and struct.pack("<d", a) == struct.pack("<d", b))
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(same_value(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, dict) and isinstance(b, dict):
        return list(a) == list(b) and all(same_value(a[k], b[k]) for k in a)
    return type(a) is type(b) and a == b


doubles = st.floats(allow_nan=False, allow_infinity=False)
values = st.recursive(
    st.none() | st.booleans() | doubles | st.integers(-(2**63), 2**64 - 1) | st.text(),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(), inner, max_size=4),
    max_leaves=20)


@settings(max_examples=300, deadline=None)
@given(values)
def test_loads_reads_what_json_dumps_writes_as_json_loads_does(value: Any) -> None:
    raw = json.dumps(value, allow_nan=False).encode()
    assert same_value(_bulk.loads(raw), json.loads(raw))


digits = st.text("0123456789", min_size=1, max_size=30)


@settings(max_examples=500, deadline=None)
@given(sign=st.sampled_from(["", "-"]), whole=digits, frac=st.none() | digits,
       exp=st.none() | st.integers(-400, 400))
def test_number_literals_are_the_same_double_or_left_to_json_loads(
        sign: str, whole: str, frac: str | None, exp: int | None) -> None:
    """Every JSON number literal: orjson's double is json.loads's (correctly rounded, the
    subnormals and the edge of overflow included), or orjson declines it."""
    whole = whole.lstrip("0") or "0"
    text = sign + whole + ("." + frac if frac else "") + (f"e{exp}" if exp is not None else "")
    raw = f"[{text}]".encode()
    ours, theirs = _bulk.loads(raw), json.loads(raw)
    if ours is None:
        return
    (a,), (b,) = ours, theirs
    if isinstance(b, int) and not -(2**63) <= b < 2**64:
        assert a == float(b)                  # past 64 bits: the nearest double
    else:
        assert same_value(a, b)


@pytest.mark.parametrize("raw", [b"[NaN]", b"[Infinity]", b"[1e400]", b'["\\ud800"]',
                                 "[1.5]".encode("utf-16"), b"\xef\xbb\xbf[1]", b"[1,]"])
def test_what_orjson_declines_is_left_to_json_loads(raw: bytes) -> None:
    assert _bulk.loads(raw) is None


def _bodies() -> list[tuple[str, bytes]]:
    out = []
    for path in TRANSFERS:
        good = json.dumps(EXAMPLES[path]).encode()
        out += [(path, good), (path, good.replace(b"]]", b", NaN]]", 1)),
                (path, good.replace(b"0", b"1e400", 1)), (path, good[:-1]),
                (path, json.dumps(EXAMPLES[path]).encode("utf-16")),
                (path, b'{"tensor": null}'), (path, b"null"), (path, b"[]")]
    return out


@pytest.mark.parametrize(("path", "raw"), _bodies())
def test_transfer_answers_are_those_of_fastapis_parse(client: TestClient, path: str,
                                                      raw: bytes,
                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    headers = {"content-type": "application/json"}
    ours = client.post(path, content=raw, headers=headers)
    monkeypatch.setattr(_bulk, "loads", lambda raw: None)     # FastAPI's json.loads only
    theirs = client.post(path, content=raw, headers=headers)
    assert (ours.status_code, ours.content) == (theirs.status_code, theirs.content)
