"""Fit the film from the window: choose the sessions, run the fit off the Qt thread, show
it beside the start model, save FITTED.toml, use it for the next run.

What is fitted: the sessions selected in the session browser, else the replayed session,
else the last run of this window; against the bench's actuator file (the film the bench
believes), as `labrig model fit SESSION... --actuator START.toml` would. The fit runs in a
process of its own (`film_fit.FitJob`); the window's timer calls `tick`, which drains what
the fit reported and never waits. A fit that fails, or sessions without anything to fit,
is one line in the box and the message list; the window stays as it was.

Shown: the fitted model's f_r(Φ_DC) and k_end(Φ_DC) with its 68 % band and the start
model on Fig. 3, and the fitted f_r ± σ at the DC shown on the spectrum, beside the
model's line. Saved: the text `labrig model fit --out` writes, written the same way
(`labrig.identify.output.write_atomically`; an existing file is never overwritten, as on
the command line). Used: the fitted file becomes the bench's actuator and the model the
window compares with (`BenchChoice.use_fitted`; the virtual bench's plant keeps its film).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from PySide6.QtWidgets import QFileDialog, QWidget

from labrig.bench.instruments import Bench
from labrig.cli_support import output_problem
from labrig.identify.output import write_atomically
from labrig.session.naming import free_file

from .bench_choice import BenchChoice
from .drift_view import DriftView
from .film_fit import FilmFit, FitError, FitJob, FitRequest
from .fit_panel import FitPanel
from .messages import Messages
from .session_browser import SessionBrowser
from .spectrum_view import SpectrumView
from .worker import LiveRunner

_OWN_DIALOG = QFileDialog.Option.DontUseNativeDialog | QFileDialog.Option.DontConfirmOverwrite


class FitControl:
    """The film fit of the window: its job, its result, saving and using it."""

    def __init__(
        self,
        parent: QWidget,
        panel: FitPanel,
        live: LiveRunner | None,
        messages: Messages,
        *,
        drift: DriftView,
        spectrum: SpectrumView,
        browser: SessionBrowser,
        choice: BenchChoice,
        bench: Callable[[], Bench],
        replayed: Callable[[], Path | None],
    ) -> None:
        self.parent = parent
        self.panel = panel
        self.live = live
        self.messages = messages
        self.drift = drift
        self.spectrum = spectrum
        self.browser = browser
        self.choice = choice
        self._bench = bench
        self._replayed = replayed
        self.job: FitJob | None = None
        self.fit: FilmFit | None = None
        self.saved: Path | None = None
        panel.fit_requested.connect(self.start)
        panel.cancel_requested.connect(self.cancel)
        panel.save_requested.connect(self.ask_save)
        panel.use_requested.connect(self.use)
        browser.fit_requested.connect(self.start)

    # -- what would be fitted -------------------------------------------------------------------
    def sessions(self) -> tuple[list[Path], str]:
        """The sessions a fit would read now, and where they come from in words."""
        chosen = self.browser.selected_paths()
        if chosen:
            return chosen, "selected in the session browser"
        replayed = self._replayed()
        if replayed is not None:
            return [replayed], "the replayed session"
        live = self.live
        if live is not None and live.path is not None and not live.busy and live.path.exists():
            return [live.path], "this window's last run"
        return [], ""

    def start_file(self) -> Path:
        """The film the bench believes: the live bench's actuator file, else the replay's."""
        source = self.live.bench if self.live is not None else self._bench()
        return source.config.actuator_path

    def refusal(self) -> str | None:
        """Why a fit cannot start now (one line), or None."""
        if self.job is not None and not self.job.done:
            return "a fit is running: cancel it first"
        paths, _ = self.sessions()
        if not paths:
            return "nothing to fit yet: run or replay a session, or select sessions in the browser"
        start = self.start_file()
        if not start.is_file():
            return f"the start actuator file {start} is not there (the film to fit from)"
        return None

    # -- running --------------------------------------------------------------------------------
    def start(self, paths: list[Path] | None = None) -> FitJob | None:
        """Start a fit of `paths` (None or empty: the sessions chosen now)."""
        if self.job is not None and not self.job.done:
            self.messages.show_error("fit the film: a fit is running: cancel it first")
            return None
        if paths:
            where = "selected in the session browser"
        else:
            refusal = self.refusal()
            if refusal is not None:
                self.messages.show_error(f"fit the film: {refusal}")
                self.panel.show_stopped(refusal, problem=True)
                return None
            paths, where = self.sessions()
        bench = self._bench()
        request = FitRequest(self.start_file(), tuple(paths), bench.config.limits.max_hv_V)
        self.job = FitJob(request)
        self.messages.clear_error()
        self.messages.note(f"fitting the film: {request.describe()} ({where})")
        self.panel.show_running(self.job.describe_progress())
        return self.job

    def cancel(self) -> None:
        if self.job is None or self.job.done:
            return
        self.job.cancel()
        self.messages.note("the film fit was cancelled (nothing written)")
        self.panel.show_stopped("cancelled", problem=False)

    @property
    def busy(self) -> bool:
        return self.job is not None and not self.job.done

    def tick(self, dc_V: float) -> None:
        """One frame: what the fit reported, and the fitted f_r at the DC shown."""
        job = self.job
        if job is not None:
            for msg in job.poll():  # nothing once the job is done
                if isinstance(msg, FilmFit):
                    self.show(msg)
                elif isinstance(msg, FitError):
                    self.messages.show_error(f"fit the film: {msg.message}")
                    self.panel.show_stopped(msg.message, problem=True)
            if not job.done:
                self.panel.show_running(job.describe_progress())
        paths, where = self.sessions()
        if paths:
            names = ", ".join(p.name for p in paths[:2]) + (" …" if len(paths) > 2 else "")
            text = f"to fit: {names} ({where})"
        else:
            text = "to fit: nothing yet (run or replay a session, or select sessions)"
        self.panel.show_source(text, bool(paths), self.busy)
        fit = self.fit
        at = fit.curves.at(dc_V) if fit is not None else None
        if at != self.spectrum.fit:
            self.spectrum.set_fit(at, dc_V)

    def show(self, fit: FilmFit) -> None:
        """A fit that ran: its overlay on Fig. 3 and the spectrum, its summary in the box."""
        self.fit, self.saved = fit, None
        end_mass = fit.fitted.end_mass_kg
        self.drift.set_fit(fit.curves, end_mass)
        self.panel.show_stopped(
            f"fitted in {self.job.elapsed_s if self.job else 0:.0f} s: "
            f"{sum(r.identified for r in fit.rows)} of {len(fit.rows)} parameters identified",
            problem=False,
        )
        self._show_summary()
        for line in fit.summary_lines():
            self.messages.note(f"  {line}")
        for skipped in fit.skipped:
            self.messages.note(f"  skipped {skipped}")

    def _show_summary(self) -> None:
        can_use = self.live is not None and not self.live.busy and self._replayed() is None
        self.panel.show_fit(self.fit, str(self.saved) if self.saved else None, can_use)

    def close(self) -> None:
        """The window closes: a running fit ends with it."""
        if self.job is not None and not self.job.done:
            self.job.cancel()

    # -- saving and using -------------------------------------------------------------------------
    def default_path(self) -> Path:
        start = self.fit.request.start if self.fit is not None else self.start_file()
        return free_file(start.parent, f"{start.stem}-fitted", ".toml")

    def ask_save(self) -> Path | None:
        if self.fit is None:
            self.messages.show_error("save FITTED.toml: no fit yet")
            return None
        path, _ = QFileDialog.getSaveFileName(
            self.parent, "Save the fitted actuator file", str(self.default_path()),
            "actuator files (*.toml)", options=_OWN_DIALOG,
        )
        return self.save(Path(path)) if path else None

    def save(self, path: Path) -> Path | None:
        """Write FITTED.toml (never over an existing file, never half-way)."""
        fit = self.fit
        if fit is None:
            self.messages.show_error("save FITTED.toml: no fit yet")
            return None
        problem = (
            "exists already; a fitted file is never overwritten (choose another name)"
            if path.exists() else output_problem(path, folder=False)
        )
        if problem:
            self.messages.show_error(f"save FITTED.toml: {path}: {problem}")
            return None
        try:
            write_atomically(path, fit.text)
        except OSError as exc:
            self.messages.show_error(f"save FITTED.toml: {path}: {exc}")
            return None
        self.saved = path
        self.messages.note(f"fitted actuator file written: {path}")
        self._show_summary()
        return path

    def use(self, path: Path | None = None) -> bool:
        """The fitted film as the bench's actuator and model from the next run on (saved
        first, to `path` or as asked, if it was not)."""
        if self.fit is None:
            self.messages.show_error("use the fitted film: no fit yet")
            return False
        if self.live is None or self.live.busy or self._replayed() is not None:
            self.messages.show_error(
                "use the fitted film: only on the bench, between runs (go back to the bench)"
            )
            return False
        if self.saved is None:
            saved = self.save(path) if path is not None else self.ask_save()
            if saved is None:
                return False
        assert self.saved is not None
        if not self.choice.use_fitted(self.saved):
            return False
        self._show_summary()
        return True
