"""Resonance methods by name, so the CLI, the comparison and the scene choice share one table.

Each entry takes a model and an `OperatingPoint` and returns a `Resonance`. The static
methods live in `models.resonance`; dynamic ones (time-integrated sweep, harmonic balance)
register here too, so `labrig model resonance --method NAME` reaches every method alike.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from models.errors import ModelError
from models.protocol import ActuatorModel
from models.resonance import Resonance, elm, elm_paper, small_signal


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


def resonance(method: str, model: ActuatorModel, op: OperatingPoint) -> Resonance:
    """The resonance by the named method; an unknown name is a `ModelError`."""
    try:
        fn = RESONANCE_METHODS[method]
    except KeyError:
        known = ", ".join(sorted(RESONANCE_METHODS))
        raise ModelError(f"unknown method {method!r} (known: {known})") from None
    return fn(model, op)
