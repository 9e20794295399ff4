"""GET and HEAD /healthz: liveness for probes and load balancers (never needs the API key)."""

from __future__ import annotations

from fastapi import APIRouter, Response

from api_schemas import Health
from app.errors import problem_responses

router = APIRouter(tags=["health"])

_OK = b'{"status":"ok"}'


@router.get("/healthz", response_model=Health, responses=problem_responses(500),
            summary="Liveness of the service")
async def healthz() -> Response:
    """Answers {"status": "ok"} while the process serves requests; HEAD answers the same
    without the body. On the event loop: a probe is answered whenever the loop is free."""
    return Response(_OK, media_type="application/json")


# HEAD, as load balancers probe: the same answer, its body left out by the server.
router.add_api_route("/healthz", healthz, methods=["HEAD"], include_in_schema=False)
