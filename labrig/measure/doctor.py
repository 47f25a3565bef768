"""`labrig doctor`: is every instrument answering, and is the loop drive → laser closed?

Run before any high voltage: it opens the bench, checks the DAQ, the output at 0 V through
the HV and current monitors, the laser reading and (when configured) the serial link, then a
short low-voltage sine whose lock-in displacement is compared with what the model predicts
for the *measured* HV drive. It ends through the shutdown path like a run (a signal asks
for a ramp; labrig/measure/shutdown.py), and its last streaming check, `output-off`, says
how the output reached 0 V.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass

import numpy as np

from labrig.bench.config import BenchConfig
from labrig.bench.instruments import Bench, open_bench
from labrig.bench.safety import GuardViolation, MonitorMismatch, StopControl, driving, exit_guard
from labrig.drivers.daq import DaqFault, DaqStateError
from labrig.drivers.nidaq import DeviceIdentity
from labrig.measure.acquisition import Acquisition, Block
from labrig.measure.drive import DriveGenerator
from labrig.measure.lockin import analyse
from labrig.measure.shutdown import shut_down
from labrig.models import ConfigError
from labrig.models.linear_response import displacement_per_volt

ZERO_S = 0.2
SETTLE_S = 0.3


@dataclass(frozen=True)
class Check:
    name: str
    ok: bool
    value: str
    limit: str
    message: str = ""

    def as_dict(self) -> dict[str, object]:
        return asdict(self)


def run_doctor(
    config: BenchConfig,
    faults: Sequence[tuple[str, float]] = (),
    serial_probe: Callable[[BenchConfig], str] | None = None,
) -> list[Check]:
    """All checks, in order; a failing check stops the ones that depend on it."""
    checks: list[Check] = []
    try:
        bench = open_bench(config, faults=faults)
    except DaqFault as exc:
        return [Check("daq", False, "", "device and channels present", str(exc))]
    doc = config.doctor
    try:  # the loop check's drive must be within the bench's limits before anything runs
        bench.guard.check_setpoint(doc.dc_V, doc.ac_V, doc.frequency_Hz)
    except GuardViolation as exc:
        bench.close()
        raise ConfigError(
            f"{config.source}: [doctor] loop check refused by the guard: {exc}"
        ) from None
    daq = config.daq
    checks.append(
        Check(
            "daq",
            True,
            f"{daq.device}: {len(daq.ai)} AI, {len(daq.ao)} AO at {daq.sample_rate_Hz:g} S/s",
            "device and channels present",
        )
    )
    if bench.identity is not None:
        checks.append(_card_check(config, bench.identity))
    try:
        with exit_guard(bench.safe_state):
            checks += _streaming_checks(bench)
    finally:
        bench.close()
    checks.append(_serial_check(config, serial_probe))
    return checks


def _card_check(config: BenchConfig, identity: DeviceIdentity) -> Check:
    """What the card is, against what the file says: a bench file (no `virtual_card`) that
    reaches labrig's virtual card or a simulated device measures no hardware: said so, and
    the bench is not ready. (A `virtual_card` file reached only the virtual card: open_bench
    refused anything else.)"""
    expected = config.card.product_type
    value = identity.describe()
    if identity.product_type != expected:
        return Check("card", False, value, expected, f"the file says [daq] card = {expected!r}")
    if not config.virtual_card and identity.is_simulated:
        return Check(
            "card",
            False,
            value,
            "hardware (a bench file)",
            f"{identity.describe()} answers, not hardware: this bench file would measure no "
            "actuator; point [daq] grpc at the bench's server, or set [daq] virtual_card = true "
            "in a file meant for the virtual card",
        )
    limit = "labrig's virtual card" if config.virtual_card else "hardware (a bench file)"
    return Check("card", True, value, limit)


class _Interrupted(Exception):
    """Internal: a stop was requested (a signal) while the doctor was streaming."""


def _streaming_checks(bench: Bench) -> list[Check]:
    """The checks that stream, then the shutdown path's ending as the `output-off` check.

    The doctor drives the output like a run: a signal asks it to stop (a ramp), and an
    overcurrent in the loop check drops the output at once."""
    cfg = bench.config
    fs, n = bench.sample_rate_Hz, bench.block_size
    drive = DriveGenerator(fs, cfg.limits.dc_ramp_V_per_s)
    acq = Acquisition(bench, drive)
    control = StopControl(bench.safe_state)
    checks: list[Check] = []
    drop: str | None = None

    def read() -> Block:
        block = acq.read()
        if control.reason is not None:
            raise _Interrupted(control.reason)
        return block

    with driving(control):
        try:
            acq.start()
            checks += _zero_checks(
                bench, [read() for _ in range(max(1, math.ceil(ZERO_S * fs / n)))]
            )
            if all(c.ok for c in checks):
                loop, drop = _loop_check(bench, drive, read)
                checks += loop
        except _Interrupted as exc:
            checks.append(Check("interrupted", False, "", "runs to the end", str(exc)))
        except (DaqFault, DaqStateError) as exc:
            checks.append(Check("stream", False, "", "continuous acquisition", str(exc)))
        finally:
            down = shut_down(
                bench,
                acq,
                drop="emergency stop" if control.emergency else drop,
                emergency=lambda: control.emergency,
            )
    ending = down.ending
    checks.append(
        Check(
            "output-off",
            ending.how == "ramped",
            f"{ending.how} ({ending.via}) from {ending.from_hv_V:.0f} V",
            "ramped to 0 V",
            down.problem or "",
        )
    )
    return checks


def _zero_checks(bench: Bench, zero: list[Block]) -> list[Check]:
    cfg = bench.config
    checks: list[Check] = []
    hv = np.concatenate([b.hv_V for b in zero])
    tol = cfg.monitor_check.hv_tolerance_V
    checks.append(
        Check(
            "output-zero",
            bool(abs(hv.mean()) <= tol),
            f"{hv.mean():.1f} V",
            f"|HV| <= {tol:g} V",
            "HV monitor at 0 V command",
        )
    )
    current = np.concatenate([b.current_A for b in zero])
    i_lim = 0.1 * cfg.monitor_check.current_limit_A
    checks.append(
        Check(
            "current-zero",
            bool(abs(current.mean()) <= i_lim),
            f"{current.mean() * 1e3:.3f} mA",
            f"<= {i_lim * 1e3:g} mA",
        )
    )
    valid = np.concatenate([b.laser_valid for b in zero])
    disp = np.concatenate([b.displacement_m for b in zero])
    laser_ok = bool(valid.all())
    checks.append(
        Check(
            "laser",
            laser_ok,
            f"{np.nanmean(disp) * 1e3:.3f} mm" if valid.any() else "no valid reading",
            "every sample valid and in range",
            ""
            if laser_ok
            else f"{(~valid).sum()} of {valid.size} samples in alarm or out of range",
        )
    )
    return checks


def _loop_check(
    bench: Bench, drive: DriveGenerator, read: Callable[[], Block]
) -> tuple[list[Check], str | None]:
    """The low-voltage sine against the model; also the drop the shutdown must make (an
    overcurrent: at once, no ramp)."""
    cfg, doc = bench.config, bench.config.doctor
    fs = bench.sample_rate_Hz
    drive.set(doc.dc_V, doc.ac_V, doc.frequency_Hz)
    settled_at: int | None = None
    kept: list[Block] = []
    try:
        while sum(len(b.drive_V) for b in kept) < doc.duration_s * fs:
            block = read()
            cfg.monitor_check.check(block.drive_V, block.hv_V, block.current_A)
            if not block.laser_valid.all():
                return [
                    Check(
                        "loop",
                        False,
                        "laser invalid",
                        "valid readings",
                        "the laser reading became invalid during the loop check",
                    )
                ], None
            if settled_at is None and drive.settled:
                settled_at = drive.samples + round(SETTLE_S * fs)
            if settled_at is not None and block.start_index >= settled_at:
                kept.append(block)
            if block.start_index > 100 * fs:
                raise RuntimeError("loop check did not settle")  # a bug, not a bench fault
    except MonitorMismatch as exc:
        drop = "overcurrent" if exc.overcurrent else None
        return [Check("hv-monitor", False, "mismatch", "monitor follows command", str(exc))], drop
    except GuardViolation as exc:
        return [Check("hv-monitor", False, "refused", "monitor follows command", str(exc))], None
    start = kept[0].start_index
    disp = analyse(np.concatenate([b.displacement_m for b in kept]), fs, doc.frequency_Hz, start)
    hv = analyse(np.concatenate([b.hv_V for b in kept]), fs, doc.frequency_Hz, start)
    predicted = abs(displacement_per_volt(bench.model, doc.dc_V, doc.frequency_Hz)) * hv.amplitude
    error = disp.amplitude / predicted - 1.0
    return [
        Check(
            "hv-monitor",
            True,
            f"{hv.amplitude:.1f} V at {doc.frequency_Hz:g} Hz",
            f"commanded {doc.ac_V:g} V",
        ),
        Check(
            "loop",
            bool(abs(error) <= doc.tolerance),
            f"{disp.amplitude * 1e6:.3f} µm ({error * 100:+.1f} %)",
            f"model {predicted * 1e6:.3f} µm ± {doc.tolerance * 100:g} %",
            f"{doc.dc_V:g} V DC + {doc.ac_V:g} V AC at {doc.frequency_Hz:g} Hz",
        ),
    ], None


def _serial_check(config: BenchConfig, probe: Callable[[BenchConfig], str] | None) -> Check:
    if config.serial_resource is None:
        return Check("serial", True, "not configured", "answers when configured")
    probe = probe or _probe_keyence
    try:
        reply = probe(config)
    except Exception as exc:  # any failure of the link is the check's result
        return Check("serial", False, "", f"{config.serial_resource} answers", str(exc))
    return Check("serial", True, reply, f"{config.serial_resource} answers")


def _probe_keyence(config: BenchConfig) -> str:
    from labrig.drivers.keyence import Lkg3001

    assert config.serial_resource is not None
    opener = Lkg3001.open_simulated if config.serial_backend == "sim" else Lkg3001.open
    with opener(config.serial_resource, timeout_s=config.serial_timeout_s) as laser:
        out1, out2 = laser.measure()
    return f"OUT1 {_reading(out1)}, OUT2 {_reading(out2)}"


def _reading(r: object) -> str:
    value = getattr(r, "value_mm", None)
    return f"{value:+.4f} mm" if value is not None else str(getattr(r, "status", r))
