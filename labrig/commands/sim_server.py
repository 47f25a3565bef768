"""`labrig sim-server`: the virtual PXIe-6361, served as an NI gRPC Device Server.

The production backend (`backend = "nidaqmx"`, `grpc = "127.0.0.1:31763"`) then runs
unchanged, through NI's own client, against the virtual bench; so does any nidaqmx program
given the gRPC session options and the device name. One server per port: a port already in
use is refused (exit 2). Loopback only, unless `--allow-remote` is given together with TLS
(`--tls-cert/--tls-key`, and `--tls-client-ca` to require client certificates): the server
drives the (virtual) high voltage.

On start it prints one line naming the device and address, then NI's own announcement
("Server listening on port N"), so tools that wait for NI's server can wait for this one.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from pathlib import Path
from typing import Any

from labrig.bench.config import BenchConfig, load_bench, shipped_config
from labrig.cli_support import EXIT_BAD_INPUT, EXIT_OK, say_error

UNWIRED_CHOICES = ("ground", "simulated")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "sim-server",
        help="serve the virtual PXIe-6361 as an NI gRPC Device Server (for backend nidaqmx)",
    )
    p.add_argument(
        "--config",
        type=Path,
        default=None,
        metavar="FILE",
        help="bench TOML of the virtual bench to serve (default configs/sim.toml): device, "
        "wiring, plant, port",
    )
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    p.add_argument(
        "--port", type=_port, default=None, help="port (default: [sim_server] port, 31770; 0: any)"
    )
    p.add_argument(
        "--allow-remote",
        action="store_true",
        help="allow a non-loopback address (needs --tls-cert and --tls-key)",
    )
    p.add_argument("--tls-cert", type=Path, default=None, help="server certificate (PEM)")
    p.add_argument("--tls-key", type=Path, default=None, help="server private key (PEM)")
    p.add_argument(
        "--tls-client-ca",
        type=Path,
        default=None,
        help="CA (PEM) that client certificates must be signed by (mutual TLS)",
    )
    p.add_argument(
        "--unwired-ai",
        choices=UNWIRED_CHOICES,
        default="ground",
        help="what AI pins the bench does not wire read: 'ground' (0 V and noise, default) or "
        "'simulated' (NI's simulated-device signal, for NI's own test suite)",
    )
    p.add_argument(
        "--interlock-line",
        type=_dio_line,
        default=None,
        metavar="portP/lineL",
        help="wire the virtual amplifier's interlock (HV enable) to this DO line: HV only while "
        "it is driven high, as a bench with a dead-man ([safety] watchdog_line) is wired",
    )
    p.set_defaults(handler=run_sim_server)


def _port(text: str) -> int:
    from labrig.models.config_reader import whole

    try:
        value = whole(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a port number") from None
    if not 0 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"port {value} must be in 0..65535")
    return value


def _dio_line(text: str) -> tuple[int, int]:
    from labrig.drivers.cards import PXIE_6361

    problem = PXIE_6361.dio_line_problem(text)
    if problem:
        raise argparse.ArgumentTypeError(f"{text!r}: {problem}")
    port, line = text.strip().lower().removeprefix("port").split("/line")
    return int(port), int(line)


def bench_source(config: BenchConfig, interlock_line: tuple[int, int] | None = None) -> Any:
    """The configured virtual bench's plant, wired to the AI pins as in [daq.ai], and its
    amplifier's interlock input to `interlock_line` (port, line) if given."""
    from labrig.drivers.sim.daqmx import PlantSource
    from labrig.drivers.sim.plant import Plant, PlantConfig

    plant_config = config.plant or PlantConfig(amplifier=config.amplifier, laser=config.laser)
    ai_map = {ch.physical: ch.name for ch in config.daq.ai}
    return PlantSource(
        lambda rate_Hz: Plant(plant_config, config.plant_film, rate_Hz),
        ai_map,
        default_rate_Hz=config.daq.sample_rate_Hz,
        interlock_line=interlock_line,
    )


def _tls(args: argparse.Namespace) -> Any:
    from labrig.drivers.sim.daqmx import ServerTls

    cert, key, ca = args.tls_cert, args.tls_key, args.tls_client_ca
    if cert is None and key is None and ca is None:
        return None
    if cert is None or key is None:
        raise ValueError("--tls-cert and --tls-key go together (a certificate and its key)")
    return ServerTls.from_files(cert, key, ca)


def run_sim_server(args: argparse.Namespace, source: Any = None) -> int:
    from labrig.drivers.sim.daqmx import PortInUse, RemoteBindRefused, VirtualDevice, serve

    config = load_bench(args.config or shipped_config("sim.toml"))
    port = args.port if args.port is not None else config.sim_server_port
    try:
        tls = _tls(args)
    except ValueError as exc:
        say_error(args, exc)
        return EXIT_BAD_INPUT
    device = VirtualDevice(
        config.daq.device,
        source
        if source is not None
        else bench_source(config, getattr(args, "interlock_line", None)),
        unwired_ai=getattr(args, "unwired_ai", "ground"),
    )
    try:
        server = serve(device, args.host, port, allow_remote=args.allow_remote, tls=tls)
    except (RemoteBindRefused, PortInUse) as exc:
        say_error(args, exc)
        return EXIT_BAD_INPUT
    stop = threading.Event()
    previous = {}
    for sig in (signal.SIGINT, signal.SIGTERM):
        previous[sig] = signal.signal(sig, lambda *_: stop.set())
    try:
        print(
            f"labrig sim-server: virtual {device.spec.product_type} {device.name!r} on "
            f"{server.address}{' (TLS)' if server.tls else ''} (Ctrl-C to stop)",
            flush=True,
        )
        print(f"Server listening on port {server.port}", flush=True)
        while not stop.wait(0.5):
            pass
    finally:
        server.stop(grace_s=1.0)
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        print("labrig sim-server: stopped", file=sys.stderr, flush=True)
    return EXIT_OK


def main(argv: list[str] | None = None) -> int:
    """Run the command without the full CLI (`python -m labrig.commands.sim_server`)."""
    from labrig.cli import name_commands
    from labrig.cli_support import OneLineParser

    parser = OneLineParser(prog="labrig")
    sub = parser.add_subparsers(dest="command", parser_class=OneLineParser)
    register(sub)
    name_commands(parser)  # its errors read `labrig sim-server: error: ...`
    args = parser.parse_args(["sim-server", *(argv if argv is not None else sys.argv[1:])])
    return int(args.handler(args))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
