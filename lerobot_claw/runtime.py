"""Process-level settings for fast CPU training (no model code)."""

from __future__ import annotations

import ctypes
import sys

_M_TRIM_THRESHOLD, _M_MMAP_MAX = -1, -4  # glibc <malloc.h> mallopt parameters
_kept = False


def keep_freed_memory() -> bool:
    """Makes glibc's malloc serve every allocation from its heap and never return freed memory to
    the OS. Returns whether the setting is (now) active; False off glibc (macOS, musl, Windows).

    Why: a CLAW training step at the paper size allocates and frees attention tensors of tens of
    MB per block. By default each one above the mmap threshold is a fresh mmap whose pages fault in
    (zeroed) on first touch, and the page faults cost a large share of a CPU step's time. With the
    heap kept, the faults stop after the first step (figures: docs/log/2026-12-12-model-speed.md).
    The cost is that the process keeps its peak memory until it exits, which a training process
    does anyway.
    """
    global _kept
    if _kept:
        return True
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL("libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    _kept = bool(mallopt(_M_MMAP_MAX, 0)) and bool(mallopt(_M_TRIM_THRESHOLD, 2**31 - 1))
    return _kept
