"""POST /v1/fundamental/from-cameras: two cameras (section 4, eq. 15, Prop. 14)."""

from __future__ import annotations

from typing import Annotated

from pydantic import Field

from ._types import Matrix3x3, Matrix3x4, RequestModel, ResponseModel, Vec3, examples
from .diagnostics import Diagnostics
from .examples import P1, P2

CAMERAS_DESCRIPTION = (
    "Cameras, each 3x4 row-major with rows Gamma, Lambda, Theta; the first is view 1."
)


class FundamentalFromCamerasRequest(RequestModel):
    """Two cameras P_1, P_2."""

    model_config = examples({"cameras": [P1, P2]})

    cameras: Annotated[list[Matrix3x4], Field(min_length=2, max_length=2)] = Field(
        description="[P_1, P_2]. " + CAMERAS_DESCRIPTION
    )


class FundamentalEpipoles(ResponseModel):
    """Epipoles e_ab: the image in view a of the centre of view b."""

    e12: Vec3 = Field(alias="12", description="e_12, image of C_2 in view 1: F e_12 = 0.")
    e21: Vec3 = Field(alias="21", description="e_21, image of C_1 in view 2: F^T e_21 = 0.")


class FundamentalMatrixFromCamerasResponse(ResponseModel):
    """F_12 and the two epipoles."""

    F: Matrix3x3 = Field(
        description="F_12, 3x3 row-major: m_2^T F m_1 = 0, and F m_1 is the epipolar line of "
        "m_1 in view 2 (Hartley & Zisserman call it F21)."
    )
    epipoles: FundamentalEpipoles
    diagnostics: Diagnostics
