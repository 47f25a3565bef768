"""Reading TOML tables into typed, validated values with one-line errors.

Every value is fetched through a `ConfigReader`, which remembers which keys it handed out so
that `done()` can refuse the keys nobody asked for (a misspelt key is an error, not a
silently ignored line). Errors name the file, the dotted key, the value and what is allowed.
Shared by the actuator parameters here and the bench/sweep configuration in `labrig.bench.config`.
"""

from __future__ import annotations

import math
import os
import re
import stat
import tomllib
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from labrig.models.errors import ConfigError

_MISSING: Any = object()

#: The largest configuration file read (the shipped ones are a few kB): a file named by
#: mistake (a recording, /dev/zero) is refused instead of filling the memory.
MAX_CONFIG_BYTES = 1 << 20
#: The deepest nesting of arrays and inline tables read (the shipped files use 2);
#: deeper text is refused before the parser recurses into it.
MAX_NESTING = 32

#: A number as a person types it: digits, one optional point, an optional exponent, a
#: sign; or the words inf/nan (refused later with their own reason). Python's float() also
#: takes underscores ("1_000"), surrounding spaces and "infinity"; this does not.
_DECIMAL = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?|[+-]?(?:inf|nan)", re.I)
_WHOLE = re.compile(r"[+-]?\d+")


def decimal(text: str) -> float:
    """`text` as a float, read strictly (`_DECIMAL`); ValueError when it is not one."""
    if not isinstance(text, str) or not _DECIMAL.fullmatch(text):
        raise ValueError(f"{text!r} is not a number")
    return float(text)


def whole(text: str) -> int:
    """`text` as an int, read strictly (digits and a sign only); ValueError otherwise."""
    if not isinstance(text, str) or not _WHOLE.fullmatch(text):
        raise ValueError(f"{text!r} is not a whole number")
    return int(text)


def read_config_text(path: str | Path) -> str:
    """A configuration file's text: a regular file of at most `MAX_CONFIG_BYTES`, UTF-8.

    Opened without blocking (a FIFO or a device named by mistake is refused at once, not
    waited on) and checked to be a regular file before anything is read.
    """
    path = Path(path)
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_BINARY", 0)
    try:
        fd = os.open(path, flags)
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read the file ({exc.strerror})") from None
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            kind = "a folder" if stat.S_ISDIR(info.st_mode) else "a device, FIFO or socket"
            raise ConfigError(f"{path}: cannot read the file (it is {kind}, not a regular file)")
        if info.st_size > MAX_CONFIG_BYTES:
            raise ConfigError(
                f"{path}: cannot read the file ({info.st_size} bytes; a configuration file "
                f"may have at most {MAX_CONFIG_BYTES} bytes)"
            )
        if hasattr(os, "set_blocking"):
            os.set_blocking(fd, True)
        with os.fdopen(fd, "rb", closefd=True) as fh:
            fd = -1
            data = fh.read(MAX_CONFIG_BYTES + 1)
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read the file ({exc.strerror})") from None
    finally:
        if fd >= 0:
            os.close(fd)
    if len(data) > MAX_CONFIG_BYTES:
        raise ConfigError(
            f"{path}: cannot read the file (more than {MAX_CONFIG_BYTES} bytes; a "
            "configuration file may have at most that)"
        )
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        raise ConfigError(f"{path}: not a text file (TOML must be UTF-8)") from None


def _nesting(text: str) -> int:
    """The deepest nesting of `[`/`{` in TOML text outside strings and comments."""
    depth = deepest = 0
    i, n = 0, len(text)
    while i < n:
        c = text[i]
        if c == "#":
            j = text.find("\n", i)
            i = n if j < 0 else j
            continue
        if c in "\"'":
            triple = text.startswith(c * 3, i)
            end = c * 3 if triple else c
            j = i + len(end)
            while j < n and not text.startswith(end, j):
                if c == '"' and text[j] == "\\":
                    j += 1
                elif not triple and text[j] == "\n":
                    break
                j += 1
            i = j + len(end)
            continue
        if c in "[{":
            depth += 1
            deepest = max(deepest, depth)
            if deepest > MAX_NESTING:
                return deepest
        elif c in "]}":
            depth = max(0, depth - 1)
        i += 1
    return deepest


class ConfigReader:
    """A view of one TOML table with typed getters and unknown-key detection."""

    def __init__(self, source: str, data: Mapping[str, Any], prefix: str = "") -> None:
        self.source = source
        self._data = data
        self._prefix = prefix
        self._used: set[str] = set()
        self.text: str | None = None  # the whole file's text (set by open and parse)

    @classmethod
    def open(cls, path: str | Path) -> ConfigReader:
        """Parse a TOML file (`read_config_text`); any problem is a `ConfigError`. The
        text read is kept as `text` (so the file is read once)."""
        text = read_config_text(path)
        reader = cls.parse(text, str(path))
        reader.text = text
        return reader

    @classmethod
    def parse(cls, text: str, source: str) -> ConfigReader:
        """Parse TOML text that came from `source` (used in messages)."""
        if len(text) > MAX_CONFIG_BYTES:
            raise ConfigError(
                f"{source}: {len(text)} characters; a configuration may have at most "
                f"{MAX_CONFIG_BYTES}"
            )
        if _nesting(text) > MAX_NESTING:
            raise ConfigError(
                f"{source}: arrays or inline tables nested deeper than {MAX_NESTING} levels "
                "(no labrig file needs more than a few)"
            )
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"{source}: not valid TOML: {exc}") from None
        except RecursionError:  # nesting the scan above did not count (a safety net)
            raise ConfigError(f"{source}: nested too deeply to read") from None
        reader = cls(source, data)
        reader.text = text
        return reader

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
