"""The `Daq` contract, written once and run against every backend.

A backend's test module subclasses `DaqContract` and provides three fixtures:

- `daq_factory`: a callable `(paced: bool = False) -> (daq, config)` giving a fresh,
  unconfigured `Daq` and the `DaqConfig` to use. The config must have a loopback-able AI
  channel (below), at least 8 blocks of `block_size` per second, and an AO0 range that
  includes 0..2 V. `paced=True` asks for a clock that runs in real time (a real card
  always does).
- `loopback`: a `Loopback` naming the AI channel that reads AO0 back linearly (the virtual
  bench: the HV monitor, gain × AO × monitor scale) and its gain and tolerance.
- `held_ao`: a callable `(daq) -> float` returning the value AO0 holds right now, or None
  when the backend cannot observe it (real hardware without a probe): those tests skip.

Optionally `advance`: a callable `(samples) -> None` the tests call before each read of
that many samples on an unpaced DAQ. A backend whose test clock the test itself moves
(the virtual NI card) moves it there, so that no test depends on how fast the machine
runs; the default does nothing (a virtual clock that runs as fast as the reader reads).

Set the class attribute `ao_after_close = "zero"` for a backend whose close() deliberately
writes 0 V; the default "holds" is the real DAC's behaviour after a task is cleared.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
import pytest

from labrig.drivers.daq import (
    BufferOverrunError,
    Daq,
    DaqConfig,
    DaqState,
    DaqStateError,
    OutputUnderrunError,
)

Factory = Callable[..., tuple[Daq, DaqConfig]]


@dataclass(frozen=True)
class Loopback:
    """An AI channel that reads AO0 back: ai ≈ gain · ao, within tolerance_V."""

    ai_name: str
    gain: float
    tolerance_V: float


def _ramp(cfg: DaqConfig, n: int, top_V: float = 2.0) -> np.ndarray:
    """(n_ao, n) block: AO0 ramps 0 → top_V, other channels at their lowest allowed value."""
    block = np.empty((len(cfg.ao), n))
    for i, ch in enumerate(cfg.ao):
        block[i] = min(max(0.0, ch.min_V), ch.max_V)
    block[0] = np.linspace(0.0, top_V, n)
    return block


def _const(cfg: DaqConfig, n: int, value_V: float) -> np.ndarray:
    block = _ramp(cfg, n)
    block[0] = value_V
    return block


def _buffer(cfg: DaqConfig) -> np.ndarray:
    return np.empty((len(cfg.ai), cfg.block_size))


class DaqContract:
    """Behaviour every `Daq` backend must show. Subclass it and provide the fixtures."""

    ao_after_close = "holds"

    @pytest.fixture
    def advance(self) -> Callable[[int], None]:
        return lambda samples: None

    # -- state machine -------------------------------------------------------------------
    def test_calls_before_configure_are_state_errors(self, daq_factory: Factory) -> None:
        daq, cfg = daq_factory()
        assert daq.state is DaqState.UNCONFIGURED
        with pytest.raises(DaqStateError):
            daq.write(_ramp(cfg, 10))
        with pytest.raises(DaqStateError):
            daq.start()
        with pytest.raises(DaqStateError):
            daq.read(_buffer(cfg))
        with pytest.raises(DaqStateError):
            daq.write_now([0.0] * len(cfg.ao))
        daq.close()

    def test_start_needs_a_prefill(self, daq_factory: Factory) -> None:
        daq, cfg = daq_factory()
        daq.configure(cfg)
        assert daq.state is DaqState.CONFIGURED
        with pytest.raises(DaqStateError, match="prefill"):
            daq.start()
        daq.close()

    def test_state_machine(self, daq_factory: Factory) -> None:
        daq, cfg = daq_factory()
        daq.configure(cfg)
        daq.write(_ramp(cfg, 4 * cfg.block_size))
        daq.start()
        assert daq.state is DaqState.RUNNING
        with pytest.raises(DaqStateError):
            daq.configure(cfg)
        with pytest.raises(DaqStateError):
            daq.start()
        daq.stop()
        assert daq.state is DaqState.STOPPED
        daq.stop()  # idempotent
        with pytest.raises(DaqStateError):
            daq.read(_buffer(cfg))
        daq.close()
        assert daq.state is DaqState.CLOSED
        for call in (
            lambda: daq.configure(cfg),
            lambda: daq.write(_ramp(cfg, 10)),
            lambda: daq.start(),
            lambda: daq.read(_buffer(cfg)),
            lambda: daq.write_now([0.0] * len(cfg.ao)),
        ):
            with pytest.raises(DaqStateError):
                call()

    def test_close_is_idempotent_and_a_context_manager_closes(self, daq_factory: Factory) -> None:
        daq, cfg = daq_factory()
        daq.configure(cfg)
        daq.close()
        daq.close()
        assert daq.state is DaqState.CLOSED
        other, cfg = daq_factory()
        with other:  # type: ignore[attr-defined]
            other.configure(cfg)
            other.write(_ramp(cfg, 2 * cfg.block_size))
            other.start()
        assert other.state is DaqState.CLOSED

    # -- argument checks -----------------------------------------------------------------
    def test_shapes_ranges_and_values_are_checked(self, daq_factory: Factory) -> None:
        daq, cfg = daq_factory()
        daq.configure(cfg)
        n_ao = len(cfg.ao)
        with pytest.raises(ValueError, match="shape"):
            daq.write(np.zeros((n_ao + 1, 10)))
        with pytest.raises(ValueError, match="shape"):
            daq.write(np.zeros(10))
        bad = _ramp(cfg, 10)
        bad[0, 3] = np.nan
        with pytest.raises(ValueError, match="NaN"):
            daq.write(bad)
        high = _const(cfg, 10, cfg.ao[0].max_V + 0.5)
        with pytest.raises(ValueError, match="outside"):
            daq.write(high)
        with pytest.raises(ValueError):
            daq.write_now([0.0] * (n_ao + 1))
        daq.write(_ramp(cfg, 2 * cfg.block_size))
        daq.start()
        with pytest.raises(ValueError, match="float64"):
            daq.read(np.empty((len(cfg.ai), cfg.block_size + 1)))
        with pytest.raises(ValueError, match="float64"):
            daq.read(np.empty((len(cfg.ai), cfg.block_size), dtype=np.float32))
        assert daq.samples_read == 0  # nothing consumed by refused calls
        daq.close()

    # -- timing --------------------------------------------------------------------------
    def test_ao_and_ai_are_sample_aligned(
        self, daq_factory: Factory, loopback: Loopback, advance: Callable[[int], None]
    ) -> None:
        daq, cfg = daq_factory()
        blocks = 4
        ramp = _ramp(cfg, blocks * cfg.block_size)
        daq.configure(cfg)
        daq.write(ramp)
        daq.start()
        row = cfg.ai_index(loopback.ai_name)
        got = []
        buf = _buffer(cfg)
        for _ in range(blocks):
            advance(cfg.block_size)
            assert daq.read(buf) == cfg.block_size
            got.append(buf[row].copy())
        daq.close()
        echo = np.concatenate(got)
        expected = loopback.gain * ramp[0]
        np.testing.assert_allclose(echo, expected, atol=loopback.tolerance_V)
        # and in step: lag 0 fits better than a lag of one sample either way
        err = {
            lag: np.mean(np.abs(echo[5:-5] - np.roll(expected, lag)[5:-5])) for lag in (-1, 0, 1)
        }
        assert min(err, key=err.get) == 0
        assert daq.samples_read == blocks * cfg.block_size

    def test_writing_ahead_streams_without_gaps(
        self, daq_factory: Factory, loopback: Loopback, advance: Callable[[int], None]
    ) -> None:
        daq, cfg = daq_factory()
        n = cfg.block_size
        total = 12
        wave = _ramp(cfg, total * n)
        daq.configure(cfg)
        daq.write(wave[:, : 2 * n])
        daq.start()
        row = cfg.ai_index(loopback.ai_name)
        buf = _buffer(cfg)
        echo = []
        for j in range(total):
            if j + 2 < total:
                daq.write(wave[:, (j + 2) * n : (j + 3) * n])
            advance(n)
            daq.read(buf)
            echo.append(buf[row].copy())
            assert daq.samples_written - daq.samples_read == min(2, total - 1 - j) * n
        daq.close()
        np.testing.assert_allclose(
            np.concatenate(echo), loopback.gain * wave[0], atol=loopback.tolerance_V
        )

    def test_reading_past_the_written_output_is_an_underrun(
        self, daq_factory: Factory, advance: Callable[[int], None]
    ) -> None:
        daq, cfg = daq_factory()
        daq.configure(cfg)
        daq.write(_ramp(cfg, cfg.block_size))
        daq.start()
        buf = _buffer(cfg)
        advance(cfg.block_size)
        daq.read(buf)
        advance(cfg.block_size)
        with pytest.raises(OutputUnderrunError, match="underrun"):
            daq.read(buf)
        daq.write_now([0.0] * len(cfg.ao))  # the safe state still works after the fault
        daq.close()

    def test_a_slow_reader_on_the_paced_clock_overruns(self, daq_factory: Factory) -> None:
        daq, cfg = daq_factory(paced=True)
        cfg = replace(cfg, input_buffer_s=2 * cfg.block_size / cfg.sample_rate_Hz)
        block_s = cfg.block_size / cfg.sample_rate_Hz
        daq.configure(cfg)
        daq.write(_const(cfg, 40 * cfg.block_size, 0.0))
        daq.start()
        time.sleep(8 * block_s)  # four buffers' worth behind
        with pytest.raises(BufferOverrunError, match="overrun"):
            daq.read(_buffer(cfg))
        daq.close()

    # -- the safe-state path ----------------------------------------------------------------
    def test_write_now_works_in_any_state_but_closed(
        self,
        daq_factory: Factory,
        loopback: Loopback,
        held_ao: Callable[[Daq], float] | None,
        advance: Callable[[int], None],
    ) -> None:
        daq, cfg = daq_factory()
        n_ao = len(cfg.ao)
        daq.configure(cfg)
        daq.write_now([0.25] + [0.0] * (n_ao - 1))
        if held_ao is not None:
            assert held_ao(daq) == pytest.approx(0.25)
        daq.write(_ramp(cfg, 2 * cfg.block_size))
        daq.start()
        buf = _buffer(cfg)
        advance(cfg.block_size)
        daq.read(buf)
        daq.write_now([0.5] + [0.0] * (n_ao - 1))  # while running: takes effect at once
        for _ in range(3):
            advance(cfg.block_size)
            daq.read(buf)
        np.testing.assert_allclose(
            buf[cfg.ai_index(loopback.ai_name), -10:],
            loopback.gain * 0.5,
            atol=loopback.tolerance_V,
        )
        daq.stop()
        daq.write_now([0.0] * n_ao)
        if held_ao is not None:
            assert held_ao(daq) == 0.0
        daq.close()
        with pytest.raises(DaqStateError):
            daq.write_now([0.0] * n_ao)

    def test_after_a_failed_stream_the_outputs_work_on_demand(
        self,
        daq_factory: Factory,
        held_ao: Callable[[Daq], float] | None,
        advance: Callable[[int], None],
    ) -> None:
        """The shutdown path's fallback: an underrun ends the stream; `open_on_demand`
        frees the channels, `write_now` and `hold` step the output, and a new configure
        streams again."""
        daq, cfg = daq_factory()
        n_ao = len(cfg.ao)
        daq.configure(cfg)
        daq.write(_const(cfg, cfg.block_size, 1.0))
        daq.start()
        buf = _buffer(cfg)
        advance(cfg.block_size)
        daq.read(buf)
        advance(cfg.block_size)
        with pytest.raises(OutputUnderrunError):
            daq.read(buf)
        daq.open_on_demand()
        assert daq.state is DaqState.STOPPED
        for level in (0.75, 0.5, 0.0):
            daq.write_now([level] + [0.0] * (n_ao - 1))
            daq.hold(0.01)
            if held_ao is not None:
                assert held_ao(daq) == pytest.approx(level)
        with pytest.raises(DaqStateError):
            daq.write(_const(cfg, cfg.block_size, 0.0))  # a stream needs configure again
        daq.configure(cfg)
        daq.write(_const(cfg, 2 * cfg.block_size, 0.0))
        daq.start()
        advance(cfg.block_size)
        daq.read(buf)
        daq.close()
        with pytest.raises(DaqStateError):
            daq.hold(0.01)

    def test_ao_holds_its_value_after_stop_and_close(
        self,
        daq_factory: Factory,
        held_ao: Callable[[Daq], float] | None,
        advance: Callable[[int], None],
    ) -> None:
        if held_ao is None:
            pytest.skip("this backend cannot observe the value its AO holds")
        daq, cfg = daq_factory()
        n = cfg.block_size
        wave = np.concatenate([_ramp(cfg, 2 * n, 1.5), _const(cfg, 2 * n, 1.5)], axis=1)
        daq.configure(cfg)
        daq.write(wave)
        daq.start()
        buf = _buffer(cfg)
        for _ in range(4):
            advance(n)
            daq.read(buf)
        daq.stop()
        assert held_ao(daq) == pytest.approx(1.5)  # not 0 V: the software must write it
        daq.close()
        if self.ao_after_close == "zero":
            assert held_ao(daq) == 0.0
        else:
            assert held_ao(daq) == pytest.approx(1.5)
