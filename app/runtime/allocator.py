"""glibc's malloc thresholds, fixed for a service whose work is numpy over blocks of items.

The geometry core walks a large batch block by block (``app.geometry._kernels``), and each
block makes and drops numpy temporaries of a few hundred KB to a few MB. glibc starts with an
mmap threshold of 128 KB, which it raises to the largest mapping freed so far, and gives the
top of the heap back to the system whenever more than twice that is free there. Until one
large array has been freed, each block's temporaries are mapped and unmapped, or the heap
shrinks after every block, and every block then faults its pages in again. Measured in
fresh interpreters with and without ``tune()``, alternating (6-8 pairs; ns per item):

  the 42 constraints, 100,000 tensors     1,176 -> 1,051  (0.90x)
  construction of 10,000 tensors            419 -> 281    (0.65x)
  three_views (tensor, epipoles, F's), 10,000   0.84x
  the 42 constraints and the algebraic check at 10,000, construction at 100,000:
  unchanged within the noise (0.998x, 1.007x, 1.03x)

With fixed thresholds every allocation below MMAP_THRESHOLD comes from the heap, and the heap
shrinks only when TRIM_THRESHOLD is free at its top: a worker keeps that much freed memory and
more (what lies below live blocks) for its next request. Measured: a 1-worker server's RSS,
65 MiB idle, was 170-240 MiB after check/batch requests of 100,000 tensors in .npy, with and
without the distance, against 155 MiB with the trim threshold left at 128 KiB by the
environment (docs/performance.md has the other cases). A trim threshold of 32 MiB had kept 126 MiB
but lost the gain at 100,000 (0.996x).
Arrays of MMAP_THRESHOLD or more (a bulk request's largest) are still mapped, and returned
to the system when freed.

What a worker keeps is TRIM_THRESHOLD per malloc *arena*, not per process: each thread of
the pool that parses or computes a request allocates from an arena of its own (glibc makes
up to 8 per CPU), each keeps up to that much freed memory at its top, and glibc's
malloc_trim gives back the top of the main arena only (and the free pages inside every arena).
Measured before: 12 refused 64 MiB uploads left a 1-worker server +39 to +63 MiB, six retried
requests past the deadline +49 to +179 MiB; in one process, 4 threads that each held 50 MiB of
1 MiB blocks at once, then freed them, kept +200 MiB, +150 to +200 MiB after malloc_trim
(tests/api/test_allocator.py; with numpy's arrays +55 to +106 MiB after it, as numpy's small
blocks happened to lie above a thread's freed ones or not). With one arena (``arena_max``,
TRIFOCAL_MALLOC_ARENA_MAX, 1 by default: the threads allocate under the GIL, so they hardly
ever contend for it) the same threads keep +0 (their 200 MiB freed at the top of one heap,
past its trim threshold), and what stays below that threshold goes with ``trim()``.
``trim()`` (malloc_trim(0): the heap's free top given back, and the free pages inside it) is
what the workers call once their requests with a large body are over
(TRIFOCAL_TRIM_AFTER_BYTES, app.runtime.worker.TrimAfterLarge), so that the memory of large or
refused requests returns when they end, while the blocks of one request, and requests sent back
to back, still reuse their freed memory.

The service's workers call ``tune()`` before they build their app (app.runtime.worker, with
TRIFOCAL_TUNE_MALLOC); the in-process benchmarks call it too, so that they time the core as
the service runs it. The environment wins: with MALLOC_MMAP_THRESHOLD_,
MALLOC_TRIM_THRESHOLD_, MALLOC_ARENA_MAX or a malloc GLIBC_TUNABLES set, nothing is changed.
Elsewhere than on glibc (musl's mallopt does nothing, macOS has none) it is a no-op.
"""

from __future__ import annotations

import ctypes
import os
import sys

# glibc's largest mmap threshold on 64-bit systems (DEFAULT_MMAP_THRESHOLD_MAX)
MMAP_THRESHOLD = 32 << 20
TRIM_THRESHOLD = 64 << 20
# malloc.h
_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3
_M_ARENA_MAX = -8
_ENVIRONMENT = ("MALLOC_MMAP_THRESHOLD_", "MALLOC_TRIM_THRESHOLD_", "MALLOC_ARENA_MAX")


def _set_by_environment() -> bool:
    return (any(name in os.environ for name in _ENVIRONMENT)
            or "glibc.malloc." in os.environ.get("GLIBC_TUNABLES", ""))


def _libc() -> ctypes.CDLL | None:
    if not sys.platform.startswith("linux"):
        return None
    try:
        return ctypes.CDLL(None)
    except OSError:
        return None


def tune(arena_max: int = 1) -> bool:
    """Fix the mmap and trim thresholds of this process's malloc, and with ``arena_max`` > 0
    its number of arenas (call it before threads allocate); True when they were set."""
    libc = _libc()
    if libc is None or _set_by_environment() or not hasattr(libc, "mallopt"):
        return False
    mallopt = libc.mallopt
    mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
    mallopt.restype = ctypes.c_int
    return bool(mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD)
                and mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD)
                and (arena_max <= 0 or mallopt(_M_ARENA_MAX, arena_max)))


def trim() -> bool:
    """Give the freed memory of every malloc arena back to the system (malloc_trim(0));
    True when some was. A no-op elsewhere than on glibc."""
    libc = _libc()
    if libc is None or not hasattr(libc, "malloc_trim"):
        return False
    malloc_trim = libc.malloc_trim
    malloc_trim.argtypes = (ctypes.c_size_t,)
    malloc_trim.restype = ctypes.c_int
    return bool(malloc_trim(0))
