"""Schemathesis over every operation of the committed openapi.json, with every check.

Two runs, both configured by tests/reliability/schemathesis.toml (seeded, every check on,
positive and negative data, the three checks of st_hooks.py added):

* in process, through the ASGI app: the examples, coverage and fuzzing phases of each
  operation, as one pytest test per operation;
* the CLI, ``schemathesis run``, against a live ``python -m app`` on loopback, with a small
  bound (scripts/fuzz runs the long version and records it in RELIABILITY.md).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
import schemathesis
from schemathesis.config import SchemathesisConfig

from app.main import create_app
from app.settings import Settings
from tests.reliability.servers import ROOT, running_service

CONFIG_FILE = ROOT / "tests" / "reliability" / "schemathesis.toml"
OPENAPI = ROOT / "openapi.json"
# every operation of the committed document (the benchmark's echo routes are not in it)
OPERATIONS = sum(len(ops) for ops in json.loads(OPENAPI.read_text())["paths"].values())

# Settings given in full, so that no TRIFOCAL_* variable of the machine changes the run.
SETTINGS = Settings(api_key=None, cors_origins=[], request_timeout_s=30.0)

config = SchemathesisConfig.from_path(str(CONFIG_FILE))
schema = schemathesis.openapi.from_dict(json.loads(OPENAPI.read_text()), config=config)
schema.app = create_app(SETTINGS)


class TestEveryOperationInProcess:
    @schema.parametrize()
    def test_every_operation_in_process(self, case: Any) -> None:
        case.call_and_validate()


class TestEveryCheckIsOn:
    def test_every_check_is_on(self) -> None:
        """All of ``--checks all``, and ours, run on every response."""
        from schemathesis.checks import CHECKS, load_all_checks

        load_all_checks()
        names = set(CHECKS.get_all_names())
        ours = {"finite_json_only", "problem_is_consistent", "refusals_of_valid_data_are_geometric"}
        assert ours <= names
        checks = schema.config.checks_config_for(operation=None, phase=None)
        for name in names:
            assert checks.get_by_name(name=name).enabled, name


def st_run(url: str, report: Path, *extra: str, timeout: float = 600) -> dict[str, Any]:
    """``schemathesis run`` of openapi.json against ``url``; the JSON report as a dict."""
    command = [
        str(Path(sys.executable).with_name("schemathesis")), "--config-file", str(CONFIG_FILE),
        "run", str(OPENAPI), "--url", url, "--checks", "all",
        "--report", "json", "--report-json-path", str(report), *extra,
    ]
    done = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=timeout)
    assert report.exists(), done.stdout[-3000:] + done.stderr[-3000:]
    out: dict[str, Any] = json.loads(report.read_text())
    out["stdout"] = done.stdout
    out["returncode"] = done.returncode
    return out


class TestCliAgainstALiveServer:
    def test_cli_against_a_live_server(self, tmp_path: Path) -> None:
        with running_service(workers=1) as service:
            result = st_run(service.url, tmp_path / "st.json", "--max-examples", "10")
        summary = result["stdout"][-4000:]
        assert result["returncode"] == 0, summary
        operations = result["operations"]
        assert operations["tested"] == operations["total"] == OPERATIONS, summary
        assert result["test_cases"]["with_failures"] == 0, summary
        assert result["test_cases"]["errored"] == 0, summary
        assert result["errors"] == [], summary
        assert result["test_cases"]["generated"] > OPERATIONS * 10


@pytest.mark.parametrize(("check", "status", "media_type", "body"), [
    # What each hook check is for, fed to it directly.
    ("finite_json_only", 200, "application/json", b'{"x": NaN}'),
    ("finite_json_only", 200, "application/json", b'{"x": [1, -Infinity]}'),
    ("problem_is_consistent", 422, "application/json", b'{"code": "zero_vector"}'),
    ("problem_is_consistent", 422, "application/problem+json",
     b'{"type": "https://trifocal.dev/problems/x", "title": "t", "status": 400, '
     b'"detail": "d", "code": "x"}'),
    ("problem_is_consistent", 500, "application/problem+json",
     b'{"detail": "Traceback (most recent call last)"}'),
    ("problem_is_consistent", 200, "application/json", b'{"where": "/work/main/app/x.py"}'),
])
class TestHookChecksCatchWhatTheyAreFor:
    def test_hook_checks_catch_what_they_are_for(self, check: str, status: int, media_type: str,
                                                 body: bytes) -> None:
        from tests.reliability import st_hooks

        class FakeResponse:
            status_code = status
            headers = {"content-type": [media_type]}
            content = body

        with pytest.raises(AssertionError):
            getattr(st_hooks, check)(None, FakeResponse(), None)
