"""The compute deadline, in process: a 503 problem on time, and the app goes on serving."""

from __future__ import annotations

import time

import numpy as np
import pytest

from app import geometry
from app.geometry.errors import DeadlineExceeded
from tests.api.conftest import MakeClient
from tests.api.npy_bodies import npy
from tests.api.problems import problem


class TestCheckTensors:
    """app.geometry.check_tensors with a deadline."""

    def test_the_algebraic_check_stops_at_the_deadline(self) -> None:
        # without the distance too: 100,000 tensors take about 2 s of constraints
        tensors = np.random.default_rng(6).normal(size=(50, 3, 3, 3))
        with pytest.raises(DeadlineExceeded, match="algebraic check"):
            geometry.check_tensors(tensors, with_distance=False, deadline=time.monotonic() - 1)
        assert geometry.check_tensors(tensors, with_distance=False,
                                      deadline=time.monotonic() + 60).projection is None


class TestTrifocalCheckBatch:
    """POST /v1/trifocal/check/batch past TRIFOCAL_REQUEST_TIMEOUT_S."""

    def test_core_deadline_gives_503(self, make_client: MakeClient) -> None:
        # The core checks the deadline itself (check_tensors' `deadline`). An .npy body is
        # decoded in about a millisecond, so the deadline falls in the distance computation
        # (20,000 tensors: about 0.3 s of it here, six times the timeout), not in the parse.
        client = make_client(request_timeout_s=0.05)
        tensors = np.random.default_rng(5).normal(size=(20000, 3, 3, 3))
        start = time.monotonic()
        r = client.post("/v1/trifocal/check/batch", content=npy(tensors),
                        headers={"content-type": "application/x-npy"})
        problem(r, 503, "deadline_exceeded")
        assert time.monotonic() - start < 2.5
        assert client.get("/healthz").status_code == 200

    def test_a_batch_without_the_distance_past_its_deadline_is_503(self, make_client: MakeClient
                                                                    ) -> None:
        client = make_client(request_timeout_s=0.001)
        tensors = np.random.default_rng(7).normal(size=(2000, 3, 3, 3)).tolist()
        r = client.post("/v1/trifocal/check/batch", json={"tensors": tensors, "distance": False})
        problem(r, 503, "deadline_exceeded")
