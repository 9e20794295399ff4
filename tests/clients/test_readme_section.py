"""The generated-client examples of docs/clients.md are the ones the client tests run.

The tests run each ``<lang>-build`` block of README-section.md as it is written (harness.py), and
each ``<lang>-call`` block must be, verbatim, the excerpt of the demo program the build runs.
"""

from __future__ import annotations

import re

import pytest

from tests.clients.harness import DEMOS, HERE, ROOT, SECTION, demo_excerpt, readme_blocks

LANGUAGES = sorted(DEMOS)
TEST_MODULES = {"python": "test_python_client.py", "typescript": "test_typescript_client.py",
                "go": "test_go_client.py", "java": "test_java_client.py"}


def test_each_language_has_a_build_and_a_call_block() -> None:
    names = set(readme_blocks())
    expected = {f"{lang}-{kind}" for lang in LANGUAGES for kind in ("build", "call")}
    assert names == expected


@pytest.mark.parametrize("language", LANGUAGES)
def test_call_block_is_the_demo_programs_excerpt(language: str) -> None:
    assert readme_blocks()[f"{language}-call"] == demo_excerpt(language), (
        f"README-section.md's {language}-call block differs from the excerpt of "
        f"{DEMOS[language].relative_to(ROOT)}: change both"
    )


@pytest.mark.parametrize("language", LANGUAGES)
def test_the_client_test_runs_the_build_block(language: str) -> None:
    source = (HERE / TEST_MODULES[language]).read_text()
    assert re.search(rf'run_build_block\(\s*"{language}"', source), TEST_MODULES[language]


def test_docs_carry_the_section_verbatim() -> None:
    docs = (ROOT / "docs" / "clients.md").read_text()
    assert SECTION.read_text() in docs, (
        "docs/clients.md's generated-clients section differs from "
        "tests/clients/README-section.md, whose blocks the client tests run: edit that file "
        "and paste it again"
    )
