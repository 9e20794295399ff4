"""The single-item benchmark sets each route beside the echo of its own request model, and
its servers are started with the echo routes mounted (they are off by default)."""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "bench"))

import _common  # noqa: E402
import http_bench  # noqa: E402

from app.routers.baseline import ECHOES  # noqa: E402
from app.settings import Settings  # noqa: E402


def test_each_route_is_timed_beside_the_echo_of_its_body() -> None:
    pairs = http_bench.single_bodies()
    assert {p["baseline"]: p["route"] for p in pairs.values()} == ECHOES


def test_the_benchmark_servers_mount_the_echoes() -> None:
    keys = {k[len("TRIFOCAL_"):].lower(): v for k, v in _common.BENCH_ENV.items()}
    assert Settings(**keys).benchmark_routes is True
