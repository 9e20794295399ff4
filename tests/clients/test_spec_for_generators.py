"""What the four generators need from openapi.json, checked on the document itself (no build):
each test names the generator behaviour that a document without its property runs into."""

from __future__ import annotations

import json
import re
from typing import Any

import jsonschema
from referencing import Registry, Resource
from referencing.jsonschema import DRAFT202012

from tests.clients.harness import OPENAPI

DOC: dict[str, Any] = json.loads(OPENAPI.read_text())
SCHEMAS: dict[str, Any] = DOC["components"]["schemas"]
OPERATION_IDS = sorted(op["operationId"] for ops in DOC["paths"].values() for op in ops.values())


def _go_name(operation_id: str) -> str:
    """oapi-codegen's ToCamelCase: words split at non-alphanumerics, each capitalised."""
    return "".join(w[:1].upper() + w[1:] for w in re.split(r"[^0-9A-Za-z]+", operation_id) if w)


def test_every_example_validates_against_its_schema() -> None:
    registry = Registry().with_resource("urn:openapi", Resource(DOC, DRAFT202012))
    checked = 0
    for name, schema in SCHEMAS.items():
        validator = jsonschema.Draft202012Validator(
            {"$ref": f"urn:openapi#/components/schemas/{name}"}, registry=registry)
        for example in schema.get("examples", []):
            errors = [e.message for e in validator.iter_errors(example)]
            assert not errors, f"{name}'s example: {errors}"
            checked += 1
    assert checked >= 10


def test_no_schema_has_the_go_name_of_an_operations_response_wrapper() -> None:
    """oapi-codegen names each operation's response wrapper <OperationId>Response; a schema
    of that name would make the Go package fail to compile with default options."""
    wrappers = {_go_name(op) + "Response" for op in OPERATION_IDS}
    assert sorted(wrappers & set(SCHEMAS)) == []


def test_operation_ids_keep_their_word_breaks_in_python() -> None:
    """openapi-python-client keeps only letters, digits and '. _-' of an operationId: with
    'tag:name' the module of trifocal/from-cameras was trifocalfrom_cameras."""
    assert [op for op in OPERATION_IDS if re.search(r"[^0-9A-Za-z._ -]", op)] == []
