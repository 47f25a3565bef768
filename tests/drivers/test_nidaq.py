"""The nidaqmx backend (drivers/nidaq.py) against the virtual PXIe-6361 over gRPC.

The shared `Daq` contract suite (tests/drivers/daq_contract.py) runs here exactly as on the
in-process SimDaq: one suite, two backends. The tests below add what is particular to this
backend; the error tests provoke each mapped fault through the virtual device and check
that it reaches the user as the right labrig error, and that the output ends at 0 V.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator

import nidaqmx.errors as nierr
import numpy as np
import pytest

from labrig.drivers.daq import (
    BufferOverrunError,
    Daq,
    DaqConfig,
    DaqFault,
    DaqState,
    DaqStateError,
    DeviceMissingError,
    DriverMissingError,
    OutputUnderrunError,
)
from labrig.drivers.nidaq import NidaqDaq, map_error
from labrig.drivers.sim.daqmx import VirtualDevice, serve
from tests.drivers.conftest_grpc import (
    BLOCK,
    DEVICE,
    FS_HZ,
    LOOP_GAIN,
    VirtualCard,
    bench_config,
    loopback,
    start_card,
    virtual_card,
)
from tests.drivers.daq_contract import DaqContract, Loopback

__all__ = ["virtual_card"]  # the fixture, imported for pytest

Factory = Callable[..., tuple[Daq, DaqConfig]]


class ManualClock:
    """The virtual card's clock, moved only by the test: a sample exists once the test has
    advanced past it, however slowly the machine runs (no sleeps, no races)."""

    def __init__(self) -> None:
        self.now_s = 100.0

    def __call__(self) -> float:
        return self.now_s

    def advance(self, samples: int) -> None:
        """On by `samples` sample periods and a millionth of one more, so that the card's
        floor((now - t0)·rate) counts exactly `samples` more whatever the rounding (the
        extra millionths add up to a whole sample only after a million calls)."""
        self.now_s += (samples + 1e-6) / FS_HZ


@pytest.fixture
def manual_card() -> Iterator[tuple[VirtualCard, ManualClock]]:
    clock = ManualClock()
    device = VirtualDevice(DEVICE, loopback, noise_V=0.0, clock=clock)
    card = VirtualCard(device, serve(device, "127.0.0.1", 0))
    try:
        yield card, clock
    finally:
        card.server.stop(0)


@pytest.fixture
def card_of() -> dict[int, VirtualCard]:
    """The card each NidaqDaq of a test was made on (by id)."""
    return {}


@pytest.fixture
def daq_factory(
    manual_card: tuple[VirtualCard, ManualClock],
    card_of: dict[int, VirtualCard],
    request: pytest.FixtureRequest,
) -> Iterator[Factory]:
    """Fresh NidaqDaq on a virtual card (gRPC, official client), plus the config.

    `paced=False` (the default): the card whose clock the test moves (`advance`), so no
    test depends on how fast the machine is; `paced=True`: a card in real time.
    """
    made: list[NidaqDaq] = []

    def make(paced: bool = False) -> tuple[Daq, DaqConfig]:
        card = request.getfixturevalue("virtual_card") if paced else manual_card[0]
        daq = NidaqDaq(card.address)
        card_of[id(daq)] = card
        made.append(daq)
        return daq, bench_config()

    yield make
    for daq in made:
        daq.close()


class TestNidaqContract(DaqContract):
    """The shared `Daq` contract (tests/drivers/daq_contract.py), on this backend."""

    ao_after_close = "zero"  # NidaqDaq.close() writes 0 V on demand (zero_on_close)

    @pytest.fixture
    def loopback(self) -> Loopback:
        return Loopback("laser", LOOP_GAIN, 1e-9)  # ai0 = LOOP_GAIN × ao0, exactly

    @pytest.fixture
    def held_ao(self, card_of: dict[int, VirtualCard]) -> Callable[[Daq], float]:
        return lambda daq: float(card_of[id(daq)].device.ao_pin_V[0])

    @pytest.fixture
    def advance(self, manual_card: tuple[VirtualCard, ManualClock]) -> Callable[[int], None]:
        return manual_card[1].advance


def _ramp(n: int, start: int = 0) -> np.ndarray:
    """A distinct value per sample (0..5 V): AO sample k is recognisable in AI sample k."""
    return (((start + np.arange(n)) % 5000) / 1000.0)[None, :]


def _expected(ao: np.ndarray, n_ai: int) -> np.ndarray:
    return np.vstack([LOOP_GAIN * ao[0] + 1e-3 * pin for pin in range(n_ai)])


# -- contract ------------------------------------------------------------------------------
def test_a_new_daq_is_unconfigured_and_has_moved_nothing(daq_factory: Factory) -> None:
    daq, _ = daq_factory()
    assert daq.state is DaqState.UNCONFIGURED
    assert daq.samples_read == 0 and daq.samples_written == 0


def test_stream_keeps_ao_sample_k_on_ai_sample_k(
    manual_card: tuple[VirtualCard, ManualClock],
) -> None:
    card, clock = manual_card
    daq, cfg = NidaqDaq(card.address), bench_config()
    daq.configure(cfg)
    daq.write(_ramp(4 * BLOCK))
    daq.start()
    out = np.empty((len(cfg.ai), cfg.block_size))
    for i in range(8):
        clock.advance(BLOCK)  # the card's clock moves a block per read: never behind
        assert daq.read(out) == cfg.block_size
        np.testing.assert_allclose(
            out, _expected(_ramp(cfg.block_size, i * cfg.block_size), 3), atol=1e-12
        )
        daq.write(_ramp(BLOCK, (4 + i) * BLOCK))
    assert daq.samples_read == 8 * BLOCK and daq.samples_written == 12 * BLOCK
    daq.stop()
    assert daq.state is DaqState.STOPPED
    daq.close()
    assert daq.state is DaqState.CLOSED


def test_start_trigger_sync_is_aligned_too(manual_card: tuple[VirtualCard, ManualClock]) -> None:
    card, clock = manual_card
    cfg = bench_config(n_ai=1)
    with NidaqDaq(card.address, ao_sync="start_trigger") as daq:
        daq.configure(cfg)
        daq.write(_ramp(3 * BLOCK))
        daq.start()
        out = np.empty((1, BLOCK))
        clock.advance(2 * BLOCK)
        daq.read(out)
        daq.read(out)
        np.testing.assert_allclose(out, _expected(_ramp(BLOCK, BLOCK), 1), atol=1e-12)


def test_state_machine_is_enforced(daq_factory: Factory) -> None:
    daq, cfg = daq_factory()
    out = np.empty((len(cfg.ai), cfg.block_size))
    with pytest.raises(DaqStateError):
        daq.read(out)
    daq.configure(cfg)
    with pytest.raises(DaqStateError, match="prefill"):
        daq.start()
    with pytest.raises(ValueError, match="outside"):
        daq.write(np.full((1, 10), 6.0))  # above the AO max of 5 V
    daq.write(_ramp(BLOCK))
    daq.start()
    with pytest.raises(ValueError, match="shape"):
        daq.read(np.empty((len(cfg.ai), cfg.block_size + 1)))
    with pytest.raises(DaqStateError):
        daq.configure(cfg)


def test_write_now_is_the_safe_state_in_every_state(
    manual_card: tuple[VirtualCard, ManualClock],
) -> None:
    """Guards: write_now reaches the pin in every state, and the AI, still running, reads
    the 0 V from the first sample acquired after it. The card's clock moves only when the
    test moves it, so "after" is exact. Expected values: the loopback (AI = 0.5 × AO)."""
    card, clock = manual_card
    pins = card.device.ao_pin_V
    daq, cfg = NidaqDaq(card.address), bench_config()
    with pytest.raises(DaqStateError):
        daq.write_now([0.0])  # not configured yet
    daq.configure(cfg)
    daq.write_now([1.25])  # before start: on demand
    assert pins[0] == 1.25
    daq.write(_ramp(4 * BLOCK, 3000))  # the stream is rebuilt for the prefill
    daq.start()
    out = np.empty((3, BLOCK))
    clock.advance(BLOCK)
    daq.read(out)
    np.testing.assert_allclose(out, _expected(_ramp(BLOCK, 3000), 3), atol=1e-12)
    daq.write_now([0.0])  # while running: the stream ends, the pin goes to 0 V
    assert pins[0] == 0.0
    with pytest.raises(DaqStateError, match="write_now"):
        daq.write(_ramp(BLOCK))
    clock.advance(BLOCK)  # every sample of the next block is acquired after the write
    daq.read(out)
    np.testing.assert_allclose(out[0], 0.0, atol=1e-12)
    daq.stop()
    daq.write_now([0.5])
    assert pins[0] == 0.5
    daq.close()
    assert pins[0] == 0.0  # close leaves the output at 0 V
    with pytest.raises(DaqStateError):
        daq.write_now([0.0])
    assert card.device.task_names == []  # nothing left on the server


def test_reconfigure_after_stop(manual_card: tuple[VirtualCard, ManualClock]) -> None:
    card, clock = manual_card
    daq, cfg = NidaqDaq(card.address), bench_config()
    out = np.empty((3, BLOCK))
    for _ in range(2):
        daq.configure(cfg)
        daq.write(_ramp(2 * BLOCK))
        daq.start()
        clock.advance(BLOCK)
        daq.read(out)
        np.testing.assert_allclose(out, _expected(_ramp(BLOCK), 3), atol=1e-12)
        daq.stop()
    daq.close()


# -- errors, each provoked through the virtual device -----------------------------------------
def _safe_state(daq: NidaqDaq) -> None:
    """What labrig.bench.safety does on any error: 0 V on demand, then stop and close."""
    daq.write_now([0.0])
    daq.close()


def test_slow_reader_is_a_buffer_overrun(virtual_card: VirtualCard) -> None:
    cfg = bench_config(input_buffer_s=0.05)  # 1000 samples
    daq = NidaqDaq(virtual_card.address)
    daq.configure(cfg)
    daq.write(_ramp(20 * BLOCK))
    daq.start()
    out = np.empty((3, BLOCK))
    daq.read(out)
    import time

    time.sleep(0.15)  # 3000 samples arrive, 1000 fit
    with pytest.raises(BufferOverrunError) as err:
        daq.read(out)
    assert err.value.code == -200279
    assert "read more often" in str(err.value) and "\n" not in str(err.value)
    _safe_state(daq)
    assert virtual_card.device.ao_pin_V[0] == 0.0


def test_starved_output_is_an_underrun(manual_card: tuple[VirtualCard, ManualClock]) -> None:
    card, clock = manual_card
    daq = NidaqDaq(card.address)
    cfg = bench_config()
    daq.configure(cfg)
    daq.write(np.full((1, 2 * BLOCK), 2.0))
    daq.start()
    out = np.empty((3, BLOCK))
    for _ in range(2):
        clock.advance(BLOCK)
        daq.read(out)
    clock.advance(BLOCK)
    with pytest.raises(OutputUnderrunError) as err:
        daq.read(out)  # the AI reads past the last written AO sample
    assert err.value.code == -200290
    assert "write blocks ahead" in str(err.value)
    assert card.device.ao_pin_V[0] == 2.0  # the DAC holds the last value ...
    _safe_state(daq)
    assert card.device.ao_pin_V[0] == 0.0  # ... until the safe state


def test_wrong_device_name_is_device_missing(virtual_card: VirtualCard) -> None:
    daq = NidaqDaq(virtual_card.address)
    with pytest.raises(DeviceMissingError) as err:
        daq.configure(bench_config(device="Dev1"))
    assert err.value.code == -200220 and "[daq] device" in str(err.value)
    assert virtual_card.device.task_names == []
    with pytest.raises(DeviceMissingError) as err:
        daq.configure(bench_config(ai_physical=f"{DEVICE}/ai42"))
    assert err.value.code == -200170
    daq.close()
    assert virtual_card.device.ao_pin_V[0] == 0.0


def test_removed_device_is_device_missing(virtual_card: VirtualCard) -> None:
    daq = NidaqDaq(virtual_card.address)
    daq.configure(bench_config())
    daq.write(_ramp(4 * BLOCK))
    daq.start()
    virtual_card.device.remove()
    with pytest.raises(DeviceMissingError) as err:
        daq.read(np.empty((3, BLOCK)))
    assert err.value.code == -201003
    with pytest.raises(DeviceMissingError):
        daq.write_now([0.0])  # the safe state cannot reach a card that is gone ...
    daq.close()  # ... and close still cleans up without raising


def test_reserved_channel_is_refused(virtual_card: VirtualCard) -> None:
    owner, intruder = NidaqDaq(virtual_card.address), NidaqDaq(virtual_card.address)
    owner.configure(bench_config())
    owner.write(np.full((1, 40 * BLOCK), 1.5))
    owner.start()
    intruder.configure(bench_config())
    intruder.write(_ramp(BLOCK))
    with pytest.raises(DaqFault) as err:
        intruder.start()
    assert err.value.code == -50103 and "reserved by another task" in str(err.value)
    with pytest.raises(DaqFault) as err:
        intruder.write_now([0.0])  # cannot touch the owner's ao0 either
    assert err.value.code == -50103
    intruder.close()
    assert virtual_card.device.ao_pin_V[0] == 1.5  # the owner's stream is untouched
    _safe_state(owner)
    assert virtual_card.device.ao_pin_V[0] == 0.0


def test_rate_beyond_the_card_is_refused_at_configure(virtual_card: VirtualCard) -> None:
    daq = NidaqDaq(virtual_card.address)
    with pytest.raises(DaqFault) as err:
        daq.configure(bench_config(rate_Hz=400_000.0))  # 3 × 400 kS/s > 1 MS/s
    assert err.value.code == -200077 and "Maximum Value: 333333" in str(err.value)
    daq.close()


def test_missing_driver_is_driver_missing() -> None:
    # no grpc address: the local NI-DAQmx library, which this machine does not have
    daq = NidaqDaq()
    with pytest.raises(DriverMissingError) as err:
        daq.configure(bench_config())
    assert "install NI-DAQmx" in str(err.value) and 'grpc = "host:port"' in str(err.value)
    assert not isinstance(err.value.__cause__, nierr.DaqError)
    daq.close()


def test_unreachable_server_is_device_missing() -> None:
    card = start_card()
    address = card.address
    card.server.stop(0)
    daq = NidaqDaq(address)
    with pytest.raises(DeviceMissingError, match="gRPC Device Server"):
        daq.configure(bench_config())
    daq.close()


def test_plant_scheduled_daq_fault_reaches_the_user() -> None:
    from labrig.drivers.sim import plant as plant_mod
    from labrig.drivers.sim.daqmx import PlantSource
    from labrig.models import load_actuator

    params, pcfg = load_actuator(), plant_mod.PlantConfig()
    plant = plant_mod.Plant(pcfg, params, 20_000.0)
    plant.inject("buffer-overrun", at_s=0.04)
    card = start_card(PlantSource(plant, {"ai0": "laser", "ai1": "hv_monitor"}), noise_V=1e-4)
    try:
        daq = NidaqDaq(card.address)
        daq.configure(bench_config(n_ai=2))
        daq.write(np.full((1, 20 * BLOCK), 0.5))
        daq.start()
        out = np.empty((2, BLOCK))
        with pytest.raises(BufferOverrunError):
            for _ in range(10):
                daq.read(out)
        _safe_state(daq)
        assert card.device.ao_pin_V[0] == 0.0
    finally:
        card.server.stop(0)


@pytest.mark.parametrize(
    ("code", "kind"),
    [
        (-200279, BufferOverrunError),
        (-200290, OutputUnderrunError),
        (-200016, OutputUnderrunError),
        (-200621, OutputUnderrunError),
        (-201003, DeviceMissingError),
        (-200220, DeviceMissingError),
        (-200123, DaqFault),
    ],
)
def test_error_codes_map_to_labrig_errors(code: int, kind: type) -> None:
    err = map_error(
        nierr.DaqError(f"Something happened.\n\nDetail line\n\nStatus Code: {code}", code)
    )
    assert type(err) is kind
    assert err.code == code
    assert "Something happened." in str(err) and "\n" not in str(err)
    driver = map_error(nierr.DaqNotFoundError("Could not find an installation of NI-DAQmx."))
    assert type(driver) is DriverMissingError and not isinstance(driver, BufferOverrunError)


def test_restart_after_stop_needs_a_configure(daq_factory: Factory) -> None:
    daq, cfg = daq_factory()
    daq.configure(cfg)
    daq.write(_ramp(4 * BLOCK))
    daq.start()
    daq.stop()
    with pytest.raises(DaqStateError, match="configure again"):
        daq.start()


def test_close_can_leave_the_output_to_the_safety_layer(virtual_card: VirtualCard) -> None:
    daq = NidaqDaq(virtual_card.address, zero_on_close=False)
    daq.configure(bench_config())
    daq.write_now([0.75])
    daq.close()
    assert virtual_card.device.ao_pin_V[0] == 0.75  # the DAC holds, as on the card


def test_emergency_stop_from_another_thread_while_streaming(virtual_card: VirtualCard) -> None:
    """The GUI's path: the worker writes ahead and reads; the Qt thread writes 0 V and stops."""
    import threading

    from labrig.drivers.daq import DaqFault, DaqStateError

    daq = NidaqDaq(virtual_card.address, zero_on_close=False)
    cfg = bench_config()
    daq.configure(cfg)
    block = np.full((1, cfg.block_size), 2.0)
    daq.write(block)
    daq.write(block)
    daq.start()
    outcome: dict[str, BaseException] = {}

    def worker() -> None:
        out = np.empty((len(cfg.ai), cfg.block_size))
        try:
            while True:
                daq.write(block)
                daq.read(out, 5.0)
        except BaseException as exc:  # the stop must end the loop with a DAQ error
            outcome["error"] = exc

    thread = threading.Thread(target=worker)
    thread.start()
    import time

    time.sleep(0.3)
    daq.write_now([0.0])
    daq.stop()
    thread.join(timeout=15)
    assert not thread.is_alive()
    assert isinstance(outcome["error"], DaqStateError | DaqFault), repr(outcome["error"])
    assert virtual_card.device.ao_pin_V[0] == 0.0
    daq.close()


# -- the hardware dead-man ------------------------------------------------------------------
def _plant_card_with_interlock() -> tuple[VirtualDevice, object]:
    from labrig.drivers.sim import plant as plant_mod
    from labrig.drivers.sim.daqmx import PlantSource
    from labrig.models import load_actuator

    plant = plant_mod.Plant(plant_mod.PlantConfig(), load_actuator(), FS_HZ)
    source = PlantSource(
        plant,
        {"ai0": "laser", "ai1": "hv_monitor", "ai2": "current_monitor"},
        interlock_line=(0, 0),
    )
    return VirtualDevice(DEVICE, source, noise_V=0.0), plant


def test_the_dead_man_enables_the_hv_while_fed_and_disables_it_when_not() -> None:
    """NidaqDaq with [safety] watchdog_line: configure writes 0 V and makes the watchdog
    (expiry: line low); start arms it and drives the line high (the virtual amplifier's
    interlock closes); feeding every block keeps it so; a loop that stops feeding gets the
    HV disabled by the card itself, and the next refresh is WatchdogExpiredError. Close
    leaves the line low and no task on the card."""
    from dataclasses import replace

    from labrig.drivers.daq import WatchdogExpiredError

    device, plant = _plant_card_with_interlock()
    timeout_s = 0.4
    config = replace(bench_config(), watchdog_line="port0/line0", watchdog_timeout_s=timeout_s)
    with serve(device, port=0) as server:
        daq = NidaqDaq(server.address)
        daq.configure(config)
        assert device.ao_pin_V[0] == 0.0 and not device.line_driven[0, 0]
        level = 0.05  # 100 V
        daq.write(np.full((1, 8 * BLOCK), level))
        daq.start()
        assert device.line_driven[0, 0] and device.line_out[0, 0] == 1
        out = np.empty((3, BLOCK))
        for _ in range(3):
            daq.read(out)
            daq.feed_watchdog()
            daq.write(np.full((1, BLOCK), level))
        assert np.mean(out[1, -100:]) * 2000 == pytest.approx(100.0, rel=0.03)
        assert plant.hv_enabled
        time.sleep(timeout_s + 0.1)  # the loop hangs
        with device.lock:
            device.advance()  # the card notices when a call comes; the expiry time is its own
        assert device.watchdog_expired() and device.line_out[0, 0] == 0
        with pytest.raises(WatchdogExpiredError, match="dead-man expired"):
            daq.feed_watchdog()
        daq.close()
    assert device.task_names == []
    assert device.line_out[0, 0] == 0 and device.ao_pin_V[0] == 0.0
