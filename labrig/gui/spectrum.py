"""Amplitude spectrum of a sliding window, scaled so a sine of amplitude A peaks at A.

Hann window (low leakage next to the strong drive line), mean removed first (the actuator's
static stretch would otherwise swamp the first bins), single-sided amplitude 2|X|/Σw.
Invalid laser samples (NaN) count as the window's mean. The window and scratch arrays are
allocated once.
"""

from __future__ import annotations

import numpy as np


class AmplitudeSpectrum:
    """Spectrum of `samples` samples at `sample_rate_Hz`, shown up to `max_freq_Hz`."""

    def __init__(self, samples: int, sample_rate_Hz: float, max_freq_Hz: float) -> None:
        self.samples = int(samples)
        self.sample_rate_Hz = float(sample_rate_Hz)
        self._window = np.hanning(self.samples)
        self._scale = 2.0 / self._window.sum()
        self._work = np.empty(self.samples)
        freqs = np.fft.rfftfreq(self.samples, 1.0 / self.sample_rate_Hz)
        self._bins = int(np.searchsorted(freqs, max_freq_Hz, side="right"))
        self.freq_Hz = freqs[1 : self._bins].copy()  # bin 0 (DC) is not shown
        self.amplitude = np.zeros(self.freq_Hz.size)

    @property
    def resolution_Hz(self) -> float:
        return self.sample_rate_Hz / self.samples

    def __call__(self, signal: np.ndarray) -> np.ndarray:
        """The amplitude per shown bin (same unit as `signal`), into `self.amplitude`."""
        work = self._work
        np.copyto(work, signal)
        bad = ~np.isfinite(work)
        mean = float(work[~bad].mean()) if not bad.all() else 0.0
        work -= mean
        if bad.any():
            work[bad] = 0.0
        work *= self._window
        spec = np.fft.rfft(work)[1 : self._bins]
        np.abs(spec, out=self.amplitude)
        self.amplitude *= self._scale
        return self.amplitude

    def value_at(self, freq_Hz: float) -> float:
        """The shown amplitude at the bin nearest `freq_Hz` (NaN outside the range)."""
        if not self.freq_Hz.size or not self.freq_Hz[0] <= freq_Hz <= self.freq_Hz[-1]:
            return float("nan")
        i = int(np.clip(round(freq_Hz / self.resolution_Hz) - 1, 0, self.amplitude.size - 1))
        return float(self.amplitude[max(0, i - 1) : i + 2].max())
