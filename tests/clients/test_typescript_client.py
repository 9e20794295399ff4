"""openapi-typescript + openapi-fetch: generate the types, tsc --strict, run with Node."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from tests.clients.harness import Service, assert_same, require, run_build_block, work_folder


@pytest.mark.slow
def test_typescript_client_matches_the_service(
    tmp_path: Path, service: Service, service_answers: dict[str, Any]
) -> None:
    require("node", "npm", "npx")
    work = work_folder(tmp_path, "typescript")
    answers = run_build_block("typescript", work, service)
    assert_same(answers, service_answers)
