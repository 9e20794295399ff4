"""POST /v1/lines/{join,meet,inner}: lines of P^3 in Plücker coordinates (section 2)."""

from __future__ import annotations

from pydantic import Field

from ._types import PLUCKER_ORDER, Double, RequestModel, ResponseModel, Vec4, Vec6, examples
from .diagnostics import Diagnostics

PLUCKER = "Plücker coordinates in the order " + PLUCKER_ORDER


class LineJoinRequest(RequestModel):
    """Two points of P^3 to join."""

    model_config = examples({"a": [1.0, 2.0, 4.0, 1.0], "b": [-2.0, 1.0, 2.0, 1.0]})

    a: Vec4 = Field(description="First point of P^3, homogeneous (x, y, z, w).")
    b: Vec4 = Field(description="Second point of P^3, homogeneous (x, y, z, w).")


class LineMeetRequest(RequestModel):
    """Two planes of P^3 to intersect."""

    model_config = examples({"a": [1.0, 0.0, 0.0, -1.0], "b": [0.0, 1.0, 0.0, -2.0]})

    a: Vec4 = Field(description="First plane (a, b, c, d): the points M with Pi . M = 0.")
    b: Vec4 = Field(description="Second plane (a, b, c, d): the points M with Pi . M = 0.")


class LineResponse(ResponseModel):
    """A line of P^3."""

    line: Vec6 = Field(description=f"The line, {PLUCKER}.")
    diagnostics: Diagnostics


class LineInnerRequest(RequestModel):
    """Two 6-vectors to pair with the inner product [L|L'] of eq. 4."""

    model_config = examples({"a": [1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                             "b": [0.0, 0.0, 0.0, 0.0, 0.0, 1.0]})

    a: Vec6 = Field(description=f"First 6-vector, {PLUCKER}.")
    b: Vec6 = Field(description=f"Second 6-vector, {PLUCKER}.")


class IsLine(ResponseModel):
    """Whether each input satisfies [L|L] = 0 (Prop. 1)."""

    a: bool = Field(description="True when `a` is a line.")
    b: bool = Field(description="True when `b` is a line.")


class LineInnerResponse(ResponseModel):
    """The inner product and what it says (Props. 1 and 5)."""

    value: Double = Field(
        description="[a|b] = a12 b34 + a34 b12 - a13 b24 - a24 b13 + a14 b23 + a23 b14, "
        "evaluated on a / |a| and b / |b| (so it lies in [-1, 1] and does not depend on scale)."
    )
    coplanar: bool = Field(
        description="True when [a|b] = 0 relative to |a||b|: two lines that meet (Prop. 5)."
    )
    is_line: IsLine
    diagnostics: Diagnostics
