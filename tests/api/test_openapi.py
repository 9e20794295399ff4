"""The committed openapi.json is what the app serves, and a valid OpenAPI 3.1 document."""

from __future__ import annotations

import inspect
import json
from pathlib import Path
from typing import Any

from fastapi.testclient import TestClient
from openapi_spec_validator import validate

from app.openapi_dump import openapi_text
from tests.api.conftest import ROOT

COMMITTED = ROOT / "openapi.json"


def committed() -> dict[str, Any]:
    doc: dict[str, Any] = json.loads(COMMITTED.read_text(encoding="utf-8"))
    return doc


def _walk(node: Any, path: str = "") -> Any:
    yield path, node
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _walk(v, f"{path}/{k}")
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _walk(v, f"{path}/{i}")


class TestOpenapi:
    """GET /openapi.json, as committed in openapi.json."""

    def test_committed_openapi_is_what_the_app_serves(self, client: TestClient) -> None:
        assert COMMITTED.read_text(encoding="utf-8") == openapi_text(), (
            "openapi.json differs from create_app().openapi(): run scripts/gen_openapi and commit "
            "openapi.json"
        )
        assert client.get("/openapi.json").json() == committed(), (
            "/openapi.json differs from the committed file: run scripts/gen_openapi"
        )

    def test_openapi_is_valid(self) -> None:
        validate(committed())

    def test_openapi_does_not_depend_on_settings(self, make_client: Any) -> None:
        locked = make_client(api_key="k", cors_origins=["https://a.example"], max_batch_items=5)
        assert locked.get("/openapi.json").json() == committed()

    def test_every_number_is_a_double_and_arrays_are_not_tuples(self) -> None:
        for where, node in _walk(committed()["components"]):
            if isinstance(node, dict) and node.get("type") == "number":
                assert node.get("format") == "double", where
            assert not (isinstance(node, dict) and "prefixItems" in node), where

    def test_every_object_is_a_named_component(self) -> None:
        for name, schema in committed()["components"]["schemas"].items():
            for where, node in _walk(schema.get("properties", {}), name):
                if isinstance(node, dict) and node.get("type") == "object":
                    # Only maps are inline objects: of numbers (condition numbers), or of fixed-size
                    # arrays of numbers keyed by view pair (decompose's epipoles and F's), which
                    # every generator types as a map of lists of doubles.
                    values = node.get("additionalProperties", {})
                    while values.get("type") == "array":
                        assert {"minItems", "maxItems"} <= set(values), where
                        values = values["items"]
                    assert values == {"type": "number", "format": "double"}, where

    def test_operation_ids_and_problem_responses(self) -> None:
        doc = committed()
        ids = []
        for path, operations in doc["paths"].items():
            for method, op in operations.items():
                tag = op["tags"][0]
                ids.append(op["operationId"])
                assert op["operationId"].startswith(f"{tag}_"), (method, path)
                codes = set(op["responses"]) - {"200"}
                want = {"500"} if path == "/healthz" else {"400", "401", "408", "413", "415", "422",
                                                           "500", "503"}
                assert codes == want, path
                for code in codes:
                    content = op["responses"][code]["content"]
                    assert list(content) == ["application/problem+json"], (path, code)
                    assert content["application/problem+json"]["schema"] == {
                        "$ref": "#/components/schemas/Problem"}
                if path == "/healthz":
                    assert op["security"] == []
                else:
                    assert "security" not in op  # the document's top-level optional key applies
        assert doc["security"] == [{"bearerAuth": []}, {"apiKeyHeader": []}, {}]
        assert len(ids) == len(set(ids))
        assert {"trifocal_check", "cameras_analyze", "health_healthz", "trifocal_check_batch",
                "epipolar_transfer"} <= set(ids)

    def test_request_models_carry_examples_and_descriptions(self) -> None:
        schemas = committed()["components"]["schemas"]
        for name, schema in schemas.items():
            if name.endswith("Request"):
                assert schema.get("examples"), name
                assert schema.get("additionalProperties") is False, name
            for prop, field in schema.get("properties", {}).items():
                if "$ref" not in field:
                    assert field.get("description"), f"{name}.{prop}"

    def test_batch_caps_are_in_the_schema(self) -> None:
        schemas = committed()["components"]["schemas"]
        for name, prop in [("TensorCheckBatchRequest", "tensors"),
                           ("LineTransferRequest", "lines_j"),
                           ("LineTransferRequest", "lines_k"), ("PointTransferRequest", "points_i"),
                           ("EpipolarTransferRequest", "points_2")]:
            assert schemas[name]["properties"][prop]["maxItems"] == 100_000

    def test_nullable_transfer_items(self) -> None:
        item = committed()["components"]["schemas"]["LineTransferResponse"]["properties"]["lines_i"]
        assert {"type": "null"} in item["items"]["anyOf"]

    def test_docs_default_tolerance_is_the_cores(self) -> None:
        from api_schemas import DEFAULT_TOLERANCE
        from app.geometry.constraints import DEFAULT_TOLERANCE as CORE

        assert DEFAULT_TOLERANCE == CORE
        schemas = committed()["components"]["schemas"]
        for name in ("TensorCheckRequest", "TensorCheckBatchRequest"):
            assert schemas[name]["properties"]["tolerance"]["default"] == CORE
        batch = committed()["paths"]["/v1/trifocal/check/batch"]["post"]["parameters"]
        assert {p["name"]: p["schema"].get("default") for p in batch}["tolerance"] == CORE

    def test_docs_compatible_tolerance_is_the_cores(self) -> None:
        from app.geometry.estimation import fundamental_compatible

        wire = committed()["components"]["schemas"]["CompatibleRequest"]
        core = inspect.signature(fundamental_compatible).parameters["tolerance"].default
        assert wire["properties"]["tolerance"]["default"] == core

    def test_gen_openapi_writes_the_committed_text(self, tmp_path: Path) -> None:
        import subprocess

        out = tmp_path / "openapi.json"
        subprocess.run([str(ROOT / "scripts" / "gen_openapi"), str(out)], check=True,
                       capture_output=True)
        assert out.read_text(encoding="utf-8") == COMMITTED.read_text(encoding="utf-8")

    def test_every_operation_has_a_distinct_summary_that_says_what_it_computes(self) -> None:
        """/docs lists operations by summary: FastAPI's default is the function name in title case
        ("From Cameras" twice, "Check", "Transfer"), which says nothing of what is computed."""
        summaries: dict[str, str] = {}
        for path, operations in committed()["paths"].items():
            for method, operation in operations.items():
                where = f"{method.upper()} {path}"
                summary = operation.get("summary", "")
                bare = " ".join(w.capitalize() for w in operation["operationId"].split("_")[1:])
                assert summary and summary != bare, f"{where} has the bare summary {summary!r}"
                assert len(summary.split()) >= 4, f"{where}: {summary!r} is too short to say much"
                assert summary not in summaries, f"{where} and {summaries[summary]}: {summary!r}"
                summaries[summary] = where
