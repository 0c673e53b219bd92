"""glibc's malloc set for numpy's large temporaries.

The source estimate's likelihood scans work in blocks of a few megabytes, a dozen temporaries
each. glibc serves blocks that size with mmap and gives them back on free (its trim threshold
follows its mmap threshold), so every temporary pays its page faults afresh: the plume's shape
over one block of 400 000 candidate-reading pairs took 23 ms, 9 ms with the blocks kept, and the
estimate on a demo mission's readings 0.86 s, 0.55 s (``benchmarks/estimate_speed.py``). Keeping
such blocks in the heap, and the freed heap in the process, removes them; the peak memory is the
same.
"""
from __future__ import annotations

import ctypes
import os
import sys

M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3  # mallopt's parameters (glibc's malloc.h)
MMAP_THRESHOLD_B = 32 << 20   # blocks below this come from the heap (glibc's dynamic threshold's own ceiling)
TRIM_THRESHOLD_B = 256 << 20  # freed heap kept up to this much
ENVIRONMENT = ("MALLOC_MMAP_THRESHOLD_", "MALLOC_TRIM_THRESHOLD_")  # the user's own choice wins


def keep_large_blocks() -> bool:
    """Tune this process's malloc (Linux with glibc; elsewhere, or where the environment sets
    these, nothing); True when tuned."""
    if not sys.platform.startswith("linux") or any(name in os.environ for name in ENVIRONMENT):
        return False
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):  # a libc without mallopt
        return False
    mallopt.argtypes, mallopt.restype = (ctypes.c_int, ctypes.c_int), ctypes.c_int
    return bool(mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD_B)) and bool(mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD_B))
