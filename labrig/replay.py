"""Replay: a recorded session as a `Daq` backend, and re-analysis of its points.

`ReplayDaq` plays the recorded samples back as AI volts (through the recorded scaling, so
the whole pipeline — bench, acquisition, engine, GUI — runs on it as on a live card), at
any speed or as fast as it is read, with seek. What is written to it is the drive the
pipeline would send; it is accepted and checked against the recording's length only, since
a recording cannot respond to a different drive. `reanalyse` repeats each point's lock-in
over its recorded samples, which reproduces the recorded points to float precision.
"""

from __future__ import annotations

import time
from collections import deque
from dataclasses import replace
from pathlib import Path

import numpy as np

from labrig.bench.config import BenchConfig, load_bench_text
from labrig.bench.instruments import Bench
from labrig.drivers.daq import DaqBase, DaqConfig, DaqFault
from labrig.measure.acquisition import Block
from labrig.measure.block_plan import PlanStop
from labrig.measure.drive import DriveGenerator
from labrig.measure.engine import RunEngine
from labrig.measure.lockin import analyse_many, hv_lag_rad, transfer_stderr
from labrig.measure.measurement import make_plan, planning_resonator, predict
from labrig.measure.sweep import SweepSettings
from labrig.measure.sweep_config import read_sweep
from labrig.measure.tracking import (
    BAND_OFFSET_SETTING,
    BANDWIDTH_SETTING,
    PROGRAMME_HELD_SETTING,
    TrackPlan,
    read_track_table,
)
from labrig.models import FullModel
from labrig.models.config_reader import ConfigReader
from labrig.session.records import Point, SessionStart, TrackUpdate
from labrig.session.store import Session, SessionFileError, open_session


class EndOfRecording(DaqFault):
    """The replay reached the end of the recorded samples."""


class ReplayDaq(DaqBase):
    """Recorded AI samples served block by block; `speed` 0 means as fast as read."""

    def __init__(self, session: Session, ai_volts: np.ndarray, speed: float = 0.0) -> None:
        super().__init__()
        self.session = session
        self._ai = ai_volts  # (3, n) in the configured AI order
        self.speed = speed
        self.position = 0
        self._t_start = 0.0
        self._pos_start = 0

    @property
    def length(self) -> int:
        return self._ai.shape[1]

    def seek(self, sample_index: int) -> None:
        """Continue playing from `sample_index` (clamped to the recording)."""
        self.position = int(np.clip(sample_index, 0, self.length))
        self._t_start, self._pos_start = time.monotonic(), self.position

    def _do_configure(self, config: DaqConfig) -> None:
        if len(config.ai) != self._ai.shape[0]:
            raise DaqFault(
                f"replay: the recording has {self._ai.shape[0]} AI channels, the "
                f"configuration {len(config.ai)}"
            )

    def _do_write(self, block: np.ndarray) -> None:
        pass  # the recording is what was played; see the module docstring

    def _do_start(self) -> None:
        self.seek(self.position)

    def _do_read(self, out: np.ndarray, timeout_s: float) -> int:
        n = out.shape[1]
        if self.position + n > self.length:
            raise EndOfRecording(
                f"end of recording {self.session.path.name} at sample "
                f"{self.position} of {self.length}"
            )
        if self.speed > 0:
            due = self._t_start + (self.position + n - self._pos_start) / (
                self.config.sample_rate_Hz * self.speed
            )  # type: ignore[union-attr]
            delay = due - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        out[:] = self._ai[:, self.position : self.position + n]
        self.position += n
        return n

    def _do_write_now(self, values: np.ndarray) -> None:
        pass  # nothing is connected to a recording

    def _do_read_now(self, config: DaqConfig) -> np.ndarray:
        """The recorded sample at the play position (a recording does not respond)."""
        if self.length == 0:
            raise DaqFault(f"replay: {self.session.path.name} holds no samples")
        return self._ai[:, min(max(self.position - 1, 0), self.length - 1)].copy()

    def _do_hold(self, seconds: float) -> None:
        pass  # a recording has no time to wait for

    def _do_stop(self) -> None:
        pass

    def _do_close(self) -> None:
        pass


def check_session(session: Session) -> None:
    """Everything a replay reads of a session, checked before anything is analysed, the
    same for a re-analysis and a re-run (`--rerun`): the stored bench and actuator, as
    their files are checked (a text that is not TOML, limits beyond the amplifier's: one
    line), the stored sweep settings, and every point's samples inside the recording. A
    session that stores no configuration (a file written by other code) is re-analysed from
    its samples alone; a re-run refuses it (`session_config`)."""
    if session.attrs.get("config", ""):
        session_config(session)
        if "\n[sweep]" in session.attrs["config"]:
            recorded_sweep(session)
    n = len(session.raw["displacement_m"])
    for i, p in enumerate(session.point_records()):
        if not 0 <= p.start_index < p.stop_index <= n:
            raise SessionFileError(
                f"{session.path}: point {i} at {p.frequency_Hz:g} Hz refers to samples "
                f"{p.start_index}..{p.stop_index}, outside the recording's 0..{n}"
            )


def session_config(session: Session) -> BenchConfig:
    """The bench configuration recorded with the session, as a replay backend."""
    text = session.attrs.get("config", "")
    bench_text = text.split("\n[sweep]", 1)[0].split("\n[track]", 1)[0]
    if not session.attrs.get("actuator"):
        raise SessionFileError(f"{session.path}: no actuator recorded; cannot replay")
    config = load_bench_text(
        bench_text,
        session.path,
        session.attrs["actuator"],
        session.attrs.get("plant_actuator") or None,
    )
    return replace(config, backend="replay")


def open_replay(path: str | Path, speed: float = 0.0) -> Bench:
    """A bench whose DAQ plays the session back (the GUI and `labrig replay` use it)."""
    session = open_session(path)
    config = session_config(session)
    amp, laser = config.amplifier, config.laser
    disp = session.raw["displacement_m"]
    laser_V = np.where(
        np.isfinite(disp), laser.volts_for_displacement(np.nan_to_num(disp)), laser.alarm_V + 0.3
    )
    by_role = {
        "laser": laser_V,
        "hv_monitor": amp.monitor_for_hv(session.raw["hv_monitor_V"]),
        "current_monitor": amp.monitor_for_current(session.raw["current_monitor_A"]),
    }
    ai = np.vstack([by_role[ch.name] for ch in config.daq.ai])
    daq = ReplayDaq(session, ai, speed)
    bench = Bench(config, daq, None)
    daq.configure(config.daq)
    return bench


def reanalyse(session: Session) -> list[Point]:
    """Each recorded point's lock-in, repeated over its recorded samples."""
    fs = session.sample_rate_Hz
    disp, hv = session.raw["displacement_m"], session.raw["hv_monitor_V"]
    command = session.raw["drive_V"]
    check_session(session)
    out = []
    for p in session.point_records():
        span = slice(p.start_index, p.stop_index)
        d, v, c = analyse_many(
            [disp[span], hv[span], command[span]], fs, p.frequency_Hz, p.start_index
        )
        out.append(
            replace(
                p,
                amplitude_m=d.amplitude,
                phase_rad=float(np.angle(d.fundamental / v.fundamental)),
                amplitude_2f_m=abs(d.second),
                amplitude_half_f_m=abs(d.half),
                stderr_m=transfer_stderr(d, v),
                ac_measured_V=v.amplitude if np.isfinite(p.ac_measured_V) else p.ac_measured_V,
                hv_lag_rad=hv_lag_rad(v, c) if np.isfinite(p.hv_lag_rad) else p.hv_lag_rad,
            )
        )
    return out


def replay_track(session: Session) -> list[TrackUpdate]:
    """Re-run a tracking session's loop offline on its recorded raw data; its /track rows.

    The plan is rebuilt from the recorded `[track]` table and stepped on the recorded
    blocks, with a drive generator stepped in the engine's order (the write-ahead, one block
    per read, zero and restore around a recorded pause), so it makes the same decisions;
    every regenerated drive block is checked against the recorded command (bit for bit, or
    within half the DAC step a format-2 file stores),
    which proves the replay is in step with the run. A run that ended early (abort, fault)
    is replayed up to the end of its recording: its rows are a prefix of the replay's.
    """
    if session.track is None:
        raise SessionFileError(f"{session.path}: not a tracking session (no /track table)")
    config = session_config(session)
    text = session.attrs.get("config", "")
    if "\n[track]" not in text:
        raise SessionFileError(f"{session.path}: no [track] settings recorded; cannot replay")
    doc = ConfigReader.parse(text[text.index("\n[track]") :], f"{session.path} [track]")
    rate = config.limits.dc_ramp_V_per_s
    settings, start, ahead = read_track_table(doc.table("track"), rate)
    doc.done()
    fs, n = session.sample_rate_Hz, config.daq.block_size
    params = config.actuator
    plan = TrackPlan(
        settings, start, FullModel(params), fs, n, rate, params.end_mass_kg, params.actuator_mass_kg
    )
    drive = DriveGenerator(fs, rate)
    queued = deque(drive.block(n) for _ in range(ahead + 1))
    raw = session.raw
    pauses = {round(t * fs): None for t, kind, _ in session.events if kind == "pause"}
    resumes = sorted(round(t * fs) for t, kind, _ in session.events if kind == "resume")
    # the settings changed during the run (a GUI's bandwidth, a refit between steps), each
    # at the block it was applied at
    changes: dict[int, list[tuple[str, float]]] = {}
    for t, kind, message in session.events:
        key, equals, value = message.partition("=")
        if kind == "setting" and equals and key in _TRACK_SETTINGS:
            changes.setdefault(round(t * fs), []).append((key, float(value)))
    rows: list[TrackUpdate] = []
    step = (session.raw_steps or {}).get("drive_V", 0.0)
    plan.begin(drive)
    k = 0
    paused_until: int | None = None
    keep = (0.0, 0.0, 0.0)
    while not plan.finished and (k + 1) * n <= len(raw["drive_V"]):
        span = slice(k * n, (k + 1) * n)
        queued.append(drive.block(n))
        commanded = queued.popleft()
        if not _same_command(commanded, raw["drive_V"][span], step):
            raise SessionFileError(
                f"{session.path}: replay out of step with the recording at sample {k * n}"
            )
        disp = raw["displacement_m"][span]
        block = Block(
            k * n, commanded, raw["hv_monitor_V"][span], raw["current_monitor_A"][span],
            disp, np.isfinite(disp),
        )
        k += 1
        if paused_until is not None:
            if block.stop_index >= paused_until:
                drive.set(*keep)
                plan.interrupted(drive)
                paused_until = None
            continue
        if block.stop_index in pauses:
            keep = (drive.dc_V, drive.ac_V, drive.freq_hz)
            drive.zero()
            paused_until = next((r for r in resumes if r >= block.stop_index), None)
            if paused_until is None:
                break
            if paused_until == block.stop_index:
                drive.set(*keep)
                plan.interrupted(drive)
                paused_until = None
            continue
        for key, value in changes.get(block.start_index, ()):
            _TRACK_SETTINGS[key](plan, value)
        try:
            records = plan.step(block, drive)
        except PlanStop as stop:
            rows += [r for r in stop.records if isinstance(r, TrackUpdate)]
            break
        rows += [r for r in records if isinstance(r, TrackUpdate)]
    return rows


#: How a recorded "setting" event is applied to the plan.
_TRACK_SETTINGS = {
    BANDWIDTH_SETTING: TrackPlan.set_bandwidth,
    BAND_OFFSET_SETTING: TrackPlan.set_band_offset,
    PROGRAMME_HELD_SETTING: lambda plan, value: plan.hold_programme(bool(value)),
}


def recorded_sweep(session: Session) -> SweepSettings:
    """The sweep settings stored with the session (its [sweep] table)."""
    text = session.attrs.get("config", "")
    if "\n[sweep]" not in text:
        raise SessionFileError(f"{session.path}: no [sweep] settings recorded; cannot re-run")
    doc = ConfigReader.parse(text[text.index("\n[sweep]") :], f"{session.path} [sweep]")
    return read_sweep(doc.table("sweep"), recorded=True)


def rerun(path: str | Path, speed: float = 0.0) -> list[Point]:
    """Re-run the recorded sweep through the engine on the replay backend; its points."""
    session = open_session(path)
    check_session(session)
    settings = recorded_sweep(session)
    bench = open_replay(path, speed)
    try:
        resonator = planning_resonator(settings, predict(bench, settings.dc_V, settings.ac_V))
        start = SessionStart("replay", bench.sample_rate_Hz, "", 0, 0.0)
        result = RunEngine(bench).run(make_plan(settings, resonator), start)
    finally:
        bench.close()
    return result.points


def _same_command(commanded: np.ndarray, recorded: np.ndarray, step: float) -> bool:
    """Whether a regenerated drive block is the recorded one: bit for bit in a float64
    file, within half the DAC's code step (the stored resolution) in a format-2 file."""
    if step <= 0:
        return bool(np.array_equal(commanded, recorded))
    return bool(np.all(np.abs(commanded - recorded) <= 0.5 * step * (1 + 1e-9)))
