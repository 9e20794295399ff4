"""GET /healthz."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from ._types import ResponseModel


class Health(ResponseModel):
    """The process is up and serving."""

    status: Literal["ok"] = Field(description='Always "ok".')
