"""The fit judges itself and follows what the SDOF form misses: creep, hardening.

Oracles: synthetic data from known parameters (and known trajectories in time), the
textbook runs-test numbers, and the full model's harmonic balance (models/, an independent
implementation of the physics) for the hardening term.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from labrig.cli import main
from labrig.measure.fit import (
    CREEP_UNRESOLVED,
    MODEL_MISMATCH,
    OK,
    FitError,
    fit_resonance,
    runs_test_p,
    sdof,
)
from labrig.models import FullModel, load_actuator, small_signal
from labrig.models.harmonic_balance import response_at

#: The frequencies an adaptive sweep visits at 2150 V (coarse pass, cluster, refinement),
#: in the order it visits them.
ADAPTIVE_HZ = (
    21.8, 55.1, 108.3, 374.4, 401.0, 427.7, 454.3, 480.9,
    169.4, 193.6, 205.7, 217.8, 229.9, 236.0, 242.0, 248.1, 254.1, 266.2, 278.3, 290.4,
    314.6, 230.5, 236.6, 240.2, 242.7, 245.1, 248.8, 254.8,
)  # fmt: skip


def _noisy(h: np.ndarray, rel: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    sigma = rel * np.abs(h)
    noise = (rng.normal(size=h.shape) + 1j * rng.normal(size=h.shape)) * sigma
    return h + noise, sigma


def test_a_clean_sdof_is_ok_with_chi2_near_one_and_no_added_terms() -> None:
    f = np.linspace(150.0, 350.0, 41)
    h, s = _noisy(sdof(f, 242.0, 10.0, 1.2e-6, 3.0), 2e-4, seed=1)
    fit = fit_resonance(f, h, s, 1.0, 1.0)
    assert fit.status == OK and fit.status_reason == ""
    assert 0.6 < fit.chi2_reduced < 1.6 and fit.dof == 2 * 41 - 4
    assert fit.terms == ()
    assert abs(fit.resonance_Hz - 242.0) < 4 * fit.resonance_stderr_Hz


def test_standard_errors_too_small_for_the_scatter_are_a_model_mismatch() -> None:
    f = np.linspace(150.0, 350.0, 41)
    h, s = _noisy(sdof(f, 242.0, 10.0, 1.2e-6, 3.0), 2e-3, seed=2)
    fit = fit_resonance(f, h, s / 4, 1.0, 1.0, terms=())  # claims 4× less noise than present
    assert fit.status == MODEL_MISMATCH and "χ²_red" in fit.status_reason
    assert fit.chi2_reduced == pytest.approx(16, rel=0.4)
    # the uncertainties widen with χ²: about what the true noise gives
    honest = fit_resonance(f, h, s, 1.0, 1.0, terms=())
    assert fit.resonance_stderr_Hz == pytest.approx(honest.resonance_stderr_Hz, rel=0.3)


def test_runs_test_against_the_textbook_numbers() -> None:
    # 10 positive then 10 negative: 2 runs where 11 are expected; σ² = 10·9/19
    z = (2 - 11) / math.sqrt(10 * 9 / 19)
    assert runs_test_p(np.r_[np.ones(10), -np.ones(10)]) == pytest.approx(
        0.5 * math.erfc(-z / math.sqrt(2)), rel=1e-9
    )
    assert runs_test_p(np.tile([1.0, -1.0], 10)) > 0.99  # alternating: as many runs as can be
    assert runs_test_p(np.ones(9)) is None  # too few to say


def _creeping(seed: int, terms: tuple[str, ...] | None = None):
    """Adaptive-order points of a resonance creeping like the virtual bench's film:
    f_r(t) = 243.1 − 1.2·e^{−t/55 s}, one point every 0.75 s from t = 7 s."""
    f = np.array(ADAPTIVE_HZ)
    t = 7.0 + 0.75 * np.arange(f.size)
    fr_t = 243.1 - 1.2 * np.exp(-t / 55.0)
    r = f / fr_t
    h, s = _noisy(1.2e-6 * np.exp(3j) / (1 - r * r + 1j * r / 10.0), 2e-4, seed)
    span = (t[0] - 0.2, t[-1] + 0.2)
    fit = fit_resonance(f, h, s, 1.0, 1.0, time_s=t, terms=terms, time_span_s=span)
    middle = 0.5 * (span[0] + span[1])
    return fit, float(243.1 - 1.2 * np.exp(-middle / 55.0))


def test_a_creeping_resonance_is_followed_and_stated_at_the_middle_of_the_sweep() -> None:
    """Oracle: the creep law the points were made with, at the fit's stated time."""
    fit, truth = _creeping(seed=3)
    assert "creep" in fit.terms and fit.drift_modelled and not fit.single_pass
    assert fit.reference_time_s == pytest.approx(0.5 * sum(fit.time_span_s))
    assert fit.status == OK
    assert abs(fit.resonance_Hz - truth) < 3 * fit.resonance_stderr_Hz
    assert fit.drift_Hz_per_s == pytest.approx(1.2 / 55 * math.exp(-18.1 / 55), rel=0.2)
    # the plain SDOF cannot describe the same data, and says so
    plain, _ = _creeping(seed=3, terms=())
    assert plain.status == MODEL_MISMATCH
    assert abs(plain.resonance_Hz - truth) > 10 * plain.resonance_stderr_Hz / math.sqrt(
        max(plain.chi2_reduced, 1.0)
    )


def test_a_drift_in_a_single_pass_is_flagged_not_averaged() -> None:
    """The same creep, but the points in frequency order (a uniform sweep): the drift while
    the sweep crosses the resonance looks like the response's shape."""
    f = np.array(sorted(ADAPTIVE_HZ))
    t = 7.0 + 0.75 * np.arange(f.size)
    r = f / (243.1 - 1.2 * np.exp(-t / 55.0))
    h, s = _noisy(1.2e-6 * np.exp(3j) / (1 - r * r + 1j * r / 10.0), 2e-4, seed=3)
    fit = fit_resonance(f, h, s, 1.0, 1.0, time_s=t, terms=("creep",))
    assert fit.single_pass and not fit.drift_modelled
    assert fit.status == CREEP_UNRESOLVED and "single pass" in fit.status_reason


def test_hardening_term_recovers_the_small_amplitude_natural_frequency_of_the_full_model() -> None:
    """The full model's harmonic balance at 2150 V + 150 V AC, ζ_d = 0.05: the plain SDOF
    reads 0.024 Hz high (the film hardens at 1.8 mm), the fit with its hardening term
    returns the natural frequency under the drive (its mean square softens the film by
    C2ᵥ·Φ_AC²/2 in ω², the paper's C2ᵥ: 0.0073 Hz) to 0.002 Hz."""
    params = load_actuator()
    full = FullModel(params)
    f = np.array(sorted(ADAPTIVE_HZ))
    _, samples = response_at(full, 2150.0, 150.0, f, damping=0.05)
    c = np.array([p.points[0].coefficients[1] - 1j * p.points[0].coefficients[2] for p in samples])
    h = c * params.L1_m / (-1j * 150.0)  # displacement per volt, relative to Φ_AC sin ωt
    s = 2e-4 * np.abs(h)  # the virtual bench's noise level (the HV monitor's)
    f0 = small_signal(full, 2150.0).frequency_hz
    softening = 12.4574e-3 * 150.0**2 / 2 / (8 * math.pi**2 * f0)
    plain = fit_resonance(f, h, s, 1.0, 1.0, amplitude_m=np.abs(h) * 150.0, terms=())
    hard = fit_resonance(f, h, s, 1.0, 1.0, amplitude_m=np.abs(h) * 150.0)
    assert plain.resonance_Hz - f0 > 0.02
    assert "hardening" in hard.terms
    assert hard.resonance_Hz == pytest.approx(f0 - softening, abs=0.002)


def test_a_delay_between_the_two_paths_is_found_and_does_not_bias_the_resonance() -> None:
    """A 100 µs lag of the displacement path (a laser's sampling cycle) is a linear phase
    the constant φ0 cannot absorb: the fit adds its delay term and recovers f_r."""
    f = np.array(sorted(ADAPTIVE_HZ))
    lagged = sdof(f, 242.0, 10.0, 1.2e-6, 3.0) * np.exp(-2j * math.pi * f * 100e-6)
    h, s = _noisy(lagged, 2e-4, seed=5)
    fit = fit_resonance(f, h, s, 1.0, 1.0)
    assert "delay" in fit.terms and fit.delay_s == pytest.approx(100e-6, rel=0.05)
    assert fit.status == OK and abs(fit.resonance_Hz - 242.0) < 3 * fit.resonance_stderr_Hz
    plain = fit_resonance(f, h, s, 1.0, 1.0, terms=())
    assert plain.status == MODEL_MISMATCH


def test_bad_arrays_are_refused_with_the_reason() -> None:
    f = np.linspace(200.0, 280.0, 9)
    h = sdof(f, 242.0, 10.0, 1e-6, 0.0)
    with pytest.raises(FitError, match="differ in length"):
        fit_resonance(f, h, np.full(9, 1e-9), 1.0, 1.0, time_s=np.arange(8.0))
    with pytest.raises(FitError, match="time span"):
        fit_resonance(
            f, h, np.full(9, 1e-9), 1.0, 1.0, time_s=np.arange(9.0), time_span_s=(1.0, 5.0)
        )


def test_sweep_json_reports_chi2_fit_status_and_warnings(capsys, tmp_path) -> None:
    out = tmp_path / "s.h5"
    args = ["sweep", "--sim", "--dc-V", "2150", "--ac-V", "150", "--start-Hz", "225", "--stop-Hz",
            "260"]
    assert main([*args, "--points", "8", "--out", str(out), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert isinstance(data["chi2_reduced"], float) and data["chi2_reduced"] > 0
    assert data["fit_status"] in (OK, MODEL_MISMATCH, CREEP_UNRESOLVED)
    assert isinstance(data["warnings"], list) and isinstance(data["fit_terms"], list)
