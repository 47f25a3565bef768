"""Resonance and stiffness from statics (model.md §4, items 1, 2, 3 and 6).

- `small_signal`: f = √(∂g/∂λ at the equilibrium)/2π.
- `elm_paper`: the weighted-average equivalent linearisation exactly as published: λ =
  A cos ωt about λ = 0 with A = λ1p, in powers of λ. It linearises about the wrong point,
  which is why it lands far (≈ 60 Hz) from the numerical resonance; kept to show that.
- `elm`: the same averaging about the equilibrium with a vibration amplitude a, giving the
  backbone f(a) that tends to the small-signal value as a → 0.

Stiffness is reported two ways: k_end = (ρΩ/3)ω², the physical stiffness at the free end,
and the paper's convention m·ω² with its 14.08 g mass (3-17).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from labrig.models.averaging import cos_power_averages
from labrig.models.cubic import CubicModel, expand_cubic, local_expansion
from labrig.models.errors import LinearisationError, StretchLimitError
from labrig.models.full import FullModel
from labrig.models.protocol import ActuatorModel
from labrig.models.statics import equilibrium

METHODS = ("small-signal", "elm-paper", "elm")


@dataclass(frozen=True)
class Resonance:
    """A predicted resonance with the stiffness it implies."""

    dc_V: float
    method: str
    model: str
    frequency_hz: float
    stiffness_N_per_m: float  # k_end, at the free end
    stiffness_paper_N_per_m: float  # m ω², the paper's (3-17)
    stretch: float | None = None  # the equilibrium the method linearised about, if any
    amplitude: float | None = None  # stretch amplitude the method assumed, if any
    warnings: tuple[str, ...] = ()


#: What the elm-paper method is (a fact about the method, not a problem with the answer):
#: shown as a note, not a warning.
ELM_PAPER_NOTE = "linearised about stretch 0, not about the equilibrium (as published)"
#: Lines of a result's `warnings` that only describe the method.
METHOD_NOTES = (ELM_PAPER_NOTE,)


def _result(
    model: ActuatorModel, dc_V: float, method: str, omega_sq: float, **extra: object
) -> Resonance:
    p = model.params
    return Resonance(
        dc_V=float(dc_V),
        method=method,
        model=model.name,
        frequency_hz=math.sqrt(omega_sq) / (2.0 * math.pi),
        stiffness_N_per_m=p.end_mass_kg * omega_sq,
        stiffness_paper_N_per_m=p.actuator_mass_kg * omega_sq,
        **extra,  # type: ignore[arg-type]
    )


def small_signal(model: ActuatorModel, dc_V: float, zeta: float | None = None) -> Resonance:
    """Linear vibration about the stable equilibrium (dashpot held at `zeta`)."""
    eq = equilibrium(model, dc_V, zeta)
    return _result(
        model, dc_V, "small-signal", eq.stiffness_per_s2, stretch=eq.stretch, warnings=eq.warnings
    )


def elm_paper(
    model: ActuatorModel, dc_V: float, s: float = 2.0, amplitude: float | None = None
) -> Resonance:
    """The paper's weighted-average equivalent linearisation (§3.2), as published.

    ω² = C2 + (C3⟨λ³⟩ + C4⟨λ⁴⟩)/⟨λ²⟩ with λ = A cos τ, A = λ1p unless given; C1 is dropped.
    For the full model the cubic is its expansion about λ1p, as the paper's was.
    """
    cubic = model if isinstance(model, CubicModel) else expand_cubic(_as_full(model))
    amp = model.params.lambda1_pre if amplitude is None else float(amplitude)
    avg = cos_power_averages(s)
    _, c2, c3, c4 = cubic.coefficients(dc_V)
    omega_sq = c2 + (c3 * amp * avg.c3 + c4 * amp * amp * avg.c4) / avg.c2
    if not omega_sq > 0:
        raise LinearisationError(
            f"elm-paper: ω² = {omega_sq:.4g} s⁻² <= 0 at {dc_V:g} V: "
            "the linearisation gives no frequency"
        )
    return _result(
        model,
        dc_V,
        "elm-paper",
        omega_sq,
        amplitude=amp,
        warnings=(ELM_PAPER_NOTE,),
    )


def elm(
    model: ActuatorModel,
    dc_V: float,
    amplitude: float,
    s: float = 2.0,
    zeta: float | None = None,
) -> Resonance:
    """Equivalent linearisation about the equilibrium with stretch amplitude `amplitude`.

    With x = λ − λ_eq and g ≈ k1 x + k2 x² + k3 x³, the nonlinear part is replaced by α x,
    α = (k2⟨x³⟩ + k3⟨x⁴⟩)/⟨x²⟩ for x = a cos τ: ω² = k1 + α.
    """
    amp = float(amplitude)
    if not amp >= 0:
        raise LinearisationError(f"elm: amplitude {amplitude!r} must be >= 0")
    eq = equilibrium(model, dc_V, zeta)
    lo, hi = model.stretch_domain(eq.zeta)
    if eq.stretch + amp >= hi or eq.stretch - amp <= lo:
        raise StretchLimitError(
            f"elm: stretch {eq.stretch:.4g} ± {amp:.4g} reaches the stretch limit "
            f"({lo:.4g}, {hi:.4g})"
        )
    warnings = list(eq.warnings)
    vlo, vhi = model.valid_range()
    if not vlo <= eq.stretch - amp and eq.stretch + amp <= vhi:
        warnings.append(
            f"{model.name} model: vibration {eq.stretch - amp:.4g}..{eq.stretch + amp:.4g} leaves "
            f"its valid range [{vlo:.4g}, {vhi:.4g}]"
        )
    _, k1, k2, k3 = local_expansion(model, eq.stretch, dc_V, zeta)
    avg = cos_power_averages(s)
    omega_sq = k1 + (k2 * amp * avg.c3 + k3 * amp * amp * avg.c4) / avg.c2
    if not omega_sq > 0:
        raise LinearisationError(
            f"elm: ω² = {omega_sq:.4g} s⁻² <= 0 at {dc_V:g} V, amplitude {amp:g}: "
            "linearisation invalid"
        )
    return _result(
        model,
        dc_V,
        "elm",
        float(omega_sq),
        stretch=eq.stretch,
        amplitude=amp,
        warnings=tuple(warnings),
    )


def _as_full(model: ActuatorModel) -> FullModel:
    if isinstance(model, FullModel):
        return model
    return FullModel(model.params)
