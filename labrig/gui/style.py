"""Colours, pens and pyqtgraph options shared by the views: legible on light and dark desktops.

The plots follow the desktop: `configure_pyqtgraph()` reads the application palette (a
dark window colour means a dark desktop) and picks the light or the dark set; the user can
force either (View → Plot colours). Data colours are the Okabe–Ito set (distinguishable
with the common colour-vision deficiencies), in the shade that keeps contrast on the
chosen background. Badges (HV, E-stop, problems) are white on a saturated colour, which
reads the same on either desktop. Views read `C` when they are built, so `configure` runs
before the window is made.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import pyqtgraph as pg
from PySide6.QtCore import Qt
from PySide6.QtWidgets import QLabel


@dataclass
class Colours:
    background: str
    foreground: str
    measured: str  # measured data
    hv: str  # the high voltage (monitor)
    drive: str  # the commanded drive
    model: str  # the model
    fit: str  # the fit
    loaded: str  # points from loaded sessions
    failed: str  # runs that did not end in success
    paper: str  # the paper's published values
    marker: str  # drive-frequency markers


LIGHT = Colours(
    background="#ffffff",
    foreground="#202020",
    measured="#0072b2",
    hv="#d55e00",
    drive="#7a7a7a",
    model="#c0001a",
    fit="#007a55",
    loaded="#8b3a76",
    failed="#8a8a8a",
    paper="#b07800",
    marker="#404040",
)
DARK = Colours(
    background="#1c1c1e",
    foreground="#e6e6e6",
    measured="#56b4e9",
    hv="#e69f00",
    drive="#a0a0a0",
    model="#ff6b6b",
    fit="#3ddc97",
    loaded="#d98cc4",
    failed="#9a9a9a",
    paper="#f0e442",
    marker="#c8c8c8",
)
#: The colours in use (set by `configure_pyqtgraph`).
C = Colours(**{f.name: getattr(LIGHT, f.name) for f in fields(Colours)})

HV_ON_STYLE = (
    "background:#c0001a; color:white; font-weight:bold; font-size:13pt; "
    "padding:6px 14px; border-radius:4px;"
)
HV_OFF_STYLE = (
    "background:#1e7b34; color:white; font-weight:bold; font-size:13pt; "
    "padding:6px 14px; border-radius:4px;"
)
HV_FALLING_STYLE = (  # still on, on its way to 0 V
    "background:#d55e00; color:white; font-weight:bold; font-size:13pt; "
    "padding:6px 14px; border-radius:4px;"
)
HV_UNKNOWN_STYLE = (
    "background:#b36b00; color:white; font-weight:bold; font-size:13pt; "
    "padding:6px 14px; border-radius:4px;"
)
#: The tracking loop's lock indicator, by state (labrig.gui.lock_state).
_BADGE = "color:white; font-weight:bold; font-size:13pt; padding:4px 12px; border-radius:4px;"
LOCK_STYLES = {
    "locked": f"background:#1e7b34; {_BADGE}",
    "acquiring": f"background:#b36b00; {_BADGE}",
    "lost": f"background:#c0001a; {_BADGE}",
    "paused": f"background:#5a5a5a; {_BADGE}",
    "ended": f"background:#5a5a5a; {_BADGE}",
    "off": f"background:#8a8a8a; {_BADGE}",
}
ESTOP_STYLE = (
    "QPushButton { background:#d0021b; color:white; font-weight:bold; font-size:13pt; "
    "padding:6px 12px; border:3px solid #7a0010; border-radius:6px; }"
    "QPushButton:pressed { background:#7a0010; }"
)
ERROR_STYLE = "background:#b00020; color:white; padding:4px 8px; font-weight:bold;"
LATCH_STYLE = (
    "background:#d0021b; color:white; font-size:9.5pt; font-weight:bold; padding:1px 6px; "
    "border:4px solid #ffd400; border-radius:6px;"
)
WARNING_TEXT_STYLE = "color:#c77800; font-weight:bold;"
PROBLEM_TEXT_STYLE = "color:#e0303a; font-weight:bold;"
INVALID_FIELD_STYLE = "QLineEdit { border:2px solid #e0303a; }"
OK_TEXT_STYLE = "color:#1e8c3a; font-weight:bold;"


def desktop_is_dark() -> bool:
    """True when the application's window colour is dark (a dark desktop theme)."""
    from PySide6.QtGui import QPalette
    from PySide6.QtWidgets import QApplication

    app = QApplication.instance()
    if app is None:
        return False
    window = app.palette().color(QPalette.ColorRole.Window)  # type: ignore[attr-defined]
    return window.lightness() < 128


def configure_pyqtgraph(dark: bool | None = None) -> bool:
    """Pick the light or dark plot colours (None: follow the desktop); no antialiasing
    (one-pixel pens draw fastest). Returns whether the dark set was chosen."""
    if dark is None:
        dark = desktop_is_dark()
    chosen = DARK if dark else LIGHT
    for f in fields(Colours):
        setattr(C, f.name, getattr(chosen, f.name))
    pg.setConfigOptions(background=C.background, foreground=C.foreground, antialias=False)
    return dark


def pen(
    colour: str, width: float = 1.0, dashed: bool = False, dotted: bool = False
) -> pg.QtGui.QPen:
    p = pg.mkPen(colour, width=width)
    if dashed:
        p.setStyle(Qt.PenStyle.DashLine)
    elif dotted:
        p.setStyle(Qt.PenStyle.DotLine)
    p.setCosmetic(True)
    return p


def symbols(fill: str | None, outline: pg.QtGui.QPen | None = None) -> dict[str, object]:
    """A scatter's symbol fill and outline as Qt objects made once, for `plot(**...)`.

    pyqtgraph's symbol atlas keys each rendered symbol on the identity of its pen and brush
    objects. Given a colour string (or None), every `setData` makes a new QPen/QBrush, so the
    atlas gains an entry (and pixels) per redraw, and the window's memory grew with every
    sweep (the GUI soak, docs/investigations/2026-12-17-gui-soak.md). The same objects every
    time keep one entry per style."""
    outline = outline if outline is not None else pg.mkPen(None)
    return {"symbolBrush": pg.mkBrush(fill), "symbolPen": outline}  # mkBrush(None): no fill


def history_pen() -> pg.QtGui.QPen:
    """The model along a tracking run's voltage history (the track view and Fig. 3 alike):
    the model's colour, dash-dotted, apart from Fig. 3's relaxed (dashed) and present-state
    (solid) curves."""
    p = pen(C.model, 2.5)
    p.setStyle(Qt.PenStyle.DashDotLine)
    return p


def title(plot: pg.PlotItem, text: str) -> None:
    plot.setTitle(f"<span style='font-size:9pt; font-weight:bold'>{text}</span>")


#: Axis labels: short, with their unit, small enough for a plot on a 768-pixel screen.
AXIS_LABEL_STYLE = {"font-size": "8pt"}


def axis_label(plot: pg.PlotItem, side: str, text: str) -> None:
    """A short axis label with its unit ("f_r (Hz)"), in the small axis font."""
    plot.setLabel(side, text, **AXIS_LABEL_STYLE)
    plot.getAxis(side).label.document().setDocumentMargin(0)  # no 4-px frame around it


def shared_x(upper: pg.PlotItem, lower: pg.PlotItem) -> None:
    """Two plots on one x axis: the lower one's x; the upper keeps its grid, without tick
    numbers (they would repeat the lower's and take the upper plot's height)."""
    lower.setXLink(upper)
    upper.getAxis("bottom").setStyle(showValues=False)
    upper.getAxis("bottom").setHeight(6)


#: Legend marks: how each kind of series is drawn, as a character in the series' colour.
MARKS = {
    "line": "━",
    "dashed": "╌",
    "dashdot": "─·",
    "dotted": "┈",
    "dot": "●",
    "ring": "○",
    "cross": "×",
    "star": "★",
    "square": "■",
    "triangle": "▼",
    "diamond": "◆",
    "pentagon": "⬟",
    "hexagon": "⬢",
}


def rgb(colour: str) -> tuple[int, int, int]:
    """"#rrggbb" as (r, g, b), for a brush with its own alpha."""
    c = colour.lstrip("#")
    return int(c[0:2], 16), int(c[2:4], 16), int(c[4:6], 16)


def legend_html(entries: list[tuple[str, str, str]]) -> str:
    """A compact legend as rich text: (mark key of MARKS, colour, text) per entry, kept
    together per entry so the label wraps between entries, never inside one's mark."""
    items = [
        f"<span style='white-space:nowrap'><span style='color:{colour}'>{MARKS[mark]}</span>"
        f"&nbsp;{text}</span>"
        for mark, colour, text in entries
    ]
    return " &nbsp; ".join(items)


def legend_label() -> QLabel:
    """A legend under a plot, outside its data: small, wrapping."""
    label = QLabel()
    label.setTextFormat(Qt.TextFormat.RichText)
    label.setWordWrap(True)
    label.setStyleSheet("font-size:8.5pt;")
    return label
