"""The simulated DAQ: the shared `Daq` contract, plus what only the simulation offers."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import replace

import numpy as np
import pytest

from labrig.drivers.daq import (
    AiChannel,
    AoChannel,
    BufferOverrunError,
    Daq,
    DaqConfig,
    DaqFault,
    DaqStateError,
    DeviceMissingError,
    DriverMissingError,
    OutputUnderrunError,
)
from labrig.drivers.sim.daq import SimDaq
from labrig.drivers.sim.plant import Plant, PlantConfig
from labrig.models import load_actuator
from tests.drivers.daq_contract import DaqContract, Loopback

PARAMS = load_actuator()
FS = 10_000.0
QUIET = PlantConfig(laser_noise_m=0.0, monitor_noise_V=0.0, amplifier_bandwidth=False)
CONFIG = DaqConfig(
    device="Sim1",
    sample_rate_Hz=FS,
    ai=(
        AiChannel("laser", "Sim1/ai0"),
        AiChannel("hv_monitor", "Sim1/ai1"),
        AiChannel("current_monitor", "Sim1/ai2"),
    ),
    ao=(AoChannel("drive", "Sim1/ao0", 0.0, 5.0),),
    block_size=100,
)


def make(paced: bool = False, config: PlantConfig = QUIET, **kwargs: object) -> SimDaq:
    return SimDaq(Plant(config, PARAMS, FS), paced=paced, **kwargs)  # type: ignore[arg-type]


class TestSimDaqContract(DaqContract):
    @pytest.fixture
    def daq_factory(self) -> Callable[..., tuple[Daq, DaqConfig]]:
        return lambda paced=False: (make(paced), CONFIG)

    @pytest.fixture
    def loopback(self) -> Loopback:
        # hv_monitor = gain × AO × monitor scale = 2000 × AO / 2000; 16-bit AI steps.
        return Loopback("hv_monitor", 1.0, 1e-3)

    @pytest.fixture
    def held_ao(self) -> Callable[[Daq], float]:
        return lambda daq: daq.last_ao_V  # type: ignore[attr-defined]


class FakeClock:
    """A wall clock the test moves: sleeping advances it, nothing waits."""

    def __init__(self) -> None:
        self.now = 100.0
        self.slept: list[float] = []

    def __call__(self) -> float:
        return self.now

    def sleep(self, seconds: float) -> None:
        self.slept.append(seconds)
        self.now += seconds


def _run(daq: SimDaq, ao: np.ndarray, blocks: int, config: DaqConfig = CONFIG) -> np.ndarray:
    daq.configure(config)
    daq.write(ao[None, :])
    daq.start()
    buf = np.empty((len(config.ai), config.block_size))
    out = []
    for _ in range(blocks):
        daq.read(buf)
        out.append(buf.copy())
    return np.concatenate(out, axis=1)


def test_history_keeps_generated_and_on_demand_values_in_order() -> None:
    daq = make()
    ramp = np.linspace(0, 1, 300)
    daq.configure(CONFIG)
    daq.write_now([0.1])
    daq.write(ramp[None, :])
    daq.start()
    buf = np.empty((3, 100))
    daq.read(buf)
    daq.read(buf)
    daq.stop()  # the third block was written but never generated
    daq.write_now([0.0])
    np.testing.assert_array_equal(daq.ao_history, np.concatenate([[0.1], ramp[:200], [0.0]]))
    assert daq.last_ao_V == 0.0
    daq.close()
    assert daq.last_ao_V == 0.0


def test_history_is_bounded_and_the_summaries_cover_the_whole_run() -> None:
    """Guards: memory flat for hours (issue 10). A long run keeps only the newest
    `history_samples` AO values, exactly those, in order; the count, minimum and maximum
    still cover every value ever produced. Expected values: the ramp the test wrote."""
    daq = make(history_samples=250)
    daq.configure(CONFIG)
    ramp = np.linspace(0.0, 2.0, 2000)
    daq.write(ramp[None, :300])
    daq.start()
    buf = np.empty((3, 100))
    for i in range(3, 20):
        daq.write(ramp[None, i * 100 : (i + 1) * 100])
        daq.read(buf)
    daq.write_now([0.0])
    produced = np.concatenate([ramp[:1700], [0.0]])
    assert daq.ao_values_produced == produced.size
    np.testing.assert_array_equal(daq.ao_history, produced[-250:])
    assert daq.ao_history_start == produced.size - 250
    assert sum(h.shape[1] for h in daq._history) <= 250 + CONFIG.block_size  # what is held
    assert daq.ao_max_V == ramp[1699] and daq.ao_min_V == 0.0
    with pytest.raises(ValueError, match="at least one"):
        make(history_samples=0)


def test_a_card_that_never_drove_has_ao_max_0() -> None:
    """Guards the summary tests rely on to prove "no voltage ever reached the amplifier":
    0.0 before any output and after 0 V only, above 0 after anything else."""
    daq = make()
    assert daq.ao_max_V == 0.0 and daq.ao_values_produced == 0
    daq.configure(CONFIG)
    daq.write_now([0.0])
    assert daq.ao_max_V == 0.0
    daq.write_now([0.25])
    daq.write_now([0.0])
    assert daq.ao_max_V == 0.25 and daq.last_ao_V == 0.0


def test_ai_channels_map_by_physical_or_logical_name() -> None:
    config = replace(
        CONFIG,
        ai=(AiChannel("displacement", "Sim1/ai0"), AiChannel("hv", "Sim1/ai1")),
    )
    daq = make(ai_map={"Sim1/ai0": "laser", "hv": "hv_monitor"})
    out = _run(daq, np.full(200, 0.5), 2, config)
    np.testing.assert_allclose(out[1, -50:], 0.5, atol=1e-3)  # the HV monitor
    assert np.all(out[0, -50:] > 0.01)  # the laser sees the actuator stretch
    with pytest.raises(DeviceMissingError, match="not wired to the virtual bench"):
        make().configure(config)
    with pytest.raises(ValueError, match="not a plant output"):
        make(ai_map={"Sim1/ai0": "thermometer"})


def test_the_plant_rate_must_match() -> None:
    with pytest.raises(ValueError, match="differs from the virtual bench"):
        make().configure(replace(CONFIG, sample_rate_Hz=20_000.0))


def test_ai_saturates_at_the_channel_range() -> None:
    config = replace(CONFIG, ai=(AiChannel("hv_monitor", "Sim1/ai1", -1.0, 1.0), *CONFIG.ai[:1]))
    out = _run(make(), np.full(300, 2.0), 3, config)
    assert out[0, -1] == 1.0


def test_laser_channel_reads_displacement_through_the_daq() -> None:
    plant = Plant(QUIET, PARAMS, FS)
    daq = SimDaq(plant)
    out = _run(daq, np.full(3000, 1.0), 30)  # 2 kV
    disp, valid = QUIET.laser.to_displacement_m(out[0, -100:])
    assert valid.all()
    expected = PARAMS.L1_m * (plant.state.stretch - plant.zero_stretch)
    assert np.mean(disp) == pytest.approx(expected, rel=0.02)


def test_paced_reads_wait_for_the_clock() -> None:
    clock = FakeClock()
    daq = make(paced=True, clock=clock, sleep=clock.sleep)
    daq.configure(CONFIG)
    daq.write(np.zeros((1, 1000)))
    daq.start()
    buf = np.empty((3, 100))
    daq.read(buf)
    assert clock.slept == [pytest.approx(0.01)]  # one block at 10 kS/s
    clock.now += 0.025  # the reader is late by 2.5 blocks: data are waiting
    daq.read(buf)
    assert len(clock.slept) == 1
    with pytest.raises(DaqFault, match="timed out"):
        clock.now -= 0.0  # the next block needs no wait; ask for one that does
        daq.read(buf)
        daq.read(buf)
        daq.read(buf, timeout_s=1e-4)


def test_paced_overrun_and_generation_continue_on_the_clock() -> None:
    clock = FakeClock()
    daq = make(paced=True, clock=clock, sleep=clock.sleep)
    config = replace(CONFIG, input_buffer_s=0.02)  # 200 samples
    daq.configure(config)
    daq.write(np.full((1, 2000), 0.3))
    daq.start()
    clock.now += 0.05
    with pytest.raises(BufferOverrunError, match="200"):
        daq.read(np.empty((3, 100)))
    assert daq.ao_history.size == 500  # the AO kept generating at the clock
    with pytest.raises(BufferOverrunError):  # the task stays faulted
        daq.read(np.empty((3, 100)))
    daq.stop()
    assert daq.last_ao_V == 0.3


def test_a_reader_that_stalled_long_costs_no_memory_for_the_stall() -> None:
    """Guards: memory flat for hours (issue 10), for a reader that stops reading (a
    suspended laptop, a debugger): the card's clock runs on, and on the next read the
    simulation generates the whole stall, but holds no more of it than the input buffer,
    and still reports the overrun. Expected values: the buffer size and the clock the test
    set (4 s at 10 kS/s = 40 000 samples, 960 kB of AI had it all been kept)."""
    import tracemalloc

    clock = FakeClock()
    daq = make(paced=True, clock=clock, sleep=clock.sleep, history_samples=500)
    config = replace(CONFIG, input_buffer_s=0.02)  # 200 samples
    daq.configure(config)
    daq.write(np.full((1, 50_000), 0.3))
    daq.start()
    clock.now += 4.0
    tracemalloc.start()
    try:
        with pytest.raises(BufferOverrunError, match="40000 samples waiting"):
            daq.read(np.empty((3, 100)))
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert daq.ao_values_produced == 40_000  # the AO generated the whole stall
    assert peak < 200_000  # bytes: the buffer, one block and the history, not the stall


@pytest.mark.parametrize(
    ("fault", "error", "code"),
    [
        ("buffer-overrun", BufferOverrunError, -200279),
        ("output-underrun", OutputUnderrunError, -200290),
        ("device-missing", DeviceMissingError, -200220),
    ],
)
def test_injected_faults_raise_typed_errors_on_time(
    fault: str, error: type[DaqFault], code: int
) -> None:
    daq = make()
    daq.plant.inject(fault, at_s=0.025)
    daq.configure(CONFIG)
    daq.write(np.zeros((1, 1000)))
    daq.start()
    buf = np.empty((3, 100))
    daq.read(buf)  # 0 .. 10 ms
    with pytest.raises(error) as info:
        for _ in range(3):
            daq.read(buf)
    assert info.value.code == code
    assert daq.samples_read == 200  # the block that reached 25 ms failed
    daq.write_now([0.0])
    daq.close()


def test_missing_device_or_driver_at_configure() -> None:
    daq = make()
    daq.plant.inject("driver-missing", at_s=0.0)
    with pytest.raises(DriverMissingError, match="NI-DAQmx driver is not installed"):
        daq.configure(CONFIG)
    daq = make()
    daq.plant.inject("device-missing", at_s=0.0)
    with pytest.raises(DeviceMissingError, match="'Sim1' not found"):
        daq.configure(CONFIG)


def test_interlock_fault_shows_on_the_monitor_through_the_daq() -> None:
    daq = make()
    daq.plant.inject("interlock-open", at_s=0.05)
    out = _run(daq, np.full(1000, 1.0), 10)
    assert out[1, 400] == pytest.approx(1.0, abs=1e-3)
    assert np.all(out[1, 800:] == 0.0)
    assert daq.last_ao_V == 1.0  # the DAQ still drives: only the amplifier is disabled


def test_restart_after_stop_needs_a_new_configure() -> None:
    daq = make()
    _run(daq, np.zeros(200), 1)
    daq.stop()
    with pytest.raises(DaqStateError, match="configure again"):
        daq.start()
    daq.configure(CONFIG)
    daq.write(np.zeros((1, 100)))
    daq.start()
    daq.close()


# -- the safe state from another thread (the GUI's emergency stop) ----------------------------
def test_stop_from_another_thread_ends_a_waiting_paced_read_at_once() -> None:
    config = replace(CONFIG, block_size=50_000)  # a 5 s block: the reader waits for it
    daq = make(paced=True)
    daq.configure(config)
    daq.write(np.full((1, 100_000), 0.5))
    daq.start()
    errors: list[BaseException] = []

    def reader() -> None:
        try:
            daq.read(np.empty((3, config.block_size)))
        except BaseException as exc:  # handed to the test thread
            errors.append(exc)

    thread = threading.Thread(target=reader)
    thread.start()
    time.sleep(0.05)  # the reader is waiting for the clock now
    daq.stop()
    daq.write_now([0.0])
    thread.join(timeout=2.0)  # far less than the 5 s the block needs
    assert not thread.is_alive()
    assert len(errors) == 1 and isinstance(errors[0], DaqStateError)
    assert daq.last_ao_V == 0.0
    assert daq.ao_history[-1] == 0.0
    daq.close()


def test_the_safe_state_stays_the_last_output_while_a_read_is_generating() -> None:
    daq = make()
    inside, go = threading.Event(), threading.Event()
    process = daq.plant.process

    def slow_process(ao: np.ndarray) -> np.ndarray:
        inside.set()
        go.wait(2.0)
        return process(ao)

    daq.plant.process = slow_process  # type: ignore[method-assign]
    daq.configure(CONFIG)
    daq.write(np.full((1, 300), 0.5))
    daq.start()
    reader = threading.Thread(target=lambda: daq.read(np.empty((3, CONFIG.block_size))))
    reader.start()
    assert inside.wait(2.0)  # the reader is generating output through the plant

    def safe_state() -> None:
        daq.stop()
        daq.write_now([0.0])

    stopper = threading.Thread(target=safe_state)
    stopper.start()
    time.sleep(0.05)  # the stopper waits for the read to finish its block
    go.set()
    reader.join(2.0)
    stopper.join(2.0)
    assert daq.ao_history[-1] == 0.0  # nothing was generated after the 0 V
    assert daq.last_ao_V == 0.0
    daq.close()
