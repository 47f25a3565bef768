"""Sweep settings that cannot measure what they say are refused (labrig.measure.sweep_config)."""

from __future__ import annotations

from dataclasses import replace

from labrig.measure.sweep import SettleRules, SweepSettings
from labrig.measure.sweep_config import sweep_problem


def test_a_settle_maximum_too_short_for_the_settling_check_is_refused() -> None:
    """settle.min_s and two lock-in windows of min(integrate.max_s, 10 cycles) at start_hz
    must fit in settle.max_s: at 1 Hz 0.1 s + 2 × 2 s; 3 s could never compare two
    estimates."""
    s = SweepSettings(2150, 150, 1, 500)
    assert sweep_problem(s) is None  # the defaults: 5 s ≥ 4 s
    short = replace(s, settle=SettleRules(max_s=3.0))
    key, value, allowed = sweep_problem(short)  # type: ignore[misc]
    assert (key, value) == ("settle.max_s", 3.0)
    assert allowed.startswith("must be >= 4.1 s") and "start_hz = 1 Hz" in allowed
    # higher up the windows shrink (10 cycles of 10 Hz = 1 s): 3 s is room enough
    assert sweep_problem(replace(short, start_hz=10.0)) is None
    # the explicit minimum counts: 1 s + 2 × 2 s does not fit in 4.5 s
    longer_min = replace(s, settle=SettleRules(min_s=1.0, max_s=4.5))
    assert sweep_problem(longer_min)[:2] == ("settle.max_s", 4.5)  # type: ignore[index]
