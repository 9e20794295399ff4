"""RFC 9457 problem details: the body of every error response."""

from __future__ import annotations

from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field

PROBLEM_MEDIA_TYPE = "application/problem+json"
PROBLEM_TYPE_BASE = "https://trifocal.dev/problems/"


class ProblemItem(BaseModel):
    """One invalid part of the request."""

    model_config = ConfigDict(extra="forbid")

    # int before str: openapi-generator's Java anyOf takes the first branch that Jackson can
    # read, and Jackson reads the index 1 as the string "1".
    loc: list[int | str] = Field(
        description='Path to the offending value, e.g. ["body", "camera", 0, 1].'
    )
    msg: str = Field(description="What was expected and what came.")


class Problem(BaseModel):
    """An error, as RFC 9457 `application/problem+json`."""

    model_config = ConfigDict(
        extra="forbid",
        json_schema_extra={
            "examples": [
                {
                    "type": PROBLEM_TYPE_BASE + "rank_deficient_camera",
                    "title": "Rank-deficient camera",
                    "status": 422,
                    "detail": "camera has rank < 3: it is not a camera",
                    "code": "rank_deficient_camera",
                    "errors": [{"loc": ["body", "camera"], "msg": "camera has rank < 3"}],
                }
            ]
        },
    )

    type: str = Field(
        description=f"URI naming the kind of problem: {PROBLEM_TYPE_BASE}<code>."
    )
    title: str = Field(description="Short, fixed summary of the kind of problem.")
    status: Annotated[int, Field(ge=400, le=599, description="The HTTP status code.")]
    detail: str = Field(description="What went wrong with this request, in plain words.")
    code: str = Field(
        description="Stable machine-readable code; the last segment of `type`."
    )
    errors: list[ProblemItem] | None = Field(
        default=None, description="For invalid input: each offending value and why."
    )
