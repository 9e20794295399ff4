"""create_app decides FastAPI's native OpenTelemetry once: on where it can serve (a global
provider set before the app is built, or FastAPI's auto-configuration asked for), off
otherwise, so that a service that never traces does not ask on every request."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient
from opentelemetry import trace

from app.main import create_app


class TestCreateApp:
    def test_no_provider_no_telemetry_and_requests_still_served(self) -> None:
        app = create_app()
        assert not app._native_telemetry.enabled()
        with TestClient(app) as client:
            assert client.get("/healthz").status_code == 200

    def test_a_provider_set_before_keeps_fastapis_telemetry(self, monkeypatch) -> None:
        monkeypatch.setattr(trace, "get_tracer_provider", trace.NoOpTracerProvider)
        app = create_app()
        assert app._native_telemetry.enabled()

    @pytest.mark.parametrize("value", ["true", "TRUE"])
    def test_auto_configuration_keeps_fastapis_defaults(self, monkeypatch, value) -> None:
        monkeypatch.setenv("FASTAPI_OTEL_AUTO_CONFIGURE", value)
        app = create_app()
        assert app._telemetry["tracing"] and app._telemetry["metrics"]
