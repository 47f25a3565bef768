"""Decompose the gap between our full model and the paper's numerical sweep (issue 15).

Prints every figure of docs/models.md, "Where the gap to the paper's numbers comes from",
computed here from the shipped actuator files (the paper's stated parameters, and the same
actuator with `material.film_stress_scale = 0.98`). The paper's printed values are only
compared against, never used in a computation.

    .venv/bin/python tools/paper_gap.py          # about half a minute
"""

from __future__ import annotations

import math

from labrig.models import FullModel, load_actuator
from labrig.models.creep import resonance_after
from labrig.models.harmonic_balance import find_peak
from labrig.models.parameters import preset_path
from labrig.models.resonance import small_signal
from labrig.models.statics import equilibrium

DC_VOLTS = (1150.0, 2150.0, 3150.0)
#: The paper's printed numbers (Li et al. 2021): its numerical sweep (Hz) and λ_eq table.
PAPER_SWEEP_HZ = (239.2, 237.7, 236.7)
PAPER_STRETCH = (3.5129, 3.5762, 3.6807)
#: Unstated damping that would fit the level of the remainder (issue 15), and the AC drive.
DAMPING, AC_VOLTS = 0.10, 150.0
#: "Full creep": long beside the dashpot's ≈ 55 s time constant.
CREEP_S = 1000.0


def main() -> None:
    stated = FullModel(load_actuator())
    weaker = FullModel(load_actuator(preset_path("li2021-paper-consistent")))
    print(f"{'DC V':>6} {'λ paper':>8} {'λ ours':>8} {'λ 0.98':>8} {'f ours':>8} "
          f"{'f 0.98':>8} {'Δscale':>7} {'paper':>6} {'remain':>7} {'HB ζ0.1':>8} "
          f"{'linear':>7}")
    rows = []
    for dc, f_paper, lam_paper in zip(DC_VOLTS, PAPER_SWEEP_HZ, PAPER_STRETCH, strict=True):
        f1 = small_signal(stated, dc).frequency_hz
        f98 = small_signal(weaker, dc).frequency_hz
        hb = find_peak(weaker, dc, AC_VOLTS, DAMPING).freq_hz
        linear = f98 * math.sqrt(1.0 - 2.0 * DAMPING**2)
        rows.append((f1, f98, hb))
        print(f"{dc:6.0f} {lam_paper:8.4f} {equilibrium(stated, dc).stretch:8.4f} "
              f"{equilibrium(weaker, dc).stretch:8.4f} {f1:8.2f} {f98:8.2f} {f1 - f98:7.2f} "
              f"{f_paper:6.1f} {f98 - f_paper:7.2f} {hb:8.2f} {linear:7.2f}")
    print(f"drop 1150 -> 3150 V: paper {PAPER_SWEEP_HZ[0] - PAPER_SWEEP_HZ[2]:.2f} Hz, ours "
          f"{rows[0][0] - rows[2][0]:.2f}, at 0.98 {rows[0][1] - rows[2][1]:.2f}, HB ζ_d 0.1 "
          f"at 0.98 {rows[0][2] - rows[2][2]:.2f}")
    for zeta in (0.02, DAMPING):  # what Fig. 4's peak would show at each damping
        peak = find_peak(weaker, 2150.0, AC_VOLTS, zeta)
        width = 2.0 * zeta * rows[1][1]  # half-power width of the damped linear peak
        print(f"2150 V, ζ_d {zeta:g}: peak amplitude Δλ {peak.amplitude:.3f}, half-power "
              f"width ≈ 2ζ_d f_n = {width:.0f} Hz")
    crept = resonance_after(stated, 2150.0, CREEP_S).frequency_hz
    print(f"2150 V after {CREEP_S:g} s of creep (small-signal, stated parameters): "
          f"{crept:.2f} Hz (relaxed {rows[1][0]:.2f} Hz; experiment 246 Hz)")


if __name__ == "__main__":
    main()
