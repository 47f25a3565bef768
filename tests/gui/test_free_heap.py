"""After a run the window hands the C heap's free pages back to the system (glibc)."""

from __future__ import annotations

import ctypes
import ctypes.util

import pytest

from labrig.benchmarking import resident_bytes
from labrig.gui.free_heap import _malloc_trim, release_free_heap

BLOCK = 64 * 1024  # below glibc's mmap threshold: from the heap, as Qt's small objects are
COUNT = 2000  # 128 MB


@pytest.mark.skipif(_malloc_trim() is None, reason="the C library has no malloc_trim")
def test_freed_heap_memory_leaves_the_resident_set() -> None:
    """The oracle is the kernel's resident-set count: blocks malloc'd, touched and freed
    (the last one kept, so the heap's top cannot simply shrink) stay resident until
    `release_free_heap`, and then leave."""
    libc = ctypes.CDLL(ctypes.util.find_library("c"))
    libc.malloc.restype, libc.malloc.argtypes = ctypes.c_void_p, [ctypes.c_size_t]
    libc.free.argtypes = [ctypes.c_void_p]
    release_free_heap()
    blocks = [libc.malloc(BLOCK) for _ in range(COUNT)]
    for b in blocks:
        ctypes.memset(b, 1, BLOCK)
    for b in blocks[:-1]:
        libc.free(b)
    held = resident_bytes()
    seconds = release_free_heap()
    released = held - resident_bytes()
    libc.free(blocks[-1])
    assert seconds is not None and seconds < 1.0
    assert released > 0.5 * BLOCK * COUNT


def test_the_window_releases_the_heap_when_a_run_has_ended(qtbot, make_window, monkeypatch
                                                           ) -> None:
    from labrig.gui import run_control

    calls: list[int] = []
    monkeypatch.setattr(run_control, "release_free_heap", lambda: calls.append(1))
    window = make_window(speed=None)
    window.start_sweep()
    qtbot.waitUntil(lambda: window.runs_finished == 1, timeout=120_000)
    assert calls == [1]
