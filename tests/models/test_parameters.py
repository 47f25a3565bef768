"""Actuator TOML loading, derived quantities and validation."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from labrig.models import ConfigError, load_actuator
from labrig.models.parameters import preset_path
from tests.toml_cases import leaf_keys, replace_line, wrong_kind

PRESET = preset_path().read_text()


def test_derived_quantities_match_model_md(li2021) -> None:
    assert li2021.L2_m == pytest.approx(15.2 * math.pi * 1e-3, rel=1e-12)
    assert li2021.volume_m3 == pytest.approx(1.33706e-6, rel=1e-5)
    assert li2021.film_mass_kg == pytest.approx(1.6045e-3, rel=1e-4)
    assert li2021.prestretch_force_N == pytest.approx(24.03, abs=0.005)
    assert li2021.spring_precompression == pytest.approx(0.6)
    assert li2021.generalised_mass_kg_m2 == pytest.approx(
        li2021.density_kg_per_m3 * li2021.volume_m3 * li2021.L1_m**2 / 3
    )


def test_given_L2_overrides_the_winding(other) -> None:
    assert other.L2_m == 0.030
    assert other.published_cubic is None


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "actuator.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    ("old", "new", "expected"),
    [
        ("L1_m = 0.014", "", "geometry.L1_m is missing"),
        ("L1_m = 0.014", "L1_m = 0.014\nL1_mm = 14", "geometry.L1_mm: unknown key"),
        ("L1_m = 0.014", 'L1_m = "fourteen"', "geometry.L1_m = 'fourteen': must be a finite"),
        ("L3_m = 0.001", "L3_m = -0.001", "geometry.L3_m = -0.001: must be a finite number >="),
        ("lambda1 = 3.0", "lambda1 = 1.0", "prestretch.lambda1 = 1.0: must be a finite number > 1"),
        ("lambda1 = 3.0", "lambda1 = 9.0", "exceeds the Gent limit"),
        ("J_alpha = 90", "J_alpha = 0", "material.J_alpha = 0: must be a finite number >= 1"),
        ("turns = 6", "turns = 2.5", "geometry.turns = 2.5: must be a whole number >= 1"),
        ("turns = 6", "turns = true", "geometry.turns = True: must be a whole number"),
        ("[mass]", "[masses]", "table [mass] is missing"),
    ],
)
def test_bad_values_give_one_line_naming_file_key_value(tmp_path, old, new, expected) -> None:
    assert old in PRESET
    path = _write(tmp_path, PRESET.replace(old, new, 1))
    with pytest.raises(ConfigError) as info:
        load_actuator(path)
    message = str(info.value)
    assert expected in message
    assert str(path) in message
    assert "\n" not in message


def test_syntax_error_and_missing_file(tmp_path) -> None:
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_actuator(_write(tmp_path, "name = "))
    with pytest.raises(ConfigError, match="cannot read the file"):
        load_actuator(tmp_path / "nope.toml")


ACTUATOR_KEYS = leaf_keys(PRESET)


@pytest.mark.parametrize(
    ("line", "dotted", "key", "value"), ACTUATOR_KEYS, ids=[k[1] for k in ACTUATOR_KEYS]
)
def test_every_actuator_key_refuses_a_value_of_the_wrong_kind(
    tmp_path, line, dotted, key, value
) -> None:
    path = _write(tmp_path, replace_line(PRESET, line, f"{key} = {wrong_kind(value)}"))
    with pytest.raises(ConfigError) as info:
        load_actuator(path)
    assert f"{dotted} = " in str(info.value) and str(path) in str(info.value)


def test_a_binary_file_is_one_clear_error(tmp_path) -> None:
    path = tmp_path / "session.h5"
    path.write_bytes(b"\x89HDF\r\n\x1a\n\xff\xfe")
    with pytest.raises(ConfigError, match="not a text file"):
        load_actuator(path)


def test_every_plausible_range_is_documented_and_holds_the_papers_value(li2021) -> None:
    """docs/configuration.md tabulates each range; the paper's actuator lies inside all."""
    from labrig.models.actuator_bounds import RANGES

    docs = (Path(__file__).parents[2] / "docs" / "configuration.md").read_text()
    values = {
        "geometry.L1_m": li2021.L1_m,
        "geometry.L3_m": li2021.L3_m,
        "geometry.L2_m": li2021.L2_m,
        "geometry.spring_radius_m": li2021.spring_radius_m,
        "geometry.turns": li2021.turns,
        "geometry.films": li2021.films,
        "prestretch.lambda1": li2021.lambda1_pre,
        "prestretch.lambda2": li2021.lambda2_pre,
        "spring.stiffness_N_per_m": li2021.spring_stiffness_N_per_m,
        "material.density_kg_per_m3": li2021.density_kg_per_m3,
        "material.mu_alpha_Pa": li2021.mu_alpha_Pa,
        "material.mu_beta_Pa": li2021.mu_beta_Pa,
        "material.J_alpha": li2021.J_alpha,
        "material.J_beta": li2021.J_beta,
        "material.tau_v_s": li2021.tau_v_s,
        "material.permittivity_F_per_m": li2021.permittivity_F_per_m,
        "material.breakdown_field_V_per_m": li2021.breakdown_field_V_per_m,
        "mass.actuator_kg": li2021.actuator_mass_kg,
    }
    assert set(values) == set(RANGES)
    for key, r in RANGES.items():
        assert f"`{key}`" in docs or f"`{key.rsplit('.', 1)[1]}`" in docs, key
        assert r.why and r.lo < r.hi
        assert r.lo <= values[key] <= r.hi, key
