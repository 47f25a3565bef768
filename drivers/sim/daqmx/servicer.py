"""The NiDAQmx gRPC service of NI's gRPC Device Server, on the virtual PXIe-6361.

`DaqmxServicer` implements `nidaqmx._stubs.nidaqmx_pb2_grpc.NiDAQmxServicer` on top of
`VirtualDevice`. Errors travel as NI's server sends them: gRPC status UNKNOWN with the DAQmx
message as details and the code in the trailing metadata `ni-error` (plus
`ni-samps-per-chan-read/-written` for streams), so the client raises `nidaqmx.DaqError`
with the right `error_code`; a read timeout (-200284) comes back in the response's `status`
field with the samples read so far, as NI's server does. Every Get/Set/Reset attribute RPC
goes through the property table (properties.py). RPCs the virtual card does not implement
answer gRPC UNIMPLEMENTED, which nidaqmx reports as an RpcError naming the server.
"""

from __future__ import annotations

import logging
import math
import queue
import re
import time
from collections.abc import Callable, Iterator
from typing import Any

import grpc
import numpy as np
from google.protobuf.timestamp_pb2 import Timestamp
from nidaqmx._stubs import nidaqmx_pb2 as pb
from nidaqmx._stubs import nidaqmx_pb2_grpc as pb_grpc
from session_pb2 import Session

from labrig.drivers.sim.daqmx import properties
from labrig.drivers.sim.daqmx.channels import BOARD_TEMP
from labrig.drivers.sim.daqmx.counters import CREATE as COUNTER_CREATE
from labrig.drivers.sim.daqmx.device import READ_ALL_AVAILABLE, VirtualDevice
from labrig.drivers.sim.daqmx.errors import DaqmxError, E, message
from labrig.drivers.sim.daqmx.limits import check_request
from labrig.drivers.sim.daqmx.rpc import abort, encode_read_f64_response, enum_value, rpc
from labrig.drivers.sim.daqmx.scales import (
    LINEAR,
    MAP,
    POLY,
    TABLE,
    Scales,
    reverse_poly_coeff,
    unscaled,
)
from labrig.drivers.sim.daqmx.sensors import (
    BUILT_IN,
    CURRENT,
    RESISTANCE,
    RTD,
    THERMISTOR,
    WITH_EXCITATION,
    Sensor,
    from_kelvin,
    shunt,
    volts_needed,
)
from labrig.drivers.sim.daqmx.sensors import CVD as CVD_TYPES
from labrig.drivers.sim.daqmx.servicer_streams import StreamRpcs
from labrig.drivers.sim.daqmx.tasks import EventRegistration
from labrig.drivers.sim.daqmx.timing import (
    TRIG_ANLG_EDGE,
    TRIG_ANLG_WIN,
    TRIG_DIG_EDGE,
    Trigger,
)

_log = logging.getLogger(__name__)

SERVICE = "nidaqmx_grpc.NiDAQmx"

_ATTR_RE = re.compile(
    r"^(Get|Set|Reset)(Buffer|CalInfo|Chan|Device|ExportedSignal|PhysicalChan|Read|SystemInfo|Task|"
    r"Timing|TimingEx|Trig|Write)Attribute(\w*)$"
)
_GROUPS = {
    "Buffer": "buffer",
    "CalInfo": "cal_info",
    "Chan": "chan",
    "Device": "device",
    "ExportedSignal": "exported_signal",
    "PhysicalChan": "physical_chan",
    "Read": "read",
    "SystemInfo": "system_info",
    "Task": "task",
    "Timing": "timing",
    "TimingEx": "timing",
    "Trig": "trig",
    "Write": "write",
}


#: What DAQmx still does for a card that is gone (-201003 for everything else): making and
#: clearing tasks and reading their own attributes (name, channel list: no hardware
#: involved), error strings and the system's attributes.
WITHOUT_DEVICE = frozenset(
    {
        "CreateTask",
        "ClearTask",
        "GetErrorString",
        "CreateLinScale",
        "CreateMapScale",
        "CreatePolynomialScale",
        "CreateTableScale",
        "CalculateReversePolyCoeff",
    }
)
WITHOUT_DEVICE_ATTRIBUTES = (
    "GetTaskAttribute",
    "GetSystemInfoAttribute",
    "GetScaleAttribute",
    "SetScaleAttribute",
)


class DaqmxServicer(StreamRpcs, pb_grpc.NiDAQmxServicer):
    """The NiDAQmx gRPC service on a `VirtualDevice` (see the module docstring)."""

    def __init__(self, device: VirtualDevice) -> None:
        self.device = device
        self.scales = Scales()  # in-session custom scales (scales.py)

    def admit(self, rpc_name: str, request: Any) -> None:
        """Checks before any RPC: the request's bounds (limits.py), then the card's presence
        (a card that is gone, or due to go, refuses it: -201003)."""
        check_request(rpc_name, request)
        if rpc_name in WITHOUT_DEVICE or rpc_name.startswith(WITHOUT_DEVICE_ATTRIBUTES):
            return
        self.device.check_present()

    # -- session and task life cycle ------------------------------------------------------
    @rpc
    def CreateTask(self, request: Any, context: grpc.ServicerContext) -> Any:
        task, new = self.device.create_task(request.session_name, request.initialization_behavior)
        return pb.CreateTaskResponse(task=Session(name=task.name), new_session_initialized=new)

    @rpc
    def ClearTask(self, request: Any, context: grpc.ServicerContext) -> Any:
        self.device.clear_task(request.task.name)
        return pb.ClearTaskResponse()

    @rpc
    def StartTask(self, request: Any, context: grpc.ServicerContext) -> Any:
        self.device.start(request.task.name)
        return pb.StartTaskResponse()

    @rpc
    def StopTask(self, request: Any, context: grpc.ServicerContext) -> Any:
        self.device.stop(request.task.name)
        return pb.StopTaskResponse()

    @rpc
    def TaskControl(self, request: Any, context: grpc.ServicerContext) -> Any:
        self.device.control(request.task.name, enum_value(request, "action"))
        return pb.TaskControlResponse()

    @rpc
    def IsTaskDone(self, request: Any, context: grpc.ServicerContext) -> Any:
        return pb.IsTaskDoneResponse(is_task_done=self.device.is_task_done(request.task.name))

    @rpc
    def WaitUntilTaskDone(self, request: Any, context: grpc.ServicerContext) -> Any:
        wait = request.time_to_wait
        deadline = None if wait < 0 else time.monotonic() + wait
        while not self.device.is_task_done(request.task.name):
            if deadline is not None and time.monotonic() >= deadline:
                raise DaqmxError(E.WAIT_UNTIL_DONE_DOES_NOT_INDICATE_DONE, task=request.task.name)
            if not context.is_active():
                break
            time.sleep(0.002)
        return pb.WaitUntilTaskDoneResponse()

    @rpc
    def ResetDevice(self, request: Any, context: grpc.ServicerContext) -> Any:
        self.device.check_device(request.device_name)
        self.device.reset()
        return pb.ResetDeviceResponse()

    @rpc
    def SelfTestDevice(self, request: Any, context: grpc.ServicerContext) -> Any:
        self.device.check_device(request.device_name)
        return pb.SelfTestDeviceResponse()

    # -- calibration: the virtual card's calibration is exact and never changes ------------
    @rpc
    def SelfCal(self, request: Any, context: grpc.ServicerContext) -> Any:
        self.device.check_device(request.device_name)
        return pb.SelfCalResponse()

    @rpc
    def RestoreLastExtCalConst(self, request: Any, context: grpc.ServicerContext) -> Any:
        self.device.check_device(request.device_name)
        return pb.RestoreLastExtCalConstResponse()

    @rpc
    def DeviceSupportsCal(self, request: Any, context: grpc.ServicerContext) -> Any:
        self.device.check_device(request.device_name)
        return pb.DeviceSupportsCalResponse(cal_supported=True)

    def _cal_date(self, request: Any, response: Any) -> Any:
        self.device.check_device(request.device_name)
        year, month, day, hour, minute = self.device.spec.cal_date
        return response(year=year, month=month, day=day, hour=hour, minute=minute)

    @rpc
    def GetExtCalLastDateAndTime(self, request: Any, context: grpc.ServicerContext) -> Any:
        return self._cal_date(request, pb.GetExtCalLastDateAndTimeResponse)

    @rpc
    def GetSelfCalLastDateAndTime(self, request: Any, context: grpc.ServicerContext) -> Any:
        return self._cal_date(request, pb.GetSelfCalLastDateAndTimeResponse)

    @rpc
    def AddGlobalChansToTask(self, request: Any, context: grpc.ServicerContext) -> Any:
        raise DaqmxError(
            E.INVALID_GLOBAL_CHAN,
            f"Channel Name: {request.channel_names} (the virtual server has no NI MAX database)",
            task=request.task.name,
        )

    # -- the watchdog timer (watchdog.py) ---------------------------------------------------
    @rpc
    def CreateWatchdogTimerTaskEx(self, request: Any, context: grpc.ServicerContext) -> Any:
        task, new = self.device.create_watchdog(
            request.device_name,
            request.session_name,
            request.timeout,
            int(request.initialization_behavior),
        )
        return pb.CreateWatchdogTimerTaskExResponse(
            task=Session(name=task.name), new_session_initialized=new
        )

    @rpc
    def CfgWatchdogDOExpirStates(self, request: Any, context: grpc.ServicerContext) -> Any:
        self.device.cfg_watchdog_do_states(
            request.task.name, request.channel_names, [int(v) for v in request.expir_state_array]
        )
        return pb.CfgWatchdogDOExpirStatesResponse()

    @rpc
    def ControlWatchdogTask(self, request: Any, context: grpc.ServicerContext) -> Any:
        self.device.control_watchdog(request.task.name, enum_value(request, "action"))
        return pb.ControlWatchdogTaskResponse()

    def _get_watchdog(self, request: Any) -> Any:
        return self.device.get_watchdog_attribute(
            request.task.name, request.lines, enum_value(request, "attribute")
        )

    @rpc
    def GetWatchdogAttributeBool(self, request: Any, context: grpc.ServicerContext) -> Any:
        return pb.GetWatchdogAttributeBoolResponse(value=bool(self._get_watchdog(request)))

    @rpc
    def GetWatchdogAttributeDouble(self, request: Any, context: grpc.ServicerContext) -> Any:
        return pb.GetWatchdogAttributeDoubleResponse(value=float(self._get_watchdog(request)))

    @rpc
    def GetWatchdogAttributeInt32(self, request: Any, context: grpc.ServicerContext) -> Any:
        return pb.GetWatchdogAttributeInt32Response(value_raw=int(self._get_watchdog(request)))

    @rpc
    def GetWatchdogAttributeString(self, request: Any, context: grpc.ServicerContext) -> Any:
        return pb.GetWatchdogAttributeStringResponse(value=str(self._get_watchdog(request)))

    def _set_watchdog(self, request: Any, value: Any) -> None:
        self.device.set_watchdog_attribute(
            request.task.name, request.lines, enum_value(request, "attribute"), value
        )

    @rpc
    def SetWatchdogAttributeBool(self, request: Any, context: grpc.ServicerContext) -> Any:
        self._set_watchdog(request, bool(request.value))
        return pb.SetWatchdogAttributeBoolResponse()

    @rpc
    def SetWatchdogAttributeDouble(self, request: Any, context: grpc.ServicerContext) -> Any:
        self._set_watchdog(request, float(request.value))
        return pb.SetWatchdogAttributeDoubleResponse()

    @rpc
    def SetWatchdogAttributeInt32(self, request: Any, context: grpc.ServicerContext) -> Any:
        self._set_watchdog(request, enum_value(request, "value"))
        return pb.SetWatchdogAttributeInt32Response()

    @rpc
    def SetWatchdogAttributeString(self, request: Any, context: grpc.ServicerContext) -> Any:
        self._set_watchdog(request, str(request.value))
        return pb.SetWatchdogAttributeStringResponse()

    @rpc
    def ResetWatchdogAttribute(self, request: Any, context: grpc.ServicerContext) -> Any:
        self._set_watchdog(request, None)
        return pb.ResetWatchdogAttributeResponse()

    # -- custom scales (scales.py): software scaling, no hardware ------------------------------
    @staticmethod
    def _units(request: Any) -> int:
        return enum_value(request, "pre_scaled_units", 10348)

    @rpc
    def CreateLinScale(self, request: Any, context: grpc.ServicerContext) -> Any:
        self.scales.create(
            request.name,
            LINEAR,
            self._units(request),
            request.scaled_units,
            slope=float(request.slope),
            y_intercept=float(request.y_intercept),
        )
        return pb.CreateLinScaleResponse()

    @rpc
    def CreateMapScale(self, request: Any, context: grpc.ServicerContext) -> Any:
        self.scales.create(
            request.name,
            MAP,
            self._units(request),
            request.scaled_units,
            pre_min=float(request.prescaled_min),
            pre_max=float(request.prescaled_max),
            scaled_min=float(request.scaled_min),
            scaled_max=float(request.scaled_max),
        )
        return pb.CreateMapScaleResponse()

    @rpc
    def CreatePolynomialScale(self, request: Any, context: grpc.ServicerContext) -> Any:
        forward = [float(c) for c in request.forward_coeffs]
        reverse = [float(c) for c in request.reverse_coeffs]
        if not reverse and forward:  # DAQmx computes them when none are given
            reverse = reverse_poly_coeff(forward, -10.0, 10.0, 1000, -1)
        self.scales.create(
            request.name,
            POLY,
            self._units(request),
            request.scaled_units,
            forward=forward,
            reverse=reverse,
        )
        return pb.CreatePolynomialScaleResponse()

    @rpc
    def CreateTableScale(self, request: Any, context: grpc.ServicerContext) -> Any:
        self.scales.create(
            request.name,
            TABLE,
            self._units(request),
            request.scaled_units,
            pre_vals=[float(v) for v in request.prescaled_vals],
            scaled_vals=[float(v) for v in request.scaled_vals],
        )
        return pb.CreateTableScaleResponse()

    @rpc
    def CalculateReversePolyCoeff(self, request: Any, context: grpc.ServicerContext) -> Any:
        coeffs = reverse_poly_coeff(
            [float(c) for c in request.forward_coeffs],
            request.min_val_x,
            request.max_val_x,
            request.num_points_to_compute,
            request.reverse_poly_order,
        )
        return pb.CalculateReversePolyCoeffResponse(reverse_coeffs=coeffs)

    def _scale_get(self, request: Any) -> Any:
        return self.scales.get_attribute(request.scale_name, enum_value(request, "attribute"))

    @rpc
    def GetScaleAttributeDouble(self, request: Any, context: grpc.ServicerContext) -> Any:
        return pb.GetScaleAttributeDoubleResponse(value=float(self._scale_get(request)))

    @rpc
    def GetScaleAttributeDoubleArray(self, request: Any, context: grpc.ServicerContext) -> Any:
        return pb.GetScaleAttributeDoubleArrayResponse(value=list(self._scale_get(request)))

    @rpc
    def GetScaleAttributeInt32(self, request: Any, context: grpc.ServicerContext) -> Any:
        return pb.GetScaleAttributeInt32Response(value_raw=int(self._scale_get(request)))

    @rpc
    def GetScaleAttributeString(self, request: Any, context: grpc.ServicerContext) -> Any:
        return pb.GetScaleAttributeStringResponse(value=str(self._scale_get(request)))

    def _scale_set(self, request: Any, value: Any) -> None:
        self.scales.set_attribute(request.scale_name, enum_value(request, "attribute"), value)

    @rpc
    def SetScaleAttributeDouble(self, request: Any, context: grpc.ServicerContext) -> Any:
        self._scale_set(request, float(request.value))
        return pb.SetScaleAttributeDoubleResponse()

    @rpc
    def SetScaleAttributeDoubleArray(self, request: Any, context: grpc.ServicerContext) -> Any:
        self._scale_set(request, [float(v) for v in request.value])
        return pb.SetScaleAttributeDoubleArrayResponse()

    @rpc
    def SetScaleAttributeInt32(self, request: Any, context: grpc.ServicerContext) -> Any:
        self._scale_set(request, enum_value(request, "value"))
        return pb.SetScaleAttributeInt32Response()

    @rpc
    def SetScaleAttributeString(self, request: Any, context: grpc.ServicerContext) -> Any:
        self._scale_set(request, str(request.value))
        return pb.SetScaleAttributeStringResponse()

    # -- channels ------------------------------------------------------------------------
    @rpc
    def CreateAIVoltageChan(self, request: Any, context: grpc.ServicerContext) -> Any:
        if enum_value(request, "units", 10348) == 10065:  # FROM_CUSTOM_SCALE
            self._add_scaled_voltage(request)
            return pb.CreateAIVoltageChanResponse()
        self.device.add_analog(
            request.task.name,
            "ai",
            request.physical_channel,
            request.name_to_assign_to_channel,
            request.min_val,
            request.max_val,
            terminal=enum_value(request, "terminal_config", -1),
            units=enum_value(request, "units", 10348),
        )
        return pb.CreateAIVoltageChanResponse()

    # -- the other AI measurement types (sensors.py) ------------------------------------------
    def _add_sensor(self, request: Any, sensor: Sensor, terminal: int = -1) -> None:
        """An AI channel on the pin, its range chosen for the volts the limits need."""
        if not (
            math.isfinite(sensor.min_units)
            and math.isfinite(sensor.max_units)
            and sensor.min_units < sensor.max_units
        ):
            raise DaqmxError(
                E.INVALID_ATTRIBUTE_VALUE,
                f"Property: DAQmx_AI_Max\n\nRequested Value: {sensor.min_units:g} .. "
                f"{sensor.max_units:g} (min must be < max)",
                task=request.task.name,
            )
        v = volts_needed(sensor)
        made = self.device.add_analog(
            request.task.name,
            "ai",
            request.physical_channel,
            request.name_to_assign_to_channel,
            -v,
            v,
            terminal=terminal,
        )
        for ch in made:
            ch.sensor = Sensor(
                sensor.meas_type, sensor.min_units, sensor.max_units, dict(sensor.settings)
            )

    def session_scale(self, request: Any) -> Any:
        """The in-session scale a Create request names, or −200378 saying MAX's are absent."""
        try:
            return self.scales.get(request.custom_scale_name)
        except DaqmxError:
            raise DaqmxError(
                E.CUSTOM_SCALE_DOES_NOT_EXIST,
                f"Custom Scale Name: {request.custom_scale_name} (the virtual server keeps "
                "the scales made in this session; NI MAX's saved scales are not there)",
                task=request.task.name,
            ) from None

    def _add_scaled_voltage(self, request: Any) -> None:
        """A voltage channel through an in-session custom scale: min/max are in the scale's
        units, the voltage range is what they unscale to; reads come scaled."""
        scale = self.session_scale(request)
        lo, hi = sorted(unscaled(scale, v) for v in (request.min_val, request.max_val))
        made = self.device.add_analog(
            request.task.name,
            "ai",
            request.physical_channel,
            request.name_to_assign_to_channel,
            lo,
            hi,
            terminal=enum_value(request, "terminal_config", -1),
        )
        for ch in made:
            ch.custom_scale = scale
            ch.scaled_limits = (float(request.min_val), float(request.max_val))

    @rpc
    def CreateAICurrentChan(self, request: Any, context: grpc.ServicerContext) -> Any:
        loc, r = shunt(
            enum_value(request, "shunt_resistor_loc", -1), request.ext_shunt_resistor_val
        )
        settings = {
            "ai_current_units": enum_value(request, "units", 10342),
            "ai_current_shunt_loc": loc,
            "ai_current_shunt_resistance": r,
        }
        sensor = Sensor(CURRENT, request.min_val, request.max_val, settings)
        self._add_sensor(request, sensor, enum_value(request, "terminal_config", -1))
        return pb.CreateAICurrentChanResponse()

    @staticmethod
    def _current_excitation(request: Any) -> dict[str, Any]:
        return {
            "ai_resistance_cfg": enum_value(request, "resistance_config", 2),
            "ai_excit_src": enum_value(request, "current_excit_source", 10167),
            "ai_excit_val": float(request.current_excit_val),
            "ai_excit_voltage_or_current": 10134,  # USE_CURRENT
        }

    @rpc
    def CreateAIResistanceChan(self, request: Any, context: grpc.ServicerContext) -> Any:
        settings = self._current_excitation(request)
        settings["ai_resistance_units"] = enum_value(request, "units", 10384)
        self._add_sensor(request, Sensor(RESISTANCE, request.min_val, request.max_val, settings))
        return pb.CreateAIResistanceChanResponse()

    @rpc
    def CreateAIRTDChan(self, request: Any, context: grpc.ServicerContext) -> Any:
        settings = self._current_excitation(request)
        rtd_type = enum_value(request, "rtd_type", 10071)
        settings.update(
            ai_temp_units=enum_value(request, "units", 10143),
            ai_rtd_type=rtd_type,
            ai_rtd_r0=float(request.r0),
        )
        if rtd_type not in CVD_TYPES:
            raise DaqmxError(
                E.INVALID_ATTRIBUTE_VALUE,
                f"Property: DAQmx_AI_RTD_Type\n\nRequested Value: {rtd_type} (a custom RTD "
                "needs ai_rtd_a/b/c, set after the channel is made)",
                task=request.task.name,
            )
        a, b, c = CVD_TYPES[rtd_type]
        settings.update(ai_rtd_a=a, ai_rtd_b=b, ai_rtd_c=c)
        self._add_sensor(request, Sensor(RTD, request.min_val, request.max_val, settings))
        return pb.CreateAIRTDChanResponse()

    def _thermistor(self, request: Any, settings: dict[str, Any]) -> None:
        settings.update(
            ai_temp_units=enum_value(request, "units", 10143),
            ai_thrmstr_a=float(request.a),
            ai_thrmstr_b=float(request.b),
            ai_thrmstr_c=float(request.c),
        )
        self._add_sensor(request, Sensor(THERMISTOR, request.min_val, request.max_val, settings))

    @rpc
    def CreateAIThrmstrChanIex(self, request: Any, context: grpc.ServicerContext) -> Any:
        self._thermistor(request, self._current_excitation(request))
        return pb.CreateAIThrmstrChanIexResponse()

    @rpc
    def CreateAIThrmstrChanVex(self, request: Any, context: grpc.ServicerContext) -> Any:
        settings = {
            "ai_resistance_cfg": enum_value(request, "resistance_config", 2),
            "ai_excit_src": enum_value(request, "voltage_excit_source", 10167),
            "ai_excit_val": float(request.voltage_excit_val),
            "ai_excit_voltage_or_current": 10322,  # USE_VOLTAGE
            "ai_thrmstr_r1": float(request.r1),
        }
        self._thermistor(request, settings)
        return pb.CreateAIThrmstrChanVexResponse()

    @rpc
    def CreateAITempBuiltInSensorChan(self, request: Any, context: grpc.ServicerContext) -> Any:
        if BOARD_TEMP.lower() not in request.physical_channel.lower():
            raise DaqmxError(
                E.PHYSICAL_CHAN_DOES_NOT_EXIST,
                f"Physical Channel Name: {request.physical_channel} (the built-in sensor is "
                f"<device>/{BOARD_TEMP})",
                task=request.task.name,
            )
        units = enum_value(request, "units", 10143)
        # limits: the card's operating range, 0..55 °C (PXIe-6361 specifications)
        lo, hi = (float(v) for v in from_kelvin(np.array([273.15, 328.15]), units))
        sensor = Sensor(BUILT_IN, lo, hi, {"ai_temp_units": units})
        self._add_sensor(request, sensor)
        return pb.CreateAITempBuiltInSensorChanResponse()

    @rpc
    def CreateAIVoltageChanWithExcit(self, request: Any, context: grpc.ServicerContext) -> Any:
        settings = {
            "ai_bridge_cfg": enum_value(request, "bridge_config", 10228),
            "ai_excit_src": enum_value(request, "voltage_excit_source", 10167),
            "ai_excit_val": float(request.voltage_excit_val),
            "ai_excit_voltage_or_current": 10322,
            "ai_excit_use_for_scaling": bool(request.use_excit_for_scaling),
        }
        sensor = Sensor(WITH_EXCITATION, request.min_val, request.max_val, settings)
        self._add_sensor(request, sensor, enum_value(request, "terminal_config", -1))
        return pb.CreateAIVoltageChanWithExcitResponse()

    @rpc
    def CreateAOVoltageChan(self, request: Any, context: grpc.ServicerContext) -> Any:
        if enum_value(request, "units", 10348) == 10065:
            raise DaqmxError(
                E.CUSTOM_SCALE_DOES_NOT_EXIST,
                f"Custom Scale Name: {request.custom_scale_name}",
                task=request.task.name,
            )
        self.device.add_analog(
            request.task.name,
            "ao",
            request.physical_channel,
            request.name_to_assign_to_channel,
            request.min_val,
            request.max_val,
            units=enum_value(request, "units", 10348),
        )
        return pb.CreateAOVoltageChanResponse()

    @rpc
    def CreateDIChan(self, request: Any, context: grpc.ServicerContext) -> Any:
        self.device.add_digital(
            request.task.name,
            request.lines,
            request.name_to_assign_to_lines,
            enum_value(request, "line_grouping"),
            output=False,
        )
        return pb.CreateDIChanResponse()

    @rpc
    def CreateDOChan(self, request: Any, context: grpc.ServicerContext) -> Any:
        self.device.add_digital(
            request.task.name,
            request.lines,
            request.name_to_assign_to_lines,
            enum_value(request, "line_grouping"),
            output=True,
        )
        return pb.CreateDOChanResponse()

    # -- timing and triggers ----------------------------------------------------------------
    @rpc
    def CfgSampClkTiming(self, request: Any, context: grpc.ServicerContext) -> Any:
        self.device.cfg_samp_clk_timing(
            request.task.name,
            request.rate,
            request.source,
            enum_value(request, "active_edge", 10280),
            enum_value(request, "sample_mode", 10178),
            request.samps_per_chan,
        )
        return pb.CfgSampClkTimingResponse()

    @rpc
    def CfgImplicitTiming(self, request: Any, context: grpc.ServicerContext) -> Any:
        self.device.cfg_implicit_timing(
            request.task.name, enum_value(request, "sample_mode", 10178), request.samps_per_chan
        )
        return pb.CfgImplicitTimingResponse()

    def _trigger(self, task_name: str, which: str, configure: Callable[[Trigger], None]) -> None:
        dev = self.device
        with dev.lock:
            task = dev.task(task_name)
            task.require_not_running("Configuring a trigger")
            trig = task.start_trigger if which == "start" else task.ref_trigger
            configure(trig)
            task.changed()

    @staticmethod
    def _dig(trig: Trigger, source: str, edge: int) -> None:
        trig.trig_type, trig.dig_src, trig.dig_edge = TRIG_DIG_EDGE, source, edge

    @staticmethod
    def _anlg(trig: Trigger, source: str, slope: int, level: float) -> None:
        trig.trig_type, trig.anlg_src = TRIG_ANLG_EDGE, source
        trig.anlg_slope, trig.anlg_level_V = slope, level

    @staticmethod
    def _win(trig: Trigger, source: str, when: int, top: float, bottom: float) -> None:
        trig.trig_type, trig.win_src, trig.win_when = TRIG_ANLG_WIN, source, when
        trig.win_top_V, trig.win_btm_V = top, bottom

    @rpc
    def CfgDigEdgeStartTrig(self, request: Any, context: grpc.ServicerContext) -> Any:
        edge = enum_value(request, "trigger_edge", 10280)
        self._trigger(
            request.task.name, "start", lambda t: self._dig(t, request.trigger_source, edge)
        )
        return pb.CfgDigEdgeStartTrigResponse()

    @rpc
    def CfgAnlgEdgeStartTrig(self, request: Any, context: grpc.ServicerContext) -> Any:
        slope = enum_value(request, "trigger_slope", 10280)
        self._trigger(
            request.task.name,
            "start",
            lambda t: self._anlg(t, request.trigger_source, slope, request.trigger_level),
        )
        return pb.CfgAnlgEdgeStartTrigResponse()

    @rpc
    def CfgAnlgWindowStartTrig(self, request: Any, context: grpc.ServicerContext) -> Any:
        when = enum_value(request, "trigger_when", 10163)
        self._trigger(
            request.task.name,
            "start",
            lambda t: self._win(
                t, request.trigger_source, when, request.window_top, request.window_bottom
            ),
        )
        return pb.CfgAnlgWindowStartTrigResponse()

    @rpc
    def DisableStartTrig(self, request: Any, context: grpc.ServicerContext) -> Any:
        self._trigger(request.task.name, "start", Trigger.disable)
        return pb.DisableStartTrigResponse()

    def _ref(self, request: Any, configure: Callable[[Trigger], None]) -> None:
        def both(t: Trigger) -> None:
            configure(t)
            t.pretrig_samples = int(request.pretrigger_samples)

        self._trigger(request.task.name, "ref", both)

    @rpc
    def CfgDigEdgeRefTrig(self, request: Any, context: grpc.ServicerContext) -> Any:
        edge = enum_value(request, "trigger_edge", 10280)
        self._ref(request, lambda t: self._dig(t, request.trigger_source, edge))
        return pb.CfgDigEdgeRefTrigResponse()

    @rpc
    def CfgAnlgEdgeRefTrig(self, request: Any, context: grpc.ServicerContext) -> Any:
        slope = enum_value(request, "trigger_slope", 10280)
        self._ref(
            request, lambda t: self._anlg(t, request.trigger_source, slope, request.trigger_level)
        )
        return pb.CfgAnlgEdgeRefTrigResponse()

    @rpc
    def CfgAnlgWindowRefTrig(self, request: Any, context: grpc.ServicerContext) -> Any:
        when = enum_value(request, "trigger_when", 10163)
        self._ref(
            request,
            lambda t: self._win(
                t, request.trigger_source, when, request.window_top, request.window_bottom
            ),
        )
        return pb.CfgAnlgWindowRefTrigResponse()

    @rpc
    def DisableRefTrig(self, request: Any, context: grpc.ServicerContext) -> Any:
        self._trigger(request.task.name, "ref", Trigger.disable)
        return pb.DisableRefTrigResponse()

    # -- events -------------------------------------------------------------------------------
    def _events(
        self, context: grpc.ServicerContext, reg: EventRegistration, task_name: str
    ) -> Iterator[tuple[Any, ...]]:
        """Drain a registration's queue, advancing the device while the stream is open."""
        context.send_initial_metadata(())
        dev = self.device
        while context.is_active() and not reg.closed:
            try:
                yield reg.events.get_nowait()
                continue
            except queue.Empty:
                pass
            with dev.lock:
                task = dev._tasks.get(task_name)
                if task is None or reg.closed:
                    return
                dev.advance()
                if reg.events.empty():
                    dev.changed.wait(timeout=dev.next_event_time(task))

    def RegisterEveryNSamplesEvent(self, request: Any, context: grpc.ServicerContext) -> Any:
        try:
            self.admit("RegisterEveryNSamplesEvent", request)
            kind = enum_value(request, "every_n_samples_event_type")
            reg = self.device.register(request.task.name, "every_n", request.n_samples, kind)
        except DaqmxError as err:
            abort(context, err)
        for event_type, n in self._events(context, reg, request.task.name):
            yield pb.RegisterEveryNSamplesEventResponse(
                every_n_samples_event_type_raw=event_type, n_samples=n
            )

    def RegisterDoneEvent(self, request: Any, context: grpc.ServicerContext) -> Any:
        try:
            self.admit("RegisterDoneEvent", request)
            reg = self.device.register(request.task.name, "done")
        except DaqmxError as err:
            abort(context, err)
        for (status,) in self._events(context, reg, request.task.name):
            yield pb.RegisterDoneEventResponse(status=status)

    def RegisterSignalEvent(self, request: Any, context: grpc.ServicerContext) -> Any:
        try:
            self.admit("RegisterSignalEvent", request)
            signal = enum_value(request, "signal_id")
            reg = self.device.register(request.task.name, "signal", 1, signal)
        except DaqmxError as err:
            abort(context, err)
        for (signal_id,) in self._events(context, reg, request.task.name):
            yield pb.RegisterSignalEventResponse(signal_id=signal_id)

    @rpc
    def UnregisterEveryNSamplesEvent(self, request: Any, context: grpc.ServicerContext) -> Any:
        self.device.unregister(request.task.name, "every_n")
        return pb.UnregisterEveryNSamplesEventResponse()

    @rpc
    def UnregisterDoneEvent(self, request: Any, context: grpc.ServicerContext) -> Any:
        self.device.unregister(request.task.name, "done")
        return pb.UnregisterDoneEventResponse()

    @rpc
    def UnregisterSignalEvent(self, request: Any, context: grpc.ServicerContext) -> Any:
        self.device.unregister(request.task.name, "signal")
        return pb.UnregisterSignalEventResponse()

    # -- errors ------------------------------------------------------------------------------
    def GetErrorString(self, request: Any, context: grpc.ServicerContext) -> Any:
        return pb.GetErrorStringResponse(error_string=message(request.error_code))

    # -- attributes (Get/Set/Reset*Attribute*, generated below) -------------------------------
    def _target(self, request: Any, category: str) -> properties.Target:
        dev = self.device
        fields = request.DESCRIPTOR.fields_by_name
        target = properties.Target(dev)
        if "task" in fields:
            target.task = dev.task(request.task.name)
            dev.advance()
        if category == "Chan":
            target.channels = dev.channels(target.t, getattr(request, "channel", ""))
        if category in ("Device", "PhysicalChan", "CalInfo"):
            name = getattr(request, "device_name", "") or getattr(request, "physical_channel", "")
            if category == "PhysicalChan":
                self._check_physical(name)
            dev.check_device(name)
            target.device_name = name
            target.physical = getattr(request, "physical_channel", "")
        return target

    def _check_physical(self, name: str) -> None:
        dev = self.device
        if name.strip("/").split("/")[0].lower() != dev.name.lower():
            raise DaqmxError(
                E.PHYSICAL_CHAN_DOES_NOT_EXIST,
                f"Physical Channel Name: {name}\n\nDevice: {dev.name} (the only device here)",
            )
        known = {n.lower() for n in dev.ai_physical + dev.ao_physical + dev.dio_lines}
        known |= {n.lower() for n in dev.dio_ports + dev.counters}
        if name.strip("/").lower() not in known:
            raise DaqmxError(E.PHYSICAL_CHAN_DOES_NOT_EXIST, f"Physical Channel Name: {name}")

    def _attribute_rpc(self, verb: str, category: str, kind: str, request: Any) -> Any:
        attr = enum_value(request, "attribute")
        name = f"{verb}{category}Attribute{kind}"
        if category == "TimingEx":
            raise DaqmxError(
                E.M_STUDIO_OPERATION_DOES_NOT_SUPPORT_DEVICE_CONTEXT,
                f"Device: {getattr(request, 'device_names', '')} (the "
                f"{self.device.spec.product_type} is not a CompactDAQ module)",
                task=request.task.name,
            )
        group = _GROUPS[category]
        with self.device.lock:
            target = self._target(request, category)
            if verb == "Reset":
                properties.reset(group, attr, target)
                return getattr(pb, f"{name}Response")()
            if verb == "Set":
                fields = request.DESCRIPTOR.fields_by_name
                value: Any = (
                    enum_value(request, "value") if "value_raw" in fields else request.value
                )
                if kind.endswith("Array"):
                    value = list(value)
                properties.set_(group, attr, target, value)
                return getattr(pb, f"{name}Response")()
            _spec, value = properties.get(group, attr, target)
        response = getattr(pb, f"{name}Response")
        fields = response.DESCRIPTOR.fields_by_name
        if "value_raw" in fields:
            if kind.endswith("Array"):
                return response(value_raw=[int(v) for v in value])
            return response(value_raw=int(value))
        if kind == "Timestamp":
            stamp = Timestamp()
            stamp.FromDatetime(value)
            return response(value=stamp)
        if kind == "String" and isinstance(value, list | tuple):
            value = ", ".join(value)
        if kind == "Bytes":
            return response(value=bytes(value))
        return response(value=value)


def _make_attribute_rpc(verb: str, category: str, kind: str) -> Callable[..., Any]:
    def handler(self: DaqmxServicer, request: Any, context: grpc.ServicerContext) -> Any:
        return self._attribute_rpc(verb, category, kind, request)

    handler.__name__ = f"{verb}{category}Attribute{kind}"
    handler.__doc__ = f"{verb} a {category} attribute of type {kind or '(none)'}."
    return rpc(handler)


def _make_counter_rpc(name: str) -> Callable[..., Any]:
    """Create<CI|CO>...Chan (counters.CREATE): the request's fields become the settings."""
    kind, _prop, type_value, fields = COUNTER_CREATE[name]

    def handler(self: DaqmxServicer, request: Any, context: grpc.ServicerContext) -> Any:
        present = request.DESCRIPTOR.fields_by_name
        settings: dict[str, Any] = {}
        for field, prop in fields.items():
            raw = f"{field}_raw"
            if raw in present:
                settings[prop] = enum_value(request, field)
            else:
                value = getattr(request, field)
                settings[prop] = value if not isinstance(value, float) else float(value)
        units = settings.get(next((p for p in settings if p.endswith("_units")), ""))
        if units == 10065:  # FROM_CUSTOM_SCALE: an in-session scale, or -200378
            self.session_scale(request)
        if kind == "ci" and "custom_scale_name" in present:
            settings["ci_custom_scale"] = request.custom_scale_name  # the scale it was given
        self.device.add_counter(
            request.task.name,
            request.counter,
            request.name_to_assign_to_channel,
            kind == "co",
            settings,
            type_value,
        )
        return getattr(pb, f"{name}Response")()

    handler.__name__ = name
    handler.__doc__ = f"{name}: a counter channel with its settings (counters.py)."
    return rpc(handler)


for _name in COUNTER_CREATE:
    setattr(DaqmxServicer, _name, _make_counter_rpc(_name))

for _name in dir(pb_grpc.NiDAQmxServicer):
    _m = _ATTR_RE.match(_name)
    if _m:
        setattr(DaqmxServicer, _name, _make_attribute_rpc(*_m.groups()))


class FastReadHandler(grpc.GenericRpcHandler):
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


__all__ = ["READ_ALL_AVAILABLE", "DaqmxServicer", "FastReadHandler", "encode_read_f64_response"]
