"""Every curl example in README.md runs against the real server and prints what is shown."""

from __future__ import annotations

import importlib.util
import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
spec = importlib.util.spec_from_file_location("readme_examples",
                                              ROOT / "scripts" / "readme_examples.py")
assert spec and spec.loader
readme_examples = importlib.util.module_from_spec(spec)
sys.modules["readme_examples"] = readme_examples  # dataclasses look their module up there
spec.loader.exec_module(readme_examples)

TEXT = (ROOT / "README.md").read_text()
EXAMPLES = readme_examples.examples(TEXT)


@pytest.fixture(scope="module")
def server():
    s = readme_examples.Server()
    yield s
    s.stop()


def test_every_route_has_an_example():
    from app.main import create_app

    paths = set(create_app().openapi()["paths"])
    # the pages of docs/ have their own examples (tests/readme/test_docs_*.py runs them)
    pages = [e for doc in sorted((ROOT / "docs").glob("*.md"))
             for e in readme_examples.examples(doc.read_text())]
    shown = {m for ex in EXAMPLES + pages for m in re.findall(r"127\.0\.0\.1:8000(/[\w/.-]*)",
                                                       ex.command)}
    assert paths - {"/docs", "/openapi.json"} <= shown, sorted(paths - shown)


@pytest.mark.parametrize("example", EXAMPLES, ids=[e.name for e in EXAMPLES])
def test_example_prints_what_the_readme_shows(server, example):
    code, out = readme_examples.run(example, server.address)
    assert code == 0, f"{example.name} failed"
    assert readme_examples.same_output(out, example.output), (
        f"{example.name}: README.md shows another output; run "
        "scripts/readme_examples.py --write and review the diff")


def test_outputs_are_the_same_to_rounding_only():
    shown = '{"distance":1.9724042404289787e-16,"x":[0.01513943157215364,0.0],"n":3}'
    assert readme_examples.same_output(
        '{"distance":1.6653345369377348e-16,"x":[0.015139431572153658,-5.5e-17],"n":3}', shown)
    for other in ('{"distance":1.9724042404289787e-16,"x":[0.01513943157215364,0.0],"n":4}',
                  '{"distance":1.9724042404289787e-16,"x":[0.0151394316,0.0],"n":3}',
                  '{"distance":1.9724042404289787e-16,"y":[0.01513943157215364,0.0],"n":3}',
                  '{"distance":1.9724042404289787e-16,"x":[0.01513943157215364],"n":3}'):
        assert not readme_examples.same_output(other, shown)
