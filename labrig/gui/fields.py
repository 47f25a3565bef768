"""Line edits for values with units: what is typed stays as typed, or is shown invalid.

`QuantityField` replaces the spin box, which clamps silently: the text is parsed with
`labrig.gui.quantity` on every edit; an unreadable or out-of-range value turns the field's
border red and shows, under it, one line with the value, the allowed range and the reason.
`value()` is then None, so nothing can start from it. `ListField` is the same for a list
of values or of value pairs (a tracking run's step voltages, its dwells).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

from PySide6.QtCore import QSettings, Signal
from PySide6.QtWidgets import QComboBox, QLabel, QLineEdit, QVBoxLayout, QWidget

from .quantity import QuantityError, Spec, format_value
from .style import INVALID_FIELD_STYLE, PROBLEM_TEXT_STYLE


class CheckedField(QWidget):
    """A line edit whose text is read by `parse` on every edit (the shared machinery):
    `parse(text)` returns the value or raises QuantityError with the one line."""

    changed = Signal()
    #: Enter (or Return) was pressed in the field (a value to apply now, e.g. while running)
    submitted = Signal()

    def __init__(self, label: str, parse: Callable[[str], Any], parent=None) -> None:
        super().__init__(parent)
        self.label = label
        self._parse = parse
        self.edit = QLineEdit()
        self.edit.setAccessibleName(label)
        self.message = QLabel()
        self.message.setWordWrap(True)
        self.message.setStyleSheet(PROBLEM_TEXT_STYLE)
        self.message.setVisible(False)
        layout = QVBoxLayout(self)
        layout.setContentsMargins(0, 0, 0, 0)
        layout.setSpacing(1)
        layout.addWidget(self.edit)
        layout.addWidget(self.message)
        self._value: Any = None
        self._problem: str | None = None
        self.edit.textChanged.connect(self._check)
        self.edit.returnPressed.connect(self.submitted)

    def _check(self, text: str) -> None:
        try:
            self._value, self._problem = self._parse(text), None
        except QuantityError as exc:
            self._value, self._problem = None, str(exc)
        self.edit.setStyleSheet(INVALID_FIELD_STYLE if self._problem else "")
        self.message.setText(self._problem or "")
        self.message.setVisible(self._problem is not None)
        self.changed.emit()

    def value(self) -> Any:
        """The value in SI units, or None while the text is not an allowed value."""
        return self._value

    def problem(self) -> str | None:
        """Why the text is not allowed (one line), or None."""
        return self._problem

    def text(self) -> str:
        return self.edit.text()

    def set_text(self, text: str) -> None:
        self.edit.setText(text)


class QuantityField(CheckedField):
    """One value with its unit, checked against its `Spec` as it is typed. With `empty`
    (what an empty field means, e.g. "the model's prediction") the field may be left
    empty: its value is then None and it has no problem."""

    def __init__(
        self,
        spec: Spec,
        value: float | None,
        decimals: int | None = None,
        parent=None,
        empty: str | None = None,
    ) -> None:
        super().__init__(spec.label, self._read, parent)
        self.spec = spec
        self.decimals = decimals
        self.empty = empty
        if empty is not None:
            self.edit.setPlaceholderText(f"empty: {empty}")
        self._update_tooltip()
        self.set_value(value)

    def _read(self, text: str) -> float | None:
        if self.empty is not None and not text.strip():
            return None
        return self.spec.read(text)

    def _update_tooltip(self) -> None:
        units = ", ".join(s for s in _spellings(self.spec.unit)) or "no unit"
        empty = f"; empty: {self.empty}" if getattr(self, "empty", None) else ""
        self.edit.setToolTip(
            f"{self.spec.label}: {self.spec.range_text} (units: {units}; e.g. "
            f"'{format_value(self.spec.low.value if self.spec.low else 1.0, self.spec.unit)}'"
            f"{empty})"
        )

    def value(self) -> float | None:
        return self._value

    def set_value(self, value: float | None) -> None:
        """Show `value` (None: an empty field, where it may be empty)."""
        if value is None:
            self.edit.setText("")
            return
        self.edit.setText(format_value(value, self.spec.unit, self.decimals))

    def set_spec(self, spec: Spec) -> None:
        """New bounds (e.g. another bench's limits); the typed text is checked again."""
        self.spec = spec
        self._update_tooltip()
        self._check(self.edit.text())


class ListField(CheckedField):
    """A list typed on one line, read by `read` (e.g. `quantity.read_list`)."""

    def __init__(
        self, label: str, read: Callable[[str], Any], text: str, hint: str, parent=None
    ) -> None:
        super().__init__(label, read, parent)
        self.edit.setToolTip(f"{label}: {hint}")
        self.edit.setPlaceholderText(hint)
        self.set_text(text)


def _spellings(unit: str) -> list[str]:
    from .quantity import UNITS

    return [s for s in UNITS[unit] if s]


def save_values(
    store: QSettings, group: str, fields: Mapping[str, QuantityField],
    combos: Mapping[str, QComboBox],
) -> None:
    """Each valid field's value and each combo box's choice under `group/key`."""
    for key, field in fields.items():
        if field.value() is not None:
            store.setValue(f"{group}/{key}", field.value())
    for key, combo in combos.items():
        store.setValue(f"{group}/{key}", combo.currentText())


def restore_values(
    store: QSettings, group: str, fields: Mapping[str, QuantityField],
    combos: Mapping[str, QComboBox],
) -> None:
    """The values `save_values` stored, each shown as saved (invalid on this bench: shown
    so); a combo box keeps its choice when the stored one is not among its items."""
    for key, field in fields.items():
        value = store.value(f"{group}/{key}")
        if value is None:
            continue
        try:
            field.set_value(float(value))
        except (TypeError, ValueError):
            continue
    for key, combo in combos.items():
        text = str(store.value(f"{group}/{key}", combo.currentText()))
        if combo.findText(text) >= 0:
            combo.setCurrentText(text)
