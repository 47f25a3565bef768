"""`labrig gui` before Qt: is there a display, is Qt installed, then the application.

Qt aborts the process when it finds no display ("could not connect to display"), which
is no way to tell a user what to do. This module (no Qt) checks first and says in one
line how to run it; a screenshot run needs no screen, so it goes offscreen by itself.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import sys

from labrig.cli_support import EXIT_BAD_INPUT, EXIT_FAILED

HEADLESS_HINT = (
    "labrig gui: no display (DISPLAY is not set): run it on the bench PC's desktop, or "
    "headless as `QT_QPA_PLATFORM=offscreen labrig gui --sim --screenshot shot.png --run-for-s 5`"
)


def display_problem(screenshot: bool) -> str | None:
    """None when Qt can open a window here; else the one line to print."""
    if os.environ.get("QT_QPA_PLATFORM"):
        return None
    if not sys.platform.startswith("linux"):
        return None  # Windows and macOS always have their native platform
    if os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"):
        return None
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
