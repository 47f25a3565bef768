"""The run controller alone (the views, no window): a sweep on the virtual bench from the
Sweep tab's settings, its records into the views, its outcome counted, Start refused while
it goes; the session file is the oracle."""

from __future__ import annotations

import pytest

from labrig.session.store import open_session
from tests.gui.conftest import SHORT


def _drain_until_done(qtbot, p) -> None:
    qtbot.waitUntil(lambda: (p.runs.drain(), p.runs.runs_finished == 1)[1], timeout=180_000)


def test_a_sweep_runs_into_the_views_and_is_counted(qtbot, parts) -> None:
    p = parts()
    p.controls.set_settings(SHORT)
    path = p.runs.start_sweep()
    assert path is not None and p.runs.busy and p.modes == ["sweep"]
    assert p.runs.refusal(None) == "a run is going: abort it first"
    assert p.runs.drive_now() is not None
    _drain_until_done(qtbot, p)
    session = open_session(path)  # the oracle: what the file recorded
    assert len(p.views.sweep.points) == len(session.points) == SHORT.points
    assert p.runs.run_reasons[0].startswith(session.attrs["exit_status"])
    assert p.controls.progress.value() == SHORT.points
    [measured] = p.drift.measured
    assert measured.source == "session" and measured.label == "#1"
    assert measured.resonance_Hz == pytest.approx(session.analysis["resonance_Hz"])
    assert p.runs.run_value is not None  # the value the finished run is compared with
    assert len(p.runs.point_zeta) == SHORT.points
    assert "sweep #1 ended" in p.messages.view.toPlainText()
    assert not p.runs.busy and p.runs.drive_now() is None and p.runs.time_left_s() is None


def test_an_abort_ends_the_run_as_aborted(qtbot, parts) -> None:
    p = parts()
    p.controls.set_settings(SHORT)
    path = p.runs.start_sweep()
    p.runs.abort()
    _drain_until_done(qtbot, p)
    assert open_session(path).attrs["exit_status"] == "aborted"
    assert p.runs.run_reasons[0].startswith("aborted")
    assert p.live.bench.daq.last_ao_V == 0.0


def test_without_a_bench_nothing_starts(parts) -> None:
    p = parts(live=False)
    assert p.runs.refusal(None) == "no bench is connected to this window"
    assert not p.runs.busy and not p.runs.tracking and p.runs.drive_now() is None
    p.runs.drain()  # nothing to drain, no error
