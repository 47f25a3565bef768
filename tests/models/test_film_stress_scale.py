"""The optional `material.film_stress_scale` and the paper-consistent preset (issue 15).

Oracles not written here: the paper's own table of equilibria (3.5129 / 3.5762 / 3.6807)
and its published cubic coefficients (3-1), which the 0.98 variant must reproduce and the
stated parameters do not; and the scaling law itself (the scale multiplies μα, μβ and ε
alike, so it must equal a file with those three values scaled).
"""

from __future__ import annotations

import pytest

from labrig.models import (
    ConfigError,
    FullModel,
    equilibrium,
    expand_cubic,
    load_actuator,
    published_cubic,
    small_signal,
)
from labrig.models.parameters import preset_path

PAPER_EQUILIBRIA = {1150.0: 3.5129, 2150.0: 3.5762, 3150.0: 3.6807}


@pytest.fixture(scope="module")
def consistent():
    return load_actuator(preset_path("li2021-paper-consistent"))


def test_the_0p98_variant_reproduces_the_papers_equilibria_and_cubic(li2021, consistent):
    assert consistent.film_stress_scale == 0.98 and li2021.film_stress_scale == 1.0
    full = FullModel(consistent)
    for dc, paper in PAPER_EQUILIBRIA.items():
        assert equilibrium(full, dc).stretch == pytest.approx(paper, abs=8e-4)
        assert equilibrium(FullModel(li2021), dc).stretch < paper - 5e-3  # the stated: off
    pub = published_cubic(consistent)
    computed = expand_cubic(full, 3.0)
    for name in ("C1", "C2", "C2_voltage", "C3", "C4"):
        assert getattr(pub, name) / getattr(computed, name) == pytest.approx(1.0, abs=2.5e-3)


def test_it_lowers_the_small_signal_resonance_by_1p7_hz(li2021, consistent):
    for dc in PAPER_EQUILIBRIA:
        gap = (small_signal(FullModel(li2021), dc).frequency_hz
               - small_signal(FullModel(consistent), dc).frequency_hz)
        assert gap == pytest.approx(1.7, abs=0.05)


def test_the_scale_equals_scaling_both_moduli_and_the_permittivity(tmp_path, li2021):
    text = preset_path().read_text()
    for old, new in (("mu_alpha_Pa = 55000", "mu_alpha_Pa = 53900"),
                     ("mu_beta_Pa = 45000", "mu_beta_Pa = 44100"),
                     ("permittivity_F_per_m = 3.98e-11", "permittivity_F_per_m = 3.9004e-11")):
        assert old in text
        text = text.replace(old, new)
    path = tmp_path / "scaled.toml"
    path.write_text(text)
    by_hand = FullModel(load_actuator(path))
    by_scale = FullModel(load_actuator(preset_path("li2021-paper-consistent")))
    for lam in (3.0, 3.6, 5.0):
        for phi in (0.0, 2150.0, 8000.0):
            assert by_scale.accel(lam, phi, 3.1) == pytest.approx(by_hand.accel(lam, phi, 3.1),
                                                                  rel=1e-12, abs=1e-6)


@pytest.mark.parametrize("value", ["0", "2.0", '"weaker"'])
def test_an_implausible_scale_is_one_line(tmp_path, value):
    text = preset_path().read_text().replace(
        "permittivity_F_per_m = 3.98e-11", f"permittivity_F_per_m = 3.98e-11\n"
        f"film_stress_scale = {value}")
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=r"material\.film_stress_scale = .*must be"):
        load_actuator(path)
