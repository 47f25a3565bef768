"""A content-hashed cache of expensive model results in the user's cache folder.

An entry's key is the SHA-256 of its canonical inputs (sorted-key JSON of plain values), the
cache version and a fingerprint of the physics source code (every `models/*.py`): the same
inputs computed by the same code give the stored answer, and any change of the physics makes
a new key instead of a stale answer. Each entry is one JSON file that holds the inputs beside
the result, so a user can read what was computed. The folder is the user cache folder's
`models/` (platformdirs: `$XDG_CACHE_HOME/labrig/models`, default `~/.cache/labrig/models`
on Linux, `%LOCALAPPDATA%\\labrig\\Cache\\models` on Windows), never the package's folder.

An entry that cannot be read or decoded is a miss with a one-line note on the log, never a
crash; writes go to a temporary file first and are renamed into place, so a crash mid-write
leaves no half-written entry.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import math
from collections.abc import Mapping
from functools import cache
from pathlib import Path
from typing import Any

from labrig import models
from labrig.bench.lab_folder import user_cache_folder
from labrig.output_file import OutputError, make_folder, write_atomic

log = logging.getLogger(__name__)

#: Bump when the meaning of a stored result changes without a change in models/ (the
#: canonical form of the inputs, the layout of an entry, the task code in labrig).
CACHE_VERSION = "labrig-model-cache-1"
ENTRY_FORMAT = 1


def cache_root() -> Path:
    """The user cache folder's `models/` (on Linux `$XDG_CACHE_HOME/labrig/models`, or
    `~/.cache/labrig/models` when it is unset or relative)."""
    return user_cache_folder() / "models"


@cache
def code_fingerprint() -> str:
    """SHA-256 of the physics package's source (every models/*.py, in name order)."""
    digest = hashlib.sha256()
    for path in sorted(Path(models.__file__).resolve().parent.glob("*.py")):
        digest.update(path.name.encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def canonical(value: Any) -> Any:
    """Plain JSON values for dataclasses, tuples, mappings and floats (exact via repr)."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {"__type__": type(value).__name__} | {
            f.name: canonical(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, Mapping):
        return {str(k): canonical(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [canonical(v) for v in value]
    if isinstance(value, float):
        if not math.isfinite(value):
            return repr(value)
        return value
    if value is None or isinstance(value, bool | int | str):
        return value
    return str(value)


def key_of(kind: str, inputs: Any, code: str | None = None) -> str:
    """The entry's key: SHA-256 of the version, the code fingerprint (`code`, default
    `code_fingerprint()`), the kind and inputs."""
    code = code_fingerprint() if code is None else code
    text = json.dumps({"version": CACHE_VERSION, "code": code, "kind": kind,
                       "inputs": canonical(inputs)}, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


class ResultCache:
    """Get and put JSON-able results by (kind, inputs); `enabled=False` stores nothing.

    `code`: the fingerprint the keys hold instead of the whole physics package's, for a
    result that depends on part of it only (it must then cover every module the result
    depends on; its caller says which)."""

    def __init__(self, root: Path | None = None, enabled: bool = True,
                 code: str | None = None) -> None:
        self.root = cache_root() if root is None else Path(root)
        self.enabled = enabled
        self.code = code
        self.hits = 0
        self.misses = 0
        self.notes: list[str] = []

    def path_of(self, key: str) -> Path:
        return self.root / key[:2] / f"{key}.json"

    def get(self, kind: str, inputs: Any) -> Any | None:
        """The stored result, or None (missing, unreadable, or another key's content)."""
        if not self.enabled:
            return None
        key = key_of(kind, inputs, self.code)
        path = self.path_of(key)
        if not path.is_file():
            self.misses += 1
            return None
        try:
            entry = json.loads(path.read_text(encoding="utf-8"))
            if (entry["format"], entry["key"], entry["kind"]) != (ENTRY_FORMAT, key, kind):
                raise ValueError("the entry belongs to another key")
            result = entry["result"]
        except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError) as exc:
            note = f"cache entry {path} is unreadable ({exc}): computing it again"
            log.warning(note)
            self.notes.append(note)
            self.misses += 1
            return None
        self.hits += 1
        return result

    def put(self, kind: str, inputs: Any, result: Any) -> None:
        """Store `result` (plain JSON values) with its inputs; a failed write is a note."""
        if not self.enabled:
            return
        key = key_of(kind, inputs, self.code)
        path = self.path_of(key)
        code = code_fingerprint() if self.code is None else self.code
        entry = {"format": ENTRY_FORMAT, "key": key, "kind": kind, "version": CACHE_VERSION,
                 "code": code, "inputs": canonical(inputs), "result": result}
        try:
            make_folder(path.parent)
            write_atomic(path, lambda fh: json.dump(entry, fh, sort_keys=True))
        except OutputError as exc:
            note = f"cannot write the cache entry ({exc}): not cached"
            log.warning(note)
            self.notes.append(note)
