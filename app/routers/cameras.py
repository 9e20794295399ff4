"""POST /v1/cameras/analyze (paper section 3)."""

from __future__ import annotations

from fastapi import APIRouter

from api_schemas import CameraAnalyzeRequest, CameraAnalyzeResponse
from app import geometry
from app.errors import GEOMETRY_ERRORS

from ._translate import diagnostics

router = APIRouter(prefix="/v1/cameras", tags=["cameras"], responses=GEOMETRY_ERRORS)


@router.post("/analyze")
def analyze(body: CameraAnalyzeRequest) -> CameraAnalyzeResponse:
    """Optical centre, projection planes and rays, line projection matrix, affinity.

    Outputs are homogeneous and returned with unit norm.
    """
    r = geometry.analyze_camera(body.camera)
    return CameraAnalyzeResponse(
        center=r.center.tolist(),
        planes=r.planes.tolist(),
        rays=r.rays.tolist(),
        line_projection=r.line_projection.tolist(),
        is_affine=r.is_affine,
        diagnostics=diagnostics(r.diagnostics),
    )
