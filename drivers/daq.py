"""The `Daq` protocol: what the application needs from a data-acquisition card.

One sample clock drives both directions: AO sample k and AI sample k fall on the same clock
edge (on the PXIe-6361, AO is clocked from /<dev>/ai/SampleClock and started first). Output
is streamed: the caller writes blocks ahead of the read position and the card generates
them in order; input is read in blocks into arrays the caller preallocates, so the hot loop
allocates nothing. `write_now` is the on-demand path for the safe state (0 V), usable in any
state, even after an error.

When the stream itself has failed (an overrun, an underrun), `open_on_demand` ends it and
readies the channels for software-timed use: `write_now` sets the outputs, `hold(seconds)`
lets time pass with them held (a sleep on a card; the virtual bench's clock runs on by that
much), and `read_now` reads one sample of every input. The shutdown path ramps the drive
down that way (labrig/measure/shutdown.py); a backend whose card is gone raises `DaqFault`.

`DaqBase` holds the state machine and the argument checks once for every backend (the
python-microscope pattern: validation in the base class, device work in `_do_*`).
"""

from __future__ import annotations

import threading
import time
from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass
from enum import Enum
from typing import Protocol, runtime_checkable

import numpy as np

TERMINAL_CONFIGS = ("differential", "rse", "nrse", "pseudodifferential", "default")


# -- errors ----------------------------------------------------------------------------------
class DaqFault(Exception):
    """A fault reported by the DAQ, with the device's code (0 if none) and message."""

    def __init__(self, message: str, code: int = 0) -> None:
        super().__init__(message if not code else f"{message} (DAQ error {code})")
        self.code = code
        self.device_message = message


class BufferOverrunError(DaqFault):
    """Input samples were overwritten before they were read: the reader fell behind."""


class OutputUnderrunError(DaqFault):
    """The output ran out of written samples: the writer fell behind the clock."""


class DeviceMissingError(DaqFault):
    """The device (or a channel of it) does not exist or cannot be accessed."""


class DriverMissingError(DaqFault):
    """The vendor driver is not installed on this machine."""


class WatchdogExpiredError(DaqFault):
    """The hardware dead-man expired: the loop did not refresh it in time, and the line to
    the amplifier's interlock fell to its safe state (the HV is disabled)."""


class DaqStateError(RuntimeError):
    """A call in the wrong state (e.g. read before start): a programming error."""


# -- configuration ---------------------------------------------------------------------------
@dataclass(frozen=True)
class AiChannel:
    """One analog input: a logical name and the card's physical channel."""

    name: str  # e.g. "laser", "hv_monitor", "current_monitor"
    physical: str  # e.g. "PXI1Slot2/ai0"
    min_V: float = -10.0
    max_V: float = 10.0
    terminal: str = "differential"


@dataclass(frozen=True)
class AoChannel:
    """One analog output; its range is the bench limit divided by the amplifier gain."""

    name: str  # e.g. "drive"
    physical: str  # e.g. "PXI1Slot2/ao0"
    min_V: float = 0.0
    max_V: float = 10.0


@dataclass(frozen=True)
class DaqConfig:
    """Channels and the one sample clock they share."""

    device: str
    sample_rate_Hz: float
    ai: tuple[AiChannel, ...]
    ao: tuple[AoChannel, ...]
    block_size: int  # samples per channel per read block
    input_buffer_s: float = 2.0  # host input buffer; overrun when unread data exceed it
    #: the hardware dead-man: a DO line ("port0/line0") wired to the amplifier's interlock,
    #: held high while a watchdog timer the loop refreshes every block runs; None: none
    watchdog_line: str | None = None
    watchdog_timeout_s: float = 0.1

    def __post_init__(self) -> None:
        if not self.sample_rate_Hz > 0:
            raise ValueError(f"sample rate {self.sample_rate_Hz!r} Hz must be > 0")
        if self.block_size < 1:
            raise ValueError(f"block size {self.block_size!r} must be >= 1")
        if not self.ai or not self.ao:
            raise ValueError("a DAQ configuration needs at least one AI and one AO channel")
        for ch in self.ai:
            if ch.terminal not in TERMINAL_CONFIGS:
                raise ValueError(
                    f"AI {ch.name}: terminal {ch.terminal!r} not in {TERMINAL_CONFIGS}"
                )
            if not ch.min_V < ch.max_V:
                raise ValueError(f"AI {ch.name}: range {ch.min_V}..{ch.max_V} V is empty")
        for ch in self.ao:
            if not ch.min_V < ch.max_V:
                raise ValueError(f"AO {ch.name}: range {ch.min_V}..{ch.max_V} V is empty")
        if self.watchdog_line is not None and not self.watchdog_timeout_s > 0:
            raise ValueError(f"watchdog timeout {self.watchdog_timeout_s!r} s must be > 0")
        names = [c.name for c in self.ai + self.ao]
        if len(set(names)) != len(names):
            raise ValueError(f"channel names must be unique: {names}")

    @property
    def input_buffer_samples(self) -> int:
        return max(2 * self.block_size, round(self.input_buffer_s * self.sample_rate_Hz))

    def ai_index(self, name: str) -> int:
        return [c.name for c in self.ai].index(name)


class DaqState(Enum):
    UNCONFIGURED = "unconfigured"
    CONFIGURED = "configured"
    RUNNING = "running"
    STOPPED = "stopped"
    CLOSED = "closed"


# -- the protocol ------------------------------------------------------------------------------
@runtime_checkable
class Daq(Protocol):
    """configure → write (prefill) → start → {read, write}* → stop → close; write_now anytime."""

    @property
    def config(self) -> DaqConfig | None: ...

    @property
    def state(self) -> DaqState: ...

    @property
    def samples_read(self) -> int:
        """Samples per channel read so far (the read position)."""
        ...

    @property
    def samples_written(self) -> int:
        """Samples per channel queued for output so far (the write position)."""
        ...

    def configure(self, config: DaqConfig) -> None: ...

    def write(self, block: np.ndarray) -> None:
        """Queue output samples, shape (n_ao, n), volts at the AO pins."""
        ...

    def start(self) -> None: ...

    def read(self, out: np.ndarray, timeout_s: float = 10.0) -> int:
        """Fill `out` (n_ai, block_size) with the next block; return samples per channel."""
        ...

    def write_now(self, values: Sequence[float]) -> None:
        """Set each AO channel at once (on demand, outside the clock): the safe-state path."""
        ...

    def open_on_demand(self) -> None:
        """End the stream (a failed one too) and ready the channels for on-demand use.

        Raises `DaqFault` when the card does not answer. The DAQ is then stopped: a new
        stream needs `configure` again."""
        ...

    def read_now(self) -> np.ndarray:
        """One on-demand sample of every AI channel, volts, shape (n_ai,)."""
        ...

    def hold(self, seconds: float) -> None:
        """Let `seconds` pass with the outputs where on-demand writes left them."""
        ...

    def feed_watchdog(self) -> None:
        """Refresh the hardware dead-man (`DaqConfig.watchdog_line`), once per block read.

        Raises `WatchdogExpiredError` if it has already expired. Nothing to do without one."""
        ...

    def stop(self) -> None: ...

    def close(self) -> None: ...


class DaqBase(ABC):
    """State machine and argument checks shared by every backend."""

    def __init__(self) -> None:
        self._config: DaqConfig | None = None
        self._state = DaqState.UNCONFIGURED
        self._read = 0
        self._written = 0

    # -- read-only state
    @property
    def config(self) -> DaqConfig | None:
        return self._config

    @property
    def state(self) -> DaqState:
        return self._state

    @property
    def samples_read(self) -> int:
        return self._read

    @property
    def samples_written(self) -> int:
        return self._written

    # -- checked public calls
    def configure(self, config: DaqConfig) -> None:
        if self._state in (DaqState.RUNNING, DaqState.CLOSED):
            raise DaqStateError(f"cannot configure a DAQ that is {self._state.value}")
        self._do_configure(config)
        self._config = config
        self._read = self._written = 0
        self._state = DaqState.CONFIGURED

    def write(self, block: np.ndarray) -> None:
        cfg = self._require(DaqState.CONFIGURED, DaqState.RUNNING)
        block = np.asarray(block, dtype=float)
        if block.ndim != 2 or block.shape[0] != len(cfg.ao):
            raise ValueError(f"AO block must have shape ({len(cfg.ao)}, n), got {block.shape}")
        if not np.all(np.isfinite(block)):
            raise ValueError("AO block holds NaN or inf")
        for i, ch in enumerate(cfg.ao):
            lo, hi = block[i].min(initial=ch.min_V), block[i].max(initial=ch.min_V)
            if lo < ch.min_V - 1e-12 or hi > ch.max_V + 1e-12:
                raise ValueError(
                    f"AO {ch.name}: samples {lo:.4g}..{hi:.4g} V outside {ch.min_V}..{ch.max_V} V"
                )
        self._do_write(block)
        self._written += block.shape[1]

    def start(self) -> None:
        self._require(DaqState.CONFIGURED, DaqState.STOPPED)
        if self._written <= self._read:
            raise DaqStateError("write output samples ahead before start (prefill)")
        self._do_start()
        self._state = DaqState.RUNNING

    def read(self, out: np.ndarray, timeout_s: float = 10.0) -> int:
        cfg = self._require(DaqState.RUNNING)
        if out.shape != (len(cfg.ai), cfg.block_size) or out.dtype != np.float64:
            raise ValueError(
                f"read buffer must be float64 of shape ({len(cfg.ai)}, {cfg.block_size}), "
                f"got {out.dtype} {out.shape}"
            )
        n = self._do_read(out, timeout_s)
        self._read += n
        return n

    def write_now(self, values: Sequence[float]) -> None:
        if self._state is DaqState.CLOSED:
            raise DaqStateError("cannot write to a closed DAQ")
        cfg = self._config
        if cfg is None:
            raise DaqStateError("configure the DAQ before writing to it")
        vals = np.asarray(values, dtype=float)
        if vals.shape != (len(cfg.ao),) or not np.all(np.isfinite(vals)):
            raise ValueError(f"write_now needs {len(cfg.ao)} finite value(s), got {values!r}")
        self._do_write_now(vals)

    def open_on_demand(self) -> None:
        cfg = self._on_demand_config("open_on_demand")
        try:
            self.stop()
        except DaqFault:  # a failed stream may not stop cleanly; it is ended below anyway
            pass
        finally:
            if self._state is not DaqState.CLOSED:
                self._state = DaqState.STOPPED
        self._do_open_on_demand(cfg)

    def read_now(self) -> np.ndarray:
        cfg = self._on_demand_config("read_now")
        if self._state is DaqState.RUNNING:
            raise DaqStateError("read_now is for on-demand use: open_on_demand first")
        values = np.asarray(self._do_read_now(cfg), dtype=float)
        if values.shape != (len(cfg.ai),):
            raise DaqFault(f"on-demand read returned shape {values.shape}, not ({len(cfg.ai)},)")
        return values

    def hold(self, seconds: float) -> None:
        self._on_demand_config("hold")
        if not (seconds >= 0 and np.isfinite(seconds)):
            raise ValueError(f"hold {seconds!r} s: must be a finite number >= 0")
        if self._state is DaqState.RUNNING:
            raise DaqStateError("hold is for on-demand use: open_on_demand first")
        self._do_hold(seconds)

    def feed_watchdog(self) -> None:
        if self._state is DaqState.RUNNING:
            self._do_feed_watchdog()

    def _do_feed_watchdog(self) -> None:  # noqa: B027 (a backend without a dead-man)
        """Refresh the dead-man; backends without one (simulated, replay) have none to feed."""

    def _on_demand_config(self, call: str) -> DaqConfig:
        if self._state is DaqState.CLOSED:
            raise DaqStateError(f"cannot {call} on a closed DAQ")
        if self._config is None:
            raise DaqStateError(f"configure the DAQ before {call}")
        return self._config

    def stop(self) -> None:
        if self._state is DaqState.RUNNING:
            self._do_stop()
            self._state = DaqState.STOPPED

    def close(self) -> None:
        if self._state is DaqState.CLOSED:
            return
        self.stop()
        self._do_close()
        self._state = DaqState.CLOSED

    def __enter__(self) -> DaqBase:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _require(self, *states: DaqState) -> DaqConfig:
        if self._state not in states:
            allowed = " or ".join(s.value for s in states)
            raise DaqStateError(f"DAQ is {self._state.value}; this call needs it {allowed}")
        assert self._config is not None
        return self._config

    # -- backend hooks
    @abstractmethod
    def _do_configure(self, config: DaqConfig) -> None: ...

    @abstractmethod
    def _do_write(self, block: np.ndarray) -> None: ...

    @abstractmethod
    def _do_start(self) -> None: ...

    @abstractmethod
    def _do_read(self, out: np.ndarray, timeout_s: float) -> int: ...

    @abstractmethod
    def _do_write_now(self, values: np.ndarray) -> None: ...

    @abstractmethod
    def _do_stop(self) -> None: ...

    @abstractmethod
    def _do_close(self) -> None: ...

    # -- on-demand hooks (after open_on_demand; the stream is stopped): a backend without
    # on-demand input says so in the fault, and the shutdown path then ramps on writes only
    def _do_open_on_demand(self, config: DaqConfig) -> None:  # noqa: B027 (optional hook)
        """Release what the stream held so that on-demand writes and reads can run."""

    def _do_read_now(self, config: DaqConfig) -> np.ndarray:
        raise DaqFault(f"{type(self).__name__}: no on-demand input on this backend")

    def _do_hold(self, seconds: float) -> None:
        time.sleep(seconds)


class SerializedDaq(DaqBase):
    """A `DaqBase` whose task-changing calls take one re-entrant lock.

    The GUI's emergency stop calls `write_now` and `stop` from the Qt thread while the
    worker thread writes; without the lock a stop could land between a write's state check
    and its work. `read` is not locked here (a hardware read blocks for up to a block and
    must not delay a stop; the stop makes it fail instead); a backend whose read can be
    made interruptible may lock it too. `_on_stopped` lets a backend wake a waiting read.
    """

    def __init__(self) -> None:
        super().__init__()
        self._lock = threading.RLock()

    def configure(self, config: DaqConfig) -> None:
        with self._lock:
            super().configure(config)

    def write(self, block: np.ndarray) -> None:
        with self._lock:
            super().write(block)

    def start(self) -> None:
        with self._lock:
            super().start()

    def write_now(self, values: Sequence[float]) -> None:
        with self._lock:
            super().write_now(values)

    def open_on_demand(self) -> None:
        with self._lock:
            super().open_on_demand()
            self._on_stopped()

    def read_now(self) -> np.ndarray:
        with self._lock:
            return super().read_now()

    def feed_watchdog(self) -> None:
        with self._lock:
            super().feed_watchdog()

    def stop(self) -> None:
        with self._lock:
            super().stop()
            self._on_stopped()

    def close(self) -> None:
        with self._lock:
            super().close()
            self._on_stopped()

    def _on_stopped(self) -> None:
        """Called under the lock after stop and close (e.g. to wake a waiting reader)."""
