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

The service's workers call ``tune()`` when they start serving (the app's lifespan, with
TRIFOCAL_TUNE_MALLOC); the in-process benchmarks call it too, so that they time the core as
the service runs it. The environment wins: with MALLOC_MMAP_THRESHOLD_,
MALLOC_TRIM_THRESHOLD_ or a malloc GLIBC_TUNABLES set, nothing is changed. Elsewhere than on
glibc (musl's mallopt does nothing, macOS has none) it is a no-op.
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
_ENVIRONMENT = ("MALLOC_MMAP_THRESHOLD_", "MALLOC_TRIM_THRESHOLD_")


def _set_by_environment() -> bool:
    return (any(name in os.environ for name in _ENVIRONMENT)
            or "glibc.malloc." in os.environ.get("GLIBC_TUNABLES", ""))


def tune() -> bool:
    """Fix the mmap and trim thresholds of this process's malloc; True when they were set."""
    if not sys.platform.startswith("linux") or _set_by_environment():
        return False
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
    mallopt.restype = ctypes.c_int
    return bool(mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD)
                and mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD))
