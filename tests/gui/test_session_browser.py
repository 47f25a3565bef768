"""The session browser's memory follows the rows it shows, however long the folder grows."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from labrig.gui import session_browser
from labrig.gui.app import application
from labrig.gui.session_browser import SessionBrowser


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
