"""Keeping freed memory in the process, so that large temporary tensors cost no page faults.

glibc's ``malloc`` serves every block above its mmap threshold (128 KiB at first, adjusted
upwards as blocks are freed) with a fresh ``mmap`` and returns it to the kernel on
``free``; the heap's free top is handed back too once it passes the trim threshold. A
training step at batch 1024 allocates and frees dozens of such blocks (MINE's
``[1024, 1024]`` critic matrix alone is 4 MiB), and each new one is page-faulted and zeroed
by the kernel again. Raising both thresholds keeps the freed blocks in the heap for the next
step: the arithmetic is untouched, only where the memory comes from changes. What it saves
per update: docs/costs.md (``python benchmarks/overhead.py --env predator_prey --malloc-defaults``).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import sys

__all__ = ["glibc", "keep_freed_memory"]

# mallopt parameters (<malloc.h>)
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
#: the largest mmap threshold glibc accepts on 64-bit systems (DEFAULT_MMAP_THRESHOLD_MAX)
MMAP_THRESHOLD = 32 * 1024 * 1024
#: free heap top kept before glibc trims it
TRIM_THRESHOLD = 1024 * 1024 * 1024


def keep_freed_memory(enabled: bool = True) -> bool:
    """Sets glibc's mmap threshold to 32 MiB and its trim threshold to 1 GiB for this process.

    Blocks up to 32 MiB then come from the heap and stay there once freed, ready for the
    next allocation of that size; larger ones (the replay buffer's storage) are still
    mapped on their own. The resident memory stays at its peak instead of falling back
    between steps.

    Args:
        enabled (bool): ``False`` leaves glibc's defaults (and returns ``False``). Defaults
            to ``True``.

    Returns:
        whether the thresholds were set: ``False`` off Linux or without glibc (musl,
        macOS, Windows), where nothing changes.

    Examples:
        >>> keep_freed_memory(False)
        False
        >>> import sys
        >>> keep_freed_memory() == (sys.platform == "linux" and glibc() is not None)
        True
    """
    if not enabled:
        return False
    libc = glibc()
    if libc is None:
        return False
    return bool(libc.mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD)) and bool(
        libc.mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD)
    )


def glibc():
    """The process's C library when it is glibc (it has ``gnu_get_libc_version``), else ``None``."""
    if sys.platform != "linux":
        return None
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
    except OSError:
        return None
    if not hasattr(libc, "gnu_get_libc_version") or not hasattr(libc, "mallopt"):
        return None
    return libc
