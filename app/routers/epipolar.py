"""POST /v1/epipolar/transfer (paper section 5.1)."""

from __future__ import annotations

from fastapi import APIRouter, Request, Response

from api_schemas import EpipolarPointTransferResponse, EpipolarTransferRequest
from app import geometry
from app.errors import GEOMETRY_ERRORS

from . import _bulk as bulk
from ._translate import BatchLimit, computed, limit_batch

router = APIRouter(prefix="/v1/epipolar", tags=["epipolar"], responses=GEOMETRY_ERRORS)

TRANSFER_NPY = bulk.TransferNpy(
    fixed="cameras", fixed_shape=(3, 3, 4),
    fixed_words="the cameras P1, P2, P3",
    inputs=("points_1", "points_2"), output="points_3",
    compute=lambda P, a, b, _: geometry.points_epipolar_transfer(P, a, b))


async def transfer(body: EpipolarTransferRequest, limit: BatchLimit,
                   request: Request) -> Response:
    """m_3 = (F13 m_1) x (F23 m_2) per item; null with `trifocal_plane` or
    `collinear_centres` where undefined.

    Also takes and gives `application/x-npy`: the pairs (m_1, m_2) as a real array of
    shape (N, 2, 3) after the cameras, and a structured array out."""
    limit_batch(limit, points_1=body.points_1, points_2=body.points_2)
    npy = bulk.wants_npy(request)
    return await computed(len(body.points_1), lambda: bulk.transfer_reply(
        TRANSFER_NPY,
        geometry.points_epipolar_transfer(body.cameras, body.points_1, body.points_2), npy))


# By hand: its body is lists of points (BulkRoute: parsed by orjson, with the collector
# paused), or an .npy array of them, and the route class is not a keyword of the decorators.
router.add_api_route("/transfer", transfer, methods=["POST"],
                     summary="Points of view 3 from views 1 and 2 by epipolar transfer",
                     response_model=EpipolarPointTransferResponse,
                     route_class_override=bulk.transfer_route(TRANSFER_NPY),
                     openapi_extra=bulk.transfer_openapi(TRANSFER_NPY))
