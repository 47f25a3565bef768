"""The `Daq` protocol on NI's official `nidaqmx` package: the PXIe-6361 of the bench.

The same code runs against three things, chosen by one constructor argument:

- `NidaqDaq()`: the local NI-DAQmx driver (the PXI controller itself runs labrig);
- `NidaqDaq("pxi-controller:31763")`: an NI gRPC Device Server on the PXI controller (over
  TLS with `tls=GrpcTls(...)`: the server's CA, optionally a client certificate);
- `NidaqDaq("127.0.0.1:31763")`: `labrig sim-server`, the virtual PXIe-6361 wired to the
  virtual bench (drivers/sim/daqmx/).

Two streaming tasks share one sample clock (hardware.md §1.2): the AO task is clocked from
`/<device>/ai/SampleClock` (or started by `/<device>/ai/StartTrigger` on its own clock of
the same rate) and is started before the AI task, so AO sample k and AI sample k fall on the
same clock edge. Output does not regenerate: the caller writes ahead, and a writer that falls
behind gets an underrun instead of a silently repeated waveform. The safe state (0 V) goes
through a separate on-demand task, created after the streaming AO task is cleared so that
the channel is never reserved twice.

Every nidaqmx exception leaves this module as a labrig `DaqFault` subclass (`map_error`).
"""

from __future__ import annotations

import itertools
import logging
import os
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from labrig.drivers.cards import VIRTUAL_CARD_SERIAL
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

_log = logging.getLogger(__name__)

#: DAQmx error codes and the labrig error each one becomes (hardware.md §2.2).
OVERRUN_CODES = frozenset({-200279})
UNDERRUN_CODES = frozenset({-200290, -200016, -200621, -200018})
DEVICE_MISSING_CODES = frozenset({-201003, -200220, -200170})
RESERVED_CODES = frozenset({-50103, -200022})

AoSync = Literal["sample_clock", "start_trigger"]

_TERMINALS = {
    "differential": "DIFF",
    "rse": "RSE",
    "nrse": "NRSE",
    "pseudodifferential": "PSEUDO_DIFF",
    "default": "DEFAULT",
}
_task_ids = itertools.count(1)
#: How long opening waits for a gRPC server to accept the connection.
CONNECT_TIMEOUT_S = 5.0


# -- error mapping ---------------------------------------------------------------------------
def _first_line(text: str) -> str:
    for line in str(text).splitlines():
        if line.strip():
            return line.strip()
    return ""


def _one_line(text: str) -> str:
    """A DAQmx message (several paragraphs) as one line, without the status-code line."""
    lines = [ln.strip() for ln in str(text).splitlines() if ln.strip()]
    return "; ".join(ln for ln in lines if not ln.startswith("Status Code:"))


def map_error(exc: BaseException, where: str = "") -> DaqFault:
    """The labrig error for a nidaqmx (or gRPC) exception, as one line a user can act on."""
    import grpc
    import nidaqmx.errors as nierr

    prefix = f"{where}: " if where else ""
    if isinstance(exc, DaqFault):
        return exc
    if isinstance(exc, nierr.DaqNotFoundError | nierr.DaqNotSupportedError):
        return DriverMissingError(
            f"{prefix}NI-DAQmx driver missing on this machine ({_first_line(str(exc))}); "
            "install NI-DAQmx (python -m nidaqmx installdriver, on a supported OS), or set "
            'grpc = "host:port" in [daq] to use an NI gRPC Device Server or labrig sim-server'
        )
    if isinstance(exc, nierr.DaqFunctionNotSupportedError):
        return DriverMissingError(
            f"{prefix}the installed NI-DAQmx lacks a function labrig needs "
            f"({_first_line(str(exc))}); update NI-DAQmx"
        )
    if isinstance(exc, nierr.RpcError):
        if exc.rpc_code in (grpc.StatusCode.UNAVAILABLE, grpc.StatusCode.DEADLINE_EXCEEDED):
            return DeviceMissingError(
                f"{prefix}cannot reach the NI gRPC Device Server ({_first_line(exc.description)}); "
                "check that it (or labrig sim-server) runs at the [daq] grpc address"
            )
        return DaqFault(
            f"{prefix}gRPC call to the device server failed: {exc.rpc_code.name} "
            f"{_first_line(exc.description)}"
        )
    if isinstance(exc, nierr.DaqError):
        code = int(exc.error_code)
        text = _one_line(str(exc))
        if code in OVERRUN_CODES:
            return BufferOverrunError(
                f"{prefix}input buffer overrun, samples were lost because the reader fell "
                f"behind the card ({text}); read more often or raise input_buffer_s",
                code,
            )
        if code in UNDERRUN_CODES:
            return OutputUnderrunError(
                f"{prefix}output underrun, the drive waveform was not written ahead of the "
                f"clock ({text}); write blocks ahead of the read position",
                code,
            )
        if code in DEVICE_MISSING_CODES:
            return DeviceMissingError(
                f"{prefix}device or channel not found ({text}); check [daq] device and the "
                "channel names against NI MAX (or the sim-server config)",
                code,
            )
        if code in RESERVED_CODES:
            return DaqFault(
                f"{prefix}a channel is reserved by another task ({text}); close the other "
                "program or task using the card (NI MAX test panel, a second labrig)",
                code,
            )
        return DaqFault(f"{prefix}{text}", code)
    return DaqFault(f"{prefix}{type(exc).__name__}: {exc}")


@contextmanager
def _daqmx(where: str) -> Iterator[None]:
    """Turn any nidaqmx/gRPC exception raised inside into a labrig `DaqFault`."""
    import nidaqmx.errors as nierr

    try:
        yield
    except nierr.Error as exc:
        raise map_error(exc, where) from exc


@dataclass(frozen=True)
class GrpcTls:
    """TLS to an NI gRPC Device Server (or `labrig sim-server --tls-cert ...`).

    `root_cert`: the CA certificate (PEM file) that signed the server's certificate.
    `client_cert`/`client_key`: this client's certificate and key, for servers that require
    client certificates (mutual TLS). `server_name`: the name in the server's certificate,
    when it is not the host dialled (gRPC's `grpc.ssl_target_name_override`; the
    certificate is still verified against the CA).
    """

    root_cert: Path
    client_cert: Path | None = None
    client_key: Path | None = None
    server_name: str | None = None

    def __post_init__(self) -> None:
        if (self.client_cert is None) != (self.client_key is None):
            raise ValueError("client_cert and client_key go together (a certificate and its key)")

    def credentials(self) -> Any:
        """grpc.ChannelCredentials from the PEM files; an unreadable file is a DaqFault."""
        import grpc

        def read(path: Path | None) -> bytes | None:
            if path is None:
                return None
            try:
                return Path(path).read_bytes()
            except OSError as exc:
                raise DaqFault(f"gRPC TLS: cannot read {path}: {exc.strerror or exc}") from None

        return grpc.ssl_channel_credentials(
            root_certificates=read(self.root_cert),
            private_key=read(self.client_key),
            certificate_chain=read(self.client_cert),
        )


def grpc_channel(address: str, tls: GrpcTls | None = None) -> Any:
    """A gRPC channel to an NI gRPC Device Server: plain, or TLS when `tls` is given."""
    import grpc

    options: list[tuple[str, Any]] = [
        ("grpc.max_receive_message_length", -1),
        ("grpc.max_send_message_length", -1),
    ]
    if tls is None:
        return grpc.insecure_channel(address, options=options)
    if tls.server_name:
        options.append(("grpc.ssl_target_name_override", tls.server_name))
    return grpc.secure_channel(address, tls.credentials(), options=options)


@dataclass(frozen=True)
class DeviceIdentity:
    """What the driver (or the server) says a device is: read before anything is written."""

    device: str
    product_type: str
    serial_number: int
    is_simulated: bool

    @property
    def labrig_virtual(self) -> bool:
        """Whether this is labrig's virtual card (`labrig sim-server`): simulated, and with
        the serial only it reports (drivers/cards.py `VIRTUAL_CARD_SERIAL`)."""
        return self.is_simulated and self.serial_number == VIRTUAL_CARD_SERIAL

    def describe(self) -> str:
        if self.labrig_virtual:
            kind = "labrig's virtual card"
        elif self.is_simulated:
            kind = "a simulated device"
        else:
            kind = "a real card"
        return f"{self.product_type} serial {self.serial_number:#x} ({kind})"


def ao_buffer_samples(config: DaqConfig) -> int:
    """Host AO buffer per channel: room to write ahead, at least 2 s and the input buffer."""
    return max(
        config.input_buffer_samples, round(2.0 * config.sample_rate_Hz), 4 * config.block_size
    )


def _physical(device: str, name: str) -> str:
    """`ai0` → `PXI1Slot2/ai0`; a name that already names its device is kept."""
    return name if "/" in name else f"{device}/{name}"


class NidaqDaq(SerializedDaq):
    """The PXIe-6361 (real, remote or virtual) through nidaqmx.

    `grpc_address` ("host:port") selects an NI gRPC Device Server, over TLS if `tls` is
    given; None uses the local NI-DAQmx driver. `ao_sync` chooses how AO follows AI:
    "sample_clock" (AO clocked from /<dev>/ai/SampleClock) or "start_trigger" (AO on its own
    clock, started by /<dev>/ai/StartTrigger). `io_timeout_s` bounds blocking writes and the
    safe-state write.
    `zero_on_close` (default True) writes 0 V on demand when closing: a last safety net on
    an HV bench, not a replacement for labrig.bench.safety's safe state (pass False to test that
    the safety layer does it on its own).
    """

    def __init__(
        self,
        grpc_address: str | None = None,
        *,
        tls: GrpcTls | None = None,
        ao_sync: AoSync = "sample_clock",
        io_timeout_s: float = 10.0,
        zero_on_close: bool = True,
    ) -> None:
        super().__init__()
        if ao_sync not in ("sample_clock", "start_trigger"):
            raise ValueError(f"ao_sync {ao_sync!r} must be 'sample_clock' or 'start_trigger'")
        self.grpc_address = grpc_address
        self.tls = tls
        self.ao_sync: AoSync = ao_sync
        self.io_timeout_s = io_timeout_s
        self.zero_on_close = zero_on_close
        self._channel: Any = None  # grpc.Channel when remote
        self._ai: Any = None  # nidaqmx.Task
        self._ao: Any = None
        self._reader: Any = None
        self._writer: Any = None
        self._ao_stream_ended = False  # write_now cleared the streaming AO task
        self._failed = False  # an error has already been reported to the caller

    # -- task factory ----------------------------------------------------------------------
    def _new_task(self, role: str) -> Any:
        """A fresh nidaqmx.Task, local or on the gRPC server, with a unique name."""
        import nidaqmx

        name = f"labrig-{role}-{os.getpid()}-{next(_task_ids)}"
        if self.grpc_address is None:
            return nidaqmx.Task(name)
        if self._channel is None:
            self._channel = grpc_channel(self.grpc_address, self.tls)
        return nidaqmx.Task(
            name, grpc_options=nidaqmx.GrpcSessionOptions(self._channel, session_name=name)
        )

    def identify(self, device: str) -> DeviceIdentity:
        """The device's product type, serial number and whether it is simulated, as the
        driver or the gRPC server reports them; touches no channel (a `DaqFault` when the
        device or the server does not answer)."""
        import nidaqmx
        from nidaqmx.system import Device

        with _daqmx(f"identify {device}"):
            if self.grpc_address is None:
                dev = Device(device)
            else:
                if self._channel is None:
                    self._channel = grpc_channel(self.grpc_address, self.tls)
                self._wait_for_server()
                options = nidaqmx.GrpcSessionOptions(self._channel, session_name="")
                dev = Device(device, grpc_options=options)
            return DeviceIdentity(
                device, str(dev.product_type), int(dev.serial_num), bool(dev.is_simulated)
            )

    def _wait_for_server(self) -> None:
        """Wait up to `CONNECT_TIMEOUT_S` for the server to accept the connection (a server
        started just before, as in `labrig sim-server & labrig doctor ...`)."""
        import grpc

        try:
            grpc.channel_ready_future(self._channel).result(timeout=CONNECT_TIMEOUT_S)
        except grpc.FutureTimeoutError:
            raise DeviceMissingError(
                f"cannot reach the NI gRPC Device Server at {self.grpc_address} within "
                f"{CONNECT_TIMEOUT_S:g} s; check that it (or labrig sim-server) runs there"
            ) from None

    def _add_ao_channels(self, task: Any, config: DaqConfig) -> None:
        for ch in config.ao:
            task.ao_channels.add_ao_voltage_chan(
                _physical(config.device, ch.physical),
                name_to_assign_to_channel=ch.name,
                min_val=ch.min_V,
                max_val=ch.max_V,
            )

    def _build_ao_stream(self, config: DaqConfig) -> None:
        from nidaqmx.constants import AcquisitionType, RegenerationMode
        from nidaqmx.stream_writers import AnalogMultiChannelWriter

        ao = self._ao = self._new_task("ao")
        self._add_ao_channels(ao, config)
        buffer = ao_buffer_samples(config)
        if self.ao_sync == "sample_clock":
            ao.timing.cfg_samp_clk_timing(
                config.sample_rate_Hz,
                source=f"/{config.device}/ai/SampleClock",
                sample_mode=AcquisitionType.CONTINUOUS,
                samps_per_chan=buffer,
            )
        else:
            ao.timing.cfg_samp_clk_timing(
                config.sample_rate_Hz, sample_mode=AcquisitionType.CONTINUOUS, samps_per_chan=buffer
            )
            ao.triggers.start_trigger.cfg_dig_edge_start_trig(f"/{config.device}/ai/StartTrigger")
        ao.out_stream.regen_mode = RegenerationMode.DONT_ALLOW_REGENERATION
        ao.out_stream.output_buf_size = buffer
        self._writer = AnalogMultiChannelWriter(ao.out_stream, auto_start=False)
        self._writer.verify_array_shape = False  # DaqBase checked it; saves one RPC per write
        self._ao_stream_ended = False

    def _add_ai_channels(self, task: Any, config: DaqConfig) -> None:
        from nidaqmx.constants import TerminalConfiguration

        for ch in config.ai:
            task.ai_channels.add_ai_voltage_chan(
                _physical(config.device, ch.physical),
                name_to_assign_to_channel=ch.name,
                terminal_config=TerminalConfiguration[_TERMINALS[ch.terminal]],
                min_val=ch.min_V,
                max_val=ch.max_V,
            )

    def _build_ai(self, config: DaqConfig) -> None:
        from nidaqmx.constants import AcquisitionType
        from nidaqmx.stream_readers import AnalogMultiChannelReader

        ai = self._ai = self._new_task("ai")
        self._add_ai_channels(ai, config)
        ai.timing.cfg_samp_clk_timing(
            config.sample_rate_Hz,
            sample_mode=AcquisitionType.CONTINUOUS,
            samps_per_chan=config.input_buffer_samples,
        )
        ai.in_stream.input_buf_size = config.input_buffer_samples
        self._reader = AnalogMultiChannelReader(ai.in_stream)
        self._reader.verify_array_shape = False  # DaqBase checked it; saves one RPC per read

    def _close_tasks(self) -> list[BaseException]:
        """Clear both streaming tasks; return what went wrong (nothing is raised)."""
        problems: list[BaseException] = []
        for attr in ("_ai", "_ao"):
            task = getattr(self, attr)
            if task is not None:
                setattr(self, attr, None)
                try:
                    task.close()
                except Exception as exc:  # the task may already be gone (device lost)
                    problems.append(exc)
        self._reader = self._writer = None
        return problems

    def _fail(self, exc: BaseException, where: str) -> DaqFault:
        self._failed = True
        return map_error(exc, where)

    def _call(self, where: str, fn: Callable[[], Any]) -> Any:
        import nidaqmx.errors as nierr

        try:
            return fn()
        except nierr.Error as exc:
            raise self._fail(exc, where) from exc

    # -- DaqBase hooks ---------------------------------------------------------------------
    def _do_configure(self, config: DaqConfig) -> None:
        self._close_tasks()
        self._failed = False
        import nidaqmx.errors as nierr

        try:
            # AO first: if the card is missing or the AO is reserved, nothing else is held.
            self._build_ao_stream(config)
            self._build_ai(config)
            # Verify now (no reservation): a rate the card cannot do fails at configure.
            from nidaqmx.constants import TaskMode

            self._ao.control(TaskMode.TASK_VERIFY)
            self._ai.control(TaskMode.TASK_VERIFY)
        except nierr.Error as exc:
            self._close_tasks()
            raise map_error(exc, f"configure {config.device}") from exc

    def _do_write(self, block: np.ndarray) -> None:
        if self._ao_stream_ended:
            if self._state is DaqState.RUNNING:
                raise DaqStateError("write_now ended the output stream; stop and configure again")
            cfg = self._config
            assert cfg is not None
            self._call("rebuild AO", lambda: self._build_ao_stream(cfg))
        data = np.ascontiguousarray(block, dtype=np.float64)
        self._call(
            "write AO", lambda: self._writer.write_many_sample(data, timeout=self.io_timeout_s)
        )

    def _do_start(self) -> None:
        if self._state is DaqState.STOPPED:
            # DAQmx drops the unsent output of a stopped non-regenerating task: a restart
            # would start from an empty (or stale) buffer. A new run is a new configure.
            raise DaqStateError("configure again before restarting a stopped DAQ")
        if self._ao is None or self._ai is None:
            raise DaqStateError("the DAQ tasks were closed; configure again before start")
        # AO first: it waits for the AI sample clock (or start trigger), then AI starts both.
        self._call("start AO", self._ao.start)
        try:
            self._call("start AI", self._ai.start)
        except DaqFault:
            self._stop_quietly(self._ao)
            raise

    def _do_read(self, out: np.ndarray, timeout_s: float) -> int:
        cfg = self._config
        assert cfg is not None
        n = self._call(
            "read AI",
            lambda: self._reader.read_many_sample(
                out, number_of_samples_per_channel=cfg.block_size, timeout=timeout_s
            ),
        )
        if not self._ao_stream_ended and self._read + n > self._written:
            # AO sample k drives AI sample k: reading past the written AO means the output
            # ran dry. The AO task has stopped with an underflow; ask it which one.
            self._call("AO stream", self._ao.is_task_done)
            self._failed = True
            raise OutputUnderrunError(
                f"output underrun: AI sample {self._read + n} read but only {self._written} AO "
                "samples written; write blocks ahead of the read position",
                -200290,
            )
        return int(n)

    def _do_write_now(self, values: np.ndarray) -> None:
        cfg = self._config
        assert cfg is not None
        if self._ao is not None:
            ao, self._ao, self._writer = self._ao, None, None
            self._ao_stream_ended = True
            try:
                ao.close()  # aborts a running generation and releases ao0 for the on-demand task
            except Exception as exc:
                _log.warning("closing the AO stream before the safe-state write: %s", exc)
        self._write_on_demand(cfg, values)

    def _write_on_demand(self, cfg: DaqConfig, values: np.ndarray) -> None:
        from nidaqmx.stream_writers import AnalogMultiChannelWriter

        with _daqmx(f"write_now {cfg.device}"):
            task = self._new_task("ao-now")
            try:
                self._add_ao_channels(task, cfg)
                writer = AnalogMultiChannelWriter(task.out_stream, auto_start=True)
                writer.verify_array_shape = False
                writer.write_one_sample(np.ascontiguousarray(values), timeout=self.io_timeout_s)
            finally:
                task.close()  # the DAC keeps the value (hardware.md §1.4)

    def _do_open_on_demand(self, config: DaqConfig) -> None:
        """Clear both streaming tasks (a failed stream too): the channels are then free for
        the on-demand tasks of `write_now` and `read_now`."""
        for p in self._close_tasks():
            _log.info("clearing the stream for on-demand use: %s", _first_line(str(p)))
        self._ao_stream_ended = True

    def _do_read_now(self, config: DaqConfig) -> np.ndarray:
        """One sample of every AI channel from a short-lived on-demand task."""
        from nidaqmx.stream_readers import AnalogMultiChannelReader

        out = np.empty(len(config.ai))
        with _daqmx(f"read_now {config.device}"):
            task = self._new_task("ai-now")
            try:
                self._add_ai_channels(task, config)
                reader = AnalogMultiChannelReader(task.in_stream)
                reader.read_one_sample(out, timeout=min(self.io_timeout_s, 1.0))
            finally:
                task.close()
        return out

    def _stop_quietly(self, task: Any) -> BaseException | None:
        try:
            task.stop()
        except Exception as exc:
            return exc
        return None

    def _do_stop(self) -> None:
        # AI first: that stops the sample clock the AO follows, then the AO itself.
        problems = [
            p for t in (self._ai, self._ao) if t is not None if (p := self._stop_quietly(t))
        ]
        if problems and not self._failed:
            self._failed = True
            raise map_error(problems[0], "stop")
        for p in problems:
            _log.info("stop after an earlier error: %s", _first_line(str(p)))

    def _do_close(self) -> None:
        """Clear the tasks, leave the outputs at 0 V (clipped into range), close the channel."""
        problems = self._close_tasks()
        cfg = self._config
        if cfg is not None and self.zero_on_close:
            zeros = np.array([min(max(0.0, ch.min_V), ch.max_V) for ch in cfg.ao])
            try:
                self._write_on_demand(cfg, zeros)
            except DaqFault as exc:
                problems.append(exc)
        for p in problems:
            _log.warning("close: %s", _first_line(str(p)))
        if self._channel is not None:
            self._channel.close()
            self._channel = None
