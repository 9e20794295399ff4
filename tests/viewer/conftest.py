"""Fixtures for the viewer's browser tests: Playwright driving Debian's headless Chromium.

Playwright comes from PyPI at the version pinned in requirements-dev.lock (installed here
when missing); its own browser download is never used: it launches /usr/bin/chromium, which
tests/api/test_docs_browser.py installs from Debian's packages when missing.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from tests.api.conftest import LiveServer, start_live_server, stop_live_server
from tests.browser import chromium

ROOT = Path(__file__).resolve().parents[2]
# A screenshot of each state the tests reach, to look at; not committed (.gitignore).
SCREENSHOTS = Path(os.environ.get("VIEWER_SCREENSHOTS", ROOT / "build" / "viewer-screenshots"))
API_KEY = "viewer-key-81d2"


def _pinned(names: tuple[str, ...]) -> str:
    """The requirement blocks (name==version and hashes) of ``names`` in the dev lock."""
    text = (ROOT / "requirements-dev.lock").read_text()
    blocks = re.findall(r"^([a-z0-9_.-]+==\S+ \\\n(?:    --hash=\S+(?: \\)?\n)+)", text, re.M)
    chosen = [b for b in blocks if b.split("==")[0] in names]
    assert len(chosen) == len(names), f"{names} are not all pinned in requirements-dev.lock"
    return "".join(chosen)


def _sync_playwright() -> Any:
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        with tempfile.NamedTemporaryFile("w", suffix=".txt") as pins:
            pins.write(_pinned(("playwright", "greenlet")))
            pins.flush()
            subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps",
                            "--require-hashes", "-r", pins.name], check=True, timeout=600)
        from playwright.sync_api import sync_playwright
    return sync_playwright


@pytest.fixture(scope="session")
def browser() -> Iterator[Any]:
    executable = chromium()
    with _sync_playwright()() as playwright:
        launched = playwright.chromium.launch(
            executable_path=executable,
            args=["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update",
                  "--disable-sync"])
        yield launched
        launched.close()


@pytest.fixture(scope="session")
def server() -> Iterator[LiveServer]:
    live = start_live_server({})
    yield live
    stop_live_server(live)


@pytest.fixture(scope="session")
def locked_server() -> Iterator[LiveServer]:
    live = start_live_server({"TRIFOCAL_API_KEY": API_KEY})
    yield live
    stop_live_server(live)


@pytest.fixture(scope="session")
def screenshots() -> Path:
    SCREENSHOTS.mkdir(parents=True, exist_ok=True)
    return SCREENSHOTS
