"""Every error as RFC 9457 ``application/problem+json`` (SPEC §3).

One table (``PROBLEMS``) names each kind of problem; the handlers below map FastAPI's,
Starlette's and the geometry core's exceptions onto it, and the ASGI middlewares use
``problem_response`` for the errors they answer themselves. A 500 never carries internals.
"""

from __future__ import annotations

import logging
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from pydantic import ValidationError
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.responses import Response

from api_schemas import PROBLEM_MEDIA_TYPE, PROBLEM_TYPE_BASE, Problem, ProblemItem
from app.geometry.errors import DeadlineExceeded, GeometryError

log = logging.getLogger("app.errors")

# code -> (status, title). Geometry codes not listed here get status 422 and a title
# made from the code.
PROBLEMS: dict[str, tuple[int, str]] = {
    "malformed_json": (400, "Malformed JSON"),
    "malformed_npy": (400, "Malformed .npy body"),
    "unauthorized": (401, "Unauthorized"),
    "not_found": (404, "Not found"),
    "method_not_allowed": (405, "Method not allowed"),
    "body_timeout": (408, "Request body timeout"),
    "body_too_large": (413, "Request body too large"),
    "unsupported_media_type": (415, "Unsupported media type"),
    "invalid_input": (422, "Invalid input"),
    "too_many_items": (422, "Too many items"),
    "non_finite_result": (422, "Result out of floating-point range"),
    "zero_vector": (422, "Zero vector"),
    "rank_deficient_camera": (422, "Rank-deficient camera"),
    "degenerate_configuration": (422, "Degenerate configuration"),
    "too_few_correspondences": (422, "Too few correspondences"),
    "no_consensus": (422, "No consensus"),
    "internal_error": (500, "Internal server error"),
    "deadline_exceeded": (503, "Deadline exceeded"),
}

# How many offending values a 422 lists; a batch of 100,000 bad items must not make a
# response of 100,000 entries.
MAX_LISTED_ERRORS = 100

DEADLINE_DETAIL = (
    "The computation did not finish within the service's time limit "
    "(TRIFOCAL_REQUEST_TIMEOUT_S); send smaller batches."
)

_STATUS_CODES = {status: code for code, (status, _) in PROBLEMS.items() if status != 422}


def problem_body(
    code: str,
    detail: str,
    *,
    status: int | None = None,
    errors: Sequence[ProblemItem] | None = None,
) -> tuple[int, bytes]:
    """The status and the JSON bytes of a problem."""
    known_status, title = PROBLEMS.get(code, (422, code.replace("_", " ").capitalize()))
    status = status or known_status
    problem = Problem(
        type=PROBLEM_TYPE_BASE + code,
        title=title,
        status=status,
        detail=detail,
        code=code,
        errors=list(errors) if errors is not None else None,
    )
    return status, problem.model_dump_json(exclude_none=True).encode()


def problem_response(
    code: str,
    detail: str,
    *,
    status: int | None = None,
    errors: Sequence[ProblemItem] | None = None,
    headers: Mapping[str, str] | None = None,
) -> Response:
    status, body = problem_body(code, detail, status=status, errors=errors)
    return Response(body, status_code=status, headers=headers, media_type=PROBLEM_MEDIA_TYPE)


def _loc_text(loc: Sequence[str | int]) -> str:
    text = ""
    for part in loc:
        text += f"[{part}]" if isinstance(part, int) else (f".{part}" if text else part)
    return text


def _items(errors: Iterable[Mapping[str, Any]]) -> list[ProblemItem]:
    return [
        ProblemItem(loc=[p if isinstance(p, int) else str(p) for p in e["loc"]], msg=e["msg"])
        for e in errors
    ]


def _invalid(items: list[ProblemItem], total: int, code: str = "invalid_input") -> Response:
    shown = items[:MAX_LISTED_ERRORS]
    head = "; ".join(f"{_loc_text(i.loc)}: {i.msg}" for i in shown[:3])
    more = f" (and {total - 3} more)" if total > 3 else ""
    noun = "value" if total == 1 else "values"
    return problem_response(code, f"{total} invalid {noun}: {head}{more}", errors=shown)


async def _on_validation_error(request: Request, exc: Exception) -> Response:
    assert isinstance(exc, RequestValidationError)
    errors = exc.errors()
    if any(e.get("type") == "json_invalid" for e in errors):
        reason = next(e for e in errors if e.get("type") == "json_invalid")
        where = reason["loc"][-1] if len(reason["loc"]) > 1 else "?"
        error = (reason.get("ctx") or {}).get("error", "invalid JSON")
        return problem_response(
            "malformed_json", f"The body is not valid JSON: {error} at character {where}."
        )
    if isinstance(exc.body, bytes | bytearray):
        # FastAPI hands the raw bytes to the model when the Content-Type is not JSON.
        return problem_response(
            "unsupported_media_type",
            "Send the body as JSON with the header Content-Type: application/json.",
        )
    if any(tuple(e["loc"]) == ("body",) and e.get("type") == "missing" for e in errors):
        return problem_response(
            "invalid_input",
            "The request needs a JSON object body.",
            errors=[ProblemItem(loc=["body"], msg="A JSON object body is required")],
        )
    return _invalid(_items(errors), len(errors))


async def _on_geometry_error(request: Request, exc: Exception) -> Response:
    assert isinstance(exc, GeometryError)
    loc: list[str | int] = ["body"]
    if exc.field:
        loc.append(exc.field)
    loc.extend(exc.index or ())
    return problem_response(
        exc.code, exc.message, status=422, errors=[ProblemItem(loc=loc, msg=exc.message)]
    )


async def _on_deadline(request: Request, exc: Exception) -> Response:
    return deadline_response()


def deadline_response() -> Response:
    return problem_response("deadline_exceeded", DEADLINE_DETAIL)


class RequestLimitError(Exception):
    """A request over a configured limit that the schema cannot state (e.g. batch size)."""

    def __init__(self, message: str, *, field: str, code: str = "too_many_items") -> None:
        super().__init__(message)
        self.message = message
        self.field = field
        self.code = code


async def _on_request_limit(request: Request, exc: Exception) -> Response:
    assert isinstance(exc, RequestLimitError)
    return problem_response(
        exc.code,
        exc.message,
        status=422,
        errors=[ProblemItem(loc=["body", exc.field], msg=exc.message)],
    )


async def _on_http_error(request: Request, exc: Exception) -> Response:
    assert isinstance(exc, StarletteHTTPException)
    status = exc.status_code
    headers = dict(exc.headers or {})
    if status == 404:
        detail = "No route at this path; see /docs for the routes."
    elif status == 405:
        allow = headers.get("Allow") or headers.get("allow") or ""
        detail = f"{request.method} is not allowed on this route; allowed: {allow}."
    elif status == 400:
        # FastAPI's "There was an error parsing the body": bad UTF-8, nesting too deep, ...
        detail = "The body could not be parsed as JSON."
    else:
        detail = str(exc.detail)
    code = _STATUS_CODES.get(status, "malformed_json" if status == 400 else "invalid_input")
    if status == 400:
        code = "malformed_json"
    return problem_response(code, detail, status=status, headers=headers)


async def _on_response_validation(request: Request, exc: Exception) -> Response:
    # A pydantic model failed to build inside an endpoint (the routes now write their
    # answers with orjson and build none, but the handler stays). When every failure is a
    # non-finite number, the input drove the arithmetic out of double range: a 422 that
    # says so, not a 500 (no response ever carries NaN or Infinity).
    assert isinstance(exc, ValidationError)
    if exc.errors() and all(e.get("type") == "finite_number" for e in exc.errors()):
        return non_finite_response()
    return await _on_unexpected(request, exc)


def non_finite_response() -> Response:
    return problem_response(
        "non_finite_result",
        "The result is not representable as finite doubles for this input; inputs are "
        "homogeneous, so rescale them (for example divide each by its largest entry).",
    )


async def _on_unexpected(request: Request, exc: Exception) -> Response:
    log.exception("unexpected error on %s %s", request.method, request.url.path, exc_info=exc)
    return problem_response(
        "internal_error", "The service failed to answer this request; it has been logged."
    )


def install_error_handlers(app: FastAPI) -> None:
    app.add_exception_handler(RequestValidationError, _on_validation_error)
    app.add_exception_handler(GeometryError, _on_geometry_error)
    app.add_exception_handler(RequestLimitError, _on_request_limit)
    app.add_exception_handler(DeadlineExceeded, _on_deadline)
    app.add_exception_handler(StarletteHTTPException, _on_http_error)
    app.add_exception_handler(ValidationError, _on_response_validation)
    app.add_exception_handler(Exception, _on_unexpected)


def problem_responses(*statuses: int) -> dict[int | str, dict[str, Any]]:
    """OpenAPI ``responses`` entries declaring the problem+json bodies of a route.

    The ``Problem`` component they refer to is added by ``app.main`` (a ``model`` here would
    also declare an application/json body, which these responses never have).
    """
    descriptions = {
        400: "Malformed JSON (on the batch routes also a malformed .npy body).",
        401: "Missing or wrong API key (only when the service has one).",
        404: "Unknown route.",
        405: "Method not allowed on this route.",
        408: "The request body did not arrive in time.",
        413: "Request body over the configured limit.",
        415: "Content-Type is not application/json (nor, on the batch routes, application/x-npy), "
        "or the body has a Content-Encoding.",
        422: "Well-formed but invalid input: wrong shape, non-finite number, zero vector, "
        "rank-deficient camera, too many items, or a result out of double range.",
        500: "Unexpected failure; the body carries no internals.",
        503: "The computation exceeded the request deadline.",
    }
    return {
        s: {
            "description": descriptions[s],
            "content": {PROBLEM_MEDIA_TYPE: {"schema": {"$ref": "#/components/schemas/Problem"}}},
        }
        for s in statuses
    }


# What every geometry route can answer besides its 200.
GEOMETRY_ERRORS = problem_responses(400, 401, 408, 413, 415, 422, 500, 503)
