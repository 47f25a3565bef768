"""The status line's words alone (no window, no bench): the run state from the worker's
flags, the sentence for each state, the HV badge's thresholds."""

from __future__ import annotations

from types import SimpleNamespace

import pytest

from labrig.gui.status_line import hv_indicator, run_state, status_head
from labrig.gui.worker import HV_MEASURED_OFF_V


def _live(**kw) -> SimpleNamespace:
    base = dict(busy=True, engine=object(), state="running", abort_requested=False,
                drive_trend=0)
    base.update(kw)
    return SimpleNamespace(**base)


@pytest.mark.parametrize(
    ("flags", "hv", "expected"),
    [
        (dict(busy=False), 0.0, "idle"),
        (dict(engine=None), 0.0, "starting"),
        (dict(state="paused"), 500.0, "pausing"),  # paused, the HV still above 20 V
        (dict(state="paused"), 3.0, "paused"),
        (dict(abort_requested=True), 800.0, "ramping down"),
        (dict(drive_trend=-1), 800.0, "ramping down"),
        (dict(drive_trend=1), 800.0, "ramping up"),
        ({}, 1000.0, "measuring"),
    ],
)
def test_the_run_state_follows_the_workers_flags(flags, hv, expected) -> None:
    assert run_state(_live(**flags), closing=False, latched=False, hv=hv) == expected


def test_closing_and_the_latch_come_before_everything() -> None:
    live = _live()
    assert run_state(live, closing=True, latched=True, hv=0.0) == "closing"
    assert run_state(live, closing=False, latched=True, hv=0.0) == "emergency stop"


def test_each_state_has_its_sentence() -> None:
    kw = dict(drive=(1000.0, 100.0, 242.5), lock_word="LOCKED", abort_requested=False,
              monitoring=True)
    assert status_head("measuring", tracking=False, **kw) == (
        "Measuring · 1000 V DC + 100 V AC at 242.50 Hz"
    )
    assert status_head("measuring", tracking=True, **kw).endswith("loop LOCKED")
    assert status_head("ramping down", tracking=False, **{**kw, "abort_requested": True}) == (
        "Ramping down to 0 V (abort requested)"
    )
    assert status_head("idle", tracking=False, **kw) == "Idle · output at 0 V"
    assert status_head("paused", tracking=True, **kw) == (
        "Paused at 0 V · Resume re-acquires the lock"
    )


def test_the_hv_badge_turns_red_at_the_documented_20_V() -> None:
    assert HV_MEASURED_OFF_V == 20.0  # docs/gui.md: red at ≥ 20 V
    assert hv_indicator(None, "the DAQ is stopped")[:2] == ("HV not measured",
                                                            "the DAQ is stopped")
    assert hv_indicator(19.9, "")[0] == "HV off · 20 V measured"
    assert hv_indicator(20.0, "")[0] == "HV ON · 20 V measured"
    assert hv_indicator(1020.0, "")[0] == "HV ON · 1.02 kV measured"
