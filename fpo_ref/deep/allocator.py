"""Keep freed memory in glibc's heap, so that the update's large temporaries do not page-fault.

A Table-1 minibatch allocates and frees dozens of 1 MB activation and gradient buffers per step
(4,000 x 64 float32). glibc's ``malloc`` serves blocks above its mmap threshold with fresh
``mmap`` pages and hands trimmed heap memory back to the kernel, so each such buffer costs about
256 page faults when it is touched. Raising the mmap and trim thresholds keeps the memory in the
process: measured by ``benchmarks/update_cost.py``, a minibatch step takes about 20% less time
(results/benchmarks/update_cost.txt). Results are unchanged bit for bit: only where memory comes
from differs. On other C libraries this is a no-op.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import functools
import os
import sys

__all__ = ["tune_allocator"]

_M_TRIM_THRESHOLD = -1  # glibc's <malloc.h> parameter numbers
_M_MMAP_THRESHOLD = -3
_MMAP_THRESHOLD = 1 << 30  # 1 GiB: every buffer of the update comes from the heap
_TRIM_THRESHOLD = (1 << 31) - 1  # never trim the heap top back to the kernel


@functools.cache
def tune_allocator() -> bool:
    """Raise glibc's mmap and trim thresholds for this process; ``True`` if it was applied."""
    if not sys.platform.startswith("linux") or os.environ.get("FPO_REF_TUNE_ALLOCATOR") == "0":
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):  # musl and others have no mallopt
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    mmap_ok = bool(mallopt(_M_MMAP_THRESHOLD, _MMAP_THRESHOLD))
    return mmap_ok and bool(mallopt(_M_TRIM_THRESHOLD, _TRIM_THRESHOLD))
