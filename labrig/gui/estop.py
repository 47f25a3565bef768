"""The emergency stop reaches the engine from anywhere in the program, dialogs included.

A window shortcut is dead while a modal dialog has the keyboard (a file dialog swallowed
F12 and took Esc as "cancel" while the HV stayed on). `EmergencyStopKeys` is an event
filter on the QApplication itself: it sees every key press of every window first, and
Esc or F12 anywhere — the main window, a file dialog, a menu — calls the emergency stop
and is consumed. File dialogs are Qt's own (`DontUseNativeDialog`), since a native dialog
runs outside Qt's event loop where no filter can see it.

`LatchBanner` is the state an emergency stop leaves: a red, bordered banner that stays
until it is acknowledged, with the measured HV in it; Start is refused meanwhile.
`EmergencyStop` is the window's part that ties them together: the button, the keys, the
latch and its acknowledgement (the button, or Enter).
"""

from __future__ import annotations

import time
from collections.abc import Callable

from PySide6.QtCore import QEvent, QObject, Qt, Signal
from PySide6.QtGui import QKeyEvent, QKeySequence, QShortcut
from PySide6.QtWidgets import QApplication, QHBoxLayout, QLabel, QPushButton, QWidget

from .messages import Messages
from .style import ESTOP_STYLE, LATCH_STYLE
from .worker import HV_MEASURED_OFF_V, LiveRunner

#: The keys that stop: Esc (everyone's reflex) and F12 (a key no dialog uses).
ESTOP_KEYS = (Qt.Key.Key_Escape, Qt.Key.Key_F12)


class EmergencyStopKeys(QObject):
    """Application-wide: Esc and F12 in any window call `stop` (press, not release)."""

    def __init__(self, stop: Callable[[], None], parent: QObject | None = None) -> None:
        super().__init__(parent)
        self._stop = stop
        self.presses = 0

    def eventFilter(self, watched: QObject, event: QEvent) -> bool:
        kind = event.type()
        if kind not in (QEvent.Type.KeyPress, QEvent.Type.ShortcutOverride):
            return False
        if not isinstance(event, QKeyEvent) or event.key() not in ESTOP_KEYS:
            return False
        if kind == QEvent.Type.KeyPress and not event.isAutoRepeat():
            self.presses += 1
            self._stop()
        event.accept()
        return True  # no dialog closes on it, no other shortcut fires


class LatchBanner(QWidget):
    """What an emergency stop leaves on screen until it is acknowledged."""

    acknowledged = Signal()

    def __init__(self, parent=None) -> None:
        super().__init__(parent)
        self.setObjectName("estop-latch")
        self.text = QLabel()  # two lines, never wrapped: the top bar keeps its height
        self.text.setStyleSheet(LATCH_STYLE)
        self.button = QPushButton("Acknowledge\n(Enter)")
        self.button.setStyleSheet("font-size:11pt; font-weight:bold; padding:4px 8px;")
        self.button.clicked.connect(self.acknowledged)
        layout = QHBoxLayout(self)
        layout.setContentsMargins(0, 0, 0, 0)
        layout.addWidget(self.text, 1)
        layout.addWidget(self.button)
        self.setVisible(False)

    def show_latched(self, detail: str) -> None:
        self.text.setText(f"EMERGENCY STOP: 0 V written at once\n{detail} · acknowledge first")
        self.setVisible(True)
        self.button.setDefault(True)
        self.button.setFocus()


class EmergencyStop:
    """The button, Esc/F12 anywhere, and the latch until acknowledged.

    The press acts in the Qt thread: the engine's `emergency_stop()` (or the bench's safe
    state between runs) writes 0 V without waiting for the worker. A window without a
    bench (a replay) pauses its replay instead.
    """

    def __init__(
        self,
        window: QWidget,
        live: LiveRunner | None,
        messages: Messages,
        *,
        measured_hv_V: Callable[[], float | None],
        pause_replay: Callable[[], None],
        refuse: Callable[[str | None], None],
        latch_changed: Callable[[], None] = lambda: None,
    ) -> None:
        self.live = live
        self.messages = messages
        self._measured_hv_V = measured_hv_V
        self._pause_replay = pause_replay
        self._refuse = refuse  # Start's refusal while latched (None: lifted)
        self._latch_changed = latch_changed  # the window shows the latch in the top bar
        self.latched = False
        self.last_s: float | None = None  # how long the last press took to write 0 V
        self.button = QPushButton("EMERGENCY STOP  (Esc, F12)")
        self.button.setStyleSheet(ESTOP_STYLE)
        self.button.setToolTip(
            "Writes 0 V to the amplifier input at once (Esc or F12, also inside dialogs)"
        )
        self.button.setFocusPolicy(Qt.FocusPolicy.NoFocus)
        self.button.pressed.connect(self.press)
        self.latch = LatchBanner()
        self.latch.acknowledged.connect(self.acknowledge)
        self.keys = EmergencyStopKeys(self.press, window)
        app = QApplication.instance()
        if app is not None:
            app.installEventFilter(self.keys)
        self._ack_keys = []
        for key in ("Return", "Enter"):
            shortcut = QShortcut(QKeySequence(key), window)
            shortcut.setEnabled(False)
            shortcut.activated.connect(self.acknowledge)
            self._ack_keys.append(shortcut)

    def press(self) -> None:
        """0 V now; then the window is latched until acknowledged."""
        t0 = time.monotonic()
        try:
            if self.live is not None:
                self.live.emergency_stop()
            self._pause_replay()
        finally:
            self.last_s = time.monotonic() - t0
        if self.live is None:
            self.messages.note("Esc: the replay is paused (no bench is connected to this window)")
            return
        was_running = self.live.busy
        self.latched = True
        self._latch_changed()  # first: the latch takes the room of what the window hides
        self.show_latch()
        for shortcut in self._ack_keys:
            shortcut.setEnabled(True)
        self._refuse("the emergency stop has not been acknowledged")
        self.messages.note(
            "EMERGENCY STOP: 0 V written to the amplifier input"
            + ("; the run ends as aborted" if was_running else "")
        )

    def show_latch(self) -> None:
        """The banner, with the HV measured now."""
        hv = self._measured_hv_V()
        detail = (
            "HV not measured yet"
            if hv is None
            else f"HV now {hv:.0f} V measured"
            + (" (below 20 V)" if hv < HV_MEASURED_OFF_V else " — STILL ABOVE 20 V")
        )
        self.latch.show_latched(detail)

    def acknowledge(self) -> None:
        """The user has seen the emergency stop: Start is offered again."""
        if not self.latched:
            return
        self.latched = False
        self.latch.setVisible(False)
        for shortcut in self._ack_keys:
            shortcut.setEnabled(False)
        self._refuse(None)
        self._latch_changed()
        hv = self._measured_hv_V()
        self.messages.note(
            "emergency stop acknowledged" + ("" if hv is None else f" (measured HV {hv:.0f} V)")
        )

    def uninstall(self) -> None:
        app = QApplication.instance()
        if app is not None:
            app.removeEventFilter(self.keys)
