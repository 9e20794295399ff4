"""POST /v1/lines/{join,meet,inner}: lines of P^3 (paper section 2)."""

from __future__ import annotations

from fastapi import APIRouter

from api_schemas import (
    LineInnerRequest,
    LineInnerResponse,
    LineJoinRequest,
    LineMeetRequest,
    LineResponse,
)
from app import geometry
from app.errors import GEOMETRY_ERRORS

from ._translate import diagnostics

router = APIRouter(prefix="/v1/lines", tags=["lines"], responses=GEOMETRY_ERRORS)


@router.post("/join")
async def join(body: LineJoinRequest) -> LineResponse:
    """The line through two points of P^3, with unit norm; 422 when they coincide."""
    r = geometry.join_points(body.a, body.b)
    return LineResponse(line=r.line.tolist(), diagnostics=diagnostics(r.diagnostics))


@router.post("/meet")
async def meet(body: LineMeetRequest) -> LineResponse:
    """The line common to two planes, with unit norm; 422 when they coincide."""
    r = geometry.meet_planes(body.a, body.b)
    return LineResponse(line=r.line.tolist(), diagnostics=diagnostics(r.diagnostics))


@router.post("/inner")
async def inner(body: LineInnerRequest) -> LineInnerResponse:
    """The inner product [a|b] of eq. 4 on unit vectors, coplanarity and Prop. 1 for each."""
    r = geometry.inner_product(body.a, body.b)
    return LineInnerResponse.model_validate(
        {
            "value": r.value,
            "coplanar": r.coplanar,
            "is_line": {"a": r.is_line[0], "b": r.is_line[1]},
            "diagnostics": diagnostics(r.diagnostics),
        }
    )
