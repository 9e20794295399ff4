"""The /viewer route: the page and its assets, their types and headers, nothing else served."""

from __future__ import annotations

import re
import warnings

import pytest

with warnings.catch_warnings():
    warnings.filterwarnings("ignore", message="Using `httpx` with `starlette.testclient`")
    from fastapi.testclient import TestClient

from app.main import create_app
from app.routers.viewer import ASSETS, STATIC
from app.settings import Settings

KEY = "route-key-3c9e"


@pytest.fixture(scope="module")
def client():
    with TestClient(create_app(Settings()), raise_server_exceptions=False) as c:
        yield c


@pytest.fixture(scope="module")
def locked():
    with TestClient(create_app(Settings(api_key=KEY)), raise_server_exceptions=False) as c:
        yield c


def test_the_page_is_html_with_the_security_headers(client: TestClient):
    page = client.get("/viewer")
    assert page.status_code == 200
    assert page.headers["content-type"] == "text/html; charset=utf-8"
    assert page.headers["x-content-type-options"] == "nosniff"
    assert page.headers["x-frame-options"] == "DENY"
    csp = page.headers["content-security-policy"]
    # scripts, styles and API calls from the service only; no inline script, no eval
    for directive in ("default-src 'none'", "script-src 'self'", "connect-src 'self'",
                      "frame-ancestors 'none'"):
        assert directive in csp
    assert "unsafe" not in csp
    assert "<script" in page.text and "server" not in page.headers


@pytest.mark.parametrize(("name", "media_type"), [
    ("viewer.js", "text/javascript; charset=utf-8"), ("api.js", "text/javascript; charset=utf-8"),
    ("draw.js", "text/javascript; charset=utf-8"), ("scene.js", "text/javascript; charset=utf-8"),
    ("views.js", "text/javascript; charset=utf-8"), ("panels.js", "text/javascript; charset=utf-8"),
    ("viewer.css", "text/css; charset=utf-8"),
    ("favicon.svg", "image/svg+xml")])
def test_each_asset_has_its_type(client: TestClient, name: str, media_type: str):
    answer = client.get(f"/viewer/static/{name}")
    assert answer.status_code == 200
    assert answer.headers["content-type"] == media_type
    assert answer.content == (STATIC / name).read_bytes()
    assert answer.headers["x-content-type-options"] == "nosniff"


def test_everything_the_page_loads_is_served():
    html = (STATIC / "index.html").read_text()
    wanted = set(re.findall(r'(?:src|href)="/viewer/static/([^"]+)"', html))
    for script in STATIC.glob("*.js"):
        wanted |= set(re.findall(r'from "\./([^"]+)"', script.read_text()))
    assert wanted and wanted <= set(ASSETS), wanted - set(ASSETS)


@pytest.mark.parametrize("path", [
    "/viewer/static/../../main.py", "/viewer/static/%2e%2e/%2e%2e/main.py",
    "/viewer/static/..%2f..%2fmain.py", "/viewer/static//etc/passwd",
    "/viewer/static/%2fetc%2fpasswd", "/viewer/static/", "/viewer/static/nope.js",
    "/viewer/static/viewer.js/..", "/viewer/static/.%2E/routers/viewer.py"])
def test_nothing_else_is_served(client: TestClient, path: str):
    answer = client.get(path)
    assert answer.status_code == 404
    assert answer.headers["content-type"] == "application/problem+json"
    assert answer.json()["code"] == "not_found"


def test_the_viewer_is_not_in_the_openapi():
    paths = create_app(Settings()).openapi()["paths"]
    assert not [p for p in paths if p.startswith("/viewer")]


def test_with_a_key_the_page_is_public_and_the_api_is_not(locked: TestClient):
    assert locked.get("/viewer").status_code == 200
    assert locked.get("/viewer/static/viewer.js").status_code == 200
    body = {"cameras": [[[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0]],
                        [[1, 0, 0, 1], [0, 1, 0, 1], [0, 0, 1, 0]]]}
    assert locked.post("/v1/fundamental/from-cameras", json=body).status_code == 401
    assert locked.post("/v1/fundamental/from-cameras", json=body,
                       headers={"X-API-Key": KEY}).status_code == 200
    # The public prefix opens the assets, not what a path through it might reach.
    for path in ("/viewer/static/../../v1/fundamental/from-cameras", "/viewerx",
                 "/viewer/staticx"):
        assert locked.post(path, json=body).status_code in (401, 404, 405), path


def test_the_page_writes_text_as_text():
    # What the service answers (a problem's detail, a degeneracy's name) reaches the page as
    # text nodes: no HTML parsing of strings, no eval (the CSP forbids it too).
    for script in STATIC.glob("*.js"):
        code = script.read_text()
        for unsafe in ("innerHTML", "outerHTML", "insertAdjacentHTML", "document.write",
                       "eval(", "new Function"):
            assert unsafe not in code, f"{script.name} uses {unsafe}"
