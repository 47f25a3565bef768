"""The Sweep tab's defaults on the shipped virtual bench: the first sweep a newcomer
starts ends without a false alarm. The oracle is the session file: its exit status, its
fit's verdict and its warning events (the same the window lists)."""

from __future__ import annotations

from labrig.gui.controls import ADAPTIVE_NOTE, DEFAULTS
from labrig.session.store import open_session


def test_the_default_sweep_ends_without_a_warning(qtbot, make_window) -> None:
    window = make_window(speed=None)
    assert window.controls.settings() == DEFAULTS  # nothing kept from another start
    assert DEFAULTS.mode == "adaptive"
    assert ADAPTIVE_NOTE.split(":")[0] in window.controls.estimate.text()  # points: said
    window.start_sweep()
    qtbot.waitUntil(lambda: window.runs_finished == 1, timeout=300_000)
    session = open_session(window.live.path)
    warnings = [m for _, kind, m in session.events if kind in ("warning", "fault")]
    assert session.attrs["exit_status"] == "success"
    assert session.analysis["fit_status"] == "ok", session.analysis.get("fit_note")
    assert warnings == []
    assert "warning" not in window.log_view.toPlainText()
