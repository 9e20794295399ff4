"""Faults injected into the running service, each with a PASS/FAIL line.

    .venv/bin/python -m bench.faults [nginx] [worker] [sigterm] [--seconds 15]

nginx
    Two instances (1 worker each) behind nginx (config written to a temp dir, loopback only;
    installed with apt-get when missing), wrk through nginx on the route mix, and one instance
    SIGKILLed a third of the way in. nginx retries a failed request on the other instance:
    for errors and timeouts on every route, and also for POSTs under /v1/, which are pure
    functions of their body (no state, no side effect), so that sending one twice is harmless.
    nginx never retries once it has begun to relay a response. Passes when the client sees
    at most a handful of errors and the survivor's answers, through nginx, are byte-identical
    to those given before the kill.
worker
    One instance with 2 workers, wrk on it, and one worker SIGKILLed. uvicorn's supervisor
    (0.56: ``Multiprocess.keep_subprocess_alive``, every 0.5 s) starts a new worker. Passes
    when a new worker is up, both workers answer, the answers are unchanged, and a short load
    afterwards sees zero errors. Requests in flight on the killed worker's connections are
    lost (no proxy in front to retry them): they are counted, bounded by the connections.
sigterm
    One instance with 2 workers, slow requests in flight (a check of 2000 tensors, seconds
    each), then SIGTERM to the service. Passes when every one of them completes with 200 and
    the right body (uvicorn stops accepting, drains, then exits), and the service exits 0.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import tempfile
import threading
import time
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from bench.load import answers, answers_per_worker
from bench.load.mix import Call, large_transfer, mix
from bench.load.service import (
    HOST,
    Service,
    alive,
    ensure_tool,
    free_port,
    post_json,
    request,
    start_service,
)
from bench.load.wrk import WrkResult, run_wrk

NGINX_CONF = """\
worker_processes 1;
daemon off;
pid {tmp}/nginx.pid;
error_log {tmp}/error.log warn;
events {{ worker_connections 1024; }}
http {{
    access_log off;
    client_body_temp_path {tmp}/body;
    proxy_temp_path {tmp}/proxy;
    fastcgi_temp_path {tmp}/fastcgi;
    uwsgi_temp_path {tmp}/uwsgi;
    scgi_temp_path {tmp}/scgi;
    client_max_body_size 64m;
    upstream trifocal {{
{servers}
        keepalive 32;
    }}
    server {{
        listen {host}:{port};
        proxy_http_version 1.1;
        proxy_set_header Connection "";
        proxy_connect_timeout 1s;
        # Above the service's own 30 s compute deadline: a timeout here means a hung instance.
        proxy_read_timeout 60s;
        proxy_next_upstream_tries 2;
        proxy_next_upstream_timeout 30s;
        # Every POST under /v1/ is a pure function of its body: retrying it is safe.
        # Not http_503: that is the compute deadline, and another instance would only spend
        # the same 30 s again.
        location /v1/ {{
            proxy_pass http://trifocal;
            proxy_next_upstream error timeout non_idempotent;
        }}
        # Anything else (GET /healthz, /docs) is retried as nginx retries by default:
        # idempotent methods only.
        location / {{
            proxy_pass http://trifocal;
            proxy_next_upstream error timeout;
        }}
    }}
}}
"""


@dataclass
class Nginx:
    process: subprocess.Popen[bytes]
    port: int
    tmp: Path

    def error_log(self) -> str:
        try:
            return (self.tmp / "error.log").read_text(errors="replace")
        except OSError:
            return ""


@contextlib.contextmanager
def running_nginx(upstream_ports: list[int], port: int | None = None) -> Iterator[Nginx]:
    nginx = ensure_tool("nginx")
    with tempfile.TemporaryDirectory(prefix="trifocal-nginx-") as tmp:
        # Started as root, nginx's workers run as nobody: they must reach the temp paths
        # (request bodies over 16 kB are buffered there).
        os.chmod(tmp, 0o755)
        port = port or free_port()
        # max_fails=0: nginx never takes an instance out of the rotation. With max_fails=1 a
        # restarting instance's refusals took it out, and one slow answer of the survivor on
        # this busy machine then took that one out too: 'no live upstreams', every request a
        # 502 for fail_timeout (the rolling restart lost thousands). A refused connection is
        # retried on the other instance at once (proxy_next_upstream error) either way.
        servers = "\n".join(f"        server {HOST}:{p} max_fails=0;"
                            for p in upstream_ports)
        conf = Path(tmp) / "nginx.conf"
        conf.write_text(NGINX_CONF.format(tmp=tmp, servers=servers, host=HOST, port=port))
        check = subprocess.run([nginx, "-t", "-q", "-p", tmp, "-c", str(conf)],
                               capture_output=True, text=True, timeout=30)
        if check.returncode != 0:
            raise RuntimeError(f"nginx -t refused the config:\n{check.stderr}")
        process = subprocess.Popen([nginx, "-p", tmp, "-c", str(conf)],
                                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                   start_new_session=True)
        proxy = Nginx(process, port, Path(tmp))
        try:
            deadline = time.monotonic() + 20
            while time.monotonic() < deadline:
                if process.poll() is not None:
                    raise RuntimeError(f"nginx exited:\n{proxy.error_log()}")
                with contextlib.suppress(OSError):
                    if request(port, "GET", "/healthz", timeout=2)[0] == 200:
                        break
                time.sleep(0.1)
            else:
                raise RuntimeError(f"nginx did not answer in 20 s:\n{proxy.error_log()}")
            yield proxy
        finally:
            # SIGQUIT is nginx's graceful stop; SIGKILL if it lingers.
            if process.poll() is None:
                process.send_signal(signal.SIGQUIT)
                try:
                    process.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    process.kill()
                    process.wait(timeout=10)


@dataclass
class _Port:
    """A Service-like handle on a port, for answers() through nginx."""

    port: int


def _wrk_in_background(url: str, seconds: float, connections: int,
                       ) -> tuple[threading.Thread, dict[str, WrkResult | BaseException]]:
    out: dict[str, WrkResult | BaseException] = {}

    def run() -> None:
        try:
            out["wrk"] = run_wrk(url, seconds, connections)
        except BaseException as exc:  # reported by the caller
            out["wrk"] = exc

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    return thread, out


def _wrk_result(thread: threading.Thread, out: dict[str, Any], seconds: float) -> WrkResult:
    thread.join(seconds + 120)
    result = out.get("wrk")
    if isinstance(result, BaseException):
        raise result
    if result is None:
        raise RuntimeError("wrk did not finish")
    return result


def _stop_all(services: list[Service]) -> None:
    for s in services:
        s.stop()
        s.log.unlink(missing_ok=True)


def _line(name: str, passed: bool, text: str) -> str:
    return f"{'PASS' if passed else 'FAIL'}: {name}: {text}"


# ---------------------------------------------------------------------------- (a) nginx


def fault_nginx(seconds: float = 15, connections: int = 32, max_errors: int = 5,
                ) -> dict[str, Any]:
    calls = (*mix(), large_transfer())  # the 100 kB body goes through nginx's temp files
    services = [start_service(workers=1), start_service(workers=1)]
    try:
        reference = answers(services[0], calls, 1)
        with running_nginx([s.port for s in services]) as proxy:
            through = answers(_Port(proxy.port), calls, 2)  # type: ignore[arg-type]
            thread, out = _wrk_in_background(f"http://{HOST}:{proxy.port}", seconds,
                                             connections)
            time.sleep(seconds / 3)
            victim, survivor = services
            victim.process.send_signal(signal.SIGKILL)
            victim.process.wait(timeout=10)
            killed_at = time.monotonic()
            load = _wrk_result(thread, out, seconds)
            after = answers(_Port(proxy.port), calls, 3)  # type: ignore[arg-type]
            direct = answers(survivor, calls, 1)
            survivor_alive = survivor.healthy()
            # One [error] line per request that failed on the dead instance, which nginx
            # then sent to the other one.
            retried = sum(1 for x in proxy.error_log().splitlines()
                          if "[error]" in x and "upstream" in x)
    finally:
        _stop_all(services)
    correct = after == reference == direct == through
    passed = load.errors <= max_errors and correct and survivor_alive
    return {
        "name": "nginx", "seconds": seconds, "connections": connections,
        "load": load.as_dict(), "errors": load.errors, "max_errors": max_errors,
        "killed_after_s": round(seconds / 3, 1), "survivor_healthy": survivor_alive,
        "answers_identical": correct, "retried_by_nginx": retried,
        "passed": passed, "since_kill_s": round(time.monotonic() - killed_at, 1),
        "line": _line("nginx failover", passed,
                      f"{load.requests} requests through nginx, one of 2 instances SIGKILLed "
                      f"at {seconds / 3:.0f} s: {retried} requests failed upstream and were "
                      f"retried by nginx, {load.errors} client errors "
                      f"({load.non_2xx} non-2xx, {sum(load.socket_errors.values())} socket; "
                      f"limit {max_errors}); survivor's answers identical: {correct}"),
    }


# ---------------------------------------------------------------------------- (b) worker


def both_workers_answer(service: Service, call: Call, repeat: int = 60, rounds: int = 5,
                        ) -> tuple[bool, set[bytes], dict[int, int]]:
    """True when every worker read at least one copy of ``call``'s body while it was sent
    ``repeat`` times on fresh connections (8 at a time), in up to ``rounds`` rounds: which
    worker accepts a connection is the kernel's choice, and the faster the requests, the
    likelier one worker takes a whole round."""
    assert call.body is not None
    got: set[bytes] = set()
    read: dict[int, int] = {}
    for _ in range(rounds):
        more, just = answers_per_worker(service, call, repeat)
        got |= more
        for pid, n in just.items():
            read[pid] = read.get(pid, 0) + n
        if all(n >= len(call.body) for n in read.values()) and len(read) == service.workers:
            return True, got, read
    return False, got, read


def fault_worker(seconds: float = 12, connections: int = 16, restart_within_s: float = 20,
                 ) -> dict[str, Any]:
    calls = mix()
    big = large_transfer()
    # Log level info: each worker logs its start, which times the replacement.
    service = start_service(workers=2, env={"TRIFOCAL_LOG_LEVEL": "info"})
    try:
        reference = answers(service, calls, 1)
        before_pids = service.worker_pids()
        thread, out = _wrk_in_background(service.url, seconds, connections)
        time.sleep(seconds / 3)
        victim = before_pids[0]
        os.kill(victim, signal.SIGKILL)
        killed = time.monotonic()
        restarted_after = ready_after = None
        while time.monotonic() - killed < restart_within_s:
            pids = service.worker_pids()
            if len(pids) == 2 and victim not in pids:
                if restarted_after is None:
                    restarted_after = time.monotonic() - killed
                if set(pids) <= service.ready_pids():
                    ready_after = time.monotonic() - killed
                    break
            time.sleep(0.05)
        load = _wrk_result(thread, out, seconds)
        after_pids = service.worker_pids()
        both, got, read = both_workers_answer(service, big)
        after = answers(service, calls, 2)
        calm = run_wrk(service.url, 3, connections)
        supervisor_alive = alive(service.pid)
    finally:
        service.stop()
        log = service.log_text()
        service.log.unlink(missing_ok=True)
    correct = after == reference and len(got) == 1
    passed = (ready_after is not None and both and correct and calm.errors == 0
              and supervisor_alive and load.errors <= connections)
    return {
        "name": "worker", "seconds": seconds, "connections": connections,
        "killed_pid": victim, "workers_before": before_pids, "workers_after": after_pids,
        "restarted_after_s": None if restarted_after is None else round(restarted_after, 2),
        "ready_after_s": None if ready_after is None else round(ready_after, 2),
        "load": load.as_dict(), "errors_during_kill": load.errors,
        "after_load": calm.as_dict(), "both_workers_answer": both, "read_bytes": read,
        "answers_identical": correct, "passed": passed,
        "log_tail": log[-1500:] if not passed else "",
        "line": _line("worker SIGKILL", passed,
                      f"worker {victim} of 2 SIGKILLed under load ({connections} connections): "
                      + (f"a new worker started {restarted_after:.1f} s after, serving at "
                         f"{ready_after:.1f} s" if restarted_after is not None
                         and ready_after is not None else "NOT replaced in time")
                      + f"; {load.errors} requests lost in flight ({load.requests} served); "
                      f"then both workers answer: {both}, answers identical: {correct}, "
                      f"{calm.requests} requests in 3 s with {calm.errors} errors"),
    }


# ---------------------------------------------------------------------------- (c) sigterm


def fault_sigterm(in_flight: int = 4, tensors: int = 2000, under_load: bool = True,
                  ) -> dict[str, Any]:
    rng = np.random.default_rng(5)
    bodies = [{"tensors": np.round(rng.normal(size=(tensors, 3, 3, 3)), 6).tolist()}
              for _ in range(in_flight)]
    service = start_service(workers=2)
    try:
        expected = [post_json(service.port, "/v1/trifocal/check/batch", b, timeout=120)
                    for b in bodies[:1]]
        started = time.monotonic()
        with ThreadPoolExecutor(in_flight) as pool:
            futures = [pool.submit(_post_safely, service.port, b) for b in bodies]
            time.sleep(0.7)  # every body sent, every computation under way
            service.signal(signal.SIGTERM)
            signalled = time.monotonic()
            results = [f.result() for f in futures]
        try:
            code = service.process.wait(timeout=60)
        except subprocess.TimeoutExpired:
            code = None
        exited_after = time.monotonic() - signalled
        refused_after = _refused(service.port)
    finally:
        service.stop()
        log = service.log_text()
        service.log.unlink(missing_ok=True)
    statuses = [r[0] for r in results]
    completed = sum(1 for s in statuses if s == 200)
    first_ok = results[0][:2] == expected[0]
    valid = all(s == 200 and len(json.loads(b)["results"]) == tensors for s, b, _ in results
                if s == 200)
    passed = completed == in_flight and valid and first_ok and code == 0 and refused_after
    slowest = max(r[2] for r in results) - started
    lone = sigterm_under_load() if under_load else None
    note = "" if lone is None else (
        f"; for the record, SIGTERM to a lone service under wrk ({lone['connections']} "
        f"keep-alive connections) lost {lone['read_errors'] + lone['non_2xx']} requests sent "
        "as idle connections were closed (nginx retries those: see rolling restart)")
    return {
        "name": "sigterm", "in_flight": in_flight, "tensors_per_request": tensors,
        "statuses": statuses, "completed_200": completed, "exit_code": code,
        "exited_after_s": round(exited_after, 2), "slowest_request_s": round(slowest, 2),
        "answers_identical": first_ok, "refused_after_exit": refused_after,
        "passed": passed, "log_tail": log[-1500:] if not passed else "",
        "lone_under_load": lone,
        "line": _line("SIGTERM drain", passed,
                      f"{in_flight} checks of {tensors} tensors in flight at SIGTERM: "
                      f"{completed}/{in_flight} completed with 200 (slowest {slowest:.1f} s), "
                      f"service exited {code} {exited_after:.1f} s after the signal, "
                      f"new connections then refused: {refused_after}" + note),
    }


def _post_safely(port: int, body: Any) -> tuple[int | str, bytes, float]:
    try:
        status, raw = post_json(port, "/v1/trifocal/check/batch", body, timeout=120)
        return status, raw, time.monotonic()
    except OSError as exc:
        return type(exc).__name__, str(exc).encode(), time.monotonic()


def _refused(port: int) -> bool:
    try:
        request(port, "GET", "/healthz", timeout=2)
    except ConnectionRefusedError:
        return True
    except OSError:
        return False
    return False


# ---------------------------------------------------------------------------- (d) rolling


def _sigterm_and_restart(service: Service) -> tuple[Service, float]:
    """SIGTERM ``service``, wait for it to exit, start it again on its port: (new, exit s)."""
    service.signal(signal.SIGTERM)
    started = time.monotonic()
    service.process.wait(timeout=60)
    exited = time.monotonic() - started
    service.log.unlink(missing_ok=True)
    return start_service(workers=service.workers, port=service.port), exited


def fault_rolling(seconds: float = 20, connections: int = 32, max_errors: int = 0,
                  ) -> dict[str, Any]:
    """Both instances behind nginx restarted in turn (SIGTERM, then start again) under wrk."""
    calls = mix()
    services = [start_service(workers=1), start_service(workers=1)]
    exits: list[float] = []
    try:
        reference = answers(services[0], calls, 1)
        with running_nginx([s.port for s in services]) as proxy:
            thread, out = _wrk_in_background(f"http://{HOST}:{proxy.port}", seconds,
                                             connections)
            begin = time.monotonic()
            for i, at in enumerate((0.2, 0.6)):
                time.sleep(max(0.0, begin + at * seconds - time.monotonic()))
                services[i], exited = _sigterm_and_restart(services[i])
                exits.append(round(exited, 2))
            load = _wrk_result(thread, out, seconds)
            after = answers(_Port(proxy.port), calls, 2)  # type: ignore[arg-type]
    finally:
        _stop_all(services)
    correct = after == reference
    passed = load.errors <= max_errors and correct
    return {
        "name": "rolling", "seconds": seconds, "connections": connections,
        "load": load.as_dict(), "errors": load.errors, "exit_after_sigterm_s": exits,
        "answers_identical": correct, "passed": passed,
        "line": _line("rolling restart behind nginx", passed,
                      f"{load.requests} requests through nginx while each of the 2 instances "
                      f"was SIGTERMed and started again in turn: {load.errors} client errors "
                      f"(limit {max_errors}); answers identical: {correct}"),
    }


def sigterm_under_load(seconds: float = 6, connections: int = 16) -> dict[str, Any]:
    """For the record, not a pass/fail: SIGTERM to a lone service under wrk. Requests sent on
    keep-alive connections just as the draining server closes them (idle between two
    requests) are lost: nothing had read them. Behind nginx they are retried (fault_rolling).
    """
    service = start_service(workers=2)
    try:
        thread, out = _wrk_in_background(service.url, seconds, connections)
        time.sleep(seconds / 3)
        service.signal(signal.SIGTERM)
        service.process.wait(timeout=60)
        load = _wrk_result(thread, out, seconds)
    finally:
        service.stop()
        service.log.unlink(missing_ok=True)
    # After the exit every reconnection of wrk fails: only read errors and non-2xx are
    # answers lost around the signal.
    return {"requests": load.requests, "read_errors": load.socket_errors["read_errors"],
            "non_2xx": load.non_2xx, "connections": connections}


FAULTS = {"nginx": fault_nginx, "worker": fault_worker, "sigterm": fault_sigterm,
          "rolling": fault_rolling}
