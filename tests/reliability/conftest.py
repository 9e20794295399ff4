"""Shared pieces of the reliability tests: a clean environment and the app's settings."""

from __future__ import annotations

import os

import pytest


@pytest.fixture(autouse=True)
def _no_trifocal_env(monkeypatch: pytest.MonkeyPatch) -> None:
    """In-process apps and the servers these tests start take only the settings given."""
    for name in list(os.environ):
        if name.startswith("TRIFOCAL_"):
            monkeypatch.delenv(name)
