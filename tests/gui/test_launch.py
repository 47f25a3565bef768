"""`labrig gui` before Qt: a missing display or missing X libraries is one line, not an abort.

Qt aborts the process (exit 134) when its X11 plugin cannot load; the launcher loads the
plugin first and names what is missing. The oracle for "what is missing" is `ldd`, the
system's own account of the plugin's libraries, and for "which libraries the plugin needs"
its ELF NEEDED list as `objdump` reads it.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from labrig.gui import launch

ROOT = Path(__file__).resolve().parents[2]
linux_only = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="X11 is Linux's")

#: Debian's package for each library Qt's X11 plugin needs (Debian's naming: the library's
#: name and its soname version), so the docs' and the hint's apt line can be checked.
DEBIAN_PACKAGE = {
    "libxcb-cursor.so.0": "libxcb-cursor0", "libxcb-icccm.so.4": "libxcb-icccm4",
    "libxcb-image.so.0": "libxcb-image0", "libxcb-keysyms.so.1": "libxcb-keysyms1",
    "libxcb-randr.so.0": "libxcb-randr0", "libxcb-render-util.so.0": "libxcb-render-util0",
    "libxcb-shape.so.0": "libxcb-shape0", "libxcb-xkb.so.1": "libxcb-xkb1",
    "libxkbcommon-x11.so.0": "libxkbcommon-x11-0", "libGL.so.1": "libgl1",
    "libEGL.so.1": "libegl1", "libfontconfig.so.1": "libfontconfig1",
    "libX11-xcb.so.1": "libx11-xcb1",
}


def _needed(library: Path) -> set[str]:
    out = subprocess.run(["objdump", "-p", str(library)], capture_output=True, text=True,
                         check=True).stdout
    return set(re.findall(r"NEEDED\s+(\S+)", out))


def test_no_display_is_one_line_naming_the_offscreen_way(monkeypatch: pytest.MonkeyPatch) -> None:
    """Guards the headless abort: without DISPLAY the line says how to run offscreen."""
    monkeypatch.setattr(sys, "platform", "linux")
    for name in ("QT_QPA_PLATFORM", "DISPLAY", "WAYLAND_DISPLAY"):
        monkeypatch.delenv(name, raising=False)
    line = launch.display_problem(screenshot=False)
    assert line is not None and line.startswith("labrig gui: error: no display")
    assert "QT_QPA_PLATFORM=offscreen" in line and "\n" not in line


@linux_only
def test_the_missing_library_is_the_one_the_system_loader_reports() -> None:
    """The launcher names the first library `ldd` reports "not found" (None when none is)."""
    plugin = launch.xcb_plugin()
    if plugin is None or shutil.which("ldd") is None:
        pytest.skip("no PySide6 X11 plugin or no ldd here")
    ldd = subprocess.run(["ldd", str(plugin)], capture_output=True, text=True).stdout
    not_found = re.findall(r"^\s*(\S+) => not found", ldd, flags=re.MULTILINE)
    missing = launch.missing_x11_library(plugin)
    if not_found:
        assert missing in not_found
    else:
        assert missing is None


@linux_only
def test_missing_x11_libraries_refuse_with_the_install_line(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """With DISPLAY set and a library missing, one line names it and the apt/dnf commands;
    a screenshot run needs no screen and goes offscreen instead."""
    monkeypatch.setattr(sys, "platform", "linux")
    monkeypatch.delenv("QT_QPA_PLATFORM", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setenv("DISPLAY", ":0")
    monkeypatch.setattr(launch, "xcb_plugin", lambda: Path("/nonexistent/libqxcb.so"))
    monkeypatch.setattr(launch, "missing_x11_library", lambda plugin: "libxcb-cursor.so.0")
    line = launch.display_problem(screenshot=False)
    assert line is not None and "\n" not in line
    assert line.startswith("labrig gui: error:") and "libxcb-cursor.so.0" in line
    assert "sudo apt install" in line and "sudo dnf install" in line
    assert launch.display_problem(screenshot=True) is None
    assert launch.os.environ["QT_QPA_PLATFORM"] == "offscreen"


@linux_only
def test_the_install_lines_name_a_package_for_every_x11_library_qt_needs() -> None:
    """Every X/GL library the installed plugin (and Qt's xcb layer) links is in the apt line
    of the launcher's hint and of docs/install.md: the lists cannot drift from the wheel."""
    plugin = launch.xcb_plugin()
    if plugin is None or shutil.which("objdump") is None:
        pytest.skip("no PySide6 X11 plugin or no objdump here")
    qpa = plugin.parents[2] / "lib" / "libQt6XcbQpa.so.6"
    needed = _needed(plugin) | (_needed(qpa) if qpa.is_file() else set())
    wanted = {DEBIAN_PACKAGE[s] for s in needed if s in DEBIAN_PACKAGE}
    assert {"libxcb-cursor0", "libxcb-icccm4", "libgl1"} <= wanted  # the table still matches
    apt = set(launch.X11_PACKAGES["Debian/Ubuntu"].split())
    assert wanted <= apt, sorted(wanted - apt)
    install = (ROOT / "docs" / "install.md").read_text(encoding="utf-8")
    assert all(package in install for package in wanted), sorted(
        p for p in wanted if p not in install)
