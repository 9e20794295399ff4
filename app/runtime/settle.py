"""Python's cyclic garbage collector, set for a server whose start-up objects live as long as it.

A worker holds some 75,000 objects once it has built its app (FastAPI's routes and models,
pydantic's validators, numpy, uvicorn). With the collector's defaults, a full collection
walks all of them: measured in a 1-worker server under wrk (16 connections) on
/v1/trifocal/from-cameras, one full collection every 1,900 requests or so, each 20-25 ms,
with the young generations collected every 14 requests: about 20 us of collector per
request, and a 99th-percentile latency of 24-32 ms set by those pauses, against a median of
8 ms.

``settle()``, once a worker has built its app (app.runtime.worker, with TRIFOCAL_SETTLE_GC),
collects once, moves every object then alive out of the collector's reach (``gc.freeze``:
they are never examined or freed again, which for start-up objects is what they need) and
raises the first generation's threshold to ``first_generation`` (TRIFOCAL_GC_FIRST_GENERATION,
10,000 against CPython's 700), so that the objects of the requests in flight are examined
less often; most of what a request allocates is freed by reference counting before any
collection comes. Measured the same way (bench/http_bench.py's collector part, in turns with
CPython's defaults), the 99th percentile of from-cameras fell to 9-15 ms, that of check from
27-37 ms to 13-20 ms.

What it could harm: garbage in reference cycles made by requests waits longer for its
collection (at most ``first_generation`` net allocations of containers, then the usual
generations), and start-up objects that become garbage are never freed. Both bounded:
tests/api/test_collector.py runs a stream of cycle-making requests against a settled worker
and checks that its memory stays flat.

The bulk routes hold the collector off while they build and drop their objects
(``app.runtime.collector.paused_gc``); that is independent of these settings.
"""

from __future__ import annotations

import gc

# allocations (less deallocations) of container objects between two collections of the
# youngest generation; CPython's default is 700
FIRST_GENERATION = 10_000


def settle(first_generation: int = FIRST_GENERATION) -> None:
    """Collect, freeze what is alive, set the first generation's threshold."""
    gc.collect()
    gc.freeze()
    _, second, third = gc.get_threshold()
    gc.set_threshold(first_generation, second, third)
