"""Resonance methods by name, so the CLI, the comparison and the scene choice share one table.

Each entry takes a model and an `OperatingPoint` and returns a `Resonance`. The static
methods live in `models.resonance`; dynamic ones (time-integrated sweep, harmonic balance)
register here too, so `labrig model resonance --method NAME` reaches every method alike.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass

from labrig.models.errors import ModelError
from labrig.models.protocol import ActuatorModel
from labrig.models.resonance import Resonance, elm, elm_paper, small_signal


@dataclass(frozen=True)
class OperatingPoint:
    """Where a method is asked for an answer: the drive, damping and averaging options."""

    dc_V: float
    ac_V: float = 0.0
    damping: float = 0.0  # added viscous damping ratio ζ_d (dynamic methods)
    amplitude: float | None = None  # stretch amplitude (elm; elm-paper's A)
    s: float = 2.0  # weight of the paper's phase average


ResonanceMethod = Callable[[ActuatorModel, OperatingPoint], Resonance]

RESONANCE_METHODS: dict[str, ResonanceMethod] = {
    "small-signal": lambda model, op: small_signal(model, op.dc_V),
    "elm-paper": lambda model, op: elm_paper(model, op.dc_V, s=op.s, amplitude=op.amplitude),
    "elm": lambda model, op: elm(
        model, op.dc_V, 0.0 if op.amplitude is None else op.amplitude, s=op.s
    ),
}


def register_method(name: str, method: ResonanceMethod) -> None:
    """Add a method under `name` (dynamic methods register themselves on import)."""
    RESONANCE_METHODS[name] = method


#: Modules whose import registers the dynamic methods (they bring scipy's integrators).
DYNAMIC_METHOD_MODULES = ("labrig.models.frequency_sweep", "labrig.models.harmonic_balance")


def method_named(method: str) -> ResonanceMethod:
    """The method registered under `method`, importing the dynamic methods' modules first
    if need be: a fresh process (a Dask worker) has not imported them, and a registry
    that depended on import order answered "unknown method" there."""
    fn = RESONANCE_METHODS.get(method)
    if fn is None:
        for name in DYNAMIC_METHOD_MODULES:
            importlib.import_module(name)
        fn = RESONANCE_METHODS.get(method)
    if fn is None:
        known = ", ".join(sorted(RESONANCE_METHODS))
        raise ModelError(f"unknown method {method!r} (known: {known})")
    return fn


def resonance(method: str, model: ActuatorModel, op: OperatingPoint) -> Resonance:
    """The resonance by the named method; an unknown name is a `ModelError`."""
    return method_named(method)(model, op)
