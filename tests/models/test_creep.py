"""Quasi-static creep: relaxation towards ζ = λ, and the drift of the resonance it causes."""

from __future__ import annotations

import numpy as np
import pytest

from labrig.models import ModelError, equilibrium, small_signal
from labrig.models.creep import resonance_after, zeta_after


def test_dashpot_relaxes_towards_the_stretch(full) -> None:
    t = np.array([0.0, 10.0, 55.0, 600.0])
    zeta = zeta_after(full, 2150.0, t)
    assert zeta[0] == pytest.approx(3.0)
    assert np.all(np.diff(zeta) > 0)
    final = equilibrium(full, 2150.0, zeta=zeta[-1]).stretch
    assert zeta[-1] == pytest.approx(final, abs=1e-3)  # relaxed: ζ = λ
    # time constant ≈ 55 s (model.md §2): about 1 − 1/e of the way after that long
    start, end = zeta[0], zeta[-1]
    assert (zeta[2] - start) / (end - start) == pytest.approx(1 - np.exp(-1), abs=0.08)


def test_resonance_drifts_up_as_the_film_creeps(full) -> None:
    fresh = small_signal(full, 2150.0).frequency_hz
    assert resonance_after(full, 2150.0, 0.0).frequency_hz == pytest.approx(fresh)
    later = [resonance_after(full, 2150.0, t).frequency_hz for t in (10.0, 60.0, 600.0)]
    assert fresh < later[0] < later[1] < later[2]
    assert later[0] - fresh == pytest.approx(0.33, abs=0.05)
    assert zeta_after(full, 0.0, [5.0, 0.0]).shape == (2,)
    with pytest.raises(ModelError):
        zeta_after(full, 2150.0, -1.0)
