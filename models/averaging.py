"""The paper's weighted phase average (§3.2) of powers of cos τ.

⟨F⟩ = s² ∫₀^∞ τ e^{−sτ} F(τ) dτ, so ⟨1⟩ = 1 and ⟨cos kτ⟩ = s²(s² − k²)/(s² + k²)².
As s → 0 the weight spreads over many periods and ⟨·⟩ tends to the plain period average.
"""

from __future__ import annotations

from dataclasses import dataclass


def weighted_cos(k: int, s: float) -> float:
    """⟨cos kτ⟩ under the weight s²τe^{−sτ}."""
    s2, k2 = s * s, float(k * k)
    return s2 * (s2 - k2) / (s2 + k2) ** 2


@dataclass(frozen=True)
class CosPowers:
    """⟨cos²τ⟩, ⟨cos³τ⟩, ⟨cos⁴τ⟩ for one weight parameter s."""

    s: float
    c2: float
    c3: float
    c4: float


def cos_power_averages(s: float) -> CosPowers:
    """Averages of cos², cos³ and cos⁴ through their multiple-angle forms."""
    if not s > 0:
        raise ValueError(f"weight parameter s = {s!r} must be > 0")
    w1, w2, w3, w4 = (weighted_cos(k, s) for k in (1, 2, 3, 4))
    return CosPowers(
        s=s,
        c2=(1.0 + w2) / 2.0,
        c3=(3.0 * w1 + w3) / 4.0,
        c4=(3.0 + 4.0 * w2 + w4) / 8.0,
    )
