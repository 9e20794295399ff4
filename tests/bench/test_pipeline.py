"""The single-item benchmark times each route's steps in one process (http_bench.Pipeline):
they must give the answer the service gives over HTTP, for every route it times."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import orjson
import pytest
from fastapi.testclient import TestClient

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "bench"))

import http_bench  # noqa: E402

PAIRS = http_bench.single_bodies()


@pytest.fixture(scope="module")
def app() -> Any:
    return http_bench.in_process_app()


@pytest.mark.parametrize("name", sorted(PAIRS))
@pytest.mark.parametrize("which", ["route", "baseline"])
def test_the_steps_in_process_give_the_answer_over_http(app: Any, name: str, which: str) -> None:
    pair = PAIRS[name]
    raw = orjson.dumps(pair["body"])
    pipe = http_bench.Pipeline(app, pair[which])
    body = pipe.serialise(pipe.call(pipe.validate(pipe.parse(raw))))
    with TestClient(app) as client:
        reply = client.post(pair[which], content=raw,
                            headers={"content-type": "application/json"})
    assert reply.status_code == 200
    assert orjson.loads(body) == reply.json()
