"""The tracking plan: acquire the resonance, lock a phase loop on it, run a voltage programme.

A `BlockPlan` (labrig.measure.block_plan) the run engine steps block by block:

1. **Ramp in** to the programme's first voltage with the AC on, at the model's predicted
   resonance.
2. **Acquire**: dwell at a frequency (after the write-ahead and 5 ring times of the
   resonator), demodulate the displacement against the *measured* HV, invert the phase to
   the natural frequency (labrig.measure.pll.natural_frequency, exact for a single-degree-of-
   freedom resonator) and dwell there, until two agree; then two probes a quarter linewidth
   either side give Q and f_r by a phase fit. Typically 4–5 dwells, ≈ 2 s.
3. **Track**: every window (a part of a block, `windows_per_block`) is demodulated at the
   frequency it was generated with; its phase gives an estimate of f_r, and a PI loop on the
   delay-compensated error moves the drive frequency phase-continuously (the loop's maths
   and why it is delay-compensated are in labrig.measure.pll). The drive carries a small
   known dither (±δ) whose phase response gives Q while tracking. The loop's frequency,
   Q, k_end and m·ω² with their uncertainties, the phase error, amplitude, lock state and the
   model along the same voltage history are one `TrackUpdate` per window.
4. **Programme**: while locked, the DC follows the programme (labrig.measure.programme); the
   programme's clock stands still while the loop is not locked, so the map has no holes.
5. **Loss of lock**: the phase error beyond `unlock_rad`, the amplitude (per volt of drive
   force) below `amplitude_drop` of its running reference, or the loop leaving the band
   around the model, for `unlock_windows` windows in a row, is a loss of lock: an "unlock"
   event, then as configured: `hold` (freeze frequency and programme until the lock returns;
   re-acquire after `hold_timeout_s`), `reacquire`, or `stop` (the run ends as failed through
   the engine's exits).

The plan is a deterministic function of the blocks it is given and of the drive generator
it commands: the replay re-runs it on a recording and reproduces /track exactly.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np
from scipy.optimize import least_squares

from labrig.measure.acquisition import Block
from labrig.measure.block_plan import PlanStop
from labrig.measure.drive import DriveGenerator, part_edges
from labrig.measure.lockin import Harmonics, LockinError, analyse_many
from labrig.measure.model_history import ModelAlongHistory
from labrig.measure.pll import (
    LoopGains,
    PiLoop,
    QFromDither,
    drive_ratio,
    natural_frequency,
    phase_slope_rad_per_Hz,
    ring_time_s,
    transient_weight,
    wrap,
)
from labrig.measure.programme import (
    Programme,
    dwell_list,
    parse_list,
    parse_ramp,
    parse_steps_text,
    steps,
)
from labrig.models import ActuatorModel, ModelError, equilibrium
from labrig.models.config_reader import ConfigReader
from labrig.models.errors import ConfigError
from labrig.session.records import Event, Record, TrackUpdate

LOCK_LOSS_ANSWERS = ("hold", "reacquire", "stop")
#: The "setting" event's key for a loop bandwidth changed during a run.
BANDWIDTH_SETTING = "bandwidth_Hz"
#: The "setting" events' keys for a refit between steps (labrig.measure.track_run): the
#: band's offset from the model, and the programme's clock held (1) or released (0).
BAND_OFFSET_SETTING = "band_offset_Hz"
PROGRAMME_HELD_SETTING = "programme_held"
Q_ESTIMATORS = ("dither", "compliance")


@dataclass(frozen=True)
class TrackSettings:
    """A tracking run: the drive, the programme, the loop and what to do on loss of lock."""

    ac_V: float
    programme: Programme
    bandwidth_Hz: float = 1.0
    windows_per_block: int = 2  # loop updates per block (each demodulates its own window)
    phase_setpoint_rad: float = -math.pi / 2  # −90°: the natural frequency
    band_Hz: float = 20.0  # the loop stays within this of the model along the history
    on_lock_loss: str = "reacquire"
    hold_timeout_s: float = 5.0
    lock_rad: float = 0.2  # |phase error| below this for `lock_windows`: locked
    lock_windows: int = 3
    unlock_rad: float = 0.5  # above this for `unlock_windows`: lock lost
    unlock_windows: int = 2
    amplitude_drop: float = 0.6  # amplitude per drive below this share of its reference
    amplitude_ref_s: float = 5.0  # time constant of the amplitude reference
    dither_linewidths: float = 0.05  # dither depth δ in linewidths f_r/Q (0: no dither)
    dither_windows: int = 2  # windows per half-period of the dither
    q_estimator: str = "dither"  # or "compliance"
    q_window_s: float = 2.0  # length of the Q regression
    max_amplitude_m: float | None = None  # the AC is lowered to keep the vibration below
    laser_delay_s: float = 0.0  # the displacement chain's delay behind the HV monitor
    ring_constants: float = 5.0  # dwell settling: this many resonator ring times
    acquire_max_dwells: int = 12
    #: where the acquisition starts (Hz); None: at the model's prediction. The band then
    #: follows the model's course along the history shifted by (start − prediction)
    start_hz: float | None = None
    #: an acquisition that finds nothing within the band searches up to this far either
    #: side of where it started (Hz; 0: no search, fail at once)
    search_span_Hz: float = 100.0
    #: the film's dashpot state ζ when the run starts (None: relaxed, ζ = λ1p); a program
    #: that follows the bench's voltage history (the GUI) passes it, so the model along the
    #: history starts where the film is
    film_zeta: float | None = None
    #: refit the film after each step's hold and centre the next step's band on the
    #: refitted film (labrig.measure.track_run); the plan itself only takes the settings
    refit_each_step: bool = False

    def __post_init__(self) -> None:
        def bad(key: str, allowed: str) -> ConfigError:
            return ConfigError(f"tracking: {key} = {getattr(self, key)!r}: {allowed}")

        if not (math.isfinite(self.ac_V) and self.ac_V > 0):
            raise bad("ac_V", "must be > 0 V (the loop needs a drive)")
        if not (self.bandwidth_Hz > 0 and math.isfinite(self.bandwidth_Hz)):
            raise bad("bandwidth_Hz", "must be > 0 Hz")
        if not 1 <= self.windows_per_block <= 16:
            raise bad("windows_per_block", "must be 1 … 16")
        if not -math.pi < self.phase_setpoint_rad < 0:
            raise bad("phase_setpoint_rad", "must be in (−π, 0): a lag of the displacement")
        if self.on_lock_loss not in LOCK_LOSS_ANSWERS:
            raise bad("on_lock_loss", f"choose one of {', '.join(LOCK_LOSS_ANSWERS)}")
        if self.q_estimator not in Q_ESTIMATORS:
            raise bad("q_estimator", f"choose one of {', '.join(Q_ESTIMATORS)}")
        if not 0 < self.lock_rad < self.unlock_rad < math.pi / 2:
            raise bad("unlock_rad", f"must be above lock_rad = {self.lock_rad:g} and below π/2")
        for key in ("band_Hz", "hold_timeout_s", "amplitude_ref_s", "q_window_s"):
            if not getattr(self, key) > 0:
                raise bad(key, "must be > 0")
        if not 0 < self.amplitude_drop < 1:
            raise bad("amplitude_drop", "must be between 0 and 1")
        if not 0 <= self.dither_linewidths <= 0.25:
            raise bad("dither_linewidths", "must be 0 … 0.25 (a small dither)")
        if self.q_estimator == "dither" and self.dither_linewidths == 0:
            raise bad("dither_linewidths", "must be > 0 for q_estimator = 'dither'")
        for key in ("lock_windows", "unlock_windows", "dither_windows"):
            if not 1 <= getattr(self, key) <= 100:
                raise bad(key, "must be 1 … 100")
        if self.max_amplitude_m is not None and not self.max_amplitude_m > 0:
            raise bad("max_amplitude_m", "must be > 0 m")
        if not 0 <= self.laser_delay_s < 0.01:
            raise bad("laser_delay_s", "must be 0 … 10 ms")
        if self.start_hz is not None and not (math.isfinite(self.start_hz) and self.start_hz > 0):
            raise bad("start_hz", "must be a finite frequency > 0 Hz (or left out: the model's)")
        if not (math.isfinite(self.search_span_Hz) and self.search_span_Hz >= 0):
            raise bad("search_span_Hz", "must be ≥ 0 Hz (0: no search)")
        if self.film_zeta is not None and not (
            math.isfinite(self.film_zeta) and self.film_zeta > 0
        ):
            raise bad("film_zeta", "must be a finite stretch > 0 (or left out: relaxed)")


@dataclass(frozen=True)
class Start:
    """Where the plan starts: the model's prediction, the Q to plan with and the overlay's
    method (recorded with the session so a replay starts alike)."""

    freq_hz: float
    q: float
    model_method: str
    damping: float


@dataclass
class _Window:
    time_s: float
    start_index: int
    stop_index: int
    freq_hz: float
    dc_V: float
    ac_V: float
    amplitude_m: float
    phase_rad: float  # displacement relative to the HV, delay-corrected
    stderr_m: float
    model_hz: float
    #: the span the lock-in demodulated (s): whole periods of f/2 from the window's start,
    #: so up to one such period shorter than the window (None: the whole window)
    analysed_s: float | None = None


@dataclass
class _Dwell:
    freq_hz: float
    from_index: int  # generation index from which the drive is at freq_hz
    results: list[tuple[float, float]] = field(default_factory=list)  # (f, phase)


@dataclass
class _Search:
    """The coarse search: a stepped scan over a band that widens until it holds a peak."""

    centre_hz: float
    step_hz: float
    low_hz: float  # the search's limits
    high_hz: float
    half_width_hz: float
    queue: list[float] = field(default_factory=list)
    response: dict[float, float] = field(default_factory=dict)  # f → |X| per volt of AC
    queue_low: float = math.nan  # the present pass's extent (for the events)
    queue_high: float = math.nan


class TrackPlan:
    """Acquire, lock and follow the resonance through a voltage programme (a BlockPlan)."""

    def __init__(
        self,
        settings: TrackSettings,
        start: Start,
        model: ActuatorModel,
        sample_rate_Hz: float,
        block_size: int,
        dc_ramp_V_per_s: float,
        end_mass_kg: float,
        paper_mass_kg: float,
    ) -> None:
        self.s = settings
        self.start = start
        self.model = model
        self.fs = float(sample_rate_Hz)
        self.n = int(block_size)
        self.edges = part_edges(self.n, settings.windows_per_block)
        self.window_s = self.n / settings.windows_per_block / self.fs
        self.block_s = self.n / self.fs
        self.dc_rate = float(dc_ramp_V_per_s)
        self.masses = (end_mass_kg, paper_mass_kg)
        self.bandwidth_Hz = settings.bandwidth_Hz
        self._pending_bandwidth: float | None = None
        self._pending_offset: float | None = None
        self._pending_held: bool | None = None
        #: the programme's clock stands still (the DC held) while this is set
        self.programme_held = False
        self.history = ModelAlongHistory(
            model, start.model_method, settings.ac_V, start.damping, settings.film_zeta
        )
        self.state = "ramp-in"
        self.q = start.q
        self.q_stderr = math.nan
        first = settings.start_hz if settings.start_hz is not None else start.freq_hz
        self.first_hz = first
        #: the band's centre is the model along the history plus this (start − prediction)
        self._offset_hz = first - start.freq_hz
        try:
            self.loop = PiLoop(self._gains(first), first)
        except ValueError as exc:
            raise ConfigError(
                f"tracking: bandwidth_Hz = {settings.bandwidth_Hz:g}: {exc}"
            ) from None
        q_windows = max(8, round(settings.q_window_s / self.window_s))
        self.qdither = QFromDither(q_windows)
        self._innovations: deque[float] = deque(maxlen=q_windows)
        self.ac_V = settings.ac_V
        self.t_prog = 0.0
        self.locked = False
        self.holding_since: float | None = None
        self._good = self._bad = 0
        self._amp_ref: float | None = None
        self._amp_seed: list[float] = []
        self._planned: dict[int, tuple[float, ...]] = {}  # block start → window frequencies
        self._settled_from: int | None = None
        self._dwell: _Dwell | None = None
        self._acquired: list[tuple[float, float]] = []  # (f, phase) of the dwells so far
        self._probes: list[float] = []
        self._probing = False
        self._centre = first
        self._acquire_count = 0
        self._clamped = 0  # dwells the band held back in this acquisition
        self._searched = False  # the coarse search ran since the last lock
        self._search: _Search | None = None
        self._last_amplitude: float | None = None
        self._reacquire_from = first
        self._previous_window: tuple[int, float] | None = None  # (stop index, frequency)
        self._model_hz = start.freq_hz
        self._last_estimate = first
        self._end_index: int | None = None
        #: when the drive first reached the programme's start voltage (s of /raw)
        self.tracking_from_s: float | None = None
        self._finished = False
        self._last_stop: int | None = None
        self._stop_reason: str | None = None
        self._dc_target = settings.programme.start_V
        self._compliance: tuple[float, float] = (math.nan, math.nan)  # (dc, m per V)

    # -- BlockPlan --------------------------------------------------------------------------
    @property
    def finished(self) -> bool:
        return self._finished

    @property
    def progress(self) -> tuple[int, int]:
        return int(self.t_prog), math.ceil(self.s.programme.duration_s)

    def begin(self, drive: DriveGenerator) -> Sequence[Record]:
        p = self.s.programme
        self._command(drive, p.start_V, None, (self.first_hz,))
        where = (
            f"the model's {self.start.freq_hz:.2f} Hz"
            if self.s.start_hz is None
            else f"{self.first_hz:.2f} Hz as asked (the model's {self.start.freq_hz:.2f} Hz)"
        )
        return [
            Event(
                drive.samples / self.fs,
                "info",
                f"tracking: {p.kind} {p.text}; ramping to {p.start_V:g} V DC + "
                f"{self.ac_V:g} V AC at {where}, "
                f"loop bandwidth {self.s.bandwidth_Hz:g} Hz",
            )
        ]

    def set_bandwidth(self, bandwidth_Hz: float) -> None:
        """Change the loop bandwidth from any thread (a GUI control): it applies at the start
        of the next block and is recorded as a "setting" event, so a replay applies it at the
        same block. A value the update rate cannot carry is refused (ConfigError)."""
        try:
            LoopGains.for_bandwidth(bandwidth_Hz, self.window_s, 0.0)
        except ValueError as exc:
            raise ConfigError(f"tracking: bandwidth {bandwidth_Hz!r} Hz: {exc}") from None
        self._pending_bandwidth = float(bandwidth_Hz)

    @property
    def band_offset_hz(self) -> float:
        """The band's centre less the model along the history (Hz)."""
        return self._offset_hz

    def set_band_offset(self, offset_hz: float) -> None:
        """Centre the band `offset_hz` from the model (a refitted film's prediction); from
        the start of the next block, recorded as a "setting" event (a replay alike). The
        next acquisition that locks recentres it on what it measured, as before."""
        self._pending_offset = float(offset_hz)

    def hold_programme(self, held: bool) -> None:
        """Stop (True) or restart the programme's clock from the next block, the DC where it
        is and the loop tracking on; recorded as a "setting" event (a replay alike)."""
        self._pending_held = bool(held)

    def step(self, block: Block, drive: DriveGenerator) -> Sequence[Record]:
        records: list[Record] = []
        pending, self._pending_bandwidth = self._pending_bandwidth, None
        if pending is not None and pending != self.bandwidth_Hz:
            self.bandwidth_Hz = pending
            self.loop.retune(self._gains(self.loop.freq_hz))
            records.append(
                Event(block.start_index / self.fs, "setting", f"{BANDWIDTH_SETTING}={pending!r}")
            )
        offset, self._pending_offset = self._pending_offset, None
        if offset is not None and offset != self._offset_hz:
            self._offset_hz = offset
            records.append(
                Event(block.start_index / self.fs, "setting", f"{BAND_OFFSET_SETTING}={offset!r}")
            )
        held, self._pending_held = self._pending_held, None
        if held is not None and held != self.programme_held:
            self.programme_held = held
            records.append(
                Event(block.start_index / self.fs, "setting", f"{PROGRAMME_HELD_SETTING}={held:d}")
            )
        planned = self._planned.pop(block.start_index, None)
        self._fill_gap(block)
        windows = self._windows(block, planned)
        if self.state == "ramp-in":
            self._ramp_in(block, drive)
        elif self.state == "acquire":
            records += self._acquire(block, planned, drive)
        elif self.state == "search":
            records += self._search_step(block, planned, drive)
        else:
            try:
                for w in windows:
                    if self.state == "track":
                        records += self._track(w)
            except PlanStop as stop:  # keep the block's earlier rows
                raise PlanStop(stop.status, stop.reason, [*records, *stop.records]) from None
        if self._end_index is not None and block.stop_index >= self._end_index:
            self._finished = True
            records.append(Event(block.stop_index / self.fs, "info", "programme complete"))
            return records
        self._next_command(drive)
        return records

    def interrupted(self, drive: DriveGenerator) -> Sequence[Record]:
        """After a pause: ramp back in at the present programme voltage and re-acquire."""
        self._planned.clear()
        self.locked = False
        self.holding_since = None
        self._good = self._bad = 0
        self._previous_window = None
        self.state = "ramp-in"
        self._settled_from = None
        self._command(drive, self._dc_target, None, (self.loop.freq_hz,))
        return [
            Event(
                drive.samples / self.fs,
                "info",
                f"tracking: resumed; re-acquiring near {self.loop.freq_hz:.2f} Hz at "
                f"{self._dc_target:g} V",
            )
        ]

    # -- windows ----------------------------------------------------------------------------
    def _fill_gap(self, block: Block) -> None:
        """Blocks the plan did not see (a pause): the model's film sat at about 0 V."""
        if self._last_stop is not None and block.start_index > self._last_stop:
            self.history.advance(block.start_index / self.fs, 0.0)
        self._last_stop = block.stop_index

    def _windows(self, block: Block, planned: tuple[float, ...] | None) -> list[_Window]:
        out = []
        for i, (a, b) in enumerate(zip(self.edges[:-1], self.edges[1:], strict=True)):
            t_mid = (block.start_index + 0.5 * (a + b)) / self.fs
            hv = block.hv_V[a:b]
            disp = block.displacement_m[a:b]
            f = planned[i] if planned is not None else 0.0
            analysed = None
            if f > 0 and np.all(np.isfinite(disp)):
                try:
                    analysed = analyse_many([disp, hv], self.fs, f, block.start_index + a)
                except LockinError:
                    analysed = None
            if analysed is None or analysed[1].amplitude == 0.0:
                self._model_hz = self.history.advance(t_mid, float(np.mean(hv)))
                continue
            d, v = analysed
            self._model_hz = self.history.advance(t_mid, v.dc)
            phase = float(np.angle(d.fundamental / v.fundamental))
            phase = wrap(phase + 2.0 * math.pi * f * self.s.laser_delay_s)
            out.append(
                _Window(
                    t_mid,
                    block.start_index + a,
                    block.start_index + b,
                    f,
                    v.dc,
                    v.amplitude,
                    d.amplitude,
                    phase,
                    d.stderr,
                    self._model_hz,
                    d.n_samples / self.fs,
                )
            )
        return out

    # -- states -----------------------------------------------------------------------------
    def _settle_samples(self) -> int:
        tau = ring_time_s(self.loop.freq_hz, self.q)
        return math.ceil(self.s.ring_constants * tau * self.fs)

    def _ramp_in(self, block: Block, drive: DriveGenerator) -> None:
        if self._settled_from is None:
            if drive.settled:
                self._settled_from = drive.samples
                if self.tracking_from_s is None:
                    self.tracking_from_s = drive.samples / self.fs
            return
        if block.start_index >= self._settled_from + self._settle_samples():
            self._begin_acquire(drive, self.loop.freq_hz)

    def _begin_acquire(self, drive: DriveGenerator, freq_hz: float) -> None:
        self.state = "acquire"
        self._acquired = []
        self._probes = []
        self._probing = False
        self._acquire_count = 0
        self._clamped = 0
        self._dwell = _Dwell(self._in_band(freq_hz), drive.samples)

    def _dwell_reading(
        self, block: Block, planned: tuple[float, ...] | None, dwell: _Dwell
    ) -> tuple[Harmonics, Harmonics] | None:
        """The displacement and HV demodulated at a dwell's frequency, once the resonator has
        settled there and the whole block was generated at it; None until then (or for a
        block with an invalid laser reading, which the engine answers)."""
        if planned is None or block.start_index < dwell.from_index + self._settle_samples():
            return None
        if any(f != dwell.freq_hz for f in planned) or not np.all(
            np.isfinite(block.displacement_m)
        ):
            return None
        try:
            d, v = analyse_many(
                [block.displacement_m, block.hv_V], self.fs, dwell.freq_hz, block.start_index
            )
        except LockinError:
            return None
        return d, v

    def _acquire(
        self, block: Block, planned: tuple[float, ...] | None, drive: DriveGenerator
    ) -> list[Record]:
        """One dwell's block: step towards the phase's f_r, then probe either side, then lock."""
        dwell = self._dwell
        assert dwell is not None
        reading = self._dwell_reading(block, planned, dwell)
        if reading is None:
            return []
        d, v = reading
        phase = wrap(
            float(np.angle(d.fundamental / v.fundamental))
            + 2.0 * math.pi * dwell.freq_hz * self.s.laser_delay_s
        )
        self._acquire_count += 1
        if self._acquire_count > self.s.acquire_max_dwells:
            if self._may_search():
                return self._begin_search(block, drive)
            raise PlanStop(
                "failed",
                f"tracking: could not acquire the resonance near "
                f"{self._model_hz + self._offset_hz:.2f} Hz "
                f"within {self.s.acquire_max_dwells} dwells (last phase "
                f"{math.degrees(phase):.0f}° at {dwell.freq_hz:.2f} Hz)",
            )
        estimate = natural_frequency(dwell.freq_hz, phase, self.q)
        self._acquired.append((dwell.freq_hz, phase))
        self._last_amplitude = d.amplitude
        linewidth = estimate / self.q
        if not self._probing:
            if abs(estimate - dwell.freq_hz) > 0.02 * linewidth:
                step = float(np.clip(estimate - dwell.freq_hz, -2 * linewidth, 2 * linewidth))
                wanted = dwell.freq_hz + step
                if self._in_band(wanted) != wanted:
                    self._clamped += 1  # the phase points beyond the band
                    if self._clamped >= 2 and self._may_search():
                        return self._begin_search(block, drive)
                self._dwell = _Dwell(self._in_band(wanted), drive.samples)
                return []
            self._probing = True
            self._centre = estimate
            self._probes = [estimate + 0.25 * linewidth, estimate - 0.25 * linewidth]
        if self._probes:
            self._dwell = _Dwell(self._in_band(self._probes.pop(0)), drive.samples)
            return []
        fr, q = self._fit_acquired(self._centre)
        self._lock_on(fr, q)
        return [
            Event(
                block.stop_index / self.fs,
                "info",
                f"tracking: acquired f_r = {fr:.3f} Hz, Q = {q:.1f} at {self._dc_target:g} V "
                f"after {self._acquire_count} dwells",
            )
        ]

    def _fit_acquired(self, estimate: float) -> tuple[float, float]:
        """f_r and Q from the dwells' phases near the resonance (SDOF phase, least squares)."""
        near = [(f, p) for f, p in self._acquired if abs(f - estimate) < 2 * estimate / self.q]
        f = np.array([x for x, _ in near])
        ph = np.array([p for _, p in near])
        if len(near) < 3 or np.ptp(f) == 0:
            return estimate, self.q

        def residual(x: np.ndarray) -> np.ndarray:
            r = f / x[0]
            model = -np.arctan2(r / x[1], 1.0 - r * r)
            return np.angle(np.exp(1j * (ph - model)))

        fit = least_squares(residual, [estimate, self.q], x_scale=[estimate / self.q, self.q])
        fr, q = (float(v) for v in fit.x)
        if not (fit.success and q > 0.5 and abs(fr - estimate) < estimate / self.q):
            return estimate, self.q
        return fr, q

    # -- the coarse search ---------------------------------------------------------------------
    def _may_search(self) -> bool:
        return self.s.search_span_Hz > 0 and not self._searched

    def _begin_search(self, block: Block, drive: DriveGenerator) -> list[Record]:
        """Nothing near the band's centre: scan a band widening from ±band_Hz to
        ±search_span_Hz in steps of 0.4 linewidth, for the largest response."""
        self._searched = True
        centre = self._model_hz + self._offset_hz
        step = max(0.4 * centre / self.q, 0.5)
        span = max(self.s.search_span_Hz, self.s.band_Hz)
        search = _Search(centre, step, max(centre - span, step), centre + span, self.s.band_Hz)
        self._search = search
        search.queue = self._search_grid(search)
        self.state = "search"
        self._dwell = _Dwell(search.queue.pop(0), drive.samples)
        return [
            Event(
                block.stop_index / self.fs,
                "info",
                f"tracking: nothing found within ±{self.s.band_Hz:g} Hz of {centre:.2f} Hz; "
                f"searching {search.queue_low:.1f} … {search.queue_high:.1f} Hz in "
                f"{step:.1f} Hz steps (up to ±{span:g} Hz)",
            )
        ]

    @staticmethod
    def _search_grid(search: _Search) -> list[float]:
        """The grid points within the present half-width and the limits not yet measured."""
        k = math.ceil(search.half_width_hz / search.step_hz)
        grid = [search.centre_hz + i * search.step_hz for i in range(-k, k + 1)]
        points = [
            f for f in grid if search.low_hz <= f <= search.high_hz and f not in search.response
        ]
        if points:
            search.queue_low, search.queue_high = min(points), max(points)
        return points

    def _search_step(
        self, block: Block, planned: tuple[float, ...] | None, drive: DriveGenerator
    ) -> list[Record]:
        """One search dwell: the response per volt of AC; at the end of a pass, either a peak
        inside the scanned range (acquire there) or a wider pass, or a failure at the limits."""
        dwell, search = self._dwell, self._search
        assert dwell is not None and search is not None
        reading = self._dwell_reading(block, planned, dwell)
        if reading is None:
            return []
        d, v = reading
        search.response[dwell.freq_hz] = d.amplitude / v.amplitude if v.amplitude > 0 else 0.0
        if search.queue:
            self._dwell = _Dwell(search.queue.pop(0), drive.samples)
            return []
        freqs = sorted(search.response)
        amps = [search.response[f] for f in freqs]
        i = int(np.argmax(amps))
        t = block.stop_index / self.fs
        if 0 < i < len(freqs) - 1:
            peak = freqs[i]
            self._offset_hz = peak - self._model_hz
            self._begin_acquire(drive, peak)
            return [
                Event(
                    t,
                    "info",
                    f"tracking: search found the largest response at {peak:.1f} Hz "
                    f"({amps[i] * 1e6:.2f} µm per V of AC); acquiring there, the band "
                    f"now about the model {self._offset_hz:+.1f} Hz",
                )
            ]
        while search.half_width_hz < search.high_hz - search.low_hz and not search.queue:
            search.half_width_hz *= 2.0
            search.queue = self._search_grid(search)
        if not search.queue:
            raise PlanStop(
                "failed",
                f"tracking: no resonance between {freqs[0]:.1f} and {freqs[-1]:.1f} Hz "
                f"(searched from {search.centre_hz:.2f} Hz): the largest response, "
                f"{amps[i] * 1e6:.2f} µm per V of AC at {freqs[i]:.1f} Hz, is at the edge",
            )
        self._dwell = _Dwell(search.queue.pop(0), drive.samples)
        return [
            Event(
                t,
                "info",
                f"tracking: no peak yet; widening the search to {search.queue_low:.1f} … "
                f"{search.queue_high:.1f} Hz",
            )
        ]

    def _lock_on(self, fr: float, q: float) -> None:
        self._searched = False
        # the band follows the measured resonance: the model's course from here on, shifted
        # to what the acquisition measured (not to where the run started); not when the
        # band held the acquisition back, or the fit extrapolates beyond the dwells: then f_r
        # is not a measurement bracketed by the dwells
        dwelled = [f for f, _ in self._acquired]
        if self._clamped == 0 and dwelled and min(dwelled) <= fr <= max(dwelled):
            self._offset_hz = fr - self._model_hz
        self.q = q
        self.loop = PiLoop(self._gains(fr), fr)
        self._last_estimate = fr
        self.state = "track"
        self.locked = False
        self.holding_since = None
        self._good = self._bad = 0
        self._amp_ref = None
        self._amp_seed = []
        self._previous_window = None
        self.qdither.clear()
        self._innovations.clear()

    def _track(self, w: _Window) -> list[Record]:
        s = self.s
        records: list[Record] = []
        error = wrap(w.phase_rad - s.phase_setpoint_rad)
        fr_now = self.loop.freq_hz
        slope = phase_slope_rad_per_Hz(fr_now, self.q)
        # the share of the previous window's frequency still in this one (a step between)
        before = self._previous_window
        step_hz = w.freq_hz - before[1] if before and before[0] == w.start_index else 0.0
        # over the span actually demodulated, not the nominal window: at 238 Hz a 50 ms window
        # holds 5 periods of f/2 (42 ms) below 240 Hz and 6 (50 ms) above, and a dither whose
        # two sides fall either side of that edge was corrected unevenly, moving the loop's
        # mean by δ·(w(50 ms) − w(42 ms))/2 ≈ −26 mHz (the tracker's "two states")
        span_s = w.analysed_s if w.analysed_s is not None else self.window_s
        weight = transient_weight(span_s, ring_time_s(fr_now, self.q))
        phase_now = w.phase_rad - weight * slope * step_hz  # as if settled at w.freq_hz
        estimate = natural_frequency(w.freq_hz, w.phase_rad, self.q) - weight * step_hz
        self._previous_window = (w.stop_index, w.freq_hz)
        self._last_estimate = estimate
        self._last_amplitude = w.amplitude_m
        self.qdither.add(w.time_s, w.freq_hz, phase_now)
        amp_norm = w.amplitude_m / max(w.dc_V * w.ac_V, 1e-12)
        if self.holding_since is None:
            self._innovations.append(estimate - self.loop.freq_hz)
            self.loop.update(estimate)
        centre = w.model_hz + self._offset_hz
        low, high = centre - s.band_Hz, centre + s.band_Hz
        out_of_band = not low <= self.loop.freq_hz <= high
        if out_of_band:
            self.loop.reset(min(max(self.loop.freq_hz, low), high))
        # lock state
        reasons = []
        if abs(error) > s.unlock_rad:
            reasons.append(f"phase error {error:+.2f} rad (limit ±{s.unlock_rad:g})")
        if self._amp_ref is not None and amp_norm < s.amplitude_drop * self._amp_ref:
            reasons.append(
                f"amplitude {amp_norm / self._amp_ref:.0%} of its reference "
                f"(limit {s.amplitude_drop:.0%})"
            )
        if out_of_band:
            reasons.append(f"frequency outside {low:.2f} … {high:.2f} Hz (band about the model)")
        good = abs(error) < s.lock_rad and not reasons
        if self.locked:
            self._bad = self._bad + 1 if reasons else 0
            if self._bad >= s.unlock_windows:
                records += self._lose_lock(w, "; ".join(reasons))
            elif not reasons:
                self._update_amp_ref(amp_norm)
        else:
            self._good = self._good + 1 if good else 0
            if self.holding_since is not None and w.time_s - self.holding_since > s.hold_timeout_s:
                records.append(
                    Event(
                        w.time_s,
                        "info",
                        f"tracking: no lock after holding {s.hold_timeout_s:g} s: re-acquiring",
                    )
                )
                self.holding_since = None
                self._reacquire_from = estimate
                self.state = "reacquire-pending"
            elif self._good >= s.lock_windows:
                self.locked = True
                self._bad = 0
                if self.holding_since is not None:
                    self.holding_since = None
                    text = f"lock regained at {self.loop.freq_hz:.3f} Hz"
                else:
                    text = f"locked at {self.loop.freq_hz:.3f} Hz"
                    self._amp_ref = None
                    self._amp_seed = []
                records.append(Event(w.time_s, "lock", text))
                self._update_amp_ref(amp_norm)
        limit = s.max_amplitude_m
        # the window was driven at its measured AC; one lowered since (still in the
        # write-ahead) scales the response: without this every window read before the
        # lowering took effect lowered the AC again, compounding it (to a quarter of what
        # the limit needs)
        at_now = w.amplitude_m * self.ac_V / w.ac_V if w.ac_V > 0 else w.amplitude_m
        if limit is not None and at_now > limit:
            lowered = self.ac_V * 0.9 * limit / at_now
            records.append(
                Event(
                    w.time_s,
                    "warning",
                    f"vibration {w.amplitude_m * 1e6:.0f} µm above the limit "
                    f"{limit * 1e6:.0f} µm: AC lowered from {self.ac_V:.1f} to {lowered:.1f} V",
                )
            )
            self.ac_V = lowered
        # Q and the uncertainties
        q_compliance = self._q_compliance(w)
        if s.q_estimator == "compliance" and math.isfinite(q_compliance) and self.locked:
            self.q, self.q_stderr = q_compliance, math.nan
        f = self.loop.freq_hz
        sigma = self._sigma_window() * self.loop.gains.noise_factor()
        omega_sq = (2.0 * math.pi * f) ** 2
        k = self.masses[0] * omega_sq
        records.insert(
            0,
            TrackUpdate(
                time_s=w.time_s,
                dc_V=w.dc_V,
                ac_V=w.ac_V,
                drive_freq_Hz=w.freq_hz,
                freq_Hz=f,
                freq_stderr_Hz=sigma,
                phase_error_rad=error,
                amplitude_m=w.amplitude_m,
                q=self.q,
                q_stderr=self.q_stderr,
                q_compliance=q_compliance,
                stiffness_N_per_m=k,
                stiffness_stderr_N_per_m=2.0 * k * sigma / f,
                stiffness_paper_N_per_m=self.masses[1] * omega_sq,
                locked=self.locked,
                model_freq_Hz=w.model_hz,
            ),
        )
        if self._stop_reason is not None:
            raise PlanStop("failed", self._stop_reason, records)
        return records

    def _sigma_window(self) -> float:
        """The scatter of the windows' f_r estimates about the loop (the innovations' standard
        deviation over the last `q_window_s`): the noise actually present, dither ripple and
        all. NaN until there are a few."""
        if len(self._innovations) < 8:
            return math.nan
        return float(np.std(self._innovations, ddof=1))

    def _update_amp_ref(self, amp_norm: float) -> None:
        if self._amp_ref is None:
            self._amp_seed.append(amp_norm)
            if len(self._amp_seed) >= self.s.lock_windows:
                self._amp_ref = float(np.mean(self._amp_seed))
            return
        alpha = min(1.0, self.window_s / self.s.amplitude_ref_s)
        self._amp_ref += alpha * (amp_norm - self._amp_ref)

    def _lose_lock(self, w: _Window, why: str) -> list[Record]:
        answer = self.s.on_lock_loss
        self.locked = False
        self._good = self._bad = 0
        message = f"lock lost at {self.loop.freq_hz:.3f} Hz: {why}; answer: {answer}"
        event = Event(w.time_s, "unlock", message)
        if answer == "stop":
            self._stop_reason = f"tracking: {message}"
        elif answer == "hold":
            self.holding_since = w.time_s
        else:
            self._reacquire_from = self._last_estimate
            self.state = "reacquire-pending"
        return [event]

    def _q_compliance(self, w: _Window) -> float:
        """Q = |X(f_r)| / (Φ_AC · static compliance), the compliance from the model at the
        present film state (∂x/∂Φ at Φ_DC, dashpot held)."""
        dc, c = self._compliance
        if not abs(dc - w.dc_V) < 1.0:
            h = 1.0
            try:
                lo = equilibrium(self.model, w.dc_V - h, self.history.zeta).stretch
                hi = equilibrium(self.model, w.dc_V + h, self.history.zeta).stretch
            except ModelError:
                return math.nan
            c = self.model.params.L1_m * (hi - lo) / (2.0 * h)
            self._compliance = (w.dc_V, c)
        return w.amplitude_m / (w.ac_V * c) if c > 0 else math.nan

    # -- commands ---------------------------------------------------------------------------
    def _gains(self, fr: float) -> LoopGains:
        return LoopGains.for_bandwidth(self.bandwidth_Hz, self.window_s, ring_time_s(fr, self.q))

    def _in_band(self, freq_hz: float) -> float:
        centre = self._model_hz + self._offset_hz
        lo, hi = centre - self.s.band_Hz, centre + self.s.band_Hz
        return float(min(max(freq_hz, lo), hi))

    def _command(
        self, drive: DriveGenerator, dc_V: float, rate: float | None, freqs: tuple[float, ...]
    ) -> None:
        m = self.s.windows_per_block
        freqs = freqs * m if len(freqs) == 1 else freqs
        drive.set(dc_V, self.ac_V, freqs[-1], dc_ramp_V_per_s=rate)
        if len(set(freqs)) > 1:
            drive.set_frequencies(freqs)
        self._planned[drive.samples] = freqs
        self._dc_target = dc_V

    def _next_command(self, drive: DriveGenerator) -> None:
        s = self.s
        if self.state == "reacquire-pending":
            self._begin_acquire(drive, self._reacquire_from)
        if self.state in ("ramp-in",):
            self._command(drive, self._dc_target, None, (self.loop.freq_hz,))
            return
        if self.state in ("acquire", "search"):
            assert self._dwell is not None
            self._command(drive, self._dc_target, None, (self._dwell.freq_hz,))
            return
        # tracking: the programme advances while locked
        rate = None
        target = self._dc_target
        if (
            self.locked
            and self.holding_since is None
            and self._end_index is None
            and not self.programme_held
        ):
            p = s.programme
            self.t_prog = min(self.t_prog + self.block_s, p.duration_s)
            target = p.dc_at(self.t_prog)
            move = abs(target - self._dc_target)
            rate = min(move / self.block_s, self.dc_rate) if move > 0 else None
            if self.t_prog >= p.duration_s:
                self._end_index = drive.samples + self.n
        # the loop's frequency is the natural one; the drive sits where the phase is the setpoint
        u = self.loop.freq_hz * drive_ratio(s.phase_setpoint_rad, self.q)
        if self.holding_since is not None or not self.locked:
            freqs: tuple[float, ...] = (self._in_band(u),)
        else:
            delta = s.dither_linewidths * u / self.q
            first = drive.samples // self.n * s.windows_per_block
            freqs = tuple(
                self._in_band(u + (delta if ((first + i) // s.dither_windows) % 2 == 0 else -delta))
                for i in range(s.windows_per_block)
            )
        self._command(drive, target, rate, freqs)
        if s.q_estimator == "dither":
            est = self.qdither.estimate()
            if est is not None and est.stderr < 0.2 * est.q and self.locked:
                self.q, self.q_stderr = est.q, est.stderr
                self.loop.retune(self._gains(u))


def programme_from(kind: str, text: str, dc_ramp_V_per_s: float) -> Programme:
    """A programme from its stored kind and text (`Programme.text`)."""
    if kind == "ramp":
        span, _, shape = text.partition(" ")
        return parse_ramp(span, shape or "up")
    if kind == "steps":
        levels, _, hold = text.partition(" hold ")
        return steps(parse_steps_text(levels), float(hold), dc_ramp_V_per_s)
    if kind == "list":
        return dwell_list(parse_list(text), dc_ramp_V_per_s)
    raise ConfigError(f"tracking: programme kind {kind!r}: choose ramp, steps or list")


def read_track_table(
    table: ConfigReader, dc_ramp_V_per_s: float
) -> tuple[TrackSettings, Start, int]:
    """A `[track]` table (as `settings_table` writes it): settings, start, write-ahead."""
    programme = programme_from(
        table.string("programme_kind"), table.string("programme"), dc_ramp_V_per_s
    )
    values: dict[str, Any] = {"programme": programme}
    for f in fields(TrackSettings):
        if f.name == "programme" or not table.has(f.name):
            continue
        if f.type in ("str",):
            values[f.name] = table.string(f.name)
        elif f.type in ("bool",):
            values[f.name] = table.boolean(f.name)
        elif f.type in ("int",):
            values[f.name] = table.integer(f.name)
        else:
            values[f.name] = table.number(f.name)
    start = Start(
        table.number("start_freq_hz"),
        table.number("start_q"),
        table.string("model_method"),
        table.number("damping"),
    )
    ahead = table.integer("write_ahead_blocks", ge=1)
    table.done()
    return TrackSettings(**values), start, ahead


def settings_table(settings: TrackSettings, start: Start, write_ahead_blocks: int) -> str:
    """The run's settings as TOML (`[track]`), stored with the session for the replay."""
    p = settings.programme
    lines = ["[track]", f'programme_kind = "{p.kind}"', f'programme = "{p.text}"']
    for f in fields(TrackSettings):
        if f.name == "programme":
            continue
        value = getattr(settings, f.name)
        if value is None:
            continue
        if isinstance(value, bool):
            lines.append(f"{f.name} = {str(value).lower()}")
            continue
        lines.append(f'{f.name} = "{value}"' if isinstance(value, str) else f"{f.name} = {value!r}")
    lines += [
        f"start_freq_hz = {start.freq_hz!r}",
        f"start_q = {start.q!r}",
        f'model_method = "{start.model_method}"',
        f"damping = {start.damping!r}",
        f"write_ahead_blocks = {write_ahead_blocks}",
    ]
    return "\n".join(lines) + "\n"
