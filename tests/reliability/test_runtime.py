"""app.runtime: what ``python -m app`` changes in its processes, and that ``create_app`` changes
nothing. Each knob's harm has its test here or beside it (tests/api/test_allocator.py,
test_collector.py, test_blas_threads.py; the memory rows of test_front.py)."""

from __future__ import annotations

import asyncio
import gc
import http.client
import io
import json
import os
import statistics
import subprocess
import sys
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pytest

with warnings.catch_warnings():
    warnings.filterwarnings("ignore", message="Using `httpx` with `starlette.testclient`")
    from fastapi.testclient import TestClient

from app.main import create_app
from app.runtime import BLAS_VARIABLES, configure
from app.runtime.worker import TrimAfterLarge, tuned_app
from app.settings import Settings
from bench.load.service import running_service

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


def _faults_and_rss(pid: int) -> tuple[int, float]:
    """A process's minor page faults so far (/proc/PID/stat) and its RSS in MiB."""
    faults = int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[7])
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return faults, int(line.split()[1]) / 1024
    raise AssertionError("no VmRSS")


def _spaced(port: int, pid: int, body: bytes, gap: float, requests: int = 4
            ) -> tuple[float, float]:
    """``requests`` .npy check/batch requests, ``gap`` seconds from each answer to the next
    request; the median minor page faults of the worker per request, and its median RSS
    before them (MiB)."""
    faults, rss = [], []
    for _ in range(requests):
        time.sleep(gap)
        f0, r0 = _faults_and_rss(pid)
        conn = http.client.HTTPConnection("127.0.0.1", port, timeout=120)
        conn.request("POST", BATCH + "?distance=false", body=body,
                     headers={"Content-Type": "application/x-npy"})
        response = conn.getresponse()
        response.read()
        conn.close()
        assert response.status == 200
        faults.append(_faults_and_rss(pid)[0] - f0)
        rss.append(r0)
    return statistics.median(faults), statistics.median(rss)


@pytest.fixture(scope="module")
def npy_batch() -> bytes:
    """check/batch's .npy body of 20,000 random tensors (4.3 MB)."""
    buf = io.BytesIO()
    np.save(buf, np.random.default_rng(26).normal(size=(20_000, 3, 3, 3)))
    return buf.getvalue()


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc, trims glibc")
class TestTrimAfterLargeServed:
    """The trim's harm in a served worker (``python -m app``): each trim gives back pages that
    the next large request faults in again (bench/front_trim.py --part spaced: +13,000 minor
    faults, 50 MiB, and +35 ms of system CPU per request of 10,000 tensors with the distance,
    whenever the requests were further apart than the idle). So a worker trims only once it has
    had no large request for TRIFOCAL_TRIM_IDLE_S, and its re-faults are at most one per idle;
    the counts of faults say it without timing anything."""

    def test_the_harm_it_bounds_requests_within_the_idle_fault_nothing_in_again(
            self, npy_batch: bytes) -> None:
        page_mib = os.sysconf("SC_PAGE_SIZE") / (1 << 20)
        with running_service(1, env={"TRIFOCAL_TRIM_IDLE_S": "0.5"}) as service:
            pid = service.worker_pids()[0]
            _spaced(service.port, pid, npy_batch, gap=0, requests=2)        # warm-up
            close, rss_close = _spaced(service.port, pid, npy_batch, gap=0.05)
            far, rss_far = _spaced(service.port, pid, npy_batch, gap=1.5)
        # past the idle each request faults in again what the trim gave back (the harm;
        # measured: 22,600 faults per request against 9,800 within it, 50 MiB); within the
        # idle none of that: the same work, the same faults but those
        assert (far - close) * page_mib > 16, (close, far)
        # and what the trims give back is the benefit: the worker at 88 MiB before each
        # request past the idle, 162 MiB within it
        assert rss_close - rss_far > 16, (rss_close, rss_far)

    def test_the_default_idle_spares_requests_a_second_apart(self, npy_batch: bytes) -> None:
        # a second apart, each request faulted its memory in again with the idle of 0.25 s;
        # the default idle is longer than such gaps
        with running_service(1, env={"TRIFOCAL_TRIM_IDLE_S": "0.25"}) as service:
            pid = service.worker_pids()[0]
            _spaced(service.port, pid, npy_batch, gap=0, requests=2)
            short, _ = _spaced(service.port, pid, npy_batch, gap=1.0, requests=3)
        with running_service(1) as service:
            pid = service.worker_pids()[0]
            _spaced(service.port, pid, npy_batch, gap=0, requests=2)
            default, _ = _spaced(service.port, pid, npy_batch, gap=1.0, requests=3)
        assert Settings().trim_idle_s > 1.0
        page_mib = os.sysconf("SC_PAGE_SIZE") / (1 << 20)
        assert (short - default) * page_mib > 16, (default, short)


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
