"""The examples of docs/estimation.md run against the real server and print what is shown, by
the machinery of the README's examples (scripts/readme_examples.py)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
spec = importlib.util.spec_from_file_location("readme_examples",
                                              ROOT / "scripts" / "readme_examples.py")
assert spec and spec.loader
readme_examples = sys.modules.get("readme_examples") or importlib.util.module_from_spec(spec)
if "readme_examples" not in sys.modules:
    sys.modules["readme_examples"] = readme_examples
    spec.loader.exec_module(readme_examples)

DOC = ROOT / "docs" / "estimation.md"
EXAMPLES = readme_examples.examples(DOC.read_text())


@pytest.fixture(scope="module")
def server():
    s = readme_examples.Server()
    yield s
    s.stop()


def test_the_estimation_routes_have_examples_here():
    shown = " ".join(ex.command for ex in EXAMPLES)
    for path in ("/v1/trifocal/estimate", "/v1/fundamental/compatible"):
        assert f"127.0.0.1:8000{path}" in shown


@pytest.mark.parametrize("example", EXAMPLES, ids=[e.name for e in EXAMPLES])
def test_example_prints_what_the_page_shows(server, example):
    code, out = readme_examples.run(example, server.address)
    assert code == 0, f"{example.name} failed"
    assert readme_examples.same_output(out, example.output), (
        f"{example.name}: docs/estimation.md shows another output")
