"""Fixtures for the HTTP tests: in-process clients and live uvicorn servers on loopback."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import tempfile
import time
import warnings
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import httpx
import pytest

with warnings.catch_warnings():
    # Starlette suggests httpx2 for its TestClient; httpx is what the project pins.
    warnings.filterwarnings("ignore", message="Using `httpx` with `starlette.testclient`")
    from fastapi.testclient import TestClient

from app.main import create_app
from app.settings import Settings

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(autouse=True)
def _no_trifocal_env(monkeypatch: pytest.MonkeyPatch) -> None:
    """In-process apps take only the settings a test gives them."""
    for name in list(os.environ):
        if name.startswith("TRIFOCAL_"):
            monkeypatch.delenv(name)


MakeClient = Callable[..., TestClient]


@pytest.fixture
def make_client() -> Iterator[MakeClient]:
    clients: list[TestClient] = []

    def make(**settings: Any) -> TestClient:
        c = TestClient(create_app(Settings(**settings)), raise_server_exceptions=False)
        clients.append(c)
        return c

    yield make
    for c in clients:
        c.close()


@pytest.fixture
def client(make_client: MakeClient) -> TestClient:
    return make_client()


@dataclass
class LiveServer:
    url: str
    host: str
    port: int
    process: subprocess.Popen[bytes]
    log: Path

    def client(self, **kw: Any) -> httpx.Client:
        return httpx.Client(base_url=self.url, timeout=20, **kw)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


def start_live_server(env: dict[str, str]) -> LiveServer:
    """``python -m app`` on a free loopback port with ``env``; returns once /healthz answers."""
    port = _free_port()
    full_env = {k: v for k, v in os.environ.items() if not k.startswith("TRIFOCAL_")}
    full_env.update(
        {"TRIFOCAL_HOST": "127.0.0.1", "TRIFOCAL_PORT": str(port),
         "TRIFOCAL_LOG_LEVEL": "warning"}
    )
    full_env.update(env)
    log = Path(tempfile.mkstemp(prefix="trifocal-live-", suffix=".log")[1])
    with log.open("wb") as out:
        process = subprocess.Popen(
            [sys.executable, "-m", "app"], cwd=ROOT, env=full_env, stdout=out,
            stderr=subprocess.STDOUT,
        )
    url = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        if process.poll() is not None:
            raise RuntimeError(f"the server exited early:\n{log.read_text()}")
        try:
            if httpx.get(url + "/healthz", timeout=1).status_code == 200:
                return LiveServer(url, "127.0.0.1", port, process, log)
        except httpx.HTTPError:
            pass
        time.sleep(0.1)
    process.kill()
    raise RuntimeError(f"the server did not answer /healthz in 30 s:\n{log.read_text()}")


def stop_live_server(server: LiveServer) -> None:
    server.process.terminate()
    try:
        server.process.wait(timeout=15)
    except subprocess.TimeoutExpired:
        server.process.kill()
        server.process.wait()
    server.log.unlink(missing_ok=True)


# The live servers: short body and keep-alive timeouts so the stall tests run in seconds.
LIVE_ENV = {
    "TRIFOCAL_MAX_BODY_BYTES": str(1_000_000),
    "TRIFOCAL_MAX_SINGLE_BODY_BYTES": str(1_000_000),
    "TRIFOCAL_BODY_TIMEOUT_S": "1",
    "TRIFOCAL_KEEP_ALIVE_S": "1",
}
API_KEY = "test-key-5f0c"
ORIGIN = "https://app.example"
LOCKED_ENV = {
    "TRIFOCAL_API_KEY": API_KEY,
    "TRIFOCAL_CORS_ORIGINS": f"{ORIGIN}, https://other.example",
    "TRIFOCAL_REQUEST_TIMEOUT_S": "0.3",
}


@pytest.fixture(scope="session")
def live() -> Iterator[LiveServer]:
    server = start_live_server(LIVE_ENV)
    yield server
    stop_live_server(server)


@pytest.fixture(scope="session")
def live_locked() -> Iterator[LiveServer]:
    """A live server with an API key, CORS origins and a 0.3 s compute deadline."""
    server = start_live_server(LOCKED_ENV)
    yield server
    stop_live_server(server)
