"""POST /v1/trifocal/estimate: the tensor from point, line and segment triplets
(docs/estimation.md).

A batch route as far as the front is concerned (app/routers/_bulk.py): its body may be as
large as TRIFOCAL_MAX_BODY_BYTES, so a JSON body is parsed and validated in the thread pool,
its lists counted against TRIFOCAL_MAX_CORRESPONDENCES before any item is validated and its
validation errors capped before they are built, all under the request's deadline, which the
optimisers read between iterations.
"""

from __future__ import annotations

from fastapi import APIRouter, Request, Response

from api_schemas import EstimateRequest, EstimateResponse
from app.errors import GEOMETRY_ERRORS, RequestLimitError
from app.geometry.estimation import RobustOptions, estimate_trifocal
from app.middleware import current_deadline

from ._bulk import Bulk, bulk_route
from ._translate import answer, diagnostics

router = APIRouter(prefix="/v1/trifocal", tags=["trifocal"], responses=GEOMETRY_ERRORS)

FIELDS = ("points", "lines", "segments")


def estimate(body: EstimateRequest, request: Request) -> Response:
    """The trifocal tensor of view 1 with (2, 3), its cameras (P1 = [I|0]), epipoles and F's,
    estimated from point, line and segment triplets in pixels by the normalised linear
    solution, the algebraic fit on the manifold, or the gold-standard fit (default), with an
    optional robust (MSAC) fit; the residuals and inliers of every correspondence.

    422 `too_few_correspondences` under 26 linear equations (4 per point, 2 per line or
    segment), `degenerate_configuration` when they do not fix the tensor (all points on a
    plane and no lines, on a line, repeated), `no_consensus` when the robust fit finds fewer
    inliers than a minimal set, `too_many_items` over TRIFOCAL_MAX_CORRESPONDENCES.
    """
    limit: int = request.app.state.settings.max_correspondences
    counts = {name: len(v) for name in FIELDS if (v := getattr(body, name)) is not None}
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


router.add_api_route("/estimate", estimate, methods=["POST"], response_model=EstimateResponse,
                     summary="Trifocal tensor estimated from correspondences",
                     route_class_override=bulk_route(Bulk(
                         EstimateRequest, FIELDS, limit="max_correspondences", on_loop=False)))
