"""The batch routes parse a large JSON body with orjson in the thread pool: the same values as
json.loads, which FastAPI uses, and json.loads itself where orjson declines a document, so
that the answers, refusals included, are those of FastAPI's own parse. Seen through the
service's transfer echo (it answers the body it validated) and the transfers: a body padded
with whitespace past 64 KiB goes that way, the same body unpadded the small way."""

from __future__ import annotations

import json
import struct
from collections.abc import Iterator
from typing import Any

import pytest
from fastapi.testclient import TestClient
from hypothesis import given, settings
from hypothesis import strategies as st

from app.main import create_app
from app.settings import Settings
from tests.api.api_examples import EXAMPLES

TRANSFERS = ["/v1/trifocal/transfer/lines", "/v1/trifocal/transfer/points",
             "/v1/epipolar/transfer"]
ECHO = "/v1/_baseline/echo-transfer-lines"
PAD = b" " * (70 * 1024)


def same_value(a: Any, b: Any) -> bool:
    """Equal as JSON values, floats to the bit (the sign of zero included)."""
    if isinstance(a, float) or isinstance(b, float):
        return (type(a) is type(b) and struct.pack("<d", a) == struct.pack("<d", b))
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(same_value(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, dict) and isinstance(b, dict):
        return list(a) == list(b) and all(same_value(a[k], b[k]) for k in a)
    return type(a) is type(b) and a == b


@pytest.fixture(scope="module")
def echo() -> Iterator[TestClient]:
    with TestClient(create_app(Settings(benchmark_routes=True)),
                    raise_server_exceptions=False) as client:
        yield client


def echoed(client: TestClient, literal: str) -> Any:
    """The first entry of the first line of view j in a large body, as the route read it
    (None when it refused the body)."""
    example = dict(EXAMPLES["/v1/trifocal/transfer/lines"])
    raw = json.dumps({**example, "lines_j": [[0.5, 1.0, 1.0]] + example["lines_j"][1:]})
    raw = raw.replace("0.5", literal, 1).encode() + PAD
    r = client.post(ECHO, content=raw, headers={"content-type": "application/json"})
    return r.json()["lines_j"][0][0] if r.status_code == 200 else None


digits = st.text("0123456789", min_size=1, max_size=30)


class TestEchoTransferLines:
    """Numbers of a large body, read back through the echo."""

    @settings(max_examples=300, deadline=None)
    @given(sign=st.sampled_from(["", "-"]), whole=digits, frac=st.none() | digits,
           exp=st.none() | st.integers(-400, 400))
    def test_number_literals_are_json_loads_doubles(self, echo: TestClient, sign: str,
                                                    whole: str, frac: str | None,
                                                    exp: int | None) -> None:
        """Every JSON number literal: the double json.loads reads (correctly rounded, the
        subnormals and the edge of overflow included), or a refusal where that is not a
        finite double."""
        whole = whole.lstrip("0") or "0"
        text = (sign + whole + ("." + frac if frac else "")
                + (f"e{exp}" if exp is not None else ""))
        theirs = float(json.loads(text))
        ours = echoed(echo, text)
        if ours is None:
            assert theirs in (float("inf"), float("-inf"))
        else:
            assert same_value(float(ours), theirs)


def _bodies() -> list[tuple[str, bytes]]:
    out = []
    for path in TRANSFERS:
        good = json.dumps(EXAMPLES[path]).encode()
        out += [(path, good), (path, good.replace(b"]]", b", NaN]]", 1)),
                (path, good.replace(b"0", b"1e400", 1)),
                (path, b'{"tensor": null}'), (path, json.dumps(EXAMPLES[path]).replace(
                    "1", "1" + "0" * 30, 1).encode()), (path, b'{"\\ud800": 1}')]
    return out


class TestTransfers:
    """The transfers, large bodies against small ones."""

    @pytest.mark.parametrize(("path", "raw"), _bodies())
    def test_answers_are_those_of_fastapis_parse(self, client: TestClient, path: str,
                                                 raw: bytes) -> None:
        headers = {"content-type": "application/json"}
        small = client.post(path, content=raw, headers=headers)
        large = client.post(path, content=raw + PAD, headers=headers)
        assert (small.status_code, small.content) == (large.status_code, large.content)


# What a hostile or careless body may hold where the transfers expect numbers: strings with
# quotes, backslashes and brackets in them (the split's scan must step over those), other
# JSON values, NaN and Infinity (which orjson declines and json.loads reads), objects, and
# keys given twice.
_TEXT = st.text(alphabet='ab"\\[]{},: \u00e9\n', max_size=6)
_LEAF = st.one_of(st.floats(),
                  st.integers(-10**20, 10**20), _TEXT, st.booleans(), st.none())
_VALUE = st.recursive(_LEAF, lambda inner: st.lists(inner, max_size=4)
                      | st.dictionaries(_TEXT, inner, max_size=3), max_leaves=12)
_VEC = st.one_of(st.lists(st.floats(-1e3, 1e3), min_size=3, max_size=3), _VALUE)
_TENSOR = EXAMPLES["/v1/trifocal/transfer/lines"]["tensor"]


@st.composite
def _line_bodies(draw: st.DrawFn) -> bytes:
    """A transfer/lines body as a client might write it, right or wrong, and sometimes
    with a few bytes changed (so that it may no longer be JSON)."""
    n = draw(st.integers(0, 6))
    doc = {"tensor": draw(st.just(_TENSOR) | _VALUE),
           "lines_j": draw(st.lists(_VEC, min_size=n, max_size=n)),
           "lines_k": draw(st.lists(_VEC, min_size=n, max_size=n) | _VALUE)}
    doc.update(draw(st.dictionaries(st.sampled_from(["image_sizes", "extra", "lines_j"]),
                                    _VALUE, max_size=2)))
    text = json.dumps(doc, indent=draw(st.sampled_from([None, 1])),
                      ensure_ascii=draw(st.booleans()))
    if draw(st.booleans()):       # a key given twice: the last one counts, as in json.loads
        text = text[:-1] + ', "lines_j": ' + json.dumps(draw(st.lists(_VEC, max_size=3))) + "}"
    raw = text.encode()
    for _ in range(draw(st.integers(0, 2))):
        i = draw(st.integers(0, len(raw) - 1))
        byte = bytes([draw(st.sampled_from(b'[]{},:"\\ 1e'))])
        raw = draw(st.sampled_from([raw[:i] + byte + raw[i + 1:], raw[:i] + byte + raw[i:],
                                    raw[:i] + raw[i + 1:]]))
    return raw


class TestTransferLinesSplit:
    """A large body is split at its items and parsed a slice at a time
    (app/routers/_decode.py): what comes back is what the whole body parsed at once gets."""

    @settings(max_examples=300, deadline=None)
    @given(raw=_line_bodies(), path=st.sampled_from(["/v1/trifocal/transfer/lines", ECHO]))
    def test_answers_are_those_of_the_whole_body(self, echo: TestClient, raw: bytes,
                                                 path: str) -> None:
        """Through the route (which computes on arrays) and its echo (lists). Where the body
        is not JSON the error's position may be in the padding."""
        headers = {"content-type": "application/json"}
        small = echo.post(path, content=raw, headers=headers)
        large = echo.post(path, content=raw + PAD, headers=headers)
        if small.status_code == 400:
            assert (large.status_code, large.json()["code"]) == (400, small.json()["code"])
        else:
            assert (small.status_code, small.content) == (large.status_code, large.content)
