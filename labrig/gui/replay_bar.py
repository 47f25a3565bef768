"""Replay controls: play/pause, speed, a seek slider and the play position."""

from __future__ import annotations

from PySide6.QtCore import Qt, Signal
from PySide6.QtWidgets import QComboBox, QHBoxLayout, QLabel, QPushButton, QSlider, QWidget

SPEEDS = (0.25, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0)


class ReplayBar(QWidget):
    """Emits what the user asks for; the window passes it on to the `ReplayRunner`."""

    play_requested = Signal()
    pause_requested = Signal()
    speed_changed = Signal(float)
    seek_requested = Signal(int)  # sample index
    close_requested = Signal()

    def __init__(self, parent=None) -> None:
        super().__init__(parent)
        self.sample_rate_Hz = 1.0
        self.file_label = QLabel()
        self.file_label.setStyleSheet("font-weight:bold;")
        self.play_button = QPushButton("▶ Play")
        self.pause_button = QPushButton("❚❚ Pause")
        self.speed = QComboBox()
        for s in SPEEDS:
            self.speed.addItem(f"{s:g}× real time", s)
        self.speed.setCurrentIndex(SPEEDS.index(1.0))
        self.slider = QSlider(Qt.Orientation.Horizontal)
        self.slider.setTracking(False)  # seek when released, not on every pixel
        self.position_label = QLabel("0.0 s / 0.0 s")
        self.close_button = QPushButton("Back to the bench")
        self.play_button.clicked.connect(self.play_requested)
        self.pause_button.clicked.connect(self.pause_requested)
        self.speed.currentIndexChanged.connect(
            lambda i: self.speed_changed.emit(float(self.speed.itemData(i)))
        )
        self.slider.valueChanged.connect(self.seek_requested)
        self.close_button.clicked.connect(self.close_requested)
        layout = QHBoxLayout(self)
        layout.setContentsMargins(4, 2, 4, 2)
        layout.addWidget(QLabel("Replay:"))
        layout.addWidget(self.file_label)
        layout.addWidget(self.play_button)
        layout.addWidget(self.pause_button)
        layout.addWidget(self.speed)
        layout.addWidget(self.slider, 1)
        layout.addWidget(self.position_label)
        layout.addWidget(self.close_button)

    def set_session(self, name: str, length: int, sample_rate_Hz: float, speed: float) -> None:
        self.file_label.setText(name)
        self.sample_rate_Hz = sample_rate_Hz
        self.slider.blockSignals(True)
        self.slider.setRange(0, max(0, length))
        self.slider.setSingleStep(max(1, round(sample_rate_Hz)))
        self.slider.setPageStep(max(1, round(10 * sample_rate_Hz)))
        self.slider.setValue(0)
        self.slider.blockSignals(False)
        if speed in SPEEDS:
            self.speed.setCurrentIndex(SPEEDS.index(speed))

    def show_position(self, position: int, playing: bool) -> None:
        """Follow the play position (unless the user is dragging the slider)."""
        if not self.slider.isSliderDown():
            self.slider.blockSignals(True)
            self.slider.setValue(position)
            self.slider.blockSignals(False)
        fs = self.sample_rate_Hz
        self.position_label.setText(f"{position / fs:.1f} s / {self.slider.maximum() / fs:.1f} s")
        self.play_button.setEnabled(not playing)
        self.pause_button.setEnabled(playing)
