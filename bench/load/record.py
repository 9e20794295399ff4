"""The table of RELIABILITY.md, kept by the scripts that produce its figures.

Each script (bench/load, bench/faults, scripts/fuzz) writes its rows with ``record(key, rows,
details)`` to bench/results/reliability-<key>.json, and the table between the markers of
RELIABILITY.md is rebuilt from every such file: a script rewrites only its own rows.

    .venv/bin/python -m bench.load.record      # rebuild the table from the JSON files
"""

from __future__ import annotations

import json
import os
import platform
import time
from pathlib import Path
from typing import Any

from .service import ROOT

RESULTS = ROOT / "bench" / "results"
DOC = ROOT / "RELIABILITY.md"
BEGIN = "<!-- BEGIN reliability-table: written by bench/load/record.py, do not edit -->"
END = "<!-- END reliability-table -->"
# Row order of the table; keys not listed come last, by name.
ORDER = ["schemathesis", "numeric-fuzz", "hostile", "load", "determinism", "fault-nginx",
         "fault-worker", "fault-sigterm", "fault-rolling"]


def row(area: str, what: str, result: str, passed: bool, command: str) -> dict[str, Any]:
    return {"area": area, "what": what, "result": result, "pass": passed, "command": command}


def machine() -> dict[str, Any]:
    return {"cpus": os.cpu_count(), "python": platform.python_version(),
            "machine": platform.machine(),
            # The machine is shared: how busy it was when the figures were taken.
            "loadavg_1_5_15": [round(x, 2) for x in os.getloadavg()]}


def record(key: str, rows: list[dict[str, Any]], details: dict[str, Any] | None = None) -> Path:
    """Write bench/results/reliability-<key>.json and rebuild the table of RELIABILITY.md."""
    RESULTS.mkdir(parents=True, exist_ok=True)
    path = RESULTS / f"reliability-{key}.json"
    doc = {"key": key, "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
           "machine": machine(), "rows": rows, "details": details or {}}
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(doc, indent=2) + "\n")
    tmp.replace(path)
    rebuild()
    return path


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def table() -> str:
    docs = [json.loads(p.read_text()) for p in sorted(RESULTS.glob("reliability-*.json"))]
    docs.sort(key=lambda d: (ORDER.index(d["key"]) if d["key"] in ORDER else len(ORDER),
                             d["key"]))
    lines = ["| area | what was done | result | verdict | date | reproduce |",
             "|---|---|---|---|---|---|"]
    for d in docs:
        for r in d["rows"]:
            verdict = "pass" if r["pass"] else "**FAIL**"
            lines.append(f"| {_cell(r['area'])} | {_cell(r['what'])} | {_cell(r['result'])} | "
                         f"{verdict} | {d['date']} | `{_cell(r['command'])}` |")
    return "\n".join(lines)


def rebuild(doc: Path = DOC) -> None:
    """Replace the text between the markers of RELIABILITY.md with the current table."""
    if not doc.exists():
        return
    text = doc.read_text()
    if BEGIN not in text or END not in text:
        raise SystemExit(f"{doc} has no table markers ({BEGIN!r} ... {END!r})")
    head, rest = text.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    doc.write_text(f"{head}{BEGIN}\n{table()}\n{END}{tail}")


if __name__ == "__main__":
    rebuild()
    print(f"rebuilt the table of {DOC.relative_to(ROOT)}")
