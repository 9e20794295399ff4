"""POST /v1/trifocal/estimate: the tensor from point, line and segment triplets (SPEC §4).

A plain ``def``: the estimation is CPU-bound and its time grows with the request (the robust
sampler, the gold-standard fit), so it runs in the thread pool; the optimisers stop at the
request's deadline.
"""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Depends, Request, Response

from api_schemas import EstimateRequest, EstimateResponse
from app.errors import GEOMETRY_ERRORS, RequestLimitError
from app.geometry.estimation import RobustOptions, estimate_trifocal
from app.middleware import current_deadline

from ._translate import answer, diagnostics

router = APIRouter(prefix="/v1/trifocal", tags=["trifocal"], responses=GEOMETRY_ERRORS)


def _correspondence_limit(request: Request) -> int:
    limit: int = request.app.state.settings.max_correspondences
    return limit


CorrespondenceLimit = Annotated[int, Depends(_correspondence_limit)]


@router.post("/estimate", response_model=EstimateResponse,
             summary="Trifocal tensor estimated from correspondences")
def estimate(body: EstimateRequest, limit: CorrespondenceLimit) -> Response:
    """The trifocal tensor of view 1 with (2, 3), its cameras (P1 = [I|0]), epipoles and F's,
    estimated from point, line and segment triplets in pixels by the normalised linear
    solution, the algebraic fit on the manifold, or the gold-standard fit (default), with an
    optional robust (MSAC) fit; the residuals and inliers of every correspondence.

    422 `too_few_correspondences` under 26 linear equations (4 per point, 2 per line or
    segment), `degenerate_configuration` when they do not fix the tensor (all points on a
    plane and no lines, on a line, repeated), `no_consensus` when the robust fit finds fewer
    inliers than a minimal set, `too_many_items` over TRIFOCAL_MAX_CORRESPONDENCES.
    """
    counts = {name: len(v) for name, v in (("points", body.points), ("lines", body.lines),
                                            ("segments", body.segments)) if v is not None}
    if sum(counts.values()) > limit:
        field = max(counts, key=lambda k: counts[k])
        given = ", ".join(f"{v} {k}" for k, v in counts.items())
        raise RequestLimitError(
            f"{sum(counts.values())} correspondences ({given}); this service accepts at most "
            f"{limit} in one estimation", field=field)
    robust = (RobustOptions(threshold=body.robust.threshold,
                            confidence=body.robust.confidence,
                            max_iterations=body.robust.max_iterations, seed=body.robust.seed)
              if body.robust is not None else None)
    r = estimate_trifocal(body.points, body.lines, body.segments, method=body.method,
                          robust=robust, deadline=current_deadline())
    d = r.diagnostics
    return answer(
        {
            "tensor": r.tensor,
            "cameras": r.cameras,
            "epipoles": r.epipoles,
            "fundamentals": r.fundamentals,
            "distance": r.distance,
            "rms": r.rms,
            "residuals": {"points": r.point_residuals, "lines": r.line_residuals},
            "inliers": {"points": r.point_inliers.tolist(), "lines": r.line_inliers.tolist()},
            "iterations": r.iterations,
            "converged": r.converged,
            "method": r.method,
            "diagnostics": diagnostics(d),
        },
        r.tensor, r.cameras, *r.epipoles.values(), *r.fundamentals.values(), r.distance,
        r.point_residuals, r.line_residuals, r.rms if r.rms is not None else 0.0,
        condition=d.condition,
    )
