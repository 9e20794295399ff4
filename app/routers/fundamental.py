"""POST /v1/fundamental/from-cameras (paper section 4)."""

from __future__ import annotations

from fastapi import APIRouter, Response

from api_schemas import FundamentalFromCamerasRequest, FundamentalMatrixFromCamerasResponse
from app import geometry
from app.errors import GEOMETRY_ERRORS

from ._translate import answer, diagnostics

router = APIRouter(prefix="/v1/fundamental", tags=["fundamental"], responses=GEOMETRY_ERRORS)


@router.post("/from-cameras", response_model=FundamentalMatrixFromCamerasResponse,
             summary="Fundamental matrix and epipoles of two cameras")
async def from_cameras(body: FundamentalFromCamerasRequest) -> Response:
    """F_12 (eq. 15) and the epipoles e_12, e_21 (Prop. 14), each with unit norm.

    422 `coincident_centres` when the two optical centres coincide (F vanishes).
    """
    r = geometry.two_views(body.cameras)
    return answer(
        {
            "F": r.F,
            "epipoles": {"12": r.e12, "21": r.e21},
            "diagnostics": diagnostics(r.diagnostics),
        },
        r.F, r.e12, r.e21, condition=r.diagnostics.condition,
    )
