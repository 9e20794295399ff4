"""GET /viewer: a page to look at the geometry of three views, served with its own assets.

The page (app/viewer/static/) is plain ES modules and SVG: no build step, no CDN, nothing
fetched from outside the service. It computes nothing of the geometry itself; it calls the
service's routes, with the API key typed into the page when the service has one. The page
and its assets are public (they hold no data), like /docs; they are not in the OpenAPI.
"""

from __future__ import annotations

from pathlib import Path

from fastapi import APIRouter, HTTPException
from starlette.responses import Response

STATIC = Path(__file__).resolve().parents[1] / "viewer" / "static"
ASSETS_PREFIX = "/viewer/static/"

_TYPES = {
    ".html": "text/html; charset=utf-8",
    ".js": "text/javascript; charset=utf-8",
    ".css": "text/css; charset=utf-8",
    ".svg": "image/svg+xml",
}
# Everything the page may load comes from the service: scripts, styles, API calls alike.
_HEADERS = {
    "Content-Security-Policy": (
        "default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self' data:; "
        "connect-src 'self'; base-uri 'none'; form-action 'none'; frame-ancestors 'none'"
    ),
    "X-Frame-Options": "DENY",
    "Referrer-Policy": "no-referrer",
    "Cache-Control": "no-cache",
}
# The files are listed once, at import: a request names one of them or gets a 404, so no
# path (``..``, an absolute path, an encoded slash) can reach anything else.
ASSETS = {p.name: p for p in STATIC.iterdir() if p.is_file() and p.suffix in _TYPES}

router = APIRouter(include_in_schema=False)


def _file(name: str) -> Response:
    path = ASSETS.get(name)
    if path is None:
        raise HTTPException(status_code=404)
    return Response(path.read_bytes(), media_type=_TYPES[path.suffix], headers=_HEADERS)


@router.get("/viewer")
def viewer_page() -> Response:
    return _file("index.html")


@router.get(ASSETS_PREFIX + "{name:path}")
def viewer_asset(name: str) -> Response:
    return _file(name)
