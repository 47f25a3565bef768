"""Min/max decimation for display: every pixel column keeps the extremes of its samples.

Naive striding (every k-th sample) hides spikes and aliases a fast sine into a slow one;
drawing each pixel column's minimum and maximum shows the envelope exactly as the full
data would look, with 2 points per pixel whatever the sample rate.
"""

from __future__ import annotations

import numpy as np


class MinMaxDecimator:
    """Decimates a fixed-length signal to `pixels` min/max pairs into arrays it owns."""

    def __init__(self, samples: int, pixels: int) -> None:
        if samples < 1 or pixels < 1:
            raise ValueError("need at least one sample and one pixel")
        self.samples = samples
        self.pixels = min(pixels, samples)
        self.per_pixel = max(1, samples // self.pixels)
        self.used = self.per_pixel * self.pixels  # the newest samples that are drawn
        self._lo = np.empty(self.pixels)
        self._hi = np.empty(self.pixels)
        self.y = np.empty(2 * self.pixels)
        self.x_index = np.empty(2 * self.pixels)  # sample offset of each output point

        starts = np.arange(self.pixels) * self.per_pixel + (samples - self.used)
        self.x_index[0::2] = starts
        self.x_index[1::2] = starts + self.per_pixel - 1

    def output(self) -> np.ndarray:
        """A new array for one channel's decimated points (each curve keeps its own)."""
        return np.empty(2 * self.pixels)

    def __call__(self, signal: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Min/max pairs of the newest `used` samples of `signal` (len == samples), into
        `out` (default: an array this decimator owns, overwritten by the next call)."""
        y = self.y if out is None else out
        if self.per_pixel == 1:
            y[0::2] = signal[-self.used :]
            y[1::2] = signal[-self.used :]
            return y
        view = signal[self.samples - self.used :].reshape(self.pixels, self.per_pixel)
        np.min(view, axis=1, out=self._lo)
        np.max(view, axis=1, out=self._hi)
        y[0::2] = self._lo
        y[1::2] = self._hi
        return y


def minmax(signal: np.ndarray, pixels: int) -> tuple[np.ndarray, np.ndarray]:
    """One-off min/max decimation: (sample offsets, values) of 2·pixels points."""
    dec = MinMaxDecimator(len(signal), pixels)
    return dec.x_index.copy(), dec(np.asarray(signal, float)).copy()


class RollingMinMax:
    """Min/max per pixel column of the last `pixels × per_pixel` samples of a stream,
    updated from only the samples that arrived since the last frame.

    Columns are aligned to absolute sample indices (column b holds samples
    [b·per_pixel, (b+1)·per_pixel)), so a finished column never changes and each frame
    reduces only the new samples: the cost follows the data rate, not the window length.
    """

    def __init__(self, channels: int, pixels: int, per_pixel: int, chunk: int) -> None:
        self.channels, self.pixels, self.per_pixel = channels, pixels, max(1, per_pixel)
        self._lo = np.full((channels, pixels), np.nan)
        self._hi = np.full((channels, pixels), np.nan)
        self._scratch = np.empty((channels, max(chunk, 2 * self.per_pixel)))
        self._next: int | None = None  # first column not finished yet
        self._end = 0  # absolute index one past the newest sample seen
        self._order = np.empty(pixels, dtype=np.intp)
        self._cols = np.arange(pixels)
        self.x_index = np.empty(2 * pixels)  # sample index (relative to the newest) per point
        self.y = np.empty((channels, 2 * pixels))

    def reset(self) -> None:
        self._lo.fill(np.nan)
        self._hi.fill(np.nan)
        self._next = None
        self._end = 0

    def _blank(self, first: int, stop: int) -> None:
        """Columns [first, stop) hold no data (skipped or never seen)."""
        if stop - first >= self.pixels:
            self._lo.fill(np.nan)
            self._hi.fill(np.nan)
        elif stop > first:
            pos = np.arange(first, stop) % self.pixels
            self._lo[:, pos] = np.nan
            self._hi[:, pos] = np.nan

    def update(self, buffer: object, rows: tuple[int, ...]) -> int:
        """Reduce what arrived in `buffer` (a RingBuffer) since the last call; returns the
        absolute index one past the newest sample (0: nothing yet)."""
        P, N = self.per_pixel, self.pixels
        end = buffer.end_index  # type: ignore[attr-defined]
        if end < self._end or self._next is None:  # first call, or a new run / a seek
            self.reset()
            self._next = max(0, end // P - N + 1)
        self._end = end
        start = self._next * P
        cap = self._scratch.shape[1]
        if end - start > cap:  # fell behind by more than a chunk: keep the newest part
            skip_to = (end - cap) // P + 1
            self._blank(self._next, skip_to)
            self._next, start = skip_to, skip_to * P
        first, count = buffer.copy_range(start, self._scratch, rows)  # type: ignore[attr-defined]
        if count == 0:
            return end
        if first > start:  # overwritten before we got to it
            col = -(-first // P)
            self._blank(self._next, col)
            offset = col * P - first
        else:
            col, offset = self._next, 0
        stop = first + count
        full = max(0, (stop - col * P) // P)
        if full:
            view = self._scratch[:, offset : offset + full * P].reshape(self.channels, full, P)
            pos = np.arange(col, col + full) % N
            self._lo[:, pos] = view.min(axis=2)
            self._hi[:, pos] = view.max(axis=2)
        partial = self._scratch[:, offset + full * P : count]
        if partial.shape[1]:
            pos_p = (col + full) % N
            self._lo[:, pos_p] = partial.min(axis=1)
            self._hi[:, pos_p] = partial.max(axis=1)
        self._next = col + full
        return end

    def series(self) -> tuple[np.ndarray, np.ndarray]:
        """(x: samples before the newest one, y: (channels, 2·pixels)) in time order."""
        P, N = self.per_pixel, self.pixels
        newest = (self._end - 1) // P if self._end else N - 1
        oldest = newest - N + 1
        np.add(self._cols, oldest, out=self._order)
        starts = (self._order * P - (self._end - 1)).astype(float)
        self.x_index[0::2] = starts
        self.x_index[1::2] = starts + (P - 1)
        np.remainder(self._order, N, out=self._order)
        for ch in range(self.channels):
            self.y[ch, 0::2] = self._lo[ch, self._order]
            self.y[ch, 1::2] = self._hi[ch, self._order]
        return self.x_index, self.y
