"""The monitor check and the start-at-0-V check, at their edges and in their exact words.

The amplifier's HV monitor may differ from the command (delayed by `delay_samples`) by
`hv_tolerance_V + hv_tolerance_fraction·|HV|`; its current may reach `current_limit_A`.
Exactly at either limit passes. A refusal says what the monitors read, in one line, and
sets `overcurrent` when the current limit was exceeded (the output must then drop at once).
"""

from __future__ import annotations

import logging

import numpy as np
import pytest

from labrig.bench.safety import (
    Guard,
    GuardViolation,
    Limits,
    MonitorCheck,
    MonitorMismatch,
    SafeState,
)
from tests.labrig.bench.test_safety import RecordingDaq, config

CHECK = MonitorCheck(
    hv_tolerance_V=20.0, hv_tolerance_fraction=0.02, delay_samples=0, current_limit_A=5e-3
)


def test_the_tolerance_grows_with_the_voltage_and_its_edge_passes() -> None:
    """At 2000 V the tolerance is 20 + 0.02·2000 = 60 V: 60 V off passes, 61 V does not."""
    cmd = np.full(4, 2000.0)
    CHECK.check(cmd, cmd + 60.0, np.zeros(4))
    with pytest.raises(MonitorMismatch) as info:
        CHECK.check(cmd, cmd + np.array([0.0, 61.0, 0.0, 0.0]), np.zeros(4))
    assert str(info.value) == (
        "HV monitor reads 2061 V where 2000 V was commanded (off by 61 V, tolerance 60 V): "
        "interlock open, amplifier disabled or wiring fault"
    )
    assert info.value.overcurrent is False


def test_the_message_names_the_sample_furthest_beyond_its_tolerance() -> None:
    """100 V off at 0 V (tolerance 20 V) is further beyond than 110 V off at 2000 V (60 V)."""
    cmd = np.array([0.0, 2000.0])
    with pytest.raises(MonitorMismatch, match=r"^HV monitor reads 100 V where 0 V"):
        CHECK.check(cmd, cmd + np.array([100.0, 110.0]), np.zeros(2))


def test_current_at_the_limit_passes_and_above_is_an_overcurrent() -> None:
    cmd = np.full(3, 1000.0)
    CHECK.check(cmd, cmd, np.full(3, 5e-3))
    with pytest.raises(MonitorMismatch) as info:
        CHECK.check(cmd, cmd, np.array([0.0, 6e-3, 0.0]))
    assert str(info.value) == (
        "amplifier current 6.00 mA exceeds 5.00 mA: overcurrent (possible breakdown of the "
        "actuator)"
    )
    assert info.value.overcurrent is True


def test_both_symptoms_are_both_stated() -> None:
    """A collapsed HV with a current flowing with the drive's polarity: the amplifier sources
    into a breakdown (an interlock opening would discharge the film against it)."""
    cmd = np.full(3, 1000.0)
    with pytest.raises(MonitorMismatch) as info:
        CHECK.check(cmd, np.zeros(3), np.full(3, 7e-3))
    assert str(info.value) == (
        "HV monitor reads 0 V where 1000 V was commanded (off by 1000 V, tolerance 40 V) and "
        "amplifier current 7.00 mA exceeds 5.00 mA: overcurrent — breakdown of the actuator "
        "(the amplifier sources into it as the HV collapses)"
    )
    assert info.value.overcurrent is True


def test_a_start_is_refused_unless_the_output_is_known_at_zero() -> None:
    guard = Guard(Limits(5000.0, 2e6, 1e-3, 200e-12, 5000.0), 2000.0, 20_000.0)
    guard.check_at_zero()  # power-on: 0 V
    guard.command(np.array([1.0]))
    with pytest.raises(GuardViolation) as info:
        guard.check_at_zero()
    assert str(info.value) == (
        "the output was last commanded to 1 V and is not known to be at 0 V (the last 0 V "
        "write did not reach the DAQ); check the DAQ and open the bench again"
    )
    guard.at_zero()
    guard.check_at_zero()


def test_a_failing_stop_is_logged_with_its_reason(caplog) -> None:
    class FailingStop(RecordingDaq):
        def _do_stop(self):
            raise RuntimeError("boom")

    daq = FailingStop()
    daq.configure(config())
    daq.write(np.zeros((1, 100)))
    daq.start()
    with caplog.at_level(logging.WARNING, logger="labrig.bench.safety"):
        SafeState(daq)()
    assert daq.now[-1] == [0.0]
    assert [r.getMessage() for r in caplog.records] == ["stopping the DAQ failed: boom"]


# The discharge rule reads the current at sample i against the command the output was
# following then: the command `delay_samples` earlier (the monitors lag the command).
LAGGED = MonitorCheck(
    hv_tolerance_V=50.0, hv_tolerance_fraction=0.03, delay_samples=3, current_limit_A=18e-3
)


def test_a_discharge_is_told_by_the_command_delay_samples_earlier() -> None:
    """An interlock opens at sample 13 of a block at 2000 V whose command ends at 0 V from
    sample 15 (a stop): the monitors lag 3 samples; the HV starts falling (still within its
    tolerance of 50 V + 3 %) and the film's charge flows back out, −20 mA. The command the
    output was following at sample 13 is that of sample 10, 2000 V: against it the current
    is a discharge, not a breakdown (the command 3 samples *later* is 0 V), and the whole
    message says so."""
    cmd = np.concatenate([np.full(15, 2000.0), np.zeros(5)])
    mon = np.concatenate([np.full(3, 2000.0), cmd[:-3]])  # lagging exactly
    mon[13:18] -= 80.0  # falling, within 50 + 0.03 × 2000 = 110 V
    current = np.zeros(20)
    current[13] = -20e-3
    with pytest.raises(MonitorMismatch) as info:
        LAGGED.check(cmd, mon, current)
    assert str(info.value) == (
        "HV monitor falling: the current monitor reads 20.00 mA flowing back out of the film "
        "(its discharge through the amplifier as the output falls): interlock open or "
        "amplifier disabled under load, not a breakdown"
    )
    assert info.value.overcurrent is False


def test_a_current_in_the_first_delay_samples_is_judged_by_the_blocks_first_command() -> None:
    """−20 mA at sample 1 of a block, with a 3-sample lag: the command it follows came
    before the block, and the earliest the block knows is its first (2000 V), so it is a
    discharge; the block's second command (0 V) would call it a breakdown."""
    cmd = np.concatenate([[2000.0], np.zeros(9)])
    current = np.zeros(10)
    current[1] = -20e-3
    mon = np.concatenate([np.full(3, 2000.0), cmd[:-3]])
    with pytest.raises(MonitorMismatch, match=r"^HV monitor falling: ") as info:
        LAGGED.check(cmd, mon, current)
    assert info.value.overcurrent is False


def test_a_current_at_the_last_sample_is_judged_by_the_command_then() -> None:
    """No lag: −20 mA at the block's last sample, where the command is 2000 V (the sample
    before it is 0 V): a discharge against the drive's polarity, not a breakdown."""
    check = MonitorCheck(
        hv_tolerance_V=50.0, hv_tolerance_fraction=0.03, delay_samples=0, current_limit_A=18e-3
    )
    cmd = np.array([0.0, 0.0, 0.0, 2000.0])
    current = np.array([0.0, 0.0, 0.0, -20e-3])
    with pytest.raises(MonitorMismatch, match=r"^HV monitor falling: ") as info:
        check.check(cmd, cmd, current)
    assert info.value.overcurrent is False


def test_the_overcurrent_figures_are_in_mA() -> None:
    """20 mA sourced into the film against an 18 mA limit: both figures in mA, two
    decimals (20.00 and 18.00: a unit factor off by 0.1 % would read 20.02 or 18.02)."""
    cmd = np.full(3, 1000.0)
    with pytest.raises(MonitorMismatch) as info:
        LAGGED.check(cmd, np.concatenate([np.zeros(3), cmd[:-3]]), np.full(3, 20e-3))
    assert str(info.value) == (
        "amplifier current 20.00 mA exceeds 18.00 mA: overcurrent (possible breakdown of the "
        "actuator)"
    )
