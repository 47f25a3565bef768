"""Editing actuator TOML text keeps every comment and every other value."""

from __future__ import annotations

import tomllib

import pytest

from labrig.identify.hidden_film import DRAWN, hidden_film_text
from labrig.identify.toml_text import replace_values
from labrig.models import ConfigError

TEXT = """name = "x"  # the film
[material]   # VHB
mu_alpha_Pa = 55000   # branch alpha
J_alpha = 90
[other]
mu_alpha_Pa = 1
"""


def test_values_of_one_table_are_replaced_and_comments_kept() -> None:
    out = replace_values(TEXT, "material", {"mu_alpha_Pa": 60000.5})
    assert "mu_alpha_Pa = 60000.5   # branch alpha" in out
    assert tomllib.loads(out)["other"]["mu_alpha_Pa"] == 1  # another table's key untouched
    assert out.count("#") == TEXT.count("#")


def test_a_key_not_found_is_one_line() -> None:
    with pytest.raises(ConfigError, match=r"tau_v_s not found in \[material\]"):
        replace_values(TEXT, "material", {"tau_v_s": 1.0})


def test_a_hidden_film_draws_every_material_value_and_nothing_else(tmp_path) -> None:
    from labrig.bench.config import shipped_config

    start = (shipped_config("sim.toml").parent / "actuators" / "li2021.toml").read_text()
    a, b = tomllib.loads(start), tomllib.loads(hidden_film_text(start, seed=5))
    for key in DRAWN:
        assert a["material"][key] != b["material"][key]
        assert 0.7 < b["material"][key] / a["material"][key] < 1.4
    assert a["geometry"] == b["geometry"] and a["spring"] == b["spring"]
    assert hidden_film_text(start, seed=5) == hidden_film_text(start, seed=5)  # seeded
