"""POST /v1/lines/{join,meet,inner}: lines of P^3 (paper section 2)."""

from __future__ import annotations

from fastapi import APIRouter, Response

from api_schemas import (
    LineInnerRequest,
    LineInnerResponse,
    LineJoinRequest,
    LineMeetRequest,
    LineResponse,
)
from app import geometry
from app.errors import GEOMETRY_ERRORS

from ._translate import answer, diagnostics

router = APIRouter(prefix="/v1/lines", tags=["lines"], responses=GEOMETRY_ERRORS)


def _line(r: geometry.operations.LineResult) -> Response:
    return answer({"line": r.line, "diagnostics": diagnostics(r.diagnostics)}, r.line,
                  condition=r.diagnostics.condition)


@router.post("/join", response_model=LineResponse,
             summary="Plücker line through two points of P³")
async def join(body: LineJoinRequest) -> Response:
    """The line through two points of P^3, with unit norm; 422 when they coincide."""
    return _line(geometry.join_points(body.a, body.b))


@router.post("/meet", response_model=LineResponse,
             summary="Plücker line common to two planes of P³")
async def meet(body: LineMeetRequest) -> Response:
    """The line common to two planes, with unit norm; 422 when they coincide."""
    return _line(geometry.meet_planes(body.a, body.b))


@router.post("/inner", response_model=LineInnerResponse,
             summary="Inner product of two Plücker 6-vectors: coplanarity and line tests")
async def inner(body: LineInnerRequest) -> Response:
    """The inner product [a|b] of eq. 4 on unit vectors, coplanarity and Prop. 1 for each."""
    r = geometry.inner_product(body.a, body.b)
    return answer(
        {
            "value": r.value,
            "coplanar": r.coplanar,
            "is_line": {"a": r.is_line[0], "b": r.is_line[1]},
            "diagnostics": diagnostics(r.diagnostics),
        },
        r.value, condition=r.diagnostics.condition,
    )
