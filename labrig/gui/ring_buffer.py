"""A fixed-size, multi-channel ring buffer between the acquisition thread and the GUI.

The acquisition thread writes every block (never waits: old samples are overwritten); the
GUI's timer copies the newest samples out into arrays it owns. One short lock guards the
copy in and the copy out, so neither side sees half a block. Sample indices are absolute
(the run's sample counter), so the GUI knows the time of what it draws and how many
samples arrived since its last frame.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Sequence

import numpy as np


class RingBuffer:
    """`capacity` samples of each named channel, float64, newest last."""

    def __init__(self, channels: Sequence[str], capacity: int) -> None:
        if capacity < 1:
            raise ValueError("capacity must be at least one sample")
        self.channels = tuple(channels)
        self.capacity = int(capacity)
        self._data = np.zeros((len(self.channels), self.capacity))
        self._lock = threading.Lock()
        self._end = 0  # absolute index one past the newest sample
        self._start = 0  # absolute index of the oldest sample still held
        self._written_at = 0.0  # time.monotonic() of the newest write
        self.gaps = 0  # samples missing between blocks (a writer that skipped ahead)

    def row(self, name: str) -> int:
        return self.channels.index(name)

    @property
    def end_index(self) -> int:
        """Absolute index one past the newest sample."""
        with self._lock:
            return self._end

    @property
    def written_at(self) -> float:
        """`time.monotonic()` of the newest write (0 before any)."""
        with self._lock:
            return self._written_at

    def reset(self, start_index: int = 0) -> None:
        """Forget every sample; the next block is expected at `start_index` (a seek)."""
        with self._lock:
            self._start = self._end = int(start_index)
            self._data.fill(0.0)

    def write(self, block: Sequence[np.ndarray], start_index: int | None = None) -> None:
        """Append one block: one array per channel, all the same length."""
        n = len(block[0])
        if len(block) != len(self.channels) or any(len(b) != n for b in block):
            raise ValueError(f"a block needs {len(self.channels)} equal-length channels")
        with self._lock:
            if start_index is not None and start_index != self._end:
                # not contiguous: count what is missing, and hold only what follows
                if start_index > self._end:
                    self.gaps += start_index - self._end
                self._start = self._end = start_index
            src = 0
            if n > self.capacity:  # only the newest `capacity` samples fit
                src, n_keep = n - self.capacity, self.capacity
                self._end += src
            else:
                n_keep = n
            pos = self._end % self.capacity
            first = min(n_keep, self.capacity - pos)
            for i, b in enumerate(block):
                self._data[i, pos : pos + first] = b[src : src + first]
                if first < n_keep:
                    self._data[i, : n_keep - first] = b[src + first : src + n_keep]
            self._end += n_keep
            self._start = max(self._start, self._end - self.capacity)
            self._written_at = time.monotonic()

    def latest(self, out: np.ndarray, rows: Sequence[int] | None = None) -> tuple[int, int]:
        """Copy the newest samples into `out` (n_rows, n); returns (start index, count).

        With fewer samples held than `out` has columns, the newest `count` are copied to the
        end of `out` (the rest is left as it was). `rows` picks channels (default: all).
        """
        rows = range(len(self.channels)) if rows is None else rows
        want = out.shape[1]
        with self._lock:
            count = min(want, self._end - self._start)
            start = self._end - count
            pos = start % self.capacity
            first = min(count, self.capacity - pos)
            dst = want - count
            for j, r in enumerate(rows):
                out[j, dst : dst + first] = self._data[r, pos : pos + first]
                if first < count:
                    out[j, dst + first :] = self._data[r, : count - first]
        return start, count

    def copy_range(
        self, start_index: int, out: np.ndarray, rows: Sequence[int] | None = None
    ) -> tuple[int, int]:
        """Copy samples from `start_index` on (oldest first) into `out`; returns (index of
        the first sample copied, count). Samples already overwritten are skipped; at most
        `out.shape[1]` are copied."""
        rows = range(len(self.channels)) if rows is None else rows
        with self._lock:
            first = max(start_index, self._start)
            count = max(0, min(out.shape[1], self._end - first))
            pos = first % self.capacity
            part = min(count, self.capacity - pos)
            for j, r in enumerate(rows):
                out[j, :part] = self._data[r, pos : pos + part]
                if part < count:
                    out[j, part:count] = self._data[r, : count - part]
        return first, count
