"""The wire contract as a checker: every response against the component schemas of the
committed openapi.json (jsonschema, draft 2020-12), and docs/conventions.md §3's promises.

``checked(path, response)`` asserts: the status is 200 or 422 (never a 5xx, and never
another refusal for a well-formed body); no NaN or Infinity in the body; the body valid
against the OpenAPI's schema for that status and media type; a 422 is a problem whose code
is one of the documented geometric reasons. It returns the parsed body.
"""

from __future__ import annotations

import json
from functools import cache, lru_cache
from typing import Any

from jsonschema import Draft202012Validator
from referencing import Registry, Resource
from referencing.jsonschema import DRAFT202012

from tests.reliability.servers import ROOT
from tests.reliability.st_hooks import GEOMETRIC_CODES, PROBLEM_TYPE_BASE

OPENAPI = ROOT / "openapi.json"
URI = "urn:trifocal:openapi"


@lru_cache(maxsize=1)
def openapi() -> dict[str, Any]:
    doc: dict[str, Any] = json.loads(OPENAPI.read_text())
    return doc


@lru_cache(maxsize=1)
def _registry() -> Registry:
    resource = Resource.from_contents(openapi(), default_specification=DRAFT202012)
    return Registry().with_resource(URI, resource)


@cache
def validator(path: str, status: int, media_type: str) -> Draft202012Validator:
    """The validator of the response ``status`` of ``POST path`` (or GET for /healthz)."""
    operations = openapi()["paths"][path]
    operation = operations.get("post") or operations["get"]
    schema = operation["responses"][str(status)]["content"][media_type]["schema"]
    ref = schema["$ref"]  # "#/components/schemas/X"
    return Draft202012Validator({"$ref": URI + ref}, registry=_registry())


def _refuse(name: str) -> Any:
    raise AssertionError(f"{name} in a response body")


def parse_finite(text: str | bytes) -> Any:
    """JSON with NaN, Infinity and -Infinity refused."""
    return json.loads(text, parse_constant=_refuse)


def checked(path: str, response: Any, *, allow: frozenset[str] = frozenset()) -> Any:
    """The parsed body of ``response`` to ``path``, after every contract check.

    ``allow``: non-geometric 422 codes acceptable for this request (e.g. ``invalid_input``
    for parallel batches of different lengths).
    """
    status = response.status_code
    assert status in (200, 422), f"{path}: status {status}: {response.text[:500]}"
    media_type = response.headers["content-type"]
    body = parse_finite(response.content)
    errors = sorted(validator(path, status, media_type).iter_errors(body), key=str)
    assert not errors, f"{path}: {status} body off its schema: {errors[0]}\n{response.text[:500]}"
    if status == 422:
        assert media_type == "application/problem+json"
        assert body["type"] == PROBLEM_TYPE_BASE + body["code"] and body["status"] == 422
        assert body["code"] in GEOMETRIC_CODES | allow, (
            f"{path}: schema-valid input refused as {body['code']!r}: {body['detail']}")
    else:
        assert media_type == "application/json"
    return body
