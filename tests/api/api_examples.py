"""The request example of every POST route, read from the OpenAPI (what /docs shows)."""

from __future__ import annotations

from typing import Any

from app.main import create_app
from app.routers.baseline import ECHOES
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


# path -> example body, for every POST route of the OpenAPI
EXAMPLES = _examples()
GEOMETRY_PATHS = sorted(EXAMPLES)
# the benchmark's echo routes (not in the OpenAPI), with the example of the route each echoes
BASELINE_EXAMPLES = {echo: EXAMPLES[route] for echo, route in sorted(ECHOES.items())}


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
