"""create_app(): routers, error handlers, middlewares, operation ids, offline /docs."""

from __future__ import annotations

from typing import Any

import swagger_ui_bundle
from fastapi import APIRouter, FastAPI
from fastapi.openapi.docs import get_swagger_ui_html
from fastapi.openapi.utils import get_openapi
from fastapi.routing import APIRoute
from fastapi.telemetry import TelemetryConfig
from starlette.middleware.cors import CORSMiddleware
from starlette.responses import HTMLResponse
from starlette.staticfiles import StaticFiles
from starlette.types import ASGIApp

from api_schemas import Problem

from . import __version__
from .errors import install_error_handlers
from .middleware import (
    ApiKeyMiddleware,
    BodyLimitMiddleware,
    SecurityHeadersMiddleware,
)
from .routers import (
    baseline,
    cameras,
    epipolar,
    estimation,
    fundamental,
    health,
    lines,
    trifocal,
    viewer,
)
from .routers._bulk import bulk_paths
from .routers._index import use_index
from .routers._single import SingleBodyRoute
from .settings import Settings, get_settings

DESCRIPTION = """\
Geometry of one, two and three pinhole cameras in the Grassmann-Cayley algebra (Faugeras &
Papadopoulo, INRIA RR-3225): optical centres and rays, Plücker lines, fundamental matrices,
trifocal tensors, their membership test, decomposition and transfer.

Conventions (docs/conventions.md in the repository, §1): cameras are 3x4 row-major with rows Gamma,
Lambda, Theta; space lines are Plücker 6-vectors (L12, L13, L14, L23, L24, L34); tensors are indexed
T[n][u][v] = entry (u, v) of the paper's G^(n+1). Every object is homogeneous, and results are
returned with unit norm. Errors are RFC 9457 `application/problem+json`.

When the service has an API key (TRIFOCAL_API_KEY), every route but /healthz and these
docs requires `Authorization: Bearer <key>` or `X-API-Key: <key>`.
"""

TAGS = [
    {"name": "health", "description": "Liveness."},
    {"name": "cameras", "description": "One camera (paper section 3)."},
    {"name": "lines", "description": "Lines of P^3 in Plücker coordinates (section 2)."},
    {"name": "fundamental", "description": "Two cameras (section 4)."},
    {"name": "trifocal", "description": "Three cameras and the trifocal tensor (sections 5-6)."},
    {"name": "epipolar", "description": "Epipolar transfer (section 5.1)."},
]

# Paths open without the API key: probes, the documentation and the viewer (no data).
PUBLIC_PATHS = ("/healthz", "/docs", "/openapi.json", "/viewer")
DOCS_ASSETS = "/docs/assets"
SECURITY_SCHEMES = {
    "bearerAuth": {
        "type": "http",
        "scheme": "bearer",
        "description": "The service's API key (TRIFOCAL_API_KEY) as a bearer token.",
    },
    "apiKeyHeader": {
        "type": "apiKey",
        "in": "header",
        "name": "X-API-Key",
        "description": "The service's API key (TRIFOCAL_API_KEY).",
    },
}
# Either scheme, or none: a service without a key takes every request.
OPTIONAL_KEY: list[dict[str, list[str]]] = [{"bearerAuth": []}, {"apiKeyHeader": []}, {}]


def _operation_id(route: APIRoute) -> str:
    """Stable ``tag_name`` ids, e.g. ``trifocal_check``, for generated clients: every
    generator keeps the word break at ``_`` (openapi-python-client drops a ':', which made
    the module ``trifocalcheck``)."""
    return f"{route.tags[0]}_{route.name}" if route.tags else route.name


class TrifocalAPI(FastAPI):
    def build_middleware_stack(self) -> ASGIApp:
        # Outside Starlette's ServerErrorMiddleware, so 500s get the headers too.
        return SecurityHeadersMiddleware(super().build_middleware_stack())

    def openapi(self) -> dict[str, Any]:
        if self.openapi_schema is None:
            schema = get_openapi(
                title=self.title,
                version=self.version,
                description=self.description,
                routes=self.routes,
                tags=self.openapi_tags,
            )
            components = schema.setdefault("components", {})
            problem = Problem.model_json_schema(ref_template="#/components/schemas/{model}")
            schemas = components.setdefault("schemas", {})
            schemas.update(problem.pop("$defs", {}))
            schemas["Problem"] = problem
            components["securitySchemes"] = SECURITY_SCHEMES
            # The optional key applies to the whole API; the public paths opt out. Stated once
            # at the top, generators (openapi-python-client) accept a plain client too.
            schema["security"] = OPTIONAL_KEY
            for path, operations in schema["paths"].items():
                if path in PUBLIC_PATHS:
                    for operation in operations.values():
                        operation["security"] = []
            self.openapi_schema = schema
        return self.openapi_schema


def _telemetry() -> TelemetryConfig | None:
    """FastAPI's native OpenTelemetry, decided once when the app is built: its defaults
    (None) where it can serve (FASTAPI_OTEL_AUTO_CONFIGURE, or a global tracer, meter or
    logger provider already set, as ``opentelemetry-instrument`` sets them before the app is
    imported), or off. Left to its defaults, FastAPI asks on every request whether the three
    global providers have been set since (three reads of os.environ and three lookups, about
    5 us of a single-item request's 200-400, paid by every request of a service that never
    traces). A provider set after create_app is not seen: set it before."""
    import os

    from fastapi.telemetry import _asgi  # the providers as FastAPI's own check reads them
    from opentelemetry import metrics, trace

    providers = (trace.get_tracer_provider(), metrics.get_meter_provider(),
                 _asgi.get_logger_provider())  # type: ignore[attr-defined]
    if (os.getenv("FASTAPI_OTEL_AUTO_CONFIGURE", "").lower() == "true"
            or not all(_asgi._unconfigured(p) for p in providers)):  # type: ignore[attr-defined]
        return None
    return {"tracing": False, "metrics": False, "logs": False}


def create_app(settings: Settings | None = None) -> FastAPI:
    """The service, configured by ``settings`` (default: the TRIFOCAL_* environment). It
    changes nothing in the process (what a serving worker tunes is in app/runtime)."""
    settings = settings or get_settings()
    app = TrifocalAPI(
        title="Trifocal service",
        version=__version__,
        description=DESCRIPTION,
        openapi_tags=TAGS,
        generate_unique_id_function=_operation_id,
        docs_url=None,
        redoc_url=None,
        # No trailing-slash redirects: uvicorn would build their Location from the Host
        # header, a redirect any client can point elsewhere.
        redirect_slashes=False,
        telemetry=_telemetry(),
    )
    app.state.settings = settings
    use_index(app.router)
    install_error_handlers(app)
    for module in (health, cameras, lines, fundamental, trifocal, estimation, epipolar, viewer):
        include_flat(app, module.router)
    if settings.benchmark_routes:
        include_flat(app, baseline.router)
    _offline_docs(app)

    # Each add_middleware wraps the previous ones: the last added runs first. The request
    # deadline is no middleware: the batch routes set it and the core checks it.
    app.add_middleware(
        BodyLimitMiddleware,
        max_bytes=settings.max_body_bytes,
        max_single_bytes=settings.max_single_body_bytes,
        bulk_paths=bulk_paths(app.routes),
    )
    if settings.api_key is not None:
        app.add_middleware(
            ApiKeyMiddleware,
            key=settings.api_key.get_secret_value(),
            public_paths=PUBLIC_PATHS,
            public_prefixes=(DOCS_ASSETS + "/", viewer.ASSETS_PREFIX),
        )
    if settings.cors_origins:
        # Outside the key check: browsers send preflights without credentials.
        app.add_middleware(
            CORSMiddleware,
            allow_origins=settings.cors_origins,
            allow_methods=["GET", "POST"],
            allow_headers=["Authorization", "X-API-Key", "Content-Type"],
            max_age=600,
        )
    return app


def include_flat(app: FastAPI, router: APIRouter) -> None:
    """The routes of ``router`` as routes of the app itself, what ``include_router`` did up
    to FastAPI 0.12x. Since then it adds a lazy included router, through which every request
    is matched: measured in process, matching through the service's seven routers took
    about a third of the time of an echo request (8 matches and 18 route tests per request,
    against a bare app's one). Each route keeps its own settings (the routers' prefix, tags
    and responses are already in them) and takes the app's operation ids. A plain route
    becomes a SingleBodyRoute (app/routers/_single.py)."""
    for route in router.routes:
        if not isinstance(route, APIRoute):
            app.router.routes.append(route)
            continue
        app.router.add_api_route(
            route.path, route.endpoint, response_model=route.response_model,
            status_code=route.status_code, tags=route.tags, dependencies=route.dependencies,
            summary=route.summary, description=route.description,
            response_description=route.response_description, responses=route.responses,
            deprecated=route.deprecated, methods=route.methods,
            operation_id=route.operation_id, include_in_schema=route.include_in_schema,
            response_class=route.response_class, name=route.name,
            route_class_override=SingleBodyRoute if type(route) is APIRoute else type(route),
            callbacks=route.callbacks,
            openapi_extra=route.openapi_extra,
            generate_unique_id_function=app.router.generate_unique_id_function)


def _offline_docs(app: FastAPI) -> None:
    """/docs with the Swagger UI assets of the swagger_ui_bundle package: no CDN needed."""
    app.mount(
        DOCS_ASSETS,
        StaticFiles(directory=str(swagger_ui_bundle.swagger_ui_path)),
        name="swagger-ui-assets",
    )

    @app.get("/docs", include_in_schema=False)
    def docs() -> HTMLResponse:
        return get_swagger_ui_html(
            openapi_url="/openapi.json",
            title="Trifocal service - docs",
            swagger_js_url=f"{DOCS_ASSETS}/swagger-ui-bundle.js",
            swagger_css_url=f"{DOCS_ASSETS}/swagger-ui.css",
            swagger_favicon_url=f"{DOCS_ASSETS}/favicon-32x32.png",
            oauth2_redirect_url=None,
        )
