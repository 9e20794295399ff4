"""Content negotiation of the batch routes: what a body is, and what answer a client asks for.

A batch route reads JSON (``application/json`` and ``application/*+json``, as FastAPI does)
and ``application/x-npy`` (numpy's own format, for bulk clients: app/routers/_npy.py), and
answers in either.
"""

from __future__ import annotations

from fastapi import Request

NPY = "application/x-npy"


def media_type(value: str | None) -> str:
    """The media type of a Content-Type or Accept entry, lower case, without parameters."""
    return (value or "").split(";")[0].strip().lower()


def is_json(media: str) -> bool:
    """What FastAPI parses as JSON: application/json and application/*+json."""
    return media == "application/json" or (media.startswith("application/")
                                           and media.endswith("+json"))


def _quality(part: str) -> float:
    """The q of one Accept entry (1 when absent or unreadable)."""
    for param in part.split(";")[1:]:
        name, _, value = param.partition("=")
        if name.strip().lower() == "q":
            try:
                return float(value.strip())
            except ValueError:
                return 1.0
    return 1.0


def wants_npy(request: Request) -> bool:
    """Whether Accept asks for .npy: listed with q > 0 and above application/json's q
    (wildcards never outrank the type named). Naming both at the same q is JSON: the clients
    generated from the OpenAPI (openapi-generator's Java client) list every type a route
    produces, and read the answer as JSON."""
    npy = json = 0.0
    for part in request.headers.get("accept", "").split(","):
        media = media_type(part)
        if media == NPY:
            npy = max(npy, _quality(part))
        elif media == "application/json":
            json = max(json, _quality(part))
    return npy > 0 and npy > json
