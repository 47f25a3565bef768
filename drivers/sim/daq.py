"""A simulated DAQ in front of the virtual bench's plant, implementing the `Daq` protocol.

Two clocks. Virtual (`paced=False`, tests and scripted runs): the clock advances exactly as
fast as the reader reads, so a run is deterministic and as fast as the plant. Paced
(`paced=True`, the GUI): the clock follows the wall clock from `start()`; a read waits for
its block, and a reader that falls behind by more than the input buffer gets
`BufferOverrunError`, as on the real card.

Like the PXIe-6361 (hardware.md §1.4), the AO holds the last value it generated after
`stop()` and after `close()`: nothing here returns it to 0 V, so tests can prove that the
software does. `ao_history` holds the most recent values the AO produced (clocked samples as
they are generated, `write_now` values as they are written), in order: the last
`history_samples` of them (about 52 s at 20 kS/s by default), so that a run of any length
keeps a fixed amount of memory. Running summaries cover the whole life of the card: how
many values it produced (`ao_values_produced`) and the lowest and highest value AO0 ever
held (`ao_min_V`, `ao_max_V`, counting its power-on 0 V).

AO channel 0 drives the amplifier; further AO channels are generated and recorded only.
While the task is stopped the virtual physics is frozen: the plant resumes where it was,
with one exception: when the DAC holds a value the plant has not yet seen (an emergency
stop or a fault wrote 0 V with the clock stopped), `configure` first runs the plant for
`FOLLOW_S` at the held value, since a real amplifier follows its input between runs.

On demand (after `open_on_demand`, the shutdown path's fallback when the stream failed):
`write_now` sets the held value, `hold(s)` runs the plant for s at it (paced: after waiting
s on the clock; virtual: at once), and `read_now` returns the AI of the plant's latest
sample (a value written since has had no time to act yet). An injected device-missing or
driver-missing fault makes on-demand calls raise.

Threads: one owner thread reads and writes, but `stop`, `write_now` and `close` (the safe
state) may come from any other thread at any time, e.g. a GUI's emergency stop while the
reader waits for its block. One lock serialises every public call; a paced read releases it
while it waits for the clock, and a stop wakes it: the read then raises `DaqStateError`
instead of generating more output after the 0 V. So the safe state's 0 V is always the last
value the AO produced, and the waiting reader returns at once.
"""

from __future__ import annotations

import contextlib
import math
import threading
import time
from collections import deque
from collections.abc import Callable, Mapping

import numpy as np

from labrig.drivers.daq import (
    BufferOverrunError,
    DaqConfig,
    DaqFault,
    DaqState,
    DaqStateError,
    DeviceMissingError,
    DriverMissingError,
    OutputUnderrunError,
    SerializedDaq,
)
from labrig.drivers.sim.plant import Plant

#: NI-DAQmx codes the real card reports for the same conditions.
CODE_OVERRUN = -200279
CODE_UNDERRUN = -200290
CODE_DEVICE_MISSING = -200220
CODE_TIMEOUT = -200284
#: Plant time run at the held AO value before a new run, when the plant has not seen it.
FOLLOW_S = 0.2

#: AO values per channel the card keeps for inspection (8 MiB per channel; 52 s at 20 kS/s).
HISTORY_SAMPLES = 1 << 20


class SimDaq(SerializedDaq):
    """The virtual bench's DAQ card.

    `ai_map` maps an AI channel's physical name (e.g. "Sim1/ai0") or logical name to a plant
    output ("laser", "hv_monitor", "current_monitor"); without an entry, a channel whose
    logical name is a plant output reads that output.
    """

    def __init__(
        self,
        plant: Plant,
        paced: bool = False,
        ai_map: Mapping[str, str] | None = None,
        *,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
        history_samples: int = HISTORY_SAMPLES,
    ) -> None:
        super().__init__()
        if history_samples < 1:
            raise ValueError(f"history_samples = {history_samples!r}: keep at least one value")
        self.plant = plant
        self.paced = paced
        self._ai_map = dict(ai_map or {})
        for key, output in self._ai_map.items():
            if output not in plant.outputs:
                raise ValueError(
                    f"ai_map[{key!r}] = {output!r}: not a plant output ({', '.join(plant.outputs)})"
                )
        self._clock = clock
        self._sleep = sleep
        # `_wake` lets stop/close end a paced wait (on SerializedDaq's lock)
        self._wake = threading.Condition(self._lock)
        self.history_samples = int(history_samples)
        self._history: deque[np.ndarray] = deque()  # the newest blocks of AO values
        self._history_n = 0  # values held in `_history` (per channel)
        self.ao_values_produced = 0  # every value the AO produced, per channel
        self._last = np.zeros(1)  # the DAC's power-on value (ideal 0 V)
        self._plant_ao_V = 0.0  # the last AO0 value the plant has processed
        self._checked_s = 0.0  # plant time of the latest device check
        self._last_ai: np.ndarray | None = None  # the plant's latest AI sample
        self._ao0_min = self._ao0_max = 0.0  # over its life, the power-on 0 V included
        self._reset_run()

    # -- serialised calls (SerializedDaq); the read is locked too: its paced wait releases
    # the lock, and a stop or close wakes it (see the module docstring)
    def read(self, out: np.ndarray, timeout_s: float = 10.0) -> int:
        with self._lock:
            return super().read(out, timeout_s)

    def _on_stopped(self) -> None:
        self._wake.notify_all()

    # -- what tests look at -------------------------------------------------------------
    @property
    def ao_history_all(self) -> np.ndarray:
        """The last `history_samples` AO values produced, shape (n_ao, n), oldest first
        (write_now values included)."""
        with self._lock:
            if not self._history:
                return np.zeros((self._last.size, 0))
            width = max(h.shape[0] for h in self._history)
            out = np.concatenate([_pad_rows(h, width) for h in self._history], axis=1)
        return out[:, -self.history_samples :]

    @property
    def ao_history(self) -> np.ndarray:
        """The last `history_samples` values AO0 (the amplifier's input) produced, in order."""
        return self.ao_history_all[0]

    @property
    def ao_history_start(self) -> int:
        """Position of `ao_history[0]` among all values produced (0: nothing was dropped)."""
        with self._lock:
            return self.ao_values_produced - min(self._history_n, self.history_samples)

    @property
    def ao_min_V(self) -> float:
        """The lowest value AO0 ever held (its power-on 0 V included)."""
        return self._ao0_min

    @property
    def ao_max_V(self) -> float:
        """The highest value AO0 ever held (its power-on 0 V included): 0.0 proves that no
        voltage ever reached the amplifier, however long the run."""
        return self._ao0_max

    @property
    def last_ao_V(self) -> float:
        """The value AO0 holds now (it holds after stop and close, like the real DAC)."""
        return float(self._last[0])

    @property
    def last_ao_all_V(self) -> np.ndarray:
        return self._last.copy()

    # -- internals -----------------------------------------------------------------------
    def _reset_run(self) -> None:
        self._queue: list[np.ndarray] = []
        self._queued = 0
        self._generated = 0  # samples per channel generated (= acquired) in this run
        self._acquired: list[np.ndarray] = []
        self._acquired_n = 0
        self._overwritten = 0  # acquired samples dropped unread (the buffer was full)
        self._fault: DaqFault | None = None
        self._hold: np.ndarray | None = None  # set by write_now while running
        self._t0 = 0.0
        self._ai_rows = np.zeros(0, dtype=int)

    def _check_device(self, where: str, device: str, t_s: float) -> None:
        # the latest time any call looked at: a device found missing stays missing
        t_s = self._checked_s = max(t_s, self._checked_s)
        fault = self.plant.pending_daq_fault(t_s, ("driver-missing", "device-missing"))
        if fault == "driver-missing":
            raise DriverMissingError(
                f"sim DAQ ({where}): the NI-DAQmx driver is not installed (injected fault); "
                'install NI-DAQmx or choose backend = "sim"'
            )
        if fault == "device-missing":
            raise DeviceMissingError(
                f"sim DAQ ({where}): device {device!r} not found (injected fault); check the "
                "device name in NI MAX and the cabling",
                CODE_DEVICE_MISSING,
            )

    def _take(self, n: int) -> np.ndarray:
        """Pop n queued AO samples (padded with the held value after write_now)."""
        cfg = self._config
        assert cfg is not None
        parts: list[np.ndarray] = []
        need = n
        while need and self._queue:
            head = self._queue[0]
            if head.shape[1] <= need:
                parts.append(head)
                need -= head.shape[1]
                self._queue.pop(0)
            else:
                parts.append(head[:, :need])
                self._queue[0] = head[:, need:]
                need = 0
        if need:
            assert self._hold is not None
            parts.append(np.repeat(self._hold[:, None], need, axis=1))
        self._queued -= n - need
        return np.concatenate(parts, axis=1)

    def _generate(self, n: int) -> None:
        """Run the clock n samples on: generate AO through the plant, acquire AI.

        In blocks of at most `block_size`, and the acquired samples are held only up to the
        input buffer (plus a block), like the card's: a reader that stalled for an hour
        (a suspended laptop) costs the time to simulate that hour, not its memory."""
        cfg = self._config
        assert cfg is not None
        while n > 0:
            k = min(n, cfg.block_size)
            ao = self._take(k)
            ai = self.plant.process(ao[0])[self._ai_rows]
            for i, ch in enumerate(cfg.ai):
                np.clip(ai[i], ch.min_V, ch.max_V, out=ai[i])
            self._acquired.append(ai)
            self._acquired_n += k
            self._generated += k
            self._record(ao)
            self._plant_ao_V, self._last_ai = float(ao[0, -1]), ai[:, -1].copy()
            self._drop_unread(max(cfg.input_buffer_samples, cfg.block_size) + cfg.block_size)
            n -= k

    def _drop_unread(self, keep: int) -> None:
        """Forget the oldest acquired samples beyond `keep` (only ever after an overrun:
        a reader within the buffer never has more waiting); the read position still counts
        them, so the overrun is reported, not hidden."""
        while self._acquired_n > keep:
            head = self._acquired[0]
            drop = min(head.shape[1], self._acquired_n - keep)
            if drop == head.shape[1]:
                self._acquired.pop(0)
            else:
                self._acquired[0] = head[:, drop:]
            self._acquired_n -= drop
            self._overwritten += drop

    def _record(self, values: np.ndarray) -> None:
        """Keep AO values (n_ao, n) just produced: the newest in `_history`, all in the
        summaries. Whole blocks are dropped from the front once the rest still holds
        `history_samples`, so memory stays bounded by that plus one block."""
        self._history.append(values)
        self._history_n += values.shape[1]
        self.ao_values_produced += values.shape[1]
        self._ao0_min = min(self._ao0_min, float(values[0].min()))
        self._ao0_max = max(self._ao0_max, float(values[0].max()))
        while self._history_n - self._history[0].shape[1] >= self.history_samples:
            self._history_n -= self._history.popleft().shape[1]
        self._last = values[:, -1].copy()

    def _available_output(self) -> int:
        return np.iinfo(np.int64).max if self._hold is not None else self._queued

    def _clock_position(self) -> int:
        """Samples the clock has produced since start (paced mode)."""
        cfg = self._config
        assert cfg is not None
        return math.floor((self._clock() - self._t0) * cfg.sample_rate_Hz + 1e-6)

    def _advance_to(self, position: int) -> None:
        """Generate up to `position`, or until the written output runs dry (underrun)."""
        want = position - self._generated
        have = self._available_output()
        self._generate(min(want, have))
        if want > have:
            self._fault = OutputUnderrunError(
                f"sim DAQ: output underrun at sample {self._generated}: the AO ran out of written "
                "samples; write blocks ahead of the read position",
                CODE_UNDERRUN,
            )
            raise self._fault

    def _pop_acquired(self, out: np.ndarray) -> None:
        n = out.shape[1]
        data = np.concatenate(self._acquired, axis=1) if len(self._acquired) > 1 else None
        if data is None:
            data = self._acquired[0]
        out[:] = data[:, :n]
        rest = data[:, n:]
        self._acquired = [rest] if rest.shape[1] else []
        self._acquired_n -= n

    # -- DaqBase hooks ---------------------------------------------------------------------
    def _do_configure(self, config: DaqConfig) -> None:
        self._check_device("configure", config.device, self.plant.time_s)
        if self._ai_rows.size and self._plant_ao_V != float(self._last[0]):
            self._run_held(round(FOLLOW_S * self.plant.sample_rate_Hz))
        rate = self.plant.sample_rate_Hz
        if abs(config.sample_rate_Hz - rate) > 1e-9 * rate:
            raise ValueError(
                f"sim DAQ: sample rate {config.sample_rate_Hz:g} Hz differs from the virtual "
                f"bench's {rate:g} Hz; build the plant at the configured rate"
            )
        rows = []
        for ch in config.ai:
            output = self._ai_map.get(ch.physical) or self._ai_map.get(ch.name)
            if output is None and ch.name in self.plant.outputs:
                output = ch.name
            if output is None:
                raise DeviceMissingError(
                    f"sim DAQ: AI channel {ch.name!r} ({ch.physical}) is not wired to the virtual "
                    f"bench; name it or map it (ai_map) to one of {', '.join(self.plant.outputs)}",
                    CODE_DEVICE_MISSING,
                )
            rows.append(self.plant.outputs.index(output))
        self._reset_run()
        self._ai_rows = np.array(rows, dtype=int)
        if self._last.size != len(config.ao):
            self._last = _pad_rows(self._last[:, None], len(config.ao))[:, 0]

    def _do_write(self, block: np.ndarray) -> None:
        if self._hold is not None:
            raise DaqStateError("write_now ended the output stream; stop and configure again")
        self._queue.append(block.copy())
        self._queued += block.shape[1]

    def _do_start(self) -> None:
        if self._state is DaqState.STOPPED:
            raise DaqStateError("configure again before restarting a stopped DAQ")
        assert self._config is not None
        self._check_device("start", self._config.device, self.plant.time_s)
        self._t0 = self._clock()

    def _do_read(self, out: np.ndarray, timeout_s: float) -> int:
        cfg = self._config
        assert cfg is not None
        if self._fault is not None:
            raise type(self._fault)(self._fault.device_message, self._fault.code)
        n = cfg.block_size
        # the read position after this block
        end = self._generated - self._acquired_n - self._overwritten + n
        block_end_s = self.plant.time_s + n / cfg.sample_rate_Hz
        self._check_device("read", cfg.device, block_end_s)
        injected = self.plant.pending_daq_fault(block_end_s, ("buffer-overrun", "output-underrun"))
        if injected == "buffer-overrun":
            self._fault = BufferOverrunError(
                "sim DAQ: input buffer overrun (injected): the reader fell behind the sample "
                "clock; read larger blocks or do less per block",
                CODE_OVERRUN,
            )
            raise self._fault
        if injected == "output-underrun":
            self._fault = OutputUnderrunError(
                "sim DAQ: output underrun (injected): the AO ran out of written samples; "
                "write blocks ahead of the read position",
                CODE_UNDERRUN,
            )
            raise self._fault
        if self.paced:
            position = self._clock_position()
            backlog = position - (end - n)
            if backlog > cfg.input_buffer_samples:
                self._advance_to(min(position, self._generated + self._available_output()))
                self._fault = BufferOverrunError(
                    f"sim DAQ: input buffer overrun: {backlog} samples waiting, buffer holds "
                    f"{cfg.input_buffer_samples}; read faster or enlarge input_buffer_s",
                    CODE_OVERRUN,
                )
                raise self._fault
            if position < end:
                wait_s = (end - position) / cfg.sample_rate_Hz
                if wait_s > timeout_s:
                    self._wait(timeout_s)
                    raise DaqFault(
                        f"sim DAQ: read timed out after {timeout_s:g} s waiting for {n} samples; "
                        "raise the timeout or read smaller blocks",
                        CODE_TIMEOUT,
                    )
                self._wait(wait_s)
                position = end
            self._advance_to(position)
        else:
            self._advance_to(end)
        self._pop_acquired(out)
        return n

    def _wait(self, seconds: float) -> None:
        """Wait for the clock with the lock released; after a stop or close meanwhile, raise.

        The default sleep waits on the condition, so a stop from another thread ends the
        wait at once; an injected sleep (a test's fake clock) is called with the lock
        released.
        """
        if self._sleep is time.sleep:
            self._wake.wait(seconds)
        else:
            self._lock.release()  # held once: by `read`, which called us
            try:
                self._sleep(seconds)
            finally:
                self._lock.acquire()
        if self._state is not DaqState.RUNNING:
            raise DaqStateError(
                f"sim DAQ: {self._state.value} while a read was waiting for its samples"
            )

    def _do_write_now(self, values: np.ndarray) -> None:
        if self._state is DaqState.RUNNING:
            if self.paced and self._fault is None:
                with contextlib.suppress(OutputUnderrunError):
                    self._advance_to(self._clock_position())
            # The clocked output ends; the AO holds this value while AI keeps acquiring.
            self._queue.clear()
            self._queued = 0
            self._hold = values.copy()
        self._record(values[:, None].copy())

    def _run_held(self, n: int) -> None:
        """Run the plant n samples with AO0 at the held value (on demand, clock stopped)."""
        cfg = self._config
        assert cfg is not None
        if n > 0:
            ai = self.plant.process(np.full(n, float(self._last[0])))[self._ai_rows, -1]
            for i, ch in enumerate(cfg.ai):
                ai[i] = min(max(ai[i], ch.min_V), ch.max_V)
            self._plant_ao_V, self._last_ai = float(self._last[0]), ai

    def _do_open_on_demand(self, config: DaqConfig) -> None:
        self._check_device("on-demand", config.device, self.plant.time_s)
        self._queue.clear()
        self._queued = 0
        self._hold = None

    def _do_read_now(self, config: DaqConfig) -> np.ndarray:
        self._check_device("read_now", config.device, self.plant.time_s)
        if self._last_ai is None:  # the plant has not run yet: its first sample
            self._run_held(1)
        assert self._last_ai is not None
        return self._last_ai.copy()

    def _do_hold(self, seconds: float) -> None:
        # called unlocked (DaqBase.hold): wait on the clock first, then run the plant
        if self.paced:
            self._sleep(seconds)
        with self._lock:
            if self._state is DaqState.CLOSED:
                raise DaqStateError("sim DAQ: closed during hold")
            assert self._config is not None
            self._check_device("hold", self._config.device, self.plant.time_s)
            self._run_held(round(seconds * self.plant.sample_rate_Hz))

    def _do_stop(self) -> None:
        if self.paced and self._fault is None:
            # Samples the clock generated before the stop reached the amplifier.
            with contextlib.suppress(OutputUnderrunError):
                self._advance_to(self._clock_position())
        self._queue.clear()
        self._queued = 0
        self._acquired.clear()
        self._acquired_n = 0
        self._overwritten = 0

    def _do_close(self) -> None:
        self._queue.clear()
        self._queued = 0
        self._acquired.clear()
        self._acquired_n = 0


def _pad_rows(block: np.ndarray, rows: int) -> np.ndarray:
    """Pad or cut a (k, n) block to `rows` rows (new rows hold 0 V)."""
    if block.shape[0] == rows:
        return block
    if block.shape[0] > rows:
        return block[:rows]
    return np.vstack([block, np.zeros((rows - block.shape[0], block.shape[1]))])
