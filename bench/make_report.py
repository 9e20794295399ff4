"""BENCHMARKS.md from bench/results/*.json: the machine, the date, medians, ratios, and each
goal of issue 5 with its measured ratio and whether it is met.

    .venv/bin/python bench/make_report.py [--results bench/results] [--out BENCHMARKS.md]
        [--command "bench/run_all"]

Reads what exists: http_single, http_bulk, http_npy, http_scaling (bench/http_bench.py),
scipy_baseline (bench/scipy_baseline.py), core (bench/core_bench.py), native
(bench/native_bench.py), geometry (bench/geometry_bench.py). A missing file leaves its
section with a note saying how to produce it. Only the standard library is used.
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import statistics
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "bench" / "results"
FILES = {
    "single": ("http_single.json", "bench/http_bench.py --parts single"),
    "bulk": ("http_bulk.json", "bench/http_bench.py --parts bulk"),
    "npy": ("http_npy.json", "bench/http_bench.py --parts npy"),
    "scaling": ("http_scaling.json", "bench/http_bench.py --parts scaling"),
    "placement": ("front_accept.json", "bench/front_accept.py"),
    "collector": ("http_collector.json", "bench/http_bench.py --parts collector"),
    "scipy": ("scipy_baseline.json", "bench/scipy_baseline.py"),
    "core": ("core.json", "bench/core_bench.py"),
    "native": ("native.json", "bench/native_bench.py"),
    "geometry": ("geometry.json", "bench/geometry_bench.py"),
    "inflation": ("inflation.json", "bench/inflation_bench.py"),
    "estimation": ("estimation.json", "bench/estimation/run.py"),
}
LABELS = {"from_cameras": "trifocal/from-cameras", "fundamental": "fundamental/from-cameras",
          "transfer_lines_1": "trifocal/transfer/lines (1 line)",
          "check": "trifocal/check (with distance)",
          "check_algebraic": "trifocal/check (distance: false)"}


# --------------------------------------------------------------------------- formatting

def f(x: Any, digits: int = 3) -> str:
    """A number with ``digits`` significant digits, no exponent for everyday magnitudes."""
    if x is None:
        return "–"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, int):
        return f"{x:,}"
    if not isinstance(x, float) or math.isnan(x):
        return str(x)
    if x == 0:
        return "0"
    a = abs(x)
    if a >= 10 ** digits:
        return f"{x:,.0f}"
    if a < 1e-3:
        return f"{x:.{digits - 1}e}"
    decimals = max(0, digits - 1 - int(math.floor(math.log10(a))))
    return f"{x:.{decimals}f}"


def table(header: list[str], rows: list[list[Any]], digits: int = 3) -> str:
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    for r in rows:
        out.append("| " + " | ".join(c if isinstance(c, str) else f(c, digits) for c in r)
                   + " |")
    return "\n".join(out)


def met(ok: bool | None) -> str:
    return "–" if ok is None else ("**met**" if ok else "**not met**")


def load(results: Path, since: float | None = None) -> dict[str, Any]:
    """Each results file as a dict; ``_stale`` is set on those not written since ``since``
    (epoch seconds: the start of bench/run_all)."""
    out: dict[str, Any] = {}
    for key, (name, _) in FILES.items():
        p = results / name
        if p.exists():
            try:
                out[key] = json.loads(p.read_text())
            except json.JSONDecodeError as exc:
                out[key] = {"_error": f"{name} does not parse: {exc}"}
                continue
            if isinstance(out[key], dict):
                out[key]["_stale"] = since is not None and p.stat().st_mtime < since
    return out


def notes(d: dict[str, Any]) -> list[str]:
    """A producer's notes, each as a paragraph."""
    return [line for n in d.get("notes", []) for line in ("", f"Note: {n}")]


def missing(key: str) -> str:
    name, cmd = FILES[key]
    return f"_Not measured: bench/results/{name} is missing (run `.venv/bin/python {cmd}`)._"


Section = Callable[..., str]


def section(key: str) -> Callable[[Section], Section]:
    """A section's renderer, called with its results file first: the note of how to produce
    that file instead when it is missing (or empty)."""
    def wrap(render: Section) -> Section:
        @functools.wraps(render)
        def checked(data: dict[str, Any] | None, *rest: Any) -> str:
            return render(data, *rest) if data else missing(key)
        return checked
    return wrap


# --------------------------------------------------------------------------- goals

def goals(d: dict[str, Any]) -> list[list[Any]]:
    """One row per goal of issue 5: item, what, measured, target, verdict, where."""
    rows: list[list[Any]] = []
    s = d.get("single")
    if s and "summary" in s:
        for r in s["summary"]:
            cpu = f" (CPU {f(r['cpu_ratio'])}×)" if r.get("cpu_ratio") else ""
            rows.append(["5.1", f"{LABELS.get(r['pair'], r['pair'])}, {r['workers']} worker(s)"
                         ": req/s route / echo baseline", f"{f(r['ratio'])}×{cpu}",
                         f"≥ {r['goal']}×", met(r["ratio"] >= r["goal"]), "§1"])
    else:
        rows.append(["5.1", "single items over HTTP", "not measured", "≥ 0.7× (check 0.5×)",
                     met(None), "§1"])
    b = d.get("bulk")
    if b and "modes" in b:
        alg = next((m for m in b["modes"] if m["mode"].startswith("algebraic")), None)
        if alg:
            est = " (estimate: no flag)" if alg.get("estimate") else ""
            rows.append(["5.2", f"check/batch {b['n']:,} tensors, distance false: HTTP time / "
                         f"floor{est}", f"{f(alg['ratio_to_floor'])}× ("
                         f"{f(alg['ratio_to_strict_floor'])}× the strict floor)", "≤ 2×",
                         met(alg["ratio_to_floor"] <= 2), "§2"])
    else:
        rows.append(["5.2", "check/batch algebraic vs floor", "not measured", "≤ 2×",
                     met(None), "§2"])
    sc = d.get("scipy")
    if sc and b and "modes" in b and "variants" in sc:
        dist = next(m for m in b["modes"] if m["mode"] == "distance")
        best = min(sc["variants"].values(), key=lambda v: v["seconds_per_tensor"])
        loop = best["seconds_per_tensor"] * b["n"]
        others = "; ".join(
            f"{k}: {f(v['seconds_per_tensor'] * b['n'] / dist['http_seconds'])}×"
            for k, v in sc["variants"].items() if v is not best)
        core = sc["core_in_process"]["seconds_scale_to"]
        if best.get("cpu_seconds_per_tensor") and dist.get("server_cpu_seconds"):
            loop_cpu, server_cpu = best["cpu_seconds_per_tensor"] * b["n"], \
                dist["server_cpu_seconds"]
            others += (f"; CPU: loop {f(loop_cpu)} s / server {f(server_cpu)} s = "
                       f"{f(loop_cpu / server_cpu)}×")
        rows.append(["5.2", f"check/batch {b['n']:,} with distance over HTTP vs a per-tensor "
                     "least_squares loop (fastest variant, same starts): loop time / HTTP time",
                     f"{f(loop / dist['http_seconds'])}× (in-process core: "
                     f"{f(loop / core)}×; {others})", "≥ 20×",
                     met(loop / dist["http_seconds"] >= 20), "§3"])
    else:
        rows.append(["5.2", "distance vs scipy least_squares loop", "not measured", "≥ 20×",
                     met(None), "§3"])
    npy = d.get("npy")
    if npy and npy.get("rows"):
        for r in npy["rows"]:
            rows.append(["5.3", f"check/batch N = {r['n']:,} ({r['mode']}): tensors/s npy / "
                         "JSON", f"{f(r['ratio'])}×", "≥ 5×", met(r["ratio"] >= 5), "§4"])
    else:
        why = npy.get("skipped", "not measured") if npy else "not measured"
        rows.append(["5.3", "npy vs JSON tensors/s", why, "≥ 5×", met(None), "§4"])
    for r in native_goals(d):
        rows.append(r)
    rows.append(["5.6", "time against N and workers", "table and bend in §5", "reported",
                 "reported" if d.get("scaling") else met(None), "§5"])
    return rows


NATIVE_PAIRS = [
    # (item, label, numpy ops that do at least the compiled side's work (the fastest is
    #  taken), compiled impl, compiled op, target: numpy/compiled <= 10, or compiled/numpy > 1)
    ("5.4", "construction: numpy / C per item", ("construct", "construct_full"), "c",
     "construct", "le10"),
    ("5.4", "42 constraints: numpy / C per item", ("check", "check_full"), "c", "check",
     "le10"),
    ("5.5", "createTrifocal: BoofCV / numpy per item", ("construct", "construct_full"),
     "boofcv", "construct", "gt1"),
    ("5.5", "transfer_1_to_3: BoofCV / numpy per item", ("transfer_points",), "boofcv",
     "transfer_points", "gt1"),
    ("5.5", "epipoles + F's: BoofCV / numpy per item", ("extract_epipoles_fundamentals",),
     "boofcv", "extract_epipoles_fundamentals", "gt1"),
]


def _per_item(rows: list[dict[str, Any]], impl: str, op: str, n: int) -> float | None:
    for r in rows:
        if r.get("impl") == impl and r.get("op") == op and r.get("n") == n:
            return float(r["per_item_ns"])
    return None


def _paired(rows: list[dict[str, Any]], op: str, n: int) -> tuple[float, float, float] | None:
    """(median of the per-repetition ratios numpy / C, numpy ns, C ns per item) of the numpy
    op timed in turns with the C floor's same op at n, or None."""
    for r in rows:
        p = r.get("paired")
        if r.get("impl") == "numpy" and r.get("op") == op and r.get("n") == n and p:
            if p.get("impl") == "c" and p.get("op") == op:
                return float(p["ratio"]), float(r["per_item_ns"]), float(p["per_item_ns"])
    return None


def native_goals(d: dict[str, Any]) -> list[list[Any]]:
    """Goals 5.4 and 5.5 at N = 100,000; a quick run without that N falls back on the largest
    N both sides measured, and says so."""
    nat, core = d.get("native"), d.get("core")
    out: list[list[Any]] = []
    nat_rows = nat.get("results", []) if nat else []
    core_rows = core.get("results", []) if core else []
    common = ({r["n"] for r in nat_rows} & {r["n"] for r in core_rows})
    n = 100_000 if 100_000 in common else max(common, default=100_000)
    at = f"N = {n:,}" + ("" if n == 100_000 else " (this run has no N = 100,000: the goal's "
                                                  "N)")
    for item, label, np_ops, impl, c_op, target in NATIVE_PAIRS:
        paired = _paired(core_rows, c_op, n) if impl == "c" else None
        if paired is not None:      # numpy and C timed in turns (core_bench): their ratio
            ratio, ours, theirs = paired
            out.append([item, f"{label}, {at}",
                        f"{f(ratio)}× (numpy `{c_op}` and C in turns: {f(ours)} / "
                        f"{f(theirs)} ns per item)", "≤ 10×", met(ratio <= 10), "§6"])
            continue
        found = [(v, op) for op in np_ops
                 if (v := _per_item(core_rows, "numpy", op, n)) is not None]
        ours, np_op = min(found) if found else (None, np_ops[0])
        theirs = _per_item(nat_rows, impl, c_op, n)
        if impl == "boofcv" and c_op == "extract_epipoles_fundamentals":
            alt = _per_item(nat_rows, impl, c_op + "_static", n)
            if theirs is not None and alt is not None:
                theirs = min(theirs, alt)
        goal = "≤ 10×" if target == "le10" else "> 1× (ours faster)"
        if ours is None or theirs is None:
            why = ("core.json missing" if not core else "native.json missing" if not nat
                   else f"no {np_op if ours is None else c_op} at {at}")
            out.append([item, f"{label}, {at}", f"not measured ({why})", goal, met(None),
                        "§6"])
            continue
        ratio = ours / theirs if target == "le10" else theirs / ours
        ok = ratio <= 10 if target == "le10" else ratio > 1
        out.append([item, f"{label}, {at}", f"{f(ratio)}× (numpy `{np_op}`)", goal, met(ok),
                    "§6"])
    # The same work as the service's transfer, for information: BoofCV's transfer_1_to_3 also moves
    # both points onto their epipolar lines first.
    ours = _per_item(core_rows, "numpy", "transfer_points", n)
    same = _per_item(nat_rows, "boofcv", "transfer_points_perpendicular", n)
    if ours and same:
        out.append(["5.5", "for information, the same work as ours (BoofCV's pieces, "
                    f"perpendicular line through m_j): BoofCV / numpy per item, {at}",
                    f"{f(same / ours)}×", "–", "info", "§6"])
    return out


# --------------------------------------------------------------------------- sections

def machine_section(d: dict[str, Any]) -> str:
    m = None
    for key in ("single", "bulk", "npy", "scaling", "scipy", "core"):
        if d.get(key, {}).get("machine"):
            m = d[key]["machine"]
            break
    lines = []
    if m:
        v = m.get("versions", {})
        lines.append(table(["nproc", "CPU", "memory", "load average at start", "system"],
                           [[m.get("nproc"), m.get("cpu"), f"{f(m.get('memory_gib'))} GiB",
                             ", ".join(f"{x:.2f}" for x in m.get("loadavg_at_start") or []),
                             m.get("system")]]))
        lines.append("")
        lines.append("Versions: " + ", ".join(f"{k} {val}" for k, val in v.items()) + ".")
        mt = m.get("malloc_thresholds")
        if isinstance(mt, dict):
            lines += ["", f"malloc: glibc's mmap and trim thresholds fixed at "
                      f"{mt['mmap'] >> 20} and {mt['trim'] >> 20} MiB in the servers' workers "
                      "and in the in-process benchmarks alike (`app/runtime/allocator.py`)."]
        elif mt:
            lines += ["", f"malloc: {mt} in the in-process benchmarks."]
        gs = m.get("git") or {}
        if gs.get("commit"):
            dirty = gs.get("uncommitted_service_files") or []
            lines += ["", f"Code measured: commit `{gs['commit']}`" + (
                f", with uncommitted changes to {', '.join(f'`{p}`' for p in dirty)} (a "
                "shared working tree)" if dirty else ", app/ and api_schemas/ as committed")
                + "."]
    srv = next((d[k]["server"] for k in ("single", "bulk", "npy", "scaling")
                if isinstance(d.get(k), dict) and d[k].get("server")), None)
    if srv and "http" in srv:
        lines += ["", f"Servers: `python -m app` on 127.0.0.1, uvicorn with the `{srv['http']}` "
                  "HTTP parser (TRIFOCAL_HTTP; `BENCH_HTTP=httptools bench/run_all` for the "
                  "other), uvloop, body limit and request deadline raised for the 100,000-item "
                  "requests, no API key."]
    dates = []
    for key, (name, _) in FILES.items():
        if key in d and isinstance(d[key], dict):
            date = d[key].get("date") or d[key].get("meta", {}).get("date")
            cmd = d[key].get("command") or d[key].get("meta", {}).get("command")
            dates.append([f"`{name}`", date or "–", f"`{cmd}`" if cmd else "–",
                          f(d[key].get("seconds_total")) if d[key].get("seconds_total")
                          else "–",
                          "**no: an earlier run's**" if d[key].get("_stale") else "yes"])
    lines.append("")
    lines.append(table(["results file", "date", "command", "seconds", "from this run"],
                       dates))
    return "\n".join(lines)


@section("single")
def single_section(s: dict[str, Any]) -> str:
    st = s["settings"]
    out = [f"wrk, {st['connections']} connections on {st['wrk_threads']} threads, "
           f"{st['duration_s']:g} s per cell after {st['warmup_s']:g} s of warm-up per "
           f"endpoint, {st['reps']} repetitions, route and baseline in turns (the order "
           "alternating); the same request body for both. The baseline is the route's echo "
           "under /v1/_baseline (app/routers/baseline.py: the same request model, validated "
           "and returned), which the service mounts only with TRIFOCAL_BENCHMARK_ROUTES=1, "
           "as bench/ starts it. **ratio** = median over "
           "repetitions of (route req/s / baseline req/s in the same repetition). **CPU "
           "ratio** = baseline / route server CPU per request (user + system of the server's "
           "processes during the cell): the throughput ratio on a dedicated core, steadier "
           "on a shared machine.", ""]
    rows = []
    for r in s["summary"]:
        rows.append([LABELS.get(r["pair"], r["pair"]), r["workers"], r["baseline_rps"],
                     r["route_rps"], f"**{f(r['ratio'])}**",
                     f"{f(r['ratio_min'])}–{f(r['ratio_max'])}", r.get("cpu_ratio"),
                     f"{f(r['baseline_p50_ms'])} / {f(r['route_p50_ms'])}",
                     f"{f(r.get('baseline_cpu_us'))} / {f(r.get('route_cpu_us'))}",
                     f"≥ {r['goal']}", met(r["ratio"] >= r["goal"])])
    out.append(table(["route", "workers", "baseline req/s", "route req/s", "ratio",
                      "ratio range", "CPU ratio", "p50 ms baseline / route",
                      "server CPU µs/req baseline / route", "goal", ""], rows))
    ip = s.get("in_process")
    if ip:
        out += ["", "The same requests in one process, without HTTP (median µs per call): "
                "validation of the request, the endpoint (the routes: geometry and writing "
                "their JSON answer with orjson; the echoes: returning the model), and the "
                "serialisation after it (the echoes: FastAPI's validate and dump_json of the "
                "model; the routes: none, their Response is final). The difference between "
                "the server's CPU per request and these totals is the HTTP stack (uvicorn, "
                "Starlette, middlewares, FastAPI's dependency solving and thread pool).", ""]
        rows = []
        for name, r in ip.items():
            if name in ("profiles", "profile_check"):
                continue
            rows.append([LABELS.get(name, name), r["baseline"]["total_us"],
                         r["route"]["total_us"], r["route"]["validate_us"],
                         r["route"]["endpoint_us"], r["route"]["serialise_us"]])
        out.append(table(["route", "baseline total µs", "route total µs", "route validate µs",
                          "route endpoint µs", "route serialise µs"], rows))
        for name, prof in (ip.get("profiles") or {}).items():
            out += ["", f"<details><summary>cProfile, {LABELS.get(name, name)} (100 calls "
                    f"in-process; full listing in bench/results/profile_single_{name}.txt)"
                    "</summary>", "", profile_table(prof, 8), "", "</details>"]
    out += notes(s)
    return "\n".join(out)


@section("inflation")
def inflation_section(inf: dict[str, Any]) -> str:
    out = ["The geometry of each single route, CPU µs per call: back to back in one process "
           "(micro), and inside a 1-worker server under wrk load, between the HTTP stack's "
           "own work (server; bench/_instrumented_server.py sums each call's thread CPU "
           "time). The control is a pure-Python computation of fixed work (a tensor's 27 "
           "entries from 2x2 minors), timed the same two ways. Numpy's calls on tiny arrays "
           "get much dearer in the server than plain Python does: the number of numpy calls "
           "per request, more than their micro-benchmark time, is what sets the ratios of §1.",
           ""]
    rows = [[r["route"], f"`{r['call']}`", r["micro_us"], r["server_us"],
             f"{f(r['inflation'])}×", r["micro_control_us"], r["server_control_us"],
             f"{f(r['control_inflation'])}×"] for r in inf["rows"]]
    out.append(table(["route", "geometry", "micro µs", "server µs", "server / micro",
                      "control micro µs", "control server µs", "control server / micro"],
                     rows))
    return "\n".join(out)


def profile_table(rows: list[dict[str, Any]], top: int) -> str:
    return table(["function", "calls", "own s", "cumulative s", "share of own time"],
                 [[f"`{r['function']}`", r["calls"], r["tottime_s"], r["cumtime_s"],
                   f"{100 * r['share']:.1f}%"] for r in rows[:top]])


@section("bulk")
def bulk_section(b: dict[str, Any], sc: dict[str, Any] | None) -> str:
    fd = b["floor_definition"]
    out = [f"N = {b['n']:,} realistic tensors (those of random cameras with 1e-6 relative "
           "noise, one in ten a random tensor), POSTed as JSON with httpx on one open "
           "connection to 1 worker; each HTTP request is followed by one pass of the floor's "
           "steps in a fresh Python process that holds only that request body and its "
           "response (so that its heap, and its garbage collector's work, are a server's), "
           "repeated, medians. **ratio** = median of (HTTP time / "
           "floor time) over these pairs.", "",
           f"- **floor** (the app's own way): {fd['app_floor']}.",
           f"- **strict floor**: {fd['strict_floor']}.", ""]
    rows = []
    for m in b["modes"]:
        rows.append([m["mode"], m["http_seconds"], m["floor"]["app_floor_s"],
                     f"**{f(m['ratio_to_floor'])}**", m["floor"]["strict_floor_s"],
                     m["ratio_to_strict_floor"], m.get("cpu_ratio_to_floor"),
                     f"{f(m.get('request_bytes', 0) / 1e6)} / "
                     f"{f(m.get('response_bytes', 0) / 1e6)}" if m.get("request_bytes")
                     else "–",
                     "≤ 2" if m["mode"].startswith("algebraic") else "–",
                     met(m["ratio_to_floor"] <= 2) if m["mode"].startswith("algebraic")
                     else "–"])
    out.append(table(["mode", "HTTP s", "floor s", "ratio", "strict floor s",
                      "ratio to strict", "server CPU / floor CPU", "MB in / out", "goal",
                      ""], rows))
    m0 = b["modes"][0]
    fl = m0["floor"]
    out += ["", f"Floor steps (median s, mode {m0['mode']}):", "",
            table(["json.loads", "orjson.loads", "validate request", "response model_validate",
                   "response dump_json", "orjson.dumps of the dict"],
                  [[fl["json_loads_s"], fl["orjson_loads_s"], fl["validate_request_s"],
                    fl["response_model_validate_s"], fl["response_dump_json_s"],
                    fl["response_orjson_dumps_s"]]])]
    rows = []
    for m in b["modes"]:
        bd = m.get("breakdown")
        if not bd:
            continue
        rows.append([m["mode"], bd.get("geometry_s"), bd.get("geometry_algebraic_s"),
                     bd.get("as_array_s"), bd.get("endpoint_s"), bd.get("serialise_s")])
    if rows:
        out += ["", "In-process breakdown of the route (median s): the core's check_tensors "
                "alone (with the mode's distance setting, and without the distance), "
                "np.asarray of the validated lists, the endpoint (core + the results as "
                "plain data), and what FastAPI's own path would add to serialise them "
                "(response validate + dump_json; the route writes them with orjson instead, "
                "the floor table's last column).", "",
                table(["mode", "check_tensors", "check_tensors, no distance", "np.asarray",
                       "endpoint", "serialise"], rows)]
    for m in b["modes"]:
        prof = (m.get("breakdown") or {}).get("profile")
        if prof:
            out += ["", f"<details><summary>cProfile of the endpoint + serialisation, mode "
                    f"{m['mode']} (bench/results/profile_check_batch_{m['mode']}.txt)"
                    "</summary>", "", profile_table(prof, 12), "", "</details>"]
    out += notes(b)
    out += ["", "## 3. The distance beside a per-tensor scipy.optimize.least_squares loop (5.2)",
            ""]
    out.append(scipy_section(sc, b))
    return "\n".join(out)


@section("scipy")
def scipy_section(sc: dict[str, Any], b: dict[str, Any] | None) -> str:
    n, big = sc["n_measured"], sc["scale_to"]
    out = [f"The same 27 residuals (Q_a T[n] Q_b, 6 parameters a, b unnormalised) minimised "
           f"per tensor by `least_squares(method='lm')`, ftol = xtol = gtol = "
           f"{sc['tolerances']['ftol']:g}, from the core's starting points (the "
           "decomposition's epipoles; and the core's two further pairs from its grid, keeping "
           f"the best, when the first run ends above the core's restart threshold "
           f"{sc['restart_above']:g}, or alone for a tensor far at the decomposition's "
           f"epipoles), computed outside the timed loop; {n:,} tensors of the "
           f"bulk workload timed, scaled to {big:,}. Both variants must give the core's "
           "distances: the disagreements over 1e-8 are counted.", ""]
    dist = None
    if b and "modes" in b:
        dist = next((m for m in b["modes"] if m["mode"] == "distance"), None)
    core_big = sc["core_in_process"]["seconds_scale_to"]
    rows = []
    for name, v in sc["variants"].items():
        loop = v["seconds_per_tensor"] * big
        rows.append([f"{name} ({v['jacobian']} Jacobian)", v["seconds_per_tensor"] * 1e3,
                     loop, v["nfev_per_tensor"], v["restarted"], v["max_abs_diff_vs_core"],
                     v["disagree_over_1e-8"], loop / core_big,
                     f"**{f(loop / dist['http_seconds'])}**" if dist else "–"])
    out.append(table(["variant", "ms / tensor", f"loop s for {big:,}", "evaluations / tensor",
                      "restarted", "max abs(d − d_core)", "over 1e-8",
                      f"vs core in-process ({f(core_big)} s)",
                      f"vs HTTP end to end ({f(dist['http_seconds']) if dist else '–'} s)"],
                     rows))
    worse = [f"{k}: scipy lower on {v['scipy_lower']}, core lower on {v['core_lower']}"
             for k, v in sc["variants"].items() if v["disagree_over_1e-8"]]
    if worse:
        out += ["", "Disagreements (a lower distance is a better minimum): " + "; ".join(worse)
                + "."]
    return "\n".join(out)


@section("npy")
def npy_section(npy: dict[str, Any]) -> str:
    if npy.get("skipped"):
        return f"_{npy['skipped']}_"
    out = ["Same server (1 worker), same tensors; JSON and npy requests in turns; tensors/s = "
           "N / median end-to-end time. npy: float64 (N, 3, 3, 3) in, "
           f"{npy.get('response_format')} out.", ""]
    rows = [[r["n"], r["mode"], r["json_tensors_per_s"], r["npy_tensors_per_s"],
             f"**{f(r['ratio'])}**", r.get("cpu_ratio"),
             f"{f(r['json_bytes'] / 1e6)} / {f(r['npy_bytes'] / 1e6)}",
             f"{f(r['json_response_bytes'] / 1e6)} / {f(r['npy_response_bytes'] / 1e6)}",
             "≥ 5", met(r["ratio"] >= 5)] for r in npy["rows"]]
    out.append(table(["N", "mode", "JSON tensors/s", "npy tensors/s", "ratio",
                      "server CPU ratio", "MB in JSON / npy", "MB out JSON / npy", "goal", ""],
                     rows))
    out += notes(npy)
    bound = distance_bound(npy["rows"])
    if bound:
        out += ["", bound]
    transfers = npy.get("transfer_rows")
    if transfers:
        out += ["", "The transfers, on the same server: one exact tensor and N pairs of image "
                "lines (points) of its cameras; JSON against an .npy body holding the tensor "
                "(3, 3, 3) and then the pairs (N, 2, 3), answered by a structured array (the "
                "vector, defined, the degeneracy's number); items/s = N / median end-to-end "
                "time, in turns. 5.3 sets its 5× on the tensors/s of check/batch; these rows "
                "hold the other batch routes to the same mark, and are not among §0's goals.",
                "",
                table(["route", "N", "JSON items/s", "npy items/s", "ratio", "server CPU ratio",
                       "MB in JSON / npy", "MB out JSON / npy", "5× mark", ""],
                      [[r["route"].replace("_", "/"), r["n"], r["json_items_per_s"],
                        r["npy_items_per_s"], f"**{f(r['ratio'])}**", r.get("cpu_ratio"),
                        f"{f(r['json_bytes'] / 1e6)} / {f(r['npy_bytes'] / 1e6)}",
                        f"{f(r['json_response_bytes'] / 1e6)} / "
                        f"{f(r['npy_response_bytes'] / 1e6)}", "≥ 5", met(r["ratio"] >= 5)]
                       for r in transfers])]
    return "\n".join(out)


def distance_bound(rows: list[dict[str, Any]]) -> str | None:
    """What the distance row's 5x would need, from the same N's two modes: with per-tensor
    times J, N (JSON, npy, algebraic) and the distance's extra D in both formats, the ratio
    is (J + D) / (N + D), at least 5 only for D <= (J - 5 N) / 4; with N = 0 it is
    (J + D) / D, what a wire format that cost nothing would reach."""
    by = {(r["n"], r["mode"]): r for r in rows}
    for (n, mode), r in sorted(by.items()):
        alg = by.get((n, "algebraic"))
        if mode != "distance" or alg is None:
            continue
        j, q = 1e6 / alg["json_tensors_per_s"], 1e6 / alg["npy_tensors_per_s"]
        d = 1e6 / r["npy_tensors_per_s"] - q
        dj = 1e6 / r["json_tensors_per_s"] - j
        most = (j - 5 * q) / 4
        free = (j + d) / d                  # the ratio were the npy path to cost nothing
        head = (f"Bound (N = {n:,}, from the rows above): without the distance a tensor costs "
                f"{f(j)} µs in JSON and {f(q)} µs in npy. The distance adds a time D of its own "
                f"to both formats ({f(d)} µs per tensor in npy here, {f(dj)} in JSON), so "
                f"(JSON + D) / (npy + D) ≥ 5 needs D ≤ (JSON − 5 npy) / 4 = {f(most)} µs")
        if d <= most:
            return f"{head}, and it takes {f(d)}."
        head += f", {f(d / most) if most > 0 else '–'}× less than it takes"
        if free < 5:
            return (f"{head}: no wire format gives 5× while the optimiser's time dominates "
                    "both. Even an npy path that cost nothing but the distance would give "
                    f"(JSON + D) / D = {f(free)}×, under 5×.")
        return (f"{head}. Only an npy path that cost nothing but the distance would give 5×: "
                f"(JSON + D) / D = {f(free)}×.")
    return None


def _cores_busy(one: dict[str, Any], two: dict[str, Any]) -> str:
    """Server CPU / wall of a 1-worker and a 2-worker cell of 2 clients, and the busiest
    worker's share of the 2-worker cell's CPU (when the cell recorded it)."""
    def busy(r: dict[str, Any]) -> float | None:
        wall = r["wall_s"]
        cpu = r.get("server_cpu_s")
        return cpu / wall if cpu is not None and cpu >= 0.05 and wall > 0 else None

    text = f"{f(busy(one))} / {f(busy(two))}"
    per = two.get("worker_cpu_s") or []
    if len(per) >= 2 and sum(per) >= 0.05:
        text += f" ({max(per) / sum(per):.0%})"
    return text


@section("placement")
def placement_section(p: dict[str, Any]) -> str:
    """bench/front_accept.py's topologies for several workers, medians over its turns."""
    st = p["settings"]
    out = [f"Several workers, four ways to share their connections (bench/front_accept.py, "
           f"{st['workers']} workers, {st['turns']} turns with the order alternating, "
           f"{p['when'][:16].replace('T', ' ')} UTC): **board**, the service's former accept "
           "board (a worker left a new connection to an idle or lighter one; removed, since it "
           "won nothing); **shared**, `python -m app --workers N` (uvicorn's one socket); "
           "**reuseport**, single-worker processes on SO_REUSEPORT sockets of one port; "
           "**nginx**, single-worker processes behind nginx (the compose file's topology). "
           f"hey on from-cameras, {st['connections']} connections, {st['duration']:g} s per run, "
           "keep-alive and a new connection per request; then pairs of clients sending "
           f"check/batch of {st['n']:,} tensors at the same moment: the pair's wall time, and "
           "whether both workers did at least a quarter of the work.", ""]
    rows = []
    for topology, t in p["summary"].items():
        rows.append([topology, t["keep-alive"]["rps"]["median"], t["close"]["rps"]["median"],
                     t["keep-alive"]["p99_ms"]["median"], t["bulk pair"]["wall_s"]["median"],
                     t["bulk pair"]["spread"]])
    out.append(table(["topology", "keep-alive req/s", "new connection req/s",
                      "keep-alive p99 ms", "bulk pair wall s", "bulk pairs served by both"],
                     rows))
    return "\n".join(out)


@section("collector")
def collector_section(c: dict[str, Any]) -> str:
    rows = c["rows"]
    out = [f"The worker's collector settled (app/runtime/settle.py: start-up objects frozen, "
           f"first-generation threshold raised) against CPython's defaults "
           f"(TRIFOCAL_SETTLE_GC=0), {c['turns']} turns with the order alternating, a new "
           f"1-worker server each; wrk, {c['connections']} connections, "
           f"{c['duration_s']:g} s per run. Medians over the turns; the 99th percentile is "
           "where the collector's full passes over the start-up objects show.", ""]
    body = []
    for pair in dict.fromkeys(r["pair"] for r in rows):
        med = {m: {k: statistics.median([r[k] for r in rows if r["pair"] == pair
                                         and r["mode"] == m])
                   for k in ("rps", "p50_us", "p99_us")}
               for m in ("settled", "cpython") if any(r["pair"] == pair and r["mode"] == m
                                                      for r in rows)}
        if len(med) < 2:
            continue
        a, b = med["settled"], med["cpython"]
        body.append([LABELS.get(pair, pair), a["rps"], b["rps"], a["rps"] / b["rps"],
                     a["p50_us"] / 1e3, b["p50_us"] / 1e3, a["p99_us"] / 1e3,
                     b["p99_us"] / 1e3, a["p99_us"] / b["p99_us"]])
    out.append(table(["route", "req/s settled", "req/s CPython", "ratio",
                      "p50 ms settled", "p50 ms CPython", "p99 ms settled", "p99 ms CPython",
                      "p99 ratio"], body))
    return "\n".join(out)


@section("scaling")
def scaling_section(s: dict[str, Any]) -> str:
    rows_all = s["rows"]
    out = ["Each cell: median end-to-end time of one request (1 worker, 1 client, requests "
           "one after another), cost per item (that time / N), the server's CPU per item, and "
           "throughput in items/s with 2 concurrent clients against 1 and against 2 workers "
           "(each client on its own connection"
           + (f", sending requests for at least {f(float(s['concurrent_min_s']))} s"
              if s.get("concurrent_min_s") else "")
           + "). The fixed cost per request is the time at "
           "N = 1; the per-item cost is the slope between the two largest N; the bend is the "
           "N where the two are equal (fixed / per-item), below which a request pays "
           "mostly for HTTP and the per-request work. **cores busy** is the server's CPU time "
           "over the wall time of the 2-client cells (up to 2 on this machine, whose 2 cores "
           "the clients share), and in brackets the busiest worker's share of the 2-worker "
           "cell's CPU (50% when both served alike, 100% when one did it all). With 2 workers "
           "the workers share uvicorn's one listening socket; a keep-alive connection stays "
           "with the worker that accepted it.", ""]
    routes = list(dict.fromkeys(r["route"] for r in rows_all))
    bends = []
    for route in routes:
        rs = [r for r in rows_all if r["route"] == route]

        def cell(n: int, w: int, c: int, rs: list[dict[str, Any]] = rs) -> dict[str, Any] | None:
            return next((r for r in rs if r["n"] == n and r["workers"] == w
                         and r["clients"] == c), None)

        rows = []
        for n in s["ns"]:
            a, b2, c2 = cell(n, 1, 1), cell(n, 1, 2), cell(n, 2, 2)
            if not (a or b2 or c2):
                continue

            def val(r: dict[str, Any] | None, key: str, scale: float = 1.0) -> Any:
                if r is None:
                    return "not run"
                if "error" in r:
                    return "**failed**"
                return r[key] * scale if r.get(key) is not None else None

            ok = b2 and c2 and "error" not in b2 and "error" not in c2
            speed = (c2["items_per_s"] / b2["items_per_s"]) if ok and b2 and c2 else None
            rows.append([n, val(a, "median_s", 1e3), val(a, "us_per_item"),
                         val(a, "server_cpu_us_per_item"), val(b2, "items_per_s"),
                         val(c2, "items_per_s"), speed,
                         _cores_busy(b2, c2) if ok and b2 and c2 else "–"])
        out += [f"**{route}**", "", table(
            ["N", "ms / request", "µs / item", "server CPU µs / item (– under 50 ms in all)",
             "items/s, 1 worker 2 clients", "items/s, 2 workers 2 clients",
             "2 workers / 1 worker", "cores busy, 1 / 2 workers (busiest worker)"], rows),
            ""]
        good = {n: r for n in s["ns"] if (r := cell(n, 1, 1)) and "error" not in r}
        ns = sorted(good)
        if len(ns) >= 3:
            # per-item cost: the slope over the linear stretch (1,000 -> 10,000 when both
            # were run), where neither the fixed cost nor memory effects dominate
            lo, hi = (1000, 10_000) if {1000, 10_000} <= set(ns) else (ns[-2], ns[-1])
            fixed = good[ns[0]]["median_s"]
            slope = (good[hi]["median_s"] - good[lo]["median_s"]) / (hi - lo)
            bend = fixed / slope if slope > 0 else None
            top = good[ns[-1]]
            top_vs = (top["us_per_item"] / (slope * 1e6)) if slope > 0 else None
            bends.append([route, fixed * 1e3, f"{f(slope * 1e6)} ({lo:,} → {hi:,})", bend,
                          f"{f(top['us_per_item'])} ({f(top_vs)}× the slope; server CPU "
                          f"{f(top.get('server_cpu_us_per_item'))})" if top_vs else "–"])
        errors = [r for r in rs if "error" in r]
        for r in errors:
            out += [f"- failed: N = {r['n']:,}, {r['workers']} worker(s), {r['clients']} "
                    f"client(s): `{r['error']}`"]
        if errors:
            out.append("")
    if bends:
        out += ["Where it bends (1 worker, 1 client): below the bend a request pays mostly "
                "for HTTP and per-request work; at the largest N the cost per item against the "
                "slope shows whether big requests cost more per item (memory, or other load: "
                "compare the server's CPU per item).", "",
                table(["route", "fixed ms / request (N = 1)", "µs per extra item (slope)",
                       "bend: N where fixed = N × slope",
                       f"µs / item at N = {max(s['ns']):,}"], bends)]
    if s.get("concurrent_max_n"):
        out += ["", f"The 2-client cells stop at N = {s['concurrent_max_n']:,}."]
    probes = s.get("probes", [])
    if probes:
        p0 = probes[0]
        ok = sum(1 for p in probes if p.get("status") == 200)
        out += ["", f"Probe: {len(probes)} requests of check/batch with {p0['n']:,} tensors "
                f"({'with' if p0['distance'] else 'without'} the distance, "
                f"{f(p0['request_bytes'] / 1e6)} MB) to {p0['workers']} workers: {ok} answered "
                "200 (" + ", ".join(f"{f(p['seconds'])} s: " + (str(p["status"]) if "status"
                                    in p else f"`{p.get('error')}`") for p in probes) + ")."]
        if ok < len(probes):
            out += ["", "With several workers uvicorn's supervisor pings each worker and "
                    "kills one that does not answer within `timeout_worker_healthcheck` (5 s "
                    "by default); the answer needs the worker's GIL, which a single long "
                    "C call (json.loads, pydantic validation or serialisation of a whole "
                    "batch) holds for seconds, so the worker dies under the request and the "
                    "client sees the connection close."]
    return "\n".join(out)


def native_section(d: dict[str, Any]) -> str:
    nat, core = d.get("native"), d.get("core")
    out = []
    if not nat:
        out.append(missing("native"))
    if not core:
        out.append(missing("core"))
    if not nat and not core:
        return "\n\n".join(out)
    res = (nat or {}).get("results", []) + (core or {}).get("results", [])
    ns = sorted({r["n"] for r in res})
    ops = list(dict.fromkeys((r["impl"], r["op"]) for r in res))
    rows = [[impl, op] + [_per_item(res, impl, op, n) for n in ns] for impl, op in ops]
    out.append("Nanoseconds per item (median of repetitions of one pass over N items; each "
               "producer's notes in its JSON). The numpy rows are bench/core_bench.py; the C "
               "and BoofCV rows bench/native_bench.py. `construct`/`check` of numpy do the "
               "C floor's work (tensor alone; 42 residuals of T/|T|); `*_full` add what the "
               "routes add (validation, epipoles and F's; theorems and verdicts).")
    out.append("")
    out.append(table(["impl", "op"] + [f"N = {n:,}" for n in ns], rows))
    if nat and nat.get("notes"):
        out += [""] + [f"- native: {n}" for n in nat["notes"]]
    if nat and nat.get("machine") and core and core.get("date") and nat.get("date"):
        out += ["", f"Measured at {nat['date']} (native) and {core['date']} (numpy), on the "
                "same machine; the ratios of §0 for BoofCV divide these medians."]
    paired = [r for r in (core or {}).get("results", []) if r.get("paired")]
    if paired:
        out += ["", "In turns with the C floor (5.4): bench/core_bench.py runs one C repetition "
                "of the same operation and N after each numpy repetition, so that a busy "
                "moment of the shared machine slows both sides, and one untimed numpy pass "
                "before each timed one, as the C floor times its passes after a warming one "
                "(without it numpy's inputs came to each repetition out of caches the C run "
                "had just filled); **ratio** is the median of the per-repetition ratios, "
                "which §0 uses for 5.4.", "",
                table(["op", "N", "numpy ns/item", "C ns/item (in turns)", "ratio",
                       "repetitions"],
                      [[r["op"], r["n"], r["per_item_ns"], r["paired"]["per_item_ns"],
                        r["paired"]["ratio"], len(r["paired"]["ratios"])] for r in paired])]
    return "\n".join(out)


@section("geometry")
def geometry_section(g: dict[str, Any]) -> str:
    rows = [[r["operation"], r["n"], r["batched_items_per_s"], r["loop_items_per_s"],
             r["speedup"]] for r in g["rows"]]
    meta = g.get("meta", {})
    return "\n".join([f"The lead's bench/geometry_bench.py (`{meta.get('command')}`, "
                      f"{meta.get('date')}): the core batched beside a per-item Python loop.",
                      "", table(["operation", "N", "batched items/s", "loop items/s",
                                 "speed-up"], rows)])


# --------------------------------------------------------------------------- main

def front_section() -> str:
    """Issue 26's section, written from bench/front_bench.py's runs into
    bench/results/front.md (its repetitions in turns with the bare echo are read there)."""
    path = RESULTS / "front.md"
    if not path.exists():
        return ("## 8. The front's cost (issue 26)\n\n_Not measured: bench/results/front.md is "
                "missing (run `.venv/bin/python bench/front_bench.py`)._")
    return path.read_text().rstrip("\n")


def estimation_section(e: dict[str, Any] | None) -> str:
    """Issue 27's section, rendered by bench/estimation/report.py (its own goals)."""
    if e is None:
        return "## 9. Estimation (issue 27)\n\n" + missing("estimation")
    import importlib.util
    spec = importlib.util.spec_from_file_location(
        "estimation_report", ROOT / "bench" / "estimation" / "report.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    text: str = module.section(e)
    return text + ("\n_(not refreshed by this run)_" if e.get("_stale") else "")


def report(d: dict[str, Any], command: str, failed: list[str] | None = None) -> str:
    g = goals(d)
    n_met = sum(1 for r in g if r[4] == "**met**")  # rows marked info are not goals
    n_not = sum(1 for r in g if r[4] == "**not met**")
    parts = [
        "# Benchmarks",
        "",
        f"Written by `bench/make_report.py` from bench/results/*.json; reproduce with "
        f"`{command}` from the repository root (`bench/run_all --quick` for a short run). "
        "The machine is shared and small: every comparison below is a ratio of medians "
        "measured in the same run, interleaved where the two sides can be; absolute numbers "
        "are given only beside their baselines.",
        "",
        *([f"**Steps that failed in this run: {', '.join(failed)}** (their sections show an "
             "earlier run's results, marked below, or none).", ""] if failed else []),
        "## Machine and runs",
        "",
        machine_section(d),
        "",
        f"## 0. Goals of issue 5 ({n_met} met, {n_not} not met)",
        "",
        table(["item", "goal", "measured", "target", "verdict", "details"], g),
        "",
    ]
    # (heading or None when the section writes its own, text)
    sections = [
        ("## 1. Single items over HTTP (5.1)", single_section(d.get("single"))),
        ("### Where a single item's time goes in the server",
         inflation_section(d.get("inflation"))),
        ("### The garbage collector and the latency of single items",
         collector_section(d.get("collector"))),
        ("## 2. Bulk check/batch beside the parse + serialise floor (5.2)",
         bulk_section(d.get("bulk"), d.get("scipy"))),
        ("## 4. Binary wire format, application/x-npy (5.3)", npy_section(d.get("npy"))),
        ("## 5. Scaling with N and workers (5.6)", scaling_section(d.get("scaling"))),
        ("### Connection placement over 2 workers", placement_section(d.get("placement"))),
        ("## 6. Compiled floor (C) and peer (BoofCV) beside the numpy core (5.4, 5.5)",
         native_section(d)),
        ("## 7. Geometry core, batched vs loop", geometry_section(d.get("geometry"))),
        (None, front_section()),
        (None, estimation_section(d.get("estimation"))),
    ]
    for heading, text in sections:
        parts += ([heading, ""] if heading else []) + [text, ""]
    return "\n".join(parts)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--results", type=Path, default=RESULTS)
    ap.add_argument("--out", type=Path, default=ROOT / "BENCHMARKS.md")
    ap.add_argument("--command", default="bench/run_all")
    ap.add_argument("--since", type=float, default=None,
                    help="epoch seconds; results files older than this are marked stale")
    ap.add_argument("--failed", default="", help="names of the steps that failed")
    args = ap.parse_args(argv)
    d = load(args.results, args.since)
    errors = [v["_error"] for v in d.values() if isinstance(v, dict) and "_error" in v]
    d = {k: v for k, v in d.items() if not (isinstance(v, dict) and "_error" in v)}
    text = report(d, args.command, args.failed.split())
    if errors:
        text += "\n" + "\n".join(f"- {e}" for e in errors) + "\n"
    args.out.write_text(text)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
