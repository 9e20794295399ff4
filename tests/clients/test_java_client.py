"""openapi-generator (java, native): generate, build with Maven, call a live server over HTTP/1.1.

The second test is the JDK's default HttpClient (HTTP/2 preferred), which sends
``Upgrade: h2c`` with a POST on http://: llhttp alone would drop the body; the service's
protocol (app/runtime/protocol.py) hides the header from it.
"""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path
from typing import Any

import pytest

from tests.clients.harness import Service, assert_same, require, run_build_block, work_folder


@pytest.fixture(scope="module")
def java_build(
    tmp_path_factory: pytest.TempPathFactory, service: Service
) -> tuple[Path, dict[str, Any]]:
    """The README's java-build block run once: the work folder and the demo's answers."""
    require("java", "mvn")
    work = work_folder(tmp_path_factory.mktemp("java"), "java")
    return work, run_build_block("java", work, service)


@pytest.mark.slow
def test_java_client_matches_the_service(
    java_build: tuple[Path, dict[str, Any]], service_answers: dict[str, Any]
) -> None:
    _, answers = java_build
    assert_same(answers, service_answers)


@pytest.mark.slow
def test_java_default_http_version_client_gets_its_answer(
    java_build: tuple[Path, dict[str, Any]], service: Service, service_answers: dict[str, Any]
) -> None:
    work, _ = java_build
    env = {**os.environ, "TRIFOCAL_URL": service.url, "TRIFOCAL_API_KEY": service.api_key}
    proc = subprocess.run(
        ["java", "-jar", "demo/target/trifocal-demo.jar", "--default-http-version"],
        cwd=work, env=env, capture_output=True, text=True, timeout=120, check=True,
    )
    answer = json.loads(proc.stdout.splitlines()[-1])
    assert "error" not in answer, answer["error"]
    assert_same(answer["check"], service_answers["check"])

