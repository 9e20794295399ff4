"""The compute deadline, in process: a 503 problem on time, and the app goes on serving."""

from __future__ import annotations

import time

import numpy as np

from tests.api.conftest import MakeClient
from tests.api.test_hostile import problem


def test_core_deadline_gives_503(make_client: MakeClient) -> None:
    # The core checks the deadline itself (check_tensors' `deadline`).
    client = make_client(request_timeout_s=0.05)
    tensors = np.random.default_rng(5).normal(size=(3000, 3, 3, 3)).tolist()
    start = time.monotonic()
    r = client.post("/v1/trifocal/check/batch", json={"tensors": tensors})
    problem(r, 503, "deadline_exceeded")
    assert time.monotonic() - start < 2.5
    assert client.get("/healthz").status_code == 200
