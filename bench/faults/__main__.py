"""``python -m bench.faults``: see bench/faults/__init__.py."""

from __future__ import annotations

import argparse
import json
from typing import Any

from bench.load.record import record, row
from bench.load.service import exit_with

from . import FAULTS
from . import __doc__ as DOC

AREAS = {"nginx": ("fault-nginx", "SIGKILL one of 2 instances behind nginx, under wrk"),
         "worker": ("fault-worker", "SIGKILL one of 2 uvicorn workers, under wrk"),
         "sigterm": ("fault-sigterm", "SIGTERM with slow requests in flight"),
         "rolling": ("fault-rolling", "SIGTERM and restart each of 2 instances behind nginx, "
                     "under wrk")}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.faults", description=DOC,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("faults", nargs="*", metavar="fault",
                    help=f"any of {', '.join(FAULTS)} (default: all)")
    ap.add_argument("--seconds", type=float, default=15, help="wrk time of nginx and worker")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--no-record", action="store_true", help="leave RELIABILITY.md alone")
    args = ap.parse_args(argv)
    unknown = [f for f in args.faults if f not in FAULTS]
    if unknown:
        ap.error(f"unknown fault {', '.join(unknown)}; choose from {', '.join(FAULTS)}")
    ok = True
    for name in args.faults or list(FAULTS):
        kw: dict[str, Any] = {} if name == "sigterm" else {"seconds": args.seconds}
        result = FAULTS[name](**kw)
        print(json.dumps(result, indent=2) if args.json else result["line"], flush=True)
        ok = ok and result["passed"]
        if not args.no_record:
            key, area = AREAS[name]
            command = f".venv/bin/python -m bench.faults {name}" + (
                f" --seconds {args.seconds:g}" if name != "sigterm" else "")
            what, _, result_text = result["line"].partition(": ")[2].partition(": ")
            record(key, [row("faults", area, result_text or result["line"],
                             bool(result["passed"]), command)], result)
    return 0 if ok else 1


if __name__ == "__main__":
    exit_with(main)
