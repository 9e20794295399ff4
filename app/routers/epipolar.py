"""POST /v1/epipolar/transfer (paper section 5.1)."""

from __future__ import annotations

from fastapi import APIRouter, Request, Response

from api_schemas import EpipolarPointTransferResponse, EpipolarTransferRequest
from app import geometry
from app.errors import GEOMETRY_ERRORS

from ._bulk import bulk_route
from ._transfer import Transfer

router = APIRouter(prefix="/v1/epipolar", tags=["epipolar"], responses=GEOMETRY_ERRORS)

TRANSFER = Transfer(
    EpipolarTransferRequest, fixed="cameras", fixed_shape=(3, 3, 4),
    fixed_words="the cameras P1, P2, P3", inputs=("points_1", "points_2"), output="points_3",
    compute=lambda P, a, b, _: geometry.points_epipolar_transfer(P, a, b))


def transfer(body: EpipolarTransferRequest, request: Request) -> Response:
    """m_3 = (F13 m_1) x (F23 m_2) per item; null with `trifocal_plane` or
    `collinear_centres` where undefined.

    Also takes and gives `application/x-npy`: the pairs (m_1, m_2) as a real array of
    shape (N, 2, 3) after the cameras, and a structured array out."""
    return TRANSFER.answer(body, request)


# By hand: its body is lists of points, or an .npy array of them, and the route class is not
# a keyword of the decorators.
router.add_api_route("/transfer", transfer, methods=["POST"],
                     summary="Points of view 3 from views 1 and 2 by epipolar transfer",
                     response_model=EpipolarPointTransferResponse,
                     route_class_override=bulk_route(TRANSFER.bulk),
                     openapi_extra=TRANSFER.openapi())
