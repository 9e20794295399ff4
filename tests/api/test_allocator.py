"""app.allocator: the malloc thresholds the service's workers fix (each case in a fresh
interpreter, whose malloc has not been tuned yet), read back through glibc's mallinfo2."""

import ctypes
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from app import allocator, main

ROOT = Path(__file__).resolve().parents[2]

glibc = pytest.mark.skipif(
    not sys.platform.startswith("linux") or not hasattr(ctypes.CDLL(None), "mallinfo2"),
    reason="needs glibc's mallinfo2")

# Allocates 4 MB (above glibc's initial 128 KB mmap threshold), then 20 x 2 MB freed again,
# and prints what tune() returned and mallinfo2's mapped bytes and heap size at each step.
PROBE = """
import ctypes, json, sys
import numpy as np
sys.path.insert(0, {root!r})
from app import allocator
class Info(ctypes.Structure):
    _fields_ = [(n, ctypes.c_size_t) for n in ("arena", "ordblks", "smblks", "hblks",
                "hblkhd", "usmblks", "fsmblks", "uordblks", "fordblks", "keepcost")]
libc = ctypes.CDLL(None)
libc.mallinfo2.restype = Info
tuned = allocator.tune() if {tune} else None
before = libc.mallinfo2().hblkhd
a = np.ones(4 << 17)
mapped = libc.mallinfo2().hblkhd - before
blocks = [np.ones(2 << 17) for _ in range(20)]
del blocks
print(json.dumps({{"tuned": tuned, "mapped": mapped, "heap_after_free": libc.mallinfo2().arena}}))
"""


def probe(tune: bool, **env: str) -> dict:
    out = subprocess.run([sys.executable, "-c", PROBE.format(root=str(ROOT), tune=tune)],
                         capture_output=True, text=True, check=True, timeout=60,
                         env={**{k: v for k, v in os.environ.items()
                                 if not k.startswith(("MALLOC_", "GLIBC_TUNABLES"))}, **env})
    result: dict = json.loads(out.stdout)
    return result


@glibc
def test_tuned_malloc_keeps_blocks_on_the_heap():
    untuned, tuned = probe(False), probe(True)
    assert tuned["tuned"] is True
    # glibc's default maps a 4 MB array; tuned, it comes from the heap
    assert untuned["mapped"] >= 4 << 20
    assert tuned["mapped"] < 4 << 20
    # 40 MB freed at the top of the heap stays there (below TRIM_THRESHOLD) for the next block
    assert tuned["heap_after_free"] >= 40 << 20
    assert untuned["heap_after_free"] < 40 << 20


@glibc
@pytest.mark.parametrize("env", [{"MALLOC_TRIM_THRESHOLD_": "131072"},
                                 {"MALLOC_MMAP_THRESHOLD_": "131072"},
                                 {"GLIBC_TUNABLES": "glibc.malloc.trim_threshold=131072"}])
def test_the_environment_wins(env):
    r = probe(True, **env)
    assert r["tuned"] is False
    assert r["mapped"] >= 4 << 20          # as glibc's defaults (or the environment's) say


def test_a_serving_app_tunes_its_process_and_create_app_does_not(monkeypatch):
    calls = []
    monkeypatch.setattr(allocator, "tune", lambda: calls.append(1) or True)
    app = main.create_app()
    assert calls == []                      # create_app has no side effect
    with TestClient(app):                   # the lifespan: a worker starts serving
        assert calls == [1]
    with TestClient(main.create_app(main.Settings(tune_malloc=False))):
        assert calls == [1]


def test_no_mallopt_is_no_tuning(monkeypatch):
    monkeypatch.setattr(allocator.sys, "platform", "darwin")
    assert allocator.tune() is False
