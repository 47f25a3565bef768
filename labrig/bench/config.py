"""Bench configuration: a TOML file validated into frozen objects the drivers understand.

One file describes one bench: `[daq]` (backend, device, rate, channels), `[amplifier]`,
`[laser]`, `[limits]`, `[monitor_check]`, `[actuator]`, `[doctor]` and, for the virtual
bench, `[sim]` (any scalar field of `drivers.sim.plant.PlantConfig`). Every error is one
line naming the file, the key, the value and what is allowed (`models.ConfigError`). Limits
are checked against the amplifier's own ratings, so a file cannot ask for more than the
hardware gives; values tagged [R] in hardware.md live here, never in code.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from labrig.bench import bounds
from labrig.bench.safety import Limits, MonitorCheck
from labrig.configs import shipped_file
from labrig.drivers.cards import CARDS, CardSpec, parse_pin
from labrig.drivers.daq import TERMINAL_CONFIGS, AiChannel, AoChannel, DaqConfig
from labrig.drivers.keyence import LaserAnalog
from labrig.drivers.nidaq import GrpcTls
from labrig.drivers.sim.plant import PlantConfig
from labrig.drivers.trek import MODELS as TREK_MODELS
from labrig.drivers.trek import TrekAmplifier, TrekSpec
from labrig.models import ActuatorParams, ConfigError
from labrig.models.actuator_bounds import MAX_POLYMER_BREAKDOWN_V_PER_M
from labrig.models.config_reader import ConfigReader
from labrig.models.parameters import read_actuator

BACKENDS = ("sim", "nidaqmx", "replay")
#: The card a bench file means when it names none (`[daq] card`).
DEFAULT_CARD = "PXIe-6361"
AI_ROLES = ("laser", "hv_monitor", "current_monitor")
#: Default port of `labrig sim-server`: its own, so that a virtual-bench file never reaches
#: NI's gRPC Device Server (which listens on `NI_GRPC_PORT`) by default.
SIM_SERVER_PORT = 31770
NI_GRPC_PORT = 31763
#: PlantConfig fields that come from other tables, not from [sim].
_PLANT_FROM_ELSEWHERE = {"amplifier", "laser"}


@dataclass(frozen=True)
class DoctorSettings:
    """The loop check of `labrig doctor`: a short low-voltage sine, lock-in, vs the model."""

    frequency_Hz: float = 60.0
    dc_V: float = 200.0
    ac_V: float = 100.0
    duration_s: float = 1.0
    tolerance: float = 0.05  # relative, measured amplitude vs the model's


@dataclass(frozen=True)
class BenchConfig:
    source: Path
    text: str
    backend: str
    grpc: str | None
    card: CardSpec  # what the DAQ card can do (drivers.cards)
    daq: DaqConfig
    amplifier: TrekAmplifier
    laser: LaserAnalog
    laser_noise_m: float | None  # rms per analog sample, where the file states it ([R])
    serial_resource: str | None
    serial_timeout_s: float
    serial_backend: str  # "visa" (the real port) or "sim" (pyvisa-sim, drivers/sim/lkg3001.yaml)
    limits: Limits
    monitor_check: MonitorCheck
    actuator: ActuatorParams
    actuator_path: Path  # where the actuator file was (or, for a replay, had been)
    doctor: DoctorSettings
    plant: PlantConfig | None  # the virtual bench's physics, where [sim] is given
    paced: bool
    sim_server_port: int  # `labrig sim-server` (the virtual NI-DAQmx device)
    grpc_tls: GrpcTls | None = None  # [daq.grpc_tls]: TLS to the gRPC Device Server
    #: [daq] virtual_card: the file drives labrig's virtual card only (checked before any write)
    virtual_card: bool = False


def load_bench(path: str | Path) -> BenchConfig:
    """Read and validate a bench TOML file."""
    path = Path(path)
    doc = ConfigReader.open(path)
    assert doc.text is not None
    return _read_bench(doc, path, doc.text, None)  # the text read once (a FIFO is refused)


def load_bench_text(text: str, source: Path, actuator_text: str) -> BenchConfig:
    """Validate bench TOML text (e.g. stored in a session) with its actuator TOML text."""
    return _read_bench(ConfigReader.parse(text, str(source)), source, text, actuator_text)


def _read_bench(doc: ConfigReader, path: Path, text: str, actuator_text: str | None) -> BenchConfig:
    """Every table, then the physical bounds between them (labrig.bench.bounds)."""
    act_t = doc.table("actuator")
    act_file = act_t.string("file")
    actuator_path = (path.parent / act_file).resolve()
    act_t.done()
    if actuator_text is not None:
        actuator = read_actuator(ConfigReader.parse(actuator_text, f"{path} (actuator)"))
    elif not actuator_path.is_file():
        raise act_t.fail("file", act_file, f"no such actuator file ({actuator_path})")
    else:
        actuator = read_actuator(ConfigReader.open(actuator_path))

    daq_t = doc.table("daq")
    backend = daq_t.string("backend", choices=BACKENDS)
    grpc = daq_t.string("grpc", default=None)
    if grpc is not None and (backend != "nidaqmx" or ":" not in grpc):
        raise daq_t.fail("grpc", grpc, 'must be "host:port", and only with backend = "nidaqmx"')
    card = CARDS[daq_t.string("card", default=DEFAULT_CARD, choices=tuple(CARDS))]
    grpc_tls = _grpc_tls(daq_t, path, grpc, check_files=actuator_text is None)
    virtual_card = daq_t.boolean("virtual_card", default=False)
    if virtual_card and backend != "nidaqmx":
        raise daq_t.fail(
            "virtual_card", virtual_card, 'only with backend = "nidaqmx" (labrig sim-server)'
        )
    device = _device_name(daq_t)
    rate = daq_t.number("sample_rate_Hz", **bounds.sample_rate(card, len(AI_ROLES)))
    if rate != int(rate):
        raise daq_t.fail(
            "sample_rate_Hz",
            rate,
            "must be a whole number of samples per second (the card's sample clock is its "
            "timebase divided by a whole number: a fractional rate is never the one it runs at)",
        )
    block = daq_t.integer("block_size", **bounds.block_size(rate))
    buffer_s = daq_t.number(
        "input_buffer_s", default=2.0, **bounds.input_buffer(block, rate, len(AI_ROLES))
    )

    amp_t = doc.table("amplifier")
    spec = TrekSpec.preset(
        amp_t.string("model", choices=TREK_MODELS),
        output_noise_V_rms=amp_t.number("output_noise_V_rms", default=None, ge=0),
    )
    amplifier = TrekAmplifier(
        spec,
        hv_monitor_V_per_V=amp_t.number("hv_monitor_V_per_V", gt=0),
        current_monitor_A_per_V=amp_t.number("current_monitor_A_per_V", gt=0),
    )
    amp_t.done()

    lim_t = doc.table("limits")
    max_hv = lim_t.number(
        "max_hv_V", gt=0, le=spec.output_max_V, why=f"the TREK {spec.model}'s output range"
    )
    ao_max_V = max_hv / spec.gain_V_per_V
    if ao_max_V > min(spec.input_max_V, card.ao_max_V):
        raise lim_t.fail(
            "max_hv_V",
            max_hv,
            f"needs {ao_max_V:g} V at the amplifier input (max {spec.input_max_V:g} V; the "
            f"{card.product_type}'s AO gives ±{card.ao_max_V:g} V)",
        )
    max_slew = lim_t.number(
        "max_slew_V_per_s", gt=0, le=spec.slew_V_per_s, why=f"the TREK {spec.model}'s slew rate"
    )
    max_current = lim_t.number(
        "max_current_A",
        gt=0,
        le=spec.current_continuous_A,
        why=f"the TREK {spec.model}'s continuous output current: the guard allows this "
        "current for whole ramps and sine periods, longer than any peak rating",
    )
    max_field = lim_t.number(
        "max_field_V_per_m",
        default=None,
        **bounds.max_field(actuator, MAX_POLYMER_BREAKDOWN_V_PER_M),
    )
    v_max = bounds.effective_max_hv(actuator, max_hv, max_field)
    capacitance = lim_t.number("load_capacitance_F", **bounds.load_capacitance(actuator, v_max))
    limits = Limits(
        max_hv_V=max_hv,
        max_slew_V_per_s=max_slew,
        max_current_A=max_current,
        load_capacitance_F=capacitance,
        dc_ramp_V_per_s=lim_t.number(
            "dc_ramp_V_per_s", **bounds.dc_ramp(v_max, max_slew, max_current, capacitance)
        ),
        unipolar=lim_t.boolean("unipolar", default=True),
        max_field_V_per_m=max_field,
    )
    lim_t.done()

    ai_t = daq_t.table("ai")
    ai = tuple(_ai_channel(ai_t, role, device, card) for role in AI_ROLES)
    _check_ai_lines(ai_t, ai, card)
    ai_t.done()
    ao_t = daq_t.table("ao")
    drive_t = ao_t.table("drive")
    ao = (
        AoChannel(
            "drive",
            _channel(drive_t, device, card, "ao"),
            -ao_max_V if not limits.unipolar else 0.0,
            ao_max_V,
        ),
    )
    drive_t.done()
    ao_t.done()
    daq_t.done()
    daq = DaqConfig(device, rate, ai, ao, block, buffer_s)

    laser_t = doc.table("laser")
    laser = _build(
        laser_t,
        LaserAnalog,
        {
            "mm_per_V": laser_t.number(
                "mm_per_V",
                gt=0,
                why="the controller's analog scaling, displacement per volt: zero loses the "
                "displacement, a negative one inverts it",
            ),
            "offset_V": laser_t.number("offset_V", default=0.0),
            "out_of_range_V": laser_t.number("out_of_range_V", gt=0),
            "alarm_V": laser_t.number("alarm_V", gt=0),
        },
    )
    laser_noise = laser_t.number(
        "noise_m",
        default=None,
        ge=0,
        le=1e-3,
        why="rms noise of one analog sample; the LK-G400 repeats to about 2 µm",
    )
    serial = laser_t.string("serial_resource", default=None)
    serial_timeout = laser_t.number("serial_timeout_s", default=1.0, gt=0, le=60)
    serial_backend = laser_t.string("serial_backend", default="visa", choices=("visa", "sim"))
    laser_t.done()
    _check_laser_range(ai_t, ai[0], laser)

    doc_t = doc.table("doctor", required=False)
    defaults = DoctorSettings()
    doctor = DoctorSettings(
        frequency_Hz=doc_t.number(
            "frequency_Hz",
            default=defaults.frequency_Hz,
            gt=0,
            lt=min(rate / 4, spec.bandwidth_hz),
            why=f"a quarter of the sample rate, and within the TREK {spec.model}'s bandwidth",
        ),
        dc_V=doc_t.number("dc_V", default=defaults.dc_V, ge=0, le=limits.max_hv_V),
        ac_V=doc_t.number("ac_V", default=defaults.ac_V, gt=0, le=limits.max_hv_V),
        duration_s=doc_t.number("duration_s", default=defaults.duration_s, gt=0, le=60),
        tolerance=doc_t.number("tolerance", default=defaults.tolerance, gt=0, lt=1),
    )
    if limits.unipolar and doctor.ac_V > doctor.dc_V:
        raise doc_t.fail(
            "ac_V", doctor.ac_V, f"must be <= doctor.dc_V = {doctor.dc_V:g} V on a unipolar bench"
        )
    doc_t.done()

    mon_t = doc.table("monitor_check")
    # the check compares within one block, so the monitor's delay must be well inside one
    max_delay_s = block / rate / 4
    fraction = mon_t.number("hv_tolerance_fraction", **bounds.hv_tolerance_fraction())
    monitor = MonitorCheck(
        hv_tolerance_V=mon_t.number(
            "hv_tolerance_V", **bounds.hv_tolerance_V(fraction, doctor.dc_V + doctor.ac_V)
        ),
        hv_tolerance_fraction=fraction,
        delay_samples=round(mon_t.number("delay_s", ge=0, le=max_delay_s) * rate),
        current_limit_A=mon_t.number(
            "current_limit_A",
            **bounds.current_limit(spec.current_continuous_A, spec.model, max_current),
        ),
    )
    mon_t.done()
    _check_monitor_ranges(ai_t, ai, amplifier, limits, monitor)

    sim_t = doc.table("sim", required=False)
    paced = sim_t.boolean("paced", default=False)
    if backend == "sim" and not doc.has("sim"):
        raise ConfigError(f"{path}: table [sim] is missing (required with backend = 'sim')")
    plant = _plant_config(sim_t, amplifier, laser) if doc.has("sim") else None
    sim_t.done()
    server_t = doc.table("sim_server", required=False)
    sim_server_port = server_t.integer("port", default=SIM_SERVER_PORT, ge=0, le=65535)
    server_t.done()
    doc.done()

    return BenchConfig(
        source=path,
        text=text,
        backend=backend,
        grpc=grpc,
        card=card,
        daq=daq,
        amplifier=amplifier,
        laser=laser,
        laser_noise_m=laser_noise,
        serial_resource=serial,
        serial_timeout_s=serial_timeout,
        serial_backend=serial_backend,
        limits=limits,
        monitor_check=monitor,
        actuator=actuator,
        actuator_path=actuator_path,
        doctor=doctor,
        plant=plant,
        paced=paced,
        sim_server_port=sim_server_port,
        grpc_tls=grpc_tls,
        virtual_card=virtual_card,
    )


def _device_name(table: ConfigReader) -> str:
    """The card's name in NI MAX: not empty, and free of DAQmx's channel-syntax characters."""
    device = table.string("device")
    if not device or any(c in device for c in "/,: \t"):
        raise table.fail(
            "device",
            device,
            "must be the card's name in NI MAX, e.g. 'PXI1Slot2' (not empty; no '/', ',', ':' "
            "or spaces, which DAQmx reads as channel syntax)",
        )
    return device


def _grpc_tls(
    daq_t: ConfigReader, path: Path, grpc: str | None, check_files: bool
) -> GrpcTls | None:
    """[daq.grpc_tls]: root_cert (the server's CA), client_cert + client_key (mutual TLS),
    server_name (the name in the server certificate); paths relative to the file. A stored
    session's copy (`check_files` False) is not checked against this machine's files."""
    if not daq_t.has("grpc_tls"):
        return None
    t = daq_t.table("grpc_tls")
    if grpc is None:
        raise ConfigError(f'{path}: [daq.grpc_tls] needs daq.grpc = "host:port" (TLS to a server)')

    def pem(key: str, required: bool) -> Path | None:
        name = t.string(key) if required else t.string(key, default=None)
        if name is None:
            return None
        file = (path.parent / name).resolve()
        if check_files:
            try:
                head = file.read_bytes()[:4096]
            except OSError as exc:
                raise t.fail(key, name, f"cannot read {file} ({exc.strerror})") from None
            if b"-----BEGIN " not in head:
                raise t.fail(key, name, f"{file} is not a PEM file (-----BEGIN ... missing)")
        return file

    root, cert, key = pem("root_cert", True), pem("client_cert", False), pem("client_key", False)
    if (cert is None) != (key is None):
        missing = "client_key" if key is None else "client_cert"
        raise ConfigError(
            f"{path}: daq.grpc_tls.{missing} is missing (client_cert and client_key go together)"
        )
    server_name = t.string("server_name", default=None)
    t.done()
    assert root is not None
    return GrpcTls(root, cert, key, server_name)


def _channel(table: ConfigReader, device: str, card: CardSpec, kind: str) -> str:
    """One physical channel ("ai3" or "<device>/ai3") of the configured card."""
    text = table.string("channel")
    prefix, _, name = text.rpartition("/")
    if prefix and prefix.strip("/") != device:
        raise table.fail(
            "channel", text, f"names device {prefix.strip('/')!r}, but [daq] device = {device!r}"
        )
    pin = parse_pin(name, kind)
    if pin is None:
        other = "ao" if kind == "ai" else "ai"
        what = "analog input" if kind == "ai" else "analog output"
        hint = f"; {name!r} is an {other.upper()} pin" if parse_pin(name, other) is not None else ""
        raise table.fail("channel", text, f"must be one {what} pin like '{kind}0'{hint}")
    problem = (
        card.ai_pin_problem(pin, _terminal(table)) if kind == "ai" else card.ao_pin_problem(pin)
    )
    if problem:
        raise table.fail("channel", text, problem)
    return f"{device}/{kind}{pin}"


def _terminal(table: ConfigReader) -> str:
    return table.string("terminal", default="differential", choices=TERMINAL_CONFIGS)


def _ai_channel(table: ConfigReader, role: str, device: str, card: CardSpec) -> AiChannel:
    t = table.table(role)
    top = card.ai_max_V
    ch = AiChannel(
        name=role,
        physical=_channel(t, device, card, "ai"),
        min_V=t.number("min_V", default=-top, ge=-top, lt=top),
        max_V=t.number("max_V", default=top, gt=-top, le=top),
        terminal=_terminal(t),
    )
    if not ch.min_V < ch.max_V:
        raise t.fail("max_V", ch.max_V, f"must be > min_V = {ch.min_V:g}")
    t.done()
    return ch


def _check_ai_lines(table: ConfigReader, ai: tuple[AiChannel, ...], card: CardSpec) -> None:
    """Each role on its own AI lines (a differential channel also holds its negative line)."""
    taken: dict[int, str] = {}
    for ch in ai:
        pin = parse_pin(ch.physical.rpartition("/")[2], "ai")
        assert pin is not None  # _channel parsed it
        for line in card.ai_lines(pin, ch.terminal):
            if line in taken:
                raise ConfigError(
                    f"{table.source}: daq.ai.{ch.name}.channel = {ch.physical!r}: "
                    f"{_line_user(line, taken[line], ai, card)}; each input needs its own "
                    "channel"
                )
        for line in card.ai_lines(pin, ch.terminal):
            taken[line] = ch.name


def _line_user(line: int, role: str, ai: tuple[AiChannel, ...], card: CardSpec) -> str:
    """Who holds AI `line`: a role's own pin, or the negative line of its differential pair."""
    holder = next(c for c in ai if c.name == role)
    pin = parse_pin(holder.physical.rpartition("/")[2], "ai")
    if pin == line:
        return f"ai{line} is already the {role} input"
    return f"ai{line} is the negative line of the {role} input (differential ai{pin})"


def _check_laser_range(table: ConfigReader, laser_ch: AiChannel, laser: LaserAnalog) -> None:
    """The laser's AI range must reach the controller's out-of-range level."""
    level = laser.out_of_range_V
    if laser_ch.max_V < level or laser_ch.min_V > -level:
        key = "max_V" if laser_ch.max_V < level else "min_V"
        raise ConfigError(
            f"{table.source}: daq.ai.laser.{key} = {getattr(laser_ch, key)!r}: the range must "
            f"reach ±laser.out_of_range_V = ±{level:g} V (a target beyond the measuring range "
            "saturates there; a range that clips before it makes the saturated reading look "
            "like a valid displacement)"
        )


def _check_monitor_ranges(
    table: ConfigReader,
    ai: tuple[AiChannel, ...],
    amplifier: TrekAmplifier,
    limits: Limits,
    monitor: MonitorCheck,
) -> None:
    """The monitors' AI ranges must show what the checks compare: the HV and the current limit."""
    by_name = {c.name: c for c in ai}
    hv_ch, i_ch = by_name["hv_monitor"], by_name["current_monitor"]
    band_V = limits.max_hv_V * (1 + monitor.hv_tolerance_fraction) + monitor.hv_tolerance_V
    hv_need = band_V * amplifier.hv_monitor_V_per_V
    if hv_ch.max_V < hv_need or (not limits.unipolar and hv_ch.min_V > -hv_need):
        key = "max_V" if hv_ch.max_V < hv_need else "min_V"
        raise ConfigError(
            f"{table.source}: daq.ai.hv_monitor.{key} = {getattr(hv_ch, key)!r}: the range "
            f"must reach ±{hv_need:.4g} V, the monitor's reading at limits.max_hv_V plus the "
            f"tolerance band with amplifier.hv_monitor_V_per_V = {amplifier.hv_monitor_V_per_V:g}"
            " (a clipped monitor cannot show an overshoot)"
        )
    i_need = monitor.current_limit_A / amplifier.current_monitor_A_per_V
    if not (i_ch.max_V > i_need and i_ch.min_V < -i_need):
        key = "max_V" if not i_ch.max_V > i_need else "min_V"
        raise ConfigError(
            f"{table.source}: daq.ai.current_monitor.{key} = {getattr(i_ch, key)!r}: the range "
            f"must reach beyond ±{i_need:.4g} V, the monitor's reading at "
            f"monitor_check.current_limit_A = {monitor.current_limit_A:g} A with "
            f"amplifier.current_monitor_A_per_V = {amplifier.current_monitor_A_per_V:g} (a "
            "monitor that saturates below it never shows an overcurrent, in either direction)"
        )


def _build(table: ConfigReader, cls: type, kwargs: dict[str, Any]) -> Any:
    """Construct a driver object; its own consistency checks become one-line config errors."""
    try:
        return cls(**kwargs)
    except ValueError as exc:
        raise ConfigError(f"{table.source}: [{table.dotted('')[:-1]}] {exc}") from None


def _plant_config(table: ConfigReader, amplifier: TrekAmplifier, laser: LaserAnalog) -> PlantConfig:
    """[sim]: any scalar field of PlantConfig, typed by its default value."""
    kwargs: dict[str, Any] = {"amplifier": amplifier, "laser": laser}
    for f in dataclasses.fields(PlantConfig):
        if f.name in _PLANT_FROM_ELSEWHERE or not table.has(f.name):
            continue
        default = f.default
        if isinstance(default, bool):
            kwargs[f.name] = table.boolean(f.name)
        elif isinstance(default, int):
            kwargs[f.name] = table.integer(f.name, ge=0)
        elif isinstance(default, str):
            kwargs[f.name] = table.string(f.name)
        else:  # float, or float | None
            kwargs[f.name] = table.number(f.name)
    return _build(table, PlantConfig, kwargs)


def shipped_config(name: str) -> Path:
    """A file shipped with labrig (`labrig.configs`, the repository's `configs/` folder)."""
    try:
        return shipped_file(name)
    except FileNotFoundError as exc:
        raise ConfigError(str(exc)) from None
