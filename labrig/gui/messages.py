"""The window's message list and its error banner: what happened, in plain words.

Every part of the window reports through one `Messages`: a line in the list (time-stamped)
or a problem (the red line under the top bar and the list, never a traceback). `LogLines`
brings log records of any thread into the same list, drained by the frame in the Qt thread.
"""

from __future__ import annotations

import logging
import queue
import time

from PySide6.QtCore import QSize
from PySide6.QtWidgets import QLabel, QPlainTextEdit

from .style import ERROR_STYLE

#: The message list's height before the user drags it (px): three lines, so the views keep
#: the window's height on a 768-pixel screen.
LIST_HEIGHT_PX = 60


class MessageList(QPlainTextEdit):
    """The read-only message list; it asks for a few lines' height, not Qt's default."""

    def sizeHint(self) -> QSize:
        return QSize(super().sizeHint().width(), LIST_HEIGHT_PX)


class Messages:
    """The message list (a read-only text view) and the error line."""

    def __init__(self) -> None:
        self.view = MessageList()
        self.view.setReadOnly(True)
        self.view.setMaximumBlockCount(2000)
        self.error_label = QLabel()
        self.error_label.setStyleSheet(ERROR_STYLE)
        self.error_label.setWordWrap(True)
        self.error_label.setVisible(False)
        self.last = ""

    def note(self, text: str) -> None:
        stamp = time.strftime("%H:%M:%S")
        self.last = text
        self.view.appendPlainText(f"{stamp}  {text}")

    def show_error(self, text: str) -> None:
        """A problem in plain words: the banner and the message list."""
        self.error_label.setText(text)
        self.error_label.setVisible(True)
        self.note(f"ERROR: {text}")

    def clear_error(self) -> None:
        self.error_label.setVisible(False)


class LogLines(logging.Handler):
    """Log records (from any thread) kept for the window's message list, not the console."""

    def __init__(self) -> None:
        super().__init__(logging.WARNING)
        self._lines: queue.SimpleQueue[str] = queue.SimpleQueue()
        self.setFormatter(logging.Formatter("%(levelname)s %(name)s: %(message)s"))

    def emit(self, record: logging.LogRecord) -> None:
        self._lines.put(self.format(record).splitlines()[0])

    def drain(self) -> list[str]:
        out = []
        while True:
            try:
                out.append(self._lines.get_nowait())
            except queue.Empty:
                return out
