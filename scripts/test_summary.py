"""The closing summary of scripts/test: per suite (a folder of tests/), how many tests passed,
failed and were skipped, and why each skip happened, read from pytest's JUnit XML.

    .venv/bin/python scripts/test_summary.py junit.xml [--check "ruff=0" "mypy=1" ...]

Each ``--check NAME=STATUS`` adds a line for a step that ran before pytest (0: passed). The
exit status is 0 when every check passed and no test failed or errored.
"""

from __future__ import annotations

import argparse
import sys
import xml.etree.ElementTree as ET
from collections import Counter, defaultdict
from dataclasses import dataclass, field
from pathlib import Path

OUTCOMES = ("passed", "failed", "error", "skipped")


@dataclass
class Suite:
    counts: Counter[str] = field(default_factory=Counter)
    seconds: float = 0.0
    skips: Counter[str] = field(default_factory=Counter)
    failures: list[str] = field(default_factory=list)


def suite_of(case: ET.Element) -> str:
    """``tests/api`` for classname ``tests.api.test_routes`` (or ``...test_routes.TestX``)."""
    parts = (case.get("classname") or "").split(".")
    folders = [p for p in parts[:-1] if not p.startswith("test_")] if len(parts) > 1 else []
    return "/".join(folders[:2]) or (parts[0] or "(unknown)")


def outcome(case: ET.Element) -> tuple[str, str]:
    """The case's outcome and its message (a skip's reason, a failure's first line)."""
    for child in case:
        if child.tag == "skipped":
            message = child.get("message") or ""
            return "skipped", message.removeprefix("Skipped: ")
        if child.tag in ("failure", "error"):
            first = (child.get("message") or child.text or "").strip().splitlines()
            return ("failed" if child.tag == "failure" else "error"), (first[0] if first else "")
    return "passed", ""


def read(path: Path) -> dict[str, Suite]:
    suites: dict[str, Suite] = defaultdict(Suite)
    for case in ET.parse(path).getroot().iter("testcase"):
        suite = suites[suite_of(case)]
        kind, message = outcome(case)
        suite.counts[kind] += 1
        suite.seconds += float(case.get("time") or 0)
        if kind == "skipped":
            suite.skips[message] += 1
        elif kind in ("failed", "error"):
            suite.failures.append(f"{case.get('classname')}::{case.get('name')}: {message}")
    return dict(sorted(suites.items()))


def render(suites: dict[str, Suite], checks: list[tuple[str, int]]) -> tuple[str, bool]:
    """The summary's text, and whether everything passed."""
    lines = ["", "=== summary " + "=" * 64]
    ok = True
    for name, status in checks:
        ok &= status == 0
        lines.append(f"{name:28s} {'passed' if status == 0 else f'FAILED (exit {status})'}")
    total: Counter[str] = Counter()
    for name, suite in suites.items():
        total.update(suite.counts)
        cells = ", ".join(f"{suite.counts[k]} {k}" for k in OUTCOMES if suite.counts[k])
        lines.append(f"{name:28s} {cells} ({suite.seconds:.0f} s)")
        for reason, n in suite.skips.most_common():
            lines.append(f"{'':30s}skipped {n}: {reason}")
        for failure in suite.failures[:10]:
            lines.append(f"{'':30s}FAILED {failure}")
        if len(suite.failures) > 10:
            lines.append(f"{'':30s}... and {len(suite.failures) - 10} more")
    ok &= total["failed"] == 0 and total["error"] == 0
    lines.append(f"{'all tests':28s} " + ", ".join(f"{total[k]} {k}" for k in OUTCOMES))
    lines.append("result: " + ("passed" if ok else "FAILED"))
    return "\n".join(lines), ok


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("junit", type=Path, help="pytest's --junitxml file")
    ap.add_argument("--check", action="append", default=[], metavar="NAME=STATUS",
                    help="a step that ran before pytest and its exit status")
    args = ap.parse_args()
    checks = []
    for item in args.check:
        name, _, status = item.rpartition("=")
        checks.append((name, int(status)))
    if args.junit.is_file():
        suites = read(args.junit)
    else:
        suites = {}
        checks.append(("pytest (no JUnit report)", 1))
    text, ok = render(suites, checks)
    print(text)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
