"""POST /v1/trifocal/*: the trifocal tensor (paper sections 5-6, docs/conventions.md §2).

Routes of fixed-size input (from-cameras, check, decompose) are ``async``: their computation is
bounded (well under a millisecond, the check's optimiser by its iteration cap) and running it
on the event loop saves the thread-pool hop, which cost more than the geometry (measured:
from-cameras 560-640 -> 900-1,080 requests/s on one worker). The batch routes (check/batch,
the transfers) are plain functions called by their route class (app/routers/_bulk.py): the
transfers compute a few items on the event loop and go to the pool for more; check/batch
always goes, its distance having no such bound per tensor.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import orjson
from fastapi import APIRouter, Request, Response

import api_schemas as schemas
from app import geometry
from app.errors import GEOMETRY_ERRORS, non_finite_response
from app.geometry.constraints import FAMILIES, theorem_details, theorem_summaries
from app.middleware import current_deadline

from ._bulk import SIX_SIZES, Bulk, CheckQuery, NpyBody, bulk_route
from ._decode import check_deadline
from ._media import NPY, wants_npy
from ._npy import NPY_ACCEPTS, binary, saved
from ._transfer import Transfer
from ._translate import answer, diagnostics, limit_batch

router = APIRouter(prefix="/v1/trifocal", tags=["trifocal"], responses=GEOMETRY_ERRORS)


@router.post("/from-cameras", response_model=schemas.TensorFromCamerasResponse,
             summary="Trifocal tensor, epipoles and fundamental matrices of three cameras")
async def from_cameras(body: schemas.TrifocalFromCamerasRequest) -> Response:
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


def _verdict(satisfied: Any, hypotheses_hold: Any, certified: Any, detail: str
             ) -> dict[str, Any]:
    """A TheoremVerdict, in its field order."""
    return {"satisfied": satisfied, "hypotheses_hold": hypotheses_hold, "certified": certified,
            "detail": detail}


@router.post("/check", response_model=schemas.TensorCheckResponse,
             summary="Whether a tensor is trifocal: its constraints and nearest tensor")
async def check(body: schemas.TensorCheckRequest) -> Response:
    """Every constraint family, Theorems 4 and 5, and the distance to the manifold with the
    nearest trifocal tensor and witness cameras."""
    H = geometry.view_conditioning(body.image_sizes, body.normalisations)
    r = geometry.check_tensors(body.tensor, body.tolerance, deadline=current_deadline(),
                               conditioning=H)
    alg, proj = r.algebraic, r.projection
    assert proj is not None and proj.cameras is not None  # with_distance, witnesses
    theorem4, theorem5 = theorem_summaries(alg)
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
            "theorem4": _verdict(*theorem4),
            "theorem5": _verdict(*theorem5),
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
    numbers = [alg.max[f] for f in FAMILIES] + ([proj.distance] if proj is not None else [])
    if not all(bool(np.all(np.isfinite(a))) for a in numbers):
        return None
    maxima = {f: alg.max[f].reshape(-1).tolist() for f in FAMILIES}
    satisfied = {f: alg.satisfied[f].reshape(-1).tolist() for f in FAMILIES}
    is_trifocal = r.is_trifocal.reshape(-1).tolist()
    distance = (proj.distance.reshape(-1).tolist() if proj is not None
                else [None] * len(is_trifocal))
    theorems = []
    for number, thm in ((4, alg.theorem4), (5, alg.theorem5)):
        flags = [np.asarray(x).reshape(-1).tolist()
                 for x in (thm.satisfied, thm.hypotheses_hold, thm.certified)]
        theorems.append([_verdict(*v) for v in zip(*flags, theorem_details(alg, number),
                                                   strict=True)])
    results = [
        {
            "is_trifocal": is_trifocal[i],
            "distance": distance[i],
            "constraints": {
                f: {"max": maxima[f][i], "satisfied": satisfied[f][i]} for f in FAMILIES
            },
            "theorem4": theorems[0][i],
            "theorem5": theorems[1][i],
        }
        for i in range(len(is_trifocal))
    ]
    return {"results": results, "diagnostics": diagnostics(r.diagnostics)}


# check/batch's .npy answer: one record per tensor, the same fields whatever the options:
# `distance` is NaN when the request asked for no distance (null in JSON).
RESULT_FIELDS: list[tuple[str, str]] = (
    [("is_trifocal", "?"), ("distance", "<f8")]
    + [(f"{f}_{what}", kind) for f in FAMILIES for what, kind in (("max", "<f8"),
                                                                   ("satisfied", "?"))]
    + [(f"theorem{n}_{what}", "?") for n in (4, 5)
       for what in ("satisfied", "hypotheses_hold", "certified")]
)


def encode_results(r: geometry.operations.TensorCheck) -> bytes:
    """The structured .npy array of check/batch verdicts."""
    alg, proj = r.algebraic, r.projection
    out = np.zeros(r.is_trifocal.shape, dtype=RESULT_FIELDS)
    out["is_trifocal"] = r.is_trifocal
    out["distance"] = proj.distance if proj is not None else np.nan
    for f in FAMILIES:
        out[f"{f}_max"] = alg.max[f]
        out[f"{f}_satisfied"] = alg.satisfied[f]
    for n, thm in ((4, alg.theorem4), (5, alg.theorem5)):
        out[f"theorem{n}_satisfied"] = thm.satisfied
        out[f"theorem{n}_hypotheses_hold"] = thm.hypotheses_hold
        out[f"theorem{n}_certified"] = thm.certified
    return saved(out)


def run_check_batch(tensors: Any, tolerance: float, distance: bool, image_sizes: Any,
                    normalisations: Any) -> geometry.operations.TensorCheck:
    """The core's verdicts on the tensors, without witnesses."""
    H = geometry.view_conditioning(image_sizes, normalisations)
    return geometry.check_tensors(tensors, tolerance, with_distance=distance,
                                  deadline=current_deadline(), name="tensors", witnesses=False,
                                  conditioning=H)


def check_batch(body: schemas.TensorCheckBatchRequest, request: Request) -> Response:
    """The verdicts of /v1/trifocal/check for each tensor, without residuals or nearest
    tensors; results keep the order of `tensors`.

    Also takes and gives `application/x-npy` (see the request and response content types):
    a real array of shape (N, 3, 3, 3) in, a structured array of the same verdicts out."""
    limit_batch(request.app.state.settings.max_batch_items, tensors=body.tensors)
    result = run_check_batch(body.tensors, body.tolerance, body.distance, body.image_sizes,
                             body.normalisations)
    del body                            # the tensors (10^5: a million lists) freed here
    check_deadline(current_deadline())  # before the answer is written (seconds at 10^5)
    if wants_npy(request):
        return Response(encode_results(result), media_type=NPY)
    plain = batch_results(result)
    if plain is None:
        return non_finite_response()
    return Response(orjson.dumps(plain), media_type="application/json")


CHECK_BATCH_OPENAPI: dict[str, Any] = {
    "parameters": [
        {"name": "tolerance", "in": "query", "required": False,
         "description": "For an application/x-npy body (a JSON body carries its own, which "
                        "wins): tolerance on the distance and on each normalised residual.",
         "schema": {"type": "number", "format": "double", "exclusiveMinimum": 0,
                    "maximum": 1, "default": schemas.DEFAULT_TOLERANCE}},
        {"name": "distance", "in": "query", "required": False,
         "description": "For an application/x-npy body: compute the distance.",
         "schema": {"type": "boolean", "default": True}},
        {"name": "image_sizes", "in": "query", "required": False,
         "description": "For an application/x-npy body: the image sizes of views (i, j, k) "
                        "as w1,h1,w2,h2,w3,h3 in pixels, as a JSON body's image_sizes: the "
                        "distance and residuals are then those of the tensors in conditioned "
                        "coordinates (docs/api.md, conditioned coordinates).",
         "schema": {"type": "string", "pattern": f"^{SIX_SIZES.pattern}$",
                    "example": "768,576,768,576,768,576"}},
    ],
    "requestBody": {"content": {NPY: binary(
        "An .npy file (numpy.save) of a real array of shape (N, 3, 3, 3): N tensors "
        "T[n][u][v]. " + NPY_ACCEPTS)}},
    "responses": {"200": {"content": {NPY: binary(
        "With Accept: application/x-npy, a structured .npy array with one record per "
        "tensor and the fields " + ", ".join(n for n, _ in RESULT_FIELDS) + ", whatever the "
        "options: distance is NaN where it was not computed (distance=false; null in JSON). "
        "The theorems' details in words are JSON only.")}}},
}

# Registered by hand: the route class is not a keyword of the decorators. Always in the
# thread pool (on_loop=False): the distance of a tensor has no small bound.
router.add_api_route("/check/batch", check_batch, methods=["POST"],
                     summary="Whether each of many tensors is trifocal: verdicts and distances",
                     response_model=schemas.TensorCheckBatchResponse,
                     route_class_override=bulk_route(Bulk(
                         schemas.TensorCheckBatchRequest, ("tensors",), on_loop=False,
                         npy=NpyBody(core=(3, 3, 3), noun="tensors", query=CheckQuery))),
                     openapi_extra=CHECK_BATCH_OPENAPI)


@router.post("/decompose", response_model=schemas.TensorDecomposeResponse,
             summary="Epipoles, fundamental matrices and cameras of a trifocal tensor")
async def decompose(body: schemas.TensorDecomposeRequest) -> Response:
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


_TENSOR_WORDS = "the tensor T[n][u][v]"
LINES = Transfer(
    schemas.LineTransferRequest, fixed="tensor", fixed_shape=(3, 3, 3),
    fixed_words=_TENSOR_WORDS, inputs=("lines_j", "lines_k"), output="lines_i",
    compute=lambda T, a, b, H: geometry.lines_transfer(T, a, b, H), conditioned=True)
POINTS = Transfer(
    schemas.PointTransferRequest, fixed="tensor", fixed_shape=(3, 3, 3),
    fixed_words=_TENSOR_WORDS, inputs=("points_i", "points_j"), output="points_k",
    compute=lambda T, a, b, H: geometry.points_transfer(T, a, b, H), conditioned=True)


def transfer_lines(body: schemas.LineTransferRequest, request: Request) -> Response:
    """l_i from l_j, l_k per item (eq. 21); null with a Theorem 1 code where undefined.

    Also takes and gives `application/x-npy`: the pairs (l_j, l_k) as a real array of
    shape (N, 2, 3) after the tensor, and a structured array out."""
    return LINES.answer(body, request)


def transfer_points(body: schemas.PointTransferRequest, request: Request) -> Response:
    """m_k from m_i, m_j per item, through the line of view j perpendicular to the epipolar
    line of m_i (H&Z 15.3); null with `point_on_epipolar_line` where undefined.

    Also takes and gives `application/x-npy`: the pairs (m_i, m_j) as a real array of
    shape (N, 2, 3) after the tensor, and a structured array out."""
    return POINTS.answer(body, request)


# By hand, as check/batch: their bodies are lists of items, or .npy arrays of them.
router.add_api_route("/transfer/lines", transfer_lines, methods=["POST"],
                     summary="Lines of view i from lines of views j and k through a tensor",
                     response_model=schemas.LineTransferResponse,
                     route_class_override=bulk_route(LINES.bulk),
                     openapi_extra=LINES.openapi())
router.add_api_route("/transfer/points", transfer_points, methods=["POST"],
                     summary="Points of view k from points of views i and j through a tensor",
                     response_model=schemas.PointTransferResponse,
                     route_class_override=bulk_route(POINTS.bulk),
                     openapi_extra=POINTS.openapi())
