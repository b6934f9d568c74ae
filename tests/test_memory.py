"""keep_freed_memory: glibc's malloc serves blocks up to 32 MiB from the heap once it is called."""

from __future__ import annotations

import subprocess
import sys

import pytest

from torchrl_pmic.experiments.memory import glibc

# A fresh interpreter allocates one 8 MiB block and reports whether glibc mapped it on its own
# (mallinfo2's hblks counts the blocks served by mmap).
PROBE = """
import ctypes, sys
from torchrl_pmic.experiments.memory import glibc, keep_freed_memory
libc = glibc()
class Info(ctypes.Structure):
    _fields_ = [(name, ctypes.c_size_t) for name in ("arena", "ordblks", "smblks", "hblks", "hblkhd",
                                                     "usmblks", "fsmblks", "uordblks", "fordblks", "keepcost")]
libc.mallinfo2.restype = Info
libc.malloc.restype = ctypes.c_void_p
libc.free.argtypes = [ctypes.c_void_p]
if sys.argv[1] == "keep":
    assert keep_freed_memory()
elif sys.argv[1] == "disabled":
    assert keep_freed_memory(False) is False
before = libc.mallinfo2().hblks
block = libc.malloc(8 * 1024 * 1024)
print(libc.mallinfo2().hblks - before)
libc.free(block)
"""

glibc_only = pytest.mark.skipif(
    glibc() is None or not hasattr(glibc(), "mallinfo2"), reason="needs glibc >= 2.33 (mallinfo2)"
)


def _mapped_blocks(mode: str) -> int:
    out = subprocess.run([sys.executable, "-c", PROBE, mode], capture_output=True, text=True, check=True)
    return int(out.stdout.strip())


@glibc_only
def test_an_8_mib_block_is_mapped_by_default_and_comes_from_the_heap_once_kept():
    assert _mapped_blocks("default") == 1
    assert _mapped_blocks("keep") == 0


@glibc_only
def test_disabled_changes_nothing_and_says_so():
    assert _mapped_blocks("disabled") == 1  # glibc's defaults: the block is mapped on its own
