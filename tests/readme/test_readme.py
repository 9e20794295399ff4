"""Every example of README.md and docs/*.md runs against the real server and prints what is
shown; every route has one; the README stays a page, its links lead somewhere."""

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

DOCUMENTS = readme_examples.documents()
EXAMPLES = [ex for path in DOCUMENTS for ex in readme_examples.examples(path.read_text())]
README = (ROOT / "README.md").read_text()


@pytest.fixture(scope="module")
def server():
    s = readme_examples.Server()
    yield s
    s.stop()


def test_the_documents_are_the_readme_and_docs():
    names = [p.relative_to(ROOT).as_posix() for p in DOCUMENTS]
    assert names[0] == "README.md"
    assert {"docs/api.md", "docs/conventions.md", "docs/operations.md"} <= set(names)
    assert len({ex.name for ex in EXAMPLES}) == len(EXAMPLES), "two examples share a name"


def test_readme_is_a_page_with_a_few_examples():
    # one per first-hour task: cameras to a tensor, its check, a transfer, a batch in .npy,
    # and an estimate from matches (inline, and from a file); the rest is in docs/
    assert len(README.splitlines()) <= 200
    assert len(readme_examples.examples(README)) == 6
    for command in ("./scripts/serve", "./scripts/test"):
        assert f"\n{command} " in README, command


def test_examples_say_which_python_has_numpy():
    """A reader's python3 is the system's, without numpy: an example that needs numpy runs
    the project's .venv/bin/python (the examples run with the caller's PATH, unchanged)."""
    for ex in EXAMPLES:
        for call in re.findall(r"(\S+) -c '([^']*)'", ex.command):
            if "numpy" in call[1]:
                assert call[0] == ".venv/bin/python", f"{ex.name}: {call[0]} -c ... numpy"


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
