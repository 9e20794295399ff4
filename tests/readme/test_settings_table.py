"""Every setting of app/settings.py has its row in the README's table of TRIFOCAL_* variables,
and every row of that table is a setting."""

from __future__ import annotations

import re
from pathlib import Path

from app.settings import Settings

README = (Path(__file__).resolve().parents[2] / "README.md").read_text()


def test_every_setting_has_a_readme_row_and_every_row_a_setting() -> None:
    rows = set(re.findall(r"^\| `TRIFOCAL_([A-Z_]+)` \|", README, re.M))
    fields = {name.upper() for name in Settings.model_fields}
    assert fields - rows == set(), "settings missing from the README's table"
    assert rows - fields == set(), "README rows that are no setting"
