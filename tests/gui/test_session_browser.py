"""The session browser's memory follows the rows it shows, however long the folder grows."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from PySide6.QtCore import Qt

from labrig.gui import session_browser
from labrig.gui.app import application
from labrig.gui.session_browser import SessionBrowser
from labrig.session.records import Point
from labrig.session.store import SessionWriter


def _session(path: Path, freqs: tuple[float, ...]) -> Path:
    w = SessionWriter(path, backend="sim", config_text="", sample_rate_Hz=1000.0)
    w.append_raw(np.ones(100), np.full(100, 2000.0), np.zeros(100), np.zeros(100))
    for i, f in enumerate(freqs):
        w.append_point(Point(f, 2000, 150, 1e-5 * (i + 1), -1.0, 0, 0, 1e-8, 0.1, 0.2, i, i + 1))
    w.close("success", "", {"fit_status": "ok", "resonance_Hz": 241.5})
    return path


def test_the_read_cache_holds_only_the_rows_shown(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    application()
    monkeypatch.setattr(session_browser, "MAX_ROWS", 2)
    browser = SessionBrowser()
    for k in range(4):
        path = tmp_path / f"s{k}.h5"
        path.write_bytes(b"not an HDF5 file")  # unreadable: cached as its one-line reason
        os.utime(path, (1_000_000 + k, 1_000_000 + k))
    browser.set_folder(tmp_path)
    assert len(browser.skipped) == 2 and "s3.h5" in browser.skipped[0]
    assert sorted(p.name for p in browser._cache) == ["s2.h5", "s3.h5"]  # the newest two
    newest = tmp_path / "s4.h5"
    newest.write_bytes(b"still not HDF5")
    os.utime(newest, (1_000_010, 1_000_010))
    browser.refresh()
    assert sorted(p.name for p in browser._cache) == ["s3.h5", "s4.h5"]


def test_a_tick_reads_the_points_from_the_file_and_an_untick_lets_them_go(
    tmp_path: Path,
) -> None:
    """The rows carry the table's cells only; a session's points are read (from its file, the
    oracle) when its box is ticked as a click does, through the model, and dropped again."""
    application()
    a = _session(tmp_path / "a.h5", (230.0, 240.0, 250.0))
    _session(tmp_path / "b.h5", (231.0, 241.0))
    browser = SessionBrowser()
    browser.set_folder(tmp_path)
    assert {r.path.name: r.points for r in browser.rows} == {"a.h5": 3, "b.h5": 2}
    row = [r.path for r in browser.rows].index(a)
    emitted: list[int] = []
    browser.overlays_changed.connect(lambda: emitted.append(1))
    index = browser.model.index(row, 0)
    assert browser.model.setData(index, Qt.CheckState.Checked.value, Qt.ItemDataRole.CheckStateRole)
    assert emitted and browser.overlay_paths() == [a]
    assert browser.model.data(index, Qt.ItemDataRole.CheckStateRole) == Qt.CheckState.Checked
    assert [p.frequency_Hz for p in browser.overlays()["a.h5"]] == [230.0, 240.0, 250.0]
    browser.refresh()  # a refresh keeps the tick
    assert browser.overlay_paths() == [a]
    browser.set_overlay(a, False)
    assert browser.overlays() == {} and browser._points == {}
