"""Editing values in actuator TOML text: each `key = value` line replaced, its comment kept.

A fitted actuator file is the start file with new values, so that its comments (sources,
units, why a value is what it is) survive; no TOML writer keeps them, hence this.
"""

from __future__ import annotations

import re

from labrig.models import ConfigError

_TABLE = re.compile(r"^\s*\[([^\[\]]+)\]\s*(#.*)?$")


def replace_values(text: str, table: str | None, values: dict[str, float | str]) -> str:
    """TOML text with `key = value` lines of `table` (None: the top level) replaced, the
    rest of each line (its comment) kept. A key not found is a `ConfigError`."""
    out, current, seen = [], None, set()
    for line in text.splitlines(keepends=True):
        head = _TABLE.match(line)
        if head:
            current = head.group(1).strip()
        else:
            m = re.match(r"^(\s*)([A-Za-z0-9_]+)(\s*=\s*)([^#\n]*?)(\s*(#.*)?)(\n?)$", line)
            if m and current == table and m.group(2) in values:
                key = m.group(2)
                seen.add(key)
                line = f"{m.group(1)}{key}{m.group(3)}{_toml(values[key])}{m.group(5)}{m.group(7)}"
        out.append(line)
    missing = set(values) - seen
    if missing:
        where = f"[{table}]" if table else "the top level"
        raise ConfigError(f"actuator text: {', '.join(sorted(missing))} not found in {where}")
    return "".join(out)


def _toml(value: float | str) -> str:
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    return repr(float(value))
