"""One live service for the generated-client tests, and its own answers to every case."""

from __future__ import annotations

import os
import secrets
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest

from tests.clients.harness import CASES, ROOT, ROUTES, Service


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


@pytest.fixture(scope="session")
def service() -> Iterator[Service]:
    """``python -m app`` on a free loopback port, with an API key the clients must send."""
    port = _free_port()
    key = secrets.token_urlsafe(16)
    env = {k: v for k, v in os.environ.items() if not k.startswith("TRIFOCAL_")}
    env.update({"TRIFOCAL_HOST": "127.0.0.1", "TRIFOCAL_PORT": str(port),
                "TRIFOCAL_LOG_LEVEL": "warning", "TRIFOCAL_API_KEY": key})
    log = Path(tempfile.mkstemp(prefix="trifocal-clients-", suffix=".log")[1])
    with log.open("wb") as out:
        process = subprocess.Popen([sys.executable, "-m", "app"], cwd=ROOT, env=env,
                                   stdout=out, stderr=subprocess.STDOUT)
    url = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 30
        while True:
            if process.poll() is not None:
                raise RuntimeError(f"the service exited early:\n{log.read_text()}")
            try:
                if httpx.get(url + "/healthz", timeout=1).status_code == 200:
                    break
            except httpx.HTTPError:
                pass
            if time.monotonic() > deadline:
                raise RuntimeError(f"no answer on /healthz in 30 s:\n{log.read_text()}")
            time.sleep(0.1)
        yield Service(url, key)
    finally:
        process.terminate()
        try:
            process.wait(timeout=15)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()
        log.unlink(missing_ok=True)


@pytest.fixture(scope="session")
def service_answers(service: Service) -> dict[str, Any]:
    """What the service answers to plain httpx, in the shape the demo programs print."""
    answers: dict[str, Any] = {}
    with httpx.Client(base_url=service.url, timeout=30,
                      headers={"Authorization": f"Bearer {service.api_key}"}) as http:
        for name, route in ROUTES.items():
            r = http.post(route, json=CASES[name])
            if name.startswith("invalid_"):
                assert r.status_code == 422, r.text
                assert r.headers["content-type"].startswith("application/problem+json")
                answers[name] = {"status": r.status_code, "problem": r.json()}
            else:
                assert r.status_code == 200, r.text
                answers[name] = r.json()
    return answers
