"""GET /healthz: liveness for probes and load balancers (never needs the API key)."""

from __future__ import annotations

from fastapi import APIRouter

from api_schemas import Health
from app.errors import problem_responses

router = APIRouter(tags=["health"])


@router.get("/healthz", responses=problem_responses(500),
            summary="Liveness of the service")
def healthz() -> Health:
    """Answers {"status": "ok"} while the process serves requests."""
    return Health(status="ok")
