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
    # Bodies of the batch routes (check/batch, the transfers); every other route takes a
    # fixed-size body of a few KB, and at most max_single_body_bytes.
    max_body_bytes: Annotated[int, Field(ge=1)] = 64 * MIB
    max_single_body_bytes: Annotated[int, Field(ge=1)] = 256 * 1024
    max_batch_items: Annotated[int, Field(ge=1)] = 100_000
    # Points, lines and segments of one estimation together: its work grows with their number
    # (the robust sampler's scoring, the gold-standard fit), so it has its own, lower cap.
    max_correspondences: Annotated[int, Field(ge=1)] = 20_000
    # An empty list keeps CORS closed: no Access-Control-* header is ever sent.
    cors_origins: Annotated[list[str], NoDecode] = Field(default_factory=list)
    api_key: SecretStr | None = None
    request_timeout_s: Annotated[float, Field(gt=0)] = 30.0
    # uvicorn has no timeout for a request's head or body, nor a cap on connections; the
    # service's protocol has (app/runtime/protocol.py).
    head_timeout_s: Annotated[float, Field(gt=0)] = 5.0
    body_timeout_s: Annotated[float, Field(gt=0)] = 10.0
    keep_alive_s: Annotated[int, Field(ge=1)] = 5
    # open connections per worker; past it a new one is answered 503 and closed
    max_connections: Annotated[int, Field(ge=1)] = 1000
    # What python -m app changes in its processes (app/runtime/; create_app changes nothing).
    # The event loop of every worker.
    event_loop: Literal["uvloop", "asyncio"] = "uvloop"
    # numpy's BLAS threads per worker, unless OPENBLAS_NUM_THREADS, OMP_NUM_THREADS or
    # MKL_NUM_THREADS say otherwise (app/runtime/__init__.py).
    blas_threads: Annotated[int, Field(ge=1)] = 1
    # Freeze the worker's start-up objects out of the garbage collector's passes and collect
    # its youngest generation every gc_first_generation allocations (app/runtime/settle.py);
    # off: CPython's defaults.
    settle_gc: bool = True
    gc_first_generation: Annotated[int, Field(ge=1)] = 10_000
    # Fix glibc's malloc thresholds when a worker starts (app/runtime/allocator.py); off:
    # glibc's defaults (or the MALLOC_* environment).
    tune_malloc: bool = True
    # With tune_malloc, the malloc arenas of a worker: 1, every thread's freed memory can be
    # given back (trim_after_bytes); 0: glibc's default (8 per CPU).
    malloc_arena_max: Annotated[int, Field(ge=0)] = 1
    # Once a worker has served no request whose body had at least this many bytes for
    # trim_idle_s, give malloc's freed memory back to the system (app/runtime/worker.py);
    # 0: never. Each trim makes the next large request fault its pages in again: trims cost
    # at most one such re-fault per trim_idle_s.
    trim_after_bytes: Annotated[int, Field(ge=0)] = 1 * MIB
    trim_idle_s: Annotated[float, Field(gt=0)] = 10.0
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
