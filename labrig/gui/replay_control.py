"""A recorded session played back in the window's views (File → Replay, the session list).

`ReplayController` owns the replay that is shown (a `ReplayRunner`, which streams the
recorded samples at the chosen speed): it opens and closes it, feeds the views from the
play position (the recorded points, or a tracking session's /track rows and its lock
events), seeks, and says which model value was recorded with it. It knows the live bench
only to refuse a replay while a run goes. Tested with the views alone, without a window.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from .controls import ControlPanel
from .messages import Messages
from .model_provider import ModelProvider
from .overlay import ModelValue
from .replay_bar import ReplayBar
from .spectrum_view import SpectrumView
from .sweep_view import SweepView
from .trace_view import TraceView
from .track_display import TrackDisplay
from .worker import LiveRunner, ReplayRunner, plain_error


class ReplayController:
    """The replay shown, if any, and the views it feeds."""

    def __init__(
        self,
        live: LiveRunner | None,
        controls: ControlPanel,
        models: ModelProvider,
        messages: Messages,
        *,
        bar: ReplayBar,
        sweep: SweepView,
        trace: TraceView,
        spectrum: SpectrumView,
        tracks: TrackDisplay,
        show_mode: Callable[[str], None],
        shown: Callable[[Path, bool], None] = lambda path, sweep: None,
        closed: Callable[[], None] = lambda: None,
    ) -> None:
        self.live = live
        self.controls = controls
        self.models = models
        self.messages = messages
        self.bar = bar
        self.sweep = sweep
        self.trace = trace
        self.spectrum = spectrum
        self.tracks = tracks
        self._show_mode = show_mode
        #: a replay is shown: (its file, whether a sweep's: Fig. 3 takes its point)
        self._shown = shown
        self._closed = closed  # the replay was closed
        self.runner: ReplayRunner | None = None
        self.value: ModelValue | None = None  # the model value recorded with the session
        bar.setVisible(False)
        bar.close_button.setVisible(live is not None)  # nothing to go back to
        bar.play_requested.connect(lambda: self.runner and self.runner.play())
        bar.pause_requested.connect(lambda: self.runner and self.runner.pause())
        bar.speed_changed.connect(lambda s: self.runner and self.runner.set_speed(s))
        bar.seek_requested.connect(self.seek)
        bar.close_requested.connect(self.close)

    # -- opening and closing -------------------------------------------------------------------
    def open(self, path: Path, speed: float = 1.0) -> None:
        if self.live is not None and self.live.busy:
            self.messages.show_error("a run is going: stop it before replaying a session")
            return
        try:
            runner = ReplayRunner(path, speed)
        except Exception as exc:
            self.messages.show_error(f"cannot replay {path.name}: {plain_error(exc)}")
            return
        if self.runner is not None:
            self.runner.close()
        self.show(runner)

    def show(self, runner: ReplayRunner) -> None:
        self.runner = runner
        self.messages.clear_error()
        fs = runner.sample_rate_Hz
        self.bar.set_session(runner.path.name, runner.length, fs, runner.speed)
        self.bar.setVisible(True)
        self.trace.clear()
        self.spectrum.clear()
        if runner.tracking:
            self._show_track(runner)
            return
        self._show_mode("sweep")
        s = runner.settings
        points = runner.points
        lo = s.start_hz if s else min((p.frequency_Hz for p in points), default=1.0)
        hi = s.stop_hz if s else max((p.frequency_Hz for p in points), default=2.0)
        self.spectrum.set_max_frequency(2.2 * hi)
        recorded = runner.session.analysis
        value = None
        if isinstance(recorded.get("model_resonance_Hz"), float):
            value = ModelValue(
                runner.dc_V,
                str(recorded.get("model_method", "model")),
                recorded["model_resonance_Hz"],
                "as recorded with the session",
                float("nan"),
            )
        m = self.models
        self.sweep.start(
            m.model, runner.dc_V, runner.ac_V, lo, hi, m.damping(runner.dc_V), value,
            f"replay: {runner.path.name}",
        )
        self.value = value
        if s is not None and self.live is None:  # show what was measured (greyed out)
            self.controls.set_settings(s)
        self._controls_for(runner, len(points))
        self._shown(runner.path, True)
        self.messages.note(
            f"replay of {runner.path} ({len(points)} points, {runner.length / fs:.1f} s)"
        )
        runner.play()

    def _controls_for(self, runner: ReplayRunner, length: int) -> None:
        c = self.controls
        c.set_running(False, False, enabled=False)
        c.progress.setRange(0, max(1, length))
        c.progress.setValue(0)
        c.file_label.setText(f"replaying {runner.path}")

    def _show_track(self, runner: ReplayRunner) -> None:
        """A tracking session: the Track views, fed by /track and /events as the play
        position passes them."""
        track = runner.track
        assert track is not None
        self._show_mode("track")
        self.tracks.clear(f"replay: {runner.path.name}", None)
        self.tracks.lock.reset("replay: not locked yet")
        top = float(np.max(track["freq_Hz"])) if track.size else 300.0
        self.spectrum.set_max_frequency(2.2 * top)
        self.value = None
        self.controls.progress.setFormat("%v of %m loop updates")
        self._controls_for(runner, len(track))
        self._shown(runner.path, False)
        fs = runner.sample_rate_Hz
        self.messages.note(
            f"replay of {runner.path} (a tracking run: {len(track)} loop updates, "
            f"{runner.length / fs:.1f} s)"
        )
        runner.play()

    def close(self) -> None:
        if self.runner is None:
            return
        name = self.runner.path.name
        tracking = self.runner.tracking
        self.runner.close()
        self.runner = None
        self.bar.setVisible(False)
        self.controls.file_label.setText("–")
        if tracking:
            self.tracks.view.set_source(f"replayed: {name} (the replay is closed)")
            self.tracks.lock.reset("no tracking run")
            self.tracks.show_lock(None)
            self.controls.progress.setFormat("%v of %m points")
        else:
            self.sweep.set_source(f"replayed: {name} (the replay is closed)")
        self.trace.clear()
        self.spectrum.clear()
        self._closed()

    # -- the play position ---------------------------------------------------------------------
    def lock_fraction(self) -> float | None:
        """The replayed tracking run's lock fraction (as recorded), else counted so far."""
        r = self.runner
        if r is None or not r.tracking:
            return None
        recorded = r.session.analysis.get("lock_fraction")
        return float(recorded) if isinstance(recorded, float) else self.tracks.lock.lock_fraction()

    def seek(self, index: int) -> None:
        r = self.runner
        if r is not None:
            r.seek(index)
            if r.tracking:
                self._track_at(r, index)
            else:
                self.sweep.set_points(r.visible_points(index))

    def _track_at(self, r: ReplayRunner, pos: int) -> None:
        rows = r.visible_track(pos)
        self.tracks.replay_at(rows, r.visible_events(pos), self.lock_fraction())
        self.controls.progress.setValue(len(rows))

    def tick(self) -> None:
        """The views as of the play position (once a frame)."""
        r = self.runner
        assert r is not None
        pos = r.position
        self.bar.show_position(pos, r.playing)
        if r.tracking:
            self._track_at(r, pos)
        else:
            visible = r.visible_points(pos)
            self.sweep.set_points(visible)
            self.controls.progress.setValue(len(visible))
            if len(visible) == len(r.points) and r.session.analysis and self.sweep.final is None:
                self.sweep.refit()
                self.sweep.set_final(r.session.analysis)
        if r.error:
            self.messages.show_error(r.error)
            r.error = None

    def model_value(self) -> ModelValue | None:
        """The model value recorded with the replayed session, for what is shown now."""
        r = self.runner
        if r is None or not r.tracking:
            return self.value
        row = self.tracks.series.newest_locked()
        if row is None:
            return None
        method = str(r.session.analysis.get("model_method", "model"))
        return ModelValue(
            float(row["dc_V"]),
            f"{method}, along the recorded voltage history",
            float(row["model_freq_Hz"]),
            "as recorded with the session",
            float("nan"),
        )

    def drive_now(self) -> tuple[float, float, float | None]:
        """The recorded drive at the play position."""
        r = self.runner
        assert r is not None
        if r.tracking:
            rows = self.tracks.series.rows
            if rows.size:
                return (
                    float(rows["dc_V"][-1]),
                    float(rows["ac_V"][-1]),
                    float(rows["drive_freq_Hz"][-1]),
                )
        return r.dc_V, r.ac_V, r.frequency_at(r.position)

    def status(self) -> tuple[str, bool, float, str]:
        """(file name, playing, wall seconds left, what is shown so far) for the status."""
        r = self.runner
        assert r is not None
        left = (r.length - r.position) / r.sample_rate_Hz / r.speed
        if r.tracking:
            total = 0 if r.track is None else len(r.track)
            word = self.tracks.lock.status.word
            shown = f"{self.tracks.series.n} of {total} loop updates · loop {word}"
        else:
            shown = f"{len(r.visible_points())} of {len(r.points)} points"
        return r.path.name, r.playing, left, shown
