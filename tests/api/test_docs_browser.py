"""/docs renders in a real headless Chromium with no internet: the page lists the operations.

Chromium comes from Debian's packages (the test installs it when missing, as root); the
Swagger UI assets come from the service itself.
"""

from __future__ import annotations

import subprocess
import tempfile

import pytest

from tests.api.conftest import LiveServer
from tests.browser import chromium

CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                  "--no-first-run", "--disable-background-networking",
                  "--disable-component-update", "--disable-sync"]


class TestDocs:
    """GET /docs in a browser."""

    @pytest.mark.slow
    def test_docs_page_shows_every_operation(self, live: LiveServer):
        with tempfile.TemporaryDirectory() as profile:
            done = subprocess.run(
                [chromium(), *CHROMIUM_FLAGS, f"--user-data-dir={profile}",
                 "--virtual-time-budget=15000", "--dump-dom", live.url + "/docs"],
                capture_output=True, text=True, timeout=120)
        dom = done.stdout
        assert "swagger-ui" in dom, done.stderr[-2000:]
        # Swagger UI renders one block per operation, with its path, once the spec has loaded
        for path in ("/v1/trifocal/check", "/v1/trifocal/from-cameras", "/v1/cameras/analyze",
                     "/v1/epipolar/transfer", "/v1/lines/join", "/healthz"):
            assert f'data-path="{path}"' in dom, f"{path} is not on the rendered /docs page"
        assert "Failed to load API definition" not in dom
