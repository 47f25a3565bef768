"""What one request to the virtual card may hold: its size, its names, the reads it asks for.

Two bounds (docs/virtual-device.md §Security):

- the transport: gRPC refuses a message over `TRANSPORT_MAX_BYTES` before one byte of it is
  decoded (status RESOURCE_EXHAUSTED, as any gRPC server with a receive limit does; nidaqmx
  raises `nidaqmx.errors.RpcError`), so no client can make the server hold a 160 MB write;
- the card: a request that got through but is larger than `MAX_REQUEST_BYTES`, a name longer
  than `MAX_NAME_CHARS`, or a read asking for more values than one answer may carry
  (`MAX_READ_VALUES`) is refused with a DAQmx status before the card sees it: −201337
  (Device name too long) for device names, −200622 (Invalid number of samples to write) for
  oversized writes, −200077 (invalid value, naming the field and the bound) otherwise.

The bounds sit far above what DAQmx programs send: labrig writes a block (≤ 64 k samples,
512 kB) at a time, DAQmx names are a few dozen characters, and a channel list naming every
pin of the card explicitly is about 1.2 k characters.
"""

from __future__ import annotations

from typing import Any

from labrig.drivers.sim.daqmx.errors import DaqmxError, E, bad_value

#: A request the card takes: 4 MiB (gRPC's own default receive limit), 512 k doubles.
MAX_REQUEST_BYTES = 4 * 1024 * 1024
#: Above this gRPC refuses the message undecoded (RESOURCE_EXHAUSTED).
TRANSPORT_MAX_BYTES = 64 * 1024 * 1024
#: The longest task, channel, terminal, device or scale name (or channel list) accepted.
MAX_NAME_CHARS = 4096
#: The most values one read may return (a 64 MiB answer of doubles).
MAX_READ_VALUES = TRANSPORT_MAX_BYTES // 8

_DEVICE_FIELDS = ("device_name", "device_names")
_READ_FIELDS = ("num_samps_per_chan", "array_size_in_samps", "array_size_in_bytes")


def _task_name(request: Any) -> str:
    task = getattr(request, "task", None)
    name = getattr(task, "name", "")
    return name if isinstance(name, str) and len(name) <= MAX_NAME_CHARS else ""


def _strings(message: Any, prefix: str = "") -> list[tuple[str, str]]:
    """(field path, text) of every string field set in `message` and its sub-messages."""
    out: list[tuple[str, str]] = []
    for field, value in message.ListFields():
        path = f"{prefix}{field.name}"
        if field.type == field.TYPE_STRING:
            values = value if field.is_repeated else [value]
            out.extend((path, v) for v in values)
        elif field.type == field.TYPE_MESSAGE and not field.is_repeated:
            out.extend(_strings(value, f"{path}."))
    return out


def check_request(rpc_name: str, request: Any) -> None:
    """Refuse (DaqmxError) a request over the card's bounds; see the module docstring."""
    size = request.ByteSize()
    task = _task_name(request)
    if size > MAX_REQUEST_BYTES:
        detail = (
            f"Request Size: {size} bytes\n\nMaximum: {MAX_REQUEST_BYTES} bytes per request "
            "(write in smaller blocks)"
        )
        if rpc_name.startswith("Write"):
            raise DaqmxError(
                E.INVALID_NUM_SAMPS_TO_WRITE, detail, task=task, samps_per_chan_written=0
            )
        raise DaqmxError(E.INVALID_ATTRIBUTE_VALUE, detail, task=task)
    for path, text in _strings(request):
        if len(text) <= MAX_NAME_CHARS:
            continue
        detail = f"{path}: {len(text)} characters\n\nMaximum: {MAX_NAME_CHARS} characters"
        if path in _DEVICE_FIELDS:
            raise DaqmxError(E.DEVICE_NAME_TOO_LONG, detail, task=task)
        raise bad_value(path, f"{text[:40]}… ({len(text)} characters)", detail, task)
    if rpc_name.startswith("Read"):
        for name in _READ_FIELDS:
            value = getattr(request, name, 0)
            if isinstance(value, int) and value > MAX_READ_VALUES:
                raise DaqmxError(
                    E.INVALID_ATTRIBUTE_VALUE,
                    f"Property: {name}\n\nRequested Value: {value}\n\nMaximum: "
                    f"{MAX_READ_VALUES} values per read (read in smaller blocks)",
                    task=task,
                    samps_per_chan_read=0,
                )


__all__ = [
    "MAX_NAME_CHARS",
    "MAX_READ_VALUES",
    "MAX_REQUEST_BYTES",
    "TRANSPORT_MAX_BYTES",
    "check_request",
]
