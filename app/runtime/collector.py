"""The cyclic garbage collector held off while a bulk request builds and drops its objects.

Process tuning, as the rest of app/runtime: ``paused_gc`` changes a process-wide setting
(``gc.disable``) for as long as any request that asked for it runs. The routers that take
lists of items use it (app/routers/_bulk.py); the collector's thresholds for the server's
start-up objects are ``app.runtime.settle``'s, and independent of this.
"""

from __future__ import annotations

import gc
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager

_paused = 0
_paused_since = 0.0
_paused_lock = threading.Lock()
# Requests that keep overlapping would hold the collector off for good, and with it the
# collection of any reference cycle they leave: past this long, the request that ends
# collects once (over the others' objects too, as the collector would have).
PAUSE_LIMIT_S = 30.0


@contextmanager
def paused_gc() -> Iterator[None]:
    """Hold off the cyclic garbage collector while a bulk request builds and drops its
    objects: 10,000 tensors are some 130,000 nested lists in and 60,000 dicts out, all freed
    by reference counting, and the collector's passes over them cost a third of the JSON
    path (measured: 351 -> 223 ms for the algebraic check of 10,000; 10,000 points to
    transfer, 98 -> 38-48 ms). Counted, so that overlapping requests resume it only when the
    last one ends."""
    global _paused, _paused_since
    with _paused_lock:
        _paused += 1
        if _paused == 1:
            gc.disable()
            _paused_since = time.monotonic()
    try:
        yield
    finally:
        collect = False
        with _paused_lock:
            _paused -= 1
            if _paused == 0:
                gc.enable()
            elif time.monotonic() - _paused_since > PAUSE_LIMIT_S:
                _paused_since, collect = time.monotonic(), True
        if collect:
            gc.collect()
