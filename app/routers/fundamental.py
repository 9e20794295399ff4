"""POST /v1/fundamental/from-cameras (paper section 4) and /v1/fundamental/compatible (eq. 17,
SPEC §4)."""

from __future__ import annotations

from fastapi import APIRouter, Response

from api_schemas import (
    CompatibleRequest,
    CompatibleResponse,
    FundamentalFromCamerasRequest,
    FundamentalMatrixFromCamerasResponse,
)
from app import geometry
from app.errors import GEOMETRY_ERRORS
from app.geometry.estimation import fundamental_compatible

from ._translate import answer, diagnostics

router = APIRouter(prefix="/v1/fundamental", tags=["fundamental"], responses=GEOMETRY_ERRORS)


@router.post("/from-cameras", response_model=FundamentalMatrixFromCamerasResponse)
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


@router.post("/compatible", response_model=CompatibleResponse,
             summary="Whether three fundamental matrices come from three cameras")
async def compatible(body: CompatibleRequest) -> Response:
    """The three residuals of eq. 17 for F_12, F_23, F_31, the verdict, and when they are
    compatible the tensor of view 1 with (2, 3) and cameras P_1 = [I|0], P_2, P_3 with these
    F's (none when the centres are collinear: the F's then do not fix the tensor)."""
    r = fundamental_compatible(body.F12, body.F23, body.F31, tolerance=body.tolerance)
    numbers = [r.residuals] + [x for x in (r.tensor, r.cameras) if x is not None]
    return answer(
        {
            "residuals": r.residuals,
            "compatible": r.compatible,
            "tensor": r.tensor,
            "cameras": r.cameras,
            "diagnostics": diagnostics(r.diagnostics),
        },
        *numbers, condition=r.diagnostics.condition,
    )
