"""The card table against NI's X Series User Manual, and against the virtual card."""

from __future__ import annotations

import pytest

from labrig.drivers.cards import CARDS, PXIE_6361, parse_pin
from labrig.drivers.sim.daqmx.card import CardSpec as VirtualCardSpec


@pytest.mark.parametrize("pin", range(8))
def test_differential_pairs_follow_the_x_series_table(pin) -> None:
    """Table 4-2 of the X Series User Manual: DIFF pairs AI <0..7> with AI <8..15>."""
    assert PXIE_6361.ai_lines(pin, "differential") == (pin, pin + 8)
    assert PXIE_6361.ai_pin_problem(pin, "differential") is None
    problem = PXIE_6361.ai_pin_problem(pin + 8, "differential")
    assert problem is not None and f"negative line of ai{pin}" in problem


@pytest.mark.parametrize("terminal", ["rse", "nrse"])
def test_single_ended_modes_use_all_sixteen_lines(terminal) -> None:
    assert all(PXIE_6361.ai_pin_problem(p, terminal) is None for p in range(16))
    assert PXIE_6361.ai_lines(12, terminal) == (12,)
    assert "ai0..ai15" in PXIE_6361.ai_pin_problem(16, terminal)


def test_no_pseudodifferential_mode_and_default_treated_as_differential() -> None:
    assert "no 'pseudodifferential' input mode" in PXIE_6361.ai_pin_problem(0, "pseudodifferential")
    assert PXIE_6361.ai_lines(3, "default") == (3, 11)
    assert PXIE_6361.ai_pin_problem(9, "default") is not None


def test_rates_and_resolution() -> None:
    """1 MS/s aggregate over scanned channels, 2 MS/s on one (Table 4-5); 16 bit on ±10 V."""
    assert PXIE_6361.max_ai_rate_Hz(1) == 2e6
    assert PXIE_6361.max_ai_rate_Hz(3) == pytest.approx(1e6 / 3)
    assert PXIE_6361.ai_lsb_V == pytest.approx(20.0 / 65536)
    assert PXIE_6361.ao_pin_problem(1) is None and "ao0..ao1" in PXIE_6361.ao_pin_problem(2)


def test_the_virtual_card_has_the_same_channels_and_rates_wiring() -> None:
    """The virtual card takes these facts from drivers/cards.py (wiring only: one source);
    if that link broke, the config check and the virtual device would disagree about what
    the bench file may ask."""
    virtual = VirtualCardSpec()
    card = CARDS[virtual.product_type]
    assert (virtual.n_ai, virtual.n_ao) == (card.ai_single_ended, card.ao_channels)
    assert virtual.ai_max_single_rate_Hz == card.ai_max_single_rate_Hz
    assert virtual.ai_max_aggregate_rate_Hz == card.ai_max_aggregate_rate_Hz
    assert virtual.ao_max_rate_1ch_Hz == card.ao_max_rate_1ch_Hz
    assert max(virtual.ai_ranges_V) == card.ai_max_V and max(virtual.ao_ranges_V) == card.ao_max_V


@pytest.mark.parametrize(
    ("text", "kind", "pin"),
    [("ai0", "ai", 0), ("AI15", "ai", 15), (" ao1 ", "ao", 1), ("ai2:4", "ai", None),
     ("ao0", "ai", None), ("ai", "ai", None), ("ai-1", "ai", None)],
)
def test_pin_names(text, kind, pin) -> None:
    assert parse_pin(text, kind) == pin
