"""`labrig gui` before Qt: is there a display, is Qt installed, then the application.

Qt aborts the process when it finds no display ("could not connect to display"), which
is no way to tell a user what to do. This module (no Qt) checks first and says in one
line how to run it; a screenshot run needs no screen, so it goes offscreen by itself.
"""

from __future__ import annotations

import argparse
import ctypes
import importlib.util
import os
import sys
from pathlib import Path

from labrig.cli_support import EXIT_BAD_INPUT, EXIT_FAILED

HEADLESS_HINT = (
    "labrig gui: error: no display (DISPLAY is not set): run it on the bench PC's desktop, or "
    "headless as `QT_QPA_PLATFORM=offscreen labrig gui --sim --screenshot shot.png --run-for-s 5`"
)


#: The packages that hold every library Qt's X11 plugin loads (its ELF NEEDED list, read
#: from PySide6 6.12's libqxcb.so and libQt6XcbQpa.so.6), per distribution family.
X11_PACKAGES = {
    "Debian/Ubuntu": "sudo apt install libxcb-cursor0 libxcb-icccm4 libxcb-image0 "
    "libxcb-keysyms1 libxcb-randr0 libxcb-render-util0 libxcb-shape0 libxcb-xkb1 "
    "libxkbcommon-x11-0 libx11-xcb1 libegl1 libgl1 libfontconfig1 libdbus-1-3",
    "Fedora/RHEL": "sudo dnf install xcb-util-cursor xcb-util-wm xcb-util-image "
    "xcb-util-keysyms xcb-util-renderutil libxkbcommon-x11 mesa-libEGL mesa-libGL",
}


def xcb_plugin() -> Path | None:
    """Qt's X11 platform plugin inside the installed PySide6, without importing Qt."""
    spec = importlib.util.find_spec("PySide6")
    if spec is None or spec.origin is None:
        return None
    path = Path(spec.origin).parent / "Qt" / "plugins" / "platforms" / "libqxcb.so"
    return path if path.is_file() else None


def missing_x11_library(plugin: Path) -> str | None:
    """The first library the X11 plugin cannot load, or None when it loads.

    Qt aborts the whole process (exit 134) when its plugin does not load; the dynamic
    loader's own message names the missing file, so load the plugin first and read it.
    """
    try:
        ctypes.CDLL(str(plugin))
    except OSError as exc:
        return str(exc).split(":", 1)[0].strip() or str(exc)
    return None


def x11_libraries_hint(missing: str) -> str:
    """One line: which library is missing and how each distribution installs them all."""
    how = "; ".join(f"{family}: {cmd}" for family, cmd in X11_PACKAGES.items())
    return (f"labrig gui: error: Qt cannot open the X display: {missing} is not installed "
            f"(docs/install.md, 'Linux desktop'). {how}")


def display_problem(screenshot: bool) -> str | None:
    """None when Qt can open a window here; else the one line to print."""
    if os.environ.get("QT_QPA_PLATFORM"):
        return None
    if not sys.platform.startswith("linux"):
        return None  # Windows and macOS always have their native platform
    if os.environ.get("WAYLAND_DISPLAY"):
        return None
    if os.environ.get("DISPLAY"):
        plugin = xcb_plugin()
        missing = missing_x11_library(plugin) if plugin is not None else None
        if missing is None:
            return None
        if not screenshot:
            return x11_libraries_hint(missing)
    if screenshot:
        os.environ["QT_QPA_PLATFORM"] = "offscreen"  # nothing needs a screen
        return None
    return HEADLESS_HINT


def main(args: argparse.Namespace) -> int:
    if args.replay is not None and (args.config or args.sim):
        print("labrig gui: error: --replay FILE replaces --config/--sim", file=sys.stderr)
        return EXIT_BAD_INPUT
    if (args.run_for is None) != (args.screenshot is None):
        print("labrig gui: error: --screenshot and --run-for-s go together", file=sys.stderr)
        return EXIT_BAD_INPUT
    script, report = getattr(args, "script", None), getattr(args, "report", None)
    if (script is None) != (report is None):
        print("labrig gui: error: --script and --report go together", file=sys.stderr)
        return EXIT_BAD_INPUT
    if script is not None and args.screenshot is not None:
        print("labrig gui: error: --script replaces --screenshot (use a screenshot action "
              "and --screenshot-dir)", file=sys.stderr)
        return EXIT_BAD_INPUT
    if getattr(args, "screenshot_dir", None) is not None and script is None:
        print("labrig gui: error: --screenshot-dir goes with --script", file=sys.stderr)
        return EXIT_BAD_INPUT
    missing = [m for m in ("PySide6", "pyqtgraph") if importlib.util.find_spec(m) is None]
    if missing:
        print(
            f"labrig gui: {' and '.join(missing)} not installed: "
            "pip install PySide6-Essentials pyqtgraph",
            file=sys.stderr,
        )
        return EXIT_FAILED
    problem = display_problem(args.screenshot is not None or script is not None)
    if problem is not None:
        print(problem, file=sys.stderr)
        return EXIT_FAILED
    from labrig.gui.app import run_gui

    return run_gui(args)
