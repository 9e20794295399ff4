"""POST /v1/cameras/analyze: one camera (paper section 3, Props. 6-12)."""

from __future__ import annotations

from pydantic import Field

from ._types import PLUCKER_ORDER, Matrix3x4, Matrix3x6, RequestModel, ResponseModel, Vec4, examples
from .diagnostics import Diagnostics
from .examples import P2

CAMERA_DESCRIPTION = (
    "Camera P, 3x4, row-major: the rows are the projection planes Gamma=P[0], Lambda=P[1], "
    "Theta=P[2]. Rank 3 required. Homogeneous: any non-zero scale is the same camera."
)


class CameraAnalyzeRequest(RequestModel):
    """A camera to analyse."""

    model_config = examples({"camera": P2})

    camera: Matrix3x4 = Field(description=CAMERA_DESCRIPTION)


class CameraAnalyzeResponse(ResponseModel):
    """Optical centre, projection planes and rays, and the line projection matrix."""

    center: Vec4 = Field(
        description="Optical centre C (homogeneous point of P^3, 4 entries), the signed 3x3 "
        "minors of P, so P C = 0 (Prop. 7)."
    )
    planes: Matrix3x4 = Field(
        description="The projection planes Gamma, Lambda, Theta (rows of P), each 4 entries."
    )
    rays: Matrix3x6 = Field(
        description="Projection rays Lambda^Theta, Theta^Gamma, Gamma^Lambda, each in Plücker "
        "order " + PLUCKER_ORDER + "."
    )
    line_projection: Matrix3x6 = Field(
        description="3x6 matrix, row-major, mapping a space line L in Plücker order "
        + PLUCKER_ORDER + " to its image line l (eqs. 12-14)."
    )
    is_affine: bool = Field(description="True when Theta is proportional to (0, 0, 0, 1).")
    diagnostics: Diagnostics
