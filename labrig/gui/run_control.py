"""The runs on the live bench: start, pause, resume, abort, and what the worker reports.

`RunController` is what outlives one run on the live bench (the counts, the reasons each
run ended, the last tracking outcome) and what one run needs while it goes (its estimate,
the film's state as each point arrived, the model value a finished sweep keeps). It starts
a sweep or a tracking run through the worker (`LiveRunner`), drains the worker's records
into the views it is given (the sweep view, the track display, Fig. 3, the spectrum, the
progress bar) and reports in the window's messages. It never opens a dialog, and it owns
no widget: tested with the views alone, without a window.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from labrig.bench.instruments import Bench
from labrig.bench.safety import GuardViolation
from labrig.measure.sweep import SweepSettings
from labrig.measure.sweep_checks import SweepCheck, check_sweep
from labrig.measure.track_run import TrackOutcome, check_track, plan_start
from labrig.measure.tracking import TrackSettings
from labrig.models import ConfigError, ModelError
from labrig.session.records import Event, Point, SessionStart, SessionStop, TrackUpdate

from .controls import ControlPanel
from .drift_view import DriftView, Measured
from .free_heap import release_free_heap
from .messages import Messages
from .model_provider import ModelProvider
from .overlay import ModelValue
from .spectrum_view import SpectrumView
from .sweep_view import SweepView
from .track_display import TrackDisplay, bandwidth_setting
from .worker import HV_MEASURED_OFF_V, LiveRunner, RunFinished, plain_error


def check_track_on(bench: Bench, settings: TrackSettings) -> str | None:
    """The tracking run against this bench, as `labrig track` and a campaign's dry run
    check it: the model's start, then the guard at the programme's extremes."""
    try:
        check_track(bench, settings, plan_start(bench, settings).freq_hz)
    except (GuardViolation, ModelError, ConfigError) as exc:
        return str(exc)
    return None


def check_sweep_on(bench: Bench, settings: SweepSettings) -> SweepCheck:
    """The sweep against this bench, as `labrig sweep` checks it."""
    return check_sweep(bench, settings)


def plan_words(settings: SweepSettings) -> str:
    """The plan in words: the uniform grid's points, or what the adaptive plan decides."""
    if settings.mode == "adaptive":
        return f"adaptive mode (its own points, at most {settings.max_points})"
    return f"{settings.points} points ({settings.spacing}, uniform)"


class RunController:
    """Sweeps and tracking runs on the live bench, and the records they send."""

    def __init__(
        self,
        live: LiveRunner | None,
        controls: ControlPanel,
        models: ModelProvider,
        messages: Messages,
        *,
        sweep: SweepView,
        tracks: TrackDisplay,
        drift: DriftView,
        spectrum: SpectrumView,
        show_mode: Callable[[str], None],
        finished: Callable[[], None] = lambda: None,
    ) -> None:
        self.live = live  # None: a window that only replays (nothing to start)
        self.controls = controls
        self.models = models
        self.messages = messages
        self.sweep = sweep
        self.tracks = tracks
        self.drift = drift
        self.spectrum = spectrum
        self._show_mode = show_mode
        self._finished_hook = finished  # after each run's end (the session list refreshes)
        self.runs_started = 0
        self.runs_finished = 0
        self.run_reasons: list[str] = []  # "status: reason" of every run, in order
        self.track_fraction: float | None = None  # of the last tracking run that ended
        self.last_track: TrackOutcome | None = None
        self.estimate_s = 0.0
        self.point_zeta: list[float] = []  # the dashpot stretch ξ as each point of the run arrived
        self.run_value: ModelValue | None = None  # the model value a finished run keeps

    # -- state ---------------------------------------------------------------------------------
    @property
    def busy(self) -> bool:
        return self.live is not None and self.live.busy

    @property
    def tracking(self) -> bool:
        """A tracking run is going."""
        return self.live is not None and self.live.busy and self.live.mode == "track"

    def refusal(self, hv_V: float | None) -> str | None:
        """Why Start would be refused by the bench or the settings now, or None."""
        if self.live is None:
            return "no bench is connected to this window"
        if self.live.busy:
            return "a run is going: abort it first"
        if hv_V is not None and hv_V >= HV_MEASURED_OFF_V and self.live.drive_V < 1.0:
            return f"the HV monitor reads {hv_V:.0f} V while 0 V is commanded: check the amplifier"
        return self.controls.start_refusal()

    def lock_fraction(self) -> float | None:
        """The running tracking run's share of time locked so far (as `labrig track`
        counts it), else the last one's; None before the first."""
        if self.live is not None and self.tracking:
            plan = self.live.plan
            return self.tracks.lock.lock_fraction(plan.tracking_from_s if plan else None)
        return self.track_fraction

    def drive_now(self) -> tuple[float, float, float | None] | None:
        """The drive the running run applies (DC, AC, frequency), or None between runs."""
        live = self.live
        if live is None or not live.busy:
            return None
        if isinstance(live.settings, TrackSettings):
            rows = self.tracks.series.rows
            freq = float(rows["drive_freq_Hz"][-1]) if rows.size else None
            return live.drive_V, live.settings.ac_V, freq
        engine = live.engine
        request = engine.current if engine is not None else None
        if request is not None:
            return request.dc_V, request.ac_V, request.freq_hz
        if live.settings is not None:
            return live.settings.dc_V, live.settings.ac_V, None
        return None

    def time_left_s(self) -> float | None:
        """The run's time left in wall-clock seconds (None between runs); a tracking run's
        progress bar follows its programme here."""
        live = self.live
        if live is None or not live.busy:
            return None
        engine = live.engine
        done, planned = engine.progress if engine is not None else (0, 0)
        speed = live.speed or 1.0
        elapsed = time.monotonic() - live.started_at
        left = max(0.0, self.estimate_s / speed - elapsed)
        if isinstance(live.settings, TrackSettings):
            bar = self.controls.progress
            bar.setRange(0, max(1, planned))
            bar.setValue(min(done, max(1, planned)))
            if done > 0:  # the programme runs in real time while locked; then the ramp down
                ramp_s = live.settings.programme.max_V / live.bench.config.limits.dc_ramp_V_per_s
                left = (max(0, planned - done) + ramp_s) / speed
        elif done >= 3 and planned > done:
            left = elapsed / done * (planned - done)
        return left

    # -- starting ------------------------------------------------------------------------------
    def drain(self) -> None:
        """Handle what the worker has sent (the last run's records belong to the last run,
        before a new one starts)."""
        if self.live is None:
            return
        for msg in self.live.drain():
            self.handle(msg)

    def _launch(self, start: Callable[[], Path]) -> Path | None:
        """Hand a run to the worker; counted, with its estimate, once it is accepted (a
        refusal is shown in plain words and starts nothing)."""
        try:
            path = start()
        except Exception as exc:
            self.messages.show_error(plain_error(exc))
            return None
        self.runs_started += 1
        self.messages.clear_error()
        self.estimate_s = self.controls.estimated_s() or 0.0
        return path

    def start_sweep(self) -> Path | None:
        """The Sweep tab's settings, started (the refusal is the caller's to check)."""
        settings = self.controls.settings()
        assert settings is not None and self.live is not None
        path = self._launch(lambda: self.live.start_sweep(settings))  # type: ignore[union-attr]
        if path is None:
            return None
        self.point_zeta = []
        self.run_value = None
        self.spectrum.clear()
        self.spectrum.set_max_frequency(2.2 * settings.stop_hz)
        bar = self.controls.progress
        bar.setFormat("%v of %m points")
        bar.setRange(0, 1)
        bar.setValue(0)
        m = self.models
        self.sweep.start(
            m.model,
            settings.dc_V,
            settings.ac_V,
            settings.start_hz,
            settings.stop_hz,
            m.damping(settings.dc_V),
            m.value_at(settings.dc_V),
            f"run #{self.runs_started}: {path.name}",
        )
        self.controls.file_label.setText(str(path))
        self._show_mode("sweep")
        self.messages.note(
            f"sweep #{self.runs_started} started: {settings.dc_V:g} V DC, {settings.ac_V:g} V AC, "
            f"{settings.start_hz:g}–{settings.stop_hz:g} Hz, {plan_words(settings)}; "
            f"recording to {path}"
        )
        return path

    def start_track(self) -> Path | None:
        """The Track tab's run, with the model starting at the film's state."""
        assert self.live is not None
        film = self.models.film.state()
        same_model = self.models.model is self.live.bench.model and film.error is None
        settings = self.controls.track_settings(film.zeta if same_model else None)
        assert settings is not None
        path = self._launch(lambda: self.live.start_track(settings))  # type: ignore[union-attr]
        if path is None:
            return None
        self.track_fraction = None
        self.tracks.clear(f"run #{self.runs_started}: {path.name}", settings.bandwidth_Hz)
        self.tracks.lock.start()
        self.spectrum.clear()
        first_hz = settings.start_hz or self.models.resonator(settings.programme.min_V).resonance_hz
        top_hz = first_hz + settings.band_Hz
        self.spectrum.set_max_frequency(2.2 * top_hz)
        bar = self.controls.progress
        bar.setFormat("%v of %m s of the programme")
        bar.setRange(0, max(1, math.ceil(settings.programme.duration_s)))
        bar.setValue(0)
        self.controls.file_label.setText(str(path))
        self._show_mode("track")
        film_note = (
            f"the model starts from the film's state, {film.text}"
            if same_model
            else "the model along the history assumes a relaxed film at the start (the "
            "window's model is not the bench's)"
        )
        self.messages.note(
            f"tracking run #{self.runs_started} started: "
            f"{self.controls.track.describe(settings)}; {film_note}; recording to {path}"
        )
        return path

    # -- while it runs -------------------------------------------------------------------------
    def apply_bandwidth(self, bandwidth_Hz: float) -> None:
        """The loop bandwidth, now, to the running tracking loop (recorded by the run)."""
        if self.live is None or not self.tracking:
            return
        try:
            self.live.set_bandwidth(bandwidth_Hz)
        except (RuntimeError, ConfigError) as exc:
            self.messages.show_error(f"loop bandwidth: {exc}")
            return
        self.messages.note(
            f"loop bandwidth {bandwidth_Hz:g} Hz requested: the loop takes it at its "
            "next block (recorded in the session)"
        )

    def pause(self) -> None:
        if self.live is not None and self.live.busy:
            self.live.pause()
            then = "the loop re-acquires on resume" if self.tracking else (
                "the point will be repeated"
            )
            self.messages.note(f"pause requested: the output ramps to 0 V, {then}")

    def resume(self) -> None:
        if self.live is not None and self.live.busy:
            self.live.resume()
            again = "re-acquiring the lock" if self.tracking else "repeating the point"
            self.messages.note(f"resumed: ramping up, {again}")

    def pause_or_resume(self) -> None:
        if self.live is not None and self.live.state == "paused":
            self.resume()
        else:
            self.pause()

    def abort(self) -> None:
        if self.live is not None and self.live.busy:
            self.live.abort("aborted by the user")
            self.messages.note("abort requested: ramping the output to 0 V")

    # -- records -------------------------------------------------------------------------------
    def handle(self, msg: Any) -> None:
        """One record or outcome from the worker, into the views."""
        tracking = self.live is not None and self.live.mode == "track"
        bar = self.controls.progress
        if isinstance(msg, TrackUpdate):
            self.tracks.series.add(msg)
            self.tracks.lock.row(msg)
        elif isinstance(msg, SessionStart):
            if not tracking:  # a tracking run's progress is its programme's time
                bar.setRange(0, max(1, msg.planned_points))
                bar.setValue(0)
        elif isinstance(msg, Point):
            self.sweep.add_point(msg)
            self.point_zeta.append(self.models.film.state().zeta)
            bar.setMaximum(max(bar.maximum(), len(self.sweep.points)))
            bar.setValue(len(self.sweep.points))
        elif isinstance(msg, Event):
            self._event(msg, tracking)
        elif isinstance(msg, SessionStop) and tracking:
            fraction = msg.analysis.get("lock_fraction")
            if isinstance(fraction, float):
                self.track_fraction = fraction
        elif isinstance(msg, SessionStop):
            done = len(self.sweep.points)  # an adaptive plan stops before its planned most
            bar.setRange(0, max(1, done))
            bar.setValue(done)
            self.sweep.refit()
            self.sweep.set_final(msg.analysis)
            self.run_value = self._value_for_run()
            self.sweep.set_model_value(self.run_value)
            self._add_measurement(msg)
        elif isinstance(msg, RunFinished):
            self._finished(msg)
            release_free_heap()  # between runs: the heap's free pages back to the system

    def _event(self, msg: Event, tracking: bool) -> None:
        note = self.messages.note
        if tracking:
            self.tracks.lock.event(msg)
            self.tracks.show_lock(self.lock_fraction())
        bandwidth = bandwidth_setting(msg)
        if bandwidth is not None:
            self.tracks.bandwidth_Hz = bandwidth
            note(f"loop bandwidth now {bandwidth:g} Hz (recorded at {msg.time_s:.2f} s of "
                 "the session)")
        elif msg.kind in ("warning", "fault"):
            note(f"{msg.kind}: {msg.message}")
        elif msg.kind == "unlock":
            note(f"LOCK LOST: {msg.message}")
        else:
            note(msg.message)
        if msg.kind == "fault":
            self.messages.show_error(msg.message)

    def _value_for_run(self) -> ModelValue | None:
        """The model value the run is compared with (the film's state when the sweep
        measured the point nearest its fitted resonance)."""
        measured = self.sweep.measured()
        settings = self.live.settings if self.live is not None else None
        if measured is None or settings is None or not self.point_zeta:
            return self.models.value
        return self.models.value_for_run(
            settings.dc_V, self.sweep.points, self.point_zeta, measured[0]
        )

    def _add_measurement(self, stop: SessionStop) -> None:
        """A finished sweep's fitted resonance as its own numbered point of Fig. 3."""
        analysis = stop.analysis
        f = analysis.get("resonance_Hz")
        settings = self.live.settings if self.live is not None else None
        if not isinstance(f, float) or settings is None:
            return
        status = stop.exit_status
        self.drift.add(
            Measured(
                settings.dc_V,
                f,
                float(analysis.get("resonance_stderr_Hz", math.nan)),
                float(analysis.get("stiffness_N_per_m", math.nan)),
                "session",
                f"#{self.runs_started}" + ("" if status == "success" else f" ({status})"),
                status,
            )
        )

    def _finished(self, msg: RunFinished) -> None:
        self.runs_finished += 1
        if msg.error is not None:
            self.run_reasons.append(f"failed: {msg.error}")
            self.messages.show_error(msg.error)
            if self.live is not None and self.live.mode == "track":
                self.tracks.lock.reset(f"the run did not start: {msg.error}")
                self.tracks.show_lock(self.lock_fraction())
            return
        assert msg.outcome is not None
        if isinstance(msg.outcome, TrackOutcome):
            self._track_finished(msg.path, msg.outcome)
            return
        result = msg.outcome.result
        self.run_reasons.append(f"{result.exit_status}: {result.reason}")
        text = f"sweep #{self.runs_finished} ended: {result.exit_status}"
        if result.reason:
            text += f" ({result.reason})"
        text += f"; {len(result.points)} points in {result.measurement_s:.1f} s (DAQ)"
        self.messages.note(text + f"; file {msg.path}")
        if result.exit_status == "failed":
            self.messages.show_error(f"the sweep failed: {result.reason}")
        self._finished_hook()

    def _track_finished(self, path: Path | None, outcome: TrackOutcome) -> None:
        result = outcome.result
        self.last_track = outcome
        self.track_fraction = outcome.lock_fraction
        self.tracks.show_lock(self.lock_fraction())
        self.run_reasons.append(f"{result.exit_status}: {result.reason}")
        text = f"tracking run #{self.runs_finished} ended: {result.exit_status}"
        if result.reason:
            text += f" ({result.reason})"
        text += (
            f"; {outcome.rows.size} loop updates over {outcome.duration_s:.1f} s, locked "
            f"{outcome.lock_fraction:.0%} of the time; file {path}"
        )
        self.messages.note(text)
        for r in outcome.resonance_at:
            self.messages.note(
                f"  {r['dc_V']:g} V ({r['direction']}): f_r {r['resonance_Hz']:.3f} Hz, "
                f"model along the history {r['model_resonance_Hz']:.3f} Hz"
            )
        if result.exit_status == "failed":
            self.messages.show_error(f"the tracking run failed: {result.reason}")
        self._finished_hook()
