"""A virtual NI gRPC Device Server: NI's own nidaqmx client drives a virtual PXIe-6361.

`DaqmxServicer` implements `nidaqmx._stubs.nidaqmx_pb2_grpc.NiDAQmxServicer`, the service
NI's gRPC Device Server offers, on top of `daqmx_device.VirtualDevice`. Errors travel as
NI's server sends them: gRPC status UNKNOWN with the DAQmx message as details and the code in
the trailing metadata `ni-error` (plus `ni-samps-per-chan-read/-written` for streams), so the
client raises `nidaqmx.DaqError` with the right `error_code`; a read timeout (-200284) comes
back in the response's `status` field with the samples read so far, as NI's server does.

`serve()` starts it; `labrig sim-server` is the command line (labrig/commands/sim_server.py).
It binds to loopback unless `allow_remote=True`: the server has no authentication and a
client of it can drive the (virtual) high-voltage output.
"""

from __future__ import annotations

import ipaddress
import logging
import re
from collections.abc import Callable
from concurrent import futures
from typing import Any

import grpc
import numpy as np
from nidaqmx._stubs import nidaqmx_pb2 as pb
from nidaqmx._stubs import nidaqmx_pb2_grpc as pb_grpc
from session_pb2 import Session

from drivers.sim.daqmx_device import DaqmxError, VirtualDevice

_log = logging.getLogger(__name__)

DEFAULT_PORT = 31763
SERVICE = "nidaqmx_grpc.NiDAQmx"

_ATTR_RE = re.compile(
    r"^(Get|Set|Reset)(Buffer|Chan|Device|PhysicalChan|Read|SystemInfo|Task|Timing|Trig|Write)"
    r"Attribute(\w*)$"
)


class RemoteBindRefused(ValueError):
    """A non-loopback address was asked for without the explicit permission."""


def _enum(request: Any, name: str, default: int = 0) -> int:
    """The value of an enum/raw oneof pair (`name` or `name_raw`), as the client sends it."""
    which = request.WhichOneof(f"{name}_enum")
    return int(getattr(request, which)) if which else default


def _abort(context: grpc.ServicerContext, err: DaqmxError) -> None:
    metadata = [("ni-error", str(err.code))]
    if err.samps_per_chan_read is not None:
        metadata.append(("ni-samps-per-chan-read", str(err.samps_per_chan_read)))
    if err.samps_per_chan_written is not None:
        metadata.append(("ni-samps-per-chan-written", str(err.samps_per_chan_written)))
    context.set_trailing_metadata(tuple(metadata))
    context.abort(grpc.StatusCode.UNKNOWN, err.message)


def _rpc(fn: Callable[..., Any]) -> Callable[..., Any]:
    """Turn a DaqmxError raised inside an RPC into NI's error status and metadata."""

    def wrapper(self: DaqmxServicer, request: Any, context: grpc.ServicerContext) -> Any:
        try:
            return fn(self, request, context)
        except DaqmxError as err:
            _abort(context, err)

    wrapper.__name__ = fn.__name__
    wrapper.__doc__ = fn.__doc__
    return wrapper


def _varint(value: int) -> bytes:
    value &= (1 << 64) - 1  # negative int32 are sent as 10-byte two's complement varints
    out = bytearray()
    while True:
        byte = value & 0x7F
        value >>= 7
        if value:
            out.append(byte | 0x80)
        else:
            out.append(byte)
            return bytes(out)


def encode_read_f64_response(status: int, data: np.ndarray, samps_per_chan_read: int) -> bytes:
    """ReadAnalogF64Response in wire format, the doubles copied in one go (the hot path)."""
    parts = []
    if status:
        parts.append(b"\x08" + _varint(status))
    if data.size:
        raw = np.ascontiguousarray(data, dtype="<f8").tobytes()
        parts.append(b"\x12" + _varint(len(raw)) + raw)
    if samps_per_chan_read:
        parts.append(b"\x18" + _varint(samps_per_chan_read))
    return b"".join(parts)


class DaqmxServicer(pb_grpc.NiDAQmxServicer):
    """The NiDAQmx gRPC service on a `VirtualDevice`.

    Implemented: task life cycle (CreateTask, ClearTask, StartTask, StopTask, TaskControl,
    IsTaskDone, WaitUntilTaskDone), AI/AO voltage channels, sample-clock timing, digital
    edge start trigger, F64 reads and writes (array and scalar), error strings, and the
    Get/Set/Reset attribute RPCs of the buffer, channel, device, physical channel, read,
    system, task, timing, trigger and write groups for the properties the client and labrig
    use (anything else answers DAQmx -200452, "property not supported"). Every other RPC of
    the service answers gRPC UNIMPLEMENTED, which nidaqmx reports as an RpcError.
    """

    def __init__(self, device: VirtualDevice) -> None:
        self.device = device

    # -- session and task life cycle ------------------------------------------------------
    @_rpc
    def CreateTask(self, request: Any, context: grpc.ServicerContext) -> Any:
        task, new = self.device.create_task(request.session_name, request.initialization_behavior)
        return pb.CreateTaskResponse(task=Session(name=task.name), new_session_initialized=new)

    @_rpc
    def ClearTask(self, request: Any, context: grpc.ServicerContext) -> Any:
        self.device.clear_task(request.task.name)
        return pb.ClearTaskResponse()

    @_rpc
    def StartTask(self, request: Any, context: grpc.ServicerContext) -> Any:
        self.device.start(request.task.name)
        return pb.StartTaskResponse()

    @_rpc
    def StopTask(self, request: Any, context: grpc.ServicerContext) -> Any:
        self.device.stop(request.task.name)
        return pb.StopTaskResponse()

    @_rpc
    def TaskControl(self, request: Any, context: grpc.ServicerContext) -> Any:
        self.device.control(request.task.name, _enum(request, "action"))
        return pb.TaskControlResponse()

    @_rpc
    def IsTaskDone(self, request: Any, context: grpc.ServicerContext) -> Any:
        return pb.IsTaskDoneResponse(is_task_done=self.device.is_task_done(request.task.name))

    @_rpc
    def WaitUntilTaskDone(self, request: Any, context: grpc.ServicerContext) -> Any:
        import time

        deadline = time.monotonic() + request.time_to_wait if request.time_to_wait >= 0 else None
        while not self.device.is_task_done(request.task.name):
            if deadline is not None and time.monotonic() >= deadline:
                raise DaqmxError(
                    -200560,
                    "Wait Until Done did not indicate that the task was done within the "
                    "specified timeout.",
                    task=request.task.name,
                )
            time.sleep(0.005)
        return pb.WaitUntilTaskDoneResponse()

    # -- channels, timing, triggers -------------------------------------------------------
    @_rpc
    def CreateAIVoltageChan(self, request: Any, context: grpc.ServicerContext) -> Any:
        self.device.add_channels(
            request.task.name,
            "ai",
            request.physical_channel,
            request.name_to_assign_to_channel,
            request.min_val,
            request.max_val,
            terminal=_enum(request, "terminal_config", -1),
            units=_enum(request, "units", 10348),
        )
        return pb.CreateAIVoltageChanResponse()

    @_rpc
    def CreateAOVoltageChan(self, request: Any, context: grpc.ServicerContext) -> Any:
        self.device.add_channels(
            request.task.name,
            "ao",
            request.physical_channel,
            request.name_to_assign_to_channel,
            request.min_val,
            request.max_val,
            units=_enum(request, "units", 10348),
        )
        return pb.CreateAOVoltageChanResponse()

    @_rpc
    def CfgSampClkTiming(self, request: Any, context: grpc.ServicerContext) -> Any:
        self.device.cfg_samp_clk_timing(
            request.task.name,
            request.rate,
            request.source,
            _enum(request, "sample_mode", 10178),
            request.samps_per_chan,
        )
        return pb.CfgSampClkTimingResponse()

    @_rpc
    def CfgDigEdgeStartTrig(self, request: Any, context: grpc.ServicerContext) -> Any:
        self.device.cfg_dig_edge_start_trig(
            request.task.name, request.trigger_source, _enum(request, "trigger_edge", 10280)
        )
        return pb.CfgDigEdgeStartTrigResponse()

    @_rpc
    def DisableStartTrig(self, request: Any, context: grpc.ServicerContext) -> Any:
        self.device.disable_start_trig(request.task.name)
        return pb.DisableStartTrigResponse()

    # -- streams ----------------------------------------------------------------------------
    def read_f64_raw(self, request: Any, context: grpc.ServicerContext) -> bytes:
        """ReadAnalogF64, answered in wire format (see `fast_read_handler`)."""
        try:
            data, n, status = self.device.read(
                request.task.name,
                request.num_samps_per_chan,
                request.timeout,
                request.array_size_in_samps,
                _enum(request, "fill_mode"),
            )
        except DaqmxError as err:
            _abort(context, err)
        return encode_read_f64_response(status, data, n)

    @_rpc
    def ReadAnalogF64(self, request: Any, context: grpc.ServicerContext) -> Any:
        data, n, status = self.device.read(
            request.task.name,
            request.num_samps_per_chan,
            request.timeout,
            request.array_size_in_samps,
            _enum(request, "fill_mode"),
        )
        return pb.ReadAnalogF64Response(status=status, read_array=data, samps_per_chan_read=n)

    @_rpc
    def ReadAnalogScalarF64(self, request: Any, context: grpc.ServicerContext) -> Any:
        data, _n, status = self.device.read(request.task.name, 1, request.timeout, 1, 0)
        if status:
            raise DaqmxError(status, task=request.task.name)
        return pb.ReadAnalogScalarF64Response(value=float(data[0]))

    @_rpc
    def WriteAnalogF64(self, request: Any, context: grpc.ServicerContext) -> Any:
        data = np.array(request.write_array, dtype=np.float64)
        n = self.device.write(
            request.task.name,
            data,
            request.num_samps_per_chan,
            request.auto_start,
            request.timeout,
            _enum(request, "data_layout"),
        )
        return pb.WriteAnalogF64Response(samps_per_chan_written=n)

    @_rpc
    def WriteAnalogScalarF64(self, request: Any, context: grpc.ServicerContext) -> Any:
        self.device.write(
            request.task.name,
            np.array([request.value]),
            1,
            request.auto_start,
            request.timeout,
            0,
        )
        return pb.WriteAnalogScalarF64Response()

    # -- errors ------------------------------------------------------------------------
    def GetErrorString(self, request: Any, context: grpc.ServicerContext) -> Any:
        from drivers.sim.daqmx_device import ERROR_MESSAGES

        return pb.GetErrorStringResponse(error_string=ERROR_MESSAGES.get(request.error_code, ""))

    # -- attributes (Get/Set/Reset*Attribute*, generated below) ---------------------------
    def _attribute_rpc(self, verb: str, category: str, kind: str, request: Any) -> Any:
        attr = _enum(request, "attribute")
        task = request.task.name if request.DESCRIPTOR.fields_by_name.get("task") else ""
        channel = getattr(request, "channel", "")
        device = getattr(request, "device_name", "") or getattr(request, "physical_channel", "")
        name = f"{verb}{category}Attribute{kind}"
        if verb == "Reset":
            self.device.reset_attribute(category, attr, task)
            return getattr(pb, f"{name}Response")()
        if verb == "Set":
            fields = request.DESCRIPTOR.fields_by_name
            if "value_raw" in fields:
                value: Any = _enum(request, "value")
            else:
                value = request.value
                if kind.endswith("Array"):
                    value = list(value)
            self.device.set_attribute(category, attr, value, task, channel)
            return getattr(pb, f"{name}Response")()
        value = self.device.get_attribute(category, attr, task, channel, device)
        response = getattr(pb, f"{name}Response")
        if "value_raw" in response.DESCRIPTOR.fields_by_name:
            return response(value_raw=int(value))
        return response(value=value)


def _make_attribute_rpc(verb: str, category: str, kind: str) -> Callable[..., Any]:
    @_rpc
    def handler(self: DaqmxServicer, request: Any, context: grpc.ServicerContext) -> Any:
        return self._attribute_rpc(verb, category, kind, request)

    handler.__name__ = f"{verb}{category}Attribute{kind}"
    handler.__doc__ = f"{verb} a {category} attribute of type {kind or '(none)'}."
    return handler


for _name in dir(pb_grpc.NiDAQmxServicer):
    _m = _ATTR_RE.match(_name)
    if _m and not _name.startswith(("GetTimingAttributeEx", "SetTimingAttributeEx")):
        setattr(DaqmxServicer, _name, _make_attribute_rpc(*_m.groups()))


class _FastReadHandler(grpc.GenericRpcHandler):
    """ReadAnalogF64 with a hand-encoded response: ~20× cheaper than building the message."""

    def __init__(self, servicer: DaqmxServicer) -> None:
        self._handler = grpc.unary_unary_rpc_method_handler(
            servicer.read_f64_raw,
            request_deserializer=pb.ReadAnalogF64Request.FromString,
            response_serializer=lambda raw: raw,
        )
        self._method = f"/{SERVICE}/ReadAnalogF64"

    def service(self, handler_call_details: Any) -> Any:
        return self._handler if handler_call_details.method == self._method else None


# -- the server ----------------------------------------------------------------------------
def is_loopback(host: str) -> bool:
    if host.lower() in ("localhost", "ip6-localhost"):
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


class SimServer:
    """A running virtual device server: `port` is the bound port; `stop()` ends it."""

    def __init__(self, server: grpc.Server, port: int, host: str, device: VirtualDevice) -> None:
        self.server = server
        self.port = port
        self.host = host
        self.device = device

    @property
    def address(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"{host}:{self.port}"

    def stop(self, grace_s: float = 1.0) -> None:
        self.server.stop(grace_s).wait()

    def wait(self) -> None:
        self.server.wait_for_termination()

    def __enter__(self) -> SimServer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop(0)


def serve(
    device: VirtualDevice,
    host: str = "127.0.0.1",
    port: int = DEFAULT_PORT,
    *,
    allow_remote: bool = False,
    max_workers: int = 16,
) -> SimServer:
    """Start the virtual NI gRPC Device Server for `device`; port 0 picks a free port."""
    if not is_loopback(host) and not allow_remote:
        raise RemoteBindRefused(
            f"refusing to serve the virtual DAQ on {host!r}: it has no authentication and "
            "drives the (virtual) HV output; bind to 127.0.0.1, or pass --allow-remote "
            "if you mean it"
        )
    options = [("grpc.max_receive_message_length", -1), ("grpc.max_send_message_length", -1)]
    server = grpc.server(futures.ThreadPoolExecutor(max_workers=max_workers), options=options)
    servicer = DaqmxServicer(device)
    server.add_generic_rpc_handlers((_FastReadHandler(servicer),))
    pb_grpc.add_NiDAQmxServicer_to_server(servicer, server)
    bind = f"[{host}]:{port}" if ":" in host else f"{host}:{port}"
    try:
        bound = server.add_insecure_port(bind)
    except RuntimeError:
        bound = 0
    if bound == 0:
        raise OSError(f"cannot bind the virtual DAQ server to {bind} (port in use?)")
    server.start()
    _log.info("virtual %s %r serving on %s:%d", device.spec.product_type, device.name, host, bound)
    return SimServer(server, bound, host, device)


__all__ = [
    "DEFAULT_PORT",
    "DaqmxServicer",
    "RemoteBindRefused",
    "SimServer",
    "encode_read_f64_response",
    "is_loopback",
    "serve",
]
