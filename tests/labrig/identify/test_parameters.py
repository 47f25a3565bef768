"""The fit's parameter table against the actuator file it edits."""

from __future__ import annotations

import dataclasses
import math

import pytest

from labrig.identify.parameters import DEFAULT_FREE, PARAMETERS, Film, Scaling, parse_free
from labrig.identify.session_fit import MEASURED
from labrig.models import ActuatorParams, ConfigError, load_actuator

FIELDS = {f.name for f in dataclasses.fields(ActuatorParams)}


def test_every_parameter_and_measured_value_is_an_actuator_field() -> None:
    assert {p.field for p in PARAMETERS.values() if p.field} <= FIELDS
    assert set(MEASURED) <= FIELDS


def test_the_scaling_is_the_log_of_the_ratio_to_the_start() -> None:
    start = Film(load_actuator(), 0.05)
    scaling = Scaling(DEFAULT_FREE, start)
    assert scaling.film(scaling.x0()) == start
    doubled = scaling.values([math.log(2.0)] + [0.0] * (len(DEFAULT_FREE) - 1))
    assert doubled["mu_alpha_Pa"] == pytest.approx(2 * start.params.mu_alpha_Pa)
    lo, hi = scaling.bounds()
    assert all(a < 0 < b for a, b in zip(lo, hi, strict=True))


@pytest.mark.parametrize(
    ("text", "message"),
    [("", "names no parameter"), ("mu_alpha_Pa,mu_alpha_Pa", "named twice"),
     ("nu_Pa", "'nu_Pa': no such parameter")],
)
def test_bad_free_lists_are_one_line(text: str, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        parse_free(text)
