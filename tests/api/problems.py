"""The shape every error response has: RFC 9457 problem+json with a stable code."""

from __future__ import annotations

from typing import Any


def problem(r: Any, status: int, code: str | None = None) -> dict[str, Any]:
    assert r.status_code == status, r.text
    assert r.headers["content-type"] == "application/problem+json"
    body: dict[str, Any] = r.json()
    assert body["status"] == status
    assert {"type", "title", "status", "detail", "code"} <= set(body)
    assert body["type"] == "https://trifocal.dev/problems/" + body["code"]
    if code is not None:
        assert body["code"] == code
    return body
