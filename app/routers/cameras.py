"""POST /v1/cameras/analyze (paper section 3)."""

from __future__ import annotations

from fastapi import APIRouter, Response

from api_schemas import CameraAnalyzeRequest, CameraAnalyzeResponse
from app import geometry
from app.errors import GEOMETRY_ERRORS

from ._translate import answer, diagnostics

router = APIRouter(prefix="/v1/cameras", tags=["cameras"], responses=GEOMETRY_ERRORS)


@router.post("/analyze", response_model=CameraAnalyzeResponse,
             summary="Optical centre, projection planes and rays of one camera")
def analyze(body: CameraAnalyzeRequest) -> Response:
    """Optical centre, projection planes and rays, line projection matrix, affinity.

    Outputs are homogeneous and returned with unit norm.
    """
    r = geometry.analyze_camera(body.camera)
    return answer(
        {
            "center": r.center,
            "planes": r.planes,
            "rays": r.rays,
            "line_projection": r.line_projection,
            "is_affine": r.is_affine,
            "diagnostics": diagnostics(r.diagnostics),
        },
        r.center, r.planes, r.rays, r.line_projection, condition=r.diagnostics.condition,
    )
