"""A virtual NI PXIe-6361 with NI-DAQmx task semantics, for the virtual device server.

This module holds the device, its tasks and their buffers; `daqmx_server.py` turns gRPC
calls of the official nidaqmx client into calls here. Nothing here imports grpc or nidaqmx:
the DAQmx constants used are spelled out below, with their names.

Time is wall time (`clock`, default `time.monotonic`): a running AI task has acquired
floor((now - t0) * rate) samples, a client that reads too slowly overflows its buffer, and
one that writes too slowly starves its output, exactly as on the card. Work is done lazily:
every call first brings the device up to `now` (`_advance`). Per AI clock edge the signal
source sees the AO pin voltages and answers the AI pin voltages, so AO sample k drives
AI sample k when AO is clocked from /<dev>/ai/SampleClock (hardware.md §1.2).

The plant's own time is the AI sample clock: while no AI task runs, the plant does not move.

Card facts used (hardware.md §1.1): 16 AI (8 differential pairs ai0/ai8 … ai7/ai15), AI
ranges ±10/5/2/1/0.5/0.2/0.1 V [R], 2 MS/s single channel and 1 MS/s aggregate over
scanned channels [V], 2 AO at ±10/±5 V [V], AO 2.857 MS/s with one channel and 2 MS/s per
channel with two [R/S], timebase 100 MHz (minimum rate 100 MHz / 2**32).
"""

from __future__ import annotations

import math
import re
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

# -- DAQmx constants (nidaqmx.constants / error_codes, values checked against nidaqmx 1.7.0) --
CHAN_AI, CHAN_AO = 10100, 10102  # ChannelType
VOLTAGE = 10322  # UsageTypeAI.VOLTAGE == UsageTypeAO.VOLTAGE
VOLTS = 10348  # VoltageUnits.VOLTS
TERM_RSE, TERM_NRSE, TERM_DIFF, TERM_PSEUDO, TERM_DEFAULT = 10083, 10078, 10106, 12529, -1
CONTINUOUS, FINITE = 10123, 10178  # AcquisitionType
ALLOW_REGEN, DONT_ALLOW_REGEN = 10097, 10158  # RegenerationMode
OVERWRITE, DO_NOT_OVERWRITE = 10252, 10159  # OverwriteMode
SAMPLE_CLOCK, ON_DEMAND = 10388, 10390  # SampleTimingType
TRIG_DIG_EDGE, TRIG_NONE = 10150, 10230  # TriggerType
RISING = 10280  # Edge
GROUP_BY_CHANNEL, GROUP_BY_SCAN = 0, 1  # FillMode
X_SERIES = 15858  # ProductCategory.X_SERIES_DAQ
BUS_PXIE = 14706  # BusType.PXIE
READ_ALL_AVAILABLE = -1
TASK_START, TASK_STOP, TASK_VERIFY, TASK_COMMIT, TASK_RESERVE, TASK_UNRESERVE, TASK_ABORT = range(7)

# error codes
E_SAMPLES_NO_LONGER_AVAILABLE = -200279
E_SAMPLES_NOT_YET_AVAILABLE = -200284
E_GEN_STOPPED_REGEN_OLD = -200290
E_CANNOT_YET_WRITE = -200292
E_INVALID_DEVICE_ID = -200220
E_DEV_CANNOT_BE_ACCESSED = -201003
E_PHYS_CHAN_DOES_NOT_EXIST = -200170
E_RESOURCE_RESERVED = -50103
E_INVALID_ATTRIBUTE_VALUE = -200077
E_ATTRIBUTE_NOT_SUPPORTED = -200452
E_INVALID_TASK = -200088
E_DUPLICATE_TASK = -200089
E_DUPLICATE_CHAN_NAME = -200489
E_BUFFER_EMPTY_AT_START = -200462
E_READ_BUFFER_TOO_SMALL = -200229
E_ROUTE_NOT_FOUND = -89120
E_NO_CHANS_IN_TASK = -200478
E_WRONG_CHAN_TYPE = -200430

#: Messages as NI-DAQmx words them (first lines), for GetErrorString and error details.
ERROR_MESSAGES: dict[int, str] = {
    E_SAMPLES_NO_LONGER_AVAILABLE: (
        "The application is not able to keep up with the hardware acquisition.\n"
        "Increasing the buffer size, reading the data more frequently, or specifying a fixed "
        "number of samples to read instead of reading all available samples might correct "
        "the problem."
    ),
    E_SAMPLES_NOT_YET_AVAILABLE: (
        "Some or all of the samples requested have not yet been acquired.\nTo wait for the "
        "samples to become available use a longer read timeout or read later in your program."
    ),
    E_GEN_STOPPED_REGEN_OLD: (
        "The generation has stopped to prevent the regeneration of old samples. Your "
        "application was unable to write samples to the background buffer fast enough to "
        "prevent old samples from being regenerated."
    ),
    E_CANNOT_YET_WRITE: (
        "Some or all of the samples to write could not be written to the buffer yet. More "
        "space will free up as samples currently in the buffer are generated."
    ),
    E_INVALID_DEVICE_ID: "Device identifier is invalid.",
    E_DEV_CANNOT_BE_ACCESSED: (
        "Device cannot be accessed.\nPossible causes: Device is no longer present in the "
        "system. Device is not powered."
    ),
    E_PHYS_CHAN_DOES_NOT_EXIST: "Physical channel specified does not exist on this device.",
    E_RESOURCE_RESERVED: (
        "The specified resource is reserved. The operation could not be completed as specified."
    ),
    E_INVALID_ATTRIBUTE_VALUE: "Requested value is not a supported value for this property.",
    E_ATTRIBUTE_NOT_SUPPORTED: (
        "Specified property is not supported by the device or is not applicable to the task."
    ),
    E_INVALID_TASK: "Task specified is invalid or does not exist.",
    E_DUPLICATE_TASK: "Task cannot contain a channel with the specified name, or the task name "
    "is already in use.",
    E_DUPLICATE_CHAN_NAME: "Specified channel cannot be added to the task, because a channel "
    "with the same name is already in the task.",
    E_BUFFER_EMPTY_AT_START: "Generation cannot be started, because the output buffer is empty.",
    E_READ_BUFFER_TOO_SMALL: "Buffer is too small to fit read data.",
    E_ROUTE_NOT_FOUND: "Source terminal to be routed could not be found on the device.",
    E_NO_CHANS_IN_TASK: "Task contains no channels.",
    E_WRONG_CHAN_TYPE: "Operation cannot be performed on the channels in this task.",
}


class DaqmxError(Exception):
    """A DAQmx status code with its message, as the driver would return it."""

    def __init__(
        self,
        code: int,
        detail: str = "",
        *,
        task: str = "",
        samps_per_chan_read: int | None = None,
        samps_per_chan_written: int | None = None,
    ) -> None:
        base = ERROR_MESSAGES.get(code, "")
        parts = [p for p in (base, detail) if p]
        if task:
            parts.append(f"Task Name: {task}")
        parts.append(f"Status Code: {code}")
        self.code = code
        self.message = "\n\n".join(parts)
        self.samps_per_chan_read = samps_per_chan_read
        self.samps_per_chan_written = samps_per_chan_written
        super().__init__(self.message)


# -- signal sources --------------------------------------------------------------------------
class SignalSource(Protocol):
    """What the device's AI pins see: AO pin volts (n_ao, n) → AI volts (len(ai_pins), n)."""

    def __call__(self, ao_V: np.ndarray, ai_pins: Sequence[int]) -> np.ndarray: ...


class PlantLike(Protocol):
    outputs: Sequence[str]

    def process(self, ao_V: np.ndarray) -> np.ndarray: ...


class PlantSource:
    """Wires a plant (`process(ao0 volts) -> (n_outputs, n)`) to AI pins by name.

    `plant` is a plant, or a factory `rate_Hz -> plant` that is called when an AI task
    starts at a rate the present plant was not built for (a `Plant` steps at a fixed rate).
    `ai_map` maps physical AI names ("ai0" or "PXI1Slot2/ai0") to plant outputs ("laser").
    The plant is advanced on every AI clock edge, whichever pins are scanned, so its time
    stays continuous; unmapped pins read 0 V (the device adds its noise). DAQ faults the
    plant has scheduled (`pending_daq_fault`) are raised by the device as DAQmx errors.
    """

    def __init__(
        self,
        plant: PlantLike | Callable[[float], PlantLike],
        ai_map: Mapping[str, str],
        ao_pin: int = 0,
    ) -> None:
        self._factory: Callable[[float], PlantLike] | None = None
        if hasattr(plant, "process"):
            self.plant: PlantLike | None = plant  # type: ignore[assignment]
        else:
            self._factory = plant  # type: ignore[assignment]
            self.plant = None
        self.ai_map = dict(ai_map)
        self.ao_pin = ao_pin
        self._pins = {_pin_index(phys, "ai"): out for phys, out in ai_map.items()}
        if self.plant is not None:
            self._check_outputs(self.plant)

    def _check_outputs(self, plant: PlantLike) -> None:
        outputs = list(plant.outputs)
        for pin, out in self._pins.items():
            if out not in outputs:
                raise ValueError(f"ai_map: ai{pin} → {out!r} is not a plant output {outputs}")
        self._row = {pin: outputs.index(out) for pin, out in self._pins.items()}

    def on_start(self, rate_Hz: float) -> None:
        """An AI task starts at `rate_Hz`: build a plant for that rate if needed."""
        if self._factory is None:
            return
        current = getattr(self.plant, "sample_rate_Hz", None)
        if self.plant is None or current is None or abs(current - rate_Hz) > 1e-9 * rate_Hz:
            self.plant = self._factory(rate_Hz)
            self._check_outputs(self.plant)

    def pending_daq_fault(self, t_s: float) -> str | None:
        fn = getattr(self.plant, "pending_daq_fault", None)
        if not callable(fn):
            return None
        return fn(float(getattr(self.plant, "time_s", t_s)))  # the plant's own clock

    def __call__(self, ao_V: np.ndarray, ai_pins: Sequence[int]) -> np.ndarray:
        if self.plant is None:
            raise RuntimeError("PlantSource: no plant yet (on_start was not called)")
        y = np.asarray(self.plant.process(ao_V[self.ao_pin]), dtype=float)
        out = np.zeros((len(ai_pins), ao_V.shape[1]))
        for i, pin in enumerate(ai_pins):
            row = self._row.get(pin)
            if row is not None:
                out[i] = y[row]
        return out


def zero_source(ao_V: np.ndarray, ai_pins: Sequence[int]) -> np.ndarray:
    """Nothing connected: every AI pin reads 0 V (plus the device's noise)."""
    return np.zeros((len(ai_pins), ao_V.shape[1]))


def _pin_index(name: str, kind: str) -> int:
    m = re.fullmatch(rf"(?:.*/)?{kind}(\d+)", name.strip(), flags=re.IGNORECASE)
    if not m:
        raise ValueError(f"{name!r} is not an {kind.upper()} channel name like '{kind}0'")
    return int(m.group(1))


# -- the card --------------------------------------------------------------------------------
@dataclass(frozen=True)
class CardSpec:
    """Capabilities of the simulated card (PXIe-6361 unless told otherwise)."""

    product_type: str = "PXIe-6361"
    n_ai: int = 16
    n_ao: int = 2
    ai_ranges_V: tuple[float, ...] = (10.0, 5.0, 2.0, 1.0, 0.5, 0.2, 0.1)
    ao_ranges_V: tuple[float, ...] = (10.0, 5.0)
    ai_max_single_rate_Hz: float = 2.0e6
    ai_max_aggregate_rate_Hz: float = 1.0e6
    ao_max_rate_1ch_Hz: float = 2.857142857e6
    ao_max_rate_per_ch_Hz: float = 2.0e6
    min_rate_Hz: float = 100e6 / 2**32
    serial_number: int = 0x1A2B3C4D


@dataclass
class Channel:
    name: str  # virtual channel name
    kind: str  # "ai" / "ao"
    pin: int
    physical: str
    min_V: float
    max_V: float
    range_V: float
    terminal: int = TERM_DIFF


@dataclass
class VirtualTask:
    """One DAQmx task: channels, timing, trigger, buffer and run state."""

    name: str
    device: VirtualDevice
    channels: list[Channel] = field(default_factory=list)
    timing: int = ON_DEMAND
    rate_Hz: float = 1000.0
    clock_source: str = ""
    sample_mode: int = FINITE
    samps_per_chan: int = 1000
    start_trigger: str = ""
    regen_mode: int = ALLOW_REGEN
    overwrite: int = DO_NOT_OVERWRITE
    buffer_size: int | None = None  # explicit (Set*BufInputBufSize / OutputBufSize)
    running: bool = False
    committed: bool = False
    error: DaqmxError | None = None
    # stream state (per channel, samples)
    buf: np.ndarray | None = None
    written: int = 0  # AO: samples per channel written since the buffer was made
    generated: int = 0  # AO: samples per channel generated
    regen_len: int = 0  # AO regeneration: length of the waveform that repeats
    acquired: int = 0  # AI: samples per channel acquired
    read_pos: int = 0  # AI: next sample to read
    t0: float = math.nan  # wall time of edge 0 of this task's clock
    edge0: int = 0  # AO on the AI clock: AI edge index of AO sample 0
    armed: bool = False  # waiting for a start trigger / the AI clock

    @property
    def kind(self) -> str:
        return self.channels[0].kind if self.channels else ""

    @property
    def pins(self) -> list[int]:
        return [c.pin for c in self.channels]

    @property
    def hw_timed(self) -> bool:
        return self.timing == SAMPLE_CLOCK

    def fail(self, code: int) -> None:
        if self.error is None:
            self.error = DaqmxError(code, task=self.name)

    def check(self) -> None:
        if self.error is not None:
            raise DaqmxError(
                self.error.code,
                task=self.name,
                samps_per_chan_read=0 if self.kind == "ai" else None,
            )


class VirtualDevice:
    """A PXIe-6361 named `name`, its tasks and their reservations; thread-safe.

    `source` computes the AI pins from the AO pins per block of AI clock edges.
    `noise_V` is the rms noise added to every AI sample (seeded, reproducible).
    """

    def __init__(
        self,
        name: str = "PXI1Slot2",
        source: SignalSource = zero_source,
        *,
        spec: CardSpec | None = None,
        noise_V: float = 2e-4,
        seed: int = 0,
        clock: Callable[[], float] = time.monotonic,
        max_chunk: int = 65536,
    ) -> None:
        self.name = name
        self.spec = spec or CardSpec()
        self.source = source
        self.noise_V = noise_V
        self.clock = clock
        self.present = True  # False: the card was removed (every call → -201003)
        self.ao_pin_V = np.zeros(self.spec.n_ao)  # what each AO pin drives now
        self._rng = np.random.default_rng(seed)
        self._tasks: dict[str, VirtualTask] = {}
        self._lock = threading.RLock()
        self._unnamed = 0
        self._max_chunk = max_chunk

    # -- names -------------------------------------------------------------------------
    @property
    def ai_physical(self) -> list[str]:
        return [f"{self.name}/ai{i}" for i in range(self.spec.n_ai)]

    @property
    def ao_physical(self) -> list[str]:
        return [f"{self.name}/ao{i}" for i in range(self.spec.n_ao)]

    @property
    def terminals(self) -> list[str]:
        d = self.name
        return [
            f"/{d}/ai/SampleClock",
            f"/{d}/ai/StartTrigger",
            f"/{d}/ao/SampleClock",
            f"/{d}/ao/StartTrigger",
        ] + [f"/{d}/PFI{i}" for i in range(16)]

    def check_device(self, device: str) -> None:
        if device.lower() != self.name.lower():
            raise DaqmxError(
                E_INVALID_DEVICE_ID,
                f"Device Specified: {device}\n\nSuggested Device(s): {self.name}",
            )
        if not self.present:
            raise DaqmxError(E_DEV_CANNOT_BE_ACCESSED, f"Device: {self.name}")

    def remove(self) -> None:
        """Simulate the card disappearing (chassis off, cable pulled): -201003 from now on."""
        with self._lock:
            self.present = False
            for t in self._tasks.values():
                if t.running:
                    t.fail(E_DEV_CANNOT_BE_ACCESSED)

    # -- tasks -------------------------------------------------------------------------
    def create_task(self, name: str, behavior: int = 0) -> tuple[VirtualTask, bool]:
        """Create (or, with AUTO/attach behaviour, attach to) a task; return it and 'new'."""
        with self._lock:
            if not name:
                name = f"_unnamedTask<{self._unnamed}>"
                self._unnamed += 1
            existing = self._tasks.get(name)
            if existing is not None:
                if behavior == 1:  # INITIALIZE_NEW
                    raise DaqmxError(E_DUPLICATE_TASK, f"Task Name: {name}")
                return existing, False
            if behavior == 2:  # ATTACH_TO_EXISTING
                raise DaqmxError(E_INVALID_TASK, f"Task Name: {name}")
            task = VirtualTask(name, self)
            self._tasks[name] = task
            return task, True

    def task(self, name: str) -> VirtualTask:
        task = self._tasks.get(name)
        if task is None:
            raise DaqmxError(E_INVALID_TASK, f"Task Name: {name}")
        return task

    def clear_task(self, name: str) -> None:
        with self._lock:
            task = self._tasks.get(name)
            if task is None:
                raise DaqmxError(E_INVALID_TASK, f"Task Name: {name}")
            self._advance()
            self._stop(task)
            del self._tasks[name]

    @property
    def task_names(self) -> list[str]:
        return list(self._tasks)

    # -- channels ----------------------------------------------------------------------
    def _parse_physical(self, spec: str, kind: str) -> list[tuple[int, str]]:
        """'PXI1Slot2/ai0:2, PXI1Slot2/ai5' → [(0, name), (1, …), (2, …), (5, …)]."""
        out: list[tuple[int, str]] = []
        device = ""
        for item in [s.strip() for s in spec.split(",") if s.strip()]:
            if "/" in item:
                device, local = item.lstrip("/").split("/", 1)
            elif device:
                local = item
            else:
                raise DaqmxError(E_INVALID_DEVICE_ID, f"Physical Channel: {item}")
            self.check_device(device)
            m = re.fullmatch(rf"{kind}(\d+)(?::(\d+))?", local, flags=re.IGNORECASE)
            n_max = self.spec.n_ai if kind == "ai" else self.spec.n_ao
            if not m:
                raise DaqmxError(
                    E_PHYS_CHAN_DOES_NOT_EXIST,
                    f"Physical Channel Name: {local}\n\nDevice: {self.name}",
                )
            lo = int(m.group(1))
            hi = int(m.group(2)) if m.group(2) is not None else lo
            step = 1 if hi >= lo else -1
            for pin in range(lo, hi + step, step):
                if pin >= n_max:
                    raise DaqmxError(
                        E_PHYS_CHAN_DOES_NOT_EXIST,
                        f"Physical Channel Name: {kind}{pin}\n\nDevice: {self.name}",
                    )
                out.append((pin, f"{self.name}/{kind}{pin}"))
        if not out:
            raise DaqmxError(E_PHYS_CHAN_DOES_NOT_EXIST, f"Physical Channel: {spec!r}")
        return out

    def _range(self, ranges: Sequence[float], lo: float, hi: float, prop: str) -> float:
        for r in sorted(ranges):
            if -r <= lo and hi <= r:
                return r
        raise DaqmxError(
            E_INVALID_ATTRIBUTE_VALUE,
            f"Property: {prop}\n\nRequested Value: {lo:g} .. {hi:g}\n\n"
            f"Maximum Value: {max(ranges):g}\n\nMinimum Value: {-max(ranges):g}",
        )

    def add_channels(
        self,
        task_name: str,
        kind: str,
        physical: str,
        assign: str,
        min_V: float,
        max_V: float,
        terminal: int = TERM_DEFAULT,
        units: int = VOLTS,
    ) -> None:
        with self._lock:
            task = self.task(task_name)
            if task.running:
                raise DaqmxError(
                    -200479,
                    "Specified operation cannot be performed while the task is running.",
                    task=task.name,
                )
            if task.channels and task.kind != kind:
                raise DaqmxError(
                    E_WRONG_CHAN_TYPE, "Channels of different types in one task.", task=task.name
                )
            if units != VOLTS:
                raise DaqmxError(E_INVALID_ATTRIBUTE_VALUE, "Property: units (only volts)")
            if not min_V < max_V:
                raise DaqmxError(
                    E_INVALID_ATTRIBUTE_VALUE,
                    f"Property: DAQmx_{kind.upper()}_Min\n\nRequested Value: {min_V:g}",
                    task=task.name,
                )
            pins = self._parse_physical(physical, kind)
            ranges = self.spec.ai_ranges_V if kind == "ai" else self.spec.ao_ranges_V
            rng = self._range(ranges, min_V, max_V, f"DAQmx_{kind.upper()}_Max")
            if kind == "ai":
                terminal = TERM_DIFF if terminal == TERM_DEFAULT else terminal
                if terminal not in (TERM_DIFF, TERM_RSE, TERM_NRSE):
                    raise DaqmxError(
                        E_INVALID_ATTRIBUTE_VALUE,
                        f"Property: DAQmx_AI_TermCfg\n\nRequested Value: {terminal}",
                        task=task.name,
                    )
                if terminal == TERM_DIFF:
                    bad = [p for p, _ in pins if p >= self.spec.n_ai // 2]
                    if bad:
                        raise DaqmxError(
                            E_INVALID_ATTRIBUTE_VALUE,
                            f"Property: DAQmx_AI_TermCfg\n\nRequested Value: Differential\n\n"
                            f"Channel Name: ai{bad[0]} (it is the negative input of "
                            f"ai{bad[0] - self.spec.n_ai // 2} in differential mode)",
                            task=task.name,
                        )
            names = [s.strip() for s in assign.split(",") if s.strip()]
            if not names:
                names = [phys for _, phys in pins]
            elif len(names) == 1 and len(pins) > 1:
                names = [f"{names[0]}{i}" for i in range(len(pins))]
            elif len(names) != len(pins):
                raise DaqmxError(
                    E_INVALID_ATTRIBUTE_VALUE,
                    "Channel names do not match the number of physical channels.",
                    task=task.name,
                )
            taken = {c.name.lower() for c in task.channels}
            for (pin, phys), nm in zip(pins, names, strict=True):
                if nm.lower() in taken:
                    raise DaqmxError(E_DUPLICATE_CHAN_NAME, f"Channel Name: {nm}", task=task.name)
                taken.add(nm.lower())
                task.channels.append(Channel(nm, kind, pin, phys, min_V, max_V, rng, terminal))
            task.committed = False

    # -- timing and triggers ---------------------------------------------------------------
    def cfg_samp_clk_timing(
        self, task_name: str, rate_Hz: float, source: str, sample_mode: int, samps_per_chan: int
    ) -> None:
        with self._lock:
            task = self.task(task_name)
            if not rate_Hz > 0 or not math.isfinite(rate_Hz):
                raise DaqmxError(
                    E_INVALID_ATTRIBUTE_VALUE,
                    f"Property: DAQmx_SampClk_Rate\n\nRequested Value: {rate_Hz:g}",
                    task=task.name,
                )
            if sample_mode not in (CONTINUOUS, FINITE):
                raise DaqmxError(
                    E_INVALID_ATTRIBUTE_VALUE,
                    "Property: DAQmx_SampQuant_SampMode (continuous or finite)",
                    task=task.name,
                )
            self._check_terminal(source, task)
            task.timing = SAMPLE_CLOCK
            task.rate_Hz = float(rate_Hz)
            task.clock_source = source
            task.sample_mode = sample_mode
            task.samps_per_chan = int(samps_per_chan)
            task.committed = False

    def _check_terminal(self, term: str, task: VirtualTask) -> None:
        if term in ("", "OnboardClock"):
            return
        norm = "/" + term.lstrip("/")
        device = norm.split("/")[1]
        self.check_device(device)
        if norm.lower() not in {t.lower() for t in self.terminals}:
            raise DaqmxError(E_ROUTE_NOT_FOUND, f"Source Terminal: {term}", task=task.name)

    def cfg_dig_edge_start_trig(self, task_name: str, source: str, edge: int) -> None:
        with self._lock:
            task = self.task(task_name)
            self._check_terminal(source, task)
            task.start_trigger = source
            task.committed = False

    def disable_start_trig(self, task_name: str) -> None:
        with self._lock:
            self.task(task_name).start_trigger = ""

    # -- verification, reservation and the run state --------------------------------------
    def _verify(self, task: VirtualTask) -> None:
        """Checks DAQmx does at commit: channels, rates against the card's limits."""
        if not task.channels:
            raise DaqmxError(E_NO_CHANS_IN_TASK, task=task.name)
        if not task.hw_timed:
            return
        n, s = len(task.channels), self.spec
        if task.kind == "ai":
            max_rate = s.ai_max_single_rate_Hz if n == 1 else s.ai_max_aggregate_rate_Hz / n
        else:
            max_rate = s.ao_max_rate_1ch_Hz if n == 1 else s.ao_max_rate_per_ch_Hz
        if task.rate_Hz > max_rate * (1 + 1e-9) or task.rate_Hz < s.min_rate_Hz:
            raise DaqmxError(
                E_INVALID_ATTRIBUTE_VALUE,
                f"Property: DAQmx_SampClk_Rate\n\nRequested Value: {task.rate_Hz:g}\n\n"
                f"Maximum Value: {max_rate:g}\n\nMinimum Value: {s.min_rate_Hz:g}\n\n"
                f"({n} channel(s); the {s.product_type} scans at most "
                f"{s.ai_max_aggregate_rate_Hz:g} S/s in total over its AI channels)"
                if task.kind == "ai"
                else f"Property: DAQmx_SampClk_Rate\n\nRequested Value: {task.rate_Hz:g}\n\n"
                f"Maximum Value: {max_rate:g}",
                task=task.name,
            )
        if task.kind == "ai" and task.clock_source not in ("", "OnboardClock"):
            raise DaqmxError(
                E_ROUTE_NOT_FOUND,
                f"Source Terminal: {task.clock_source} (the "
                "virtual card clocks AI only from its onboard clock)",
                task=task.name,
            )

    def _holders(self, task: VirtualTask) -> list[VirtualTask]:
        """Other tasks that hold a resource `task` needs."""
        out = []
        for other in self._tasks.values():
            if other is task or not (other.running or other.committed):
                continue
            shared_pin = other.kind == task.kind and set(other.pins) & set(task.pins)
            same_engine = other.kind == task.kind and other.hw_timed and task.hw_timed
            if shared_pin or same_engine:
                out.append(other)
        return out

    def _reserve(self, task: VirtualTask) -> None:
        self._verify(task)
        holders = self._holders(task)
        if holders:
            kind = task.kind.upper()
            raise DaqmxError(
                E_RESOURCE_RESERVED,
                f"Device: {self.name}\n\nResource: {kind} "
                f"{', '.join(c.physical for c in task.channels)} (held by task "
                f"{holders[0].name})",
                task=task.name,
            )

    def _input_buffer(self, task: VirtualTask) -> int:
        if task.buffer_size is not None:
            return max(1, task.buffer_size)
        if task.sample_mode == FINITE:
            return max(1, task.samps_per_chan)
        r = task.rate_Hz  # DAQmx default buffer sizes for continuous input, by rate
        default = (
            1000 if r <= 100 else 10_000 if r <= 10_000 else 100_000 if r <= 1e6 else 1_000_000
        )
        return max(default, task.samps_per_chan)

    def control(self, task_name: str, action: int) -> None:
        with self._lock:
            task = self.task(task_name)
            if action == TASK_START:
                self.start(task_name)
            elif action in (TASK_STOP, TASK_ABORT):
                self.stop(task_name)
            elif action == TASK_VERIFY:
                self._verify(task)
            elif action in (TASK_COMMIT, TASK_RESERVE):
                self._advance()
                self._reserve(task)
                task.committed = True
            elif action == TASK_UNRESERVE:
                task.committed = False

    def start(self, task_name: str) -> None:
        with self._lock:
            self._check_present()
            task = self.task(task_name)
            if task.running:
                return
            self._advance()
            self._reserve(task)
            now = self.clock()
            task.error = None
            n = len(task.channels)
            if task.kind == "ai":
                if not task.hw_timed:
                    task.running = True
                    return
                on_start = getattr(self.source, "on_start", None)
                if callable(on_start):
                    on_start(task.rate_Hz)
                task.buf = np.zeros((n, self._input_buffer(task)))
                task.acquired = task.read_pos = 0
                task.t0 = now
                task.running = True
                # AO tasks waiting for this clock or this start trigger begin with it
                for ao in self._tasks.values():
                    if ao.kind == "ao" and ao.running and ao.armed:
                        self._begin_ao(ao, task, now)
                return
            # AO
            if not task.hw_timed:
                task.running = True
                return
            if task.buf is None or task.written == 0:
                raise DaqmxError(E_BUFFER_EMPTY_AT_START, task=task.name)
            task.generated = 0
            task.regen_len = min(task.written, task.buf.shape[1])
            task.running = True
            ai = self._running_ai()
            follows_ai = self._follows_ai(task)
            if follows_ai and ai is not None and self._uses_ai_clock(task):
                task.armed = False  # joins the running clock at its next edge
                task.edge0 = ai.acquired + 1
                task.t0 = ai.t0 + task.edge0 / ai.rate_Hz
            elif follows_ai:
                task.armed = True  # waits for the AI clock edges / the AI start trigger
            else:
                task.armed = False
                task.t0 = now

    def _uses_ai_clock(self, task: VirtualTask) -> bool:
        return task.clock_source.lower().endswith("/ai/sampleclock")

    def _follows_ai(self, task: VirtualTask) -> bool:
        return self._uses_ai_clock(task) or task.start_trigger.lower().endswith("/ai/starttrigger")

    def _begin_ao(self, ao: VirtualTask, ai: VirtualTask, now: float) -> None:
        ao.armed = False
        ao.edge0 = 0
        ao.t0 = ai.t0

    def stop(self, task_name: str) -> None:
        with self._lock:
            task = self.task(task_name)
            self._advance()
            self._stop(task)

    def _stop(self, task: VirtualTask) -> None:
        task.running = task.committed = task.armed = False
        task.error = None
        if task.kind == "ao" and task.hw_timed:
            # DAQmx discards the buffer content of a stopped non-regenerating task
            task.written = task.generated = task.regen_len = 0
            if task.buf is not None and task.buffer_size is None:
                task.buf = None

    def _running_ai(self) -> VirtualTask | None:
        for t in self._tasks.values():
            if t.kind == "ai" and t.running and t.hw_timed and t.error is None:
                return t
        return None

    def is_task_done(self, task_name: str) -> bool:
        with self._lock:
            task = self.task(task_name)
            self._advance()
            task.check()
            if not task.running:
                return True
            if task.hw_timed and task.sample_mode == FINITE:
                if task.kind == "ai":
                    return task.acquired >= task.samps_per_chan
                return task.generated >= task.samps_per_chan
            return False

    def _check_present(self) -> None:
        if not self.present:
            raise DaqmxError(E_DEV_CANNOT_BE_ACCESSED, f"Device: {self.name}")

    # -- the clock -----------------------------------------------------------------------
    def _advance(self) -> None:
        """Bring every running task up to now: acquire AI, generate AO, check buffers."""
        now = self.clock()
        ai = self._running_ai()
        if ai is not None:
            target = int((now - ai.t0) * ai.rate_Hz)
            if ai.sample_mode == FINITE:
                target = min(target, ai.samps_per_chan)
            while ai.acquired < target and ai.error is None:
                assert ai.buf is not None
                room = ai.buf.shape[1] - (ai.acquired - ai.read_pos)
                n = min(target - ai.acquired, self._max_chunk, room)
                if n <= 0:
                    # the buffer is full of unread samples: DAQmx stops with -200279
                    ai.fail(E_SAMPLES_NO_LONGER_AVAILABLE)
                    break
                self._acquire(ai, n)
        # AO on its own clock (not following a running AI clock) generate by wall time
        for ao in self._tasks.values():
            if ao.kind == "ao" and ao.running and ao.hw_timed and not ao.armed and ao.error is None:
                if self._uses_ai_clock(ao) or (ai is not None and self._follows_ai(ao)):
                    continue  # moved in _acquire, edge by edge with the AI clock
                target = int((now - ao.t0) * ao.rate_Hz)
                if ao.sample_mode == FINITE:
                    target = min(target, ao.samps_per_chan)
                if target > ao.generated:
                    self._generate(ao, ao.generated + np.arange(target - ao.generated))

    def _acquire(self, ai: VirtualTask, n: int) -> None:
        """AI edges [acquired, acquired + n): AO pins at those edges → source → AI buffer."""
        k = ai.acquired + np.arange(n)
        ao_V = np.repeat(self.ao_pin_V[:, None], n, axis=1)
        for ao in self._tasks.values():
            if ao.kind != "ao" or not ao.running or not ao.hw_timed or ao.armed:
                continue
            if ao.error is not None or not self._follows_ai(ao):
                continue
            if self._uses_ai_clock(ao):
                j = k - ao.edge0
            else:  # own clock from the AI start trigger: same timebase, its own rate
                j = np.floor((k / ai.rate_Hz) * ao.rate_Hz + 1e-9).astype(np.int64) - ao.edge0
            sel = j >= 0
            if not sel.any():
                continue
            first = int(np.argmax(sel))
            js = j[first:]
            vals, m = self._generate(ao, js)
            for row, pin in enumerate(ao.pins):
                seg = ao_V[pin, first:]
                seg[:m] = vals[row, :m]
                if m < len(js):
                    seg[m:] = self.ao_pin_V[pin]
        y = np.asarray(self.source(ao_V, ai.pins), dtype=float)
        if y.shape != (len(ai.pins), n):
            raise RuntimeError(f"signal source gave shape {y.shape}, expected {(len(ai.pins), n)}")
        if self.noise_V > 0:
            y = y + self._rng.normal(0.0, self.noise_V, y.shape)
        for row, ch in enumerate(ai.channels):
            np.clip(y[row], -ch.range_V * 1.02, ch.range_V * 1.02, out=y[row])
        assert ai.buf is not None
        cap = ai.buf.shape[1]
        start = ai.acquired % cap
        first = min(n, cap - start)
        ai.buf[:, start : start + first] = y[:, :first]
        if first < n:
            ai.buf[:, : n - first] = y[:, first:]
        ai.acquired += n
        pending = getattr(self.source, "pending_daq_fault", None)
        if callable(pending):
            self._inject(pending(ai.acquired / ai.rate_Hz), ai)

    def _inject(self, fault: str | None, ai: VirtualTask) -> None:
        """A DAQ fault scheduled on the plant (drivers/sim/faults.py), raised as DAQmx would."""
        if fault == "buffer-overrun":
            ai.fail(E_SAMPLES_NO_LONGER_AVAILABLE)
        elif fault == "output-underrun":
            for ao in self._tasks.values():
                if ao.kind == "ao" and ao.running and ao.hw_timed:
                    ao.fail(E_GEN_STOPPED_REGEN_OLD)
        elif fault == "device-missing":
            self.remove()
        # "driver-missing" has no meaning behind a device server: the client's machine
        # needs no driver for gRPC. It is raised by the in-process simulated DAQ only.

    def _generate(self, ao: VirtualTask, js: np.ndarray) -> tuple[np.ndarray, int]:
        """AO samples `js` (increasing, from ao.generated on); underflow stops the task.

        Returns the values (n_ch, len(js)) and how many of them were generated; the pins
        then hold the last generated value.
        """
        assert ao.buf is not None
        n_js = len(js)
        if n_js == 0:
            return np.empty((len(ao.channels), 0)), 0
        last = int(js[-1])
        if ao.regen_mode == ALLOW_REGEN:
            m = n_js
            idx = js % max(ao.regen_len, 1)
        else:
            m = int(np.searchsorted(js, ao.written, side="left"))  # js < written are present
            idx = js[:m] % ao.buf.shape[1]
        vals = ao.buf[:, idx] if m else np.empty((len(ao.channels), 0))
        if m:
            ao.generated = int(js[m - 1]) + 1
            for row, pin in enumerate(ao.pins):
                self.ao_pin_V[pin] = vals[row, m - 1]
        if m < n_js:
            ao.generated = ao.written
            ao.fail(E_GEN_STOPPED_REGEN_OLD)
        elif ao.sample_mode == FINITE and last + 1 >= ao.samps_per_chan:
            ao.running = False
        return vals, m

    # -- streams -------------------------------------------------------------------------
    def read(
        self, task_name: str, n: int, timeout_s: float, array_size: int, fill_mode: int
    ) -> tuple[np.ndarray, int, int]:
        """Read n samples per channel (or all available with n = -1), waiting up to timeout.

        Returns (flat array laid out by `fill_mode` for n requested samples, samples read,
        status): status is 0 or -200284 (timeout: the samples read so far are returned).
        """
        deadline = math.inf if timeout_s < 0 else time.monotonic() + timeout_s
        while True:
            with self._lock:
                self._check_present()
                task = self.task(task_name)
                if task.kind != "ai" or not task.channels:
                    raise DaqmxError(E_WRONG_CHAN_TYPE, task=task.name, samps_per_chan_read=0)
                if not task.running:
                    self.start(task_name)  # DAQmx Read auto-starts a task that is not running
                    task.committed = False
                self._advance()
                task.check()
                avail = task.acquired - task.read_pos
                want = n
                if n == READ_ALL_AVAILABLE:
                    want = (
                        avail
                        if task.sample_mode == CONTINUOUS
                        else (task.samps_per_chan - task.read_pos)
                    )
                n_ch = len(task.channels)
                if want * n_ch > array_size:
                    raise DaqmxError(
                        E_READ_BUFFER_TOO_SMALL,
                        f"Required Buffer Size in Samples: {want * n_ch}\n\n"
                        f"Buffer Size in Samples: {array_size}",
                        task=task.name,
                        samps_per_chan_read=0,
                    )
                if avail >= want:
                    return self._take(task, want, want, fill_mode), want, 0
                remaining_s = (want - avail) / task.rate_Hz
                now = time.monotonic()
                if now >= deadline:
                    got = avail
                    return (
                        self._take(task, got, want, fill_mode),
                        got,
                        E_SAMPLES_NOT_YET_AVAILABLE,
                    )
            time.sleep(max(1e-4, min(remaining_s, deadline - now, 0.05)))

    def _take(self, task: VirtualTask, m: int, n: int, fill_mode: int) -> np.ndarray:
        assert task.buf is not None
        cap = task.buf.shape[1]
        idx = (task.read_pos + np.arange(m)) % cap
        data = task.buf[:, idx] if m else np.empty((len(task.channels), 0))
        task.read_pos += m
        if fill_mode == GROUP_BY_SCAN:
            return np.ascontiguousarray(data.T).ravel()
        if m == n:
            return data.ravel()
        out = np.zeros((len(task.channels), n))
        out[:, :m] = data
        return out.ravel()

    def write(
        self,
        task_name: str,
        data: np.ndarray,
        n: int,
        auto_start: bool,
        timeout_s: float,
        fill_mode: int,
    ) -> int:
        """Write n samples per channel; blocks (up to timeout) while the buffer is full."""
        deadline = math.inf if timeout_s < 0 else time.monotonic() + timeout_s
        with self._lock:
            self._check_present()
            task = self.task(task_name)
            n_ch = len(task.channels)
            if task.kind != "ao" or not n_ch:
                raise DaqmxError(E_WRONG_CHAN_TYPE, task=task.name, samps_per_chan_written=0)
            if data.size < n * n_ch:
                raise DaqmxError(
                    E_INVALID_ATTRIBUTE_VALUE,
                    "Write array smaller than number of samples times channels.",
                    task=task.name,
                    samps_per_chan_written=0,
                )
            block = data[: n * n_ch].reshape(
                (n_ch, n) if fill_mode == GROUP_BY_CHANNEL else (n, n_ch)
            )
            if fill_mode != GROUP_BY_CHANNEL:
                block = block.T
            block = np.clip(block, -self.spec.ao_ranges_V[0], self.spec.ao_ranges_V[0])
            if not task.hw_timed:  # on-demand: the pins change now
                if not task.running and not auto_start:
                    raise DaqmxError(
                        -200846,
                        "Write cannot be performed when the task is not started and "
                        "autostart is false.",
                        task=task.name,
                        samps_per_chan_written=0,
                    )
                implicit = not task.running
                if implicit:
                    self.start(task_name)
                self.ao_pin_V[task.pins] = block[:, -1] if n else self.ao_pin_V[task.pins]
                if implicit:
                    self._stop(task)
                return n
            self._advance()
            task.check()
            if task.buf is None:
                size = (
                    task.buffer_size
                    if task.buffer_size is not None
                    else max(n, task.samps_per_chan)
                )
                task.buf = np.zeros((n_ch, max(1, size)))
            elif not task.running and task.buffer_size is None:
                need = task.written + n
                if need > task.buf.shape[1]:  # before start, an unset buffer grows
                    grown = np.zeros((n_ch, need))
                    grown[:, : task.written] = task.buf[:, : task.written]
                    task.buf = grown
        done = 0
        while True:
            with self._lock:
                self._check_present()
                task = self.task(task_name)
                self._advance()
                task.check()
                assert task.buf is not None
                cap = task.buf.shape[1]
                limit = task.regen_len if (task.regen_mode == ALLOW_REGEN and task.running) else cap
                space = limit - (task.written - task.generated)
                k = min(space, n - done)
                if k > 0:
                    pos = (task.written + np.arange(k)) % (limit if limit else cap)
                    task.buf[:, pos] = block[:, done : done + k]
                    task.written += k
                    done += k
                if done == n:
                    if auto_start and not task.running:
                        self.start(task_name)
                    return n
                now = time.monotonic()
                if not task.running or now >= deadline:
                    raise DaqmxError(
                        E_CANNOT_YET_WRITE, task=task.name, samps_per_chan_written=done
                    )
                wait_s = (n - done) / task.rate_Hz
            time.sleep(max(1e-4, min(wait_s, deadline - now, 0.05)))

    # -- attributes ----------------------------------------------------------------------
    def get_attribute(
        self, category: str, attr: int, task_name: str = "", channel: str = "", device: str = ""
    ) -> Any:
        with self._lock:
            return self._attributes(category, attr, task_name, channel, device, None)

    def set_attribute(
        self, category: str, attr: int, value: Any, task_name: str = "", channel: str = ""
    ) -> None:
        with self._lock:
            self._attributes(category, attr, task_name, channel, "", value, setting=True)

    def reset_attribute(self, category: str, attr: int, task_name: str = "") -> None:
        with self._lock:
            task = self.task(task_name)
            if category == "Buffer" and attr in (0x186C, 0x186D):
                task.buffer_size = None
            elif category == "Write" and attr == 0x1453:
                task.regen_mode = ALLOW_REGEN
            elif category == "Read" and attr == 0x1211:
                task.overwrite = DO_NOT_OVERWRITE
            elif category == "Trig" and attr in (0x1393, 0x1407):
                task.start_trigger = ""
            else:
                raise DaqmxError(E_ATTRIBUTE_NOT_SUPPORTED, f"Property: 0x{attr:X}", task=task.name)

    def _attributes(
        self,
        category: str,
        attr: int,
        task_name: str,
        channel: str,
        device: str,
        value: Any,
        setting: bool = False,
    ) -> Any:
        """The attribute table: one place for every property the client asks about."""
        unsupported = DaqmxError(E_ATTRIBUTE_NOT_SUPPORTED, f"Property: 0x{attr:X}")
        if category == "SystemInfo":
            table = {0x1272: 25, 0x1923: 5, 0x2F22: 0, 0x193B: self.name, 0x1D86: ""}
            if attr in table and not setting:
                return table[attr]
            raise unsupported
        if category in ("Device", "PhysicalChan"):
            name = device.split("/")[0].lstrip("/") if device else self.name
            self.check_device(name)
            s = self.spec
            table = {
                0x0631: s.product_type,
                0x0632: s.serial_number,
                0x29A9: X_SERIES,
                0x2326: BUS_PXIE,
                0x22CA: True,
                0x231E: ", ".join(self.ai_physical),
                0x231F: ", ".join(self.ao_physical),
                0x298C: s.ai_max_single_rate_Hz,
                0x298D: s.ai_max_aggregate_rate_Hz,
                0x298E: s.min_rate_Hz,
                0x2997: s.ao_max_rate_1ch_Hz,
                0x2998: s.min_rate_Hz,
                0x2990: [v for r in sorted(s.ai_ranges_V) for v in (-r, r)],
                0x299B: [v for r in sorted(s.ao_ranges_V) for v in (-r, r)],
                0x2A40: ", ".join(self.terminals),
                0x2A3A: s.n_ai,
                0x2A3B: s.n_ao,
            }
            if attr in table and not setting:
                return table[attr]
            raise unsupported
        task = self.task(task_name)
        self._advance()
        if category == "Task":
            table = {
                0x1276: task.name,
                0x1273: ", ".join(c.name for c in task.channels),
                0x2181: len(task.channels),
                0x230E: self.name if task.channels else "",
                0x29BA: 1 if task.channels else 0,
                0x1274: not task.running,
            }
            if attr in table and not setting:
                return table[attr]
            raise unsupported
        if category == "Chan":
            chans = self._channels(task, channel)
            ch = chans[0]
            getters = {
                0x187F: lambda c: CHAN_AI if c.kind == "ai" else CHAN_AO,
                0x0695: lambda c: VOLTAGE,
                0x1108: lambda c: VOLTAGE,
                0x17DD: lambda c: c.max_V,
                0x17DE: lambda c: c.min_V,
                0x1186: lambda c: c.max_V,
                0x1187: lambda c: c.min_V,
                0x1097: lambda c: c.terminal,
                0x18F5: lambda c: c.physical,
                0x1199: lambda c: c.range_V,
                0x119A: lambda c: -c.range_V,
                0x1915: lambda c: c.range_V,
                0x1916: lambda c: -c.range_V,
                0x1119: lambda c: VOLTS,
                0x1094: lambda c: VOLTS,
            }
            if setting:
                raise unsupported
            if attr in getters:
                return getters[attr](ch)
            raise unsupported
        if category == "Timing":
            if setting:
                if attr == 0x1344:
                    task.rate_Hz = float(value)
                elif attr == 0x1300:
                    task.sample_mode = int(value)
                elif attr == 0x1310:
                    task.samps_per_chan = int(value)
                elif attr == 0x1852:
                    self._check_terminal(str(value), task)
                    task.clock_source = str(value)
                elif attr == 0x1347:
                    task.timing = int(value)
                else:
                    raise unsupported
                task.committed = False
                return None
            source = task.clock_source
            if task.hw_timed and source in ("", "OnboardClock"):
                source = f"/{self.name}/{task.kind}/SampleClockTimebase"
            table = {
                0x1344: task.rate_Hz,
                0x1300: task.sample_mode,
                0x1310: task.samps_per_chan,
                0x1852: source,
                0x1347: task.timing,
            }
            if attr in table:
                return table[attr]
            raise unsupported
        if category == "Trig":
            if setting:
                if attr == 0x1407:
                    self._check_terminal(str(value), task)
                    task.start_trigger = str(value)
                elif attr == 0x1393:
                    if int(value) == TRIG_NONE:
                        task.start_trigger = ""
                else:
                    raise unsupported
                return None
            table = {
                0x1393: TRIG_DIG_EDGE if task.start_trigger else TRIG_NONE,
                0x1407: task.start_trigger,
                0x1404: RISING,
            }
            if attr in table:
                return table[attr]
            raise unsupported
        if category == "Buffer":
            if setting:
                if attr in (0x186C, 0x186D):
                    if task.running:
                        raise DaqmxError(
                            -200479, "Property: buffer size (task running)", task=task.name
                        )
                    task.buffer_size = int(value)
                    if attr == 0x186D:
                        task.buf = None
                        task.written = 0
                    return None
                raise unsupported
            if attr == 0x186C and task.kind == "ai":
                return task.buf.shape[1] if task.buf is not None else self._input_buffer(task)
            if attr == 0x186D and task.kind == "ao":
                if task.buf is not None:
                    return task.buf.shape[1]
                return task.buffer_size or 0
            raise unsupported
        if category == "Read":
            if task.kind != "ai":
                raise DaqmxError(E_WRONG_CHAN_TYPE, task=task.name)
            if setting:
                if attr == 0x1211:
                    task.overwrite = int(value)
                    if task.overwrite != DO_NOT_OVERWRITE:
                        raise DaqmxError(
                            E_INVALID_ATTRIBUTE_VALUE,
                            "Property: DAQmx_Read_"
                            "OverWrite (the virtual card supports only 'do not "
                            "overwrite unread samples')",
                            task=task.name,
                        )
                    return None
                raise unsupported
            avail = task.acquired - task.read_pos
            table = {
                0x217B: len(task.channels),
                0x1223: avail,
                0x192A: task.acquired,
                0x31E8: avail,
                0x1211: task.overwrite,
                0x190A: 10425,
                0x190B: 0,
            }
            if attr in table:
                return table[attr]
            raise unsupported
        if category == "Write":
            if task.kind != "ao":
                raise DaqmxError(E_WRONG_CHAN_TYPE, task=task.name)
            if setting:
                if attr == 0x1453:
                    task.regen_mode = int(value)
                    return None
                raise unsupported
            cap = task.buf.shape[1] if task.buf is not None else (task.buffer_size or 0)
            table = {
                0x217E: len(task.channels),
                0x1453: task.regen_mode,
                0x1460: max(0, cap - (task.written - task.generated)),
                0x192B: task.generated,
                0x190C: 10430,
                0x190D: 0,
            }
            if attr in table:
                return table[attr]
            raise unsupported
        raise unsupported

    def _channels(self, task: VirtualTask, channel: str) -> list[Channel]:
        if not channel:
            if not task.channels:
                raise DaqmxError(E_NO_CHANS_IN_TASK, task=task.name)
            return task.channels
        out = []
        for nm in [s.strip() for s in channel.split(",") if s.strip()]:
            match = [c for c in task.channels if nm.lower() in (c.name.lower(), c.physical.lower())]
            if not match:
                raise DaqmxError(E_PHYS_CHAN_DOES_NOT_EXIST, f"Channel Name: {nm}", task=task.name)
            out.extend(match)
        return out
