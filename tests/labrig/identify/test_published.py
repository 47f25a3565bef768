"""The paper's printed resonances as a data set. Oracle: the printed values themselves."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from labrig.identify.published import read_published
from labrig.identify.session_fit import load_problem
from labrig.models import ConfigError, FullModel, load_actuator, small_signal

CSV = Path(__file__).resolve().parents[3] / "configs" / "actuators" / "li2021-published.csv"
START = CSV.parent / "li2021.toml"


def test_series_are_read_with_their_printed_rounding() -> None:
    data = read_published(CSV, load_actuator(START), None)
    by_name = {d.session.split(": ", 1)[1]: d for d in data.datasets}
    fig4 = next(d for n, d in by_name.items() if "Fig. 4" in n)
    assert list(fig4.value) == [239.2, 237.7, 236.7]
    assert fig4.sigma[0] == pytest.approx(0.1 / math.sqrt(12))
    assert fig4.phi_rms_V[0] == pytest.approx(math.sqrt(1150**2 + 150**2 / 2))
    measured = next(d for n, d in by_name.items() if "measured" in n)
    assert measured.sigma[0] == pytest.approx(1 / math.sqrt(12))  # printed as 246


def test_the_fit_of_fig4_reproduces_the_printed_values() -> None:
    free = ("mu_alpha_Pa", "J_alpha", "permittivity_F_per_m")
    result = load_problem(START, [str(CSV)], free, None, "Fig. 4").fit()
    assert all(result.identified(n) for n in free)
    model = FullModel(result.film.params)
    for dc, printed in ((1150, 239.2), (2150, 237.7), (3150, 236.7)):
        f = small_signal(model, math.sqrt(dc**2 + 150**2 / 2)).frequency_hz
        assert abs(f - printed) < 0.05  # within the printing's rounding


def test_an_unknown_series_is_one_line() -> None:
    with pytest.raises(ConfigError, match=r"no series contains 'Fig\. 9'"):
        read_published(CSV, load_actuator(START), "Fig. 9")
