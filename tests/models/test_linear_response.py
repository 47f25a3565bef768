"""The small-signal response against the quasi-static limit and the resonance."""

from __future__ import annotations

import numpy as np
import pytest

from labrig.models import equilibrium, small_signal
from labrig.models.linear_response import displacement_per_volt


def test_quasi_static_limit_is_the_slope_of_the_equilibrium(full) -> None:
    dc = 2150.0
    slope = (equilibrium(full, dc + 1).stretch - equilibrium(full, dc - 1).stretch) / 2
    static = displacement_per_volt(full, dc, 1e-3)
    assert static.real == pytest.approx(full.params.L1_m * slope, rel=1e-6)
    assert abs(static.imag) < 1e-9 * abs(static)


def test_peak_at_the_small_signal_frequency_with_q_of_the_damping(full) -> None:
    f_n = small_signal(full, 2150.0).frequency_hz
    freqs = np.linspace(f_n - 5, f_n + 5, 20001)
    h = np.abs(displacement_per_volt(full, 2150.0, freqs, damping=0.02))
    assert freqs[np.argmax(h)] == pytest.approx(f_n * np.sqrt(1 - 2 * 0.02**2), abs=1e-3)
    q = h.max() / abs(displacement_per_volt(full, 2150.0, 1e-3, damping=0.02))
    assert q == pytest.approx(1 / (2 * 0.02), rel=0.01)
