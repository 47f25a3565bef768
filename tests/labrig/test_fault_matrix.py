"""The fault matrix: every way a run can end × the three front ends (docs/measuring.md).

Each cell runs a short sweep on the virtual bench's virtual clock (tests/labrig/fast_bench.py)
through the front end's own entry point — `labrig sweep` and `labrig campaign` in process
through `labrig.cli.main`, the GUI's `LiveRunner` — ends it one way once the drive is up,
and checks what the documentation promises: the drive ramped (at most the bench's ramp
rate, in `/raw` or in the `ending` event) or dropped by design, the `ending` event, a
`stop` event that agrees with the file's exit status, intact `/events`, 0 V at the AO, and
the documented exit code. Signals are real: the handler `exit_guard` installs runs in this
(the main) thread, as it does in `labrig sweep`. The GUI's signals are its window close
(first signal) and emergency stop (second), which is what labrig/gui/app.py makes of them.

The trigger fires at the first measured point (or, for a DAQ or plant fault, at plant time
`FAULT_AT_S`), when the drive is at its full level; the sweep's settle and integrate rules
are shortened by the test (they do not touch the exit path).
"""

from __future__ import annotations

import dataclasses
import os
import signal
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import labrig.campaign as campaign_module
import labrig.gui.worker as worker_module
import labrig.measure.measurement as measurement_module
import labrig.reports.campaign as reports_campaign
from labrig.bench.config import load_bench
from labrig.cli import main
from labrig.gui.worker import LiveRunner, RunFinished, open_gui_bench
from labrig.measure.sweep import SweepSettings
from labrig.session.records import ENDING_HOWS, Point
from labrig.session.store import open_session
from tests.labrig.conftest import QUICK_INTEGRATE, QUICK_SETTLE
from tests.labrig.fast_bench import write_fast_config

DC_V, AC_V = 500.0, 50.0
FAULT_AT_S = 0.6  # plant time: the 0.275 s ramp is over, the first point is being measured
EVENT_KINDS = {"info", "warning", "fault", "pause", "resume", "ending", "stop"}


@dataclass(frozen=True)
class Exit:
    """One way to end a run, and what the file and the exit code must then say."""

    name: str
    status: str
    how: str
    via: str
    code: int = 1  # `labrig sweep` and `labrig campaign`
    fault: str | None = None  # injected on the virtual bench at FAULT_AT_S
    action: str | None = None  # done by the trigger at the first point
    says: str | None = None  # in the recorded reason: the cause named right


EXITS = [
    Exit("end", "success", "ramped", "stream", code=0),
    Exit("abort", "aborted", "ramped", "stream", action="abort"),
    Exit("SIGINT", "aborted", "ramped", "stream", code=130, action="sigint"),
    Exit("SIGTERM", "aborted", "ramped", "stream", code=143, action="sigterm"),
    Exit("double signal", "aborted", "dropped: emergency stop", "none", code=130, action="double"),
    Exit("buffer-overrun", "failed", "ramped", "on-demand", fault="buffer-overrun"),
    Exit("output-underrun", "failed", "ramped", "on-demand", fault="output-underrun"),
    Exit("device-missing", "failed", "dropped: DAQ unavailable", "none", fault="device-missing"),
    Exit("driver-missing", "failed", "dropped: DAQ unavailable", "none", fault="driver-missing"),
    Exit("laser fault", "failed", "ramped", "stream", fault="laser-alarm"),
    Exit("monitor mismatch", "failed", "ramped", "stream", fault="monitor-offset"),
    # (at 2150 V the film discharges past the 18 mA check: still not a breakdown,
    # tests/labrig/bench/test_safety.py)
    Exit("interlock open", "failed", "ramped", "stream", fault="interlock-open",
         says="interlock open"),
    Exit("overcurrent", "failed", "dropped: overcurrent", "none", fault="overcurrent",
         says="breakdown of the actuator"),
    Exit("emergency stop", "aborted", "dropped: emergency stop", "none", action="estop"),
    Exit("storage failure", "failed", "ramped", "stream", action="io-error"),
    Exit("exception", "failed", "ramped", "stream", action="exception"),
]
FRONT_ENDS = ("sweep", "campaign", "gui")


class Trigger:
    """Wraps `run_sweep` for one front end and ends the run one way at its first point."""

    def __init__(self, exit: Exit, front: str) -> None:
        self.exit = exit
        self.front = front
        self.runner: LiveRunner | None = None
        self.engine: Any = None
        self.bench: Any = None
        self.path: Path | None = None
        self.fired_at: float | None = None
        self.second_sent = False

    def wrap(self, real: Any) -> Any:
        def run_sweep(bench, settings, path, record_sinks=(), block_sinks=(), **kw):
            self.bench, self.path = bench, Path(path)
            settings = dataclasses.replace(settings, settle=QUICK_SETTLE, integrate=QUICK_INTEGRATE)
            theirs = kw.pop("engine_hook", None)

            def hook(engine) -> None:
                self.engine = engine
                if theirs is not None:
                    theirs(engine)

            return real(
                bench,
                settings,
                path,
                record_sinks=[*record_sinks, self.on_record],
                block_sinks=[*block_sinks, self.on_block],
                engine_hook=hook,
                **kw,
            )

        return run_sweep

    # -- what a user, a signal or a failure does ------------------------------------------
    def _from_another_thread(self, fn: Any) -> None:
        t = threading.Thread(target=fn)  # as from the Qt thread
        t.start()
        t.join()

    def _close_window(self) -> None:  # the GUI's first signal (labrig/gui/app.py)
        assert self.runner is not None
        self._from_another_thread(lambda: self.runner.abort("the window was closed"))

    def on_record(self, record: object) -> None:
        if not isinstance(record, Point) or self.fired_at is not None:
            return
        self.fired_at = time.monotonic()
        action, gui = self.exit.action, self.front == "gui"
        if action == "abort":
            self._from_another_thread(lambda: self.engine.abort("operator pressed abort"))
        elif action in ("sigint", "sigterm", "double"):
            if gui:
                self._close_window()
            else:
                os.kill(os.getpid(), signal.SIGTERM if action == "sigterm" else signal.SIGINT)
        elif action == "estop":
            target = self.runner if gui else self.engine
            self._from_another_thread(target.emergency_stop)
        elif action == "io-error":
            _break_descriptor(self.path)
        elif action == "exception":
            raise RuntimeError("test: a consumer of the records failed")

    def on_block(self, block: object) -> None:
        """The second signal of a double signal: 5 ms after the first, during the ramp."""
        if self.exit.action != "double" or self.fired_at is None or self.second_sent:
            return
        if self.engine.control.reason is None:
            return
        time.sleep(max(0.0, self.fired_at + 0.005 - time.monotonic()))
        self.second_sent = True
        if self.front == "gui":
            self._from_another_thread(self.runner.emergency_stop)
        else:
            os.kill(os.getpid(), signal.SIGINT)
            deadline = time.monotonic() + 10  # the helper thread's 0 V comes before the next read
            while not self.engine.control.emergency and time.monotonic() < deadline:
                time.sleep(0.001)


def _break_descriptor(path: Path | None) -> None:
    """An I/O error under the session file: its descriptor is swapped for a read-only one,
    so HDF5's next write fails at the OS (EBADF), as a failing disk would."""
    assert path is not None
    for fd in os.listdir("/proc/self/fd"):
        try:
            target = os.readlink(f"/proc/self/fd/{fd}")
        except OSError:
            continue
        if target == str(path.resolve()):
            readonly = os.open(path, os.O_RDONLY)
            os.dup2(readonly, int(fd))
            os.close(readonly)
            return
    raise AssertionError(f"no descriptor open on {path}")


@pytest.fixture(scope="module")
def fast_toml(tmp_path_factory) -> Path:
    return write_fast_config(tmp_path_factory.mktemp("bench"))


def _fault_args(exit: Exit) -> list[str]:
    return ["--fault", f"{exit.fault}@{FAULT_AT_S}"] if exit.fault else []


def _campaign_file(folder: Path) -> Path:
    path = folder / "matrix.toml"
    path.write_text(
        f'name = "matrix"\n[defaults]\nac_V = {AC_V}\nstart_hz = 200\nstop_hz = 300\n'
        f"points = 2\n[[sweep]]\ndc_V = {DC_V}\n",
        encoding="utf-8",
    )
    return path


def _run(front: str, exit: Exit, toml: Path, tmp: Path, monkeypatch) -> tuple[Trigger, Any]:
    """Run one cell; returns the trigger (bench, path) and the exit code or RunFinished."""
    trigger = Trigger(exit, front)
    if front == "sweep":
        monkeypatch.setattr(
            measurement_module, "run_sweep", trigger.wrap(measurement_module.run_sweep)
        )
        out = tmp / "s.h5"
        args = ["sweep", "--config", str(toml), "--dc-V", str(DC_V), "--ac-V", str(AC_V)]
        args += ["--start-Hz", "200", "--stop-Hz", "300", "--points", "2", "--out", str(out)]
        return trigger, main(args + _fault_args(exit))
    if front == "campaign":
        monkeypatch.setattr(campaign_module, "run_sweep", trigger.wrap(campaign_module.run_sweep))
        # the summary's figures take seconds and are no part of the exit path (tested in
        # test_campaign.py); summary.csv and summary.md are still written
        monkeypatch.setattr(reports_campaign, "write_figures", lambda result, config: None)
        args = ["campaign", str(_campaign_file(tmp)), "--config", str(toml), "--out", str(tmp)]
        return trigger, main(args + _fault_args(exit))
    monkeypatch.setattr(worker_module, "run_sweep", trigger.wrap(worker_module.run_sweep))
    faults = ((exit.fault, FAULT_AT_S),) if exit.fault else ()
    # no idle monitor before the run: it would spend plant time, and the fault, scheduled
    # in plant time for the run's first point, would fire before the run on a slow machine
    runner = LiveRunner(open_gui_bench(load_bench(toml), speed=None, faults=faults), tmp,
                        monitor=False)
    trigger.runner = runner
    try:
        settings = SweepSettings(DC_V, AC_V, 200.0, 300.0, points=2)
        runner.start_sweep(settings, tmp / "gui.h5")
        assert runner.join(120), "the GUI worker did not finish"
        finished = [m for m in runner.drain() if isinstance(m, RunFinished)]
    finally:
        runner.close()
    assert len(finished) == 1
    return trigger, finished[0]


def _peak_fall_V_per_s(drive: np.ndarray, block: int, fs: float) -> float:
    """The steepest fall of the drive's peak level, block to block (about 20 cycles each)."""
    n = len(drive) // block * block
    peaks = drive[:n].reshape(-1, block).max(axis=1)
    return float(np.max(-np.diff(peaks), initial=0.0)) * fs / block


@pytest.mark.parametrize("front", FRONT_ENDS)
@pytest.mark.parametrize("exit", EXITS, ids=[e.name for e in EXITS])
def test_every_exit_ends_ramped_or_dropped_by_design_and_says_so(
    front, exit, fast_toml, tmp_path, monkeypatch, capsys
) -> None:
    """Guards the one shutdown path on every exit and front end: how the drive ended, the
    `ending` and `stop` events, the exit status they agree with, and the exit code."""
    trigger, result = _run(front, exit, fast_toml, tmp_path, monkeypatch)
    err = capsys.readouterr().err
    if exit.action is not None and exit.name != "end":
        assert trigger.fired_at is not None, "the run ended before the trigger"
    if front == "gui":
        assert (result.error is not None) == (exit.name in ("storage failure", "exception"))
        if result.error is None:
            assert result.outcome.result.exit_status == exit.status
    else:
        assert result == exit.code, err
        said = [line for line in err.splitlines() if line.startswith("labrig")]
        if exit.action in ("sigint", "sigterm", "double", "io-error", "exception"):
            assert len(said) == 1, err  # one line, never a traceback
        else:  # a failed run: the table (and, for a campaign, why it stopped early)
            assert len(said) == (front == "campaign" and exit.code != 0), err
    assert "Traceback" not in err
    session = open_session(trigger.path)
    assert session.complete and session.attrs["exit_status"] == exit.status
    status, _, reason = session.stop_message.partition(": ")
    assert status == exit.status and reason == session.attrs["reason"]
    assert exit.says is None or exit.says in reason, reason
    assert all(kind in EVENT_KINDS and message for _, kind, message in session.events)
    ending = session.ending
    assert ending is not None and ending.how in ENDING_HOWS
    assert (ending.how, ending.via) == (exit.how, exit.via)
    assert trigger.bench.daq.last_ao_V == 0.0
    rate = trigger.bench.config.limits.dc_ramp_V_per_s
    if ending.dropped:
        assert ending.ramp_s == 0.0
    else:
        assert ending.rate_V_per_s <= rate * (1 + 1e-9)
    if ending.via == "stream" and exit.name != "storage failure":  # the ramp is in /raw
        drive = session.raw["drive_V"]
        assert drive[-1] == 0.0
        fs, block = session.sample_rate_Hz, trigger.bench.block_size
        assert _peak_fall_V_per_s(drive, block, fs) <= rate * 1.05
