"""Harmonic balance's start-up at a large drive: the continuation in Φ_AC passes its fold.

At 15 kV + 2000 V AC (a cell of the stability grid) Newton from the equilibrium leaves the
stretch domain at 0.85 f_n, and raising Φ_AC in plain steps stalled at 1406 V: there the
response at 0.85 f_n jumps to a large-amplitude branch close to the Gent lock. The oracle
is time integration written here, with scipy alone (DOP853 on the model's equation of
motion, the dashpot frozen as harmonic balance freezes it), from rest at the equilibrium:
it settles to the periodic solution the start-up must return.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from models.dynamics import start_state
from models.harmonic_balance import HarmonicBalance, _Failed

ZETA_D = 0.02
OMEGA = 0.85  # drive frequency / f_n: where the peak search starts its curve


def _settled_from_rest(model, dc_V: float, ac_V: float, periods: int) -> tuple[float, float]:
    """(½(max − min), max) of λ over the last drive period after `periods` from rest."""
    start = start_state(model, dc_V)
    wn = start.omega_n_rad_s
    w = OMEGA * wn

    def rhs(t: float, y: np.ndarray) -> list[float]:
        phi = dc_V + ac_V * math.sin(w * t)
        return [y[1], -float(model.accel(y[0], phi, start.zeta)) - 2.0 * ZETA_D * wn * y[1]]

    period = 2.0 * math.pi / w
    sol = solve_ivp(rhs, (0.0, periods * period), [start.stretch, 0.0], method="DOP853",
                    rtol=1e-10, atol=1e-12, dense_output=True, max_step=period / 16)
    lam = sol.sol(np.linspace((periods - 1) * period, periods * period, 4001))[0]
    return 0.5 * (lam.max() - lam.min()), float(lam.max())


def test_start_at_a_large_drive_is_the_orbit_time_integration_settles_to(full) -> None:
    dc_V, ac_V = 15000.0, 2000.0
    hb = HarmonicBalance(full, dc_V, ac_V, ZETA_D)
    x_eq = np.zeros(hb.n)
    x_eq[0] = hb.start.stretch
    with pytest.raises(_Failed):  # so the continuation in Φ_AC is what is tested
        hb.solve_at(OMEGA, x_eq)
    x = hb.initial(OMEGA)
    assert hb.drive == 1.0
    assert hb.estimate(x, OMEGA) <= hb.settings.residual_tol
    lam = hb.synth(x, 4096)
    amplitude, top = 0.5 * (lam.max() - lam.min()), float(lam.max())
    # 150 periods from rest: 22 decay times, e^-22 ≈ 3e-10 of the transient left.
    ode_amplitude, ode_top = _settled_from_rest(full, dc_V, ac_V, periods=150)
    assert amplitude > 1.5  # the large branch near the lock, not the small response
    assert amplitude == pytest.approx(ode_amplitude, rel=2e-5)
    assert top == pytest.approx(ode_top, rel=2e-5)
