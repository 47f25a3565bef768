"""The virtual NI PXIe-6361: NI-DAQmx semantics behind NI's own gRPC client.

One idea per module:

- `card`: the data sheet, rate coercion and terminal names;
- `channels`: virtual channels and DAQmx's channel-name syntax;
- `timing`: sample clocks and trigger settings; `tasks`: a task and DAQmx's state model;
- `signals`: what the pins see (the shared plant, or nothing);
- `device`: the card's clock, reservations, acquisition and generation, lines; with
  `triggering` (start and reference triggers), `streams` (DAQmx Read and Write) and
  `events` (every N samples, done, sample complete) mixed in;
- `nidaqmx_attributes`: DAQmx's property IDs and types, read from the installed nidaqmx;
- `property_model`, `props_device`, `props_channels`, `props_timing`, `props_streams`:
  what each property means here; `properties`: the merged table and its dispatch;
- `errors`: DAQmx status codes; `rpc`: how answers travel (NI's error status, layouts);
- `servicer` and `servicer_streams`: the NiDAQmx gRPC service; `server`: binding and TLS.

`labrig sim-server` is the command line; docs/virtual-device.md the description.
"""

from labrig.drivers.sim.daqmx.card import CardSpec
from labrig.drivers.sim.daqmx.device import VirtualDevice
from labrig.drivers.sim.daqmx.errors import DaqmxError
from labrig.drivers.sim.daqmx.server import (
    DEFAULT_PORT,
    PortInUse,
    RemoteBindRefused,
    ServerTls,
    SimServer,
    is_loopback,
    serve,
)
from labrig.drivers.sim.daqmx.servicer import DaqmxServicer, encode_read_f64_response
from labrig.drivers.sim.daqmx.signals import PlantSource, SignalSource, Unwired, zero_source

__all__ = [
    "DEFAULT_PORT",
    "CardSpec",
    "DaqmxError",
    "DaqmxServicer",
    "PlantSource",
    "PortInUse",
    "RemoteBindRefused",
    "ServerTls",
    "SignalSource",
    "SimServer",
    "Unwired",
    "VirtualDevice",
    "encode_read_f64_response",
    "is_loopback",
    "serve",
    "zero_source",
]
