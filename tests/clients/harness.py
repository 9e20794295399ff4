"""What the generated-client tests share: the README section's blocks, the work folders, the
commands and the comparison with the service's own answers.

Each language has two blocks in README-section.md:

- ``<lang>-build`` (bash): generate the client from openapi.json, build it and the demo program,
  run the demo. The test runs exactly this text with ``bash -euo pipefail`` in a fresh copy of
  ``tests/clients/<lang>/`` holding openapi.json and cases.json, with the live service in
  ``TRIFOCAL_URL`` and its key in ``TRIFOCAL_API_KEY``.
- ``<lang>-call``: one call of one route, which is a verbatim excerpt of the demo program (between
  its ``README excerpt begin`` and ``README excerpt end`` lines).

The demo prints, as its last line, one JSON object with the typed answer of each case of
cases.json re-serialised by the client's own models; the test compares it with what the service
answers to plain httpx.
"""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import subprocess
import sys
import textwrap
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from tests.marked_blocks import marked_blocks

ROOT = Path(__file__).resolve().parents[2]
HERE = Path(__file__).resolve().parent
SECTION = HERE / "README-section.md"
OPENAPI = ROOT / "openapi.json"
CASES: dict[str, Any] = json.loads((HERE / "cases.json").read_text())

# case name -> route; every case but invalid_* answers 200, those answer 422.
ROUTES = {
    "from_cameras": "/v1/trifocal/from-cameras",
    "check": "/v1/trifocal/check",
    "transfer_lines": "/v1/trifocal/transfer/lines",
    "invalid_from_cameras": "/v1/trifocal/from-cameras",
}

# language -> its demo program, the file the ``<lang>-call`` block is an excerpt of
DEMOS = {
    "python": HERE / "python" / "main.py",
    "typescript": HERE / "ts" / "src" / "main.ts",
    "go": HERE / "go" / "main.go",
    "java": HERE / "java" / "demo" / "src" / "main" / "java" / "dev" / "trifocal" / "demo"
    / "Main.java",
}
HARNESS_DIRS = {"python": "python", "typescript": "ts", "go": "go", "java": "java"}

# Numbers are doubles end to end: a client that parsed them as float32 would be off by ~1e-8.
TOLERANCE = 1e-12

_BLOCK = re.compile(
    r"^<!-- client-example: (?P<name>[\w-]+) -->\n```(?P<lang>\w+)\n(?P<text>.*?)^```$",
    re.S | re.M,
)
_EXCERPT = re.compile(r"^[^\n]*README excerpt begin\n(?P<text>.*?)^[^\n]*README excerpt end",
                      re.S | re.M)


@dataclass(frozen=True)
class Service:
    url: str
    api_key: str


def readme_blocks() -> dict[str, str]:
    """``name -> text`` of every marked code block of README-section.md."""
    return marked_blocks(_BLOCK, SECTION, "text")


def demo_excerpt(language: str) -> str:
    """The lines of the demo program between its README excerpt markers, dedented."""
    found = _EXCERPT.findall(DEMOS[language].read_text())
    assert len(found) == 1, f"{DEMOS[language]} needs exactly one README excerpt"
    return textwrap.dedent(found[0])


def require(*tools: str) -> None:
    """Skip, saying why, when a toolchain binary is not on PATH."""
    missing = [t for t in tools if shutil.which(t) is None]
    if missing:
        pytest.skip(f"toolchain not installed: {', '.join(missing)} not on PATH")


def work_folder(tmp_path: Path, language: str) -> Path:
    """A fresh copy of the language's harness project with openapi.json and cases.json."""
    work = tmp_path / HARNESS_DIRS[language]
    shutil.copytree(HERE / HARNESS_DIRS[language], work,
                    ignore=shutil.ignore_patterns("node_modules", "build", "target"))
    shutil.copy(OPENAPI, work / "openapi.json")
    shutil.copy(HERE / "cases.json", work / "cases.json")
    return work


def run_build_block(language: str, work: Path, service: Service,
                    timeout_s: float = 840) -> dict[str, Any]:
    """Run the README's ``<language>-build`` block in ``work``; the demo's JSON answers."""
    script = readme_blocks()[f"{language}-build"]
    env = dict(os.environ)
    env.update({
        # The dev venv first: its python has httpx and attrs, and openapi-python-client.
        "PATH": os.pathsep.join([str(Path(sys.executable).parent), env.get("PATH", "")]),
        "TRIFOCAL_URL": service.url,
        "TRIFOCAL_API_KEY": service.api_key,
        "npm_config_update_notifier": "false",
        "npm_config_fund": "false",
        "npm_config_audit": "false",
    })
    started = time.monotonic()
    proc = subprocess.run(["bash", "-euo", "pipefail", "-c", script], cwd=work, env=env,
                          capture_output=True, text=True, timeout=timeout_s, check=False)
    took = time.monotonic() - started
    # Shown by pytest -rA or on failure: how long generate + build + run took.
    print(f"{language}: README block ran in {took:.1f} s")
    if proc.returncode != 0:
        pytest.fail(f"{language}-build exited {proc.returncode} after {took:.0f} s\n"
                    f"--- stdout ---\n{proc.stdout[-6000:]}\n--- stderr ---\n{proc.stderr[-6000:]}")
    lines = [line for line in proc.stdout.splitlines() if line.strip()]
    assert lines, f"{language}: the demo printed nothing\n{proc.stderr[-3000:]}"
    try:
        answers: dict[str, Any] = json.loads(lines[-1])
    except json.JSONDecodeError:
        pytest.fail(f"{language}: the demo's last line is not JSON:\n{proc.stdout[-3000:]}")
    return answers


def assert_same(actual: Any, expected: Any, where: str = "$") -> None:
    """Equal JSON, numbers to TOLERANCE; a key whose expected value is null may be absent."""
    if isinstance(expected, bool) or expected is None or isinstance(expected, str):
        assert actual == expected, f"{where}: {actual!r} != {expected!r}"
    elif isinstance(expected, int | float):
        assert isinstance(actual, int | float) and not isinstance(actual, bool), \
            f"{where}: {actual!r} is not a number"
        assert math.isclose(actual, expected, rel_tol=TOLERANCE, abs_tol=TOLERANCE), \
            f"{where}: {actual!r} != {expected!r}"
    elif isinstance(expected, list):
        assert isinstance(actual, list), f"{where}: {actual!r} is not a list"
        assert len(actual) == len(expected), f"{where}: {len(actual)} items, not {len(expected)}"
        for i, (a, e) in enumerate(zip(actual, expected, strict=True)):
            assert_same(a, e, f"{where}[{i}]")
    elif isinstance(expected, dict):
        assert isinstance(actual, dict), f"{where}: {actual!r} is not an object"
        extra = set(actual) - set(expected)
        assert not extra, f"{where}: keys the service did not send: {sorted(extra)}"
        for key, e in expected.items():
            if key not in actual and e is None:
                continue
            assert key in actual, f"{where}: {key!r} is missing"
            assert_same(actual[key], e, f"{where}.{key}")
    else:  # pragma: no cover - JSON has no other types
        raise TypeError(type(expected))
