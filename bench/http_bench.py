"""The service over HTTP beside its own baselines, on 127.0.0.1 (issue 5, items 1, 2, 3, 6).

Parts (``--parts``, default all), each writing bench/results/http_<part>.json:

  single   requests/s of from-cameras, fundamental/from-cameras, transfer/lines with one line
           and check, each beside the /v1/_baseline echo route that validates the same request
           model with the same body; wrk, several connections, fixed duration after a warm-up,
           1 and 2 workers, medians of repetitions with route and baseline interleaved.
  bulk     check/batch with 10,000 realistic tensors end to end (httpx), beside the floor: the
           app's own parse, request validation and response serialisation of the same bodies
           in this process; the time per step in-process, and cProfile of the route.
  npy      tensors/s of check/batch with JSON and with application/x-npy bodies (N = 10,000
           and 100,000), and items/s of transfer/lines and transfer/points the same way;
           skipped with a message while check/batch does not take npy.
  scaling  time against N (1 ... 100,000) for check/batch (with, and without the distance when
           the route can skip it), transfer/lines and transfer/points; 1 worker with 1 and 2
           clients, 2 workers with 2 clients.
  collector  single-item routes on 1 worker with the collector settled (app/runtime/settle.py)
           and with CPython's defaults (TRIFOCAL_SETTLE_GC=0), in turns: wrk req/s and the
           50th and 99th percentile latencies.

    .venv/bin/python bench/http_bench.py [--parts single bulk npy scaling collector]
                                         [--quick]

Needs wrk (installed with apt-get when missing and running as root). The servers use the
service's default HTTP parser (TRIFOCAL_HTTP); BENCH_HTTP=httptools or h11 overrides it. Every
server is started here on a free 127.0.0.1 port and stopped when its part ends; every loop is
bounded by a count and a time budget. Absolute numbers on a shared machine mean little:
compare the ratios.
"""

from __future__ import annotations

import argparse
import cProfile
import inspect
import io
import json
import os
import pstats
import re
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import orjson
from starlette.requests import Request
from starlette.responses import Response

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import (  # noqa: E402
    RESULTS,
    machine,
    median,
    now,
    random_cameras,
    realistic_tensors,
    server,
    server_settings,
    timed,
    write_json,
)

PARTS = ("single", "bulk", "npy", "scaling", "collector")
CHECK_BATCH = "/v1/trifocal/check/batch"
NPY = "application/x-npy"
HTTP_TIMEOUT = 900.0


# --------------------------------------------------------------------------- tools

def ensure_tool(name: str) -> str:
    """Path of ``name``; apt-get installs it when missing (root only), else a clear exit."""
    path = shutil.which(name)
    if path:
        return path
    if hasattr(os, "geteuid") and os.geteuid() == 0 and shutil.which("apt-get"):
        print(f"{name} not found: apt-get update && apt-get install -y {name}", flush=True)
        subprocess.run(["apt-get", "update"], check=False, timeout=900)
        subprocess.run(["apt-get", "install", "-y", "--no-install-recommends", name],
                       check=False, timeout=900)
        path = shutil.which(name)
        if path:
            return path
    raise SystemExit(f"http_bench: '{name}' is required and was not found (and could not be "
                     f"installed): run `apt-get update && apt-get install -y {name}`")


def _default(x: Any) -> Any:
    if isinstance(x, np.ndarray):   # orjson takes only C-contiguous arrays itself
        return x.tolist()
    raise TypeError(f"cannot serialise {type(x).__name__}")


def dumps(obj: Any) -> bytes:
    return orjson.dumps(obj, option=orjson.OPT_SERIALIZE_NUMPY, default=_default)


def npy_bytes(a: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.save(buf, np.ascontiguousarray(a, dtype=np.float64), allow_pickle=False)
    return buf.getvalue()


# --------------------------------------------------------------------------- the app's schema

def openapi(client: Any, url: str) -> dict[str, Any]:
    r = client.get(url + "/openapi.json")
    r.raise_for_status()
    out: dict[str, Any] = r.json()
    return out


def _resolve(spec: dict[str, Any], schema: dict[str, Any]) -> dict[str, Any]:
    for _ in range(10):
        ref = schema.get("$ref")
        if not ref:
            break
        schema = spec["components"]["schemas"][ref.rsplit("/", 1)[1]]
    return schema


def distance_flag(spec: dict[str, Any], path: str,
                  where: tuple[str, ...] = ("body", "query")) -> dict[str, str] | None:
    """How to ask ``path`` to skip the distance, if it can: {"in": "body"|"query", "name"}.

    A boolean JSON body property or query parameter whose name mentions the distance, looked
    for in the order of ``where``.
    """
    op = spec.get("paths", {}).get(path, {}).get("post")
    if not op:
        return None
    for place in where:
        if place == "body":
            content = op.get("requestBody", {}).get("content", {})
            schema = _resolve(spec, content.get("application/json", {}).get("schema", {}))
            for name, prop in schema.get("properties", {}).items():
                prop = _resolve(spec, prop)
                types = {prop.get("type")} | {p.get("type") for p in prop.get("anyOf", [])}
                if "distance" in name.lower() and "boolean" in types:
                    return {"in": "body", "name": name}
        else:
            for p in op.get("parameters", []):
                if p.get("in") == "query" and "distance" in p.get("name", "").lower():
                    return {"in": "query", "name": p["name"]}
    return None


def with_flag(body: dict[str, Any], flag: dict[str, str] | None,
              distance: bool) -> tuple[dict[str, Any], dict[str, str]]:
    """(body, query params) asking for the distance or not."""
    if distance or flag is None:
        return body, {}
    if flag["in"] == "body":
        return {**body, flag["name"]: False}, {}
    return body, {flag["name"]: "false"}


def in_process_app() -> Any:
    from app.main import create_app
    from app.settings import Settings

    return create_app(Settings(max_batch_items=100_000, api_key=None, benchmark_routes=True))


def _routes(routes: Any, depth: int = 0) -> Any:
    """Every route, through FastAPI's included routers (their effective route contexts)."""
    for r in routes:
        yield r
        if depth < 5 and hasattr(r, "effective_candidates"):
            yield from _routes(r.effective_candidates(), depth + 1)


def find_route(app: Any, path: str) -> Any:
    for r in _routes(app.routes):
        if (getattr(r, "path", None) == path and "POST" in (getattr(r, "methods", None) or ())
                and hasattr(r, "endpoint")):
            return r
    raise LookupError(path)


class Pipeline:
    """The app's own steps for one route, outside HTTP: parse, validate, call, serialise.

    Mirrors fastapi.routing.get_request_handler as installed: Starlette's request.json()
    (stdlib json.loads), the body field's validate, the endpoint, the response field's
    validate and serialize_json (pydantic's dump_json), or the body of the Response an endpoint
    returns itself.
    """

    def __init__(self, app: Any, path: str):
        self.app = app
        self.route = find_route(app, path)
        self.body_field = self.route.body_field
        self.response_field = self.route.response_field
        self.params = list(inspect.signature(self.route.endpoint).parameters)

    def parse(self, body: bytes) -> Any:
        return json.loads(body)

    def validate(self, obj: Any) -> Any:
        if self.body_field is None:
            raise LookupError("the route reads its body itself")
        value, errors = self.body_field.validate(obj, {}, loc=("body",))
        if errors:
            raise ValueError(errors)
        return value

    def call(self, model: Any) -> Any:
        kwargs: dict[str, Any] = {}
        for p in self.params:
            if p == "body":
                kwargs[p] = model
            elif p == "limit":
                kwargs[p] = 100_000
            elif p == "request":            # what a JSON client sends: JSON answers
                kwargs[p] = Request({"type": "http", "method": "POST", "path": self.route.path,
                                     "headers": [(b"accept", b"application/json")],
                                     "query_string": b"", "app": self.app})
            else:
                raise LookupError(f"endpoint parameter {p!r} has no in-process value")
        result = self.route.endpoint(**kwargs)
        if inspect.iscoroutine(result):      # an async endpoint that never awaits: run it
            try:
                result.send(None)
            except StopIteration as done:
                return done.value
            raise RuntimeError("the endpoint awaited something; run it in an event loop")
        return result

    def serialise(self, result: Any) -> bytes:
        if isinstance(result, Response):     # the route wrote its answer itself
            body: bytes = bytes(result.body)
            return body
        value, errors = self.response_field.validate(result, {}, loc=("response",))
        if errors:
            raise ValueError(errors)
        out: bytes = self.response_field.serialize_json(value, by_alias=True)
        return out

    def response_model(self, obj: Any) -> Any:
        """The response model built from a plain dict, as the routes do (model_validate)."""
        return self.route.response_model.model_validate(obj)


# --------------------------------------------------------------------------- workloads

def single_bodies(seed: int = 11) -> dict[str, dict[str, Any]]:
    """One body per route pair: realistic inputs, full-precision numbers."""
    from app.geometry import three_views
    from app.geometry.camera import project_line
    from app.geometry.lines import join

    rng = np.random.default_rng(seed)
    P = random_cameras(1, rng)[0]
    T = three_views(P).views.tensor
    T_noisy = realistic_tensors(1, seed=seed, random_every=0)[0]
    L = join(rng.normal(size=4), rng.normal(size=4))
    lj, lk = project_line(P[1], L), project_line(P[2], L)
    return {
        "from_cameras": {"route": "/v1/trifocal/from-cameras",
                         "baseline": "/v1/_baseline/echo-from-cameras",
                         "body": {"cameras": P.tolist()}, "goal": 0.7},
        "fundamental": {"route": "/v1/fundamental/from-cameras",
                        "baseline": "/v1/_baseline/echo-fundamental",
                        "body": {"cameras": P[:2].tolist()}, "goal": 0.7},
        "transfer_lines_1": {"route": "/v1/trifocal/transfer/lines",
                             "baseline": "/v1/_baseline/echo-transfer-lines",
                             "body": {"tensor": T.tolist(), "lines_j": [lj.tolist()],
                                      "lines_k": [lk.tolist()]}, "goal": 0.7},
        "check": {"route": "/v1/trifocal/check", "baseline": "/v1/_baseline/echo-check",
                  "body": {"tensor": T_noisy.tolist()}, "goal": 0.5},
    }


def transfer_workload(n: int, seed: int = 13) -> dict[str, Any]:
    """One exact tensor, and n lines (points) seen in views j, k (i, j) of its cameras."""
    from app.geometry import three_views
    from app.geometry.camera import project_line, project_points
    from app.geometry.lines import join

    rng = np.random.default_rng(seed)
    P = random_cameras(1, rng)[0]
    T = three_views(P).views.tensor
    L = join(rng.normal(size=(n, 4)), rng.normal(size=(n, 4)))
    X = np.concatenate([rng.normal(size=(n, 3)), np.ones((n, 1))], axis=1)
    c = np.ascontiguousarray
    return {"tensor": T.tolist(),
            "lines_j": c(project_line(P[1], L)), "lines_k": c(project_line(P[2], L)),
            "points_i": c(project_points(P[0], X)), "points_j": c(project_points(P[1], X))}


# --------------------------------------------------------------------------- wrk

WRK_LUA = """
wrk.method = "POST"
wrk.headers["Content-Type"] = "application/json"
local f = assert(io.open("%(body)s", "rb"))
wrk.body = f:read("*a")
f:close()
done = function(summary, latency, requests)
  local e = summary.errors
  io.write(string.format(
    'BENCH {"requests": %%.0f, "duration_us": %%.0f, "bytes": %%.0f, "connect": %%.0f, ' ..
    '"read": %%.0f, "write": %%.0f, "status": %%.0f, "timeout": %%.0f, "p50_us": %%.0f, ' ..
    '"p90_us": %%.0f, "p99_us": %%.0f}\\n',
    summary.requests, summary.duration, summary.bytes, e.connect, e.read, e.write, e.status,
    e.timeout, latency:percentile(50), latency:percentile(90), latency:percentile(99)))
end
"""


class Wrk:
    def __init__(self, workdir: Path, threads: int, connections: int):
        self.exe = ensure_tool("wrk")
        self.dir = workdir
        self.threads, self.connections = threads, connections
        self.scripts: dict[str, Path] = {}

    def script(self, name: str, body: bytes) -> Path:
        if name not in self.scripts:
            b = self.dir / f"{name}.json"
            b.write_bytes(body)
            s = self.dir / f"{name}.lua"
            s.write_text(WRK_LUA % {"body": str(b).replace("\\", "\\\\").replace('"', '\\"')})
            self.scripts[name] = s
        return self.scripts[name]

    def run(self, url: str, script: Path, seconds: float,
            headers: tuple[str, ...] = ()) -> dict[str, Any]:
        seconds = max(1, round(seconds))   # wrk takes whole seconds
        cmd = [self.exe, f"-t{self.threads}", f"-c{self.connections}", f"-d{seconds}s",
               "--timeout", "10s", "-s", str(script)]
        for h in headers:
            cmd += ["-H", h]
        cmd.append(url)
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=seconds + 60)
        m = re.search(r"^BENCH (\{.*\})$", p.stdout, re.M)
        if p.returncode != 0 or not m:
            raise RuntimeError(f"wrk failed ({p.returncode}): {p.stdout[-800:]} {p.stderr[-800:]}")
        r: dict[str, Any] = json.loads(m.group(1))
        errors = sum(r[k] for k in ("connect", "read", "write", "status", "timeout"))
        if errors:
            raise RuntimeError(f"wrk saw {errors} errors on {url}: {r}")
        r["rps"] = r["requests"] / (r["duration_us"] / 1e6)
        return r


# --------------------------------------------------------------------------- part: single

def part_single(cfg: argparse.Namespace) -> dict[str, Any]:
    import httpx

    pairs = single_bodies()
    tmp = Path(tempfile.mkdtemp(prefix="http_bench_"))
    wrk = Wrk(tmp, threads=cfg.wrk_threads, connections=cfg.connections)
    cells: list[dict[str, Any]] = []
    summary: list[dict[str, Any]] = []
    notes: list[str] = []
    try:
        for workers in cfg.workers:
            with server(workers) as srv, httpx.Client(timeout=60) as client:
                url = srv.url
                spec = openapi(client, url)
                flag = distance_flag(spec, "/v1/trifocal/check")
                run_pairs = dict(pairs)
                if flag and flag["in"] == "body":
                    body, _ = with_flag(pairs["check"]["body"], flag, distance=False)
                    run_pairs["check_algebraic"] = {**pairs["check"], "body": body,
                                                    "goal": 0.7}
                elif workers == cfg.workers[0]:
                    notes.append("/v1/trifocal/check has no way to skip the distance: only "
                                 "'check' (with its distance) is measured")
                for name, p in run_pairs.items():
                    raw = dumps(p["body"])
                    for path in (p["route"], p["baseline"]):
                        r = client.post(url + path, content=raw,
                                        headers={"content-type": "application/json"})
                        if r.status_code != 200:
                            raise RuntimeError(f"{path}: {r.status_code} {r.text[:300]}")
                    wrk.script(name, raw)
                for name, p in run_pairs.items():   # warm-up, untimed
                    for path in (p["baseline"], p["route"]):
                        wrk.run(url + path, wrk.scripts[name], cfg.warmup)
                for rep in range(cfg.reps):
                    for name, p in run_pairs.items():
                        order = (("baseline", "route") if rep % 2 == 0
                                 else ("route", "baseline"))
                        for which in order:
                            c0 = srv.cpu()
                            r = wrk.run(url + p[which], wrk.scripts[name], cfg.duration)
                            r["server_cpu_us_per_request"] = ((srv.cpu() - c0) * 1e6
                                                              / max(r["requests"], 1))
                            cells.append({"workers": workers, "pair": name, "which": which,
                                          "path": p[which], "rep": rep, **r})
                            print(f"  single w={workers} {name:18s} {which:8s} rep {rep}: "
                                  f"{r['rps']:8.0f} req/s  p50 {r['p50_us'] / 1e3:.2f} ms  "
                                  f"cpu {r['server_cpu_us_per_request']:.0f} us/req",
                                  flush=True)
                for name, p in run_pairs.items():
                    mine = [c for c in cells if c["workers"] == workers and c["pair"] == name]
                    rr = [c["rps"] for c in mine if c["which"] == "route"]
                    bb = [c["rps"] for c in mine if c["which"] == "baseline"]
                    paired = [r / b for r, b in zip(rr, bb, strict=True)]
                    rc = [c["server_cpu_us_per_request"] for c in mine
                          if c["which"] == "route"]
                    bc = [c["server_cpu_us_per_request"] for c in mine
                          if c["which"] == "baseline"]
                    summary.append({
                        "route_cpu_us": median(rc), "baseline_cpu_us": median(bc),
                        # baseline CPU per request over route CPU per request: the ratio of
                        # throughputs a dedicated core would give
                        "cpu_ratio": median(bc) / median(rc) if median(rc) > 0 else None,
                        "workers": workers, "pair": name, "route": p["route"],
                        "baseline": p["baseline"], "route_rps": median(rr),
                        "baseline_rps": median(bb), "ratio": median(paired),
                        "ratio_min": min(paired), "ratio_max": max(paired),
                        "route_p50_ms": median([c["p50_us"] / 1e3 for c in mine
                                                if c["which"] == "route"]),
                        "baseline_p50_ms": median([c["p50_us"] / 1e3 for c in mine
                                                   if c["which"] == "baseline"]),
                        "goal": p["goal"], "met": median(paired) >= p["goal"],
                        "reps": len(paired)})
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    in_proc = single_in_process(pairs, cfg)
    return {"settings": {"duration_s": cfg.duration, "warmup_s": cfg.warmup,
                         "reps": cfg.reps, "connections": cfg.connections,
                         "wrk_threads": cfg.wrk_threads, "workers": cfg.workers},
            "summary": summary, "cells": cells, "in_process": in_proc, "notes": notes}


def single_in_process(pairs: dict[str, dict[str, Any]], cfg: argparse.Namespace
                      ) -> dict[str, Any]:
    """Microseconds per call of each step of each single route and its baseline, in this
    process without HTTP, and the profile of check: where a request's time goes."""
    app = in_process_app()
    out: dict[str, Any] = {}
    calls = 60 if cfg.quick else 300
    for name, p in pairs.items():
        raw = dumps(p["body"])
        row: dict[str, Any] = {}
        for which in ("route", "baseline"):
            pipe = Pipeline(app, p[which])
            obj = pipe.parse(raw)
            model = pipe.validate(obj)
            result = pipe.call(model)

            def steps(pipe: Pipeline = pipe, raw: bytes = raw) -> None:
                pipe.serialise(pipe.call(pipe.validate(pipe.parse(raw))))

            t = timed(steps, repeat=calls, budget_s=5.0, warmup=3)
            tv = timed(lambda pipe=pipe, obj=obj: pipe.validate(obj), calls, 2.0)
            tc = timed(lambda pipe=pipe, model=model: pipe.call(model), calls, 5.0)
            ts = timed(lambda pipe=pipe, result=result: pipe.serialise(result), calls, 2.0)
            row[which] = {"total_us": median(t) * 1e6, "validate_us": median(tv) * 1e6,
                          "endpoint_us": median(tc) * 1e6, "serialise_us": median(ts) * 1e6}
        out[name] = row
    out["profiles"] = {}
    for name, p in pairs.items():
        pipe = Pipeline(app, p["route"])
        model = pipe.validate(pipe.parse(dumps(p["body"])))
        out["profiles"][name] = profile(
            lambda pipe=pipe, model=model: [pipe.serialise(pipe.call(model))
                                            for _ in range(100)],
            RESULTS / f"profile_single_{name}.txt", top=12)
    return out


def profile(fn: Any, path: Path, top: int = 25) -> list[dict[str, Any]]:
    """cProfile of fn(): the full listing to ``path``, the top rows by own time returned."""
    prof = cProfile.Profile()
    prof.enable()
    fn()
    prof.disable()
    s = io.StringIO()
    st = pstats.Stats(prof, stream=s)
    st.sort_stats("cumulative").print_stats(40)
    st.sort_stats("tottime").print_stats(40)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(s.getvalue())
    rows = []
    total = sum(v[2] for v in st.stats.values())  # type: ignore[attr-defined]
    for (file, line, func), (_cc, nc, tt, ct, _callers) in sorted(
            st.stats.items(), key=lambda kv: -kv[1][2])[:top]:  # type: ignore[attr-defined]
        rows.append({"function": f"{Path(file).name}:{line}({func})", "calls": nc,
                     "tottime_s": tt, "cumtime_s": ct,
                     "share": tt / total if total else 0.0})
    return rows


# --------------------------------------------------------------------------- part: bulk

def post(client: Any, url: str, body: bytes, ctype: str = "application/json",
         accept: str = "application/json", params: dict[str, str] | None = None) -> Any:
    r = client.post(url, content=body, params=params or None,
                    headers={"content-type": ctype, "accept": accept})
    if r.status_code != 200:
        raise RuntimeError(f"POST {url} ({ctype}): {r.status_code} {r.text[:400]}")
    return r


def part_bulk(cfg: argparse.Namespace) -> dict[str, Any]:
    """check/batch end to end beside the floor, the two measured in turns (HTTP request, then
    the floor's steps once in a FloorWorker, and again), so that a change of load hits both
    alike."""
    import httpx

    n = cfg.bulk_n
    T = realistic_tensors(n)
    modes: list[dict[str, Any]] = []
    notes: list[str] = []
    with server(1) as srv, httpx.Client(timeout=HTTP_TIMEOUT) as client:
        url = srv.url
        flag = distance_flag(openapi(client, url), CHECK_BATCH)
        if flag is None:
            notes.append("check/batch has no way to skip the distance (no boolean field or "
                         "query parameter about the distance in its OpenAPI): the algebraic "
                         "check alone cannot be measured over HTTP; the line 'algebraic "
                         "(estimate)' substitutes the in-process time of the algebraic check "
                         "for that of the full check")
        todo = [("distance", True)] + ([("algebraic", False)] if flag else [])
        for mode, distance in todo:
            body_obj, params = with_flag({"tensors": T}, flag, distance)
            body = dumps(body_obj)
            r = post(client, url + CHECK_BATCH, body, params=params)   # warm-up
            resp = r.content
            got = orjson.loads(resp)
            assert len(got["results"]) == n, "results out of step with the tensors"
            worker = FloorWorker(body, resp)
            try:
                worker.ask({"do": "floor"})                             # warm-up
                http_wall, http_cpu, floors = [], [], []
                start = time.perf_counter()
                for _ in range(cfg.bulk_reps):
                    c0, t0 = srv.cpu(), time.perf_counter()
                    post(client, url + CHECK_BATCH, body, params=params)
                    http_wall.append(time.perf_counter() - t0)
                    http_cpu.append(srv.cpu() - c0)
                    floors.append(worker.ask({"do": "floor"}))
                    if time.perf_counter() - start > cfg.budget:
                        break
                breakdown = worker.ask({"do": "breakdown", "distance": distance, "mode": mode,
                                        "reps": 1 if cfg.quick else 2, "budget": cfg.budget})
            finally:
                worker.close()
            floor = {k: median([f[k] for f in floors]) for k in floors[0]}
            e2e = median(http_wall)
            paired = [h / f["app_floor_s"] for h, f in zip(http_wall, floors, strict=True)]
            paired_strict = [h / f["strict_floor_s"] for h, f in zip(http_wall, floors,
                                                                     strict=True)]
            modes.append({"mode": mode, "n": n, "request_bytes": len(body),
                          "response_bytes": len(resp), "http_seconds": e2e,
                          "http_times": http_wall, "server_cpu_seconds": median(http_cpu),
                          "floor": floor, "ratio_to_floor": median(paired),
                          "ratio_to_strict_floor": median(paired_strict),
                          "cpu_ratio_to_floor": median(http_cpu) / floor["app_floor_cpu_s"],
                          "breakdown": breakdown, "reps": len(http_wall)})
            print(f"  bulk {mode}: {e2e:.3f} s over HTTP for {n}; floor "
                  f"{floor['app_floor_s']:.3f} s (strict {floor['strict_floor_s']:.3f} s): "
                  f"{median(paired):.2f}x", flush=True)
        if flag is None:
            d = modes[0]
            b = d["breakdown"]
            est = d["http_seconds"] - b["geometry_s"] + b["geometry_algebraic_s"]
            modes.append({"mode": "algebraic (estimate)", "n": n, "http_seconds": est,
                          "floor": d["floor"], "estimate": True,
                          "ratio_to_floor": est / d["floor"]["app_floor_s"],
                          "ratio_to_strict_floor": est / d["floor"]["strict_floor_s"]})
    return {"n": n, "modes": modes, "flag": flag, "notes": notes,
            "floor_definition": {
                "app_floor": "json.loads (Starlette's request.json) + the route's body field "
                             "validate (pydantic, strict) + the response model built from the "
                             "plain response dict (model_validate, as the route does) + the "
                             "response field's validate and serialize_json (pydantic dump_json, "
                             "FastAPI's fast path)",
                "strict_floor": "orjson.loads + body validation + orjson.dumps of the plain "
                                "response dict: the least any Python service must do",
                "where": "a fresh Python process (FloorWorker) holding only the request body "
                         "and its response, one pass after each HTTP request"}}


class FloorSteps:
    """The floor's steps on one request body and its response bytes, each timed (wall, CPU).

    One pass runs them in the server's order, each on the previous one's output and with the
    same objects alive as in the server at that point: parse, validate the request, build the
    response model from the plain results (the untimed orjson.loads of the response stands for
    the results list the route builds), serialise. Then the strict floor's pass alike.
    """

    def __init__(self, pipe: Pipeline, body: bytes, response: bytes):
        self.pipe, self.body, self.response = pipe, body, response

    def once(self) -> dict[str, float]:
        out: dict[str, float] = {}

        def step(name: str, fn: Any, *args: Any) -> Any:
            c0, t0 = time.process_time(), time.perf_counter()
            value = fn(*args)
            out[name + "_s"] = time.perf_counter() - t0
            out[name + "_cpu_s"] = time.process_time() - c0
            return value

        pipe = self.pipe
        obj = step("json_loads", json.loads, self.body)
        model = step("validate_request", pipe.validate, obj)
        results = orjson.loads(self.response)
        rmodel = step("response_model_validate", pipe.response_model, results)
        step("response_dump_json", pipe.serialise, rmodel)
        del obj, model, results, rmodel
        obj = step("orjson_loads", orjson.loads, self.body)
        model = step("validate_request_after_orjson", pipe.validate, obj)
        results = orjson.loads(self.response)
        step("response_orjson_dumps", orjson.dumps, results)
        del obj, model, results
        for suffix in ("_s", "_cpu_s"):
            out["app_floor" + suffix] = sum(out[k + suffix] for k in (
                "json_loads", "validate_request", "response_model_validate",
                "response_dump_json"))
            out["strict_floor" + suffix] = sum(out[k + suffix] for k in (
                "orjson_loads", "validate_request_after_orjson", "response_orjson_dumps"))
        return out


class FloorWorker:
    """A fresh Python process that holds one request body and its response and, on demand,
    runs the floor's steps once, or the route's breakdown. Its heap is that of a server with
    this request, not the benchmark's (whose many live objects make the cyclic GC, and so
    every allocating step, slower than in the server)."""

    PREFIX = "FLOOR "

    def __init__(self, body: bytes, response: bytes):
        self.dir = Path(tempfile.mkdtemp(prefix="http_bench_floor_"))
        (self.dir / "body.json").write_bytes(body)
        (self.dir / "response.json").write_bytes(response)
        self.proc = subprocess.Popen(
            [sys.executable, str(Path(__file__).resolve()), "--floor-worker", str(self.dir)],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
            cwd=Path(__file__).resolve().parents[1])
        self._read()

    def _read(self) -> dict[str, Any]:
        assert self.proc.stdout is not None
        for _ in range(1000):
            line = self.proc.stdout.readline()
            if not line:
                raise RuntimeError(f"floor worker exited ({self.proc.poll()})")
            if line.startswith(self.PREFIX):
                out: dict[str, Any] = json.loads(line[len(self.PREFIX):])
                if "error" in out and len(out) == 1:
                    raise RuntimeError(f"floor worker: {out['error']}")
                return out
        raise RuntimeError("floor worker: no answer")

    def ask(self, cmd: dict[str, Any]) -> dict[str, Any]:
        assert self.proc.stdin is not None
        self.proc.stdin.write(json.dumps(cmd) + "\n")
        self.proc.stdin.flush()
        return self._read()

    def close(self) -> None:
        try:
            if self.proc.stdin:
                self.proc.stdin.close()
            self.proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(timeout=10)
        shutil.rmtree(self.dir, ignore_errors=True)


def floor_worker(where: Path) -> int:
    """The loop of a FloorWorker process: one JSON command a line on stdin."""
    body = (where / "body.json").read_bytes()
    response = (where / "response.json").read_bytes()
    pipe = Pipeline(in_process_app(), CHECK_BATCH)
    steps = FloorSteps(pipe, body, response)
    print(FloorWorker.PREFIX + json.dumps({"ready": True}), flush=True)
    for line in sys.stdin:
        cmd = json.loads(line)
        try:
            if cmd["do"] == "floor":
                out: dict[str, Any] = steps.once()
            else:
                out = bulk_breakdown(pipe, body, cmd["distance"], cmd["reps"], cmd["budget"],
                                     cmd["mode"])
        except Exception as exc:  # noqa: BLE001 - sent to the parent, which raises it
            out = {"error": repr(exc)}
        print(FloorWorker.PREFIX + json.dumps(out), flush=True)
    return 0


def bulk_breakdown(pipe: Pipeline, body: bytes, distance: bool, reps: int, budget: float,
                   mode: str) -> dict[str, Any]:
    """The route's own time: the geometry alone (with and without the distance), the
    endpoint (geometry + the results list + model_validate), and its profile."""
    from app.geometry import check_tensors

    model = pipe.validate(pipe.parse(body))
    out: dict[str, Any] = {}
    out["geometry_s"] = median(timed(lambda: check_tensors(
        model.tensors, model.tolerance, with_distance=distance, name="tensors"),
        reps, budget))
    out["geometry_algebraic_s"] = out["geometry_s"] if not distance else median(timed(
        lambda: check_tensors(model.tensors, model.tolerance, with_distance=False,
                              name="tensors"), reps, budget))
    out["as_array_s"] = median(timed(lambda: np.asarray(model.tensors, dtype=np.float64),
                                     reps, budget))
    try:
        out["endpoint_s"] = median(timed(lambda: pipe.call(model), reps, budget))
        result = pipe.call(model)
        out["serialise_s"] = median(timed(lambda: pipe.serialise(result), reps, budget))
        out["profile"] = profile(lambda: pipe.serialise(pipe.call(model)),
                                 RESULTS / f"profile_check_batch_{mode}.txt")
    except LookupError as exc:
        out["note"] = f"endpoint not callable in-process: {exc}"
    return out


# --------------------------------------------------------------------------- part: npy

def part_npy(cfg: argparse.Namespace) -> dict[str, Any]:
    import httpx

    rows: list[dict[str, Any]] = []
    with server(1) as srv, httpx.Client(timeout=HTTP_TIMEOUT) as client:
        url = srv.url
        spec = openapi(client, url)
        flag = distance_flag(spec, CHECK_BATCH)
        probe = realistic_tensors(2)
        r = client.post(url + CHECK_BATCH, content=npy_bytes(probe),
                        headers={"content-type": NPY, "accept": NPY})
        if r.status_code != 200:
            msg = (f"skipped: POST {CHECK_BATCH} with Content-Type {NPY} answered "
                   f"{r.status_code} ({r.headers.get('content-type')}: {r.text[:200]!r}); "
                   "the route does not take npy yet")
            print("  npy " + msg, flush=True)
            return {"skipped": msg}
        ctype = r.headers.get("content-type", "")
        fmt = describe_npy(r.content) if NPY in ctype else f"response is {ctype}, not npy"
        # npy bodies cannot carry a body field: the flag must be a query parameter
        npy_flag = distance_flag(spec, CHECK_BATCH, where=("query",))
        todo = [("distance", True)]
        if flag and npy_flag:
            todo.append(("algebraic", False))
        notes = []
        if len(todo) > 1 and any(n > 10_000 for n in cfg.npy_n):
            notes.append("above N = 10,000 only the algebraic mode is timed: with the "
                         "distance the core's time dominates both formats alike (at 10,000, "
                         "see the distance row and §2's breakdown)")
        for n in cfg.npy_n:
            T = realistic_tensors(n)
            big = n > 10_000
            reps = cfg.bulk_reps if not big else max(1, min(cfg.bulk_reps, 2))
            for mode, distance in todo:
                if big and len(todo) > 1 and distance:
                    continue
                jbody, jparams = with_flag({"tensors": T}, flag, distance)
                jraw = dumps(jbody)
                _, nparams = with_flag({}, npy_flag, distance)
                nraw = npy_bytes(T)
                res: dict[str, Any] = {"n": n, "mode": mode, "json_bytes": len(jraw),
                                       "npy_bytes": len(nraw)}
                kinds = (("json", jraw, "application/json", "application/json", jparams),
                         ("npy", nraw, NPY, NPY, nparams))
                for kind, raw, ct, acc, params in kinds:      # sizes, counts; warm-up
                    if big:
                        break   # warmed at the smaller N; sizes from the timed requests
                    resp = post(client, url + CHECK_BATCH, raw, ct, acc, params)
                    res[f"{kind}_response_bytes"] = len(resp.content)
                    count = (len(orjson.loads(resp.content)["results"]) if kind == "json"
                             else len(np.load(io.BytesIO(resp.content), allow_pickle=False))
                             if NPY in resp.headers.get("content-type", "") else None)
                    if count is not None and count != n:
                        raise RuntimeError(f"{kind}: {count} results for {n} tensors")
                in_turns(srv, client, url + CHECK_BATCH, kinds, reps, cfg.budget, n, res,
                         "tensors")
                rows.append(res)
                print(f"  npy n={n} {mode}: json {res['json_tensors_per_s']:.0f}/s, npy "
                      f"{res['npy_tensors_per_s']:.0f}/s: {res['ratio']:.2f}x", flush=True)
        transfers = npy_transfers(cfg, srv, client)
    return {"rows": rows, "response_format": fmt, "flag": flag, "notes": notes,
            "transfer_rows": transfers}


# route -> path, the two item fields, the answer field
NPY_TRANSFERS = {"transfer_lines": ("/v1/trifocal/transfer/lines", "lines_j", "lines_k",
                                    "lines_i"),
                 "transfer_points": ("/v1/trifocal/transfer/points", "points_i", "points_j",
                                     "points_k")}


def in_turns(srv: Any, client: Any, url: str, kinds: tuple[tuple[Any, ...], ...], reps: int,
             budget: float, n: int, res: dict[str, Any], items: str) -> None:
    """POST each of ``kinds`` (name, body, content type, accept, params) in turns, ``reps``
    times or until ``budget`` s; medians of wall and server CPU, items/s and the ratios
    npy / JSON into ``res``."""
    wall: dict[str, list[float]] = {"json": [], "npy": []}
    cpu: dict[str, list[float]] = {"json": [], "npy": []}
    start = time.perf_counter()
    for rep in range(reps):
        for kind, raw, ct, acc, params in (kinds if rep % 2 == 0 else kinds[::-1]):
            c0, t0 = srv.cpu(), time.perf_counter()
            resp = post(client, url, raw, ct, acc, params)
            wall[kind].append(time.perf_counter() - t0)
            cpu[kind].append(srv.cpu() - c0)
            res[f"{kind}_response_bytes"] = len(resp.content)
        if time.perf_counter() - start > budget:
            break
    for kind in ("json", "npy"):
        res[f"{kind}_seconds"] = median(wall[kind])
        res[f"{kind}_{items}_per_s"] = n / median(wall[kind])
        res[f"{kind}_server_cpu_s"] = median(cpu[kind])
    res["cpu_ratio"] = (res["json_server_cpu_s"] / res["npy_server_cpu_s"]
                        if res["npy_server_cpu_s"] > 0 else None)
    res["ratio"] = res[f"npy_{items}_per_s"] / res[f"json_{items}_per_s"]
    res["goal"], res["met"] = 5.0, res["ratio"] >= 5.0


def npy_transfers(cfg: argparse.Namespace, srv: Any, client: Any) -> list[dict[str, Any]]:
    """transfer/lines and transfer/points with N pairs, JSON against .npy (the tensor, then
    the (N, 2, 3) pairs, in one body; a structured array back), in turns."""
    rows: list[dict[str, Any]] = []
    for n in cfg.npy_n:
        tw = transfer_workload(n)
        reps = cfg.bulk_reps if n <= 10_000 else max(1, min(cfg.bulk_reps, 3))
        for route, (path, a, b, out) in NPY_TRANSFERS.items():
            jraw = dumps({"tensor": tw["tensor"], a: tw[a], b: tw[b]})
            nraw = npy_bytes(np.array(tw["tensor"])) + npy_bytes(np.stack([tw[a], tw[b]], 1))
            res: dict[str, Any] = {"route": route, "n": n, "json_bytes": len(jraw),
                                   "npy_bytes": len(nraw)}
            kinds = (("json", jraw, "application/json", "application/json", None),
                     ("npy", nraw, NPY, NPY, None))
            for kind, raw, ct, acc, params in kinds:          # warm-up; counts checked
                resp = post(client, srv.url + path, raw, ct, acc, params)
                count = (len(orjson.loads(resp.content)[out]) if kind == "json"
                         else len(np.load(io.BytesIO(resp.content), allow_pickle=False)))
                if count != n:
                    raise RuntimeError(f"{route} {kind}: {count} answers for {n} pairs")
            in_turns(srv, client, srv.url + path, kinds, reps, cfg.budget, n, res, "items")
            rows.append(res)
            print(f"  npy n={n} {route}: json {res['json_items_per_s']:.0f}/s, npy "
                  f"{res['npy_items_per_s']:.0f}/s: {res['ratio']:.2f}x", flush=True)
    return rows


def describe_npy(raw: bytes) -> str:
    try:
        a = np.load(io.BytesIO(raw), allow_pickle=False)
    except Exception as exc:  # noqa: BLE001 - reported, not fatal
        return f"response does not load as npy: {exc}"
    if a.dtype.names:
        return (f"a structured npy array of shape (N,) with fields "
                f"{', '.join(a.dtype.names)}")
    return f"npy {a.dtype} shape (N{', ' if a.ndim > 1 else ''}{', '.join(map(str, a.shape[1:]))})"


# --------------------------------------------------------------------------- part: scaling

def scaling_bodies(n: int, flag: dict[str, str] | None) -> dict[str, tuple[bytes, dict[str,
                                                                                      str]]]:
    T = realistic_tensors(n)
    tw = transfer_workload(n)
    out = {"check_batch_distance": (dumps({"tensors": T}), {})}
    if flag:
        b, p = with_flag({"tensors": T}, flag, distance=False)
        out["check_batch_algebraic"] = (dumps(b), p)
    out["transfer_lines"] = (dumps({"tensor": tw["tensor"], "lines_j": tw["lines_j"],
                                    "lines_k": tw["lines_k"]}), {})
    out["transfer_points"] = (dumps({"tensor": tw["tensor"], "points_i": tw["points_i"],
                                     "points_j": tw["points_j"]}), {})
    return out


SCALING_PATHS = {"check_batch_distance": CHECK_BATCH, "check_batch_algebraic": CHECK_BATCH,
                 "transfer_lines": "/v1/trifocal/transfer/lines",
                 "transfer_points": "/v1/trifocal/transfer/points"}


# A 2-client cell lasts at least this long: 10 requests of 3 ms measured thread start-up
# and scheduling (2 workers / 1 worker came out at 0.6-1.5 for N <= 100).
CONCURRENT_MIN_S = 1.0


def _reps_for(n: int, base: int) -> int:
    return base if n <= 1000 else max(1, base // 2) if n <= 10_000 else 1


def concurrent(url: str, body: bytes, params: dict[str, str], clients: int,
               per_client: int, min_s: float = 0.0) -> tuple[float, list[float]]:
    """``clients`` threads, each with its own open connection, each sending ``per_client``
    requests after a common start, and more until ``min_s`` seconds have passed (so that a
    cell of small requests is not a measurement of thread start-up); returns (seconds from
    the first start to the last answer, latencies)."""
    import httpx

    lat: list[float] = []
    spans: list[tuple[float, float]] = []
    errors: list[BaseException] = []
    lock = threading.Lock()
    barrier = threading.Barrier(clients)

    def worker() -> None:
        try:
            with httpx.Client(timeout=HTTP_TIMEOUT) as c:
                c.get(url.rsplit("/v1/", 1)[0] + "/healthz")   # open the connection
                barrier.wait(timeout=60)
                start = time.perf_counter()
                sent = 0
                while sent < per_client or time.perf_counter() - start < min_s:
                    sent += 1
                    t0 = time.perf_counter()
                    post(c, url, body, params=params)
                    with lock:
                        lat.append(time.perf_counter() - t0)
                with lock:
                    spans.append((start, time.perf_counter()))
        except BaseException as exc:  # noqa: BLE001 - re-raised below
            errors.append(exc)
            barrier.abort()

    threads = [threading.Thread(target=worker, daemon=True) for _ in range(clients)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=HTTP_TIMEOUT * per_client + 60)
    if errors or len(spans) != clients:
        raise RuntimeError(f"concurrent clients failed: {errors[0] if errors else 'timeout'!r}")
    wall = max(e for _, e in spans) - min(s for s, _ in spans)
    return wall, lat


def part_scaling(cfg: argparse.Namespace) -> dict[str, Any]:
    """Time against N for the bulk routes; 1 worker with 1 and 2 clients, 2 workers with 2
    clients (the concurrent cells up to ``--concurrent-max-n``). A cell that fails is kept with
    its error; with 2 workers, one request of 100,000 tensors checks that a worker survives a
    long request (uvicorn's supervisor kills a worker that does not answer its ping within
    timeout_worker_healthcheck, 5 s by default).

    Every cell opens its own connections and closes them at its end, so that in a 2-client
    cell the two clients' connections are the only ones open (an idle connection of the
    benchmark's own would hold a worker's place on uvicorn's shared socket). Each cell
    records how much CPU each worker spent, so that the table can say whether both workers
    served it."""
    import httpx

    rows: list[dict[str, Any]] = []
    probes: list[dict[str, Any]] = []
    configs = [(w, c) for w in cfg.workers for c in ((1, 2) if w == 1 else (2,))]
    bodies_cache: dict[int, dict[str, tuple[bytes, dict[str, str]]]] = {}
    for workers in cfg.workers:
        with server(workers) as srv:
            url = srv.url
            with httpx.Client(timeout=HTTP_TIMEOUT) as client:
                flag = distance_flag(openapi(client, url), CHECK_BATCH)
            for n in cfg.scaling_n:
                if n not in bodies_cache:
                    bodies_cache[n] = scaling_bodies(n, flag)
                for route, (body, params) in bodies_cache[n].items():
                    path = url + SCALING_PATHS[route]
                    for w, clients in configs:
                        if w != workers or (clients > 1 and n > cfg.concurrent_max_n):
                            continue
                        rows.append(scaling_cell(srv, path, route, n, workers, clients, body,
                                                 params, cfg))
            if workers > 1 and not cfg.quick:
                with httpx.Client(timeout=HTTP_TIMEOUT) as client:
                    for _ in range(2):
                        probes.append(big_batch_probe(srv, client, flag, workers))
    return {"rows": rows, "ns": cfg.scaling_n, "configs": configs,
            "concurrent_max_n": cfg.concurrent_max_n, "concurrent_min_s": CONCURRENT_MIN_S,
            "probes": probes}


def scaling_cell(srv: Any, path: str, route: str, n: int, workers: int, clients: int,
                 body: bytes, params: dict[str, str], cfg: argparse.Namespace
                 ) -> dict[str, Any]:
    import httpx

    row: dict[str, Any] = {"route": route, "n": n, "workers": workers, "clients": clients,
                           "request_bytes": len(body)}
    reps = _reps_for(n, cfg.scaling_reps)
    try:
        c0, w0 = srv.cpu(), srv.worker_cpu()
        if clients == 1:
            with httpx.Client(timeout=HTTP_TIMEOUT) as client:
                if n <= 10_000:
                    post(client, path, body, params=params)  # warm-up
                    c0, w0 = srv.cpu(), srv.worker_cpu()
                lat = timed(lambda: post(client, path, body, params=params), reps,
                            cfg.budget, warmup=0)
            wall = sum(lat)
        else:
            wall, lat = concurrent(path, body, params, clients, reps,
                                   min_s=CONCURRENT_MIN_S)
        cpu = srv.cpu() - c0
        per_worker = srv.worker_cpu_since(w0)
    except Exception as exc:  # noqa: BLE001 - the cell records it, the others still run
        row["error"] = repr(exc)[:300]
        print(f"  scaling w={workers} c={clients} {route:22s} n={n:6d}: FAILED {exc!r}",
              flush=True)
        return row
    done = len(lat)
    row.update({"requests": done, "median_s": median(lat), "us_per_item": median(lat) / n * 1e6,
                # /proc counts CPU in 10 ms ticks: below ~50 ms in all it is noise
                "server_cpu_s": cpu,
                "server_cpu_us_per_item": cpu / (done * n) * 1e6 if cpu >= 0.05 else None,
                "wall_s": wall, "worker_cpu_s": per_worker,
                "items_per_s": done * n / wall})
    print(f"  scaling w={workers} c={clients} {route:22s} n={n:6d}: "
          f"{row['median_s'] * 1e3:9.2f} ms, {row['us_per_item']:8.2f} us/item, "
          f"{row['items_per_s']:9.0f} items/s", flush=True)
    return row


COLLECTOR_MODES = {"settled": {}, "cpython": {"TRIFOCAL_SETTLE_GC": "0"}}
COLLECTOR_ROUTES = ("from_cameras", "check")


def part_collector(cfg: argparse.Namespace) -> dict[str, Any]:
    """The collector settled (app/runtime/settle.py) against CPython's defaults
    (TRIFOCAL_SETTLE_GC=0), in turns with the order alternating, on a new 1-worker server per
    turn: wrk on the lightest and the heaviest single-item routes, req/s and latency
    percentiles (the collector's full passes show in the 99th)."""
    bodies = single_bodies()
    wrk = Wrk(Path(tempfile.mkdtemp(prefix="collector-")), cfg.wrk_threads, cfg.connections)
    scripts = {name: wrk.script(name, dumps(bodies[name]["body"])) for name in COLLECTOR_ROUTES}
    rows: list[dict[str, Any]] = []
    for turn in range(cfg.collector_turns):
        order = list(COLLECTOR_MODES) if turn % 2 == 0 else list(COLLECTOR_MODES)[::-1]
        for mode in order:
            with server(1, extra_env=COLLECTOR_MODES[mode]) as srv:
                for name in COLLECTOR_ROUTES:
                    url = srv.url + bodies[name]["route"]
                    wrk.run(url, scripts[name], cfg.warmup)
                    r = wrk.run(url, scripts[name], cfg.duration)
                    rows.append({"mode": mode, "turn": turn, "pair": name,
                                 "route": bodies[name]["route"], "rps": r["rps"],
                                 "p50_us": r["p50_us"], "p90_us": r["p90_us"],
                                 "p99_us": r["p99_us"]})
                    print(f"  collector {mode:8s} {name:14s}: {r['rps']:8.0f} req/s, p50 "
                          f"{r['p50_us'] / 1e3:.2f} ms, p99 {r['p99_us'] / 1e3:.2f} ms",
                          flush=True)
    return {"rows": rows, "turns": cfg.collector_turns, "modes": COLLECTOR_MODES,
            "connections": cfg.connections, "duration_s": cfg.duration}


def big_batch_probe(srv: Any, client: Any, flag: dict[str, str] | None,
                    workers: int, n: int = 100_000) -> dict[str, Any]:
    """One check/batch of ``n`` tensors (distance false when possible) to ``workers``
    workers: does it come back, or does the supervisor kill the worker under it?"""
    T = realistic_tensors(n)
    body, params = with_flag({"tensors": T}, flag, distance=False)
    raw = dumps(body)
    out: dict[str, Any] = {"n": n, "workers": workers,
                           "distance": flag is None, "request_bytes": len(raw)}
    t0 = time.perf_counter()
    try:
        r = client.post(srv.url + CHECK_BATCH, content=raw, params=params or None,
                        headers={"content-type": "application/json"})
        out["status"] = r.status_code
    except Exception as exc:  # noqa: BLE001 - that is the finding
        out["error"] = repr(exc)[:300]
    out["seconds"] = time.perf_counter() - t0
    print(f"  scaling probe: {n} tensors to {workers} workers: "
          f"{out.get('status', out.get('error'))} after {out['seconds']:.1f} s", flush=True)
    return out


# --------------------------------------------------------------------------- main

def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["--floor-worker"]:
        return floor_worker(Path(argv[1]))
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--parts", nargs="+", choices=PARTS, default=list(PARTS))
    ap.add_argument("--quick", action="store_true", help="short cells, fewer sizes")
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--duration", type=float, default=None, help="whole seconds per wrk cell (3)")
    ap.add_argument("--warmup", type=float, default=None, help="seconds of wrk warm-up (1)")
    ap.add_argument("--reps", type=int, default=None, help="wrk repetitions per cell (5)")
    ap.add_argument("--connections", type=int, default=16)
    ap.add_argument("--wrk-threads", type=int, default=2)
    ap.add_argument("--bulk-n", type=int, default=10_000)
    ap.add_argument("--bulk-reps", type=int, default=None, help="(5)")
    ap.add_argument("--npy-n", type=int, nargs="+", default=None, help="(10000 100000)")
    ap.add_argument("--scaling-n", type=int, nargs="+", default=None,
                    help="(1 10 100 1000 10000 100000)")
    ap.add_argument("--scaling-reps", type=int, default=None, help="(5)")
    ap.add_argument("--concurrent-max-n", type=int, default=10_000,
                    help="largest N of the 2-client cells")
    ap.add_argument("--collector-turns", type=int, default=None, help="(4)")
    ap.add_argument("--budget", type=float, default=None,
                    help="seconds after which a cell's repetitions stop (60)")
    args = ap.parse_args(argv)
    q = args.quick
    defaults = {"duration": 1.0 if q else 3.0, "warmup": 1.0,
                "reps": 1 if q else 5, "bulk_reps": 2 if q else 5,
                "npy_n": [10_000] if q else [10_000, 100_000],
                "scaling_n": [1, 100, 10_000] if q else [1, 10, 100, 1000, 10_000, 100_000],
                "scaling_reps": 2 if q else 5, "budget": 15.0 if q else 60.0,
                "collector_turns": 1 if q else 4}
    for k, v in defaults.items():
        if getattr(args, k) is None:
            setattr(args, k, v)
    if {"single", "collector"} & set(args.parts):
        ensure_tool("wrk")
    command = " ".join([".venv/bin/python", "bench/http_bench.py", *argv])
    for part in args.parts:
        print(f"http_bench: {part}", flush=True)
        t0 = time.perf_counter()
        mach, date = machine(), now()
        data = globals()[f"part_{part}"](args)
        out = {"part": part, "date": date, "command": command, "quick": q,
               "machine": mach, "server": server_settings(), **data,
               "seconds_total": time.perf_counter() - t0}
        write_json(RESULTS / f"http_{part}.json", out)
        print(f"  wrote {RESULTS / f'http_{part}.json'} ({out['seconds_total']:.0f} s)",
              flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
