"""Reading TOML tables into typed, validated values with one-line errors.

Every value is fetched through a `ConfigReader`, which remembers which keys it handed out so
that `done()` can refuse the keys nobody asked for (a misspelt key is an error, not a
silently ignored line). Errors name the file, the dotted key, the value and what is allowed.
Shared by the actuator parameters here and the bench/sweep configuration in `labrig.bench.config`.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from labrig.models.errors import ConfigError

_MISSING: Any = object()


class ConfigReader:
    """A view of one TOML table with typed getters and unknown-key detection."""

    def __init__(self, source: str, data: Mapping[str, Any], prefix: str = "") -> None:
        self.source = source
        self._data = data
        self._prefix = prefix
        self._used: set[str] = set()

    @classmethod
    def open(cls, path: str | Path) -> ConfigReader:
        """Parse a TOML file; a missing file or a syntax error is a `ConfigError`."""
        path = Path(path)
        try:
            text = path.read_text(encoding="utf-8")
        except OSError as exc:
            raise ConfigError(f"{path}: cannot read the file ({exc.strerror})") from None
        except UnicodeDecodeError:
            raise ConfigError(f"{path}: not a text file (TOML must be UTF-8)") from None
        return cls.parse(text, str(path))

    @classmethod
    def parse(cls, text: str, source: str) -> ConfigReader:
        """Parse TOML text that came from `source` (used in messages)."""
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"{source}: not valid TOML: {exc}") from None
        return cls(source, data)

    # -- helpers ------------------------------------------------------------------------
    def dotted(self, key: str) -> str:
        """The full dotted name of `key` in this table, for messages."""
        return f"{self._prefix}{key}"

    def fail(self, key: str, value: Any, allowed: str) -> ConfigError:
        """An error naming the file, the key, the value and what is allowed."""
        return ConfigError(f"{self.source}: {self.dotted(key)} = {value!r}: {allowed}")

    def has(self, key: str) -> bool:
        return key in self._data

    def _take(self, key: str, default: Any) -> Any:
        self._used.add(key)
        if key in self._data:
            return self._data[key]
        if default is _MISSING:
            raise ConfigError(f"{self.source}: {self.dotted(key)} is missing (required)")
        return default

    # -- typed getters ------------------------------------------------------------------
    def number(
        self,
        key: str,
        *,
        default: Any = _MISSING,
        gt: float | None = None,
        ge: float | None = None,
        le: float | None = None,
        lt: float | None = None,
        why: str | None = None,
    ) -> float:
        """A finite real number (ints accepted, booleans not), with optional bounds.

        `why` is the reason for the bounds, appended to the message in parentheses (a bound
        with a physical reason says it: "the current check computes C·dV/dt").
        """
        value = self._take(key, default)
        if value is None and default is None:
            return None  # type: ignore[return-value]
        bounds = _describe_bounds(gt, ge, le, lt)
        allowed = "must be a finite number" + (f" {bounds}" if bounds else "")
        allowed += f" ({why})" if why else ""
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.fail(key, value, allowed)
        number = float(value)
        if (
            not math.isfinite(number)
            or (gt is not None and not number > gt)
            or (ge is not None and not number >= ge)
            or (le is not None and not number <= le)
            or (lt is not None and not number < lt)
        ):
            raise self.fail(key, value, allowed)
        return number

    def integer(
        self,
        key: str,
        *,
        default: Any = _MISSING,
        ge: int | None = None,
        le: int | None = None,
        why: str | None = None,
    ) -> int:
        """A whole number, with optional bounds (and their reason, as for `number`)."""
        value = self._take(key, default)
        bounds = _describe_bounds(None, ge, le, None)
        allowed = "must be a whole number" + (f" {bounds}" if bounds else "")
        allowed += f" ({why})" if why else ""
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(key, value, allowed)
        if (ge is not None and value < ge) or (le is not None and value > le):
            raise self.fail(key, value, allowed)
        return value

    def string(
        self, key: str, *, default: Any = _MISSING, choices: Iterable[str] | None = None
    ) -> str:
        """A string, optionally one of `choices`."""
        value = self._take(key, default)
        if value is None and default is None:
            return None  # type: ignore[return-value]
        options = tuple(choices) if choices is not None else None
        allowed = (
            "must be one of " + ", ".join(repr(c) for c in options) if options else "must be text"
        )
        if not isinstance(value, str) or (options is not None and value not in options):
            raise self.fail(key, value, allowed)
        return value

    def boolean(self, key: str, *, default: Any = _MISSING) -> bool:
        value = self._take(key, default)
        if not isinstance(value, bool):
            raise self.fail(key, value, "must be true or false")
        return value

    def number_list(self, key: str, *, default: Any = _MISSING, ge: float | None = None) -> tuple:
        """A non-empty list of finite numbers."""
        value = self._take(key, default)
        allowed = "must be a non-empty list of finite numbers" + (f" >= {ge:g}" if ge else "")
        if not isinstance(value, list) or not value:
            raise self.fail(key, value, allowed)
        for item in value:
            ok = isinstance(item, int | float) and not isinstance(item, bool)
            if not ok or not math.isfinite(item) or (ge is not None and item < ge):
                raise self.fail(key, value, allowed)
        return tuple(float(v) for v in value)

    def table(self, key: str, *, required: bool = True) -> ConfigReader:
        """A sub-table; an absent optional table reads as empty."""
        self._used.add(key)
        if key not in self._data:
            if required:
                raise ConfigError(f"{self.source}: table [{self.dotted(key)}] is missing")
            return ConfigReader(self.source, {}, f"{self.dotted(key)}.")
        value = self._data[key]
        if not isinstance(value, Mapping):
            raise self.fail(key, value, "must be a table")
        return ConfigReader(self.source, value, f"{self.dotted(key)}.")

    def mapping(self, key: str) -> dict[str, Any]:
        """A sub-table's raw contents (empty if absent), for merging before validation."""
        self._used.add(key)
        value = self._data.get(key, {})
        if not isinstance(value, Mapping):
            raise self.fail(key, value, "must be a table")
        return dict(value)

    def mapping_all(self) -> dict[str, Any]:
        """This whole table's raw contents (every key counts as used)."""
        self._used.update(self._data)
        return dict(self._data)

    def tables(self, key: str) -> list[ConfigReader]:
        """An array of tables (`[[key]]`)."""
        value = self._take(key, _MISSING)
        if not isinstance(value, list) or not all(isinstance(v, Mapping) for v in value):
            raise self.fail(key, value, "must be an array of tables [[...]]")
        return [
            ConfigReader(self.source, v, f"{self.dotted(key)}[{i}].") for i, v in enumerate(value)
        ]

    def done(self) -> None:
        """Refuse any key of this table that no getter asked for."""
        for key in self._data:
            if key not in self._used:
                known = ", ".join(sorted(self._used)) or "none"
                raise ConfigError(
                    f"{self.source}: {self.dotted(key)}: unknown key (allowed here: {known})"
                )


def _describe_bounds(gt: float | None, ge: float | None, le: float | None, lt: float | None) -> str:
    parts = []
    if gt is not None:
        parts.append(f"> {gt:g}")
    if ge is not None:
        parts.append(f">= {ge:g}")
    if lt is not None:
        parts.append(f"< {lt:g}")
    if le is not None:
        parts.append(f"<= {le:g}")
    return " and ".join(parts)
