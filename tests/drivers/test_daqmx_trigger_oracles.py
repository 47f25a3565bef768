"""The virtual card's analog and digital triggers against NI-DAQmx's documented semantics.

NI-DAQmx Help ("Analog Edge Triggering", "Analog Window Triggering", "Reference
Triggers"): an analog edge trigger occurs when the source crosses the level in the chosen
direction (with hysteresis, a rising trigger re-arms only once the signal has been below
level − hysteresis, a falling one above level + hysteresis); a window trigger when the
signal enters (or leaves) the window bottom..top; a start trigger's first sample is the
first one at or after the trigger; a reference trigger's record holds `pretrigger` samples
before the first sample at or after the trigger, then the rest of `samps_per_chan`.

The signal tells each sample's index: every AI pin reads OFFSET + SLOPE × the number of
the conversion (a ramp; the card converts the clock edges in order), so the sample at
which a level is first met is known before the test runs, and the card's clock is moved
by the test (no sleeps: every edge time is exact).
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence

import nidaqmx
import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st
from nidaqmx.constants import (
    READ_ALL_AVAILABLE,
    AcquisitionType,
    Edge,
    Level,
    Slope,
    TriggerType,
    WindowTriggerCondition1,
)
from nidaqmx.system.watchdog import DOExpirationState, WatchdogTask

from tests.drivers.served_card import DEVICE, ServedCard

FS = 10_000.0
STEP_V = 1e-3  # per sample
RECORD = 50

#: no "explain" phase (its tracer makes each example's gRPC server start take seconds)
PROPERTY = settings(
    max_examples=15,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
    phases=(Phase.explicit, Phase.reuse, Phase.generate, Phase.shrink),
)


class Ramp:
    """AI pins read offset + slope × the conversion's index (and ai1 the negated ramp)."""

    def __init__(self, offset_V: float, slope_V: float) -> None:
        self.offset_V, self.slope_V = offset_V, slope_V
        self.converted = 0

    def value(self, index: int | np.ndarray) -> float | np.ndarray:
        return self.offset_V + self.slope_V * index

    def __call__(self, ao_V: np.ndarray, ai_pins: Sequence[int]) -> np.ndarray:
        ramp = self.value(self.converted + np.arange(ao_V.shape[1]))
        self.converted += ao_V.shape[1]
        return np.vstack([ramp if pin != 1 else -ramp for pin in ai_pins])


class Card(ServedCard):
    def __init__(
        self, offset_V: float = -2.0, slope_V: float = STEP_V, max_chunk: int | None = None
    ) -> None:
        self.source = Ramp(offset_V, slope_V)
        kw = {} if max_chunk is None else {"max_chunk": max_chunk}
        super().__init__(self.source, start_s=50.0, **kw)

    def ai(self, channels: str = "ai0") -> nidaqmx.Task:
        ai = self.task()
        ai.ai_channels.add_ai_voltage_chan(f"{DEVICE}/{channels}", min_val=-10.0, max_val=10.0)
        ai.timing.cfg_samp_clk_timing(FS, sample_mode=AcquisitionType.FINITE, samps_per_chan=RECORD)
        ai.in_stream.read_all_avail_samp = True  # a read returns what is there, never waits
        return ai

    def run(self, ai: nidaqmx.Task, *polls_s: float, end_s: float = 1.0) -> np.ndarray:
        """Start, bring the card up to each poll time (no trigger need be there), then read
        what is there at `end_s`: the record's first channel as sample numbers (the
        conversions since the start)."""
        t0, base = self.clock.now_s, self.source.converted
        ai.start()
        for poll in polls_s:
            self.clock.now_s = t0 + poll
            ai.is_task_done()
        self.clock.now_s = t0 + end_s
        data = np.atleast_2d(np.asarray(ai.read(READ_ALL_AVAILABLE)))
        ai.stop()
        index = np.rint((data[0] - self.source.offset_V) / self.source.slope_V).astype(int)
        return index - base


@pytest.fixture
def card() -> Iterator[Card]:
    c = Card()
    try:
        yield c
    finally:
        c.close()


def _first_at_or_above(card: Card, level_V: float) -> int:
    """The first conversion whose value is >= level (the ramp's own arithmetic)."""
    k = math.ceil((level_V - card.source.offset_V) / card.source.slope_V - 1e-9)
    while card.source.value(k) < level_V:
        k += 1
    while k > 0 and card.source.value(k - 1) >= level_V:
        k -= 1
    return k


# -- analog reference triggers: where the record starts ---------------------------------------
@PROPERTY
@given(pretrigger=st.integers(2, 45), after=st.integers(1, 600), poll=st.integers(0, 700))
def test_property_the_record_starts_where_the_analog_trigger_was(
    pretrigger: int, after: int, poll: int
) -> None:
    """For any pretrigger count, any crossing after the pretrigger samples (the signal is
    still below the level when they are in) and any read of the card before or after it:
    the record is the RECORD consecutive samples from the crossing's sample − pretrigger on."""
    card = Card()
    try:
        crossing = pretrigger + after
        level = card.source.value(crossing) - 0.5 * STEP_V  # first met by sample `crossing`
        ai = card.ai()
        ai.triggers.reference_trigger.cfg_anlg_edge_ref_trig(
            f"{DEVICE}/ai0",
            pretrigger_samples=pretrigger,
            trigger_slope=Slope.RISING,
            trigger_level=level,
        )
        got = card.run(ai, poll / FS)
    finally:
        card.close()
    start = crossing - pretrigger
    np.testing.assert_array_equal(got, np.arange(start, start + RECORD))


def test_a_crossing_inside_the_pretrigger_samples_is_not_the_trigger(card: Card) -> None:
    """The ramp crosses the level at sample 5, but 20 pretrigger samples come first: DAQmx
    ignores a reference trigger until they are in, and the ramp never crosses again, so
    the record never comes. A crossing at sample 21 (one after them) is the trigger."""
    for crossing, want in ((5, np.array([])), (21, np.arange(1, 1 + RECORD))):
        ai = card.ai()
        ai.triggers.reference_trigger.cfg_anlg_edge_ref_trig(
            f"{DEVICE}/ai0",
            pretrigger_samples=20,
            trigger_slope=Slope.RISING,
            trigger_level=card.source.value(card.source.converted + crossing) - 0.5 * STEP_V,
        )
        np.testing.assert_array_equal(card.run(ai, 0.001, 0.0015), want)


def test_a_falling_reference_trigger_on_the_negated_ramp(card: Card) -> None:
    """ai1 reads the negated ramp (falling): a falling edge at −(value(300)) + ½ step is
    first met by sample 300, with the trigger source named by its physical channel."""
    ai = card.ai("ai0:1")
    level = -card.source.value(300) + 0.5 * STEP_V
    ai.triggers.reference_trigger.cfg_anlg_edge_ref_trig(
        f"/{DEVICE}/ai1",
        pretrigger_samples=10,
        trigger_slope=Slope.FALLING,
        trigger_level=level,
    )
    np.testing.assert_array_equal(card.run(ai, 0.01), np.arange(290, 290 + RECORD))


def test_a_rising_trigger_arms_only_below_level_minus_hysteresis() -> None:
    """The ramp starts 5 mV below the level: without hysteresis it is armed at once and
    fires where it reaches the level; with 10 mV of hysteresis it never went below
    level − 10 mV, so it never arms and no record comes (the read finds nothing)."""
    for hyst_V, want in ((0.0, np.arange(10 - 3, 10 - 3 + RECORD)), (0.010, np.array([]))):
        card = Card(offset_V=0.0)
        try:
            ai = card.ai()
            trig = ai.triggers.reference_trigger
            trig.cfg_anlg_edge_ref_trig(
                f"{DEVICE}/ai0",
                pretrigger_samples=3,
                trigger_slope=Slope.RISING,
                trigger_level=0.0095,
            )
            trig.anlg_edge_hyst = hyst_V
            got = card.run(ai, 0.005)
        finally:
            card.close()
        np.testing.assert_array_equal(got, want)


def test_a_falling_trigger_arms_only_above_level_plus_hysteresis() -> None:
    """Falling ramp (negative slope) from 0 V, level −9.5 mV: armed at once without
    hysteresis; with 10 mV it needs the signal above +0.5 mV first, which it never is."""
    for hyst_V, want in ((0.0, np.arange(7, 7 + RECORD)), (0.010, np.array([]))):
        card = Card(offset_V=0.0, slope_V=-STEP_V)
        try:
            ai = card.ai()
            trig = ai.triggers.reference_trigger
            trig.cfg_anlg_edge_ref_trig(
                f"{DEVICE}/ai0",
                pretrigger_samples=3,
                trigger_slope=Slope.FALLING,
                trigger_level=-0.0095,
            )
            trig.anlg_edge_hyst = hyst_V
            got = card.run(ai, 0.005)
        finally:
            card.close()
        np.testing.assert_array_equal(got, want)


def test_hysteresis_rearms_a_rising_trigger_that_started_above_its_level() -> None:
    """The ramp starts above level − hysteresis but below the level... then a second,
    independent check: starting 20 mV below a 10 mV hysteresis arms it and the crossing
    itself (not the arming sample) is the trigger."""
    card = Card(offset_V=-0.020)
    try:
        ai = card.ai()
        trig = ai.triggers.reference_trigger
        trig.cfg_anlg_edge_ref_trig(
            f"{DEVICE}/ai0",
            pretrigger_samples=3,
            trigger_slope=Slope.RISING,
            trigger_level=0.0005,
        )
        trig.anlg_edge_hyst = 0.010
        got = card.run(ai, 0.002)
    finally:
        card.close()
    np.testing.assert_array_equal(got, np.arange(21 - 3, 21 - 3 + RECORD))


@pytest.mark.parametrize(
    ("when", "bottom_V", "first"),
    [
        # entering −1.5005 … −1.3995 V from below: first inside at sample 500 (−1.500 V)
        (WindowTriggerCondition1.ENTERING_WINDOW, -1.5005, 500),
        # leaving −2.0005 … −1.3995 V, inside from the start: first outside at 601 (−1.399 V)
        (WindowTriggerCondition1.LEAVING_WINDOW, -2.0005, 601),
    ],
)
def test_a_window_reference_trigger_enters_or_leaves_the_window(
    card, when, bottom_V, first
) -> None:
    ai = card.ai()
    ai.triggers.reference_trigger.cfg_anlg_window_ref_trig(
        f"{DEVICE}/ai0",
        window_top=-1.3995,
        window_bottom=bottom_V,
        pretrigger_samples=10,
        trigger_when=when,
    )
    got = card.run(ai, 0.02, 0.055)
    np.testing.assert_array_equal(got, np.arange(first - 10, first - 10 + RECORD))


def test_a_trigger_on_an_unwired_apfi_terminal_never_comes(card: Card) -> None:
    """APFI0 is not a channel of the task and nothing drives it here (0 V): a rising edge
    at +1 V never occurs, the record never completes and the read finds nothing."""
    ai = card.ai()
    ai.triggers.reference_trigger.cfg_anlg_edge_ref_trig(
        "APFI0", pretrigger_samples=5, trigger_slope=Slope.RISING, trigger_level=1.0
    )
    assert len(card.run(ai, 0.01)) == 0
    ai2 = card.ai()
    ai2.triggers.reference_trigger.cfg_anlg_edge_ref_trig(  # falling through −1 V: neither
        "APFI0", pretrigger_samples=5, trigger_slope=Slope.FALLING, trigger_level=-1.0
    )
    assert len(card.run(ai2, 0.01)) == 0


# -- analog start triggers: where the acquisition starts ------------------------------------
@PROPERTY
@given(
    crossing=st.integers(1, 900),
    chunk=st.sampled_from([None, 7, 64]),
    polls=st.lists(st.integers(0, 1000), max_size=3),
)
def test_property_an_analog_start_trigger_starts_at_the_crossing(
    crossing: int, chunk: int | None, polls: list[int]
) -> None:
    """The first sample is the first that meets the level, however the card is polled
    while it waits and however it converts (in chunks of any size)."""
    card = Card(max_chunk=chunk)
    try:
        ai = card.ai()
        ai.triggers.start_trigger.cfg_anlg_edge_start_trig(
            f"{DEVICE}/ai0", Slope.RISING, card.source.value(crossing) - 0.5 * STEP_V
        )
        got = card.run(ai, *sorted(p / FS for p in polls))
    finally:
        card.close()
    np.testing.assert_array_equal(got, np.arange(crossing, crossing + RECORD))


def test_an_analog_start_trigger_keeps_waiting_until_its_crossing(card: Card) -> None:
    """Before the crossing (sample 400 = 40 ms) the task has no samples; the record's clock
    then runs from the crossing's own time (t0 + 40 ms): 2.5 ms after it, 25 samples are
    in, although the card found the crossing 5 samples into the block it converted."""
    ai = card.ai()
    ai.triggers.start_trigger.cfg_anlg_edge_start_trig(
        f"{DEVICE}/ai0", Slope.RISING, card.source.value(400) - 0.5 * STEP_V
    )
    t0 = card.clock.now_s
    ai.start()
    card.clock.now_s = t0 + 0.0395
    assert ai.in_stream.total_samp_per_chan_acquired == 0
    card.clock.now_s = t0 + 0.0425
    assert ai.in_stream.total_samp_per_chan_acquired == 25
    card.clock.now_s = t0 + 0.0450  # 50 samples after the crossing: the whole record
    assert ai.in_stream.total_samp_per_chan_acquired == RECORD
    idx = np.rint((np.asarray(ai.read(RECORD)) - card.source.offset_V) / STEP_V).astype(int)
    np.testing.assert_array_equal(idx, np.arange(400, 400 + RECORD))
    ai.stop()


def test_a_window_start_trigger_fires_on_entering(card: Card) -> None:
    ai = card.ai()
    ai.triggers.start_trigger.cfg_anlg_window_start_trig(
        window_top=-1.6995,
        window_bottom=-1.7505,
        trigger_source=f"{DEVICE}/ai0",
        trigger_when=WindowTriggerCondition1.ENTERING_WINDOW,
    )
    np.testing.assert_array_equal(card.run(ai, 0.01), np.arange(250, 250 + RECORD))


# -- digital start triggers ---------------------------------------------------------------
def _digital_start(
    card: Card, edge: Edge, levels: Sequence[tuple[float, bool]], terminal: str = "PFI3"
) -> float:
    """Arm a finite AI task on PFI3's `edge`, drive PFI3 through `levels` (time after the
    start, level), and return the time of the record's first sample after the start
    (from the waveform's t0)."""
    ai, do = card.ai(), card.task()
    do.do_channels.add_do_chan(f"{DEVICE}/port1/line3")  # PFI3
    do.write(edge == Edge.RISING)  # the idle level: the first change is the other edge
    ai.triggers.start_trigger.cfg_dig_edge_start_trig(terminal, edge)
    t0 = card.clock.now_s
    ai.start()
    for at, level in levels:
        card.clock.now_s = t0 + at
        do.write(level)
    card.clock.now_s = t0 + 1.0
    acquired = ai.in_stream.total_samp_per_chan_acquired
    ai.stop()
    return acquired


def test_a_digital_start_trigger_fires_on_its_own_edge_only(card: Card) -> None:
    """A falling-edge trigger ignores the rising edge and starts at the falling one; a
    rising-edge trigger fired by a rising one; both record the whole record."""
    assert _digital_start(card, Edge.FALLING, [(0.01, True), (0.02, False)]) == RECORD
    assert _digital_start(card, Edge.FALLING, [(0.01, True)]) == 0  # no falling edge yet
    assert _digital_start(card, Edge.RISING, [(0.01, False)]) == 0
    assert _digital_start(card, Edge.RISING, [(0.01, False), (0.03, True)]) == RECORD
    # the terminal by its full name, as DAQmx also accepts it
    assert (
        _digital_start(card, Edge.RISING, [(0.01, False), (0.03, True)], f"/{DEVICE}/PFI3")
        == RECORD
    )


@pytest.mark.parametrize("source", ["Xdrive", "xDRIVE", f"{DEVICE}/ai1", f"/{DEVICE}/AI1"])
def test_an_analog_trigger_source_is_the_channel_by_its_name_or_its_terminal(source) -> None:
    """DAQmx names an analog trigger source by the virtual channel's name or by its
    physical channel, in any case: ai1 (named "Xdrive") reads the negated ramp, so the
    falling trigger there fires where it, not ai0, crosses the level."""
    card = Card()
    try:
        ai = card.task()
        ai.ai_channels.add_ai_voltage_chan(f"{DEVICE}/ai0", min_val=-10.0, max_val=10.0)
        ai.ai_channels.add_ai_voltage_chan(
            f"{DEVICE}/ai1", name_to_assign_to_channel="Xdrive", min_val=-10.0, max_val=10.0
        )
        ai.timing.cfg_samp_clk_timing(FS, sample_mode=AcquisitionType.FINITE, samps_per_chan=RECORD)
        ai.in_stream.read_all_avail_samp = True
        ai.triggers.reference_trigger.cfg_anlg_edge_ref_trig(
            source,
            pretrigger_samples=10,
            trigger_slope=Slope.FALLING,
            trigger_level=-card.source.value(300) + 0.5 * STEP_V,
        )
        got = card.run(ai, 0.01)
    finally:
        card.close()
    np.testing.assert_array_equal(got, np.arange(290, 290 + RECORD))


def test_samples_are_acquired_from_the_crossing_at_the_clocks_pace(card: Card) -> None:
    """NI's sample clock: at time t after the start, the edges 0 … ⌊t·rate⌋ − 1 have come
    (an edge exactly at t included). With the crossing at sample 40, polled at every
    sample (and half-way between), the task holds exactly the samples from the crossing
    up to now: 0 before it, then one more per clock period."""
    crossing = 40
    ai = card.ai()
    ai.triggers.start_trigger.cfg_anlg_edge_start_trig(
        f"{DEVICE}/ai0", Slope.RISING, card.source.value(crossing) - 0.5 * STEP_V
    )
    t0 = card.clock.now_s
    ai.start()
    for half in range(0, 2 * (crossing + 20)):
        p = half / 2
        card.clock.now_s = t0 + p / FS
        edges = math.floor(p)
        want = min(RECORD, max(0, edges - crossing))
        assert ai.in_stream.total_samp_per_chan_acquired == want, p
    idx = np.rint((np.asarray(ai.read(19)) - card.source.offset_V) / STEP_V).astype(int)
    np.testing.assert_array_equal(idx, np.arange(crossing, crossing + 19))
    ai.stop()


class Failing(Ramp):
    """A source that fails (the plant cannot answer) once it has converted `after`."""

    def __init__(self, after: int) -> None:
        super().__init__(-2.0, STEP_V)
        self.after = after

    def __call__(self, ao_V: np.ndarray, ai_pins: Sequence[int]) -> np.ndarray:
        if self.converted + ao_V.shape[1] > self.after:
            raise RuntimeError("plant gone")
        return super().__call__(ao_V, ai_pins)


def test_a_source_failing_while_a_start_trigger_waits_fails_the_task_with_201003() -> None:
    """The plant fails while the card converts the trigger channel: the task fails with
    DAQmx's "device cannot be accessed" (−201003) naming the cause, and is done."""
    card = Card()
    card.device.source = Failing(after=100)
    try:
        ai = card.ai()
        ai.triggers.start_trigger.cfg_anlg_edge_start_trig(f"{DEVICE}/ai0", Slope.RISING, 5.0)
        ai.start()
        card.clock.now_s += 0.05
        with pytest.raises(nidaqmx.DaqError) as err:
            ai.read(10)
        assert err.value.error_code == -201003
        # the card's own record of the failure names the cause
        assert "\n\nThe virtual bench failed: plant gone\n\n" in str(card.device.task("t0").error)
    finally:
        card.close()


def test_a_start_trigger_on_an_unconverted_apfi_terminal_never_fires(card: Card) -> None:
    """APFI0 reads 0 V here: a rising edge through −1 V needs it below −1 V first (never),
    so the acquisition never starts, however long the card runs."""
    ai = card.ai()
    ai.triggers.start_trigger.cfg_anlg_edge_start_trig("APFI0", Slope.RISING, -1.0)
    assert len(card.run(ai, 0.01, 0.5)) == 0


class Sawtooth(Ramp):
    """offset + slope × (index mod period): one rising crossing of any level per period."""

    def __init__(self, period: int) -> None:
        super().__init__(-2.0, STEP_V)
        self.period = period

    def __call__(self, ao_V: np.ndarray, ai_pins: Sequence[int]) -> np.ndarray:
        index = (self.converted + np.arange(ao_V.shape[1])) % self.period
        self.converted += ao_V.shape[1]
        return np.vstack([self.value(index) for _ in ai_pins])


def _retriggered(card: Card, buffer: int) -> tuple[nidaqmx.Task, float]:
    """A retriggerable 50-sample acquisition on a 200-sample sawtooth crossing the level at
    sample 50 of each period, with a `buffer`-sample buffer, started: (task, start time)."""
    card.device.source = Sawtooth(200)
    ai = card.ai()
    ai.triggers.start_trigger.cfg_anlg_edge_start_trig(
        f"{DEVICE}/ai0", Slope.RISING, card.device.source.value(50) - 0.5 * STEP_V
    )
    ai.triggers.start_trigger.retriggerable = True
    ai.in_stream.input_buf_size = buffer
    t0 = card.clock.now_s
    ai.start()
    return ai, t0


def test_a_retriggerable_analog_start_trigger_restarts_at_each_crossing() -> None:
    """A 200-sample sawtooth crosses the level at sample 50 of every period: each 50-sample
    record starts at a crossing (50, 250, 450: the one at 100…199 is missed, the signal
    is above the level until it falls back), and is complete 50 samples after it (the
    card polled every 10 samples, as a reading program would)."""
    card = Card()
    acquired = {}
    try:
        ai, t0 = _retriggered(card, buffer=1000)  # (the default: one record) three records
        for k in range(1, 61):
            card.clock.now_s = t0 + 10 * k / FS
            acquired[10 * k] = ai.in_stream.total_samp_per_chan_acquired
        data = np.asarray(ai.read(150, timeout=0.0))
        ai.stop()
    finally:
        card.close()
    index = np.rint((data + 2.0) / STEP_V).astype(int)
    np.testing.assert_array_equal(index, np.tile(np.arange(50, 100), 3))
    assert [acquired[s] for s in (50, 100, 250, 300, 450, 500, 600)] == [
        0,
        50,
        50,
        100,
        100,
        150,
        150,
    ]


class Unwired:
    """A source that drives no AI pin (`wired` says so)."""

    def wired(self, pin: int) -> bool:
        return False

    def __call__(self, ao_V: np.ndarray, ai_pins: Sequence[int]) -> np.ndarray:
        return np.zeros((len(ai_pins), ao_V.shape[1]))


def test_an_analog_start_trigger_on_a_simulated_unwired_channel_fires() -> None:
    """With unwired pins reading NI's simulated sine, a rising trigger through its middle
    fires and the first sample is at or above the level."""
    card = Card()
    card.device.unwired_ai = "simulated"
    card.device.source = Unwired()
    try:
        ai = card.ai()
        ai.triggers.start_trigger.cfg_anlg_edge_start_trig(f"{DEVICE}/ai0", Slope.RISING, 0.0)
        ai.start()
        card.clock.now_s += 0.2
        data = np.asarray(ai.read(RECORD, timeout=0.0))
        ai.stop()
    finally:
        card.close()
    assert data.shape == (RECORD,) and data[0] >= 0.0


def test_a_retriggered_record_into_a_buffer_full_of_unread_samples_is_200279() -> None:
    """Retriggerable, a 100-sample buffer, 50-sample records, nothing read: the first two
    records fill it; the third trigger finds no room, and DAQmx fails the acquisition
    with −200279 (the application is not keeping up) rather than overwriting unread
    samples, so even a read of the most recent samples reports it."""
    card = Card()
    try:
        ai, t0 = _retriggered(card, buffer=100)
        for k in range(1, 45):  # polled every 10 samples: two records fill the buffer
            card.clock.now_s = t0 + 10 * k / FS
            assert not ai.is_task_done()
        card.clock.now_s = t0 + 460 / FS  # the third crossing (450) has come
        ai.in_stream.relative_to = nidaqmx.constants.ReadRelativeTo.MOST_RECENT_SAMPLE
        ai.in_stream.offset = -10
        with pytest.raises(nidaqmx.DaqError) as err:
            ai.read(10, timeout=0.0)
        assert err.value.error_code == -200279
    finally:
        card.close()


def test_every_clock_edge_is_converted_once_however_late_the_card_is_polled() -> None:
    """The signal source (the plant) steps once per AI clock edge: brought to sample 600
    in one call, a retriggerable acquisition has converted exactly 600 samples, and its
    three records are still the 50 samples from each crossing (50, 250, 450): the samples
    after a record, converted in the block that held its crossing, are where the trigger
    is looked for next."""
    card = Card()
    try:
        ai, t0 = _retriggered(card, buffer=1000)
        card.clock.now_s = t0 + 600 / FS
        ai.is_task_done()
        converted = card.device.source.converted
        data = np.asarray(ai.read(150, timeout=0.0))
        ai.stop()
    finally:
        card.close()
    assert converted == 600
    index = np.rint((data + 2.0) / STEP_V).astype(int)
    np.testing.assert_array_equal(index, np.tile(np.arange(50, 100), 3))


@PROPERTY
@given(
    chunk=st.sampled_from([None, 7, 64, 130]),
    polls=st.lists(st.integers(0, 700), max_size=4),
    window=st.booleans(),
)
def test_property_retriggered_records_start_at_each_crossing_and_each_edge_is_converted_once(
    chunk: int | None, polls: list[int], window: bool
) -> None:
    """A 200-sample sawtooth enters value(50) … (an edge at value(50) − ½ step, or a
    window from there to value(150)) at sample 50 of each period. However the card is
    polled (any times, any conversion chunk), brought to sample 700 a retriggerable
    50-sample acquisition holds the records from 50, 250, 450 and 650, and the source
    has converted each of the 700 clock edges once."""
    card = Card(max_chunk=chunk)
    saw = Sawtooth(200)
    card.device.source = saw
    try:
        ai = card.ai()
        trig = ai.triggers.start_trigger
        if window:
            trig.cfg_anlg_window_start_trig(
                window_top=saw.value(150),
                window_bottom=saw.value(50) - 0.5 * STEP_V,
                trigger_source=f"{DEVICE}/ai0",
                trigger_when=WindowTriggerCondition1.ENTERING_WINDOW,
            )
        else:
            trig.cfg_anlg_edge_start_trig(
                f"{DEVICE}/ai0", Slope.RISING, saw.value(50) - 0.5 * STEP_V
            )
        trig.retriggerable = True
        ai.in_stream.input_buf_size = 1000
        t0 = card.clock.now_s
        ai.start()
        for p in sorted(polls):
            card.clock.now_s = t0 + p / FS
            ai.is_task_done()
        card.clock.now_s = t0 + 700 / FS
        assert ai.in_stream.total_samp_per_chan_acquired == 200
        converted = saw.converted
        data = np.asarray(ai.read(200, timeout=0.0))
        ai.stop()
    finally:
        card.close()
    assert converted == 700
    index = np.rint((data + 2.0) / STEP_V).astype(int)
    np.testing.assert_array_equal(index, np.tile(np.arange(50, 100), 4))


@pytest.mark.parametrize(
    ("when", "bottom", "top", "first"),
    [
        # entering [value(500), …]: sample 500 equals the bottom, so it is inside
        (WindowTriggerCondition1.ENTERING_WINDOW, 500, 900, 500),
        # leaving [value(0) − ½ step, value(600)]: sample 600 equals the top, still inside
        (WindowTriggerCondition1.LEAVING_WINDOW, None, 600, 601),
    ],
)
def test_the_window_includes_its_limits(card, when, bottom, top, first) -> None:
    """A window trigger's window is bottom ≤ signal ≤ top, its limits included (as an edge
    trigger's level is met by a value equal to it)."""
    src = card.source
    ai = card.ai()
    ai.triggers.reference_trigger.cfg_anlg_window_ref_trig(
        f"{DEVICE}/ai0",
        window_top=src.value(top),
        window_bottom=src.value(bottom) if bottom is not None else src.value(0) - STEP_V / 2,
        pretrigger_samples=10,
        trigger_when=when,
    )
    got = card.run(ai, 0.02, 0.055)
    np.testing.assert_array_equal(got, np.arange(first - 10, first - 10 + RECORD))


def test_a_retriggerable_window_trigger_waits_for_the_next_entering() -> None:
    """On a 200-sample sawtooth the window value(50) … value(150) is entered at sample 50
    of every period. A 50-sample record ends at 100 with the signal still inside: the
    trigger re-arms there but fires only when the signal next *enters* (250, 450), not at
    once because it is inside."""
    card = Card()
    card.device.source = Sawtooth(200)
    src = card.device.source
    try:
        ai = card.ai()
        ai.triggers.start_trigger.cfg_anlg_window_start_trig(
            window_top=src.value(150),
            window_bottom=src.value(50) - 0.5 * STEP_V,
            trigger_source=f"{DEVICE}/ai0",
            trigger_when=WindowTriggerCondition1.ENTERING_WINDOW,
        )
        ai.triggers.start_trigger.retriggerable = True
        ai.in_stream.input_buf_size = 1000
        t0 = card.clock.now_s
        ai.start()
        for k in range(1, 61):  # polled every 10 samples
            card.clock.now_s = t0 + 10 * k / FS
            ai.is_task_done()
        data = np.asarray(ai.read(150, timeout=0.0))
        ai.stop()
    finally:
        card.close()
    index = np.rint((data + 2.0) / STEP_V).astype(int)
    np.testing.assert_array_equal(index, np.tile(np.arange(50, 100), 3))


@pytest.mark.parametrize("slope", [Slope.RISING, Slope.FALLING])
def test_a_sample_equal_to_the_level_meets_it(slope) -> None:
    """An analog edge is the first sample that reaches the level: a sample exactly at it
    is the trigger (rising ramp on ai0, falling on ai1), not the one after."""
    card = Card()
    try:
        ai = card.ai("ai0:1")
        rising = slope == Slope.RISING
        ai.triggers.reference_trigger.cfg_anlg_edge_ref_trig(
            f"{DEVICE}/ai{0 if rising else 1}",
            pretrigger_samples=10,
            trigger_slope=slope,
            trigger_level=card.source.value(300) if rising else -card.source.value(300),
        )
        got = card.run(ai, 0.01)
    finally:
        card.close()
    np.testing.assert_array_equal(got, np.arange(290, 290 + RECORD))


@pytest.mark.parametrize("slope", [Slope.RISING, Slope.FALLING])
def test_hysteresis_arms_only_strictly_beyond_level_minus_hysteresis(slope) -> None:
    """NI: the trigger re-arms once the signal is *below* level − hysteresis (above
    level + hysteresis when falling). A ramp that starts exactly there and moves towards
    the level never arms, so no record comes."""
    rising = slope == Slope.RISING
    card = Card(offset_V=0.0, slope_V=STEP_V if rising else -STEP_V)
    try:
        ai = card.ai()
        trig = ai.triggers.start_trigger  # (watched from sample 0: no pretrigger samples)
        trig.cfg_anlg_edge_start_trig(f"{DEVICE}/ai0", slope, 0.0095 if rising else -0.0095)
        trig.anlg_edge_hyst = 0.0095  # level ∓ hysteresis = 0 V = the first sample
        got = card.run(ai, 0.005)
    finally:
        card.close()
    assert len(got) == 0


def test_a_falling_retriggerable_trigger_needs_a_new_crossing_each_time() -> None:
    """The falling sawtooth (2 V down one step per sample, period 200) crosses the level
    at sample 50 of each period; after each 50-sample record the trigger needs the signal
    back above the level first, so the records start at 50, 250, 450."""
    card = Card()
    saw = Sawtooth(200)
    saw.offset_V, saw.slope_V = 2.0, -STEP_V
    card.device.source = saw
    try:
        ai = card.ai()
        ai.triggers.start_trigger.cfg_anlg_edge_start_trig(
            f"{DEVICE}/ai0", Slope.FALLING, saw.value(50) + 0.5 * STEP_V
        )
        ai.triggers.start_trigger.retriggerable = True
        ai.in_stream.input_buf_size = 1000
        t0 = card.clock.now_s
        ai.start()
        for k in range(1, 61):
            card.clock.now_s = t0 + 10 * k / FS
            ai.is_task_done()
        data = np.asarray(ai.read(150, timeout=0.0))
        ai.stop()
    finally:
        card.close()
    index = np.rint((2.0 - data) / STEP_V).astype(int)
    np.testing.assert_array_equal(index, np.tile(np.arange(50, 100), 3))


def test_a_window_start_trigger_polled_at_every_sample(card: Card) -> None:
    """The same entering as above with the card brought on one sample at a time (blocks of
    one sample): the acquisition still starts at sample 250."""
    ai = card.ai()
    ai.triggers.start_trigger.cfg_anlg_window_start_trig(
        window_top=-1.6995,
        window_bottom=-1.7505,
        trigger_source=f"{DEVICE}/ai0",
        trigger_when=WindowTriggerCondition1.ENTERING_WINDOW,
    )
    np.testing.assert_array_equal(
        card.run(ai, *(k / FS for k in range(1, 300))), np.arange(250, 250 + RECORD)
    )


# -- the watchdog's expired event as a digital start trigger --------------------------------
def _acquired_after_the_expiry(
    card: Card, edge: Edge, expiry_s: float, polls_s: Sequence[float]
) -> list[int]:
    """A finite AI task armed on `edge` of WatchdogExpiredEvent and a watchdog of
    `expiry_s` with a line to drive low, started together: the samples acquired at each
    poll time after the start."""
    ai = card.ai()
    ai.triggers.start_trigger.cfg_dig_edge_start_trig(f"/{DEVICE}/WatchdogExpiredEvent", edge)
    wd = WatchdogTask(
        DEVICE, "wd", expiry_s, grpc_options=nidaqmx.GrpcSessionOptions(card.channel, "wd")
    )
    try:
        wd.cfg_watchdog_do_expir_states([DOExpirationState(f"{DEVICE}/port0/line0", Level.LOW)])
        t0 = card.clock.now_s
        ai.start()
        wd.start()
        got = []
        for p in polls_s:
            card.clock.now_s = t0 + p
            got.append(ai.in_stream.total_samp_per_chan_acquired)
        ai.stop()
    finally:
        wd.close()
    return got


def test_a_start_trigger_on_the_watchdog_expired_event_starts_at_the_expiry(card) -> None:
    """The event rises when the watchdog expires, at the start plus its timeout (20 ms,
    sample 200), however late the card is next asked: the acquisition's clock starts there,
    so 3.5 ms after it 35 samples are in, none before it, the whole record after 5 ms."""
    assert _acquired_after_the_expiry(card, Edge.RISING, 0.020, [0.0195, 0.0235, 0.050]) == [
        0,
        35,
        RECORD,
    ]


def test_a_watchdog_expiry_before_the_start_trigger_was_armed_does_not_fire_it(card) -> None:
    """A start trigger is armed by the start: an expiry that came before (the watchdog
    started first, expired at 20 ms; the AI task started at 30 ms) is not its edge."""
    ai = card.ai()
    ai.triggers.start_trigger.cfg_dig_edge_start_trig(f"/{DEVICE}/WatchdogExpiredEvent")
    wd = WatchdogTask(
        DEVICE, "wd", 0.020, grpc_options=nidaqmx.GrpcSessionOptions(card.channel, "wd")
    )
    try:
        wd.cfg_watchdog_do_expir_states([DOExpirationState(f"{DEVICE}/port0/line0", Level.LOW)])
        t0 = card.clock.now_s
        wd.start()
        card.clock.now_s = t0 + 0.030
        assert wd.expired
        ai.start()
        card.clock.now_s = t0 + 0.5
        assert ai.in_stream.total_samp_per_chan_acquired == 0
        ai.stop()
    finally:
        wd.close()


def test_the_watchdog_expired_event_has_no_falling_edge(card) -> None:
    """The event rises at the expiry and stays (the card documents a rising edge only: an
    expired watchdog holds until its expiration is cleared), so a falling-edge trigger on
    it never fires."""
    assert _acquired_after_the_expiry(card, Edge.FALLING, 0.020, [0.0235, 0.5]) == [0, 0]


def test_an_edge_right_after_the_start_fires_the_trigger_in_the_same_instant(card) -> None:
    """The trigger is armed once the start returns: a PFI3 edge made right after it, at
    the same instant of the card's clock, is the trigger (the acquisition's clock starts
    there: 3.5 ms later 35 samples are in)."""
    ai, do = card.ai(), card.task()
    do.do_channels.add_do_chan(f"{DEVICE}/port1/line3")  # PFI3
    do.write(False)
    ai.triggers.start_trigger.cfg_dig_edge_start_trig("PFI3", Edge.RISING)
    t0 = card.clock.now_s
    ai.start()
    do.write(True)
    card.clock.now_s = t0 + 0.0035
    assert ai.in_stream.total_samp_per_chan_acquired == 35
    ai.stop()


def test_a_watchdog_expiration_trigger_expires_it_at_its_edge(card) -> None:
    """NI's expiration trigger (a digital edge on PFI0): the watchdog expires on the edge,
    so asked at the instant of the edge it has expired, and not before."""
    do = card.task()
    do.do_channels.add_do_chan(f"{DEVICE}/port1/line0")  # PFI0
    do.write(False)
    wd = WatchdogTask(
        DEVICE, "wd", 10.0, grpc_options=nidaqmx.GrpcSessionOptions(card.channel, "wd")
    )
    try:
        wd.cfg_watchdog_do_expir_states([DOExpirationState(f"{DEVICE}/port0/line0", Level.LOW)])
        wd.expir_trig_trig_type = TriggerType.DIGITAL_EDGE
        wd.expir_trig_dig_edge_src = "PFI0"
        wd.start()
        card.clock.now_s += 0.005
        assert not wd.expired
        do.write(True)
        assert wd.expired
    finally:
        wd.close()


def _pfi3(card: Card) -> nidaqmx.Task:
    do = card.task()
    do.do_channels.add_do_chan(f"{DEVICE}/port1/line3")  # PFI3
    do.write(False)
    return do


def test_a_continuous_acquisition_on_a_start_trigger_does_not_end_after_samps_per_chan(
    card,
) -> None:
    """For a continuous acquisition samps_per_chan only sizes the buffer (NI-DAQmx Help,
    "Sample Clock Timing"): started by a PFI3 edge at 10 ms, it holds 200 samples 20 ms
    after the edge, not 50."""
    do = _pfi3(card)
    ai = card.ai()
    ai.timing.cfg_samp_clk_timing(FS, sample_mode=AcquisitionType.CONTINUOUS, samps_per_chan=RECORD)
    ai.in_stream.input_buf_size = 1000
    ai.triggers.start_trigger.cfg_dig_edge_start_trig("PFI3", Edge.RISING)
    t0 = card.clock.now_s
    ai.start()
    card.clock.now_s = t0 + 0.010
    do.write(True)
    card.clock.now_s = t0 + 0.030 + 0.5 / FS
    assert ai.in_stream.total_samp_per_chan_acquired == 200
    ai.stop()


def test_a_start_and_a_reference_trigger_together(card) -> None:
    """NI-DAQmx: the start trigger starts the acquisition, the reference trigger then ends
    its record. Started by a PFI3 edge at 10 ms, the ramp converts from there; the analog
    reference trigger first met by the 300th conversion, with 10 pretrigger samples, makes
    the record conversions 290 … 339."""
    do = _pfi3(card)
    ai = card.ai()
    ai.triggers.start_trigger.cfg_dig_edge_start_trig("PFI3", Edge.RISING)
    ai.triggers.reference_trigger.cfg_anlg_edge_ref_trig(
        f"{DEVICE}/ai0",
        pretrigger_samples=10,
        trigger_slope=Slope.RISING,
        trigger_level=card.source.value(300) - 0.5 * STEP_V,
    )
    t0 = card.clock.now_s
    ai.start()
    card.clock.now_s = t0 + 0.010
    do.write(True)
    card.clock.now_s = t0 + 0.100
    data = np.asarray(ai.read(READ_ALL_AVAILABLE))
    ai.stop()
    index = np.rint((data - card.source.offset_V) / STEP_V).astype(int)
    np.testing.assert_array_equal(index, np.arange(290, 290 + RECORD))


def test_an_ao_task_on_a_pfi_start_trigger_generates_from_the_edge(card) -> None:
    """A generation's digital start trigger: a finite AO task armed on PFI3 generates
    nothing before the edge (10 ms after its start) and 25 samples 2.5 ms after it."""
    do = _pfi3(card)
    ao = card.task()
    ao.ao_channels.add_ao_voltage_chan(f"{DEVICE}/ao0", min_val=-5.0, max_val=5.0)
    ao.timing.cfg_samp_clk_timing(FS, sample_mode=AcquisitionType.FINITE, samps_per_chan=1000)
    ao.write(np.zeros(1000), auto_start=False)
    ao.triggers.start_trigger.cfg_dig_edge_start_trig("PFI3", Edge.RISING)
    t0 = card.clock.now_s
    ao.start()
    card.clock.now_s = t0 + 0.0095
    assert ao.out_stream.total_samp_per_chan_generated == 0
    card.clock.now_s = t0 + 0.010
    do.write(True)
    card.clock.now_s = t0 + 0.0125 + 0.5 / FS
    assert ao.out_stream.total_samp_per_chan_generated == 25
    ao.stop()


# -- a generation started by the AI start trigger --------------------------------------------
def _ao_on_the_ai_start_trigger(card: Card, polls_s: Sequence[float]) -> list[int]:
    """An AO task on /Dev/ai/StartTrigger, started at 0; at 10 ms an AI task whose analog
    start trigger crosses at its sample 400 (at 50 ms): the AO samples generated at each
    poll time."""
    ao = card.task()
    ao.ao_channels.add_ao_voltage_chan(f"{DEVICE}/ao0", min_val=-5.0, max_val=5.0)
    ao.timing.cfg_samp_clk_timing(FS, sample_mode=AcquisitionType.FINITE, samps_per_chan=1000)
    ao.write(np.zeros(1000), auto_start=False)
    ao.triggers.start_trigger.cfg_dig_edge_start_trig(f"/{DEVICE}/ai/StartTrigger")
    ai = card.ai()
    ai.triggers.start_trigger.cfg_anlg_edge_start_trig(
        f"{DEVICE}/ai0", Slope.RISING, card.source.value(400) - 0.5 * STEP_V
    )
    t0 = card.clock.now_s
    ao.start()
    card.clock.now_s = t0 + 0.010
    generated = [ao.out_stream.total_samp_per_chan_generated]
    ai.start()
    for at_s in polls_s:
        card.clock.now_s = t0 + at_s
        ai.is_task_done()
        generated.append(ao.out_stream.total_samp_per_chan_generated)
    ai.stop()
    ao.stop()
    return generated


def test_an_ao_task_on_the_ai_start_trigger_starts_with_the_ai_trigger(card) -> None:
    """NI's shared start trigger (/Dev/ai/StartTrigger as the AO task's digital edge start
    trigger): the AO task, started first, generates nothing until the AI task's own start
    trigger occurs (50 ms), then at its own clock from that instant: 0.5 ms after it 5
    samples are out (the call that brings the AI task to its crossing), 3.5 ms after it
    35, 4.5 ms after it 45."""
    got = _ao_on_the_ai_start_trigger(card, [0.0495, 0.0505, 0.0535, 0.0545])
    assert got == [0, 0, 5, 35, 45]


def test_an_ao_task_on_the_ai_start_trigger_generates_in_the_block_of_the_crossing(
    card,
) -> None:
    """The same, asked at 52.5 ms only: the crossing and the 25 samples after it come in
    one call, and the AO task has generated its first 25 samples (it was a strict xfail:
    the samples after the crossing were converted and stored without driving the
    generation, which caught up one block late)."""
    assert _ao_on_the_ai_start_trigger(card, [0.0525]) == [0, 25]


@pytest.mark.parametrize("poll_at_the_crossing", [True, False])
def test_the_ai_samples_after_the_crossing_see_the_generation_it_started(
    poll_at_the_crossing: bool,
) -> None:
    """AO0 on /Dev/ai/StartTrigger generating 0.5 V + j mV at its sample j, AI0 and AI1
    reading back AO0 and AO1 (the loop), AI0's analog start trigger at 1 mV rising on AI1:
    AO1, driven on demand to 2 V at 5 ms (AI edge 50), makes the crossing at that edge.
    NI-DAQmx: both tasks start at the trigger's edge (the AO on its own clock at the same
    rate). Polled just after that edge, the AI task has its first sample and the AO task
    has generated its first (0.5 V on the pin); later the AI record reads AO0's samples as
    they are generated, sample k seeing AO sample k (sample 0 is the crossing's own
    conversion, made before the trigger was known), and the AO task has generated as many
    samples as the time since the trigger holds (asked at the crossing first, or not)."""
    from tests.drivers.test_daqmx_stream_oracles import Loop

    card = Card()
    card.device.source = Loop()
    try:
        ao = card.task()
        ao.ao_channels.add_ao_voltage_chan(f"{DEVICE}/ao0", min_val=-5.0, max_val=5.0)
        ao.timing.cfg_samp_clk_timing(FS, sample_mode=AcquisitionType.FINITE, samps_per_chan=1000)
        wave = 0.5 + 1e-3 * np.arange(1000)
        ao.write(wave, auto_start=False)
        ao.triggers.start_trigger.cfg_dig_edge_start_trig(f"/{DEVICE}/ai/StartTrigger")
        ai = card.task()
        ai.ai_channels.add_ai_voltage_chan(f"{DEVICE}/ai0:1", min_val=-10.0, max_val=10.0)
        ai.timing.cfg_samp_clk_timing(FS, sample_mode=AcquisitionType.FINITE, samps_per_chan=RECORD)
        ai.triggers.start_trigger.cfg_anlg_edge_start_trig(f"{DEVICE}/ai1", Slope.RISING, 1e-3)
        ao1 = card.task()
        ao1.ao_channels.add_ao_voltage_chan(f"{DEVICE}/ao1", min_val=-5.0, max_val=5.0)
        t0 = card.clock.now_s
        ao.start()
        ai.start()
        card.clock.now_s = t0 + 0.005
        ao1.write(2.0)  # on demand: AO1 at 2 V from 5 ms on, so AI1 crosses 1 mV at edge 50
        if poll_at_the_crossing:
            card.clock.now_s = t0 + 51.5 / FS  # edge 50 converted, edge 51 not yet
            assert ai.in_stream.total_samp_per_chan_acquired == 1
            assert ao.out_stream.total_samp_per_chan_generated == 1
            assert card.device.ao_pin_V[0] == pytest.approx(wave[0])
        card.clock.now_s = t0 + 0.005 + (RECORD + 10) / FS
        data = np.asarray(ai.read(RECORD, timeout=0.0))
        assert ao.out_stream.total_samp_per_chan_generated == RECORD + 10
        np.testing.assert_allclose(data[1], 2.0)  # the trigger channel from its crossing
        np.testing.assert_allclose(data[0][1:], wave[1:RECORD], atol=1e-12)
        ai.stop()
        ao.stop()
    finally:
        card.close()


def test_an_untriggered_ao_task_generates_from_its_start(card) -> None:
    """Without a start trigger a hardware-timed generation starts at its start: 2.5 ms
    later 25 samples are out."""
    ao = card.task()
    ao.ao_channels.add_ao_voltage_chan(f"{DEVICE}/ao0", min_val=-5.0, max_val=5.0)
    ao.timing.cfg_samp_clk_timing(FS, sample_mode=AcquisitionType.FINITE, samps_per_chan=1000)
    ao.write(np.zeros(1000), auto_start=False)
    t0 = card.clock.now_s
    ao.start()
    card.clock.now_s = t0 + 0.0025 + 0.5 / FS
    assert ao.out_stream.total_samp_per_chan_generated == 25
    ao.stop()
