"""Test helpers: every `key = value` line of a TOML file, to break one key at a time."""

from __future__ import annotations

import re


def leaf_keys(text: str) -> list[tuple[int, str, str, str]]:
    """(line index, dotted key, key, value) of every `key = value` line (arrays of tables
    are numbered as the readers name them: sweep[0], sweep[1], …)."""
    table, counts, out = "", {}, []
    for i, line in enumerate(text.splitlines()):
        array = re.match(r"^\[\[([^\]]+)\]\]", line)
        head = re.match(r"^\[([^\[\]]+)\]", line)
        if array:
            name = array.group(1)
            counts[name] = counts.get(name, -1) + 1
            table = f"{name}[{counts[name]}]."
            continue
        if head:
            table = head.group(1) + "."
            continue
        m = re.match(r"^([A-Za-z_0-9]+)\s*=\s*([^#]+?)\s*(#.*)?$", line)
        if m:
            out.append((i, table + m.group(1), m.group(1), m.group(2)))
    return out


def replace_line(text: str, index: int, new: str) -> str:
    lines = text.splitlines()
    lines[index] = new
    return "\n".join(lines) + "\n"


def wrong_kind(value: str) -> str:
    """A value of the wrong type for `value`: a number for text, text for anything else."""
    return "42" if value.startswith('"') else '"bogus"'
