"""POST /v1/trifocal/*: the trifocal tensor (paper sections 5-6, docs/conventions.md §2).

Routes of fixed-size input (from-cameras, check, decompose) are ``async``: their computation is
bounded (well under a millisecond, the check's optimiser by its iteration cap) and running it
on the event loop saves the thread-pool hop, which cost more than the geometry (measured:
from-cameras 560-640 -> 900-1,080 requests/s on one worker). The batch routes compute a
few items the same way and go to the pool for more (``_translate.computed``); check/batch
always goes, its distance having no such bound per tensor.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from fastapi import APIRouter, Request, Response

from api_schemas import (
    LineTransferRequest,
    LineTransferResponse,
    PointTransferRequest,
    PointTransferResponse,
    TensorCheckBatchRequest,
    TensorCheckBatchResponse,
    TensorCheckRequest,
    TensorCheckResponse,
    TensorDecomposeRequest,
    TensorDecomposeResponse,
    TensorFromCamerasResponse,
    TrifocalFromCamerasRequest,
)
from app import geometry
from app.errors import GEOMETRY_ERRORS, non_finite_response
from app.geometry.constraints import theorem_details, theorem_summary
from app.middleware import current_deadline

from . import _bulk as bulk
from ._translate import (
    BatchLimit,
    answer,
    computed,
    diagnostics,
    limit_batch,
)

router = APIRouter(prefix="/v1/trifocal", tags=["trifocal"], responses=GEOMETRY_ERRORS)


@router.post("/from-cameras", response_model=TensorFromCamerasResponse,
             summary="Trifocal tensor, epipoles and fundamental matrices of three cameras")
async def from_cameras(body: TrifocalFromCamerasRequest) -> Response:
    """The tensor of view i (eq. 22) with the six epipoles and three F's, each unit norm.

    422 `coincident_centres` when two optical centres coincide.
    """
    r = geometry.three_views(body.cameras, body.view)
    v = r.views
    return answer(
        {
            "tensor": v.tensor,
            "views": list(v.views),
            "epipoles": v.epipoles,
            "fundamentals": v.fundamentals,
            "diagnostics": diagnostics(r.diagnostics),
        },
        v.tensor, *v.epipoles.values(), *v.fundamentals.values(),
        condition=r.diagnostics.condition,
    )


def _theorem(check: geometry.operations.TensorCheck, number: int) -> dict[str, Any]:
    satisfied, hypotheses_hold, certified, detail = theorem_summary(check.algebraic, number)
    return {"satisfied": satisfied, "hypotheses_hold": hypotheses_hold, "certified": certified,
            "detail": detail}


@router.post("/check", response_model=TensorCheckResponse,
             summary="Whether a tensor is trifocal: its constraints and nearest tensor")
async def check(body: TensorCheckRequest) -> Response:
    """Every constraint family, Theorems 4 and 5, and the distance to the manifold with the
    nearest trifocal tensor and witness cameras."""
    H = geometry.view_conditioning(body.image_sizes, body.normalisations)
    r = geometry.check_tensors(body.tensor, body.tolerance, deadline=current_deadline(),
                               conditioning=H)
    alg, proj = r.algebraic, r.projection
    assert proj is not None and proj.cameras is not None  # with_distance, witnesses
    return answer(
        {
            "constraints": {
                family: {
                    "residuals": alg.residuals[family],
                    "max": float(alg.max[family]),
                    "satisfied": bool(alg.satisfied[family]),
                }
                for family in alg.residuals
            },
            "theorem4": _theorem(r, 4),
            "theorem5": _theorem(r, 5),
            "distance": float(proj.distance),
            "nearest": {"tensor": proj.nearest, "cameras": proj.cameras},
            "is_trifocal": bool(r.is_trifocal),
            "diagnostics": diagnostics(r.diagnostics),
        },
        *alg.residuals.values(), proj.distance, proj.nearest, proj.cameras,
        condition=r.diagnostics.condition,
    )


def batch_results(r: geometry.operations.TensorCheck) -> dict[str, Any] | None:
    """The JSON answer of check/batch from the core's arrays, as plain data in the field
    order of TensorCheckBatchResponse, or None when a number is not finite (the answer is
    then a non_finite_result problem). Built without pydantic: at 10,000 tensors, validating
    the model cost ten times the algebraic check it reports."""
    alg, proj = r.algebraic, r.projection
    families = list(alg.residuals)
    numbers = [alg.max[f] for f in families] + ([proj.distance] if proj is not None else [])
    if not all(bool(np.all(np.isfinite(a))) for a in numbers):
        return None
    maxima = {f: alg.max[f].reshape(-1).tolist() for f in families}
    satisfied = {f: alg.satisfied[f].reshape(-1).tolist() for f in families}
    is_trifocal = r.is_trifocal.reshape(-1).tolist()
    distance = (proj.distance.reshape(-1).tolist() if proj is not None
                else [None] * len(is_trifocal))
    theorems = []
    for number, thm in ((4, alg.theorem4), (5, alg.theorem5)):
        flags = [np.asarray(x).reshape(-1).tolist()
                 for x in (thm.satisfied, thm.hypotheses_hold, thm.certified)]
        theorems.append([{"satisfied": a, "hypotheses_hold": b, "certified": c, "detail": d}
                         for a, b, c, d in zip(*flags, theorem_details(alg, number),
                                               strict=True)])
    results = [
        {
            "is_trifocal": is_trifocal[i],
            "distance": distance[i],
            "constraints": {
                f: {"max": maxima[f][i], "satisfied": satisfied[f][i]} for f in families
            },
            "theorem4": theorems[0][i],
            "theorem5": theorems[1][i],
        }
        for i in range(len(is_trifocal))
    ]
    d = r.diagnostics
    return {"results": results, "diagnostics": {"condition_numbers": d.condition,
                                                "degeneracies": d.degeneracies,
                                                "warnings": d.warnings}}


def run_check_batch(tensors: Any, tolerance: float, distance: bool,
                    image_sizes: Any = None, normalisations: Any = None) -> Any:
    H = geometry.view_conditioning(image_sizes, normalisations)
    return geometry.check_tensors(tensors, tolerance, with_distance=distance,
                                  deadline=current_deadline(), name="tensors", witnesses=False,
                                  conditioning=H)


def check_batch(body: TensorCheckBatchRequest, limit: BatchLimit) -> Any:
    """The verdicts of /v1/trifocal/check for each tensor, without residuals or nearest
    tensors; results keep the order of `tensors`.

    Also takes and gives `application/x-npy` (see the request and response content types):
    a real array of shape (N, 3, 3, 3) in, a structured array of the same verdicts out."""
    limit_batch(limit, tensors=body.tensors)
    results = batch_results(run_check_batch(body.tensors, body.tolerance, body.distance,
                                            body.image_sizes, body.normalisations))
    return non_finite_response() if results is None else results


# Registered by hand: the route class that also speaks application/x-npy is not a keyword of
# the decorators.
router.add_api_route("/check/batch", check_batch, methods=["POST"],
                     summary="Whether each of many tensors is trifocal: verdicts and distances",
                     response_model=TensorCheckBatchResponse,
                     route_class_override=bulk.CheckBatchRoute,
                     openapi_extra=bulk.CHECK_BATCH_OPENAPI)


@router.post("/decompose", response_model=TensorDecomposeResponse,
             summary="Epipoles, fundamental matrices and cameras of a trifocal tensor")
async def decompose(body: TensorDecomposeRequest) -> Response:
    """Epipoles e_ji, e_ki, F_ij, F_ik and canonical cameras (Props. 18-19, H&Z Alg. 15.1)
    of the tensor of views [i, j, k] (default [1, 2, 3]: e_21, e_31, F_12, F_13)."""
    r = geometry.decompose_tensor(body.tensor)
    d = r.decomposition
    i, j, k = body.views        # labels only: the core reads off the tensor's own roles
    return answer(
        {
            "views": body.views,
            "epipoles": {f"{j}{i}": d.e21, f"{k}{i}": d.e31},
            "fundamentals": {f"{i}{j}": d.F12, f"{i}{k}": d.F13},
            "cameras": d.cameras,
            "diagnostics": diagnostics(r.diagnostics),
        },
        d.e21, d.e31, d.F12, d.F13, d.cameras, condition=r.diagnostics.condition,
    )


async def transfer_lines(body: LineTransferRequest, limit: BatchLimit,
                         request: Request) -> Response:
    """l_i from l_j, l_k per item (eq. 21); null with a Theorem 1 code where undefined.

    Also takes and gives `application/x-npy`: the pairs (l_j, l_k) as a real array of
    shape (N, 2, 3) after the tensor, and a structured array out."""
    limit_batch(limit, lines_j=body.lines_j, lines_k=body.lines_k)
    npy = bulk.wants_npy(request)
    return await computed(len(body.lines_j), lambda: bulk.transfer_reply(
        LINES_NPY, geometry.lines_transfer(
            body.tensor, body.lines_j, body.lines_k,
            geometry.view_conditioning(body.image_sizes, body.normalisations)), npy))


async def transfer_points(body: PointTransferRequest, limit: BatchLimit,
                          request: Request) -> Response:
    """m_k from m_i, m_j per item, through the line of view j perpendicular to the epipolar
    line of m_i (H&Z 15.3); null with `point_on_epipolar_line` where undefined.

    Also takes and gives `application/x-npy`: the pairs (m_i, m_j) as a real array of
    shape (N, 2, 3) after the tensor, and a structured array out."""
    limit_batch(limit, points_i=body.points_i, points_j=body.points_j)
    npy = bulk.wants_npy(request)
    return await computed(len(body.points_i), lambda: bulk.transfer_reply(
        POINTS_NPY, geometry.points_transfer(
            body.tensor, body.points_i, body.points_j,
            geometry.view_conditioning(body.image_sizes, body.normalisations)), npy))


_TENSOR_WORDS = "the tensor T[n][u][v]"
LINES_NPY = bulk.TransferNpy(
    fixed="tensor", fixed_shape=(3, 3, 3), fixed_words=_TENSOR_WORDS,
    inputs=("lines_j", "lines_k"), output="lines_i",
    compute=lambda T, a, b, H: geometry.lines_transfer(T, a, b, H), conditioned=True)
POINTS_NPY = bulk.TransferNpy(
    fixed="tensor", fixed_shape=(3, 3, 3), fixed_words=_TENSOR_WORDS,
    inputs=("points_i", "points_j"), output="points_k",
    compute=lambda T, a, b, H: geometry.points_transfer(T, a, b, H), conditioned=True)

# By hand, as check/batch: their bodies are lists of items (BulkRoute: parsed by orjson, with
# the collector paused), or .npy arrays of them.
router.add_api_route("/transfer/lines", transfer_lines, methods=["POST"],
                     summary="Lines of view i from lines of views j and k through a tensor",
                     response_model=LineTransferResponse,
                     route_class_override=bulk.transfer_route(LINES_NPY),
                     openapi_extra=bulk.transfer_openapi(LINES_NPY))
router.add_api_route("/transfer/points", transfer_points, methods=["POST"],
                     summary="Points of view k from points of views i and j through a tensor",
                     response_model=PointTransferResponse,
                     route_class_override=bulk.transfer_route(POINTS_NPY),
                     openapi_extra=bulk.transfer_openapi(POINTS_NPY))
