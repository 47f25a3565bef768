"""Serving the virtual card: one gRPC server per port, loopback unless TLS says otherwise.

Binding rules (docs/virtual-device.md §Security):

- the port must be free: SO_REUSEPORT is off (`grpc.so_reuseport` = 0) and the bind result
  is checked, so a second server — ours or NI's gRPC Device Server on the same default port —
  makes this one fail instead of silently sharing connections with it;
- a non-loopback address needs both `allow_remote` and TLS (a certificate and its key), and
  optionally client certificates signed by a given CA (mutual TLS): the server drives the
  (virtual) high-voltage output, so it is never open to a network in the clear.
"""

from __future__ import annotations

import errno
import ipaddress
import logging
import socket
from concurrent import futures
from dataclasses import dataclass
from pathlib import Path

import grpc
from nidaqmx._stubs import nidaqmx_pb2_grpc as pb_grpc

from labrig.drivers.sim.daqmx.device import VirtualDevice
from labrig.drivers.sim.daqmx.nidaqmx_attributes import attribute_table
from labrig.drivers.sim.daqmx.servicer import DaqmxServicer, FastReadHandler

_log = logging.getLogger(__name__)

DEFAULT_PORT = 31770  # labrig sim-server's own (NI's gRPC Device Server listens on 31763)


class RemoteBindRefused(ValueError):
    """A non-loopback address was asked for without the permission or without TLS."""


class PortInUse(OSError):
    """The port is already bound (by another sim-server, NI's server or anything else)."""


@dataclass(frozen=True)
class ServerTls:
    """Server TLS material (PEM bytes); `client_ca` set: clients must present a certificate."""

    cert_chain: bytes
    private_key: bytes
    client_ca: bytes | None = None

    @classmethod
    def from_files(
        cls, cert: str | Path, key: str | Path, client_ca: str | Path | None = None
    ) -> ServerTls:
        def read(path: str | Path, what: str) -> bytes:
            try:
                return Path(path).read_bytes()
            except OSError as exc:
                raise ValueError(f"{what} {path}: {exc.strerror or exc}") from None

        return cls(
            read(cert, "--tls-cert"),
            read(key, "--tls-key"),
            read(client_ca, "--tls-client-ca") if client_ca else None,
        )

    def credentials(self) -> grpc.ServerCredentials:
        return grpc.ssl_server_credentials(
            [(self.private_key, self.cert_chain)],
            root_certificates=self.client_ca,
            require_client_auth=self.client_ca is not None,
        )


def _in_use(host: str, port: int) -> bool:
    """Whether `port` is bound on `host` (a plain bind without SO_REUSEPORT fails).

    Checked before gRPC binds, so that a taken port is one clear line rather than gRPC's own
    log message; gRPC's bind result is checked as well (a race between the two is caught).
    """
    try:
        infos = socket.getaddrinfo(host.strip("[]"), port, type=socket.SOCK_STREAM)
    except socket.gaierror:
        return False  # gRPC reports the unresolvable host
    for family, kind, proto, _name, address in infos:
        with socket.socket(family, kind, proto) as probe:
            try:
                probe.bind(address)
            except OSError as exc:
                if exc.errno == errno.EADDRINUSE:
                    return True
    return False


def _in_use_message(bind: str) -> str:
    return (
        f"cannot bind the virtual DAQ server to {bind}: the port is in use (another labrig "
        "sim-server, or NI's gRPC Device Server?); choose another with --port"
    )


def is_loopback(host: str) -> bool:
    if host.lower() in ("localhost", "ip6-localhost"):
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


class SimServer:
    """A running virtual device server: `port` is the bound port; `stop()` ends it."""

    def __init__(
        self, server: grpc.Server, port: int, host: str, device: VirtualDevice, tls: bool
    ) -> None:
        self.server = server
        self.port = port
        self.host = host
        self.device = device
        self.tls = tls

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
    tls: ServerTls | None = None,
    max_workers: int = 32,
) -> SimServer:
    """Start the virtual NI gRPC Device Server for `device`; port 0 picks a free port."""
    if not is_loopback(host):
        if not allow_remote:
            raise RemoteBindRefused(
                f"refusing to serve the virtual DAQ on {host!r}: it drives the (virtual) HV "
                "output; bind to 127.0.0.1, or pass --allow-remote with --tls-cert/--tls-key"
            )
        if tls is None:
            raise RemoteBindRefused(
                f"refusing to serve the virtual DAQ on {host!r} without TLS: --allow-remote "
                "needs --tls-cert and --tls-key (and --tls-client-ca to require client "
                "certificates)"
            )
    bind = f"[{host}]:{port}" if ":" in host else f"{host}:{port}"
    if port and _in_use(host, port):
        raise PortInUse(_in_use_message(bind))
    attribute_table()  # read nidaqmx's property table now, not during the first RPC
    options = [
        ("grpc.max_receive_message_length", -1),
        ("grpc.max_send_message_length", -1),
        ("grpc.so_reuseport", 0),  # one server per port: a second bind must fail
    ]
    server = grpc.server(futures.ThreadPoolExecutor(max_workers=max_workers), options=options)
    servicer = DaqmxServicer(device)
    server.add_generic_rpc_handlers((FastReadHandler(servicer),))
    pb_grpc.add_NiDAQmxServicer_to_server(servicer, server)
    try:
        if tls is None:
            bound = server.add_insecure_port(bind)
        else:
            bound = server.add_secure_port(bind, tls.credentials())
    except RuntimeError:
        bound = 0
    if bound == 0:
        server.stop(0)
        raise PortInUse(_in_use_message(bind))
    server.start()
    _log.info("virtual %s %r serving on %s:%d", device.spec.product_type, device.name, host, bound)
    return SimServer(server, bound, host, device, tls is not None)


__all__ = [
    "DEFAULT_PORT",
    "PortInUse",
    "RemoteBindRefused",
    "ServerTls",
    "SimServer",
    "is_loopback",
    "serve",
]
