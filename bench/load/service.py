"""Start and watch ``python -m app`` on loopback: the service under load and under faults.

Shared by bench/load, bench/faults and tests/reliability. Everything listens on 127.0.0.1
only; every wait is bounded in time.
"""

from __future__ import annotations

import contextlib
import http.client
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]
HOST = "127.0.0.1"


def free_port() -> int:
    with socket.socket() as s:
        s.bind((HOST, 0))
        port: int = s.getsockname()[1]
        return port


def _read(path: str) -> str:
    try:
        return Path(path).read_text()
    except OSError:
        return ""


def children(pid: int) -> list[int]:
    """Direct children of ``pid`` (from /proc/<pid>/task/*/children)."""
    out: list[int] = []
    for task in Path(f"/proc/{pid}/task").glob("*"):
        out += [int(x) for x in _read(str(task / "children")).split()]
    return sorted(set(out))


def cmdline(pid: int) -> str:
    return _read(f"/proc/{pid}/cmdline").replace("\0", " ")


def worker_pids(pid: int, workers: int) -> list[int]:
    """The processes that serve requests of the ``python -m app`` whose process is ``pid``:
    its spawned children (not multiprocessing's resource tracker), or the process itself when
    there is one worker (uvicorn then runs no supervisor)."""
    if workers == 1:
        return [pid] if alive(pid) else []
    return [p for p in children(pid) if "spawn_main" in cmdline(p) and alive(p)]


def rss_kib(pid: int) -> int | None:
    """Resident set size of ``pid`` in KiB (VmRSS of /proc/<pid>/status), None if gone."""
    for line in _read(f"/proc/{pid}/status").splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    return None


def io_read_bytes(pid: int) -> int:
    """Bytes ``pid`` has read through read-like calls (rchar): sockets included."""
    for line in _read(f"/proc/{pid}/io").splitlines():
        if line.startswith("rchar:"):
            return int(line.split()[1])
    return 0


def alive(pid: int) -> bool:
    state = _read(f"/proc/{pid}/stat").rsplit(")", 1)[-1].split()
    return bool(state) and state[0] not in ("Z", "X")


def request(port: int, method: str, path: str, body: bytes | None = None,
            timeout: float = 30, headers: Mapping[str, str] | None = None,
            ) -> tuple[int, bytes]:
    """One request on a new connection; (status, body). Raises OSError on network errors."""
    conn = http.client.HTTPConnection(HOST, port, timeout=timeout)
    try:
        hdrs = {"Content-Type": "application/json", **(headers or {})}
        conn.request(method, path, body=body, headers=hdrs)
        response = conn.getresponse()
        return response.status, response.read()
    finally:
        conn.close()


def post_json(port: int, path: str, body: Any, timeout: float = 30) -> tuple[int, bytes]:
    return request(port, "POST", path, json.dumps(body).encode(), timeout=timeout)


@dataclass
class Service:
    """A running ``python -m app``; ``process`` is uvicorn's supervisor when workers > 1."""

    process: subprocess.Popen[bytes]
    port: int
    workers: int
    log: Path
    env: dict[str, str] = field(default_factory=dict)

    @property
    def url(self) -> str:
        return f"http://{HOST}:{self.port}"

    @property
    def pid(self) -> int:
        return self.process.pid

    def worker_pids(self) -> list[int]:
        """The processes that serve requests (``worker_pids``)."""
        return worker_pids(self.pid, self.workers)

    def rss(self) -> dict[int, int | None]:
        return {pid: rss_kib(pid) for pid in self.worker_pids()}

    def healthy(self, timeout: float = 2) -> bool:
        try:
            status, body = request(self.port, "GET", "/healthz", timeout=timeout)
        except OSError:
            return False
        return status == 200 and body == b'{"status":"ok"}'

    def wait_ready(self, timeout: float = 60) -> None:
        """Until /healthz answers and every worker is up and has answered a ping."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.process.poll() is not None:
                raise RuntimeError(f"the service exited early:\n{self.log_text()}")
            pids = self.worker_pids()
            if len(pids) == self.workers and self.healthy():
                # A worker is counted before it listens: give every one time to start.
                if self.workers == 1:
                    return
                if self.logs_startup():
                    if set(pids) <= self.ready_pids():
                        return
                elif self._all_workers_started(deadline):
                    return
            time.sleep(0.1)
        raise RuntimeError(f"the service was not ready in {timeout} s:\n{self.log_text()}")

    def logs_startup(self) -> bool:
        """At log level info uvicorn logs each worker's start; at warning it does not."""
        return "Started server process [" in self.log_text(0)

    def ready_pids(self) -> set[int]:
        """Workers that logged "Application startup complete." (log level info)."""
        pending: list[int] = []
        ready: set[int] = set()
        for line in self.log_text(0).splitlines():
            if "Started server process [" in line:
                pending.append(int(line.rsplit("[", 1)[1].split("]")[0]))
            elif "Application startup complete" in line and pending:
                ready.add(pending.pop(0))
        return ready

    def _all_workers_started(self, deadline: float) -> bool:
        # At warning level a uvicorn worker logs nothing when it is ready; it is ready once
        # it has imported the app and built it, after which its memory stops growing.
        previous: list[int] = []
        steady = 0
        while time.monotonic() < deadline:
            sizes = [rss_kib(p) or 0 for p in self.worker_pids()]
            if len(sizes) != self.workers:
                return False
            steady = steady + 1 if sizes == previous and min(sizes) > 30_000 else 0
            if steady >= 3:
                return True
            previous = sizes
            time.sleep(0.2)
        return False

    def log_text(self, tail: int = 5000) -> str:
        try:
            text = self.log.read_text(errors="replace")
            return text[-tail:] if tail else text
        except OSError:
            return ""

    def signal(self, sig: int) -> None:
        if self.process.poll() is None:
            os.kill(self.pid, sig)

    def stop(self, timeout: float = 20) -> int | None:
        """SIGTERM, then SIGKILL to the process group after ``timeout``; the exit code."""
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
            try:
                self.process.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(self.pid, signal.SIGKILL)
                self.process.wait(timeout=10)
        # Workers orphaned by a SIGKILLed supervisor share its process group.
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(self.pid, signal.SIGKILL)
        return self.process.returncode


def start_service(workers: int = 2, port: int | None = None,
                  env: Mapping[str, str] | None = None, ready_timeout: float = 60) -> Service:
    """``python -m app`` with ``workers`` on 127.0.0.1:``port`` (a free one by default), in
    its own process group; returns once every worker is up."""
    port = port or free_port()
    full_env = {k: v for k, v in os.environ.items() if not k.startswith("TRIFOCAL_")}
    full_env.update({
        "TRIFOCAL_HOST": HOST,
        "TRIFOCAL_PORT": str(port),
        "TRIFOCAL_WORKERS": str(workers),
        "TRIFOCAL_LOG_LEVEL": "warning",
    })
    full_env.update(env or {})
    fd, name = tempfile.mkstemp(prefix="trifocal-bench-", suffix=".log")
    log = Path(name)
    with os.fdopen(fd, "wb") as out:
        process = subprocess.Popen(
            [sys.executable, "-m", "app"], cwd=ROOT, env=full_env, stdout=out,
            stderr=subprocess.STDOUT, start_new_session=True,
        )
    service = Service(process, port, workers, log, dict(env or {}))
    try:
        service.wait_ready(ready_timeout)
    except BaseException:
        service.stop(timeout=5)
        raise
    return service


@contextlib.contextmanager
def running_service(workers: int = 2, **kw: Any) -> Iterator[Service]:
    service = start_service(workers, **kw)
    try:
        yield service
    finally:
        service.stop()
        service.log.unlink(missing_ok=True)


class MissingTool(RuntimeError):
    """A program the run needs is not installed and could not be installed."""


def exit_with(main: Callable[[], int]) -> None:
    """Exit with ``main()``'s code; with 2, saying what to install, when a tool is missing."""
    try:
        sys.exit(main())
    except MissingTool as exc:
        print(f"FAIL: {exc}", file=sys.stderr)
        sys.exit(2)


def ensure_tool(name: str, package: str | None = None) -> str:
    """The path of ``name``; installs the Debian package when missing and root, or fails
    with what to run."""
    found = shutil.which(name) or shutil.which(name, path="/usr/sbin:/usr/bin:/sbin:/bin")
    if found:
        return found
    package = package or name
    if os.geteuid() == 0 and shutil.which("apt-get"):
        env = {**os.environ, "DEBIAN_FRONTEND": "noninteractive"}
        install = ["apt-get", "install", "-y", "-qq", "--no-install-recommends", package]
        if subprocess.run(install, env=env, capture_output=True).returncode != 0:
            subprocess.run(["apt-get", "update", "-qq"], env=env, capture_output=True,
                           timeout=600)
            subprocess.run(install, env=env, capture_output=True, timeout=600)
        found = shutil.which(name) or shutil.which(name, path="/usr/sbin:/usr/bin:/sbin:/bin")
        if found:
            return found
    raise MissingTool(f"{name} is needed and missing: install it with "
                      f"`apt-get install {package}` (as root), then run again.")
