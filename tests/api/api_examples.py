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


def body_numbers(x: Any) -> list[float]:
    """Every number of a JSON body or answer, in order: booleans and nulls are not numbers,
    and the scalar options ``view`` and ``tolerance`` are not data."""
    if isinstance(x, bool) or x is None:
        return []
    if isinstance(x, int | float):
        return [float(x)]
    if isinstance(x, list):
        return [n for v in x for n in body_numbers(v)]
    if isinstance(x, dict):
        return [n for k, v in x.items() if k not in ("view", "tolerance")
                for n in body_numbers(v)]
    return []
