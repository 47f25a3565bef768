"""The content-hashed result cache: where it lives, what a key covers, damaged entries."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

import labrig.result_cache as result_cache
from labrig.models import load_actuator
from labrig.models.frequency_sweep import SweepSettings
from labrig.models.methods import OperatingPoint
from labrig.result_cache import ResultCache, cache_root, canonical, key_of


def test_the_folder_honours_xdg_cache_home(monkeypatch, tmp_path) -> None:
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert cache_root() == tmp_path / "labrig" / "models"
    monkeypatch.setenv("XDG_CACHE_HOME", "relative/ignored")  # the spec: absolute paths only
    assert cache_root() == Path.home() / ".cache" / "labrig" / "models"
    monkeypatch.delenv("XDG_CACHE_HOME")
    assert cache_root() == Path.home() / ".cache" / "labrig" / "models"


def test_same_inputs_give_the_stored_answer_with_the_inputs_beside_it(tmp_path) -> None:
    cache = ResultCache(tmp_path)
    inputs = {"params": load_actuator(), "op": OperatingPoint(dc_V=2150.0, ac_V=150.0),
              "settings": SweepSettings()}
    assert cache.get("reference", inputs) is None
    cache.put("reference", inputs, {"frequency_Hz": 242.1})
    again = {"params": load_actuator(), "op": OperatingPoint(dc_V=2150.0, ac_V=150.0),
             "settings": SweepSettings()}
    assert cache.get("reference", again) == {"frequency_Hz": 242.1}
    assert (cache.hits, cache.misses) == (1, 1)
    (entry,) = tmp_path.rglob("*.json")
    stored = json.loads(entry.read_text(encoding="utf-8"))
    assert stored["inputs"] == canonical(inputs)
    assert stored["inputs"]["op"]["dc_V"] == 2150.0
    assert stored["version"] == result_cache.CACHE_VERSION
    assert not list(tmp_path.rglob(".tmp-*"))  # written whole, then renamed


def test_a_changed_input_kind_version_or_code_is_another_key(monkeypatch) -> None:
    op = OperatingPoint(dc_V=2150.0, ac_V=150.0)
    base = key_of("reference", {"op": op})
    assert key_of("reference", {"op": OperatingPoint(dc_V=2150.0, ac_V=150.000001)}) != base
    assert key_of("answer", {"op": op}) != base
    assert key_of("reference", {"op": op}) == base  # deterministic
    monkeypatch.setattr(result_cache, "CACHE_VERSION", "labrig-model-cache-test")
    assert key_of("reference", {"op": op}) != base
    monkeypatch.undo()
    monkeypatch.setattr(result_cache, "code_fingerprint", lambda: "other physics")
    assert key_of("reference", {"op": op}) != base


@pytest.mark.parametrize("damage", [b"{not json", b"\xff\xfe", b'{"format": 1}',
                                    b'{"format": 1, "key": "someone else", "kind": "x", '
                                    b'"result": 1}'])
def test_a_damaged_entry_is_computed_again_with_one_note(tmp_path, damage, caplog) -> None:
    cache = ResultCache(tmp_path)
    cache.put("reference", {"a": 1.0}, {"frequency_Hz": 1.0})
    (entry,) = tmp_path.rglob("*.json")
    entry.write_bytes(damage)
    assert cache.get("reference", {"a": 1.0}) is None
    assert len(cache.notes) == 1 and "\n" not in cache.notes[0]
    assert str(entry) in cache.notes[0] and "computing it again" in cache.notes[0]
    cache.put("reference", {"a": 1.0}, {"frequency_Hz": 2.0})  # the recomputed answer
    assert cache.get("reference", {"a": 1.0}) == {"frequency_Hz": 2.0}


def test_an_unwritable_folder_is_a_note_not_a_crash(tmp_path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("not a folder", encoding="utf-8")
    cache = ResultCache(blocker / "cache")
    cache.put("reference", {"a": 1.0}, 1)
    assert cache.notes and "not cached" in cache.notes[0]
    assert cache.get("reference", {"a": 1.0}) is None


def test_a_disabled_cache_stores_nothing(tmp_path) -> None:
    cache = ResultCache(tmp_path, enabled=False)
    cache.put("reference", {"a": 1.0}, 1)
    assert cache.get("reference", {"a": 1.0}) is None
    assert not any(tmp_path.iterdir())
