"""Freed memory stays in the process: a step's large tensors come from the reusable heap, not fresh mmaps."""

from __future__ import annotations

import os
import platform
import subprocess
import sys

import pytest

_PROBE = """
from morph.allocator import keep_freed_memory
import torch
applied = keep_freed_memory()
block = torch.ones(3 << 20)  # 12 MB: above glibc's default mmap threshold (128 KB)
address = block.data_ptr()
heap = [line.split()[0].split("-") for line in open("/proc/self/maps") if line.rstrip().endswith("[heap]")]
print(applied, any(int(low, 16) <= address < int(high, 16) for low, high in heap))
"""


def _probe(keep: bool) -> list[str]:
    env = {**os.environ, "MORPH_KEEP_FREED_MEMORY": "1" if keep else "0"}
    return subprocess.run([sys.executable, "-c", _PROBE], capture_output=True, text=True, check=True,
                          env=env).stdout.split()


@pytest.mark.skipif(platform.system() != "Linux" or platform.libc_ver()[0] != "glibc", reason="glibc only")
def test_large_blocks_come_from_the_heap_where_freed_memory_is_kept():
    assert _probe(keep=True) == ["True", "True"]  # reused after free, never unmapped
    assert _probe(keep=False) == ["False", "False"]  # glibc's default: a fresh mmap, unmapped on free
