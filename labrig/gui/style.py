"""Colours, pens and pyqtgraph options shared by the views (one look, legible on paper)."""

from __future__ import annotations

import pyqtgraph as pg
from PySide6.QtCore import Qt

MEASURED = "#1f4e9c"  # measured data: dark blue
HV = "#b35900"  # high voltage: dark orange
DRIVE = "#7a7a7a"  # the commanded drive: grey
MODEL = "#c0001a"  # the model: red
FIT = "#137333"  # the fit: green
LOADED = "#6a3d9a"  # points from loaded sessions: purple
MARKER = "#444444"

HV_ON_STYLE = (
    "background:#c0001a; color:white; font-weight:bold; font-size:15pt; "
    "padding:6px 14px; border-radius:4px;"
)
HV_OFF_STYLE = (
    "background:#dfe6dc; color:#2d5a27; font-weight:bold; font-size:15pt; "
    "padding:6px 14px; border-radius:4px;"
)
ESTOP_STYLE = (
    "QPushButton { background:#d0021b; color:white; font-weight:bold; font-size:17pt; "
    "padding:10px 24px; border:3px solid #7a0010; border-radius:6px; }"
    "QPushButton:pressed { background:#7a0010; }"
)
ERROR_STYLE = "background:#fde7e9; color:#7a0010; padding:4px 8px; font-weight:bold;"


def configure_pyqtgraph() -> None:
    """White background, black text, no antialiasing (one-pixel pens draw fastest)."""
    pg.setConfigOptions(background="w", foreground="k", antialias=False)


def pen(colour: str, width: float = 1.0, dashed: bool = False) -> pg.QtGui.QPen:
    p = pg.mkPen(colour, width=width)
    if dashed:
        p.setStyle(Qt.PenStyle.DashLine)
    p.setCosmetic(True)
    return p


def title(plot: pg.PlotItem, text: str) -> None:
    plot.setTitle(f"<span style='font-size:11pt; font-weight:bold'>{text}</span>")
