"""API key, CORS and headers, in process."""

from __future__ import annotations

import pytest

from tests.api.api_examples import EXAMPLES, GEOMETRY_PATHS
from tests.api.conftest import MakeClient
from tests.api.problems import problem

KEY = "s3cret-key"
BODY = EXAMPLES["/v1/cameras/analyze"]


class TestApiKey:
    """TRIFOCAL_API_KEY: every route but /healthz and the docs needs the key."""

    def test_without_a_key_everything_is_open(self, make_client: MakeClient) -> None:
        client = make_client()
        assert client.post("/v1/cameras/analyze", json=BODY).status_code == 200

    @pytest.mark.parametrize("path", GEOMETRY_PATHS)
    def test_with_a_key_every_route_needs_it(self, make_client: MakeClient, path: str) -> None:
        client = make_client(api_key=KEY)
        r = client.post(path, json=EXAMPLES[path])
        problem(r, 401, "unauthorized")
        assert r.headers["www-authenticate"].startswith("Bearer")
        assert r.headers["x-content-type-options"] == "nosniff"

    @pytest.mark.parametrize("headers", [{"Authorization": f"Bearer {KEY}"},
                                         {"authorization": f"bearer {KEY}"},
                                         {"X-API-Key": KEY}])
    def test_the_key_opens_the_routes(self, make_client: MakeClient, headers: dict[str,
                                      str]) -> None:
        client = make_client(api_key=KEY)
        assert client.post("/v1/cameras/analyze", json=BODY, headers=headers).status_code == 200

    @pytest.mark.parametrize("headers", [{"Authorization": "Bearer wrong"},
                                         {"Authorization": f"Basic {KEY}"},
                                         {"Authorization": KEY},
                                         {"X-API-Key": KEY[:-1]},
                                         {"X-API-Key": KEY + "x"},
                                         {"X-API-Key": ""}])
    def test_a_wrong_key_is_401(self, make_client: MakeClient, headers: dict[str, str]) -> None:
        client = make_client(api_key=KEY)
        r = client.post("/v1/cameras/analyze", json=BODY, headers=headers)
        got = problem(r, 401, "unauthorized")
        assert KEY not in r.text and KEY not in str(r.headers)
        assert "key" in got["detail"]

    def test_unknown_routes_need_the_key_too(self, make_client: MakeClient) -> None:
        client = make_client(api_key=KEY)
        problem(client.get("/v1/nope"), 401)
        problem(client.get("/v1/nope", headers={"X-API-Key": KEY}), 404)

    def test_healthz_and_docs_stay_open(self, make_client: MakeClient) -> None:
        client = make_client(api_key=KEY)
        assert client.get("/healthz").json() == {"status": "ok"}
        assert client.get("/openapi.json").status_code == 200
        assert client.get("/docs").status_code == 200
        assert client.get("/docs/assets/swagger-ui-bundle.js").status_code == 200

    def test_empty_key_setting_means_no_key(self, make_client: MakeClient,
                                            monkeypatch: pytest.MonkeyPatch) -> None:
        from app.settings import Settings

        monkeypatch.setenv("TRIFOCAL_API_KEY", "")
        assert Settings().api_key is None


class TestCors:
    """TRIFOCAL_CORS_ORIGINS: closed by default, open for the origins configured."""

    def test_cors_closed_by_default(self, make_client: MakeClient) -> None:
        client = make_client()
        r = client.post("/v1/cameras/analyze", json=BODY, headers={"Origin": "https://app.example"})
        assert r.status_code == 200
        assert not any(h.startswith("access-control-") for h in r.headers)
        pre = client.options("/v1/cameras/analyze", headers={
            "Origin": "https://app.example", "Access-Control-Request-Method": "POST"})
        assert not any(h.startswith("access-control-") for h in pre.headers)

    def test_cors_open_for_configured_origins(self, make_client: MakeClient) -> None:
        client = make_client(cors_origins=["https://app.example"], api_key=KEY)
        pre = client.options("/v1/cameras/analyze", headers={
            "Origin": "https://app.example", "Access-Control-Request-Method": "POST",
            "Access-Control-Request-Headers": "authorization, content-type"})
        assert pre.status_code == 200
        assert pre.headers["access-control-allow-origin"] == "https://app.example"
        assert "POST" in pre.headers["access-control-allow-methods"]
        r = client.post("/v1/cameras/analyze", json=BODY,
                        headers={"Origin": "https://app.example", "X-API-Key": KEY})
        assert r.headers["access-control-allow-origin"] == "https://app.example"
        other = client.post("/v1/cameras/analyze", json=BODY,
                            headers={"Origin": "https://evil.example", "X-API-Key": KEY})
        assert "access-control-allow-origin" not in other.headers

    def test_cors_origins_from_a_comma_separated_env(self, monkeypatch: pytest.MonkeyPatch) -> None:
        from app.settings import Settings

        monkeypatch.setenv("TRIFOCAL_CORS_ORIGINS", "https://a.example, https://b.example")
        assert Settings().cors_origins == ["https://a.example", "https://b.example"]
        monkeypatch.setenv("TRIFOCAL_CORS_ORIGINS", "")
        assert Settings().cors_origins == []


class TestSecurityHeaders:
    """Every answer's headers."""

    @pytest.mark.parametrize("path", ["/healthz", "/v1/nope", "/docs", "/openapi.json"])
    def test_nosniff_everywhere_and_no_server_banner(self, make_client: MakeClient,
                                                     path: str) -> None:
        r = make_client().get(path)
        assert r.headers["x-content-type-options"] == "nosniff"
        assert "server" not in r.headers


class TestDocs:
    """GET /docs."""

    def test_docs_page_is_offline(self, make_client: MakeClient) -> None:
        client = make_client()
        html = client.get("/docs").text
        assert "/docs/assets/swagger-ui-bundle.js" in html
        assert "/openapi.json" in html
        assert "http://" not in html and "https://" not in html
        js = client.get("/docs/assets/swagger-ui-bundle.js")
        assert js.status_code == 200 and len(js.content) > 100_000
        assert client.get("/docs/assets/swagger-ui.css").status_code == 200
