"""`Forward`: an attribute of a facade that is one of its parts'.

The main window composes parts (run control, replay control, the model provider, the
status line …) and keeps, as its own attributes, the names scripts, tests and benchmarks
read (`window.start_sweep`, `window.lock`, `window.hv_label`). Each is a `Forward` to the
part that holds it, read and written there, so there is one owner of every value.
"""

from __future__ import annotations

from typing import Any


class Forward:
    """`name = Forward("part")` reads and writes `self.part.name` (or `attr` when given)."""

    def __init__(self, part: str, attr: str | None = None) -> None:
        self.part, self.attr = part, attr

    def __set_name__(self, owner: type, name: str) -> None:
        self.attr = self.attr or name

    def __get__(self, obj: object, objtype: type | None = None) -> Any:
        if obj is None:
            return self
        return getattr(getattr(obj, self.part), self.attr or "")

    def __set__(self, obj: object, value: Any) -> None:
        setattr(getattr(obj, self.part), self.attr or "", value)
