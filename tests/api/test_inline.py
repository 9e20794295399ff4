"""POST /v1/trifocal/transfer/lines computes a few items on the event loop and many in the
thread pool (app/routers/_bulk.py), for JSON and .npy bodies alike."""

from __future__ import annotations

import asyncio

import numpy as np
import pytest

from app import geometry
from tests.api.npy_bodies import npy

URL = "/v1/trifocal/transfer/lines"
FEW, MANY = 1, 5_000        # on either side of the route's switch (a few hundred items)


def _where() -> str:
    try:
        asyncio.get_running_loop()
    except RuntimeError:
        return "pool"
    return "loop"


@pytest.fixture
def seen(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    calls: list[str] = []
    real = geometry.lines_transfer

    def spy(*args: object) -> object:
        calls.append(_where())
        return real(*args)

    monkeypatch.setattr(geometry, "lines_transfer", spy)
    return calls


def _body(n: int) -> tuple[list, np.ndarray]:
    rng = np.random.default_rng(n)
    T = rng.normal(size=(3, 3, 3))
    return T.tolist(), rng.normal(size=(n, 2, 3))


class TestTransferLines:
    """Where /v1/trifocal/transfer/lines computes."""

    @pytest.mark.parametrize("n, where", [(FEW, "loop"), (MANY, "pool")])
    def test_json_batches(self, client, seen, n, where):
        T, pairs = _body(n)
        r = client.post(URL, json={"tensor": T, "lines_j": pairs[:, 0].tolist(),
                                   "lines_k": pairs[:, 1].tolist()})
        assert r.status_code == 200 and len(r.json()["lines_i"]) == n
        assert seen == [where]

    @pytest.mark.parametrize("n, where", [(FEW, "loop"), (MANY, "pool")])
    def test_npy_batches(self, client, seen, n, where):
        T, pairs = _body(n)
        r = client.post(URL, content=npy(np.array(T)) + npy(pairs),
                        headers={"content-type": "application/x-npy",
                                 "accept": "application/x-npy"})
        assert r.status_code == 200
        assert seen == [where]

    def test_a_few_lines_make_no_trip_to_the_thread_pool(self, client, monkeypatch):
        """Not for the transfer and not for the batch limit either (FastAPI runs a plain
        function dependency in the thread pool)."""
        import anyio.to_thread

        trips: list[object] = []
        real = anyio.to_thread.run_sync

        async def counting(func, *args, **kwargs):  # type: ignore[no-untyped-def]
            trips.append(func)
            return await real(func, *args, **kwargs)

        monkeypatch.setattr(anyio.to_thread, "run_sync", counting)
        for n, expected in ((FEW, 0), (MANY, 1)):
            trips.clear()
            T, pairs = _body(n)
            r = client.post(URL, json={"tensor": T, "lines_j": pairs[:, 0].tolist(),
                                       "lines_k": pairs[:, 1].tolist()})
            assert r.status_code == 200
            assert len(trips) == expected, trips
