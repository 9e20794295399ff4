"""A bare FastAPI app: the yardstick of the front's cost (issue 26).

Each route validates the request model of one service route with pydantic and returns it;
no middleware, no settings, FastAPI's and uvicorn's defaults (httptools and uvloop when
installed, as ``uvicorn bench.bare_echo:app`` picks them). bench/front_bench.py runs it
beside the service in the same run:

    .venv/bin/python -m uvicorn bench.bare_echo:app --port 18110 --log-level warning
"""

from __future__ import annotations

from fastapi import FastAPI

from api_schemas import (
    FundamentalFromCamerasRequest,
    LineTransferRequest,
    TensorCheckRequest,
    TrifocalFromCamerasRequest,
)

app = FastAPI()


@app.post("/echo-from-cameras")
async def echo_from_cameras(body: TrifocalFromCamerasRequest) -> TrifocalFromCamerasRequest:
    return body


@app.post("/echo-fundamental")
async def echo_fundamental(body: FundamentalFromCamerasRequest) -> FundamentalFromCamerasRequest:
    return body


@app.post("/echo-transfer-lines")
async def echo_transfer_lines(body: LineTransferRequest) -> LineTransferRequest:
    return body


@app.post("/echo-check")
async def echo_check(body: TensorCheckRequest) -> TensorCheckRequest:
    return body
