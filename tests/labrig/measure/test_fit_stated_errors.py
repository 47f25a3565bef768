"""The fit's uncertainties when the stated errors are too large: they are kept, not shrunk.

Decision 0015 (honest fits): the covariance is widened by the reduced χ² when it exceeds 1
(the model or the errors are optimistic) and never narrowed below what the stated errors
give, so an experimenter who states conservative errors gets conservative uncertainties.
Oracle: the true f_r = 242 Hz of the synthetic data over 40 noise seeds. With the errors
stated 4× the true noise, χ²_red ≈ 1/16 and the reported σ(f_r) is the propagation of the
stated errors: about 4× the real spread of the fitted f_r (pulls of spread ≈ 1/4).
"""

from __future__ import annotations

import numpy as np
import pytest

from labrig.measure.fit import fit_resonance, sdof

M_END, M_PAPER = 5.35e-4, 0.01408
TRUE_FR, Q, A, PHI = 242.0, 25.0, 1e-7, 0.2


def _points(seed: int, sigma: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    f = np.linspace(150, 350, 41)
    rng = np.random.default_rng(seed)
    noise = (rng.normal(0, 1, f.shape) + 1j * rng.normal(0, 1, f.shape)) * sigma
    return f, sdof(f, TRUE_FR, Q, A, PHI) + noise, np.full(f.shape, sigma)


def test_errors_stated_four_times_too_large_do_not_shrink_the_uncertainty() -> None:
    sigma = 0.05 * A
    fits = []
    for seed in range(40):
        f, h, s = _points(seed, sigma)
        fits.append(fit_resonance(f, h, 4.0 * s, M_END, M_PAPER, terms=()))
    chi2 = np.median([x.chi2_reduced for x in fits])
    assert chi2 == pytest.approx(1.0 / 16.0, rel=0.3)
    spread = np.std([x.resonance_Hz for x in fits], ddof=1)  # the real scatter of f_r
    reported = np.mean([x.resonance_stderr_Hz for x in fits])
    assert reported / spread == pytest.approx(4.0, rel=0.3)
    pulls = np.array([(x.resonance_Hz - TRUE_FR) / x.resonance_stderr_Hz for x in fits])
    assert np.std(pulls) < 0.4  # conservative: the truth lies well within every stated error
