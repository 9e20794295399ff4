"""Shared building blocks of the wire schemas (docs/conventions.md §1 conventions).

Every number is a finite IEEE double (``format: double``); every fixed-size array states its
length in the JSON Schema with ``minItems``/``maxItems`` (not ``prefixItems``, which client
generators handle poorly).
"""

from __future__ import annotations

from typing import Annotated, Any

from pydantic import BaseModel, ConfigDict, Field

# The schema's cap on batch lengths; the service may be configured lower
# (TRIFOCAL_MAX_BATCH_ITEMS), never higher.
MAX_BATCH_ITEMS = 100_000

Double = Annotated[float, Field(allow_inf_nan=False, json_schema_extra={"format": "double"})]


Vec3 = Annotated[list[Double], Field(min_length=3, max_length=3)]
Vec4 = Annotated[list[Double], Field(min_length=4, max_length=4)]
Vec6 = Annotated[list[Double], Field(min_length=6, max_length=6)]
Matrix3x3 = Annotated[list[Vec3], Field(min_length=3, max_length=3)]
Matrix3x4 = Annotated[list[Vec4], Field(min_length=3, max_length=3)]
Matrix3x6 = Annotated[list[Vec6], Field(min_length=3, max_length=3)]
Tensor3 = Annotated[list[Matrix3x3], Field(min_length=3, max_length=3)]
NullableVec3 = Vec3 | None

# Parallel batches of image points or lines, one vector (x, y, z) per item.
ImageVectors = Annotated[list[Vec3], Field(min_length=1, max_length=MAX_BATCH_ITEMS)]
BATCH_NOTE = f"at most {MAX_BATCH_ITEMS} items"

# The order of a line's Plücker coordinates (docs/conventions.md §1).
PLUCKER_ORDER = "(L12, L13, L14, L23, L24, L34)"

THREE_CAMERAS = (
    "[P_1, P_2, P_3], each 3x4 row-major with rows Gamma, Lambda, Theta (projection planes)."
)
ThreeCameras = Annotated[list[Matrix3x4], Field(min_length=3, max_length=3)]


class RequestModel(BaseModel):
    """Strict input: no unknown fields, no strings or booleans taken as numbers.

    JSON integers are still accepted where a number is expected (pydantic's strict mode
    takes an int for a float).
    """

    model_config = ConfigDict(extra="forbid", strict=True)


class ResponseModel(BaseModel):
    """Output, as the OpenAPI publishes it. The routes write their answers with orjson from
    the core's arrays (app.routers._translate.answer, which refuses NaN and Infinity);
    the tests validate every answer against these models, byte for byte. A model that is
    built checks its numbers finite too."""

    model_config = ConfigDict(
        extra="forbid",
        validate_by_name=True,
        validate_by_alias=True,
        # Fields with defaults are always present in a response: say so to generators.
        json_schema_serialization_defaults_required=True,
    )


def examples(*bodies: Any) -> ConfigDict:
    """The model_config of a request model whose examples (in /docs and the generated
    clients) are ``bodies``."""
    return ConfigDict(json_schema_extra={"examples": list(bodies)})
