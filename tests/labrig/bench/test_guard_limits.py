"""The guard's limits at their exact edges, its ramps and its messages, from the definitions.

A limit is an allowance: a value exactly at it passes (the guard's relative allowance for
rounding, 1e-12 on |HV| and 1e-9 on slew and current, is part of it), the next value up is
refused, and the refusal names the limit, the value and the ratio in one line. Ramps move
at the configured DC rate: |Δ|/rate·fs samples, each step rate/fs, ending on the target.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from labrig.bench.safety import Guard, GuardViolation, Limits

FS = 20_000.0
LIMITS = Limits(5000.0, 2e6, 1e-3, 200e-12, 5000.0)
WIDE = 1e12  # a limit that never binds


def _guard(**kw: float | bool) -> Guard:
    base: dict = dict(
        max_hv_V=5000.0, max_slew_V_per_s=WIDE, max_current_A=WIDE, load_capacitance_F=1.0,
        dc_ramp_V_per_s=5000.0,
    )
    base.update(kw)
    return Guard(Limits(**base), 1.0, 1.0)  # 1 S/s: a step of x volts is a slew of x V/s


def test_hv_exactly_at_the_limit_and_its_allowance_passes_and_beyond_is_refused() -> None:
    g = _guard()
    g.command(np.array([5000.0]))
    g.command(np.array([5000.0 * (1 + 1e-12)]))  # the allowance itself
    with pytest.raises(GuardViolation, match=r"^\|HV\| 5000\.1 V at sample 2 exceeds the bench "
                       r"limit 5000\.0 V by 0\.1 V$"):
        g.command(np.array([5000.0, 5000.0, 5000.1]))


def test_slew_exactly_at_the_limit_and_its_allowance_passes() -> None:
    g = _guard(max_slew_V_per_s=100.0)
    g.command(np.array([100.0]))
    _guard(max_slew_V_per_s=100.0).command(np.array([100.0 * (1 + 1e-9)]))  # from 0 V
    with pytest.raises(GuardViolation, match=r"^dV/dt 1000 V/s exceeds the limit 100 V/s "
                       r"\(×10\); ramp the change$"):
        g.command(np.array([g.last_hv_V + 1000.0]))


def test_current_exactly_at_the_limit_and_its_allowance_passes() -> None:
    g = _guard(max_current_A=1e-3, load_capacitance_F=1e-6)  # 1 µF: 1000 V/s is 1 mA
    g.command(np.array([1000.0]))
    g.command(np.array([1000.0 + 1000.0 * (1 + 1e-9)]))
    with pytest.raises(GuardViolation, match=r"^current C·dV/dt = 2 mA into 1000000 pF exceeds "
                       r"the limit 1 mA \(×2\)$"):
        g.command(np.array([g.last_hv_V + 2000.0]))


def test_the_message_of_each_refusal_is_one_line_naming_the_numbers() -> None:
    guard = Guard(LIMITS, 2000.0, FS)
    with pytest.raises(GuardViolation, match=r"\(×10\); ramp the change$"):
        guard.command(np.full(10, 1000.0))  # 1000 V in one sample: 2e7 V/s, 10× the limit
    tight = Limits(5000.0, 1e9, 1e-3, 2e-9, 5000.0)
    with pytest.raises(GuardViolation, match=r"^current C·dV/dt = 2 mA into 2000 pF exceeds the "
                       r"limit 1 mA \(×2\)$"):
        Guard(tight, 2000.0, FS).command(np.array([0.0, 50.0]))
    with pytest.raises(GuardViolation, match=r"^the HV block holds NaN or inf$"):
        guard.command(np.array([0.0, math.inf]))


@pytest.mark.parametrize("block", [np.zeros((2, 3)), np.zeros(0), np.zeros((1, 1))])
def test_a_block_that_is_not_a_non_empty_1d_array_is_refused(block) -> None:
    guard = Guard(LIMITS, 2000.0, FS)
    whole = "^an HV block must be a non-empty 1-D array, got " + re.escape(str(block.shape)) + "$"
    with pytest.raises(GuardViolation, match=whole):
        guard.command(block)
    assert guard.last_hv_V == 0.0


def test_a_ramp_moves_at_the_dc_rate_and_ends_on_the_target() -> None:
    guard = Guard(LIMITS, 2000.0, FS)
    up = guard.ramp(1000.0, 1500.0)  # 500 V at 5000 V/s: 0.1 s, 2000 samples
    assert len(up) == 2000
    assert up[0] == pytest.approx(1000.0 + 5000.0 / FS) and up[-1] == 1500.0
    np.testing.assert_allclose(np.diff(up), 5000.0 / FS)
    down = guard.ramp(1500.0, 1000.0)
    assert len(down) == 2000 and down[-1] == 1000.0
    assert guard.ramp(0.0, 0.1).tolist() == [0.1]  # less than one step: one sample
    assert guard.ramp(300.0, 300.0).tolist() == [300.0]


def test_setpoints_exactly_at_the_limits_pass() -> None:
    guard = Guard(LIMITS, 2000.0, FS)
    guard.check_setpoint(2500.0, 2500.0, 1.0)  # DC + AC = 5000 V, down to exactly 0 V
    guard.check_setpoint(1000.0, 1000.0, 1.0)


def test_the_setpoint_slew_counts_the_sine_and_both_ramps() -> None:
    """Peak slew 2πf·Φ_AC + 2·ramp (the DC and AC ramps run together): with 2·ramp = 1e4
    V/s and a 2e6 V/s limit, a sine slewing 1.987e6 V/s passes and 1.995e6 V/s does not."""
    guard = Guard(LIMITS, 2000.0, FS)
    f = 1000.0
    guard.check_setpoint(2500.0, 1.987e6 / (2 * math.pi * f), f)
    with pytest.raises(GuardViolation, match=r"slews 2e\+06 V/s, above the limit 2e\+06 V/s$"):
        guard.check_setpoint(2500.0, 1.995e6 / (2 * math.pi * f), f)


def test_the_setpoint_current_message_names_the_numbers() -> None:
    """150 V at 500 Hz into 25 nF: (2π·500·150 + 2·5000) V/s × 25 nF = 12.0 mA."""
    guard = Guard(Limits(5000.0, 1e9, 1e-3, 25e-9, 5000.0), 2000.0, FS)
    with pytest.raises(GuardViolation, match=r"^150 V at 500 Hz draws 12 mA into 25 nF, above "
                       r"the limit 1 mA$"):
        guard.check_setpoint(2150.0, 150.0, 500.0)


def test_the_largest_ac_on_a_dc_level() -> None:
    guard = Guard(LIMITS, 2000.0, FS)
    assert guard.max_ac_V(0.0) == 0.0 and guard.max_ac_V(5000.0) == 0.0
    assert guard.max_ac_V(6000.0) == 0.0  # beyond the limit: no room, never negative
    bipolar = Guard(Limits(5000.0, 2e6, 1e-3, 200e-12, 5000.0, unipolar=False), 2000.0, FS)
    assert bipolar.max_ac_V(100.0) == 4900.0  # no unipolar bound


def test_the_setpoint_slew_exactly_at_the_limit_passes() -> None:
    """No AC: the peak slew is the two ramps', 2 × 5000 V/s; a 1e4 V/s limit allows it
    exactly (a limit is an allowance), and 1 V/s less refuses it."""
    at = Guard(Limits(5000.0, 1e4, WIDE, 1e-9, 5000.0), 2000.0, FS)
    at.check_setpoint(1000.0, 0.0, 10.0)
    below = Guard(Limits(5000.0, 1e4 - 1.0, WIDE, 1e-9, 5000.0), 2000.0, FS)
    with pytest.raises(GuardViolation, match=r"slews 1e\+04 V/s, above the limit 1e\+04 V/s$"):
        below.check_setpoint(1000.0, 0.0, 10.0)


def test_the_setpoint_current_exactly_at_the_limit_passes() -> None:
    """No AC into 100 nF: C·dV/dt = 100 nF × 2 × 5000 V/s = 1 mA, exactly the limit."""
    c_F, ramp = 100e-9, 5000.0
    limit_A = c_F * 2.0 * ramp
    assert limit_A == pytest.approx(1e-3)
    Guard(Limits(5000.0, WIDE, limit_A, c_F, ramp), 2000.0, FS).check_setpoint(1000.0, 0.0, 1.0)
    with pytest.raises(GuardViolation, match="draws 1 mA into 100 nF"):
        Guard(Limits(5000.0, WIDE, limit_A * (1 - 1e-6), c_F, ramp), 2000.0, FS).check_setpoint(
            1000.0, 0.0, 1.0
        )


# The figures of a refusal are the values in the message's units (A → mA, F → pF or nF),
# rounded as printed. Each case sits just below a rounding edge of its figure, where any
# error in the unit's factor (even 1 part in 10^9) changes the text.


def test_the_command_current_figures_are_the_values_in_mA_and_pF() -> None:
    """1234.5 V in one sample at 1 S/s into 1 µF is C·dV/dt = 1.2345 mA, printed 1.23 mA
    (×1.234 the 1 mA limit); a 1.2345 mA limit is printed 1.23 mA too."""
    g = _guard(max_current_A=1e-3, load_capacitance_F=1e-6)
    with pytest.raises(GuardViolation) as info:
        g.command(np.array([1234.5]))
    assert str(info.value) == (
        "current C·dV/dt = 1.23 mA into 1000000 pF exceeds the limit 1 mA (×1.234)"
    )
    g = _guard(max_current_A=1.2345e-3, load_capacitance_F=1e-6)
    with pytest.raises(GuardViolation, match=r"exceeds the limit 1\.23 mA \(×1\.62\)$"):
        g.command(np.array([2000.0]))


def test_the_command_capacitance_is_rounded_to_the_picofarad() -> None:
    """12345.49999999 pF is printed 12345 pF (not 12346: it is below the half)."""
    c_F = 12345.49999999e-12
    g = _guard(max_current_A=1e-9, load_capacitance_F=c_F)
    with pytest.raises(GuardViolation, match=r" into 12345 pF exceeds the limit"):
        g.command(np.array([1.0]))


def test_the_setpoint_current_figures_are_the_values_in_mA_and_nF() -> None:
    """No AC, 2 × 5000 V/s of ramps into 24.94999999 nF is 0.2494999999 mA (printed
    0.249 mA), into a capacitance printed 24.9 nF, against a 0.12345 mA limit (0.123)."""
    guard = Guard(Limits(5000.0, WIDE, 1.2345e-4, 24.94999999e-9, 5000.0), 2000.0, FS)
    with pytest.raises(GuardViolation) as info:
        guard.check_setpoint(1000.0, 0.0, 1.0)
    assert str(info.value) == ("0 V at 1 Hz draws 0.249 mA into 24.9 nF, above the limit 0.123 mA")
    guard = Guard(Limits(5000.0, WIDE, 1e-4, 12.345e-9, 5000.0), 2000.0, FS)
    with pytest.raises(GuardViolation, match=r"draws 0\.123 mA into 12\.3 nF"):
        guard.check_setpoint(1000.0, 0.0, 1.0)
