"""The GUI under a heavy stream: four channels at 250 kS/s each, drawn offscreen.

A feeder thread writes the four ring-buffer channels (drive, HV, current, displacement) in
10 ms blocks at real-time pace, as an acquisition thread would; the Qt thread runs the
window's frame work — the live trace (5 s, min/max per pixel) and the live spectrum (1 s
window, 250 000-point FFT) — and paints the views synchronously each frame.

- Redraw rate: frames per second with the frame timer at 0 ms (as fast as it goes).
  Target: >= 30 frames/s.
- Sample-to-screen latency: with the GUI's 30 Hz timer, the time from the newest sample's
  arrival in the ring buffer to the end of the paint that shows it (the 95th percentile
  over the run; the oldest sample of a block is one block, 10 ms, older). Target: < 100 ms.
"""

from __future__ import annotations

import os
import threading
import time

import numpy as np

from labrig.benchmarking import BenchResult

_FS = 250_000.0
_BLOCK = 2_500  # 10 ms
_SECONDS = 3.0


def _stream_and_draw(frame_ms: int) -> tuple[int, list[float], float]:
    """Frames drawn, latencies (s) and wall time for `_SECONDS` of streaming."""
    os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
    from PySide6.QtCore import QEventLoop, QTimer
    from PySide6.QtWidgets import QHBoxLayout, QWidget

    from labrig.gui.app import application
    from labrig.gui.ring_buffer import RingBuffer
    from labrig.gui.spectrum_view import SpectrumView
    from labrig.gui.trace_view import TraceView
    from labrig.gui.worker import BUFFER_S, CHANNELS

    application()
    buffer = RingBuffer(CHANNELS, round(BUFFER_S * _FS))
    host = QWidget()
    trace, spectrum = TraceView(_FS), SpectrumView(_FS, max_freq_Hz=800.0)
    layout = QHBoxLayout(host)
    layout.addWidget(spectrum)
    layout.addWidget(trace)
    host.resize(1600, 500)
    host.show()

    t = np.arange(_BLOCK) / _FS
    stop = threading.Event()

    def feed() -> None:
        start = time.monotonic()
        index = 0
        rng = np.random.default_rng(0)
        while not stop.is_set():
            due = start + (index + _BLOCK) / _FS
            delay = due - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            phase = 2 * np.pi * 242.0 * (t + index / _FS)
            disp = 1e-3 + 2e-4 * np.sin(phase) + 1e-7 * rng.standard_normal(_BLOCK)
            hv = 2000.0 + 200.0 * np.sin(phase)
            buffer.write((hv, hv, 1e-3 * np.cos(phase), disp), index)
            index += _BLOCK

    latencies: list[float] = []
    frames = 0

    def frame() -> None:
        nonlocal frames
        arrived = buffer.written_at
        newest = buffer.end_index
        trace.update_from(buffer)
        spectrum.update_from(buffer)
        host.repaint()  # synchronous paint of every view
        frames += 1
        if newest and arrived:
            latencies.append(time.monotonic() - arrived)

    feeder = threading.Thread(target=feed, daemon=True)
    feeder.start()
    while buffer.end_index < _FS:  # one spectrum window of data first
        time.sleep(0.01)
    timer = QTimer()
    timer.setInterval(frame_ms)
    timer.timeout.connect(frame)
    loop = QEventLoop()
    QTimer.singleShot(round(_SECONDS * 1000), loop.quit)
    t0 = time.monotonic()
    timer.start()
    loop.exec()
    wall = time.monotonic() - t0
    timer.stop()
    stop.set()
    feeder.join()
    host.close()
    return frames, latencies, wall


def bench_gui_redraw_rate() -> BenchResult:
    frames, _, wall = _stream_and_draw(frame_ms=0)
    rate = frames / wall
    return BenchResult(
        "GUI redraw rate, 4 ch × 250 kS/s streaming (trace + spectrum)",
        rate,
        "frames/s",
        ">= 30 frames/s",
        rate >= 30.0,
    )


def bench_gui_latency() -> list[BenchResult]:
    frames, latencies, wall = _stream_and_draw(frame_ms=33)
    lat = np.array(latencies)
    p95 = float(np.percentile(lat, 95)) * 1e3
    median = float(np.median(lat)) * 1e3
    return [
        BenchResult(
            "GUI sample-to-screen latency at the 30 Hz timer (95th percentile)",
            p95,
            "ms",
            "< 100 ms",
            p95 < 100.0,
        ),
        BenchResult("GUI sample-to-screen latency (median)", median, "ms"),
        BenchResult("GUI frame rate at the 30 Hz timer", frames / wall, "frames/s"),
    ]
