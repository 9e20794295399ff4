"""The request example of every POST route, read from the OpenAPI (what /docs shows)."""

from __future__ import annotations

from typing import Any

from app.main import create_app
from app.settings import Settings


def _examples() -> dict[str, dict[str, Any]]:
    schema = create_app(Settings()).openapi()
    components = schema["components"]["schemas"]
    out: dict[str, dict[str, Any]] = {}
    for path, operations in schema["paths"].items():
        if "post" in operations:
            ref = operations["post"]["requestBody"]["content"]["application/json"]["schema"]
            out[path] = components[ref["$ref"].rsplit("/", 1)[1]]["examples"][0]
    return out


# path -> example body, for every POST route
EXAMPLES = _examples()
GEOMETRY_PATHS = sorted(p for p in EXAMPLES if not p.startswith("/v1/_baseline/"))
BASELINE_PATHS = sorted(p for p in EXAMPLES if p.startswith("/v1/_baseline/"))
