"""Keep freed memory in the process, so that a step does not page-fault its tensors in again.

Why: a CPU step allocates and frees tens of MB of tensors. glibc's malloc serves a block above its
mmap threshold (128 KB, adapting up to 32 MB) with a fresh ``mmap`` and unmaps it on free, and
returns the top of its heap to the OS beyond its trim threshold, so the next step faults the same
memory in again, a page at a time (each fault is a trap and a zeroed 4 KB page; in a virtual
machine an expensive one). Measured on the body at 4 × 256² on a 2-core VM: 0 to 10,000 minor
faults per step (8687, 7530, 1, 0, 1, 1, 10000, 0, 6318, 2076) and a median step of 245 ms; with
the settings below 0 to 53 faults and 162 ms. The cost is that memory a run freed stays reserved
by the process (its peak is unchanged); ``MORPH_KEEP_FREED_MEMORY=0`` turns this off.

Only glibc has ``mallopt``; elsewhere (macOS, musl) nothing is changed.
"""

from __future__ import annotations

import ctypes
import os

__all__ = ["keep_freed_memory", "keeps_freed_memory"]

# glibc's mallopt parameters (malloc.h)
_M_TRIM_THRESHOLD, _M_TOP_PAD, _M_MMAP_THRESHOLD = -1, -2, -3
#: the largest mmap threshold glibc accepts on 64-bit (HEAP_MAX_SIZE / 2): larger blocks are
#: still mapped per allocation (the hash grid reuses its own large buffers for that reason)
MMAP_THRESHOLD = 32 << 20
TRIM_THRESHOLD = 1 << 30  # free memory kept at the top of the heap
TOP_PAD = 64 << 20  # extra heap grown at a time

_applied: bool | None = None


def keep_freed_memory() -> bool:
    """Tell glibc's malloc to keep freed memory for reuse (once per process); True where it did."""
    global _applied
    if _applied is not None:
        return _applied
    _applied = False
    if os.environ.get("MORPH_KEEP_FREED_MEMORY", "1") == "0":
        return False
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):  # not glibc
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    _applied = all(mallopt(option, value) == 1 for option, value in (
        (_M_MMAP_THRESHOLD, MMAP_THRESHOLD), (_M_TRIM_THRESHOLD, TRIM_THRESHOLD), (_M_TOP_PAD, TOP_PAD)))
    return _applied


def keeps_freed_memory() -> bool:
    """Whether :func:`keep_freed_memory` has been applied in this process (changes nothing)."""
    return _applied is True
