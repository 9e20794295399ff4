"""Service settings, read once from ``TRIFOCAL_*`` environment variables."""

from __future__ import annotations

import json
from functools import lru_cache
from typing import Annotated, Literal

from pydantic import Field, SecretStr, field_validator
from pydantic_settings import BaseSettings, NoDecode, SettingsConfigDict

MIB = 1024 * 1024


class Settings(BaseSettings):
    """Every knob of the service; each field ``x`` is read from ``TRIFOCAL_X``."""

    model_config = SettingsConfigDict(env_prefix="TRIFOCAL_", extra="ignore")

    host: str = "127.0.0.1"
    port: Annotated[int, Field(ge=0, le=65535)] = 8000
    workers: Annotated[int, Field(ge=1)] = 1
    log_level: Literal["critical", "error", "warning", "info", "debug", "trace"] = "info"
    max_body_bytes: Annotated[int, Field(ge=1)] = 64 * MIB
    max_batch_items: Annotated[int, Field(ge=1)] = 100_000
    # Points, lines and segments of one estimation together: its work grows with their number
    # (the robust sampler's scoring, the gold-standard fit), so it has its own, lower cap.
    max_correspondences: Annotated[int, Field(ge=1)] = 20_000
    # An empty list keeps CORS closed: no Access-Control-* header is ever sent.
    cors_origins: Annotated[list[str], NoDecode] = Field(default_factory=list)
    api_key: SecretStr | None = None
    request_timeout_s: Annotated[float, Field(gt=0)] = 30.0
    # Uvicorn has no timeout for a body that never finishes; the body-limit middleware has.
    body_timeout_s: Annotated[float, Field(gt=0)] = 10.0
    keep_alive_s: Annotated[int, Field(ge=1)] = 5
    # uvicorn's HTTP/1.1 parser. httptools drops the body of a request that asks for an h2c
    # upgrade (the JDK HttpClient's default on http://; uvicorn#2722), h11 answers it.
    http: Literal["h11", "httptools"] = "h11"
    # With several workers, spread new connections by load (app/accepting.py); off: each
    # goes to whichever worker wakes first, as uvicorn alone does.
    balance_connections: bool = True
    # Freeze the worker's start-up objects out of the garbage collector's passes and collect
    # its youngest generation less often (app/collector.py); off: CPython's defaults.
    settle_gc: bool = True
    # The echo routes of /v1/_baseline (app/routers/baseline.py), for bench/ only.
    benchmark_routes: bool = False

    @field_validator("cors_origins", mode="before")
    @classmethod
    def _split_origins(cls, value: object) -> object:
        # "https://a.example, https://b.example" as well as a JSON list.
        if isinstance(value, str):
            text = value.strip()
            if text.startswith("["):
                return json.loads(text)
            return [part.strip() for part in text.split(",") if part.strip()]
        return value

    @field_validator("api_key", mode="before")
    @classmethod
    def _empty_key_is_none(cls, value: object) -> object:
        # TRIFOCAL_API_KEY="" means "no key", not "the empty key".
        if isinstance(value, str) and value == "":
            return None
        return value


@lru_cache(maxsize=1)
def get_settings() -> Settings:
    """The settings of this process, read from the environment on first use."""
    return Settings()
