"""The method registry: every method reachable by name in any process."""

from __future__ import annotations

import subprocess
import sys

import pytest

from labrig.models import ModelError
from labrig.models.methods import method_named


def test_a_fresh_process_finds_the_dynamic_methods_by_name() -> None:
    """A Dask worker imports only what its task needs; the registry used to answer
    "unknown method" there for harmonic-balance and ode-sweep."""
    for name, module, function in (
        ("harmonic-balance", "labrig.models.harmonic_balance", "hb_resonance"),
        ("ode-sweep", "labrig.models.frequency_sweep", "sweep_resonance"),
    ):
        text = (
            "import importlib\n"
            "from labrig.models.methods import method_named, RESONANCE_METHODS\n"
            f"assert {name!r} not in RESONANCE_METHODS\n"
            f"fn = method_named({name!r})\n"
            f"print(fn is importlib.import_module({module!r}).{function})\n"
        )
        out = subprocess.run([sys.executable, "-c", text], capture_output=True, text=True,
                             check=False, timeout=120)
        assert out.stdout.strip() == "True", out.stderr


def test_an_unknown_name_lists_the_known_ones() -> None:
    with pytest.raises(ModelError, match=r"unknown method 'guess'.*harmonic-balance"):
        method_named("guess")
