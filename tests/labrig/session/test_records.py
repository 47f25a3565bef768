"""The `ending` event's text (labrig.session.records.Ending): a sentence, read back exactly."""

from __future__ import annotations

import math

import pytest

from labrig.session.records import Ending


def test_the_ending_reads_as_a_sentence() -> None:
    text = Ending("ramped", "stream", 2300.0, 1.15, 0.0, 0.610352).message()
    assert text.startswith("ramped from 2300 V to 0 V in 1.15 s (streamed on the sample clock)")
    assert "=" not in text and "_V" not in text  # no key=value dialect
    drop = Ending("dropped: overcurrent", "none", 2300.0, 0.0, 2300.0, math.nan).message()
    assert drop.endswith("command 2300 V, HV monitor unreadable")


@pytest.mark.parametrize(
    "ending",
    [
        Ending("ramped", "stream", 2300.0, 1.15, 0.0, 0.610352),
        Ending("ramped", "on-demand", 1234.5, 0.617, -0.25, 1.5e-3),
        Ending("dropped: emergency stop", "none", 3150.0, 0.0, 3150.0, 3149.5),
        Ending("dropped: DAQ unavailable", "none", 0.0, 0.0, math.nan, math.nan),
    ],
)
def test_parse_reads_the_sentence_back(ending: Ending) -> None:
    """Round trip (wiring: message and parse are each other's inverse, to 6 digits)."""
    back = Ending.parse(ending.message())
    assert (back.how, back.via) == (ending.how, ending.via)
    for name in ("from_hv_V", "ramp_s", "commanded_hv_V", "monitor_hv_V"):
        want, got = getattr(ending, name), getattr(back, name)
        assert (math.isnan(want) and math.isnan(got)) or got == pytest.approx(want, rel=1e-6)


def test_files_recorded_before_keep_their_ending() -> None:
    """The key=value form written by earlier versions (text copied from such a file)."""
    old = "ramped (stream): from_hv_V=500 ramp_s=0.25 commanded_hv_V=0 monitor_hv_V=0.5"
    assert Ending.parse(old) == Ending("ramped", "stream", 500.0, 0.25, 0.0, 0.5)
    with pytest.raises(ValueError, match="not an ending"):
        Ending.parse("ramped from somewhere")
