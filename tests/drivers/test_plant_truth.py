"""`Plant.natural_frequency_Hz`, the oracle measurements are checked against, held to the
plant's own ring-down (its dynamics, not the static formula) and to the paper's printed
electrostatic coefficient."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.optimize import curve_fit

from labrig.drivers.sim.plant import Plant, PlantConfig
from labrig.models import FullModel, load_actuator, small_signal

PARAMS = load_actuator()
FS = 20_000.0
QUIET = PlantConfig(
    damping_ratio=0.01,
    laser_noise_m=0.0,
    monitor_noise_V=0.0,
    ai_quantum_V=0.0,
    amplifier_bandwidth=False,
)


def _hold(plant: Plant, volts: float, seconds: float) -> np.ndarray:
    gain = plant.config.amplifier.spec.gain_V_per_V
    return plant.process(np.full(round(seconds * FS), volts / gain))


def test_true_resonance_is_the_ring_down_frequency_after_creep() -> None:
    plant = Plant(QUIET, PARAMS, FS)
    gain = plant.config.amplifier.spec.gain_V_per_V
    t = np.arange(round(0.5 * FS)) / FS
    plant.process(2150.0 * np.minimum(t / 0.4, 1.0) / gain)  # ramp up
    _hold(plant, 2150.0, 5.0)  # the film creeps for 5 s
    fresh = small_signal(FullModel(PARAMS), 2160.0).frequency_hz
    truth = plant.natural_frequency_Hz(2160.0)  # as the ring starts (it creeps ~0.03 Hz/s)
    out = _hold(plant, 2160.0, 0.4)  # a 10 V step: a small, linear ring-down
    x = QUIET.laser.to_displacement_m(out[0])[0]
    tt = np.arange(x.size) / FS

    def ring(t, c, slope, a, sigma, f_d, phi):
        return c + slope * t + a * np.exp(-sigma * t) * np.cos(2 * math.pi * f_d * t + phi)

    spectrum = np.abs(np.fft.rfft(x - x.mean(), 16 * x.size))
    f_guess = np.fft.rfftfreq(16 * x.size, 1 / FS)[np.argmax(spectrum[1:]) + 1]
    p0 = [x[-1], 0.0, x[0] - x[-1], 15.0, f_guess, 0.0]
    (_, _, _, sigma, f_d, _), _ = curve_fit(ring, tt, x, p0=p0, maxfev=20_000)
    natural = math.hypot(f_d, sigma / (2 * math.pi))  # ω_n² = ω_d² + σ²
    assert natural == pytest.approx(truth, abs=0.005)
    assert truth - fresh > 0.05  # the creep the accessor includes: stiffer than fresh


def test_ac_drive_softens_by_the_mean_square_of_the_electrostatic_term() -> None:
    plant = Plant(replace(QUIET, dashpot_creep=False), PARAMS, FS)
    f0 = plant.natural_frequency_Hz(2150.0)
    assert f0 == pytest.approx(small_signal(FullModel(PARAMS), 2150.0).frequency_hz, abs=1e-9)
    # ω² falls by C2ᵥ·Φ_AC²/2; the paper's C2ᵥ = 12.4574e-3 s⁻²/V² (the full model's
    # electrostatic term is ≈ 2 % stronger: model.md §3)
    expected = 12.4574e-3 * 150.0**2 / 2 / (8 * math.pi**2 * f0)
    assert f0 - plant.natural_frequency_Hz(2150.0, ac_V=150.0) == pytest.approx(expected, rel=0.05)
