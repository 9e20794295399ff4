"""Load on the service: 2 workers on loopback, wrk on a mix of every route.

    .venv/bin/python -m bench.load [--seconds 60] [--connections 64] [--workers 2]

Starts ``python -m app`` with the workers, warms it up, then drives it with wrk (installed
with apt-get when missing) rotating over the bodies of bench/load/mix.py, and prints
requests/s, p50/p90/p99 latency, the non-2xx count, the socket errors and each worker's RSS
(from /proc) at start and end. Before and after the load the same bodies are sent on fresh
connections to both workers: the answers must be byte-identical. The run passes with zero
errors, memory growth under 10 % and identical answers; it then records its rows in
RELIABILITY.md (``--no-record`` to skip).
"""

from __future__ import annotations

import threading
from concurrent.futures import ThreadPoolExecutor
from typing import Any

from .mix import Call, mix
from .service import Service, io_read_bytes, request, rss_kib, start_service
from .wrk import WrkResult, run_wrk

MAX_GROWTH = 0.10


def answers(service: Service, calls: tuple[Call, ...], repeat: int,
            concurrency: int = 8) -> dict[str, set[bytes]]:
    """Each call sent ``repeat`` times on fresh connections; the distinct (status, body)."""
    jobs = [c for c in calls for _ in range(repeat)]

    def one(call: Call) -> tuple[str, bytes]:
        status, body = request(service.port, call.method, call.path, call.body)
        return call.name, b"%d " % status + body

    out: dict[str, set[bytes]] = {c.name: set() for c in calls}
    with ThreadPoolExecutor(concurrency) as pool:
        for name, answer in pool.map(one, jobs):
            out[name].add(answer)
    return out


def answers_per_worker(service: Service, call: Call, repeat: int,
                       concurrency: int = 8) -> tuple[set[bytes], dict[int, int]]:
    """``call`` ``repeat`` times, and how many request bytes each worker read meanwhile
    (/proc/<pid>/io rchar): a worker that read at least one body served at least one."""
    before = {pid: io_read_bytes(pid) for pid in service.worker_pids()}
    got = answers(service, (call,), repeat, concurrency)[call.name]
    read = {pid: io_read_bytes(pid) - n for pid, n in before.items()}
    return got, read


class MemorySampler:
    """Every worker's RSS once a second while the load runs: the peak of each."""

    def __init__(self, service: Service, every_s: float = 1.0) -> None:
        self.service = service
        self.every_s = every_s
        self.peak: dict[int, int] = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        while not self._stop.wait(self.every_s):
            for pid, kib in self.service.rss().items():
                if kib is not None:
                    self.peak[pid] = max(self.peak.get(pid, 0), kib)

    def __enter__(self) -> MemorySampler:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(5)


def run_load(seconds: float = 60, connections: int = 64, workers: int = 2,
             warmup_s: float = 5, threads: int = 2, repeat: int = 6) -> dict[str, Any]:
    """One load run on a fresh service; every figure of the report, and ``passed``."""
    calls = mix()
    service = start_service(workers)
    try:
        pids = service.worker_pids()
        cold = {pid: rss_kib(pid) for pid in pids}
        reference = answers(service, calls, repeat)
        # First use allocates for good (imports, BLAS buffers, pydantic caches): warm up at
        # the same concurrency before the memory at start is read.
        warm = run_wrk(service.url, warmup_s, connections, threads) if warmup_s > 0 else None
        start = {pid: rss_kib(pid) for pid in pids}
        with MemorySampler(service) as sampler:
            load = run_wrk(service.url, seconds, connections, threads)
        end = {pid: rss_kib(pid) for pid in pids}
        after = answers(service, calls, repeat)
        same_workers = service.worker_pids() == pids
        healthy = service.healthy()
    finally:
        service.stop()
        log = service.log_text()
        service.log.unlink(missing_ok=True)

    memory = []
    for pid in pids:
        s, e = start.get(pid), end.get(pid)
        growth = (e - s) / s if s and e else None
        memory.append({"pid": pid, "cold_kib": cold.get(pid), "start_kib": s, "end_kib": e,
                       "peak_kib": sampler.peak.get(pid), "growth": growth})
    distinct = {name: len(v) for name, v in reference.items()}
    identical = all(n == 1 for n in distinct.values()) and after == reference
    all_ok = all(a.startswith(b"200 ") for v in reference.values() for a in v)
    max_growth = max((m["growth"] for m in memory if m["growth"] is not None), default=None)
    passed = (load.errors == 0 and max_growth is not None and max_growth < MAX_GROWTH
              and identical and all_ok and same_workers and healthy)
    return {
        "seconds": seconds, "connections": connections, "workers": workers,
        "threads": threads, "warmup": warm.as_dict() if warm else None,
        "load": load.as_dict(), "memory": memory, "max_growth": max_growth,
        "routes": [c.name for c in calls], "distinct_answers": distinct,
        "answers_identical_before_and_after": identical, "all_200": all_ok,
        "workers_unchanged": same_workers, "healthy_after": healthy, "passed": passed,
        "log_tail": log[-2000:] if not passed else "",
    }


def report(result: dict[str, Any]) -> str:
    load: dict[str, Any] = result["load"]
    lines = [
        f"load: {result['seconds']:g} s, {result['connections']} connections, "
        f"{result['workers']} workers, wrk -t{result['threads']}, "
        f"{len(result['routes'])} routes in rotation",
        f"  requests      {load['requests']}  ({load['rps']:.0f} requests/s)",
        f"  latency       p50 {load['p50_ms']:.2f} ms   p90 {load['p90_ms']:.2f} ms   "
        f"p99 {load['p99_ms']:.2f} ms   max {load['max_ms']:.2f} ms",
        f"  non-2xx       {load['non_2xx']}",
        "  socket errors " + ", ".join(f"{k} {v}" for k, v in load["socket_errors"].items()),
    ]
    for m in result["memory"]:
        growth = "n/a" if m["growth"] is None else f"{100 * m['growth']:+.1f} %"
        lines.append(f"  worker {m['pid']:>7}  RSS cold {m['cold_kib']} KiB, start "
                     f"{m['start_kib']} KiB, end {m['end_kib']} KiB, peak {m['peak_kib']} KiB "
                     f"({growth})")
    lines.append(f"  answers byte-identical before and after, on both workers: "
                 f"{result['answers_identical_before_and_after']}")
    verdict = "PASS" if result["passed"] else "FAIL"
    lines.append(f"{verdict}: load ({load['errors']} errors, max memory growth "
                 f"{100 * (result['max_growth'] or 0):.1f} % < {100 * MAX_GROWTH:.0f} %)")
    return "\n".join(lines)


__all__ = ["MAX_GROWTH", "WrkResult", "answers", "answers_per_worker", "report", "run_load"]
