"""POST /v1/_baseline/*: validate a request model and return it unchanged.

For benchmarks only: the cost of HTTP, JSON and validation without any geometry, to set
beside the real routes with the same bodies.
"""

from __future__ import annotations

from fastapi import APIRouter

from api_schemas import (
    FundamentalFromCamerasRequest,
    LineTransferRequest,
    TensorCheckRequest,
    TrifocalFromCamerasRequest,
)
from app.errors import GEOMETRY_ERRORS

router = APIRouter(prefix="/v1/_baseline", tags=["baseline"], responses=GEOMETRY_ERRORS)


@router.post("/echo-check")
def echo_check(body: TensorCheckRequest) -> TensorCheckRequest:
    """For benchmarks: the body of /v1/trifocal/check, validated and echoed."""
    return body


@router.post("/echo-from-cameras")
def echo_from_cameras(body: TrifocalFromCamerasRequest) -> TrifocalFromCamerasRequest:
    """For benchmarks: the body of /v1/trifocal/from-cameras, validated and echoed."""
    return body


@router.post("/echo-fundamental")
def echo_fundamental(body: FundamentalFromCamerasRequest) -> FundamentalFromCamerasRequest:
    """For benchmarks: the body of /v1/fundamental/from-cameras, validated and echoed."""
    return body


@router.post("/echo-transfer-lines")
def echo_transfer_lines(body: LineTransferRequest) -> LineTransferRequest:
    """For benchmarks: the body of /v1/trifocal/transfer/lines, validated and echoed."""
    return body
