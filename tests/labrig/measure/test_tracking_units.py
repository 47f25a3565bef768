"""The tracking plan's parts, one at a time, against closed forms (no bench, no session).

The session tests (test_tracking*.py) run the plan on the virtual bench; these drive the
plan's own steps with windows and blocks built here from a single-degree-of-freedom
resonator, so each rule is checked in milliseconds and the mutation run (which runs the
fastest tests first and stops at the first failure) rarely needs a session:

- the phase detector: a window's phase error is the SDOF lag θ = atan2(r/Q, 1 − r²)
  (r = f/f_r) less π/2, positive when the resonance jumped above the drive; the loop's
  first step towards it is (Kp + Ki·T)·Δf, with the gains of its design (labrig.measure.pll:
  Ki·T = 1 − e^{−2πBT}, Kp = Ki·τ_r, τ_r = Q/(πf_r)), also after a bandwidth change;
- the lock and unlock rules as TrackSettings states them (|error| below `lock_rad` for
  `lock_windows` in a row; beyond `unlock_rad`, an amplitude per drive below
  `amplitude_drop` of its reference, or the loop outside the band for `unlock_windows` in a
  row), the reference a first-order average with time constant `amplitude_ref_s`, and the
  amplitude per drive Φ_DC·Φ_AC (the electrostatic force's fundamental);
- the vibration limit: the response is linear in the AC, so one lowering to
  0.9 × limit / amplitude of the AC brings the vibration to 0.9 of the limit;
- the band about the model, shifted to the resonance an acquisition measured;
- the acquisition against an SDOF plant (its dwells step to the phase's f_r, two probes a
  quarter linewidth either side, the fit's f_r and Q the plant's);
- the programme's DC moving at the programme's rate, the dither ±δ = ±(δ/linewidth)·f/Q.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from labrig.bench.config import load_bench, shipped_config
from labrig.measure.acquisition import Block
from labrig.measure.block_plan import PlanStop
from labrig.measure.drive import DriveGenerator, part_edges
from labrig.measure.model_history import ModelAlongHistory
from labrig.measure.pll import wrap
from labrig.measure.programme import dwell_list, ramp, steps
from labrig.measure.tracking import (
    Start,
    TrackPlan,
    TrackSettings,
    _Search,
    _Window,
    programme_from,
)
from labrig.models import FullModel
from labrig.models.errors import ConfigError
from labrig.models.methods import RESONANCE_METHODS
from labrig.models.resonance import Resonance
from labrig.session.records import Event, TrackUpdate

FS = 5000.0  # the fast bench's rate (tests/labrig/fast_bench.py): 0.1 s blocks
N = 500
DC_RATE = 2000.0  # the shipped bench's dc_ramp_V_per_s
END_MASS = 2.0e-3  # kg: k = m(2πf)² is checked with these, not the actuator file's
PAPER_MASS = 3.0e-3
F0 = 200.0
Q0 = 10.0
SETPOINT = -math.pi / 2


@pytest.fixture(scope="module")
def model():
    return FullModel(load_bench(shipped_config("sim.toml")).actuator)


@pytest.fixture(scope="module")
def model_hz(model) -> float:
    """The model's resonance at the programme's 2000 V (the band's centre), ≈ 242 Hz."""
    return ModelAlongHistory(model, "small-signal", 150.0, 0.05).advance(1.0, 2000.0)


def _settings(**kw) -> TrackSettings:
    base = dict(ac_V=150.0, programme=steps([2000.0], 4.0, DC_RATE))
    base.update(kw)
    return TrackSettings(**base)


def _plan(model, settings: TrackSettings | None = None, f0: float = F0, q: float = Q0):
    return TrackPlan(
        settings or _settings(),
        Start(f0, q, "small-signal", 0.05),
        model,
        FS,
        N,
        DC_RATE,
        END_MASS,
        PAPER_MASS,
    )


def sdof_lag(f: float, fr: float, q: float) -> float:
    """θ: how far an SDOF resonator's displacement lags its force (0 … π)."""
    r = f / fr
    return math.atan2(r / q, 1.0 - r * r)


def sdof_gain(f: float, fr: float, q: float) -> float:
    """|H(f)| / |H(0)|."""
    r = f / fr
    return 1.0 / math.hypot(1.0 - r * r, r / q)


def loop_step(bandwidth_Hz: float, update_s: float, fr: float, q: float) -> float:
    """Kp + Ki·T of the loop's design: its first step per Hz of error from rest."""
    g = 1.0 - math.exp(-2.0 * math.pi * bandwidth_Hz * update_s)
    return g + g / update_s * q / (math.pi * fr)


class Windows:
    """Contiguous 0.05 s windows (two per 0.1 s block) fed to the plan's tracking step."""

    def __init__(self, plan: TrackPlan, model_hz: float) -> None:
        self.plan = plan
        self.model_hz = model_hz
        self.index = 0
        self.width = N // 2

    def feed(
        self,
        freq_hz: float,
        error_rad: float = 0.0,
        amp_per_drive: float = 1.0e-9,
        dc_V: float = 2000.0,
        ac_V: float = 150.0,
        amplitude_m: float | None = None,
        gap: int = 0,
    ) -> list:
        """One window; `gap` samples after the last (a window not adjoining the previous
        one carries no share of its frequency)."""
        a = self.index + gap
        b = a + self.width
        self.index = b
        amplitude = amp_per_drive * dc_V * ac_V if amplitude_m is None else amplitude_m
        w = _Window(
            (a + b) / 2 / FS,
            a,
            b,
            freq_hz,
            dc_V,
            ac_V,
            amplitude,
            SETPOINT + error_rad,
            0.0,
            self.model_hz,
        )
        return self.plan._track(w)

    def lock(self, freq_hz: float, **kw) -> list:
        """Good windows until the plan says it locked; returns every record."""
        out = []
        for _ in range(self.plan.s.lock_windows):
            out += self.feed(freq_hz, **kw)
        assert self.plan.locked
        return out


def _tracking(model, fr: float = F0, settings: TrackSettings | None = None, q: float = Q0):
    plan = _plan(model, settings, fr, q)
    plan._lock_on(fr, q)
    return plan, Windows(plan, fr)


def _events(records, kind: str | None = None) -> list[Event]:
    return [r for r in records if isinstance(r, Event) and (kind is None or r.kind == kind)]


def _rows(records) -> list[TrackUpdate]:
    return [r for r in records if isinstance(r, TrackUpdate)]


# -- the phase detector and the loop -------------------------------------------------------


def test_after_a_resonance_jump_the_error_has_the_resonators_sign_and_the_loop_steps_up(
    model,
) -> None:
    _, w = _tracking(model)
    w.lock(F0)
    jumped = F0 + 8.0
    # the resonance jumped above the drive: the displacement lags by less than π/2
    phase = -sdof_lag(F0, jumped, Q0)
    rows = _rows(w.feed(F0, error_rad=phase - SETPOINT))
    assert rows[0].phase_error_rad == pytest.approx(math.pi / 2 - sdof_lag(F0, jumped, Q0))
    assert rows[0].phase_error_rad > 0.3
    # the window's phase inverts to the jumped f_r; the loop steps (Kp + Ki·T)·Δf towards it
    step = loop_step(1.0, 0.05, F0, Q0)
    assert rows[0].freq_Hz == pytest.approx(F0 + step * 8.0, rel=1e-9)
    # below the resonance: the opposite sign, the loop steps down
    _, w = _tracking(model)
    w.lock(F0)
    phase = -sdof_lag(F0, F0 - 5.0, Q0)
    rows = _rows(w.feed(F0, error_rad=phase - SETPOINT))
    assert rows[0].phase_error_rad == pytest.approx(math.pi / 2 - sdof_lag(F0, F0 - 5.0, Q0))
    assert rows[0].phase_error_rad < -0.3
    assert rows[0].freq_Hz == pytest.approx(F0 - step * 5.0, rel=1e-9)


def test_a_window_right_after_a_frequency_step_counts_the_previous_frequencys_share(
    model,
) -> None:
    """A window that starts where the drive stepped from f1 to f2 still rings at f1 for
    part of it: the estimate is the SDOF inversion less w·(f2 − f1), w the transient's
    share (1 − e^{−x})/x, x = T/τ_r."""
    _, w = _tracking(model)
    w.lock(F0)
    before = _rows(w.feed(F0))[0].freq_Hz
    f2 = F0 + 1.0
    rows = _rows(w.feed(f2))  # phase −π/2 at f2: the inversion alone says f2
    x = 0.05 / (Q0 / (math.pi * F0))
    share = (1.0 - math.exp(-x)) / x
    estimate = f2 - share * 1.0
    assert rows[0].freq_Hz == pytest.approx(
        before + loop_step(1.0, 0.05, F0, Q0) * (estimate - before), rel=1e-9
    )


def test_a_bandwidth_change_retunes_the_gains_at_the_next_block_and_is_recorded(model) -> None:
    plan, w = _tracking(model)
    w.lock(F0)
    drive = DriveGenerator(FS, DC_RATE)
    plan.set_bandwidth(2.0)
    assert plan.loop.gains.bandwidth_Hz == 1.0  # not before the next block
    block = _quiet_block(1000)
    records = plan.step(block, drive)
    g = 1.0 - math.exp(-2.0 * math.pi * 2.0 * 0.05)
    tau = Q0 / (math.pi * plan.loop.freq_hz)
    assert plan.loop.gains.ki_per_s == pytest.approx(g / 0.05, rel=1e-12)
    assert plan.loop.gains.kp == pytest.approx(g / 0.05 * tau, rel=1e-12)
    settings = _events(records, "setting")
    assert [(e.time_s, e.message) for e in settings] == [(1000 / FS, "bandwidth_Hz=2.0")]
    # the same bandwidth again is no change: no event
    plan.set_bandwidth(2.0)
    assert _events(plan.step(_quiet_block(1500), drive), "setting") == []
    # the next window's step uses the new gains
    before = plan.loop.freq_hz
    rows = _rows(w.feed(before, error_rad=-sdof_lag(before, before + 4.0, Q0) - SETPOINT))
    assert rows[0].freq_Hz == pytest.approx(before + loop_step(2.0, 0.05, F0, Q0) * 4.0)


def test_a_bandwidth_the_update_rate_cannot_carry_is_refused(model) -> None:
    plan = _plan(model)
    with pytest.raises(ConfigError, match=r"tracking: bandwidth 6\.0 Hz: .*at most 5 Hz"):
        plan.set_bandwidth(6.0)  # B·T ≤ 0.25 with T = 0.05 s
    plan.set_bandwidth(5.0)


def test_the_band_offset_and_the_programme_hold_apply_at_the_next_block_as_events(
    model,
) -> None:
    plan, w = _tracking(model)
    drive = DriveGenerator(FS, DC_RATE)
    plan.hold_programme(False)  # not held already: no change, no event
    assert _events(plan.step(_quiet_block(1500), drive), "setting") == []
    plan.set_band_offset(3.5)
    plan.hold_programme(True)
    assert plan.band_offset_hz == 0.0 and not plan.programme_held
    records = plan.step(_quiet_block(2000), drive)
    assert [(e.time_s, e.message) for e in _events(records, "setting")] == [
        (0.4, "band_offset_Hz=3.5"),
        (0.4, "programme_held=1"),
    ]
    assert plan.band_offset_hz == 3.5 and plan.programme_held
    plan.hold_programme(False)
    records = plan.step(_quiet_block(2500), drive)
    assert [e.message for e in _events(records, "setting")] == ["programme_held=0"]
    # the band now lies 3.5 Hz above the model: 183.5 … 223.5 Hz
    plan.loop.reset(300.0)
    rows = w.feed(300.0, error_rad=0.0)
    assert plan.loop.freq_hz == pytest.approx(F0 + 3.5 + 20.0)
    assert _rows(rows)[0].freq_Hz == pytest.approx(223.5)


# -- lock and unlock -------------------------------------------------------------------------


def test_lock_needs_lock_windows_good_windows_in_a_row(model) -> None:
    plan, w = _tracking(model)
    for error in (0.19, -0.19):
        w.feed(F0, error_rad=error)
    w.feed(F0, error_rad=0.21)  # above lock_rad: the count starts again
    assert not plan.locked
    for _ in range(2):
        w.feed(plan.loop.freq_hz, error_rad=0.1)
    assert not plan.locked
    records = w.feed(plan.loop.freq_hz, error_rad=0.1)
    assert plan.locked
    (lock,) = _events(records, "lock")
    assert lock.message == f"locked at {plan.loop.freq_hz:.3f} Hz"
    assert lock.time_s == pytest.approx((w.index - 125) / FS)
    assert _rows(records)[0].locked


def test_a_phase_error_beyond_the_limit_for_unlock_windows_in_a_row_loses_the_lock(
    model,
) -> None:
    plan, w = _tracking(model)
    w.lock(F0)
    # right after the lock: one window beyond ±0.5 rad is not yet a loss
    assert _events(w.feed(F0, error_rad=0.6), "unlock") == []
    assert plan.locked
    w.feed(plan.loop.freq_hz, error_rad=0.45)  # inside the limit: the count starts again
    w.feed(plan.loop.freq_hz, error_rad=-0.6)
    assert plan.locked
    f = plan.loop.freq_hz
    records = w.feed(f, error_rad=-0.6)
    (unlock,) = _events(records, "unlock")
    assert not plan.locked and plan.state == "reacquire-pending"
    estimate = _rows(records)[0].freq_Hz  # not checked here: the message's figure is the loop's
    assert unlock.message == (
        f"lock lost at {plan.loop.freq_hz:.3f} Hz: phase error -0.60 rad (limit ±0.5); "
        "answer: reacquire"
    )
    assert estimate == plan.loop.freq_hz
    assert not _rows(records)[0].locked


def test_an_error_exactly_at_a_limit_is_neither_good_nor_a_reason(model) -> None:
    """TrackSettings: locked below `lock_rad`, lost above `unlock_rad`; a window exactly at
    a limit (the limits set to the error the plan computes for that window) is neither."""
    error = wrap((SETPOINT + 0.15) - SETPOINT)
    plan, w = _tracking(model, settings=_settings(lock_rad=error))
    for _ in range(5):
        w.feed(F0, error_rad=0.15)
    assert not plan.locked
    edge = wrap((SETPOINT + 0.55) - SETPOINT)
    plan, w = _tracking(model, settings=_settings(unlock_rad=edge))
    w.lock(F0)
    for _ in range(4):
        assert _events(w.feed(F0, error_rad=0.55), "unlock") == []
    assert plan.locked


def test_lock_loss_answered_with_stop_ends_the_run_with_the_window_rows(model) -> None:
    _, w = _tracking(model, settings=_settings(on_lock_loss="stop"))
    w.lock(F0)
    w.feed(F0, error_rad=0.7)
    with pytest.raises(PlanStop) as stop:
        w.feed(F0, error_rad=0.7)
    assert stop.value.status == "failed"
    assert stop.value.reason.startswith("tracking: lock lost at ")
    assert stop.value.reason.endswith("phase error +0.70 rad (limit ±0.5); answer: stop")
    assert [type(r) for r in stop.value.records] == [TrackUpdate, Event]


def test_a_hold_freezes_the_loop_regains_the_lock_or_reacquires_after_its_timeout(
    model,
) -> None:
    settings = _settings(on_lock_loss="hold", hold_timeout_s=0.5)
    plan, w = _tracking(model, settings=settings)
    w.lock(F0)
    w.feed(F0, error_rad=0.8)
    records = w.feed(F0, error_rad=0.8)
    (unlock,) = _events(records, "unlock")
    held_at = plan.loop.freq_hz
    assert unlock.message.endswith("answer: hold")
    # held: the loop does not follow the windows' estimates (0.1 rad: a good window)
    w.feed(held_at, error_rad=0.1)
    assert plan.loop.freq_hz == held_at
    w.feed(held_at, error_rad=0.0)
    records = w.feed(held_at, error_rad=0.0)
    (regained,) = _events(records, "lock")
    assert regained.message == f"lock regained at {held_at:.3f} Hz"
    # lost again, and no good window for longer than the timeout: re-acquire
    w.feed(held_at, error_rad=0.8)
    w.feed(held_at, error_rad=0.8)
    lost_at = w.index / FS - 0.025
    timeout = []
    for _ in range(40):  # 2 s of windows, four times the timeout
        records = w.feed(held_at, error_rad=0.3)
        timeout = _events(records, "info")
        assert plan.locked is False
        if timeout:
            break
    assert timeout[0].message == "tracking: no lock after holding 0.5 s: re-acquiring"
    # the first window more than 0.5 s after the loss (windows every 0.05 s)
    assert timeout[0].time_s == pytest.approx(lost_at + 0.55)
    assert plan.state == "reacquire-pending"


def test_the_hold_times_out_only_after_its_timeout_and_reacquires_from_the_estimate(
    model,
) -> None:
    """A window exactly `hold_timeout_s` after the loss (the timeout set to that window's
    time less the loss's) does not re-acquire yet, the next does; the acquisition then
    starts where the last window's phase puts f_r (the SDOF inversion of a 0.3 rad error:
    θ = π/2 − 0.3)."""
    t_loss = (9 * 250 + 10 * 250) / 2 / FS  # the tenth window (two bad after eight)
    t_edge = (19 * 250 + 20 * 250) / 2 / FS
    settings = _settings(on_lock_loss="hold", hold_timeout_s=t_edge - t_loss)
    plan, w = _tracking(model, settings=settings)
    for _ in range(8):
        w.feed(F0)
    w.feed(F0, error_rad=0.8)
    assert _events(w.feed(F0, error_rad=0.8), "unlock")
    assert plan.holding_since == t_loss
    for _ in range(10):
        assert _events(w.feed(F0, error_rad=0.3), "info") == []
    (timeout,) = _events(w.feed(F0, error_rad=0.3), "info")
    assert "re-acquiring" in timeout.message
    drive = DriveGenerator(FS, DC_RATE)
    plan._next_command(drive)
    theta = math.pi / 2 - 0.3
    r = brentq(lambda r: math.atan2(r / Q0, 1 - r * r) - theta, 0.5, 1.0)
    assert plan.state == "acquire"
    assert drive.freq_hz == pytest.approx(F0 / r, rel=1e-9)


def test_the_amplitude_reference_is_the_lock_windows_mean_and_a_drop_loses_the_lock(
    model,
) -> None:
    _, w = _tracking(model)
    w.feed(F0)
    w.feed(F0)
    w.feed(F0, amp_per_drive=1.0e-9)  # the lock
    w.feed(F0, amp_per_drive=2.0e-9)
    w.feed(F0, amp_per_drive=3.0e-9)  # the reference: the mean of the three, 2e-9
    assert _events(w.feed(F0, amp_per_drive=1.1e-9), "unlock") == []  # 55 % < 60 %: one
    records = w.feed(F0, amp_per_drive=1.1e-9)
    (unlock,) = _events(records, "unlock")
    assert "amplitude 55% of its reference (limit 60%)" in unlock.message


def test_the_amplitude_reference_follows_with_its_time_constant(model) -> None:
    """After the reference settles at a, n windows at 0.65a move it to
    0.65a + 0.35a(1 − T/τ)ⁿ (a first-order average, T = 0.05 s, τ = 5 s): a window just
    below 60 % of that is a reason, one just above is not."""
    plan, w = _tracking(model)
    w.lock(F0)
    for _ in range(2):
        w.feed(F0)
    n = 20
    for _ in range(n):
        w.feed(F0, amp_per_drive=0.65e-9)
    ref = 0.65 + 0.35 * (1.0 - 0.05 / 5.0) ** n
    w.feed(F0, amp_per_drive=0.6 * ref * 1.01e-9)
    ref += 0.01 * (0.6 * ref * 1.01 - ref)
    assert plan.locked
    w.feed(F0, amp_per_drive=0.6 * ref * 0.99e-9)
    records = w.feed(F0, amp_per_drive=0.6 * ref * 0.99e-9)
    assert len(_events(records, "unlock")) == 1


def test_a_reference_time_constant_shorter_than_a_window_keeps_the_last_amplitude(
    model,
) -> None:
    """τ = 25 ms < T = 50 ms: the average's step is capped at 1 (it cannot overshoot), so the
    reference is the last window's amplitude: 1.0, then one at 0.7 and a drop to 0.41 (below
    60 % of 0.7, though above 60 % of the lock windows' mean) loses the lock."""
    _, w = _tracking(model, settings=_settings(amplitude_ref_s=0.025))
    w.lock(F0)
    for _ in range(2):
        w.feed(F0)
    w.feed(F0, amp_per_drive=0.7e-9)
    w.feed(F0, amp_per_drive=0.41e-9)
    records = w.feed(F0, amp_per_drive=0.41e-9)
    (unlock,) = _events(records, "unlock")
    assert "amplitude 59% of its reference" in unlock.message


def test_the_amplitude_is_per_volt_squared_of_drive_also_below_one_volt_squared(model) -> None:
    """The force's fundamental is ∝ Φ_DC·Φ_AC: a drive of 1 V DC × 0.5 V AC with an eighth
    of the response of 4 V × 1 V is the same amplitude per drive, no drop."""
    plan, w = _tracking(model)
    for _ in range(6):
        w.feed(F0, dc_V=4.0, ac_V=1.0)
    assert plan.locked
    for _ in range(4):
        records = w.feed(F0, dc_V=1.0, ac_V=0.5)
        assert _events(records, "unlock") == []
    assert plan.locked


def test_the_loop_leaving_the_band_is_held_at_its_edge_and_is_a_reason(model) -> None:
    plan, w = _tracking(model)
    w.lock(F0)
    # a phase 0.05 rad from zero lag inverts to ≈ 495 Hz: the loop would leave the band
    records = w.feed(F0, error_rad=-0.05 - SETPOINT)
    assert plan.loop.freq_hz == F0 + 20.0
    assert _rows(records)[0].freq_Hz == F0 + 20.0
    records = w.feed(F0 + 20.0, error_rad=-0.05 - SETPOINT)
    (unlock,) = _events(records, "unlock")
    assert "frequency outside 180.00 … 220.00 Hz (band about the model)" in unlock.message
    assert "phase error +1.52 rad (limit ±0.5); frequency outside" in unlock.message


# -- the vibration limit ---------------------------------------------------------------------


def test_the_vibration_limit_lowers_the_ac_once_to_nine_tenths_of_it(model) -> None:
    """The figures of the warning sit 0.3 ppm below a rounding edge (1999.5 µm, 1500.5 µm),
    so a unit factor off by 1 ppm shows."""
    limit = 1500.5e-6 * (1.0 - 3e-7)
    amplitude = 1999.5e-6 * (1.0 - 3e-7)
    plan, w = _tracking(model, settings=_settings(max_amplitude_m=limit))
    w.lock(F0, amplitude_m=1.0e-3)
    records = w.feed(F0, amplitude_m=amplitude)  # at 150 V AC
    (warning,) = _events(records, "warning")
    lowered = 150.0 * 0.9 * limit / amplitude
    assert plan.ac_V == pytest.approx(lowered)
    assert warning.message == (
        f"vibration 1999 µm above the limit 1500 µm: AC lowered from 150.0 to {lowered:.1f} V"
    )
    # windows still driven at 150 V (the write-ahead): at the lowered AC the response is
    # 0.9 of the limit, so no second lowering
    for _ in range(3):
        assert _events(w.feed(F0, amplitude_m=amplitude), "warning") == []
    at_lowered = amplitude * lowered / 150.0
    assert at_lowered == pytest.approx(0.9 * limit)
    assert _events(w.feed(F0, ac_V=lowered, amplitude_m=at_lowered), "warning") == []
    assert plan.ac_V == pytest.approx(lowered)
    # the next block is driven at the lowered AC
    drive = DriveGenerator(FS, DC_RATE)
    plan._next_command(drive)
    drive.block(N)
    assert drive.ac_V == pytest.approx(lowered)
    # below the limit: nothing
    plan2, w2 = _tracking(model, settings=_settings(max_amplitude_m=1.5e-3))
    for _ in range(5):
        assert _events(w2.feed(F0, amplitude_m=1.49e-3), "warning") == []
    assert plan2.ac_V == 150.0


# -- the rows ----------------------------------------------------------------------------------


def test_a_row_carries_the_window_the_stiffness_and_the_scatter(model) -> None:
    """k = m(2πf)² for both masses, σ(k) = 2kσ_f/f, and σ_f the scatter of the last
    `q_window_s` (2 s: 40 windows) of innovations (each window's estimate less the loop's
    frequency before it, NaN until eight) times the loop's noise factor √(g/(2 − g)),
    g = 1 − e^{−2πBT}. Ten windows ±1 Hz, then forty ±0.1 Hz: only the forty count at the
    end. The windows do not adjoin, so each estimate is the window's drive frequency."""
    _, w = _tracking(model)
    rows = []
    freqs = [F0 + (1.0 if i % 2 else -1.0) * (1.0 if i < 10 else 0.1) for i in range(50)]
    for f in freqs:
        rows += _rows(w.feed(f, gap=1))
    loop_before = [F0] + [r.freq_Hz for r in rows[:-1]]
    innovations = np.array(freqs) - np.array(loop_before)
    g = 1.0 - math.exp(-2.0 * math.pi * 0.05)
    noise = math.sqrt(g / (2 - g))
    assert all(math.isnan(r.freq_stderr_Hz) for r in rows[:7])
    assert rows[7].freq_stderr_Hz == pytest.approx(np.std(innovations[:8], ddof=1) * noise)
    row = rows[-1]
    assert row.freq_stderr_Hz == pytest.approx(np.std(innovations[-40:], ddof=1) * noise)
    f = row.freq_Hz
    k = END_MASS * (2 * math.pi * f) ** 2
    assert row.stiffness_N_per_m == pytest.approx(k)
    assert row.stiffness_paper_N_per_m == pytest.approx(PAPER_MASS * (2 * math.pi * f) ** 2)
    assert row.stiffness_stderr_N_per_m == pytest.approx(2 * k * row.freq_stderr_Hz / f)
    assert row.drive_freq_Hz == F0 + 0.1 and row.dc_V == 2000.0 and row.ac_V == 150.0
    assert row.amplitude_m == pytest.approx(1e-9 * 2000 * 150)
    assert row.model_freq_Hz == F0 and row.q == Q0 and row.locked
    # no dither regression has run: Q is the plan's, its error unknown
    assert all(math.isnan(r.q_stderr) for r in rows)


def test_a_short_q_window_still_spans_eight_windows(model) -> None:
    """q_window_s = 0.3 s is six windows of 0.05 s; the regression needs eight (labrig.
    measure.pll), so σ_f is the scatter of the last eight innovations."""
    _, w = _tracking(model, settings=_settings(q_window_s=0.3))
    rows = []
    freqs = [F0 + (1.0 if i % 2 else -1.0) * (1.0 if i < 6 else 0.1) for i in range(16)]
    for f in freqs:
        rows += _rows(w.feed(f, gap=1))
    loop_before = [F0] + [r.freq_Hz for r in rows[:-1]]
    innovations = np.array(freqs) - np.array(loop_before)
    g = 1.0 - math.exp(-2.0 * math.pi * 0.05)
    expected = np.std(innovations[-8:], ddof=1) * math.sqrt(g / (2 - g))
    assert rows[-1].freq_stderr_Hz == pytest.approx(expected)


# -- the band follows the measured resonance ----------------------------------------------


@pytest.mark.parametrize(
    ("fr", "dwells", "clamped", "offset"),
    [
        (205.0, (203.0, 206.0, 209.0), 0, 5.0),
        (203.0, (203.0, 206.0, 209.0), 0, 3.0),  # at a dwell: bracketed
        (209.0, (203.0, 206.0, 209.0), 0, 9.0),
        (210.0, (203.0, 206.0, 209.0), 0, 0.0),  # extrapolated: not a measurement
        (202.0, (203.0, 206.0, 209.0), 0, 0.0),
        (205.0, (203.0, 206.0, 209.0), 1, 0.0),  # the band held the acquisition back
        (205.0, (), 0, 0.0),
    ],
)
def test_a_lock_centres_the_band_on_a_resonance_the_dwells_bracket(
    model, fr, dwells, clamped, offset
) -> None:
    plan = _plan(model)
    plan._acquired = [(f, 0.0) for f in dwells]
    plan._clamped = clamped
    plan._lock_on(fr, 12.0)
    assert plan.band_offset_hz == offset
    assert plan.loop.freq_hz == fr and plan.q == 12.0 and plan.state == "track"
    assert not plan.locked
    # the loop's gains are those of the measured resonance and Q
    g = 1.0 - math.exp(-2.0 * math.pi * 0.05)
    assert plan.loop.gains.kp == pytest.approx(g / 0.05 * 12.0 / (math.pi * fr))
    # the band: model (200 Hz) + offset ± 20 Hz
    assert plan._in_band(1000.0) == 220.0 + offset
    assert plan._in_band(0.0) == 180.0 + offset


# -- the acquisition fit ---------------------------------------------------------------------


def _sdof_dwells(freqs, fr, q):
    return [(f, -sdof_lag(f, fr, q)) for f in freqs]


@pytest.mark.parametrize(("fr", "q"), [(201.0, 12.0), (199.3, 8.0)])
def test_the_acquisition_fit_returns_the_resonators_f_r_and_q(model, fr, q) -> None:
    plan = _plan(model)
    plan._acquired = _sdof_dwells((195.0, 200.0, 205.0), fr, q)
    got_fr, got_q = plan._fit_acquired(200.0)
    assert got_fr == pytest.approx(fr, rel=1e-7)
    assert got_q == pytest.approx(q, rel=1e-6)


def test_the_acquisition_fit_takes_a_q_of_one(model) -> None:
    """A heavily damped film (Q = 1) is still a resonance the fit may report (Q > 0.5)."""
    plan = _plan(model, q=1.0)
    plan._acquired = _sdof_dwells((180.0, 200.0, 220.0), 200.0, 1.0)
    got_fr, got_q = plan._fit_acquired(200.5)
    assert got_fr == pytest.approx(200.0, rel=1e-6)
    assert got_q == pytest.approx(1.0, rel=1e-6)


def test_the_acquisition_fit_uses_only_dwells_within_two_linewidths(model) -> None:
    plan = _plan(model)
    near = _sdof_dwells((195.0, 200.0, 205.0), 201.0, 12.0)
    # 2·200/10 = 40 Hz: a dwell at 240 Hz or beyond is not used (another mode, say)
    plan._acquired = [*near, (240.0, 1.0), (150.0, -3.0)]
    got_fr, got_q = plan._fit_acquired(200.0)
    assert got_fr == pytest.approx(201.0, rel=1e-7)
    assert got_q == pytest.approx(12.0, rel=1e-6)


@pytest.mark.parametrize(
    "acquired",
    [
        _sdof_dwells((195.0, 205.0), 201.0, 12.0),  # two dwells: no fit
        _sdof_dwells((200.0, 200.0, 200.0), 201.0, 12.0),  # one frequency: no slope
        _sdof_dwells((195.0, 200.0, 205.0), 226.0, 10.0),  # a fit beyond a linewidth
    ],
)
def test_the_acquisition_fit_falls_back_to_the_estimate(model, acquired) -> None:
    plan = _plan(model)
    plan._acquired = acquired
    assert plan._fit_acquired(200.0) == (200.0, Q0)


# -- the acquisition on an SDOF plant ------------------------------------------------------


class Plant:
    """An SDOF resonator driven by a DriveGenerator: every part of a block at its own
    frequency, in steady state (the plan waits `ring_constants` ring times after a step).
    With `transient`, a change of frequency moves the response from the old steady state
    to the new one with the resonator's envelope time constant τ_r = Q/(πf_r)."""

    def __init__(
        self,
        fr: float,
        q: float,
        delay_s: float = 0.0,
        scale_m: float = 1e-4,
        transient: bool = False,
    ) -> None:
        self.fr, self.q, self.delay_s, self.scale_m = fr, q, delay_s, scale_m
        self.transient = transient
        self._last: tuple[float, int, float | None] | None = None  # (f, from, previous f)

    def _steady(self, f: float, ph: np.ndarray) -> np.ndarray:
        lag = sdof_lag(f, self.fr, self.q) + 2.0 * math.pi * f * self.delay_s
        return self.scale_m * sdof_gain(f, self.fr, self.q) * np.sin(ph - lag)

    def block(self, drive: DriveGenerator) -> Block:
        start = drive.samples
        parts = drive._schedule or (drive.freq_hz,)  # (what it will generate)
        phase0 = drive.phase_rad
        hv = drive.block(N)
        disp = np.empty(N)
        phi = phase0
        edges = part_edges(N, len(parts))
        tau_samples = self.q / (math.pi * self.fr) * FS
        for f, a, b in zip(parts, edges[:-1], edges[1:], strict=True):
            dphi = 2.0 * math.pi * f / FS
            ph = phi + dphi * np.arange(b - a)
            disp[a:b] = self._steady(f, ph)
            if self._last is None or self._last[0] != f:
                old = self._last[0] if self._last is not None else None
                self._last = (f, start + a, old)
            if self.transient and self._last[2] is not None:
                k = start + a + np.arange(b - a) - self._last[1]
                disp[a:b] += (self._steady(self._last[2], ph) - disp[a:b]) * np.exp(
                    -k / tau_samples
                )
            phi = math.fmod(phi + dphi * (b - a), 2.0 * math.pi)
        return Block(start, hv, hv, np.zeros(N), disp, np.ones(N, dtype=bool))


def _run(plan: TrackPlan, plant: Plant, blocks: int, until=None, ahead: int = 2, log=None):
    """The engine's loop: `ahead` blocks generated beyond the one read (the tracking runs'
    write-ahead), so a command the plan gives while reading block k drives block
    k + ahead + 1. `log(plan, drive)` is called after every step."""
    drive = DriveGenerator(FS, DC_RATE)
    records = list(plan.begin(drive))
    queue = [plant.block(drive) for _ in range(ahead)]
    for _ in range(blocks):
        queue.append(plant.block(drive))
        records += plan.step(queue.pop(0), drive)
        if log is not None:
            log(plan, drive)
        if until is not None and until(plan):
            break
    return records, drive


def test_the_acquisition_dwells_towards_the_phases_f_r_probes_either_side_and_locks(
    model, model_hz
) -> None:
    plan = _plan(model, f0=model_hz)
    fr = model_hz + 5.0
    records, _ = _run(plan, Plant(fr, 10.0), 60, until=lambda p: p.state == "track")
    assert plan.state == "track"
    (acquired,) = [e for e in _events(records, "info") if "acquired" in e.message]
    assert acquired.message == (
        f"tracking: acquired f_r = {fr:.3f} Hz, Q = 10.0 at 2000 V after 4 dwells"
    )
    assert plan.loop.freq_hz == pytest.approx(fr, rel=1e-7)
    assert plan.q == pytest.approx(10.0, rel=1e-5)
    # the dwells: the start, the phase's f_r (exact for an SDOF), f_r ± a quarter linewidth
    lw = fr / 10.0
    got = [f for f, _ in plan._acquired]
    assert got[0] == model_hz
    np.testing.assert_allclose(got[1:], [fr, fr + lw / 4, fr - lw / 4], rtol=1e-7)
    # the band now about the measured resonance: 5 Hz above the model (which creeps a
    # little: the film's dashpot under 2000 V for the 1 s ramp and the dwells)
    assert plan.band_offset_hz == pytest.approx(5.0, abs=0.2)


def test_the_acquisition_reads_a_dwell_only_once_the_resonator_has_settled(model, model_hz) -> None:
    """The plant with its transient after each frequency step, Q = 30: 5 ring times
    (5Q/(πf_r) ≈ 0.19 s) are nearly two blocks. A dwell read from the first whole block at
    its frequency (e^{−t/τ} still ≈ 8 % at its start) would misplace f_r; read after
    `ring_constants` = 5 ring times, the fit is the plant's f_r and Q."""
    plan = _plan(model, f0=model_hz, q=30.0)
    fr = model_hz + 5.0
    _run(plan, Plant(fr, 30.0, transient=True), 120, until=lambda p: p.state == "track")
    assert plan.state == "track"
    assert plan.loop.freq_hz == pytest.approx(fr, abs=0.01)
    assert plan.q == pytest.approx(30.0, rel=0.01)


def test_the_search_finds_a_resonance_beyond_the_band_and_acquires_it(model, model_hz) -> None:
    """The plant 37 Hz below the model: the first pass (±20 Hz, steps of 0.4 linewidths
    about the prediction) has its largest response at an edge, the second (±40 Hz) at
    4 steps below the centre; the event states that dwell's response per volt of AC, the
    SDOF's scale·|H(f)|/|H(0)| over the 150 V AC. The scale puts that figure 0.3 ppm below
    the rounding edge 6.645 µm/V, so a unit factor off by 1 ppm shows in the message."""
    fr = model_hz - 37.0
    # the search's centre is the model when it begins (the film has crept a little since
    # the start): read it from a first run, the plan being deterministic
    plan = _plan(model, f0=model_hz)
    _run(plan, Plant(fr, 10.0), 200, until=lambda p: p.state == "track")
    centre = plan._search.centre_hz
    assert centre == pytest.approx(model_hz, abs=0.1)
    peak = centre - 4 * 0.4 * centre / 10.0
    plan = _plan(model, f0=model_hz)
    per_volt_um = 6.645 * (1.0 - 3e-7)
    scale_m = per_volt_um * 1e-6 * 150.0 / sdof_gain(peak, fr, 10.0)
    plant = Plant(fr, 10.0, scale_m=scale_m)
    records, drive = _run(plan, plant, 200, until=lambda p: p.state == "track")
    assert plan.state == "track"
    # every event in seconds of the run (the widening pass's too)
    assert len(_events(records)) >= 4
    assert all(0.0 <= e.time_s <= drive.samples / FS for e in _events(records))
    (found,) = [e for e in _events(records, "info") if "search found" in e.message]
    assert found.message.startswith(
        f"tracking: search found the largest response at {peak:.1f} Hz "
        "(6.64 µm per V of AC); acquiring there, the band now about the model -3"
    )
    assert plan.loop.freq_hz == pytest.approx(fr, rel=1e-6)


def test_a_search_that_finds_no_peak_fails_naming_its_range_and_largest_response(
    model, model_hz
) -> None:
    """The plant 150 Hz above the model, beyond the ±100 Hz search: the largest response
    is at the range's top. The failure names the range the search measured, its centre,
    and that response per volt of AC, scale·|H(f)|/|H(0)|/150 V, with the scale chosen to
    put it 0.3 ppm below the rounding edge 1.235 µm/V."""
    fr = model_hz + 150.0
    plan = _plan(model, f0=model_hz)
    with pytest.raises(PlanStop):
        _run(plan, Plant(fr, 10.0), 400)
    measured = sorted(plan._search.response)
    top = measured[-1]
    assert top <= model_hz + 100.0 + 1e-9 and top > model_hz + 100.0 - 10.0
    per_volt_um = 1.235 * (1.0 - 3e-7)
    scale_m = per_volt_um * 1e-6 * 150.0 / sdof_gain(top, fr, 10.0)
    plan = _plan(model, f0=model_hz)
    with pytest.raises(PlanStop) as stop:
        _run(plan, Plant(fr, 10.0, scale_m=scale_m), 400)
    centre = plan._search.centre_hz
    assert stop.value.status == "failed"
    assert stop.value.reason == (
        f"tracking: no resonance between {measured[0]:.1f} and {top:.1f} Hz (searched from "
        f"{centre:.2f} Hz): the largest response, 1.23 µm per V of AC at {top:.1f} Hz, "
        "is at the edge"
    )
    assert measured[0] == pytest.approx(centre - 100.0, abs=0.4 * centre / 10.0)


def test_begin_states_the_start_and_a_pause_ramps_back_in_to_reacquire(model, model_hz) -> None:
    plan = _plan(model, f0=model_hz)
    drive = DriveGenerator(FS, DC_RATE)
    (event,) = plan.begin(drive)
    assert event.message == (
        "tracking: steps 2000 hold 4; ramping to 2000 V DC + 150 V AC at the model's "
        f"{model_hz:.2f} Hz, loop bandwidth 1 Hz"
    )
    asked = _plan(model, _settings(start_hz=230.0), f0=model_hz)
    (event,) = asked.begin(DriveGenerator(FS, DC_RATE))
    assert f"at 230.00 Hz as asked (the model's {model_hz:.2f} Hz)" in event.message
    # locked, then paused: ramp in again at the programme's voltage, re-acquire
    _, drive = _run(plan, Plant(model_hz, 10.0), 80, until=lambda p: p.locked)
    assert plan.locked
    f = plan.loop.freq_hz
    (resumed,) = plan.interrupted(drive)
    assert resumed.kind == "info"
    assert resumed.message == f"tracking: resumed; re-acquiring near {f:.2f} Hz at 2000 V"
    assert resumed.time_s == drive.samples / FS
    assert not plan.locked and plan.state == "ramp-in"
    assert drive.freq_hz == f


def test_one_window_per_block_acquires_and_tracks(model, model_hz) -> None:
    """windows_per_block = 1 (the loop updated once a block): the same acquisition."""
    plan = _plan(model, _settings(windows_per_block=1), f0=model_hz)
    fr = model_hz + 5.0
    _run(plan, Plant(fr, 10.0), 60, until=lambda p: p.state == "track")
    assert plan.state == "track"
    assert plan.loop.freq_hz == pytest.approx(fr, rel=1e-7)


def test_the_search_runs_once_per_acquisition_then_fails(model, model_hz) -> None:
    """One dwell allowed: the first acquisition gives up and searches; the acquisition at
    the search's peak gives up too, and the plan fails then instead of searching again."""
    settings = _settings(acquire_max_dwells=1)
    plan = _plan(model, settings, f0=model_hz)
    with pytest.raises(PlanStop) as stop:
        _run(plan, Plant(model_hz - 37.0, 10.0), 300)
    assert "could not acquire the resonance near " in stop.value.reason
    assert "within 1 dwells" in stop.value.reason
    # the band had moved to the search's peak, about 38.7 Hz below the model
    assert plan.band_offset_hz == pytest.approx(-4 * 0.4 * model_hz / 10.0, abs=0.2)


def test_the_search_grid_is_symmetric_about_its_centre_limits_included() -> None:
    """centre ± i·step for |i| ≤ ⌈half width / step⌉, inside [low, high] (both included),
    less what was measured already."""
    search = _Search(200.0, 0.5, 199.0, 201.5, 2.0)
    search.response[200.5] = 1.0
    points = TrackPlan._search_grid(search)
    assert sorted(points) == [199.0, 199.5, 200.0, 201.0, 201.5]
    assert (search.queue_low, search.queue_high) == (199.0, 201.5)


def test_an_acquisition_that_never_settles_fails_after_its_dwells(model, model_hz) -> None:
    """The phase keeps pointing beyond the band (a resonance 60 Hz up, no search): the
    plan dwells `acquire_max_dwells` times and fails on the next reading."""
    settings = _settings(acquire_max_dwells=4, search_span_Hz=0.0)
    plan = _plan(model, settings, f0=model_hz)
    plant = Plant(model_hz + 60.0, 10.0)
    drive = DriveGenerator(FS, DC_RATE)
    plan.begin(drive)
    with pytest.raises(PlanStop) as stop:
        for _ in range(80):
            plan.step(plant.block(drive), drive)
    assert len(plan._acquired) == 4
    assert stop.value.status == "failed"
    assert stop.value.reason.startswith("tracking: could not acquire the resonance near ")
    assert "within 4 dwells (last phase " in stop.value.reason
    assert stop.value.reason.endswith(f"at {plan._dwell.freq_hz:.2f} Hz)")


def test_a_window_reads_the_phase_behind_the_laser_delay(model) -> None:
    """The displacement chain's delay d adds a lag 2πf·d the plan takes back out."""
    settings = _settings(laser_delay_s=0.002)
    plan = _plan(model, settings)
    plant = Plant(205.0, 10.0, delay_s=0.002)
    drive = DriveGenerator(FS, DC_RATE)
    drive.set(2000.0, 150.0, 201.0)
    drive.block(N * 12)  # ramped in
    block = plant.block(drive)
    windows = plan._windows(block, (201.0, 201.0))
    assert len(windows) == 2
    for i, win in enumerate(windows):
        assert win.phase_rad == pytest.approx(-sdof_lag(201.0, 205.0, 10.0), abs=1e-9)
        assert win.freq_hz == 201.0
        assert win.time_s == pytest.approx((block.start_index + 125 + 250 * i) / FS)
        assert win.dc_V == pytest.approx(2000.0) and win.ac_V == pytest.approx(150.0)
        assert win.start_index == block.start_index + 250 * i
        assert win.stop_index == block.start_index + 250 * (i + 1)


def test_a_window_the_lockin_refuses_is_skipped(model) -> None:
    plan = _plan(model)
    block = _quiet_block(0)
    # 2f at or above the Nyquist frequency (2.5 kHz): the lock-in refuses it
    assert plan._windows(block, (1250.0, 1250.0)) == []
    assert plan._windows(_quiet_block(N), None) == []


def test_a_window_with_an_invalid_laser_reading_is_not_read(model) -> None:
    """A non-finite displacement (the laser out of range) in a window: that window gives no
    estimate (the engine answers the block); the other window of the block is read."""
    plan = _plan(model)
    block = _quiet_block(0)
    block.displacement_m[10] = np.nan
    windows = plan._windows(block, (200.0, 200.0))
    assert [w.start_index for w in windows] == [250]


@pytest.mark.parametrize(
    "programme",
    [
        ramp(1000.0, 3000.0, 100.0),
        ramp(1000.0, 3000.0, 100.0, "updown"),
        steps([1000.0, 2000.0], 4.0, DC_RATE),
        dwell_list([(1000.0, 3.0), (2500.0, 5.0)], DC_RATE),
    ],
)
def test_a_programme_reads_back_from_its_kind_and_text(programme) -> None:
    back = programme_from(programme.kind, programme.text, DC_RATE)
    assert back == programme


def _quiet_block(start: int) -> Block:
    t = (start + np.arange(N)) / FS
    hv = 2000.0 + 150.0 * np.sin(2 * math.pi * 200.0 * t)
    return Block(
        start, hv, hv, np.zeros(N), 1e-5 * np.cos(2 * math.pi * 200.0 * t), np.ones(N, dtype=bool)
    )


def test_the_model_along_the_history_uses_the_runs_ac_and_damping(model, monkeypatch) -> None:
    """A scene method other than small-signal is evaluated at the run's AC and the planning
    damping: a probe method whose answer is built from them shows which the plan passed."""
    seen = []

    def probe(model, op):
        seen.append((op.ac_V, op.damping))
        return Resonance(op.dc_V, "probe", "m", 100.0 + op.ac_V + 1000.0 * op.damping, 1.0, 1.0)

    monkeypatch.setitem(RESONANCE_METHODS, "probe", probe)
    plan = TrackPlan(
        _settings(ac_V=120.0),
        Start(F0, Q0, "probe", 0.03),
        model,
        FS,
        N,
        DC_RATE,
        END_MASS,
        PAPER_MASS,
    )
    plan.step(_constant_block(0, 2000.0), DriveGenerator(FS, DC_RATE))
    ref = ModelAlongHistory(model, "small-signal", 120.0, 0.03)
    ref.advance(0.025, 2000.0)
    small = ref.advance(0.075, 2000.0)
    fresh_small = ModelAlongHistory(model, "small-signal", 0.0, 0.0).advance(0.0, 2000.0)
    assert set(seen) == {(120.0, 0.03)}
    assert plan._model_hz == pytest.approx(100.0 + 120.0 + 30.0 + small - fresh_small)


def _constant_block(start: int, hv_V: float) -> Block:
    hv = np.full(N, hv_V)
    return Block(start, hv, hv, np.zeros(N), np.zeros(N), np.ones(N, dtype=bool))


def test_the_model_along_the_history_sits_at_0_V_through_a_gap(model) -> None:
    """Blocks the plan did not see (a pause, which ramps the drive to 0 V) are 0 V for the
    film's dashpot; adjoining blocks are no gap. The plan's model must integrate exactly
    what labrig.measure.model_history does for that voltage history (window midpoints at
    the blocks' mean HV, no frequency planned)."""
    plan = _plan(model)
    drive = DriveGenerator(FS, DC_RATE)
    for start in (0, N, 5 * N):
        plan.step(_constant_block(start, 2000.0), drive)
    ref = ModelAlongHistory(model, "small-signal", 150.0, 0.05)
    for t, v in ((0.025, 2000.0), (0.075, 2000.0), (0.125, 2000.0), (0.175, 2000.0)):
        ref.advance(t, v)
    ref.advance(0.5, 0.0)  # the gap: 0.2 … 0.5 s unseen
    for t in (0.525, 0.575):
        ref.advance(t, 2000.0)
    assert plan.history.zeta == ref.zeta
    assert plan.history.time_s == ref.time_s


# -- commands ----------------------------------------------------------------------------------


def test_the_dither_alternates_by_dither_windows_about_the_drive(model) -> None:
    settings = _settings(dither_windows=1, dither_linewidths=0.1)
    plan, w = _tracking(model, settings=settings)
    w.lock(F0)
    drive = DriveGenerator(FS, DC_RATE)
    plan._next_command(drive)
    delta = 0.1 * F0 / Q0  # 2 Hz
    assert drive._schedule == (F0 + delta, F0 - delta)
    settings = _settings(dither_windows=2, dither_linewidths=0.1)
    plan, w = _tracking(model, settings=settings)
    w.lock(F0)
    drive.block(N)  # the next block: windows 2 and 3 of the run, the dither's second half
    plan._next_command(drive)
    assert drive._schedule == ()  # (one frequency: no split)
    assert drive.freq_hz == F0 - delta
    drive.block(N)
    plan._next_command(drive)
    assert drive.freq_hz == F0 + delta


def test_while_unlocked_the_drive_stays_at_the_loops_frequency_without_dither(model) -> None:
    plan, _ = _tracking(model, settings=_settings(phase_setpoint_rad=-1.2))
    drive = DriveGenerator(FS, DC_RATE)
    plan._next_command(drive)
    # the drive sits where the SDOF lag is 1.2 rad: f/f_r from θ = 1.2
    cot = 1.0 / math.tan(1.2)
    ratio = (-cot + math.sqrt(cot * cot + 4 * Q0 * Q0)) / (2 * Q0)
    assert drive.freq_hz == pytest.approx(F0 * ratio)
    assert sdof_lag(drive.freq_hz, F0, Q0) == pytest.approx(1.2)
    assert plan.t_prog == 0.0  # not locked: the programme's clock stands still


def test_the_programme_moves_the_dc_at_its_own_rate(model) -> None:
    """A 1000 → 3000 V ramp at 100 V/s: each block's DC rises 10 V, linearly, not at the
    guard's 2000 V/s."""
    settings = _settings(programme=ramp(1000.0, 3000.0, 100.0))
    plan, w = _tracking(model, settings=settings)
    w.lock(F0, dc_V=1000.0)
    drive = DriveGenerator(FS, DC_RATE)
    drive.set(1000.0, 150.0, F0)
    drive.block(N * 12)
    plan._dc_target = 1000.0
    plan._next_command(drive)
    assert plan.t_prog == pytest.approx(0.1)
    hv = drive.block(N)
    means = [hv[a:b].mean() for a, b in ((0, 250), (250, 500))]
    # ten periods of 200 ± 1 Hz per window average the AC to ≲ 1 V; the DC ramp's means
    assert means[0] == pytest.approx(1000.0 + 100.0 * 0.025, abs=1.5)
    assert means[1] == pytest.approx(1000.0 + 100.0 * 0.075, abs=1.5)


def test_the_programme_ends_when_the_block_of_its_last_voltage_is_read(model, model_hz) -> None:
    """A 0.3 s hold: the programme's clock reaches its end at a command for a block two
    blocks beyond the one being read (the write-ahead); the plan reports the programme
    complete when it has read that block, not before."""
    settings = _settings(programme=steps([2000.0], 0.3, DC_RATE))
    plan = _plan(model, settings, f0=model_hz)
    ends = []

    def log(plan, drive):
        if not ends and plan.t_prog >= plan.s.programme.duration_s:
            ends.append(drive.samples)  # the block just commanded ends N samples on

    records, _ = _run(plan, Plant(model_hz, 10.0), 200, until=lambda p: p.finished, log=log)
    assert plan.finished
    (done,) = [e for e in _events(records, "info") if e.message == "programme complete"]
    assert [r for r in _rows(records) if r.locked]
    assert plan.t_prog == pytest.approx(0.3)
    assert done.time_s * FS == ends[0] + N
