"""create_app(): routers, error handlers, middlewares, operation ids, offline /docs."""

from __future__ import annotations

from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from typing import Any

import swagger_ui_bundle
from fastapi import FastAPI
from fastapi.openapi.docs import get_swagger_ui_html
from fastapi.openapi.utils import get_openapi
from fastapi.routing import APIRoute
from starlette.middleware.cors import CORSMiddleware
from starlette.responses import HTMLResponse
from starlette.staticfiles import StaticFiles
from starlette.types import ASGIApp

from api_schemas import Problem

from . import __version__, allocator, collector
from .errors import install_error_handlers
from .middleware import (
    ApiKeyMiddleware,
    BodyLimitMiddleware,
    DeadlineMiddleware,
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
)
from .settings import Settings, get_settings

DESCRIPTION = """\
Geometry of one, two and three pinhole cameras in the Grassmann-Cayley algebra (Faugeras &
Papadopoulo, INRIA RR-3225): optical centres and rays, Plücker lines, fundamental matrices,
trifocal tensors, their membership test, decomposition and transfer.

Conventions (SPEC §1): cameras are 3x4 row-major with rows Gamma, Lambda, Theta; space lines
are Plücker 6-vectors (L12, L13, L14, L23, L24, L34); tensors are indexed T[n][u][v] = entry
(u, v) of the paper's G^(n+1). Every object is homogeneous, and results are returned with
unit norm. Errors are RFC 9457 `application/problem+json`.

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

# Paths open without the API key: probes, and the documentation (it serves no data).
PUBLIC_PATHS = ("/healthz", "/docs", "/openapi.json")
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


def _lifespan(settings: Settings) -> Any:
    """Start-up and shutdown of a worker: with ``settle_gc``, the collector is settled when
    it starts serving and released when it stops (app/collector.py)."""
    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        settled = collector.settle() if settings.settle_gc else None
        try:
            yield
        finally:
            if settled is not None:
                collector.release(settled)
    return lifespan


def create_app(settings: Settings | None = None) -> FastAPI:
    """The service, configured by ``settings`` (default: the TRIFOCAL_* environment)."""
    settings = settings or get_settings()
    allocator.tune()            # each worker builds its app: its malloc keeps numpy's blocks
    app = TrifocalAPI(
        lifespan=_lifespan(settings),
        title="Trifocal service",
        version=__version__,
        description=DESCRIPTION,
        openapi_tags=TAGS,
        generate_unique_id_function=_operation_id,
        docs_url=None,
        redoc_url=None,
    )
    app.state.settings = settings
    install_error_handlers(app)
    for module in (health, cameras, lines, fundamental, trifocal, estimation, epipolar):
        app.include_router(module.router)
    if settings.benchmark_routes:
        app.include_router(baseline.router)
    _offline_docs(app)

    # Each add_middleware wraps the previous ones: the last added runs first.
    app.add_middleware(DeadlineMiddleware, timeout_s=settings.request_timeout_s)
    app.add_middleware(
        BodyLimitMiddleware,
        max_bytes=settings.max_body_bytes,
        timeout_s=settings.body_timeout_s,
    )
    if settings.api_key is not None:
        app.add_middleware(
            ApiKeyMiddleware,
            key=settings.api_key.get_secret_value(),
            public_paths=PUBLIC_PATHS,
            public_prefixes=(DOCS_ASSETS + "/",),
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
