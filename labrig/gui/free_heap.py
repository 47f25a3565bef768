"""Give the C heap's free pages back to the system after each run (glibc only).

Over an hour of back-to-back sweeps the window's resident memory grew by 5–7 MB per hour
although what it holds did not: with `malloc_trim(0)` after each sweep the same sweeps ran
flat (docs/investigations/2026-12-17-gui-soak.md). glibc keeps freed blocks of its heaps
for reuse and
returns them to the system only at the top of a heap; the Qt thread and the acquisition
thread free and allocate in their own arenas all the time, so the free space scatters and
the resident set creeps up. `malloc_trim(0)` hands every whole free page back (it has done
so inside the heap, not only at its top, since glibc 2.8). Dask's worker nanny answers
the same problem the same way (its `MALLOC_TRIM_THRESHOLD_` setting, and its docs' advice
to call `malloc_trim`).

It runs in the Qt thread when a run has ended, between runs: it walks the heaps for a few
milliseconds under their locks, which must not happen in the middle of a sweep. Where the C
library is not glibc (macOS, Windows, musl) there is nothing to call, and nothing is done.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import functools
import time
from collections.abc import Callable


@functools.cache
def _malloc_trim() -> Callable[[int], int] | None:
    """glibc's `malloc_trim`, looked up once; None where the C library has none."""
    name = ctypes.util.find_library("c")
    if name is None:
        return None
    try:
        fn = ctypes.CDLL(name).malloc_trim
    except (OSError, AttributeError):  # not glibc
        return None
    fn.argtypes, fn.restype = [ctypes.c_size_t], ctypes.c_int
    return fn


def release_free_heap() -> float | None:
    """Return the C heap's free pages to the system; the seconds it took, or None where
    the C library has no `malloc_trim`."""
    trim = _malloc_trim()
    if trim is None:
        return None
    t0 = time.perf_counter()
    trim(0)
    return time.perf_counter() - t0
