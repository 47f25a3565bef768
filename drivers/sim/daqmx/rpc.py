"""How the virtual card's answers travel: NI's error status, enums, array layouts.

Errors go as NI's gRPC Device Server sends them: status UNKNOWN with the DAQmx message as
details and the code in the trailing metadata `ni-error` (plus `ni-samps-per-chan-read/
-written`), so nidaqmx raises `DaqError` with the right `error_code`. `rpc` wraps a handler
to do that; `encode_read_f64_response` hand-encodes the hot read's response.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import grpc
import hightime
import numpy as np
from nidaqmx.constants import FillMode
from nitypes.waveform import Timing

from labrig.drivers.sim.daqmx.errors import DaqmxError, E

GROUP_BY_CHANNEL = FillMode.GROUP_BY_CHANNEL.value


def enum_value(request: Any, name: str, default: int = 0) -> int:
    """The value of an enum/raw oneof pair (`name` or `name_raw`), as the client sends it."""
    which = request.WhichOneof(f"{name}_enum")
    return int(getattr(request, which)) if which else default


def abort(context: grpc.ServicerContext, err: DaqmxError) -> None:
    metadata = [("ni-error", str(err.code))]
    if err.samps_per_chan_read is not None:
        metadata.append(("ni-samps-per-chan-read", str(err.samps_per_chan_read)))
    if err.samps_per_chan_written is not None:
        metadata.append(("ni-samps-per-chan-written", str(err.samps_per_chan_written)))
    context.set_trailing_metadata(tuple(metadata))
    context.abort(grpc.StatusCode.UNKNOWN, err.message)


def rpc(fn: Callable[..., Any]) -> Callable[..., Any]:
    """Turn a DaqmxError raised inside an RPC into NI's error status and metadata.

    The servicer's `admit(name, request)` runs first (presence and size checks).
    """
    name = fn.__name__

    def wrapper(self: Any, request: Any, context: grpc.ServicerContext) -> Any:
        try:
            admit = getattr(self, "admit", None)
            if admit is not None:
                admit(name, request)
            return fn(self, request, context)
        except DaqmxError as err:
            abort(context, err)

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


def layout(block: np.ndarray, fill_mode: int) -> np.ndarray:
    """(n_ch, m) → the flat array DAQmx returns: by channel, or interleaved by scan."""
    if fill_mode == GROUP_BY_CHANNEL:
        return np.ascontiguousarray(block).ravel()
    return np.ascontiguousarray(block.T).ravel()


def unlayout(flat: np.ndarray, n_ch: int, n: int, layout: int, task: str) -> np.ndarray:
    if flat.size < n * n_ch:
        raise DaqmxError(
            E.MISMATCHED_INPUT_ARRAY_SIZES,
            f"Write array holds {flat.size} values; {n} samples × {n_ch} channels needed",
            task=task,
            samps_per_chan_written=0,
        )
    flat = flat[: n * n_ch]
    if layout == GROUP_BY_CHANNEL:
        return flat.reshape(n_ch, n)
    return flat.reshape(n, n_ch).T


def waveform_timing(stamp: Any, rate: float) -> Timing:
    """Waveform timing: t0 and dt for a clocked task, t0 only for an on-demand one."""
    if rate:
        return Timing.create_with_regular_interval(hightime.timedelta(seconds=1.0 / rate), stamp)
    return Timing.create_with_no_interval(stamp)


def check_size(needed: int, have: int, task: str) -> None:
    if needed > have:
        raise DaqmxError(
            E.READ_BUFFER_TOO_SMALL,
            f"Required Buffer Size in Samples: {needed}\n\nBuffer Size in Samples: {have}",
            task=task,
            samps_per_chan_read=0,
        )
