"""The *Film fit* box of the controls column: what will be fitted, the fit's progress and
its summary, and the buttons to fit, cancel, save FITTED.toml and use it.

Plain widgets and signals: `FitControl` (fit_control.py) does the fitting.
"""

from __future__ import annotations

from PySide6.QtCore import Signal
from PySide6.QtWidgets import (
    QGridLayout,
    QGroupBox,
    QLabel,
    QProgressBar,
    QPushButton,
    QVBoxLayout,
    QWidget,
)

from .film_fit import FilmFit
from .style import OK_TEXT_STYLE, PROBLEM_TEXT_STYLE


class FitPanel(QGroupBox):
    """Fit the film: the sessions, progress with a cancel, the result, save and use."""

    fit_requested = Signal()
    cancel_requested = Signal()
    save_requested = Signal()
    use_requested = Signal()

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__("Film fit", parent)
        self.source = QLabel("–")
        self.source.setWordWrap(True)
        self.source.setToolTip(
            "what 'Fit the film' fits: the sessions selected in the session browser, else "
            "the replayed session, else this window's last run; against the bench's "
            "actuator file (labrig model fit)"
        )
        self.fit_button = QPushButton("Fit the film")
        self.fit_button.setToolTip(
            "fit the film's material and damping to the sessions, as `labrig model fit` "
            "does, in a process of its own (the bench keeps running)"
        )
        self.cancel_button = QPushButton("Cancel")
        self.cancel_button.setEnabled(False)
        self.progress = QProgressBar()
        self.progress.setRange(0, 0)  # busy: a least-squares fit does not know its length
        self.progress.setTextVisible(False)
        self.progress.setVisible(False)
        self.status = QLabel("")
        self.status.setWordWrap(True)
        self.summary = QLabel("")
        self.summary.setWordWrap(True)
        self.summary.setVisible(False)
        self.save_button = QPushButton("Save FITTED.toml…")
        self.save_button.setToolTip(
            "write the fitted actuator file (the same file `labrig model fit --out` writes)"
        )
        self.use_button = QPushButton("Use for the next run")
        self.use_button.setToolTip(
            "the fitted film becomes the bench's actuator and model (the virtual bench's "
            "plant keeps its own film); saved first if it was not"
        )
        for b in (self.save_button, self.use_button):
            b.setEnabled(False)
        buttons = QGridLayout()
        buttons.addWidget(self.fit_button, 0, 0)
        buttons.addWidget(self.cancel_button, 0, 1)
        buttons.addWidget(self.save_button, 1, 0)
        buttons.addWidget(self.use_button, 1, 1)
        layout = QVBoxLayout(self)
        layout.addWidget(self.source)
        layout.addLayout(buttons)
        layout.addWidget(self.progress)
        layout.addWidget(self.status)
        layout.addWidget(self.summary)
        self.fit_button.clicked.connect(self.fit_requested)
        self.cancel_button.clicked.connect(self.cancel_requested)
        self.save_button.clicked.connect(self.save_requested)
        self.use_button.clicked.connect(self.use_requested)

    def show_source(self, text: str, can_fit: bool, busy: bool) -> None:
        if self.source.text() != text:
            self.source.setText(text)
        self.fit_button.setEnabled(can_fit and not busy)

    def show_running(self, text: str) -> None:
        self.progress.setVisible(True)
        self.cancel_button.setEnabled(True)
        self.fit_button.setEnabled(False)
        self.status.setStyleSheet("")
        if self.status.text() != text:
            self.status.setText(text)

    def show_stopped(self, text: str, problem: bool) -> None:
        self.progress.setVisible(False)
        self.cancel_button.setEnabled(False)
        self.status.setStyleSheet(PROBLEM_TEXT_STYLE if problem else OK_TEXT_STYLE)
        self.status.setText(text)

    def show_fit(self, fit: FilmFit | None, saved: str | None, can_use: bool) -> None:
        self.summary.setVisible(fit is not None)
        self.save_button.setEnabled(fit is not None)
        self.use_button.setEnabled(fit is not None and can_use)
        if fit is None:
            self.summary.setText("")
            return
        lines = fit.summary_lines()
        if saved:
            lines.append(f"saved: {saved}")
        self.summary.setText("\n".join(lines))
