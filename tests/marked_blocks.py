"""The marked code blocks of a markdown file (``<!-- kind: name -->`` then a fenced block),
read by the tests that run them (tests/clients, tests/docker)."""

from __future__ import annotations

import re
from pathlib import Path


def marked_blocks(pattern: re.Pattern[str], path: Path, text: str) -> dict[str, str]:
    """``name -> group text`` of every match of ``pattern`` (groups ``name`` and ``text``)
    in ``path``; a name used twice fails."""
    found: dict[str, str] = {}
    for m in pattern.finditer(path.read_text()):
        assert m["name"] not in found, f"{path.name}: two blocks named {m['name']}"
        found[m["name"]] = m[text]
    return found
