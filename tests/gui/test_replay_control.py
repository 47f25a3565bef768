"""The replay controller alone (the views, no window): a recorded sweep played back shows
its recorded points as the position passes them, the recorded model value, and a seek back
takes the points away; the session file is the oracle."""

from __future__ import annotations

import numpy as np
import pytest

from labrig.gui.worker import ReplayRunner
from labrig.session.store import open_session
from tests.gui.conftest import SHORT


def _record(qtbot, parts):
    p = parts()
    p.controls.set_settings(SHORT)
    path = p.runs.start_sweep()
    qtbot.waitUntil(lambda: (p.runs.drain(), p.runs.runs_finished == 1)[1], timeout=180_000)
    return path


def test_a_replay_shows_the_recorded_points_and_value_and_seeks_back(qtbot, parts) -> None:
    path = _record(qtbot, parts)
    recorded = open_session(path)
    p = parts(live=False)
    p.replays.show(ReplayRunner(path, speed=20.0))
    assert p.modes == ["sweep"] and p.replays.bar.isVisible()
    qtbot.waitUntil(
        lambda: (p.replays.tick(), len(p.views.sweep.points) == len(recorded.points))[1],
        timeout=120_000,
    )
    x = [pt.frequency_Hz for pt in p.views.sweep.points]
    np.testing.assert_allclose(np.sort(x), np.sort(recorded.points["frequency_Hz"]))
    value = p.replays.model_value()
    assert value is not None
    assert value.frequency_Hz == pytest.approx(recorded.analysis["model_resonance_Hz"])
    name, _playing, left_s, shown = p.replays.status()
    assert name == path.name and left_s >= 0
    assert shown == f"{len(recorded.points)} of {len(recorded.points)} points"
    p.replays.runner.pause()
    p.replays.seek(0)
    assert p.views.sweep.points == []
    p.replays.close()
    assert p.replays.runner is None and not p.replays.bar.isVisible()
    assert "replay is closed" in p.views.sweep.source_label.text()


def test_a_replay_is_refused_while_a_run_goes(qtbot, parts, tmp_path) -> None:
    p = parts()
    p.controls.set_settings(SHORT)
    p.runs.start_sweep()
    p.replays.open(tmp_path / "any.h5")
    assert p.replays.runner is None
    assert "stop it before replaying" in p.messages.error_label.text()
