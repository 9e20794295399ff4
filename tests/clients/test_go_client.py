"""oapi-codegen: generate a client package, go vet, go build, run against a live server."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from tests.clients.harness import Service, assert_same, require, run_build_block, work_folder


@pytest.mark.slow
def test_go_client_matches_the_service(
    tmp_path: Path, service: Service, service_answers: dict[str, Any]
) -> None:
    require("go")
    work = work_folder(tmp_path, "go")
    answers = run_build_block("go", work, service)
    assert_same(answers, service_answers)
