"""`labrig doctor` on the virtual bench: all good, and each fault named with exit 1, at 0 V."""

from __future__ import annotations

import json

import pytest

import labrig.measure.doctor as doctor_module
from labrig.cli import main
from labrig.measure.doctor import run_doctor


@pytest.fixture
def opened(monkeypatch):
    """Keep every bench the doctor opens, to look at its DAQ afterwards."""
    benches = []
    real = doctor_module.open_bench

    def spy(*args, **kwargs):
        bench = real(*args, **kwargs)
        benches.append(bench)
        return bench

    monkeypatch.setattr(doctor_module, "open_bench", spy)
    return benches


def test_all_checks_pass_and_the_loop_matches_the_model(capsys, opened) -> None:
    assert main(["doctor", "--sim", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["ok"] is True
    names = [c["name"] for c in report["checks"]]
    names_before_off = ["daq", "output-zero", "current-zero", "laser", "hv-monitor", "loop"]
    assert names == [*names_before_off, "output-off", "dead-man", "serial"]
    dead_man = next(c for c in report["checks"] if c["name"] == "dead-man")
    assert dead_man["value"] == "none" and "no dead-man" in dead_man["message"]
    loop = next(c for c in report["checks"] if c["name"] == "loop")
    error_percent = float(loop["value"].split("(")[1].split("%")[0])
    assert abs(error_percent) < 5.0
    assert opened[0].daq.last_ao_V == 0.0


@pytest.mark.parametrize(
    ("fault", "failing"),
    [
        ("laser-alarm@0.6", "loop"),
        ("laser-out-of-range@0.0", "laser"),
        ("interlock-open@0.6", "hv-monitor"),
        ("overcurrent@0.6", "hv-monitor"),
        ("monitor-offset@0.0", "output-zero"),
        ("buffer-overrun@0.6", "stream"),
        ("output-underrun@0.6", "stream"),
        ("device-missing@0", "daq"),
        ("driver-missing@0", "daq"),
    ],
)
def test_each_fault_is_reported_by_the_failing_check(capsys, opened, fault, failing) -> None:
    assert main(["doctor", "--sim", "--json", "--fault", fault]) == 1
    report = json.loads(capsys.readouterr().out)
    assert report["ok"] is False
    bad = [c for c in report["checks"] if not c["ok"]]
    assert bad[0]["name"] == failing
    for bench in opened:
        assert bench.daq.last_ao_V == 0.0  # every bench the doctor opened ends at 0 V


def test_human_output_and_serial_probe(sim_config, capsys) -> None:
    assert main(["doctor", "--sim"]) == 0
    out = capsys.readouterr().out
    assert "ready; output at 0 V" in out and "loop" in out
    import dataclasses

    with_serial = dataclasses.replace(sim_config, serial_resource="ASRL9::INSTR")
    checks = run_doctor(with_serial, serial_probe=lambda cfg: "M0: +001.2345 mm")
    assert checks[-1].ok and checks[-1].value == "M0: +001.2345 mm"

    def broken(cfg):
        raise TimeoutError("LK-G3001 did not answer within 1 s")

    checks = run_doctor(with_serial, serial_probe=broken)
    assert not checks[-1].ok and "did not answer" in checks[-1].message


# -- the dead-man's trip test, on the nidaqmx backend against the virtual card -------------
#: The dead-man's timeout in these tests: long enough that a loaded machine's pauses between
#: the doctor's blocks never expire it before the trip test (0.3 s did, at load 8 on 2 cores).
TRIP_TIMEOUT_S = 1.0


def _grpc_doctor(sim_config, interlock_line):
    """Doctor on sim-grpc.toml with [safety] watchdog_line = port0/line0 (1 s), against a
    virtual card whose amplifier interlock is wired to `interlock_line` (None: unwired)."""
    import dataclasses

    from labrig.bench.config import load_bench, shipped_config
    from labrig.commands.sim_server import bench_source
    from labrig.drivers.sim.daqmx import VirtualDevice, serve

    device = VirtualDevice(sim_config.daq.device, bench_source(sim_config, interlock_line))
    config = load_bench(shipped_config("sim-grpc.toml"))
    daq = dataclasses.replace(
        config.daq, watchdog_line="port0/line0", watchdog_timeout_s=TRIP_TIMEOUT_S
    )
    with serve(device, "127.0.0.1", 0) as server:
        checks = run_doctor(dataclasses.replace(config, grpc=server.address, daq=daq))
    return {c.name: c for c in checks}, device


def test_the_trip_test_sees_the_hv_fall_when_the_dead_man_is_wired(sim_config) -> None:
    """Oracle: the plant's amplifier, whose interlock input the watchdog-guarded line
    drives: the doctor stops refreshing and the HV monitor falls within timeout + one block
    + the discharge; every other check passes and the output ends at 0 V."""
    checks, device = _grpc_doctor(sim_config, (0, 0))
    trip = checks["dead-man"]
    assert trip.ok, trip
    assert trip.value.startswith("tripped")
    fall_ms = float(trip.value.split(" ms after")[0].rsplit(" ", 1)[1])
    timeout_ms = TRIP_TIMEOUT_S * 1e3
    assert timeout_ms - 1 <= fall_ms <= timeout_ms + 100 + 5
    assert all(c.ok for c in checks.values()), [c for c in checks.values() if not c.ok]
    assert device.ao_pin_V[0] == 0.0 and device.task_names == []


def test_the_trip_test_fails_when_the_line_does_not_reach_the_interlock(sim_config) -> None:
    """The same bench with the amplifier's interlock unwired: the HV stays on after the
    timeout, and the doctor says so (exit path still at 0 V)."""
    checks, device = _grpc_doctor(sim_config, None)
    trip = checks["dead-man"]
    assert not trip.ok and "stayed on" in trip.message
    assert device.ao_pin_V[0] == 0.0
