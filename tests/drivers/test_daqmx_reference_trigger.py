"""Where the virtual card's reference-triggered record starts: at the trigger, as NI documents.

NI-DAQmx (reference triggers): a finite acquisition with a reference trigger keeps
`pretrigger_samples` samples before the trigger and the rest of `samps_per_chan` from the
trigger on, so sample `pretrigger_samples` of the record is the first sample at or after
the trigger. A digital edge at time t is sample ⌈(t − t0)·rate⌉ of the acquisition; an
analog edge is the first sample that reaches the level.

The length of the record cannot show where it starts, so the signal tells each sample's
index: AI0 reads `SCALE_V` × the number of the AI clock edge (a ramp, one step per sample),
and the card runs on a clock the test moves (no sleeps: the edge's time is exact). Reads
return what is there at once (`read_all_avail_samp`): a record placed late is incomplete
when the test reads, so it fails at once rather than waiting for a clock that never moves.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st
from nidaqmx.constants import READ_ALL_AVAILABLE, AcquisitionType, Edge, Slope

from tests.drivers.served_card import DEVICE, ServedCard

FS = 10_000.0
SCALE_V = 1e-4  # per sample: the first 40 000 samples stay inside AI0's ±5 V
RECORD = 100


class SampleCounter:
    """A signal source whose AI pins read SCALE_V × the index of each AI clock edge (the
    card converts the edges in order, so a running count is the index)."""

    def __init__(self) -> None:
        self.converted = 0

    def __call__(self, ao_V: np.ndarray, ai_pins: Sequence[int]) -> np.ndarray:
        n = ao_V.shape[1]
        ramp = (self.converted + np.arange(n)) * SCALE_V
        self.converted += n
        return np.vstack([ramp for _ in ai_pins])


class Card(ServedCard):
    """A virtual card with the ramp source and the manual clock, served on loopback."""

    def __init__(self) -> None:
        super().__init__(SampleCounter(), start_s=100.0)


@pytest.fixture
def card() -> Iterator[Card]:
    c = Card()
    try:
        yield c
    finally:
        c.close()


def _sample_numbers(data: list[float]) -> np.ndarray:
    return np.rint(np.asarray(data) / SCALE_V).astype(int)


def _digital_record(card: Card, pretrigger: int, polled_s: float, edge_s: float) -> np.ndarray:
    """Start a 100-sample record with `pretrigger` samples on PFI8, read the card (no trigger
    yet) `polled_s` after the start, raise PFI8 at `edge_s`: the sample numbers read."""
    ai, do = card.task(), card.task()
    do.do_channels.add_do_chan(f"{DEVICE}/port2/line0")  # PFI8
    do.write(False)
    ai.ai_channels.add_ai_voltage_chan(f"{DEVICE}/ai0")
    ai.timing.cfg_samp_clk_timing(FS, sample_mode=AcquisitionType.FINITE, samps_per_chan=RECORD)
    ai.triggers.reference_trigger.cfg_dig_edge_ref_trig("PFI8", pretrigger_samples=pretrigger)
    ai.in_stream.read_all_avail_samp = True  # a read returns what is there, never waits
    t0 = card.clock.now_s
    ai.start()
    card.clock.now_s = t0 + polled_s
    assert not ai.is_task_done()  # the card is brought up to now: a block without a trigger
    card.clock.now_s = t0 + edge_s
    do.write(True)
    card.clock.now_s = t0 + edge_s + 2 * RECORD / FS  # the post-trigger samples are in
    data = ai.read(READ_ALL_AVAILABLE)
    ai.stop()
    return _sample_numbers(data)


def test_the_record_after_a_late_digital_edge_starts_at_the_edge(card: Card) -> None:
    """The card was read 200 samples in without a trigger; the edge at 23.45 ms is sample
    235: the record is samples 205 … 304, its sample 30 is 235 (the earlier defect put the
    trigger 200 samples later)."""
    got = _digital_record(card, pretrigger=30, polled_s=0.020, edge_s=0.02345)
    edge = math.ceil(0.02345 * FS)
    assert edge == 235
    np.testing.assert_array_equal(got, np.arange(edge - 30, edge - 30 + RECORD))


# no "explain" phase: its tracer makes each example's gRPC server start take seconds
@settings(
    max_examples=40,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
    phases=(Phase.explicit, Phase.reuse, Phase.generate, Phase.shrink),
)
@given(
    pretrigger=st.integers(2, 90),
    polled=st.integers(0, 400),
    after=st.integers(1, 400),
    fraction=st.floats(0.01, 0.99),
)
def test_property_the_record_starts_where_the_digital_trigger_was(
    pretrigger: int, polled: int, after: int, fraction: float
) -> None:
    """For any pretrigger count, any read before the edge and any edge after the pretrigger
    samples: the record is the `RECORD` consecutive samples from ⌈(t − t0)·rate⌉ −
    pretrigger on (the edge at a fraction of a sample period rounds up to the next edge)."""
    polled_samples = max(polled, pretrigger)
    edge_s = (polled_samples + after + fraction) / FS
    card = Card()  # a fresh card per example: its sample count starts at 0
    try:
        got = _digital_record(card, pretrigger, polled_samples / FS, edge_s)
    finally:
        card.close()
    edge = math.ceil(edge_s * FS - 1e-9)
    np.testing.assert_array_equal(got, np.arange(edge - pretrigger, edge - pretrigger + RECORD))


def test_the_record_of_an_analog_reference_trigger_starts_at_the_level_crossing(card) -> None:
    """AI0 rises one SCALE_V per sample; a rising edge at 0.03005 V is first reached by
    sample 301 (0.0301 V): the record's sample 30 is sample 301."""
    ai = card.task()
    ai.ai_channels.add_ai_voltage_chan(f"{DEVICE}/ai0")
    ai.timing.cfg_samp_clk_timing(FS, sample_mode=AcquisitionType.FINITE, samps_per_chan=RECORD)
    ai.triggers.reference_trigger.cfg_anlg_edge_ref_trig(
        f"{DEVICE}/ai0", pretrigger_samples=30, trigger_slope=Slope.RISING, trigger_level=0.03005
    )
    ai.in_stream.read_all_avail_samp = True
    t0 = card.clock.now_s
    ai.start()
    card.clock.now_s = t0 + 0.020  # 200 samples: read once before the crossing
    assert not ai.is_task_done()
    card.clock.now_s = t0 + 0.050
    got = _sample_numbers(ai.read(READ_ALL_AVAILABLE))
    np.testing.assert_array_equal(got, np.arange(301 - 30, 301 - 30 + RECORD))


def _digital_record_with(card: Card, edge: Edge, levels: Sequence[tuple[float, bool]],
                         pretrigger: int = 30) -> np.ndarray:
    """A 100-sample record with `pretrigger` samples on `edge` of PFI8, PFI8 driven through
    `levels` (time after the start, level) with no other call to the card between them,
    read 50 ms after the start: the sample numbers read."""
    ai, do = card.task(), card.task()
    do.do_channels.add_do_chan(f"{DEVICE}/port2/line0")  # PFI8
    do.write(False)
    ai.ai_channels.add_ai_voltage_chan(f"{DEVICE}/ai0")
    ai.timing.cfg_samp_clk_timing(FS, sample_mode=AcquisitionType.FINITE, samps_per_chan=RECORD)
    ai.triggers.reference_trigger.cfg_dig_edge_ref_trig(
        "PFI8", pretrigger_samples=pretrigger, trigger_edge=edge
    )
    ai.in_stream.read_all_avail_samp = True
    t0 = card.clock.now_s
    ai.start()
    for at_s, level in levels:
        card.clock.now_s = t0 + at_s
        do.write(level)
    card.clock.now_s = t0 + 0.050
    data = ai.read(READ_ALL_AVAILABLE)
    ai.stop()
    return _sample_numbers(data)


def test_an_edge_among_the_pretrigger_samples_is_ignored_when_a_later_block_holds_it(
    card,
) -> None:
    """DAQmx ignores a reference trigger that comes before the pretrigger samples are in:
    an edge at sample 10.5 (30 pretrigger samples) is ignored even though the block the
    card converts next begins before it was looked for; the next rising edge, at 150.5,
    is the trigger (sample 151: the record 121 … 220)."""
    got = _digital_record_with(
        card, Edge.RISING, [(0.00105, True), (0.0020, False), (0.01505, True)]
    )
    np.testing.assert_array_equal(got, np.arange(121, 121 + RECORD))


def test_a_falling_edge_reference_trigger_is_the_falling_edge(card) -> None:
    """A reference trigger on the falling edge ignores the rising one (sample 50.5) and
    fires at the falling one (80.5, so sample 81): the record is 51 … 150."""
    got = _digital_record_with(card, Edge.FALLING, [(0.00505, True), (0.00805, False)])
    np.testing.assert_array_equal(got, np.arange(51, 51 + RECORD))


def test_an_edge_exactly_on_a_sample_clock_edge_is_that_sample(card) -> None:
    """NI-DAQmx: the reference trigger's sample is the first at or after the trigger: an
    edge exactly at the time of sample 235 (23.5 ms) is sample 235 itself, so with 30
    pretrigger samples the record is 205 … 304."""
    got = _digital_record(card, pretrigger=30, polled_s=0.020, edge_s=235 / FS)
    np.testing.assert_array_equal(got, np.arange(205, 205 + RECORD))
