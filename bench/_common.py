"""Shared pieces of the HTTP and scipy benchmarks: workloads, the machine, a local server.

Nothing here times anything; the scripts that import it do. Every server this module starts
listens on 127.0.0.1 only, runs in its own process group, and is stopped by the pid it was
started with.
"""

from __future__ import annotations

import datetime as dt
import json
import os
import platform
import signal
import socket
import statistics
import subprocess
import sys
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "bench" / "results"
PYTHON = sys.executable
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from _host import cpu_model  # noqa: E402

from app.runtime import allocator  # noqa: E402

# In-process timings see malloc as the service's workers set it (app/runtime/allocator.py).
MALLOC_TUNED = allocator.tune()

HOST = "127.0.0.1"
MIB = 1024 * 1024


# --------------------------------------------------------------------------- workloads

def random_cameras(n: int, rng: np.random.Generator) -> np.ndarray:
    """n triples of general 3x4 cameras, (n, 3, 3, 4)."""
    return rng.normal(size=(n, 3, 3, 4))


def realistic_tensors(n: int, seed: int = 5, noise: float = 1e-6,
                      random_every: int = 10) -> np.ndarray:
    """(n, 3, 3, 3) unit tensors: those of random cameras with relative noise ``noise``, and
    one in ``random_every`` (indices 5, 15, 25, ...) a random (non-trifocal) tensor;
    deterministic in ``seed``.

    This is what a checking service sees: measured tensors near the manifold, and some that
    are not trifocal at all (which the distance restarts from more starting points).
    """
    from app.geometry import three_views

    rng = np.random.default_rng(seed)
    T = three_views(random_cameras(n, rng)).views.tensor.reshape(n, 3, 3, 3)
    T = T / np.linalg.norm(T.reshape(n, -1), axis=1)[:, None, None, None]
    T = T + noise * rng.normal(size=T.shape) / np.sqrt(27)
    if random_every:
        pick = slice(random_every // 2, None, random_every)
        T[pick] = rng.normal(size=T[pick].shape)
    out: np.ndarray = T / np.linalg.norm(T.reshape(n, -1), axis=1)[:, None, None, None]
    return out


def image_vectors(n: int, rng: np.random.Generator) -> np.ndarray:
    """n random homogeneous image lines or points, (n, 3)."""
    return rng.normal(size=(n, 3))


# --------------------------------------------------------------------------- statistics

def median(xs: Sequence[float]) -> float:
    return float(statistics.median(xs)) if xs else float("nan")


def timed(fn: Any, repeat: int, budget_s: float, warmup: int = 1) -> list[float]:
    """Wall times of ``fn()``, at most ``repeat`` of them and fewer when past ``budget_s``."""
    for _ in range(warmup):
        fn()
    times: list[float] = []
    start = time.perf_counter()
    for _ in range(max(1, repeat)):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
        if time.perf_counter() - start > budget_s:
            break
    return times


# --------------------------------------------------------------------------- machine

def machine() -> dict[str, Any]:
    """nproc, CPU model, memory, load, versions: what a reader needs to weigh the numbers."""
    cpu = cpu_model(platform.processor() or "unknown")
    mem_kib = None
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal:"):
                mem_kib = int(line.split()[1])
    except (OSError, ValueError):
        pass
    try:
        load = list(os.getloadavg())
    except OSError:
        load = None
    import numpy
    versions = {"python": platform.python_version(), "numpy": numpy.__version__}
    for mod in ("scipy", "pydantic", "fastapi", "uvicorn", "orjson", "httpx"):
        try:
            versions[mod] = __import__(mod).__version__
        except Exception:  # noqa: BLE001 - a missing module is only not reported
            pass
    return {
        "git": git_state(),
        "nproc": os.cpu_count(),
        "cpu": cpu,
        "memory_gib": round(mem_kib / MIB, 1) if mem_kib else None,
        "system": platform.platform(),
        "loadavg_at_start": load,
        "versions": versions,
        "malloc_thresholds": ({"mmap": allocator.MMAP_THRESHOLD, "trim": allocator.TRIM_THRESHOLD}
                              if MALLOC_TUNED else "glibc defaults"),
    }


def server_settings() -> dict[str, Any]:
    """The settings the benchmark's servers run with (HTTP parser included)."""
    env = {**os.environ, **BENCH_ENV}
    if os.environ.get("BENCH_HTTP"):
        env["TRIFOCAL_HTTP"] = os.environ["BENCH_HTTP"]
    try:
        from app.settings import Settings

        keys = {k[len("TRIFOCAL_"):].lower(): v for k, v in env.items()
                if k.startswith("TRIFOCAL_") and k not in ("TRIFOCAL_PORT", "TRIFOCAL_WORKERS")}
        s = Settings(**{k: v for k, v in keys.items() if k in Settings.model_fields})
        return {k: getattr(s, k) for k in ("http", "max_body_bytes", "request_timeout_s",
                                            "keep_alive_s", "benchmark_routes") if hasattr(s, k)}
    except Exception as exc:  # noqa: BLE001 - informative only
        return {"error": repr(exc)}


def git_state() -> dict[str, Any]:
    """The commit measured, and whether the service's code differed from it (a shared tree)."""
    def git(*args: str) -> str:
        try:
            return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True,
                                  timeout=20).stdout.rstrip("\n")
        except (OSError, subprocess.SubprocessError):
            return ""
    dirty = git("status", "--porcelain", "--", "app", "api_schemas")
    return {"commit": git("rev-parse", "--short", "HEAD").strip() or None,
            "uncommitted_service_files": [line[3:] for line in dirty.splitlines()]}


def now() -> str:
    return dt.datetime.now(dt.UTC).isoformat(timespec="seconds")


def write_json(path: Path, data: dict[str, Any]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(data, indent=1, default=float) + "\n")
    tmp.replace(path)


# --------------------------------------------------------------------------- server

def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((HOST, 0))
        port: int = s.getsockname()[1]
        return port


class ServerError(RuntimeError):
    pass


_TICK = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100


def _stat(pid: int) -> tuple[int, float] | None:
    """(ppid, utime + stime in seconds) of a process, from /proc/<pid>/stat."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = text[text.rindex(")") + 2:].split()
    return int(fields[1]), (int(fields[11]) + int(fields[12])) / _TICK


def tree_cpu_seconds(root: int) -> float:
    """CPU seconds (user + system, all threads) used so far by ``root`` and its descendants.

    On a shared machine this does not count the time other processes held the cores, so the
    ratio of two CPU costs is steadier than that of two wall times. 10 ms resolution.
    """
    stats: dict[int, tuple[int, float]] = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            st = _stat(int(d.name))
            if st is not None:
                stats[int(d.name)] = st
    total, todo, seen = 0.0, [root], set()
    while todo:
        pid = todo.pop()
        if pid in seen or pid not in stats:
            continue
        seen.add(pid)
        total += stats[pid][1]
        todo.extend(p for p, (pp, _) in stats.items() if pp == pid)
    return total


class Server:
    """A running ``python -m app``: its URL and the CPU its process tree has used."""

    def __init__(self, url: str, pid: int, workers: int):
        self.url, self.pid, self.workers = url, pid, workers

    def cpu(self) -> float:
        return tree_cpu_seconds(self.pid)

    def worker_cpu(self) -> dict[int, float]:
        """CPU seconds so far of each process that serves requests (``worker_pids``)."""
        from bench.load.service import worker_pids

        return {pid: st[1] for pid in worker_pids(self.pid, self.workers)
                if (st := _stat(pid)) is not None}

    def worker_cpu_since(self, before: dict[int, float]) -> list[float]:
        """CPU seconds each of the workers in ``before`` (a ``worker_cpu``) has used since,
        smallest first."""
        now = self.worker_cpu()
        return sorted(now.get(pid, t) - t for pid, t in before.items())


# Generous limits: the benchmark sends up to 100,000 tensors (about 58 MB of JSON) and waits
# for the distance on all of them.
BENCH_ENV = {
    "TRIFOCAL_HOST": HOST,
    "TRIFOCAL_MAX_BODY_BYTES": str(1024 * MIB),
    "TRIFOCAL_REQUEST_TIMEOUT_S": "900",
    "TRIFOCAL_BODY_TIMEOUT_S": "300",
    "TRIFOCAL_KEEP_ALIVE_S": "60",
    "TRIFOCAL_LOG_LEVEL": "warning",
    "TRIFOCAL_API_KEY": "",
    "TRIFOCAL_CORS_ORIGINS": "",
    "TRIFOCAL_BENCHMARK_ROUTES": "1",      # the /v1/_baseline echo routes
}


@contextmanager
def server(workers: int, startup_timeout_s: float = 60.0, launcher: Sequence[str] = ("-m", "app"),
           extra_env: dict[str, str] | None = None) -> Iterator[Server]:
    """``python -m app`` (or ``python <launcher>``, which takes the same flags) on a free
    127.0.0.1 port with ``workers`` workers; the HTTP parser is the service's default unless
    BENCH_HTTP (h11 or httptools) says otherwise."""
    import httpx

    port = free_port()
    env = {**os.environ, **BENCH_ENV, "TRIFOCAL_PORT": str(port),
           "TRIFOCAL_WORKERS": str(workers), **(extra_env or {})}
    if os.environ.get("BENCH_HTTP"):
        env["TRIFOCAL_HTTP"] = os.environ["BENCH_HTTP"]
    log = RESULTS / f"server-{port}.log.tmp"
    RESULTS.mkdir(parents=True, exist_ok=True)
    with log.open("wb") as out:
        proc = subprocess.Popen(
            [PYTHON, *launcher, "--host", HOST, "--port", str(port), "--workers",
             str(workers), "--log-level", "warning"],
            cwd=ROOT, env=env, stdout=out, stderr=subprocess.STDOUT, start_new_session=True,
        )
    url = f"http://{HOST}:{port}"
    try:
        deadline = time.monotonic() + startup_timeout_s
        ready = 0
        while time.monotonic() < deadline:
            if proc.poll() is not None:
                raise ServerError(f"server exited with {proc.returncode}: "
                                  f"{log.read_text(errors='replace')[-2000:]}")
            try:
                if httpx.get(url + "/healthz", timeout=2).status_code == 200:
                    ready += 1
                    # with several workers, give each a moment to import and bind
                    if ready >= 1 + workers:
                        break
            except httpx.HTTPError:
                pass
            time.sleep(0.3)
        else:
            raise ServerError(f"server on {url} not ready after {startup_timeout_s} s")
        if workers > 1:
            time.sleep(1.0)
        yield Server(url, proc.pid, workers)
    finally:
        _stop(proc)
        log.unlink(missing_ok=True)


def _stop(proc: subprocess.Popen[bytes]) -> None:
    """SIGTERM to the server's own process group (its pid), SIGKILL if it lingers."""
    if proc.poll() is not None:
        return
    try:
        os.killpg(proc.pid, signal.SIGTERM)
    except ProcessLookupError:
        return
    try:
        proc.wait(timeout=20)
    except subprocess.TimeoutExpired:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        proc.wait(timeout=10)
