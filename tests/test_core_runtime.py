"""keep_freed_memory: the glibc settings the CPU bench relies on are made, succeed, and stay made.

What the setting is worth in page faults and step time depends on the kernel's memory reclaim, so
it is measured in bench/bench_claw_train_step.py (--default_malloc gives the A/B), never asserted
here. These tests check what holds on every glibc machine: which mallopt calls are made, that a
failing call is reported as not kept, and — in a child process, so the test process's allocator is
left alone — that a 64 MB block is then served from the heap (no mmap) and kept after free.
"""

from __future__ import annotations

import subprocess
import sys

import pytest

from lerobot_claw import runtime

linux_only = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc mallopt is Linux-only")


class FakeLibc:
    def __init__(self, result: int = 1):
        self.calls: list[tuple[int, int]] = []
        self.result = result

    def mallopt(self, param: int, value: int) -> int:
        self.calls.append((param, value))
        return self.result


@pytest.fixture
def fake_libc(monkeypatch):
    fake = FakeLibc()
    monkeypatch.setattr(runtime, "_kept", False)
    monkeypatch.setattr(runtime.ctypes, "CDLL", lambda name: fake)
    return fake


@linux_only
def test_mallopt_is_called_with_no_mmap_and_no_trim_once(fake_libc):
    assert runtime.keep_freed_memory() is True
    # M_MMAP_MAX = 0 (never mmap), M_TRIM_THRESHOLD = 2**31 - 1 (never give the heap back).
    assert fake_libc.calls == [(-4, 0), (-1, 2**31 - 1)]
    assert runtime.keep_freed_memory() is True
    assert len(fake_libc.calls) == 2, "idempotent: a second call changes nothing"


@linux_only
def test_a_refused_mallopt_is_reported_as_not_kept(fake_libc):
    fake_libc.result = 0  # glibc's mallopt returns 0 on error
    assert runtime.keep_freed_memory() is False
    assert runtime.keep_freed_memory() is False  # and it is tried again, not cached as kept


CHILD = """
import ctypes, sys, torch
from lerobot_claw import keep_freed_memory

class MallInfo2(ctypes.Structure):
    _fields_ = [(n, ctypes.c_size_t) for n in
                ("arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks", "fsmblks", "uordblks", "fordblks", "keepcost")]

libc = ctypes.CDLL("libc.so.6")
libc.mallinfo2.restype = MallInfo2
if sys.argv[1] == "keep":
    assert keep_freed_memory() is True
before = libc.mallinfo2()
x = torch.empty(64 * 2**20, dtype=torch.uint8); x.fill_(1)
live = libc.mallinfo2()
del x
freed = libc.mallinfo2()
print(live.hblkhd - before.hblkhd, freed.arena - before.arena)
"""


def malloc_state(mode: str) -> tuple[int, int]:
    out = subprocess.run([sys.executable, "-c", CHILD, mode], capture_output=True, text=True, check=True)
    mmapped_live, heap_grown = out.stdout.split()[-2:]
    return int(mmapped_live), int(heap_grown)


@linux_only
def test_large_blocks_come_from_the_kept_heap_in_a_child_process():
    block = 64 * 2**20
    # Figures are growth over the state just before the block (torch's import mmapped some already).
    # glibc defaults: a 64 MB block is its own mmap while alive.
    mmapped, heap = malloc_state("default")
    assert mmapped >= block and heap < block // 2, (mmapped, heap)
    # Kept: no new mmap, and the heap has grown by the block (less what it had free before) and
    # still holds it after the free.
    mmapped, heap = malloc_state("keep")
    assert mmapped == 0 and heap > block // 2, (mmapped, heap)
