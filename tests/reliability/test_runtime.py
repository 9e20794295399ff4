"""app.runtime: what ``python -m app`` changes in its processes, and that ``create_app`` changes
nothing. Each knob's harm has its test here or beside it (tests/api/test_allocator.py,
test_collector.py, test_blas_threads.py; the memory rows of test_front.py)."""

from __future__ import annotations

import asyncio
import gc
import json
import os
import subprocess
import sys
import time
import warnings
from pathlib import Path
from typing import Any

import pytest

with warnings.catch_warnings():
    warnings.filterwarnings("ignore", message="Using `httpx` with `starlette.testclient`")
    from fastapi.testclient import TestClient

from app.main import create_app
from app.runtime import BLAS_VARIABLES, configure
from app.runtime.worker import TrimAfterLarge, tuned_app
from app.settings import Settings

ROOT = Path(__file__).resolve().parents[2]

# The start of both probes: whether an array of 8 MB or more is mapped (glibc's default
# mmap threshold) or comes from the heap (tuned: 32 MiB), each probe larger than the last
# (glibc raises its threshold to the largest mapped block freed so far).
MALLOC_PROBE = f"""
import asyncio, ctypes, gc, json, os, sys, warnings
sys.path.insert(0, {str(ROOT)!r})
warnings.simplefilter("ignore")
import numpy as np
class Info(ctypes.Structure):
    _fields_ = [(n, ctypes.c_size_t) for n in ("arena", "ordblks", "smblks", "hblks",
                "hblkhd", "usmblks", "fsmblks", "uordblks", "fordblks", "keepcost")]
libc = ctypes.CDLL(None)
libc.mallinfo2.restype = Info
sizes = iter(range(8, 30, 2))
def mapped():
    size = next(sizes) << 20
    before = libc.mallinfo2().hblkhd
    a = np.ones(size // 8)
    return libc.mallinfo2().hblkhd - before >= size
"""

# In a fresh interpreter: the process state the app must not touch, before and after
# create_app() and a TestClient's start, request and stop.
STATE_PROBE = MALLOC_PROBE + """
from fastapi.testclient import TestClient
from app.main import create_app
def state():
    return {"threshold": gc.get_threshold(), "frozen": gc.get_freeze_count(),
            "enabled": gc.isenabled(), "env": dict(os.environ), "mmap_8mb": mapped(),
            "policy": type(asyncio.get_event_loop_policy()).__name__}
before = state()
app = create_app()
built = state()
with TestClient(app) as client:
    client.get("/healthz")
    client.post("/v1/trifocal/check/batch", content=b"x" * (2 << 20),
                headers={"content-type": "application/json"})
    serving = state()
after = state()
print(json.dumps({"before": before, "built": built, "serving": serving, "after": after}))
"""


def _python(code: str, **env: str) -> str:
    base = {k: v for k, v in os.environ.items()
            if not k.startswith(("TRIFOCAL_", "MALLOC_", "GLIBC_TUNABLES"))}
    out = subprocess.run([sys.executable, "-c", code], env={**base, **env}, cwd=ROOT,
                         capture_output=True, text=True, timeout=120, check=True)
    return out.stdout.strip()


class TestCreateApp:
    def test_building_and_serving_an_app_leaves_the_process_alone(self) -> None:
        got = json.loads(_python(STATE_PROBE))
        before = got["before"]
        assert before["frozen"] == 0 and before["mmap_8mb"]     # CPython's, glibc's own
        for moment in ("built", "serving", "after"):
            assert got[moment] == before, moment


def _recorder() -> tuple[list[int], Any]:
    calls: list[int] = []
    return calls, lambda: calls.append(1)


IDLE_S = 0.3


def _client(trim: Any, min_bytes: int = 1 << 20, **settings: Any) -> TestClient:
    app = TrimAfterLarge(create_app(Settings(**settings)), min_bytes, trim, idle_s=IDLE_S)
    return TestClient(app, raise_server_exceptions=False)


def _chunks(total: int, size: int = 1 << 16) -> Any:
    for start in range(0, total, size):
        yield b" " * min(size, total - start)


BATCH = "/v1/trifocal/check/batch"
JSON = {"content-type": "application/json"}
LARGE = b" " * (1 << 20) + b'{"tensors": "x"}'


class TestTrimAfterLarge:
    def test_a_small_request_is_not_trimmed(self) -> None:
        calls, trim = _recorder()
        with _client(trim) as client:
            assert client.get("/healthz").status_code == 200
            tensor = [[[float(3 * u + v + 9 * n + 1) for v in range(3)] for u in range(3)]
                      for n in range(3)]
            assert client.post(BATCH, json={"tensors": [tensor]}).status_code == 200
            time.sleep(2 * IDLE_S)
        assert calls == []

    def test_a_large_body_is_trimmed_once_the_worker_is_idle(self) -> None:
        calls, trim = _recorder()
        with _client(trim) as client:
            assert client.post(BATCH, content=LARGE, headers=JSON).status_code == 422
            assert calls == []                    # not at once: another may follow
            time.sleep(2 * IDLE_S)
            assert calls == [1]

    def test_large_requests_back_to_back_are_trimmed_once_after_the_last(self) -> None:
        calls, trim = _recorder()
        with _client(trim) as client:
            for _ in range(4):
                assert client.post(BATCH, content=LARGE, headers=JSON).status_code == 422
            time.sleep(2 * IDLE_S)
            assert calls == [1]

    def test_a_refused_body_is_trimmed(self) -> None:
        calls, trim = _recorder()
        with _client(trim, max_body_bytes=1 << 20) as client:
            response = client.post(BATCH, content=_chunks(3 << 20), headers=JSON)
            assert response.status_code == 413
            time.sleep(2 * IDLE_S)
            assert calls == [1]

    def test_a_refused_content_length_is_trimmed_too(self) -> None:
        # refused before reading: nothing to give back, and the trim is cheap then
        calls, trim = _recorder()
        with _client(trim, max_body_bytes=1 << 20) as client:
            assert client.post(BATCH, content=b" " * (2 << 20), headers=JSON
                               ).status_code == 413
            time.sleep(2 * IDLE_S)
            assert calls == [1]

    def test_the_trim_follows_an_exception(self) -> None:
        calls, trim = _recorder()

        async def failing(scope: Any, receive: Any, send: Any) -> None:
            await receive()
            raise RuntimeError("boom")

        app = TrimAfterLarge(failing, 10, trim, idle_s=0.01)
        scope = {"type": "http", "method": "POST", "headers": [(b"content-length", b"100")]}

        async def receive() -> dict[str, Any]:
            return {"type": "http.request", "body": b"x" * 100}

        async def run() -> None:
            with pytest.raises(RuntimeError):
                await app(scope, receive, None)  # type: ignore[arg-type]
            await asyncio.sleep(0.1)

        asyncio.run(run())
        assert calls == [1]


class TestTunedApp:
    def test_a_worker_is_tuned_by_its_settings(self) -> None:
        code = MALLOC_PROBE + """
from app.runtime.worker import TrimAfterLarge, tuned_app
from app.settings import Settings
settings = Settings(**json.loads(sys.argv[1]))
app = tuned_app(settings)
print(json.dumps({"frozen": gc.get_freeze_count(), "first": gc.get_threshold()[0],
                  "mmap_8mb": mapped(), "trims": isinstance(app, TrimAfterLarge)}))
"""
        tuned = json.loads(subprocess.run(
            [sys.executable, "-c", code, json.dumps({"gc_first_generation": 5000})],
            capture_output=True, text=True, check=True, timeout=120, cwd=ROOT).stdout)
        assert tuned["frozen"] > 10_000 and tuned["first"] == 5000
        assert not tuned["mmap_8mb"] and tuned["trims"]
        plain = json.loads(subprocess.run(
            [sys.executable, "-c", code, json.dumps(
                {"settle_gc": False, "tune_malloc": False, "trim_after_bytes": 0})],
            capture_output=True, text=True, check=True, timeout=120, cwd=ROOT).stdout)
        assert plain == {"frozen": 0, "first": 700, "mmap_8mb": True, "trims": False}

    def test_in_process_it_serves_the_app(self) -> None:
        try:
            with TestClient(tuned_app(Settings(trim_after_bytes=1))) as client:
                assert client.get("/healthz").status_code == 200
        finally:
            gc.unfreeze()
            gc.set_threshold(700, 10, 10)


class TestConfigure:
    def test_uvicorn_builds_each_worker_by_the_runtime(self) -> None:
        options = configure(Settings(workers=3, port=8641))
        assert options["app"] == "app.runtime.worker:serve" and options["factory"] is True
        assert (options["workers"], options["port"]) == (3, 8641)
        assert options["loop"] == "uvloop" and options["http"].startswith("app.runtime.")
        assert configure(Settings(event_loop="asyncio"))["loop"] == "asyncio"

    def test_blas_threads_for_the_workers_and_the_environment_wins(
            self, monkeypatch: pytest.MonkeyPatch) -> None:
        for name in BLAS_VARIABLES:
            monkeypatch.delenv(name, raising=False)
        monkeypatch.setenv("OMP_NUM_THREADS", "3")
        configure(Settings(blas_threads=2))
        assert [os.environ[v] for v in BLAS_VARIABLES] == ["2", "3", "2"]

    def test_python_m_app_loads_numpy_only_after_configure(self) -> None:
        assert _python("import sys, app.__main__; print('numpy' in sys.modules)") == "False"
