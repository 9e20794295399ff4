"""app.runtime.allocator: the malloc thresholds the service's workers fix, and the trim after a
large request (each case in a fresh interpreter, whose malloc has not been tuned yet), read
back through glibc's mallinfo2 and the process's RSS."""

import ctypes
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from app.runtime import allocator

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
from app.runtime import allocator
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


class TestTune:
    @glibc
    def test_tuned_malloc_keeps_blocks_on_the_heap(self):
        untuned, tuned = probe(False), probe(True)
        assert tuned["tuned"] is True
        # glibc's default maps a 4 MB array; tuned, it comes from the heap
        assert untuned["mapped"] >= 4 << 20
        assert tuned["mapped"] < 4 << 20
        # 40 MB freed at the top of the heap stays there (below TRIM_THRESHOLD) for the
        # next block
        assert tuned["heap_after_free"] >= 40 << 20
        assert untuned["heap_after_free"] < 40 << 20

    @glibc
    @pytest.mark.parametrize("env", [{"MALLOC_TRIM_THRESHOLD_": "131072"},
                                     {"MALLOC_ARENA_MAX": "4"},
                                     {"MALLOC_MMAP_THRESHOLD_": "131072"},
                                     {"GLIBC_TUNABLES": "glibc.malloc.trim_threshold=131072"}])
    def test_the_environment_wins(self, env):
        r = probe(True, **env)
        assert r["tuned"] is False
        assert r["mapped"] >= 4 << 20          # as glibc's defaults (or the environment's) say

    def test_no_glibc_is_no_tuning(self, monkeypatch):
        monkeypatch.setattr(allocator.sys, "platform", "darwin")
        assert allocator.tune() is False


# What tune() costs in memory, and what trim() gives back: 4 threads (as the pool's threads
# parse and compute large requests) each hold 50 x 1 MiB at once, then free it; RSS read after
# the threads end, and again after trim(). The threads call malloc themselves, and wait for
# each other while they hold their blocks: then each thread has an arena of its own (glibc
# hands an exited thread's arena to the next new thread, so threads that ran one after another,
# as under load, shared one), and its freed blocks lie at the top of that arena, which
# malloc_trim never gives back (it gives back the free pages inside an arena, and the top of
# the main one). With numpy's arrays instead, some small block of numpy or of the interpreter
# could be left above a thread's freed ones, and trim then gave back that arena's share:
# +55 to +106 MiB after the trim, from run to run.
TRIM_PROBE = """
import ctypes, json, sys, threading
sys.path.insert(0, {root!r})
from app.runtime import allocator
def rss():
    for line in open("/proc/self/status"):
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) // 1024
allocator.tune(arena_max={arena_max})
libc = ctypes.CDLL(None)
libc.malloc.restype = ctypes.c_void_p
libc.malloc.argtypes = (ctypes.c_size_t,)
libc.free.argtypes = (ctypes.c_void_p,)
start = rss()
held = threading.Barrier(4)
def work():
    blocks = [libc.malloc(1 << 20) for _ in range(50)]   # below the mmap threshold
    for p in blocks:
        ctypes.memset(p, 1, 1 << 20)
    held.wait()
    for p in reversed(blocks):
        libc.free(p)
threads = [threading.Thread(target=work) for _ in range(4)]
for t in threads:
    t.start()
for t in threads:
    t.join()
kept = rss()
trimmed = allocator.trim()
print(json.dumps({{"start": start, "kept": kept, "after_trim": rss(), "trimmed": trimmed}}))
"""


def trim_probe(arena_max: int) -> dict:
    out = subprocess.run([sys.executable, "-c", TRIM_PROBE.format(root=str(ROOT),
                                                                  arena_max=arena_max)],
                         capture_output=True, text=True, check=True, timeout=60,
                         env={k: v for k, v in os.environ.items()
                              if not k.startswith(("MALLOC_", "GLIBC_TUNABLES"))})
    result: dict = json.loads(out.stdout)
    return result


class TestTrim:
    @glibc
    def test_freed_memory_of_every_thread_returns_with_one_arena(self):
        one = trim_probe(arena_max=1)
        assert one["trimmed"] is True
        assert one["after_trim"] - one["start"] < 10, one

    @glibc
    def test_the_harm_it_bounds_an_arena_per_thread_keeps_its_freed_memory(self):
        # glibc's arenas (arena_max=0): each thread's keeps the 50 MiB it freed (below the
        # trim threshold), and malloc_trim does not give back an arena's top: +200 MiB kept,
        # +150 to +200 after the trim in 19 runs, 3 at a time (one thread had left a small
        # block above its freed ones once); one arena: +0 and +0
        many = trim_probe(arena_max=0)
        assert many["kept"] - many["start"] > 150, many
        assert many["after_trim"] - many["start"] > 100, many

    def test_no_glibc_is_no_trim(self, monkeypatch):
        monkeypatch.setattr(allocator.sys, "platform", "darwin")
        assert allocator.trim() is False
