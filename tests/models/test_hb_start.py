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

from labrig.models.dynamics import start_state
from labrig.models.harmonic_balance import HarmonicBalance, _Failed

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


@pytest.mark.parametrize("which", ["full", "cubic"])
def test_drive_column_is_the_residuals_derivative_in_the_drive(which, request) -> None:
    """The bordered matrix's drive column against central differences of the residual
    itself over d (an independent spelling of ∂R/∂d: the residual, not the column)."""
    model = request.getfixturevalue(which)
    hb = HarmonicBalance(model, 2150.0, 150.0, ZETA_D)
    n = hb.n
    rng = np.random.default_rng(7)
    x = np.zeros(n)
    x[0] = hb.start.stretch
    x[1:] = 1e-3 * rng.standard_normal(n - 1)
    system = hb.drive_system(OMEGA)
    y = np.concatenate([x, [0.6]])
    _, big = system.bordered(y, np.ones(n + 1))
    h = 1e-4
    up, down = y.copy(), y.copy()
    up[n] += h
    down[n] -= h
    numeric = (system.residual(up) - system.residual(down)) / (2.0 * h)
    np.testing.assert_allclose(big[:n, n], numeric, rtol=1e-6, atol=1e-9 * abs(numeric).max())


def test_a_failed_start_leaves_the_full_drive_set(full) -> None:
    """Whatever the start-up's continuation tried, a failure leaves d = 1 behind."""
    from labrig.models.errors import NoConvergenceError
    from labrig.models.harmonic_balance import HBSettings

    hb = HarmonicBalance(full, 15000.0, 2000.0, ZETA_D, HBSettings(max_iter=1, max_points=5))
    with pytest.raises(NoConvergenceError):
        hb.initial(OMEGA)
    assert hb.drive == 1.0


class _ProtocolOnly:
    """The full model through exactly the `ActuatorModel` protocol (no `accel_daccel`, the
    one-pass shortcut harmonic balance uses where a model offers it)."""

    def __init__(self, model) -> None:
        self._m = model
        self.name, self.params, self.zeta_default = model.name, model.params, model.zeta_default

    def accel(self, lam, phi_V, zeta=None):
        return self._m.accel(lam, phi_V, zeta)

    def daccel(self, lam, phi_V, zeta=None):
        return self._m.daccel(lam, phi_V, zeta)

    def dashpot_rate(self, lam, zeta):
        return self._m.dashpot_rate(lam, zeta)

    def stretch_domain(self, zeta=None):
        return self._m.stretch_domain(zeta)

    def valid_range(self):
        return self._m.valid_range()


@pytest.mark.parametrize("protocol_only", [False, True])
def test_a_crept_film_s_start_uses_its_own_dashpot_state_throughout(protocol_only) -> None:
    """A start at a crept dashpot state (`start=`, as models.phase_resonance passes it):
    the film crept 60 s at 3.5 kV, then held at 2 kV. At 1 V AC the response is the linear
    resonator's about *that* equilibrium: the harmonic at f is
    |∂g/∂Φ| Φ_AC / |ω_n² − ω² + 2iζ_d ω_n ω| with ω_n² = ∂g/∂λ and ∂g/∂Φ by central
    differences of the model's `accel` at the crept ζ, and the Floquet pair is the damped
    linear resonator's exp(2πs), Ω² s² + 2ζ_d Ω s + 1 = 0. A relaxed film's numbers differ
    by more than the tolerance (checked), so a dashpot state dropped anywhere fails here;
    also for a model that offers only the protocol (g and ∂g/∂λ evaluated apart)."""
    import cmath

    from labrig.models import FullModel, equilibrium, load_actuator
    from labrig.models.creep import zeta_after

    full = FullModel(load_actuator())
    if protocol_only:  # the same film, seen through the protocol alone
        full = _ProtocolOnly(full)
        assert not hasattr(full, "accel_daccel")
    dc_V, ac_V, zeta_d = 2000.0, 1.0, 0.05
    crept = float(zeta_after(full, 3500.0, 60.0)[0])
    start = start_state(full, dc_V, zeta=crept)
    relaxed = start_state(full, dc_V)
    assert abs(start.zeta - relaxed.zeta) > 1e-3 * relaxed.zeta
    assert abs(start.omega_n_rad_s / relaxed.omega_n_rad_s - 1.0) > 5e-3
    eq = equilibrium(full, dc_V, crept)
    dphi = 1.0
    g_phi = (float(full.accel(eq.stretch, dc_V + dphi, crept))
             - float(full.accel(eq.stretch, dc_V - dphi, crept))) / (2.0 * dphi)
    wn = math.sqrt(eq.stiffness_per_s2)
    assert wn == pytest.approx(start.omega_n_rad_s, rel=1e-9)
    hb = HarmonicBalance(full, dc_V, ac_V, zeta_d, start=start)
    for om in (0.9, 1.0, 1.1):
        x = hb.initial(om)
        assert hb.estimate(x, om) <= hb.settings.residual_tol
        # the balance at the crept state holds (to the scale of its amplitude, 1e-5)
        assert np.abs(hb.residual(x, om)).max() < 1e-9
        w = om * wn
        want = abs(g_phi) * ac_V / abs(wn * wn - w * w + 2j * zeta_d * wn * w)
        assert math.hypot(x[1], x[2]) == pytest.approx(want, rel=2e-3)
        assert x[0] == pytest.approx(eq.stretch, abs=1e-3 * want)
        (fl,) = hb.floquet(x, np.array([om]))
        s = complex(-zeta_d, math.sqrt(1.0 - zeta_d * zeta_d)) / om
        expected = sorted([cmath.exp(2 * math.pi * s), cmath.exp(2 * math.pi * s.conjugate())],
                          key=lambda z: z.imag)
        np.testing.assert_allclose(sorted(fl.mu, key=lambda z: z.imag), expected, atol=1e-4)
    # the start-up's continuation in the drive at the crept state (150 V AC): its drive
    # column is the residual's own derivative (the relaxed state's column differs)
    hb = HarmonicBalance(full, dc_V, 150.0, zeta_d, start=start)
    system = hb.drive_system(1.0)
    x = np.zeros(hb.n)
    x[0] = start.stretch
    x[1:] = 1e-3 * np.random.default_rng(7).standard_normal(hb.n - 1)
    y = np.concatenate([x, [0.5]])
    _, big = system.bordered(y, np.ones(hb.n + 1))
    h = 1e-4
    up, down = y.copy(), y.copy()
    up[hb.n] += h
    down[hb.n] -= h
    numeric = (system.residual(up) - system.residual(down)) / (2.0 * h)
    np.testing.assert_allclose(big[: hb.n, hb.n], numeric, rtol=1e-6,
                               atol=1e-9 * abs(numeric).max())
