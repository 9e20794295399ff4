"""POST /v1/epipolar/transfer: point transfer with two fundamental matrices (section 5.1)."""

from __future__ import annotations

from pydantic import Field

from ._types import (
    BATCH_NOTE,
    THREE_CAMERAS,
    ImageVectors,
    NullableVec3,
    RequestModel,
    ResponseModel,
    ThreeCameras,
    examples,
)
from .diagnostics import Diagnostics, TransferDegeneracies, why_null
from .examples import P1, P2, P3, POINTS_1, POINTS_2


class EpipolarTransferRequest(RequestModel):
    """Three cameras and corresponding points of views 1 and 2."""

    model_config = examples({"cameras": [P1, P2, P3], "points_1": POINTS_1,
                             "points_2": POINTS_2})

    cameras: ThreeCameras = Field(description=THREE_CAMERAS)
    points_1: ImageVectors = Field(
        description="Image points of view 1, each homogeneous (x, y, z); " + BATCH_NOTE + "."
    )
    points_2: ImageVectors = Field(
        description="Corresponding image points of view 2, parallel to points_1."
    )


class EpipolarPointTransferResponse(ResponseModel):
    """m_3 = (F13 m_1) x (F23 m_2) per item."""

    points_3: list[NullableVec3] = Field(
        description="Image point in view 3 per item, homogeneous (x, y, z), or null where "
        "undefined (trifocal plane, collinear centres)."
    )
    degeneracies: TransferDegeneracies = why_null("points_3")
    diagnostics: Diagnostics
