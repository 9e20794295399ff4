"""``python bench/_instrumented_server.py [python -m app flags]``: the service with its
single-item geometry timed from inside (for bench/inflation_bench.py only).

Each of operations.three_views, two_views, lines_transfer and check_tensors is wrapped so
that the server's own thread CPU time per call is summed; after each of them a pure-Python
control of fixed work (the 27 entries of a trifocal tensor from 2x2 minors, no numpy) is
timed the same way. Every 500 calls the sums go to the JSON file named by
BENCH_INFLATION_OUT. The answers are the service's own; only their cost is watched.
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from _control import CONTROL_CAMERAS, control  # noqa: E402

import app.geometry as geometry  # noqa: E402

OUT = Path(os.environ["BENCH_INFLATION_OUT"])
NAMES = ("three_views", "two_views", "lines_transfer", "check_tensors")
sums: dict[str, list[float]] = {name: [0.0, 0.0, 0] for name in NAMES}


def _dump() -> None:
    data = {name: {"calls": int(s[2]), "geometry_cpu_s": s[0], "control_cpu_s": s[1]}
            for name, s in sums.items()}
    tmp = OUT.with_suffix(".tmp")
    tmp.write_text(json.dumps(data))
    tmp.replace(OUT)


def _wrap(name: str) -> None:
    inner = getattr(geometry, name)

    def timed(*args: Any, **kwargs: Any) -> Any:
        t0 = time.thread_time()
        out = inner(*args, **kwargs)
        t1 = time.thread_time()
        control(CONTROL_CAMERAS)
        t2 = time.thread_time()
        s = sums[name]
        s[0] += t1 - t0
        s[1] += t2 - t1
        s[2] += 1
        if s[2] % 500 == 0:
            _dump()
        return out

    setattr(geometry, name, timed)


for _name in NAMES:
    _wrap(_name)

if __name__ == "__main__":
    from app.__main__ import main

    main(sys.argv[1:])
