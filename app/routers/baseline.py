"""POST /v1/_baseline/*: validate a request model and return it unchanged.

For benchmarks only: the cost of HTTP, JSON and validation without any geometry, to set
beside the real routes with the same bodies. Each echo runs as its route does (on the event
loop for the fixed-size routes; for transfer on the event loop for a few lines and in the
thread pool for more, its body parsed by orjson with the collector paused), so that the
comparison does not credit a route for how FastAPI schedules and parses it.

The service mounts them only with TRIFOCAL_BENCHMARK_ROUTES=1 (bench/ starts its servers so),
and never lists them in the OpenAPI: clients generated from it have no echo methods.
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

from ._bulk import BulkRoute
from ._translate import computed

PREFIX = "/v1/_baseline"
router = APIRouter(prefix=PREFIX, tags=["baseline"], responses=GEOMETRY_ERRORS,
                   include_in_schema=False)

# echo route -> the route whose request model it validates and echoes
ECHOES = {
    f"{PREFIX}/echo-check": "/v1/trifocal/check",
    f"{PREFIX}/echo-from-cameras": "/v1/trifocal/from-cameras",
    f"{PREFIX}/echo-fundamental": "/v1/fundamental/from-cameras",
    f"{PREFIX}/echo-transfer-lines": "/v1/trifocal/transfer/lines",
}


@router.post("/echo-check")
async def echo_check(body: TensorCheckRequest) -> TensorCheckRequest:
    """For benchmarks: the body of /v1/trifocal/check, validated and echoed."""
    return body


@router.post("/echo-from-cameras")
async def echo_from_cameras(body: TrifocalFromCamerasRequest) -> TrifocalFromCamerasRequest:
    """For benchmarks: the body of /v1/trifocal/from-cameras, validated and echoed."""
    return body


@router.post("/echo-fundamental")
async def echo_fundamental(body: FundamentalFromCamerasRequest) -> FundamentalFromCamerasRequest:
    """For benchmarks: the body of /v1/fundamental/from-cameras, validated and echoed."""
    return body


async def echo_transfer_lines(body: LineTransferRequest) -> LineTransferRequest:
    """For benchmarks: the body of /v1/trifocal/transfer/lines, validated and echoed (here or
    in the thread pool, by the route's rule)."""
    return await computed(len(body.lines_j), lambda: body)


# parsed as its route is (BulkRoute)
router.add_api_route("/echo-transfer-lines", echo_transfer_lines, methods=["POST"],
                     route_class_override=BulkRoute)
