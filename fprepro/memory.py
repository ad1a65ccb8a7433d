"""Freed memory kept for reuse: the allocator setting of every process that simulates (beyond the paper).

Every simulated frame allocates the same few megabytes of temporaries (28,800 LiDAR rays, ~300,000
free-space samples of the egocentric map, MPPI's rollouts) and frees them again.  glibc's ``malloc``
serves blocks above a threshold (128 KiB at first) with ``mmap`` and returns freed space at the top of
the heap to the system, so each frame faults its pages in anew: a full reproduction took 738 M minor
page faults and 1,492 s of system time, and perception ran twice as slow under load.
:func:`keep_freed_memory` raises both thresholds (``mallopt``), so freed blocks stay in the heap and the
next frame reuses them.  It changes no result, only where memory comes from; it is a no-op where the C
library is not glibc.
"""
from __future__ import annotations

import ctypes
import ctypes.util

M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3        # glibc's mallopt parameters (malloc.h)
MMAP_THRESHOLD = 32 * 1024 * 1024                  # glibc's largest (64-bit): blocks below it come from the heap
TRIM_THRESHOLD = 1024 * 1024 * 1024                # free heap kept before any is given back


def keep_freed_memory() -> bool:
    """Keep freed blocks of up to 32 MiB in this process's heap for reuse; True where it took effect."""
    name = ctypes.util.find_library("c")
    try:
        libc = ctypes.CDLL(name) if name else None
        mallopt = libc.mallopt if libc is not None else None
    except (OSError, AttributeError):
        return False
    if mallopt is None:
        return False
    return bool(mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD)) and bool(mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD))
