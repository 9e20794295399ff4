"""POST /v1/epipolar/transfer (paper section 5.1)."""

from __future__ import annotations

from fastapi import APIRouter, Response

from api_schemas import EpipolarPointTransferResponse, EpipolarTransferRequest
from app import geometry
from app.errors import GEOMETRY_ERRORS

from ._bulk import BulkRoute
from ._translate import BatchLimit, limit_batch, transfer_answer

# Its one route's body is lists of points (BulkRoute: parsed by orjson, with the collector
# paused).
router = APIRouter(prefix="/v1/epipolar", tags=["epipolar"], responses=GEOMETRY_ERRORS,
                   route_class=BulkRoute)


@router.post("/transfer", response_model=EpipolarPointTransferResponse)
def transfer(body: EpipolarTransferRequest, limit: BatchLimit) -> Response:
    """m_3 = (F13 m_1) x (F23 m_2) per item; null with `trifocal_plane` or
    `collinear_centres` where undefined."""
    limit_batch(limit, points_1=body.points_1, points_2=body.points_2)
    r = geometry.points_epipolar_transfer(body.cameras, body.points_1, body.points_2)
    return transfer_answer(r, "points_3")
