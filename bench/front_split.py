"""Where a single-item request's CPU goes in the server (issue 26): inside the app or around it.

A 1-worker service started as ``python -m app`` starts it (``app.runtime.configure``, its
protocol, loop and worker app), except that the worker's ASGI app is wrapped to sum the thread
CPU time of each HTTP call (everything from uvicorn's call of the app to its return: the
middlewares, routing, validation, the route, the answer written to the transport), and
``geometry.check_tensors`` the same way. ``hey -c 16`` loads a route for ``--requests``
requests, in turns with the service's echo of the same body (``/v1/_baseline``); per request:

  process   the worker's user + system CPU (from getrusage, all its threads);
  app       the app's own calls (the sum above);
  outside   process - app: uvicorn's protocol and parser, the event loop, the kernel's
            sockets, the collector between calls;
  core      check_tensors alone.

The app's call never waits inside for these bodies (the body comes with its head, nothing
is awaited that blocks), so that its thread time is its own. Writes bench/results/front-split.json.

    .venv/bin/python bench/front_split.py [--reps 3] [--requests 3000] [--port 8617]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

ROUTES = {"check": "/v1/trifocal/check", "echo": "/v1/_baseline/echo-check"}


def serve(out: Path) -> None:
    """The worker, instrumented (run in the server's process)."""
    import uvicorn

    import app.geometry as geometry
    from app.runtime import configure, worker
    from app.settings import get_settings

    sums = {"app_s": 0.0, "calls": 0, "core_s": 0.0, "core_calls": 0}
    inner = geometry.check_tensors

    def timed_core(*args: Any, **kwargs: Any) -> Any:
        t0 = time.thread_time()
        try:
            return inner(*args, **kwargs)
        finally:
            sums["core_s"] += time.thread_time() - t0
            sums["core_calls"] += 1

    geometry.check_tensors = timed_core

    def factory() -> Any:
        app = worker.serve()

        async def timed(scope: Any, receive: Any, send: Any) -> None:
            if scope["type"] != "http":
                await app(scope, receive, send)
                return
            t0 = time.thread_time()
            try:
                await app(scope, receive, send)
            finally:
                sums["app_s"] += time.thread_time() - t0
                sums["calls"] += 1
                if sums["calls"] % 250 == 0:
                    usage = resource.getrusage(resource.RUSAGE_SELF)
                    tmp = out.with_suffix(".tmp")
                    tmp.write_text(json.dumps(
                        {**sums, "process_s": usage.ru_utime + usage.ru_stime}))
                    tmp.replace(out)
        return timed

    options = configure(get_settings())
    options.update(app=factory, workers=1)
    uvicorn.run(**options)


def main() -> None:
    from _common import RESULTS, machine, median, now, write_json

    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--reps", type=int, default=3)
    parser.add_argument("--requests", type=int, default=3000, help="a multiple of 250")
    parser.add_argument("--port", type=int, default=8617)
    parser.add_argument("--serve", type=Path, help=argparse.SUPPRESS)
    cfg = parser.parse_args()
    if cfg.serve is not None:
        serve(cfg.serve)
        return

    import httpx
    from http_bench import dumps, single_bodies

    tmp = Path(tempfile.mkdtemp(prefix="front-split-"))
    sums_file = tmp / "sums.json"
    body = tmp / "check.json"
    body.write_bytes(dumps(single_bodies()["check"]["body"]))
    env = {k: v for k, v in os.environ.items() if not k.startswith("TRIFOCAL_")}
    env |= {"TRIFOCAL_PORT": str(cfg.port), "TRIFOCAL_LOG_LEVEL": "warning",
            "TRIFOCAL_BENCHMARK_ROUTES": "1"}
    url = f"http://127.0.0.1:{cfg.port}"
    proc = subprocess.Popen([sys.executable, __file__, "--serve", str(sums_file)], cwd=ROOT,
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    cells: list[dict[str, Any]] = []
    try:
        for _ in range(300):
            try:
                httpx.get(url + "/healthz", timeout=1)
                break
            except httpx.HTTPError:
                time.sleep(0.2)

        def load(route: str, n: int) -> dict[str, float]:
            before = json.loads(sums_file.read_text()) if sums_file.exists() else None
            subprocess.run([shutil.which("hey") or "hey", "-n", str(n), "-c", "16", "-m",
                            "POST", "-T", "application/json", "-D", str(body), url + route],
                           check=True, capture_output=True, timeout=300)
            time.sleep(0.3)
            after = json.loads(sums_file.read_text())
            if before is None:
                return {}
            calls = after["calls"] - before["calls"]
            core = after["core_calls"] - before["core_calls"]
            per = {k: (after[k] - before[k]) * 1e6 / calls
                   for k in ("process_s", "app_s")}
            # (the sums are written every 250 calls: the last call before a snapshot can be
            # counted in the next load's; one call in thousands)
            return {"requests": calls, "process_us": per["process_s"], "app_us": per["app_s"],
                    "outside_us": per["process_s"] - per["app_s"],
                    "core_us": (after["core_s"] - before["core_s"]) * 1e6 / core
                    if core > 1 else 0.0}

        load(ROUTES["check"], 1000)                       # warm-up, and the first sums
        for rep in range(cfg.reps):
            order = list(ROUTES) if rep % 2 == 0 else list(ROUTES)[::-1]
            for name in order:
                got = load(ROUTES[name], cfg.requests)
                cells.append({"route": name, "rep": rep, **got})
                print(f"  rep {rep} {name:5s}: process {got['process_us']:4.0f} us/request, "
                      f"app {got['app_us']:4.0f}, outside {got['outside_us']:3.0f}"
                      + (f", check_tensors {got['core_us']:4.0f}" if name == "check" else ""),
                      flush=True)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, 15)
            proc.wait(15)
        shutil.rmtree(tmp, ignore_errors=True)
    summary = {name: {k: median([c[k] for c in cells if c["route"] == name])
                      for k in ("process_us", "app_us", "outside_us", "core_us")}
               for name in ROUTES}
    for name, s in summary.items():
        print(f"{name:5s} median: process {s['process_us']:.0f} us, app {s['app_us']:.0f}, "
              f"outside the app {s['outside_us']:.0f}"
              + (f", check_tensors {s['core_us']:.0f}" if name == "check" else ""))
    write_json(RESULTS / "front-split.json",
               {"part": "front-split", "date": now(), "machine": machine(),
                "settings": vars(cfg) | {"serve": None}, "summary": summary,
                "cells": cells})


if __name__ == "__main__":
    main()
