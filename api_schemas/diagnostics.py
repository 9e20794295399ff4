"""The ``diagnostics`` object carried by every geometric response (docs/conventions.md §3)."""

from __future__ import annotations

from enum import StrEnum
from typing import Any

from pydantic import Field

from ._types import Double, ResponseModel


class Degeneracy(ResponseModel):
    """A degenerate case met while computing the answer."""

    code: str = Field(description="Stable code, e.g. `coincident_centres`, `collinear_centres`.")
    name: str = Field(description="The paper's name for the case.")
    detail: str = Field(description="Where it was met, in plain words.")


class Diagnostics(ResponseModel):
    """Numerical health of the answer: conditioning, degenerate cases and warnings."""

    condition_numbers: dict[str, Double] = Field(
        default_factory=dict,
        description="Condition numbers by object name (e.g. `camera`: sigma_1 / sigma_3 of "
        "the 3x4 matrix); large values mean digits were lost.",
    )
    degeneracies: list[Degeneracy] = Field(
        default_factory=list, description="The degenerate configurations met, if any."
    )
    warnings: list[str] = Field(default_factory=list, description="Warnings in plain words.")


class TransferDegeneracy(StrEnum):
    """Why a transferred item is undefined (docs/conventions.md §3)."""

    corresponding_epipolar_lines = "corresponding_epipolar_lines"
    epipolar_lines_of_view_i = "epipolar_lines_of_view_i"
    point_on_epipolar_line = "point_on_epipolar_line"
    trifocal_plane = "trifocal_plane"
    collinear_centres = "collinear_centres"


# The degeneracy codes of a transfer's items, and the field's description
TransferDegeneracies = list[TransferDegeneracy | None]


def why_null(values: str) -> Any:
    """The ``degeneracies`` field of a transfer whose vectors are the field ``values``."""
    return Field(description=f"Per item: null, or why {values} is null.")
