"""Phase resonance: where the response is in quadrature with the drive.

The plant's time-stepped response is the independent oracle for its value under a drive
(tests/drivers/test_plant.py); here its limits.
"""

from __future__ import annotations

import pytest

from labrig.models import FullModel, load_actuator, small_signal
from labrig.models.phase_resonance import PhaseResonance, phase_resonance

MODEL = FullModel(load_actuator())


def test_without_drive_it_is_the_small_signal_frequency() -> None:
    assert phase_resonance(MODEL, 2150.0, 0.0, 0.05) == small_signal(MODEL, 2150.0).frequency_hz


def test_the_hardening_vanishes_like_the_drive_squared() -> None:
    solver = PhaseResonance()
    small = small_signal(MODEL, 2150.0).frequency_hz
    shift_10 = solver(MODEL, 2150.0, 10.0, 0.05) - small
    shift_20 = solver(MODEL, 2150.0, 20.0, 0.05) - small
    assert 0 < shift_10 < 1e-3
    assert shift_20 / shift_10 == pytest.approx(4.0, rel=0.05)


def test_a_warm_solver_agrees_with_a_fresh_one() -> None:
    solver = PhaseResonance()
    solver(MODEL, 1150.0, 150.0, 0.05)  # leaves a solution far from the next state
    warm = solver(MODEL, 3150.0, 150.0, 0.05, zeta=3.2)
    fresh = phase_resonance(MODEL, 3150.0, 150.0, 0.05, zeta=3.2)
    assert warm == pytest.approx(fresh, abs=1e-8)
