"""Every setting of app/settings.py has its row in docs/operations.md's table of TRIFOCAL_*
variables, and every row of that table is a setting."""

from __future__ import annotations

import re
from pathlib import Path

from app.settings import Settings

OPERATIONS = (Path(__file__).resolve().parents[2] / "docs" / "operations.md").read_text()


def test_every_setting_has_a_row_and_every_row_a_setting() -> None:
    rows = set(re.findall(r"^\| `TRIFOCAL_([A-Z_]+)` \|", OPERATIONS, re.M))
    fields = {name.upper() for name in Settings.model_fields}
    assert fields - rows == set(), "settings missing from docs/operations.md's table"
    assert rows - fields == set(), "docs/operations.md rows that are no setting"
