"""Why a single item costs more in the server than in a micro-benchmark (issue 5.1).

The geometry of one request (operations.three_views, two_views, lines_transfer,
check_tensors on the bodies of bench/http_bench.py's single part) timed three ways, CPU time
per call:

  micro    in this process, timeit-style, the same call back to back;
  server   inside a 1-worker server under wrk load (16 connections), between the HTTP stack's
           own work: bench/_instrumented_server.py sums each call's thread CPU time;
  control  the same two ways for a pure-Python computation of fixed work (a tensor's 27
           entries from 2x2 minors, no numpy), run after each geometry call in the server.

The ratio server / micro says how much dearer the call gets when it shares the core's caches
with uvicorn, h11, Starlette and pydantic; the control's ratio is the same for plain Python.

    .venv/bin/python bench/inflation_bench.py [--seconds 4]   -> bench/results/inflation.json
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import RESULTS, machine, median, now, server, write_json  # noqa: E402
from http_bench import Wrk, dumps, single_bodies  # noqa: E402

CALLS = {"from_cameras": "three_views", "fundamental": "two_views",
         "transfer_lines_1": "lines_transfer", "check": "check_tensors"}


def micro(fn: Any, calls: int = 300, reps: int = 7) -> float:
    """Median over reps of the mean CPU seconds per call of fn(), back to back."""
    fn()
    out = []
    for _ in range(reps):
        t = time.process_time()
        for _ in range(calls):
            fn()
        out.append((time.process_time() - t) / calls)
    return median(out)


def in_process(pairs: dict[str, dict[str, Any]]) -> dict[str, float]:
    from _control import CONTROL_CAMERAS, control

    from app import geometry

    b = {k: p["body"] for k, p in pairs.items()}
    fns = {
        "three_views": lambda: geometry.three_views(b["from_cameras"]["cameras"]),
        "two_views": lambda: geometry.two_views(b["fundamental"]["cameras"]),
        "lines_transfer": lambda: geometry.lines_transfer(
            b["transfer_lines_1"]["tensor"], b["transfer_lines_1"]["lines_j"],
            b["transfer_lines_1"]["lines_k"]),
        "check_tensors": lambda: geometry.check_tensors(b["check"]["tensor"]),
        "control": lambda: control(CONTROL_CAMERAS),
    }
    return {name: micro(fn) for name, fn in fns.items()}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=4.0, help="wrk seconds per route")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    pairs = single_bodies()
    mach, date = machine(), now()
    micro_before = in_process(pairs)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "sums.json"
        wrk = Wrk(Path(tmp), threads=2, connections=16)
        launcher = [str(Path(__file__).resolve().parent / "_instrumented_server.py")]
        with server(1, launcher=launcher, extra_env={"BENCH_INFLATION_OUT": str(out)}) as srv:
            for name, call in CALLS.items():
                script = wrk.script(name, dumps(pairs[name]["body"]))
                wrk.run(srv.url + pairs[name]["route"], script, 1)          # warm-up
                before = json.loads(out.read_text())[call] if out.exists() else None
                r = wrk.run(srv.url + pairs[name]["route"], script, args.seconds)
                time.sleep(0.2)
                after = json.loads(out.read_text())[call]
                b0 = before or {"calls": 0, "geometry_cpu_s": 0.0, "control_cpu_s": 0.0}
                n = after["calls"] - b0["calls"]
                if n <= 0:
                    raise RuntimeError(f"no {call} calls were recorded for {name}")
                rows.append({"route": pairs[name]["route"], "call": call, "calls": n,
                             "rps": r["rps"],
                             "server_us": (after["geometry_cpu_s"] - b0["geometry_cpu_s"])
                             / n * 1e6,
                             "server_control_us": (after["control_cpu_s"]
                                                   - b0["control_cpu_s"]) / n * 1e6})
    micro_after = in_process(pairs)
    for r in rows:
        r["micro_us"] = (micro_before[r["call"]] + micro_after[r["call"]]) / 2 * 1e6
        r["micro_control_us"] = (micro_before["control"] + micro_after["control"]) / 2 * 1e6
        r["inflation"] = r["server_us"] / r["micro_us"]
        r["control_inflation"] = r["server_control_us"] / r["micro_control_us"]
        print(f"{r['call']:15s} micro {r['micro_us']:7.1f} us  server {r['server_us']:7.1f} us"
              f"  x{r['inflation']:.2f}   control {r['micro_control_us']:6.1f} -> "
              f"{r['server_control_us']:6.1f} us  x{r['control_inflation']:.2f}", flush=True)
    write_json(RESULTS / "inflation.json", {
        "part": "inflation", "date": date, "machine": mach,
        "command": " ".join([".venv/bin/python", "bench/inflation_bench.py",
                             *(argv if argv is not None else sys.argv[1:])]),
        "rows": rows, "seconds_total": time.perf_counter() - t0})
    print(f"wrote {RESULTS / 'inflation.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
