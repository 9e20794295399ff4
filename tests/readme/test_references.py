"""The repository stands on its own: no tracked file refers to a document it does not hold
(the "SPEC" the conventions used to be cited from lives outside the repository: the
conventions are docs/conventions.md), and every relative link of the Markdown files leads to
a file that exists."""

from __future__ import annotations

import re
import subprocess
from functools import cache
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
# Markdown links [text](target), not images' or absolute URLs
LINK = re.compile(r"(?<!!)\[[^\]\n]*\]\(([^)\s]+)\)")
MENTION = re.compile(r"(?<![\w/.-])([\w./-]*[\w-]\.md)\b")


@cache
def tracked() -> tuple[Path, ...]:
    """The repository's tracked files (the working tree's files outside .git and .venv when
    this is not a git checkout)."""
    try:
        out = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True,
                             check=True, timeout=60).stdout
        paths = [ROOT / p for p in out.decode().split("\0") if p]
    except (OSError, subprocess.CalledProcessError):
        skip = {".git", ".venv", "node_modules"}
        paths = [p for p in ROOT.rglob("*")
                 if p.is_file() and not skip & set(p.relative_to(ROOT).parts)]
    return tuple(p for p in paths if p.is_file())


def text_of(path: Path) -> str | None:
    try:
        return path.read_text(encoding="utf-8")
    except (UnicodeDecodeError, OSError):
        return None


def test_no_file_refers_to_a_spec_outside_the_repository() -> None:
    found = []
    for path in tracked():
        text = text_of(path)
        if text is None or path == Path(__file__):
            continue
        for n, line in enumerate(text.splitlines(), 1):
            if re.search(r"\bSPEC\b", line):
                found.append(f"{path.relative_to(ROOT)}:{n}: {line.strip()[:80]}")
    assert found == [], "refer to docs/conventions.md instead:\n" + "\n".join(found)


def test_every_markdown_file_named_exists() -> None:
    names = {p.name for p in tracked()}
    missing = []
    for path in tracked():
        text = text_of(path)
        if text is None or path == Path(__file__):
            continue
        for mention in set(MENTION.findall(text)):
            candidates = (ROOT / mention, path.parent / mention)
            if not any(c.is_file() for c in candidates) and Path(mention).name not in names:
                missing.append(f"{path.relative_to(ROOT)} names {mention}")
    assert missing == [], "\n".join(sorted(missing))


@pytest.mark.parametrize("document", [p for p in tracked() if p.suffix == ".md"],
                         ids=lambda p: p.relative_to(ROOT).as_posix())
def test_relative_links_lead_to_files(document: Path) -> None:
    broken = []
    for target in LINK.findall(document.read_text(encoding="utf-8")):
        if re.match(r"[a-z]+:", target) or target.startswith("#"):
            continue                     # https:, mailto:, anchors in the same page
        if not (document.parent / target.split("#")[0]).exists():
            broken.append(target)
    assert broken == [], f"{document.relative_to(ROOT)} links to missing files: {broken}"


def test_the_checks_catch_what_they_are_for(tmp_path: Path) -> None:
    assert re.search(r"\bSPEC\b", "Conventions (SPEC §1)")
    assert not re.search(r"\bSPEC\b", "SPECIAL = 1; _NORM_SPEC = {}")
    assert MENTION.findall("see SPEC.md and docs/api.md, not x.mdx") == ["SPEC.md", "docs/api.md"]
    assert LINK.findall("[a](docs/a.md) ![img](b.png) [c](https://x.org)") == [
        "docs/a.md", "https://x.org"]
