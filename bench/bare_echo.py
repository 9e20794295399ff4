"""A bare FastAPI app: the yardstick of the front's cost (issue 26).

Each route validates the request model of one service route with pydantic and returns it;
no middleware, no settings, FastAPI's and uvicorn's defaults (httptools and uvloop when
installed, as ``uvicorn bench.bare_echo:app`` picks them). bench/front_bench.py runs it
beside the service in the same run:

    .venv/bin/python -m uvicorn bench.bare_echo:app --port 18110 --log-level warning
"""

from __future__ import annotations

from collections.abc import Awaitable, Callable

from fastapi import FastAPI
from pydantic import BaseModel

from api_schemas import (
    FundamentalFromCamerasRequest,
    LineTransferRequest,
    TensorCheckRequest,
    TrifocalFromCamerasRequest,
)

# path -> the request model of the service route whose body it validates and returns
ECHOES = {
    "/echo-from-cameras": TrifocalFromCamerasRequest,
    "/echo-fundamental": FundamentalFromCamerasRequest,
    "/echo-transfer-lines": LineTransferRequest,
    "/echo-check": TensorCheckRequest,
}


def echo_of(model: type[BaseModel]) -> Callable[..., Awaitable[BaseModel]]:
    """``async def echo(body: model) -> model: return body``, for any model."""
    async def echo(body: BaseModel) -> BaseModel:
        return body

    echo.__annotations__ = {"body": model, "return": model}
    return echo


app = FastAPI()
for path, model in ECHOES.items():
    app.post(path, name=path.strip("/").replace("-", "_"))(echo_of(model))
