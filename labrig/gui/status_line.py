"""The top bar's HV indicator and status line, and the Status box of the controls.

What the bench is doing, in words, from what the worker and the measured samples say:
`run_state` (one or two words, the script report's `run_state`), `status_head` (the
sentence that starts the status line), `hv_indicator` (the measured HV badge). `StatusLine`
owns the widgets and writes them once a frame; the functions are pure, tested alone.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from PySide6.QtWidgets import QLabel

from .controls import ControlPanel, format_duration
from .style import (
    HV_FALLING_STYLE,
    HV_OFF_STYLE,
    HV_ON_STYLE,
    HV_UNKNOWN_STYLE,
    OK_TEXT_STYLE,
    PROBLEM_TEXT_STYLE,
    WARNING_TEXT_STYLE,
)
from .worker import HV_MEASURED_OFF_V, LiveRunner

#: Samples older than this are not "measured now" (the HV indicator says so).
FRESH_S = 0.6
#: The output write-ahead left, as a share of the whole, below which the status warns.
MARGIN_WARN = 0.5
#: Seconds of the newest samples the HV indicator reads: the HV *now* (a few cycles of any
#: drive the bench applies, ≥ 50 Hz), not the peak of a past ramp.
HV_WINDOW_S = 0.02
@dataclass(frozen=True)
class HvReading:
    """The HV monitor now: the largest |HV| over the newest `HV_WINDOW_S`, and whether it
    is falling (a ramp down, a pause, an abort, an emergency stop in progress)."""

    now_V: float
    falling: bool


def hv_reading(live: LiveRunner | None) -> HvReading | None:
    """The measured HV now; None when no fresh samples arrive."""
    if live is None:
        return None
    buffer = live.buffer
    if time.monotonic() - buffer.written_at > FRESH_S:
        return None
    n = max(2, round(HV_WINDOW_S * live.bench.sample_rate_Hz))
    buf = np.zeros((2, n))
    _, count = buffer.latest(buf, (buffer.row("hv_V"), buffer.row("drive_V")))
    if count == 0:
        return None
    hv, cmd = buf[0, n - count :], buf[1, n - count :]
    now = float(np.abs(hv).max())
    # falling: the worker sees the drive's block means ramp down (a DC ramp, apart from
    # the AC), an abort ramps it down, or HV is still measured with about 0 V commanded
    # (the amplifier's output decaying after a stop)
    commanded_off = float(np.abs(cmd).max()) < HV_MEASURED_OFF_V
    falling = live.drive_trend < 0 or live.abort_requested or commanded_off
    return HvReading(now, bool(falling and now >= HV_MEASURED_OFF_V))


def measured_hv_V(live: LiveRunner | None) -> float | None:
    """The HV monitor's largest |reading| over the newest `HV_WINDOW_S` (None: not
    measured)."""
    reading = hv_reading(live)
    return None if reading is None else reading.now_V


def run_state(live: LiveRunner, closing: bool, latched: bool, hv: float | None) -> str:
    """What the live bench is doing, in one or two words."""
    if closing:
        return "closing"
    if latched:
        return "emergency stop"
    if not live.busy:
        return "idle"
    if live.engine is None:
        return "starting"
    if live.state == "paused":
        return "paused" if hv is not None and hv < HV_MEASURED_OFF_V else "pausing"
    if live.abort_requested or live.drive_trend < 0:
        return "ramping down"
    if live.drive_trend > 0:
        return "ramping up"
    return "measuring"


def status_head(
    state: str,
    *,
    tracking: bool,
    drive: tuple[float, float, float | None],
    lock_word: str,
    abort_requested: bool,
    monitoring: bool,
) -> str:
    """The status line's first sentence for `state` (a `run_state`)."""
    dc, ac, freq = drive
    if state in ("measuring", "ramping up"):
        applied = f"{dc:.0f} V DC + {ac:.0f} V AC" + (f" at {freq:.2f} Hz" if freq else "")
        doing = "Tracking" if tracking else "Measuring"
        head = (doing if state == "measuring" else "Ramping up") + f" · {applied}"
        return head + (f" · loop {lock_word}" if tracking else "")
    if state == "ramping down":
        return "Ramping down to 0 V" + (" (abort requested)" if abort_requested else "")
    if state == "pausing":
        return "Pausing: ramping down to 0 V"
    if state == "paused":
        again = "re-acquires the lock" if tracking else "repeats the point"
        return f"Paused at 0 V · Resume {again}"
    if state == "starting":
        return "Starting the tracking run" if tracking else "Starting the sweep"
    if state == "emergency stop":
        return "EMERGENCY STOP · output at 0 V · acknowledge before the next run"
    if state == "closing":
        return "Closing: ramping the output to 0 V, then closing the file"
    return "Idle · output at 0 V" if monitoring else "Idle"


def hv_indicator(reading: HvReading | None, why_not: str) -> tuple[str, str, str]:
    """The HV badge's (text, tooltip, style): HV ON, HV ramping down, HV off, or not
    measured."""
    if reading is None:
        return "HV not measured", why_not, HV_UNKNOWN_STYLE
    hv = reading.now_V
    tip = f"the HV monitor's largest reading over the newest {HV_WINDOW_S * 1e3:.0f} ms"
    if hv >= HV_MEASURED_OFF_V and reading.falling:
        return f"HV ramping down · {kv(hv)}", tip + "; falling", HV_FALLING_STYLE
    if hv >= HV_MEASURED_OFF_V:
        return f"HV ON · {kv(hv)} measured", tip, HV_ON_STYLE
    return f"HV off · {hv:.0f} V measured", tip, HV_OFF_STYLE


def kv(volts: float) -> str:
    return f"{volts / 1e3:.2f} kV" if volts >= 1000 else f"{volts:.0f} V"


def margin_text(live: LiveRunner) -> tuple[str, str]:
    """The output write-ahead line of the Status box: (text, style)."""
    if not live.paced:
        return "virtual clock: no real-time margin needed", ""
    total = live.write_ahead_wall_s  # margin_s is wall-clock time
    now_ms, worst_ms = live.margin_s * 1e3, live.min_margin_s * 1e3
    dropped = live.buffer.gaps
    text = (
        f"{now_ms:.0f} ms left of {total * 1e3:.0f} ms (least this run {worst_ms:.0f} ms)"
        + (f" · {dropped} samples dropped" if dropped else "")
    )
    if live.min_margin_s < MARGIN_WARN * total:
        style = PROBLEM_TEXT_STYLE if live.min_margin_s < 0.25 * total else WARNING_TEXT_STYLE
        return text + " — the acquisition is falling behind: at 0 ms the output underruns", style
    return text + " · OK", OK_TEXT_STYLE


class StatusLine:
    """The top bar's HV badge and status line; the Status box's state, time left, margin."""

    def __init__(self, controls: ControlPanel) -> None:
        self.controls = controls
        self.hv_label = QLabel("HV not measured")
        self.hv_label.setStyleSheet(HV_UNKNOWN_STYLE)
        self.line = QLabel()
        self.line.setStyleSheet("font-size:11pt;")
        self.line.setWordWrap(True)

    def show_hv(self, reading: HvReading | None, why_not: str) -> None:
        text, tip, style = hv_indicator(reading, why_not)
        self.hv_label.setText(text)
        self.hv_label.setToolTip(tip)
        self.hv_label.setStyleSheet(style)

    def show_replay(self, name: str, playing: bool, left_s: float, shown: str) -> None:
        c = self.controls
        c.state_label.setText("replay " + ("playing" if playing else "paused"))
        c.time_left_label.setText(format_duration(left_s))
        c.margin_label.setText("replay (no acquisition)")
        self.hv_label.setText("REPLAY · no bench")
        self.hv_label.setStyleSheet(HV_UNKNOWN_STYLE)
        self.line.setText(f"Replay {name}: {shown}")

    def show_live(
        self,
        live: LiveRunner,
        state: str,
        *,
        tracking: bool,
        drive: tuple[float, float, float | None],
        lock_word: str,
        left_s: float | None,
    ) -> None:
        """The Status box and the status line for the live bench."""
        c = self.controls
        busy = live.busy
        engine = live.engine
        request = engine.current if engine is not None and busy else None
        text = state
        if request is not None:
            done = engine.progress[0] if engine is not None else 0
            text += f": point {done + 1} at {request.freq_hz:.2f} Hz ({request.reason})"
        if tracking and drive[2] is not None:
            text += f": tracking, drive at {drive[2]:.2f} Hz, loop {lock_word}"
        c.state_label.setText(text)
        if left_s is not None:
            c.time_left_label.setText(f"≈ {format_duration(left_s)}")
        else:
            c.time_left_label.setText("–")
            if live.path is None:
                c.file_label.setText(f"into {live.recordings_dir}")
        margin, style = margin_text(live)
        c.margin_label.setText(margin)
        c.margin_label.setStyleSheet(style)
        head = status_head(
            state,
            tracking=tracking,
            drive=drive,
            lock_word=lock_word,
            abort_requested=live.abort_requested,
            monitoring=live.monitoring,
        )
        self.line.setText(head)

    def show_closing(self) -> None:
        self.line.setText("Closing: ramping the output to 0 V, then closing the file")
