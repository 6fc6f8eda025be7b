"""keep_freed_memory: the glibc setting the CPU bench relies on takes effect (in child processes,
so the test process's allocator is left alone)."""

from __future__ import annotations

import subprocess
import sys

import pytest

CHILD = """
import resource, sys, torch
from lerobot_claw import keep_freed_memory
if sys.argv[1] == "keep":
    assert keep_freed_memory() is True and keep_freed_memory() is True  # idempotent
x = torch.empty(64 * 2**20, dtype=torch.uint8); x.fill_(1); del x  # 64 MB: above glibc's mmap cap
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(10):
    y = torch.empty(64 * 2**20, dtype=torch.uint8); y.fill_(1); del y
print(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
"""


def page_faults(mode: str) -> int:
    out = subprocess.run([sys.executable, "-c", CHILD, mode], capture_output=True, text=True, check=True)
    return int(out.stdout.split()[-1])


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc mallopt is Linux-only")
def test_freed_blocks_are_reused_instead_of_faulting_in_again():
    # glibc defaults: every 64 MB block is a fresh mmap, 10 x 16,384 faults of 4 kB pages. Kept:
    # measured 16-49 k in all (the freed block is reused).
    default, kept = page_faults("default"), page_faults("keep")
    assert default > 8 * 16384 and kept < default / 2, (default, kept)
