"""Vibrations carry the film's limits: an orbit past the film's stretch limit, or about an
equilibrium beyond its breakdown field, is flagged "not physical" (decision 0024).

Oracles: the Gent lock solved here by scipy from its definition (I1 − 3 = J with λ2 held);
the orbit's largest stretch from scipy's own time integration of harmonic balance's orbit;
the field from Φ·λ1·λ2/L3 with the equilibrium's stretch found here by brentq.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from labrig.models.comparison import Answer, CompareSettings, Reference, answer, row_of
from labrig.models.dynamics import start_state
from labrig.models.errors import StretchLimitError
from labrig.models.frequency_sweep import SweepSettings
from labrig.models.harmonic_balance import find_peak, response_at
from labrig.models.methods import OperatingPoint
from labrig.models.statics import (
    NOT_PHYSICAL,
    film_stretch_limit,
    is_physical,
    orbit_limit_warnings,
)


def _lock(params) -> float:
    """λ1 where λ1² + λ2² + 1/(λ1λ2)² − 3 = J_alpha, by brentq (not the package's formula)."""
    l2, J = params.lambda2_pre, params.J_alpha
    return brentq(lambda l1: l1 * l1 + l2 * l2 + 1.0 / (l1 * l2) ** 2 - 3.0 - J, 1.0, 100.0,
                  xtol=1e-14)


def test_the_film_limit_is_95_percent_of_the_gent_lock_solved_independently(li2021) -> None:
    assert film_stretch_limit(li2021) == pytest.approx(0.95 * _lock(li2021), rel=1e-12)


def test_an_orbit_is_flagged_from_the_limit_on(li2021) -> None:
    limit = 0.95 * _lock(li2021)
    assert orbit_limit_warnings(li2021, limit * (1 - 1e-9)) == ()
    (warning,) = orbit_limit_warnings(li2021, limit * (1 + 1e-9))
    assert warning.startswith(NOT_PHYSICAL) and "orbit's largest stretch" in warning


def test_a_peak_the_film_survives_carries_no_flag(full) -> None:
    peak = find_peak(full, 5000.0, 500.0, 0.02)  # field ≈ 100 MV/m, stretch ≤ 6.1
    assert is_physical(peak.curve.warnings)


def test_a_peak_above_the_breakdown_voltage_is_flagged_with_the_field(full, li2021) -> None:
    dc = 15000.0
    lam = brentq(lambda x: float(full.accel(x, dc, li2021.lambda1_pre)), 4.0, 8.0, xtol=1e-13)
    field_MV_m = dc * lam * li2021.lambda2_pre / li2021.L3_m / 1e6
    assert field_MV_m > li2021.breakdown_field_V_per_m / 1e6  # 518 MV/m against 200
    peak = find_peak(full, dc, 500.0, 0.02)
    beyond = [w for w in peak.curve.warnings if w.startswith(NOT_PHYSICAL)]
    assert any(f"{field_MV_m:.4g} MV/m" in w and "breakdown" in w for w in beyond), beyond


def test_the_peak_search_that_passes_the_film_limit_says_so_and_scipy_confirms(
        full, li2021) -> None:
    """7.5 kV + 1.2 kV AC (field at rest 176 MV/m, inside the film): the curve climbs into
    the Gent lock with no turning point below the film's limit. Harmonic balance's stable
    orbit a little past the frequency it names, integrated by scipy from its own state,
    does pass the limit: the claim is the equation of motion's, not the truncation's."""
    dc, ac, zeta_d = 7500.0, 1200.0, 0.02
    with pytest.raises(StretchLimitError, match="film's stretch limit") as err:
        find_peak(full, dc, ac, zeta_d)
    passed_hz = float(re.search(r"before it\) at ([\d.]+) Hz", str(err.value)).group(1))
    target = passed_hz + 2.0
    start = start_state(full, dc)
    omega_n = start.omega_n_rad_s
    # the curve from where the peak search starts it (0.85 f_n) up to the target
    _, samples = response_at(full, dc, ac, [0.85 * omega_n / (2.0 * math.pi), target], zeta_d)
    (orbit,) = [p for p in samples[-1].points if p.stable]
    lam0, rate0 = orbit.state_at_phase_zero()
    w = 2.0 * math.pi * target
    period = 2.0 * math.pi / w

    def rhs(t: float, y: np.ndarray) -> list[float]:
        phi = dc + ac * math.sin(w * t)
        return [y[1], -float(full.accel(y[0], phi, start.zeta)) - 2.0 * zeta_d * omega_n * y[1]]

    periods = 30
    sol = solve_ivp(rhs, (0.0, periods * period), [lam0, rate0], method="DOP853", rtol=1e-11,
                    atol=1e-12, dense_output=True, max_step=period / 64)
    last = sol.sol(np.linspace((periods - 1) * period, periods * period, 20001))[0]
    assert last.max() >= 0.95 * _lock(li2021)


def test_the_ode_sweep_above_the_breakdown_voltage_is_not_physical_in_the_comparison(
        full) -> None:
    op = OperatingPoint(dc_V=15000.0, ac_V=500.0, damping=0.05)
    coarse = SweepSettings(freq_tol_hz=1.0, amplitude_rtol=1e-3)
    got = answer("ode-sweep", full, op, CompareSettings(sweep=coarse))
    assert got.status == "not-physical" and "breakdown" in got.reason


def test_row_of_wiring_a_reference_beyond_the_film_marks_every_answer() -> None:
    """Wiring only: the statuses are set here, not computed."""
    ref = Reference(15000.0, 500.0, 0.02, 571.9, 1.0, "not-physical",
                    "not physical: the true field 518 MV/m is beyond ...", SweepSettings())
    ans = Answer("small-signal", "full", 15000.0, 500.0, 0.02, 540.0, 1e-5, "ok")
    row = row_of(ans, ref)
    assert row.status == "not-physical" and row.reason.startswith("the reference: ")
    assert row.error_Hz == pytest.approx(540.0 - 571.9)
