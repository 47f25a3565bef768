"""The full model's terms compiled for harmonic balance against the model's numpy methods.

`hb_compiled.full_accel`, `full_accel_daccel` and `full_daccel` (one loop over the samples)
against `FullModel.accel` and `FullModel.daccel`, written separately in numpy (the branch
stresses from `_alpha`/`_beta`, the derivative in its own closed form), over stretches from
near the lower domain edge to near the Gent lock, drives across the DC range with AC on
top, and dashpot states off the pre-stretch. Then the harmonic-balance peak with the
compiled path against the same search with the numpy path (same code otherwise: wiring).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from labrig.models import FullModel, load_actuator
from labrig.models.harmonic_balance import HarmonicBalance, find_peak
from labrig.models.hb_compiled import full_accel, full_accel_daccel, full_daccel


@pytest.fixture(scope="module")
def model() -> FullModel:
    return FullModel(load_actuator())


def _samples(model: FullModel, zeta: float, size: int) -> tuple[np.ndarray, np.ndarray]:
    lo, hi = model.stretch_domain(zeta)
    lam = np.linspace(lo + 0.02 * (hi - lo), hi - 0.002 * (hi - lo), size)
    sin = np.sin(2.0 * math.pi * np.arange(size) / size)
    return lam, sin


@pytest.mark.parametrize("zeta_factor", [1.0, 0.97, 1.05])
@pytest.mark.parametrize(("dc_V", "ac_V"), [(0.0, 150.0), (2150.0, 800.0), (7500.0, 2000.0)])
def test_compiled_terms_are_the_numpy_model_s(model, zeta_factor, dc_V, ac_V) -> None:
    zeta = model.zeta_default * zeta_factor
    lam, sin = _samples(model, zeta, 257)
    phi = dc_V + ac_V * sin
    scale = 1.0 / 1.7e6
    g_ref = model.accel(lam, phi, zeta) * scale
    dg_ref = model.daccel(lam, phi, zeta) * scale
    c = model.kernel_constants
    g = full_accel(lam, sin, dc_V, ac_V, zeta, c, scale)
    g2, dg = full_accel_daccel(lam, sin, dc_V, ac_V, zeta, c, scale)
    np.testing.assert_array_equal(g, g2)
    # the two numpy forms themselves differ by rounding near the lock (large quotients)
    np.testing.assert_allclose(g, g_ref, rtol=1e-11, atol=1e-11 * np.abs(g_ref).max())
    np.testing.assert_allclose(dg, dg_ref, rtol=1e-11, atol=1e-11 * np.abs(dg_ref).max())
    # the 2-D form, rows sharing the drive
    rows = np.stack([lam, lam[::-1]])
    np.testing.assert_allclose(
        full_daccel(rows, phi, zeta, c, scale),
        model.daccel(rows, phi, zeta) * scale,
        rtol=1e-11,
        atol=1e-11 * np.abs(dg_ref).max(),
    )


def test_the_full_model_takes_the_compiled_path_and_others_do_not(model) -> None:
    assert HarmonicBalance(model, 2150.0, 800.0, 0.02)._constants is not None

    class Patched(FullModel):  # a subclass may change accel: the numpy path, its own
        pass

    assert HarmonicBalance(Patched(model.params), 2150.0, 800.0, 0.02)._constants is None


@pytest.mark.parametrize(("dc_V", "ac_V"), [(2500.0, 800.0), (5000.0, 800.0)])
def test_peak_by_the_compiled_terms_is_the_numpy_path_s_wiring(
    model, dc_V, ac_V, monkeypatch
) -> None:
    """The same search on both paths (wiring): the same peak to rounding, same nodes."""
    fast = find_peak(model, dc_V, ac_V, 0.02)
    init = HarmonicBalance.__init__

    def numpy_path(self, *args, **kwargs) -> None:
        init(self, *args, **kwargs)
        self._constants = None

    monkeypatch.setattr(HarmonicBalance, "__init__", numpy_path)
    slow = find_peak(model, dc_V, ac_V, 0.02)
    assert fast.freq_hz == pytest.approx(slow.freq_hz, abs=1e-6)
    assert fast.amplitude == pytest.approx(slow.amplitude, rel=1e-9)
    assert len(fast.curve.points) == len(slow.curve.points)
    assert fast.curve.folds_hz == pytest.approx(slow.curve.folds_hz, abs=1e-5)
