"""Run wrk with the mix's Lua script and read its one-line JSON summary."""

from __future__ import annotations

import json
import subprocess
import tempfile
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from .mix import Call, wrk_script
from .service import ensure_tool


@dataclass
class WrkResult:
    requests: int
    seconds: float
    rps: float
    p50_ms: float
    p90_ms: float
    p99_ms: float
    max_ms: float
    mean_ms: float
    non_2xx: int  # wrk counts every status > 399 (this service sends no 3xx)
    socket_errors: dict[str, int]
    command: str

    @property
    def errors(self) -> int:
        return self.non_2xx + sum(self.socket_errors.values())

    def as_dict(self) -> dict[str, Any]:
        return {**asdict(self), "errors": self.errors}


def run_wrk(url: str, seconds: float, connections: int, threads: int = 2,
            calls: tuple[Call, ...] = (), timeout_s: float = 10) -> WrkResult:
    """wrk on ``url`` for ``seconds`` with ``connections`` keep-alive connections."""
    wrk = ensure_tool("wrk")
    threads = max(1, min(threads, connections))
    with tempfile.TemporaryDirectory(prefix="trifocal-wrk-") as tmp:
        script = Path(tmp) / "mix.lua"
        script.write_text(wrk_script(calls))
        command = [wrk, "-t", str(threads), "-c", str(connections), "-d", f"{seconds:g}s",
                   "--timeout", f"{timeout_s:g}s", "--latency", "-s", str(script), url]
        done = subprocess.run(command, capture_output=True, text=True,
                              timeout=seconds + timeout_s + 60)
    line = next((x for x in done.stdout.splitlines() if x.startswith("WRKJSON ")), None)
    if done.returncode != 0 or line is None:
        raise RuntimeError(f"wrk failed ({done.returncode}):\n{done.stdout}\n{done.stderr}")
    raw = json.loads(line.removeprefix("WRKJSON "))
    secs = raw["duration_us"] / 1e6
    return WrkResult(
        requests=raw["requests"],
        seconds=round(secs, 3),
        rps=round(raw["requests"] / secs, 1) if secs else 0.0,
        p50_ms=raw["p50_us"] / 1000,
        p90_ms=raw["p90_us"] / 1000,
        p99_ms=raw["p99_us"] / 1000,
        max_ms=raw["max_us"] / 1000,
        mean_ms=round(raw["mean_us"] / 1000, 3),
        non_2xx=raw["status_errors"],
        socket_errors={k: raw[k] for k in ("connect_errors", "read_errors", "write_errors",
                                            "timeouts")},
        command=" ".join(["wrk", *command[1:-3], "mix.lua", url]),
    )
