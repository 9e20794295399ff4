"""The request mix of the load and fault runs: every geometry route, with bodies that give 200.

The bodies are the request examples of the committed openapi.json (what /docs shows), plus a
check of a tensor that is *not* trifocal, which runs the distance minimisation (the heaviest
single-tensor route, tens of ms), and a 8-tensor batch check.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .service import ROOT


@dataclass(frozen=True)
class Call:
    name: str
    method: str
    path: str
    body: bytes | None

    def lua(self) -> str:
        body = "nil" if self.body is None else _lua_string(self.body.decode())
        return f'{{"{self.method}", "{self.path}", {body}}}'


def _lua_string(text: str) -> str:
    level = "=" * 3
    assert f"]{level}]" not in text
    return f"[{level}[{text}]{level}]"


def _dump(body: object) -> bytes:
    return json.dumps(body, separators=(",", ":")).encode()


@lru_cache(maxsize=1)
def examples() -> dict[str, bytes]:
    """path -> request example of the committed openapi.json, for every geometry route."""
    doc = json.loads((ROOT / "openapi.json").read_text())
    schemas = doc["components"]["schemas"]
    out: dict[str, bytes] = {}
    for path, operations in doc["paths"].items():
        post = operations.get("post")
        if post is None:
            continue
        ref = post["requestBody"]["content"]["application/json"]["schema"]["$ref"]
        out[path] = _dump(schemas[ref.rsplit("/", 1)[1]]["examples"][0])
    return out


@lru_cache(maxsize=1)
def mix() -> tuple[Call, ...]:
    rng = np.random.default_rng(20261213)
    noisy = np.round(rng.normal(size=(3, 3, 3)), 4).tolist()
    batch = np.round(rng.normal(size=(8, 3, 3, 3)), 4).tolist()
    calls = [Call(path.removeprefix("/v1/"), "POST", path, body)
             for path, body in sorted(examples().items())]
    calls += [
        Call("trifocal/check (not trifocal: distance search)", "POST", "/v1/trifocal/check",
             _dump({"tensor": noisy})),
        Call("trifocal/check/batch (8 tensors)", "POST", "/v1/trifocal/check/batch",
             _dump({"tensors": batch})),
        Call("healthz", "GET", "/healthz", None),
    ]
    return tuple(calls)


def large_transfer() -> Call:
    """A body of about 100 kB (2,000 lines to transfer): one request shows in a worker's
    rchar (bench/faults, tests/reliability/test_determinism.py)."""
    example = json.loads(examples()["/v1/trifocal/transfer/lines"])
    rng = np.random.default_rng(11)
    lines = np.round(rng.normal(size=(2000, 2, 3)), 6).tolist()
    body = {"tensor": example["tensor"], "lines_j": [a for a, _ in lines],
            "lines_k": [b for _, b in lines]}
    return Call("transfer/lines ×2000", "POST", "/v1/trifocal/transfer/lines",
                json.dumps(body).encode())


def wrk_script(calls: tuple[Call, ...] = ()) -> str:
    """A wrk Lua script that rotates over ``calls`` (each thread from its own offset) and
    prints one line ``WRKJSON {...}`` with the totals, errors and latency percentiles."""
    calls = calls or mix()
    entries = ",\n  ".join(c.lua() for c in calls)
    return LUA.replace("@CALLS@", entries)


LUA = r"""
local calls = {
  @CALLS@
}
local n = #calls
local headers = {["Content-Type"] = "application/json"}
local threads = {}
local created = 0

function setup(thread)
  thread:set("offset", created)
  created = created + 1
  table.insert(threads, thread)
end

function init(args)
  i = (offset * 7) % n
  prepared = {}
  for k, c in ipairs(calls) do
    if c[3] == nil then
      prepared[k] = wrk.format(c[1], c[2], {})
    else
      prepared[k] = wrk.format(c[1], c[2], headers, c[3])
    end
  end
end

function request()
  i = (i % n) + 1
  return prepared[i]
end

function done(summary, latency, requests)
  local e = summary.errors
  io.write(string.format(
    'WRKJSON {"requests": %d, "duration_us": %d, "bytes": %d, "connect_errors": %d, ' ..
    '"read_errors": %d, "write_errors": %d, "status_errors": %d, "timeouts": %d, ' ..
    '"p50_us": %d, "p90_us": %d, "p99_us": %d, "max_us": %d, "mean_us": %.1f}\n',
    summary.requests, summary.duration, summary.bytes, e.connect, e.read, e.write,
    e.status, e.timeout, latency:percentile(50), latency:percentile(90),
    latency:percentile(99), latency.max, latency.mean))
end
"""
