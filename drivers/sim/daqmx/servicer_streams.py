"""The stream RPCs of the virtual card: reads, writes and waveforms, in DAQmx's layouts.

Analog data as volts (F64), the card's 16-bit codes (binary and raw reads and writes),
digital data as port words or one byte per line, and nitypes waveforms (through
`ni.protobuf.types`), each laid out by channel or by scan as the request says. Mixed into
`DaqmxServicer`.
"""

from __future__ import annotations

import datetime as dt
import time
from collections.abc import Callable
from typing import Any

import grpc
import hightime
import numpy as np
from ni.protobuf.types.waveform_conversion import (
    digital_waveform_from_protobuf,
    digital_waveform_to_protobuf,
    float64_analog_waveform_from_protobuf,
    float64_analog_waveform_to_protobuf,
)
from nidaqmx._stubs import nidaqmx_pb2 as pb
from nidaqmx.constants import WaveformAttributeMode
from nitypes.waveform import AnalogWaveform, DigitalWaveform

from labrig.drivers.sim.daqmx.channels import line_name
from labrig.drivers.sim.daqmx.device import VirtualDevice
from labrig.drivers.sim.daqmx.errors import DaqmxError, E
from labrig.drivers.sim.daqmx.rpc import (
    GROUP_BY_CHANNEL,
    abort,
    check_size,
    encode_read_f64_response,
    enum_value,
    layout,
    rpc,
    unlayout,
    waveform_timing,
)
from labrig.drivers.sim.daqmx.sensors import to_units


class StreamRpcs:
    """Read, write and waveform RPCs of `DaqmxServicer` (a mixin on its `device`)."""

    device: VirtualDevice

    admit: Callable[[str, Any], None]  # DaqmxServicer.admit: presence and size checks

    # -- counters (device.read_counter / write_counter, counting.py) ----------------------------
    def _ctr(self, request: Any, what: str, n: int = 1) -> list[Any]:
        return self.device.read_counter(request.task.name, n, what)

    def _ctr_n(self, request: Any) -> int:
        n = request.num_samps_per_chan
        return 1 if n < 0 else min(n, request.array_size_in_samps)

    @rpc
    def ReadCounterScalarU32(self, request: Any, context: grpc.ServicerContext) -> Any:
        return pb.ReadCounterScalarU32Response(value=self._ctr(request, "u32")[0])

    @rpc
    def ReadCounterScalarF64(self, request: Any, context: grpc.ServicerContext) -> Any:
        return pb.ReadCounterScalarF64Response(value=self._ctr(request, "f64")[0])

    def _ctr_array(self, request: Any, what: str, response: Any) -> Any:
        """ReadCounterU32/F64 (and their Ex forms): N samples of the count or measurement."""
        v = self._ctr(request, what, self._ctr_n(request))
        return response(read_array=v, samps_per_chan_read=len(v))

    @rpc
    def ReadCounterU32(self, request: Any, context: grpc.ServicerContext) -> Any:
        return self._ctr_array(request, "u32", pb.ReadCounterU32Response)

    @rpc
    def ReadCounterF64(self, request: Any, context: grpc.ServicerContext) -> Any:
        return self._ctr_array(request, "f64", pb.ReadCounterF64Response)

    @rpc
    def ReadCounterU32Ex(self, request: Any, context: grpc.ServicerContext) -> Any:
        return self._ctr_array(request, "u32", pb.ReadCounterU32ExResponse)

    @rpc
    def ReadCounterF64Ex(self, request: Any, context: grpc.ServicerContext) -> Any:
        return self._ctr_array(request, "f64", pb.ReadCounterF64ExResponse)

    @rpc
    def ReadCtrFreqScalar(self, request: Any, context: grpc.ServicerContext) -> Any:
        f, d = self._ctr(request, "freq")[0]
        return pb.ReadCtrFreqScalarResponse(frequency=f, duty_cycle=d)

    @rpc
    def ReadCtrTimeScalar(self, request: Any, context: grpc.ServicerContext) -> Any:
        h, lo = self._ctr(request, "time")[0]
        return pb.ReadCtrTimeScalarResponse(high_time=h, low_time=lo)

    @rpc
    def ReadCtrTicksScalar(self, request: Any, context: grpc.ServicerContext) -> Any:
        h, lo = self._ctr(request, "ticks")[0]
        return pb.ReadCtrTicksScalarResponse(high_ticks=h, low_ticks=lo)

    def _ctr_pairs(self, request: Any, what: str, response: Any, a: str, b: str) -> Any:
        """ReadCtrFreq/Time/Ticks: N (a, b) samples as two arrays."""
        v = self._ctr(request, what, self._ctr_n(request))
        fields = {a: [x for x, _ in v], b: [y for _, y in v]}
        return response(**fields, samps_per_chan_read=len(v))

    @rpc
    def ReadCtrFreq(self, request: Any, context: grpc.ServicerContext) -> Any:
        return self._ctr_pairs(
            request, "freq", pb.ReadCtrFreqResponse, "read_array_frequency", "read_array_duty_cycle"
        )

    @rpc
    def ReadCtrTime(self, request: Any, context: grpc.ServicerContext) -> Any:
        return self._ctr_pairs(
            request, "time", pb.ReadCtrTimeResponse, "read_array_high_time", "read_array_low_time"
        )

    @rpc
    def ReadCtrTicks(self, request: Any, context: grpc.ServicerContext) -> Any:
        return self._ctr_pairs(
            request,
            "ticks",
            pb.ReadCtrTicksResponse,
            "read_array_high_ticks",
            "read_array_low_ticks",
        )

    def _ctr_write(self, request: Any, what: str, a: Any, b: Any) -> int:
        pairs = list(zip(list(a), list(b), strict=False))
        return self.device.write_counter(request.task.name, pairs, what, request.auto_start)

    @rpc
    def WriteCtrFreqScalar(self, request: Any, context: grpc.ServicerContext) -> Any:
        self._ctr_write(request, "freq", [request.frequency], [request.duty_cycle])
        return pb.WriteCtrFreqScalarResponse()

    @rpc
    def WriteCtrTimeScalar(self, request: Any, context: grpc.ServicerContext) -> Any:
        self._ctr_write(request, "time", [request.high_time], [request.low_time])
        return pb.WriteCtrTimeScalarResponse()

    @rpc
    def WriteCtrTicksScalar(self, request: Any, context: grpc.ServicerContext) -> Any:
        self._ctr_write(request, "ticks", [request.high_ticks], [request.low_ticks])
        return pb.WriteCtrTicksScalarResponse()

    @rpc
    def WriteCtrFreq(self, request: Any, context: grpc.ServicerContext) -> Any:
        n = self._ctr_write(request, "freq", request.frequency, request.duty_cycle)
        return pb.WriteCtrFreqResponse(num_samps_per_chan_written=n)

    @rpc
    def WriteCtrTime(self, request: Any, context: grpc.ServicerContext) -> Any:
        n = self._ctr_write(request, "time", request.high_time, request.low_time)
        return pb.WriteCtrTimeResponse(num_samps_per_chan_written=n)

    @rpc
    def WriteCtrTicks(self, request: Any, context: grpc.ServicerContext) -> Any:
        n = self._ctr_write(request, "ticks", request.high_ticks, request.low_ticks)
        return pb.WriteCtrTicksResponse(num_samps_per_chan_written=n)

    # -- reads ---------------------------------------------------------------------------------
    def _read(self, request: Any, kind: str) -> tuple[np.ndarray, int, int]:
        n = request.num_samps_per_chan
        return self.device.read(request.task.name, n, request.timeout, kind)

    def _read_units(self, request: Any) -> tuple[np.ndarray, int, int]:
        """An F64 AI read, in each channel's units (volts, or a sensor's: sensors.py)."""
        block, m, status = self._read(request, "ai")
        return self._in_units(request.task.name, block), m, status

    def _in_units(self, task_name: str, block: np.ndarray) -> np.ndarray:
        with self.device.lock:
            chans = [(c.sensor, c.custom_scale) for c in self.device.task(task_name).analog]
        if not any(a or b for a, b in chans):
            return block
        out = np.array(block, dtype=float)
        for row, (sensor, scale) in enumerate(chans):
            if sensor is not None:
                out[row] = to_units(sensor, out[row])
            if scale is not None:
                out[row] = scale.scaled(out[row])
        return out

    def read_f64_raw(self, request: Any, context: grpc.ServicerContext) -> bytes:
        """ReadAnalogF64, answered in wire format (see `_FastReadHandler`)."""
        try:
            self.admit("ReadAnalogF64", request)
            block, m, status = self._read_units(request)
            check_size(block.size, request.array_size_in_samps, request.task.name)
        except DaqmxError as err:
            abort(context, err)
        return encode_read_f64_response(status, layout(block, enum_value(request, "fill_mode")), m)

    @rpc
    def ReadAnalogF64(self, request: Any, context: grpc.ServicerContext) -> Any:
        block, m, status = self._read_units(request)
        check_size(block.size, request.array_size_in_samps, request.task.name)
        flat = layout(block, enum_value(request, "fill_mode"))
        return pb.ReadAnalogF64Response(status=status, read_array=flat, samps_per_chan_read=m)

    @rpc
    def ReadAnalogScalarF64(self, request: Any, context: grpc.ServicerContext) -> Any:
        block, _m, status = self.device.read(request.task.name, 1, request.timeout, "ai")
        if status:
            raise DaqmxError(status, task=request.task.name, samps_per_chan_read=0)
        block = self._in_units(request.task.name, block)
        if block.shape[0] != 1:
            raise DaqmxError(
                E.INVALID_NUM_SAMPS_TO_WRITE if False else E.MISMATCHED_INPUT_ARRAY_SIZES,
                "A scalar read needs a task with one channel.",
                task=request.task.name,
            )
        return pb.ReadAnalogScalarF64Response(value=float(block[0, 0]))

    def _codes(self, task_name: str, block: np.ndarray) -> np.ndarray:
        """Volts → the card's 16-bit codes (V · 32768 / range, saturating)."""
        with self.device.lock:
            ranges = np.array([c.range_V for c in self.device.task(task_name).analog])
        codes = np.round(block / ranges[:, None] * 32768.0)
        return np.clip(codes, -32768, 32767).astype(np.int16)

    def _read_binary(self, request: Any, dtype: Any, response: Any) -> Any:
        block, m, status = self._read(request, "ai")
        check_size(block.size, request.array_size_in_samps, request.task.name)
        codes = layout(self._codes(request.task.name, block), enum_value(request, "fill_mode"))
        # DAQmx converts the card's int16 codes to the integer type asked for
        values = codes.astype(np.int64).astype(dtype)
        wire = np.uint32 if np.dtype(dtype).kind == "u" else np.int32
        return response(status=status, read_array=values.astype(wire), samps_per_chan_read=m)

    @rpc
    def ReadBinaryI16(self, request: Any, context: grpc.ServicerContext) -> Any:
        return self._read_binary(request, np.int16, pb.ReadBinaryI16Response)

    @rpc
    def ReadBinaryU16(self, request: Any, context: grpc.ServicerContext) -> Any:
        return self._read_binary(request, np.uint16, pb.ReadBinaryU16Response)

    @rpc
    def ReadBinaryI32(self, request: Any, context: grpc.ServicerContext) -> Any:
        return self._read_binary(request, np.int32, pb.ReadBinaryI32Response)

    @rpc
    def ReadBinaryU32(self, request: Any, context: grpc.ServicerContext) -> Any:
        return self._read_binary(request, np.uint32, pb.ReadBinaryU32Response)

    @rpc
    def ReadRaw(self, request: Any, context: grpc.ServicerContext) -> Any:
        dev = self.device
        with dev.lock:
            kind = dev.task(request.task.name).kind
        block, m, status = self._read(request, kind)
        if kind == "ai":
            raw = layout(self._codes(request.task.name, block), 1).astype("<i2")
            width = 2
        else:
            raw = layout(block.astype("<u4"), 1)
            width = 4
        data = raw.tobytes()
        check_size(len(data), request.array_size_in_bytes, request.task.name)
        data += bytes(request.array_size_in_bytes - len(data))  # DAQmx clears the padding
        return pb.ReadRawResponse(
            status=status, read_array=data, samps_read=m, num_bytes_per_samp=width
        )

    def _digital_words(self, request: Any) -> tuple[np.ndarray, int, int]:
        return self._read(request, "di")

    def _read_port(self, request: Any, dtype: Any, response: Any) -> Any:
        block, m, status = self._digital_words(request)
        check_size(block.size, request.array_size_in_samps, request.task.name)
        flat = layout(self._inverted(request.task.name, block), enum_value(request, "fill_mode"))
        data = flat.astype(dtype)
        if response is pb.ReadDigitalU8Response:
            return response(status=status, read_array=data.tobytes(), samps_per_chan_read=m)
        return response(status=status, read_array=data.astype(np.uint32), samps_per_chan_read=m)

    def _inverted(self, task_name: str, block: np.ndarray) -> np.ndarray:
        with self.device.lock:
            task = self.device.task(task_name)
            out = block.copy()
            for row, ch in enumerate(task.digital):
                if ch.props.get("di_invert_lines"):
                    out[row] ^= np.uint32((1 << len(ch.lines)) - 1)
            return out

    @rpc
    def ReadDigitalU8(self, request: Any, context: grpc.ServicerContext) -> Any:
        return self._read_port(request, np.uint8, pb.ReadDigitalU8Response)

    @rpc
    def ReadDigitalU16(self, request: Any, context: grpc.ServicerContext) -> Any:
        return self._read_port(request, np.uint16, pb.ReadDigitalU16Response)

    @rpc
    def ReadDigitalU32(self, request: Any, context: grpc.ServicerContext) -> Any:
        return self._read_port(request, np.uint32, pb.ReadDigitalU32Response)

    @rpc
    def ReadDigitalScalarU32(self, request: Any, context: grpc.ServicerContext) -> Any:
        block, _m, status = self.device.read(request.task.name, 1, request.timeout, "di")
        if status:
            raise DaqmxError(status, task=request.task.name, samps_per_chan_read=0)
        block = self._inverted(request.task.name, block)
        return pb.ReadDigitalScalarU32Response(value=int(block[0, 0]))

    @rpc
    def ReadDigitalLines(self, request: Any, context: grpc.ServicerContext) -> Any:
        block, m, status = self._digital_words(request)
        block = self._inverted(request.task.name, block)
        with self.device.lock:
            widths = [len(c.lines) for c in self.device.task(request.task.name).digital]
        nb = max(widths)
        lines = np.zeros((block.shape[0], m, nb), dtype=np.uint8)
        for row, width in enumerate(widths):
            for bit in range(width):
                lines[row, :, bit] = (block[row] >> np.uint32(bit)) & 1
        if enum_value(request, "fill_mode") != GROUP_BY_CHANNEL:
            lines = lines.transpose(1, 0, 2)
        data = np.ascontiguousarray(lines).tobytes()
        check_size(len(data), request.array_size_in_bytes, request.task.name)
        return pb.ReadDigitalLinesResponse(
            status=status, read_array=data, samps_per_chan_read=m, num_bytes_per_samp=nb
        )

    # -- waveforms -----------------------------------------------------------------------------
    def _waveform_timing(self, task_name: str, first: int, m: int) -> tuple[Any, float]:
        with self.device.lock:
            task = self.device.task(task_name)
            rate = task.timing.rate_Hz if task.hw_timed else 0.0
            t0 = task.t0
        wall = time.time() - (time.monotonic() - t0) if t0 == t0 else time.time()
        start = wall + (first / rate if rate else 0.0)
        stamp = hightime.datetime.fromtimestamp(start, dt.UTC)
        return stamp, rate

    @rpc
    def ReadAnalogWaveforms(self, request: Any, context: grpc.ServicerContext) -> Any:
        dev = self.device
        with dev.lock:
            task = dev.task(request.task.name)
            first = dev.read_start(task) if task.running else 0
            names = [c.name for c in task.channels]
        block, m, status = self._read_units(request)
        mode = WaveformAttributeMode(enum_value(request, "waveform_attribute_mode"))
        stamp, rate = self._waveform_timing(request.task.name, first, m)
        waves = []
        for row, name in enumerate(names):
            wf = AnalogWaveform.from_array_1d(np.ascontiguousarray(block[row]), dtype=np.float64)
            if WaveformAttributeMode.TIMING in mode:
                wf.timing = waveform_timing(stamp, rate)
            if WaveformAttributeMode.EXTENDED_PROPERTIES in mode:
                wf.channel_name = name
                wf.units = "Volts"
            waves.append(float64_analog_waveform_to_protobuf(wf))
        return pb.ReadAnalogWaveformsResponse(status=status, waveforms=waves, samps_per_chan_read=m)

    @rpc
    def ReadDigitalWaveforms(self, request: Any, context: grpc.ServicerContext) -> Any:
        dev = self.device
        with dev.lock:
            task = dev.task(request.task.name)
            first = dev.read_start(task) if task.running else 0
            chans = [(c.name, c.lines, c.columns) for c in task.digital]
        block, m, status = self._read(request, "di")
        block = self._inverted(request.task.name, block)
        mode = WaveformAttributeMode(enum_value(request, "waveform_attribute_mode"))
        stamp, rate = self._waveform_timing(request.task.name, first, m)
        waves = []
        for row, (name, lines, columns) in enumerate(chans):
            width = len(lines)
            # DAQmx's waveform columns: single lines in order, a whole port MSB first; nitypes
            # numbers signals from the last column
            shifts = np.array([lines.index(c) for c in columns], dtype=np.uint32)
            bits = ((block[row][:, None] >> shifts) & 1).astype(np.uint8)
            wf = DigitalWaveform.from_lines(bits, signal_count=width)
            for i in range(width):
                wf.signals[i].name = line_name(dev.name, *columns[width - 1 - i])
            if WaveformAttributeMode.TIMING in mode:
                wf.timing = waveform_timing(stamp, rate)
            if WaveformAttributeMode.EXTENDED_PROPERTIES in mode:
                wf.channel_name = name
            waves.append(digital_waveform_to_protobuf(wf))
        return pb.ReadDigitalWaveformsResponse(
            status=status, waveforms=waves, samps_per_chan_read=m
        )

    @rpc
    def WriteAnalogWaveforms(self, request: Any, context: grpc.ServicerContext) -> Any:
        waves = [float64_analog_waveform_from_protobuf(w) for w in request.waveforms]
        block = self._stack([np.asarray(w.scaled_data, dtype=np.float64) for w in waves], request)
        n = self.device.write(request.task.name, block, request.auto_start, request.timeout)
        return pb.WriteAnalogWaveformsResponse(samps_per_chan_written=n)

    @rpc
    def WriteDigitalWaveforms(self, request: Any, context: grpc.ServicerContext) -> Any:
        waves = [digital_waveform_from_protobuf(w) for w in request.waveforms]
        with self.device.lock:
            widths = [len(c.lines) for c in self.device.task(request.task.name).digital]
        if len(waves) != len(widths):
            raise DaqmxError(
                E.WRITE_NUM_CHANS_MISMATCH,
                f"Number of Channels in Task: {len(widths)}\n\nNumber of Waveforms: {len(waves)}",
                task=request.task.name,
                samps_per_chan_written=0,
            )
        for w, width in zip(waves, widths, strict=True):
            if w.signal_count != width:
                raise DaqmxError(
                    E.NUM_LINES_MISMATCH_IN_READ_OR_WRITE,
                    f"Lines in Channel: {width}\n\nLines in Data: {w.signal_count}",
                    task=request.task.name,
                    samps_per_chan_written=0,
                )
        with self.device.lock:
            layouts = [(c.lines, c.columns) for c in self.device.task(request.task.name).digital]
        words = []
        for w, (lines, columns) in zip(waves, layouts, strict=False):
            bits = (np.asarray(w.data).reshape(w.sample_count, -1) != 0).astype(np.uint32)
            shifts = np.array([lines.index(c) for c in columns], dtype=np.uint32)
            words.append((bits << shifts).sum(axis=1, dtype=np.uint32))
        block = self._stack(words, request)
        n = self.device.write(
            request.task.name,
            self._out_inverted(request.task.name, block),
            request.auto_start,
            request.timeout,
        )
        return pb.WriteDigitalWaveformsResponse(samps_per_chan_written=n)

    def _stack(self, rows: list[np.ndarray], request: Any) -> np.ndarray:
        with self.device.lock:
            n_ch = len(self.device.task(request.task.name).channels)
        if len(rows) != n_ch or len({r.size for r in rows}) > 1:
            raise DaqmxError(
                E.WRITE_NUM_CHANS_MISMATCH,
                f"Number of Channels in Task: {n_ch}\n\nNumber of Waveforms: {len(rows)}",
                task=request.task.name,
                samps_per_chan_written=0,
            )
        return np.vstack(rows) if rows else np.empty((0, 0))

    # -- writes ----------------------------------------------------------------------------------
    def _write(self, request: Any, flat: np.ndarray) -> int:
        dev = self.device
        with dev.lock:
            n_ch = len(dev.task(request.task.name).channels)
        block = unlayout(
            flat,
            max(n_ch, 1),
            request.num_samps_per_chan,
            enum_value(request, "data_layout"),
            request.task.name,
        )
        return dev.write(request.task.name, block, request.auto_start, request.timeout)

    @rpc
    def WriteAnalogF64(self, request: Any, context: grpc.ServicerContext) -> Any:
        n = self._write(request, np.array(request.write_array, dtype=np.float64))
        return pb.WriteAnalogF64Response(samps_per_chan_written=n)

    @rpc
    def WriteRaw(self, request: Any, context: grpc.ServicerContext) -> Any:
        """Raw samples: AO as the card's int16 codes, DO as 32-bit port words, by scan."""
        dev = self.device
        with dev.lock:
            task = dev.task(request.task.name)
            kind, ranges = task.kind, np.array([c.range_V for c in task.analog])
            n_ch = max(len(task.channels), 1)
        n = request.num_samps
        raw = request.write_array
        if kind == "ao":
            codes = np.frombuffer(raw, dtype="<i2").astype(np.float64)
            block = unlayout(codes, n_ch, n, 1, request.task.name) * (ranges[:, None] / 32768.0)
        else:
            words = np.frombuffer(raw, dtype="<u4").astype(np.uint32)
            block = self._out_inverted(
                request.task.name, unlayout(words, n_ch, n, 1, request.task.name)
            )
        written = dev.write(request.task.name, block, request.auto_start, request.timeout)
        return pb.WriteRawResponse(samps_per_chan_written=written)

    @rpc
    def WriteAnalogScalarF64(self, request: Any, context: grpc.ServicerContext) -> Any:
        self.device.write(
            request.task.name, np.array([[request.value]]), request.auto_start, request.timeout
        )
        return pb.WriteAnalogScalarF64Response()

    def _write_binary(self, request: Any, signed: bool) -> int:
        dev = self.device
        with dev.lock:
            ranges = np.array([c.range_V for c in dev.task(request.task.name).analog])
        codes = np.array(request.write_array, dtype=np.int64)
        if not signed:  # unsigned codes carry the int16 bit pattern
            codes = codes.astype(np.uint16).astype(np.int16).astype(np.int64)
        n_ch = max(len(ranges), 1)
        block = unlayout(
            codes.astype(np.float64),
            n_ch,
            request.num_samps_per_chan,
            enum_value(request, "data_layout"),
            request.task.name,
        )
        volts = block * (ranges[:, None] / 32768.0)
        return dev.write(request.task.name, volts, request.auto_start, request.timeout)

    @rpc
    def WriteBinaryI16(self, request: Any, context: grpc.ServicerContext) -> Any:
        return pb.WriteBinaryI16Response(samps_per_chan_written=self._write_binary(request, True))

    @rpc
    def WriteBinaryU16(self, request: Any, context: grpc.ServicerContext) -> Any:
        return pb.WriteBinaryU16Response(samps_per_chan_written=self._write_binary(request, False))

    @rpc
    def WriteBinaryI32(self, request: Any, context: grpc.ServicerContext) -> Any:
        return pb.WriteBinaryI32Response(samps_per_chan_written=self._write_binary(request, True))

    @rpc
    def WriteBinaryU32(self, request: Any, context: grpc.ServicerContext) -> Any:
        return pb.WriteBinaryU32Response(samps_per_chan_written=self._write_binary(request, False))

    def _out_inverted(self, task_name: str, block: np.ndarray) -> np.ndarray:
        with self.device.lock:
            task = self.device.task(task_name)
            out = block.astype(np.uint32)
            for row, ch in enumerate(task.digital):
                mask = np.uint32((1 << len(ch.lines)) - 1)
                out[row] &= mask
                if ch.props.get("do_invert_lines"):
                    out[row] ^= mask
            return out

    def _write_port(self, request: Any, values: np.ndarray) -> int:
        dev = self.device
        with dev.lock:
            n_ch = len(dev.task(request.task.name).channels)
        block = unlayout(
            values,
            max(n_ch, 1),
            request.num_samps_per_chan,
            enum_value(request, "data_layout"),
            request.task.name,
        )
        return dev.write(
            request.task.name,
            self._out_inverted(request.task.name, block),
            request.auto_start,
            request.timeout,
        )

    @rpc
    def WriteDigitalU8(self, request: Any, context: grpc.ServicerContext) -> Any:
        n = self._write_port(request, np.frombuffer(request.write_array, dtype=np.uint8))
        return pb.WriteDigitalU8Response(samps_per_chan_written=n)

    @rpc
    def WriteDigitalU16(self, request: Any, context: grpc.ServicerContext) -> Any:
        n = self._write_port(request, np.array(request.write_array, dtype=np.uint32))
        return pb.WriteDigitalU16Response(samps_per_chan_written=n)

    @rpc
    def WriteDigitalU32(self, request: Any, context: grpc.ServicerContext) -> Any:
        n = self._write_port(request, np.array(request.write_array, dtype=np.uint32))
        return pb.WriteDigitalU32Response(samps_per_chan_written=n)

    @rpc
    def WriteDigitalScalarU32(self, request: Any, context: grpc.ServicerContext) -> Any:
        block = self._out_inverted(request.task.name, np.array([[request.value]], dtype=np.uint32))
        self.device.write(request.task.name, block, request.auto_start, request.timeout)
        return pb.WriteDigitalScalarU32Response()

    @rpc
    def WriteDigitalLines(self, request: Any, context: grpc.ServicerContext) -> Any:
        dev = self.device
        with dev.lock:
            widths = [len(c.lines) for c in dev.task(request.task.name).digital]
        n, n_ch = request.num_samps_per_chan, len(widths)
        raw = np.frombuffer(request.write_array, dtype=np.uint8)
        nb = raw.size // max(n * n_ch, 1) if n * n_ch else 0
        if n_ch == 0 or nb < max(widths, default=0):
            raise DaqmxError(
                E.MISMATCHED_INPUT_ARRAY_SIZES,
                f"{raw.size} line values for {n} samples of {n_ch} channel(s) of {widths} lines",
                task=request.task.name,
                samps_per_chan_written=0,
            )
        lines = raw[: n * n_ch * nb].reshape(
            (n_ch, n, nb)
            if enum_value(request, "data_layout") == GROUP_BY_CHANNEL
            else (n, n_ch, nb)
        )
        if enum_value(request, "data_layout") != GROUP_BY_CHANNEL:
            lines = lines.transpose(1, 0, 2)
        words = np.zeros((n_ch, n), dtype=np.uint32)
        for row, width in enumerate(widths):
            for bit in range(width):
                words[row] |= (lines[row, :, bit] != 0).astype(np.uint32) << np.uint32(bit)
        written = dev.write(
            request.task.name,
            self._out_inverted(request.task.name, words),
            request.auto_start,
            request.timeout,
        )
        return pb.WriteDigitalLinesResponse(samps_per_chan_written=written)
