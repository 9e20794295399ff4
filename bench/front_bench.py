"""The cost of the front (issue 26): single-item routes beside a bare FastAPI echo app.

The service is started as the README starts it (``python -m app``, one worker, default
settings, plus TRIFOCAL_BENCHMARK_ROUTES=1 for its own echo routes); beside it the bare app
of bench/bare_echo.py (``uvicorn bench.bare_echo:app``: FastAPI and uvicorn's defaults, no
middleware) validates the same request models with pydantic and returns them. ``hey -c 16``
runs for ``--duration`` seconds on each, in turns (bare, route, service echo, then the
reverse order), ``--reps`` times per route after an untimed warm-up; the ratio of a repetition
is the route's requests/s over the bare echo's measured next to it, and the summary gives
the median and the spread of those ratios. The server's CPU per request (user + system from
/proc, over each run) gives a steadier ratio on a shared machine: bare CPU / route CPU is the
throughput ratio a dedicated core would give. The bodies are bench/http_bench.py's (issue 5).

    .venv/bin/python bench/front_bench.py [--reps 5] [--duration 4] [--tree DIR]

``--tree`` runs the service of another checkout (e.g. an older commit), with this tree's bare
app; ``--before DIR`` runs a second service, of that checkout, beside this one in the same
turns (its route and echo after this one's), so that a change is measured before and after in
one run: ``ratio_before`` and ``after_over_before`` in the summary. Writes
bench/results/front.json. Needs hey (Debian package ``hey``). Every server listens on
127.0.0.1 and is stopped when the run ends. The machine is shared: compare the ratios, not
the requests/s.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import httpx

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))
from _common import RESULTS, machine, median, now, write_json  # noqa: E402
from http_bench import dumps, single_bodies  # noqa: E402

PYTHON = str(ROOT / ".venv" / "bin" / "python")
BARE = {"from_cameras": "/echo-from-cameras", "fundamental": "/echo-fundamental",
        "transfer_lines_1": "/echo-transfer-lines", "check": "/echo-check"}
GOALS = {"from_cameras": 0.7, "fundamental": 0.7, "transfer_lines_1": 0.7, "check": 0.5}


def start(cmd: list[str], cwd: Path, env: dict[str, str], url: str, ready: str) -> Any:
    log = tempfile.NamedTemporaryFile(prefix="front-bench-", suffix=".log", delete=False)
    proc = subprocess.Popen(cmd, cwd=cwd, env=env, stdout=log, stderr=subprocess.STDOUT,
                            start_new_session=True)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"{cmd} exited: {Path(log.name).read_text()[-2000:]}")
        try:
            httpx.post(url + ready, json={}, timeout=2)
            return proc, log.name
        except httpx.HTTPError:
            time.sleep(0.2)
    proc.kill()
    raise RuntimeError(f"{cmd} not ready")


def stop(proc: Any) -> None:
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(15)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(5)


def cpu_s(pid: int) -> float:
    """User and system CPU seconds of ``pid``, all its threads."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def hey(url: str, body: Path, duration: float, connections: int, pid: int | None = None,
        keep_alive: bool = True) -> dict[str, Any]:
    """hey's requests/s and median and 99th-percentile latency on ``url`` (keep-alive
    connections, or a new one per request); with ``pid``, the server's CPU µs per request."""
    c0 = cpu_s(pid) if pid else 0.0
    command = [shutil.which("hey") or "hey", "-z", f"{duration}s", "-c", str(connections),
               "-m", "POST", "-T", "application/json", "-D", str(body), url]
    if not keep_alive:
        command.insert(1, "-disable-keepalive")
    out = subprocess.run(command, capture_output=True, text=True, timeout=duration + 60,
                         check=True).stdout
    rps = float(re.search(r"Requests/sec:\s+([\d.]+)", out).group(1))  # type: ignore[union-attr]
    codes = dict(re.findall(r"\[(\d{3})\]\s+(\d+) responses", out))
    errors = re.search(r"Error distribution:(.*)", out, re.S)
    if set(codes) != {"200"} or errors:
        detail = errors.group(1)[:300] if errors else ""
        raise RuntimeError(f"{url}: not only 200s: {codes} {detail}")
    n = int(codes["200"])
    cpu = (cpu_s(pid) - c0) * 1e6 / n if pid else None
    latency = dict(re.findall(r"\s(\d+)% in ([\d.]+) secs", out))
    return {"rps": rps, "responses": n, "cpu_us": cpu,
            "p50_ms": 1000 * float(latency["50"]), "p99_ms": 1000 * float(latency["99"])}


def hey_parser(doc: str | None) -> argparse.ArgumentParser:
    """The command line of the front's hey benchmarks: ``doc`` and the load's options."""
    parser = argparse.ArgumentParser(description=doc,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--duration", type=float, default=4.0, help="seconds of each hey run")
    parser.add_argument("--connections", type=int, default=16, help="hey's connections")
    return parser


def main() -> None:
    parser = hey_parser(__doc__)
    parser.add_argument("--reps", type=int, default=5)
    parser.add_argument("--warmup", type=float, default=2.0)
    parser.add_argument("--tree", type=Path, default=ROOT)
    parser.add_argument("--before", type=Path, default=None)
    parser.add_argument("--port", type=int, default=18150)
    parser.add_argument("--pairs", nargs="*", default=list(BARE))
    parser.add_argument("--out", type=Path, default=RESULTS / "front.json")
    cfg = parser.parse_args()

    pairs = {k: v for k, v in single_bodies().items() if k in cfg.pairs}
    base_env = {k: v for k, v in os.environ.items() if not k.startswith("TRIFOCAL_")}
    bare_url = f"http://127.0.0.1:{cfg.port}"
    svc_url = f"http://127.0.0.1:{cfg.port + 1}"
    tmp = Path(tempfile.mkdtemp(prefix="front-bench-"))
    bare, bare_log = start([PYTHON, "-m", "uvicorn", "bench.bare_echo:app", "--host",
                            "127.0.0.1", "--port", str(cfg.port), "--log-level", "warning"],
                           ROOT, base_env, bare_url, "/echo-check")
    old_url = f"http://127.0.0.1:{cfg.port + 2}"
    svc, svc_log, old, old_log = None, None, None, None
    cells: list[dict[str, Any]] = []
    try:
        svc, svc_log = start([PYTHON, "-m", "app"], cfg.tree.resolve(), {
            **base_env, "TRIFOCAL_PORT": str(cfg.port + 1), "TRIFOCAL_LOG_LEVEL": "warning",
            "TRIFOCAL_BENCHMARK_ROUTES": "1"}, svc_url, "/healthz")
        if cfg.before is not None:
            old, old_log = start([PYTHON, "-m", "app"], cfg.before.resolve(), {
                **base_env, "TRIFOCAL_PORT": str(cfg.port + 2), "TRIFOCAL_LOG_LEVEL": "warning",
                "TRIFOCAL_BENCHMARK_ROUTES": "1"}, old_url, "/healthz")
        for name, p in pairs.items():
            body = tmp / f"{name}.json"
            body.write_bytes(dumps(p["body"]))
            urls = {"bare": bare_url + BARE[name], "route": svc_url + p["route"],
                    "echo": svc_url + p["baseline"]}
            if old is not None:
                urls |= {"route_before": old_url + p["route"],
                         "echo_before": old_url + p["baseline"]}
            for url in urls.values():
                r = httpx.post(url, content=body.read_bytes(),
                               headers={"content-type": "application/json"})
                if r.status_code != 200:
                    raise RuntimeError(f"{url}: {r.status_code} {r.text[:300]}")
                hey(url, body, cfg.warmup, cfg.connections)
            for rep in range(cfg.reps):
                order = tuple(urls) if rep % 2 == 0 else tuple(urls)[::-1]
                got: dict[str, float] = {}
                pids = {"bare": bare.pid, "route": svc.pid, "echo": svc.pid,
                        "route_before": old.pid if old else 0,
                        "echo_before": old.pid if old else 0}
                for which in order:
                    r = hey(urls[which], body, cfg.duration, cfg.connections, pids[which])
                    got[which], got[which + "_cpu_us"] = r["rps"], r["cpu_us"]
                cells.append({"pair": name, "rep": rep, **got,
                              "ratio": got["route"] / got["bare"],
                              "echo_ratio": got["echo"] / got["bare"],
                              "cpu_ratio": got["bare_cpu_us"] / got["route_cpu_us"],
                              "echo_cpu_ratio": got["bare_cpu_us"] / got["echo_cpu_us"],
                              **({"ratio_before": got["route_before"] / got["bare"],
                                  "echo_ratio_before": got["echo_before"] / got["bare"]}
                                 if old is not None else {})})
                print(f"  {name:18s} rep {rep}: bare {got['bare']:7.0f}  route "
                      f"{got['route']:7.0f}  service echo {got['echo']:7.0f} req/s  ratio "
                      f"{got['route'] / got['bare']:.2f}; server CPU us/request bare "
                      f"{got['bare_cpu_us']:.0f} route {got['route_cpu_us']:.0f} echo "
                      f"{got['echo_cpu_us']:.0f}" + (
                          f"; before: route {got['route_before']:7.0f} ratio "
                          f"{got['route_before'] / got['bare']:.2f}" if old else ""), flush=True)
    finally:
        if svc is not None:
            stop(svc)
        if old is not None:
            stop(old)
        stop(bare)
        shutil.rmtree(tmp, ignore_errors=True)
        for log in (bare_log, svc_log, old_log):
            if log:
                Path(log).unlink(missing_ok=True)
    summary = []
    for name in pairs:
        mine = [c for c in cells if c["pair"] == name]
        ratios = [c["ratio"] for c in mine]
        echo = [c["echo_ratio"] for c in mine]
        summary.append({"pair": name, "route": pairs[name]["route"], "goal": GOALS[name],
                        "bare_rps": median([c["bare"] for c in mine]),
                        "route_rps": median([c["route"] for c in mine]),
                        "echo_rps": median([c["echo"] for c in mine]),
                        "ratio": median(ratios), "ratio_min": min(ratios),
                        "ratio_max": max(ratios), "echo_ratio": median(echo),
                        "echo_ratio_min": min(echo), "echo_ratio_max": max(echo),
                        "cpu_ratio": median([c["cpu_ratio"] for c in mine]),
                        "echo_cpu_ratio": median([c["echo_cpu_ratio"] for c in mine]),
                        "bare_cpu_us": median([c["bare_cpu_us"] for c in mine]),
                        "route_cpu_us": median([c["route_cpu_us"] for c in mine]),
                        "echo_cpu_us": median([c["echo_cpu_us"] for c in mine]),
                        "met": median(ratios) >= GOALS[name], "reps": len(ratios)})
        if old is not None:
            before = [c["ratio_before"] for c in mine]
            summary[-1] |= {"ratio_before": median(before), "ratio_before_min": min(before),
                            "ratio_before_max": max(before),
                            "echo_ratio_before": median([c["echo_ratio_before"] for c in mine]),
                            "cpu_ratio_before": median([c["bare_cpu_us"] / c["route_before_cpu_us"]
                                                        for c in mine]),
                            "route_before_cpu_us": median([c["route_before_cpu_us"]
                                                           for c in mine]),
                            "after_over_before": median([c["route"] / c["route_before"]
                                                         for c in mine])}
    for s in summary:
        print(f"{s['pair']:18s} {s['ratio']:.2f}x the bare echo (spread {s['ratio_min']:.2f}-"
              f"{s['ratio_max']:.2f}; goal {s['goal']}); the service's echo "
              f"{s['echo_ratio']:.2f}x; CPU per request: route {s['cpu_ratio']:.2f}x, "
              f"service echo {s['echo_cpu_ratio']:.2f}x the bare echo's" + (
                  f"; before: {s['ratio_before']:.2f}x ({s['ratio_before_min']:.2f}-"
                  f"{s['ratio_before_max']:.2f}), CPU {s['cpu_ratio_before']:.2f}x, after/before "
                  f"{s['after_over_before']:.2f}"
                  if "ratio_before" in s else ""))
    write_json(cfg.out, {"when": now(), "machine": machine(), "tree": str(cfg.tree),
                         "before": str(cfg.before) if cfg.before else None,
                         "settings": {k: getattr(cfg, k) for k in
                                      ("reps", "duration", "warmup", "connections")},
                         "summary": summary, "cells": cells})


if __name__ == "__main__":
    main()
