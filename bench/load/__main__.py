"""``python -m bench.load``: see bench/load/__init__.py."""

from __future__ import annotations

import argparse
import json
import os

from . import MAX_GROWTH, report, run_load
from . import __doc__ as DOC
from .record import record, row
from .service import exit_with


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.load", description=DOC,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=60)
    ap.add_argument("--connections", type=int, default=64)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--threads", type=int, default=2, help="wrk threads")
    ap.add_argument("--warmup", type=float, default=5, help="seconds of load before start RSS")
    ap.add_argument("--json", action="store_true", help="print the full result as JSON")
    ap.add_argument("--no-record", action="store_true", help="leave RELIABILITY.md alone")
    args = ap.parse_args(argv)
    result = run_load(args.seconds, args.connections, args.workers, args.warmup, args.threads)
    print(json.dumps(result, indent=2) if args.json else report(result))
    if not args.no_record:
        command = (f".venv/bin/python -m bench.load --seconds {args.seconds:g} "
                   f"--connections {args.connections} --workers {args.workers}")
        load = result["load"]
        mem = ", ".join(f"{m['start_kib'] // 1024}→{m['end_kib'] // 1024} MiB"
                        for m in result["memory"] if m["start_kib"] and m["end_kib"])
        growth = 100 * (result["max_growth"] or 0)
        rows = [
            row("load", f"{args.seconds:g} s of wrk, {args.connections} connections, "
                f"{args.workers} workers, {len(result['routes'])} routes in rotation",
                f"{load['requests']} requests ({load['rps']:.0f}/s), {load['errors']} errors "
                f"({load['non_2xx']} non-2xx, "
                f"{sum(load['socket_errors'].values())} socket), p50 {load['p50_ms']:.1f} ms, "
                f"p99 {load['p99_ms']:.1f} ms; RSS per worker {mem} "
                f"(max growth {growth:+.1f} %, limit {100 * MAX_GROWTH:.0f} %); machine "
                f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} shared CPUs",
                result["passed"], command),
            row("determinism", f"each of the {len(result['routes'])} bodies ×6 on fresh "
                "connections to the 2 workers, before and after the load",
                "1 distinct answer per body, the same before and after"
                if result["answers_identical_before_and_after"]
                else f"distinct answers: {result['distinct_answers']}",
                bool(result["answers_identical_before_and_after"]), command),
        ]
        record("load", rows, result)
    return 0 if result["passed"] else 1


if __name__ == "__main__":
    exit_with(main)
