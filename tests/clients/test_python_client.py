"""openapi-python-client: generate from openapi.json, import the package, call a live server."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from tests.clients.harness import Service, assert_same, run_build_block, work_folder


@pytest.mark.slow
def test_python_client_matches_the_service(
    tmp_path: Path, service: Service, service_answers: dict[str, Any]
) -> None:
    work = work_folder(tmp_path, "python")
    answers = run_build_block("python", work, service)
    assert_same(answers, service_answers)
