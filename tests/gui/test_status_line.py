"""The status line's words alone (no window, no bench): the run state from the worker's
flags, the sentence for each state, the HV badge's thresholds."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from labrig.gui.ring_buffer import RingBuffer
from labrig.gui.status_line import (
    HV_WINDOW_S,
    HvReading,
    hv_indicator,
    hv_reading,
    run_state,
    status_head,
)
from labrig.gui.worker import CHANNELS, HV_MEASURED_OFF_V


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
    on, falling = HvReading(1020.0, False), HvReading(540.0, True)
    assert hv_indicator(None, "the DAQ is stopped")[:2] == ("HV not measured",
                                                            "the DAQ is stopped")
    assert hv_indicator(HvReading(19.9, False), "")[0] == "HV off · 20 V measured"
    assert hv_indicator(HvReading(20.0, False), "")[0] == "HV ON · 20 V measured"
    assert hv_indicator(on, "")[0] == "HV ON · 1.02 kV measured"
    assert hv_indicator(falling, "")[0] == "HV ramping down · 540 V"
    assert hv_indicator(falling, "")[2] != hv_indicator(on, "")[2]  # its own colour


FS = 20_000.0


def _live_with(hv: np.ndarray, cmd: np.ndarray, trend: int = 0) -> SimpleNamespace:
    """A worker stand-in whose ring buffer holds these samples (the oracle: they are what
    the indicator must read)."""
    buffer = RingBuffer(CHANNELS, 4 * len(hv))
    zeros = np.zeros_like(hv)
    buffer.write((cmd, hv, zeros, zeros), 0)
    bench = SimpleNamespace(sample_rate_Hz=FS)
    return SimpleNamespace(buffer=buffer, bench=bench, drive_trend=trend, abort_requested=False)


def test_the_indicator_reads_the_hv_now_not_the_peak_of_a_past_ramp() -> None:
    """The end of a sweep: 0.1 s ago the ramp down passed 200 V, now the monitor reads
    about 0 V with 0 V commanded. The old badge (the peak of the newest 0.1 s) said
    HV ON · 200 V; the HV now is below 20 V."""
    t = np.arange(round(0.5 * FS)) / FS
    ramp = np.clip(2000.0 * (0.45 - t), 0.0, None)  # 2 kV/s down to 0 V at 0.45 s
    reading = hv_reading(_live_with(ramp, ramp))
    assert reading is not None and reading.now_V < HV_MEASURED_OFF_V
    assert reading.now_V == pytest.approx(np.abs(ramp[-round(HV_WINDOW_S * FS):]).max())
    assert hv_indicator(reading, "")[0].startswith("HV off")
    assert np.abs(ramp[-round(0.1 * FS):]).max() > 20.0  # what the old badge showed


def test_a_ramp_down_is_its_own_state_and_a_steady_drive_is_on() -> None:
    t = np.arange(round(0.2 * FS)) / FS
    steady = 1000.0 + 100.0 * np.sin(2 * np.pi * 242.0 * t)
    reading = hv_reading(_live_with(steady, steady))
    assert reading is not None and not reading.falling
    assert reading.now_V == pytest.approx(1100.0, abs=1.0)  # DC + AC: the peak of the drive
    ramp = 1000.0 - 2000.0 * t
    assert hv_reading(_live_with(ramp, ramp, trend=-1)).falling  # the worker's block means
    decaying = 300.0 * np.exp(-t / 0.05)  # commanded 0 V, the output still decaying
    reading = hv_reading(_live_with(decaying[:400], np.zeros(400)))
    assert reading.falling and hv_indicator(reading, "")[0].startswith("HV ramping down")
