"""Opening a bench through nidaqmx: the card is identified before anything is written, and a
virtual-bench file (`[daq] virtual_card = true`) refuses every server but labrig's own.

The stand-ins for NI's server are the virtual server made to answer as NI's would: a real
card reports `is_simulated` false and its own serial; a simulated device of NI MAX reports
`is_simulated` true and serial 0 (the identity only labrig's virtual card gives is
`is_simulated` with `VIRTUAL_CARD_SERIAL`, drivers/cards.py).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator
from pathlib import Path

import pytest

from labrig import cli
from labrig.bench.config import BenchConfig, load_bench, shipped_config
from labrig.bench.instruments import open_bench
from labrig.commands.sim_server import bench_source
from labrig.drivers.cards import VIRTUAL_CARD_SERIAL
from labrig.drivers.sim.daqmx import VirtualDevice, serve
from labrig.drivers.sim.daqmx import properties as virtual_properties
from labrig.drivers.sim.daqmx.card import CardSpec
from labrig.drivers.sim.daqmx.property_model import const
from labrig.measure.doctor import run_doctor
from labrig.models import ConfigError

CONFIGS = Path(__file__).parents[3] / "configs"
#: (is_simulated, serial): what NI's server reports for a real PXIe-6361, and for a
#: simulated one made in NI MAX
LIKE_NI = {"a real card": (False, 0x01F2A3B4), "NI's simulated device": (True, 0)}


@dataclasses.dataclass
class Server:
    device: VirtualDevice
    address: str


def _serve(sim_config: BenchConfig, serial: int) -> tuple[VirtualDevice, object]:
    device = VirtualDevice(
        sim_config.daq.device, bench_source(sim_config), spec=CardSpec(serial_number=serial)
    )
    return device, serve(device, "127.0.0.1", 0)


@pytest.fixture(params=sorted(LIKE_NI))
def like_ni(request, monkeypatch, sim_config) -> Iterator[Server]:
    simulated, serial = LIKE_NI[request.param]
    monkeypatch.setitem(virtual_properties.TABLE, ("Device", "is_simulated"), const(simulated))
    device, server = _serve(sim_config, serial)
    try:
        yield Server(device, server.address)
    finally:
        server.stop(0)


@pytest.fixture
def labrigs(sim_config) -> Iterator[Server]:
    device, server = _serve(sim_config, VIRTUAL_CARD_SERIAL)
    try:
        yield Server(device, server.address)
    finally:
        server.stop(0)


def _grpc_config(address: str) -> BenchConfig:
    return dataclasses.replace(load_bench(shipped_config("sim-grpc.toml")), grpc=address)


def test_the_shipped_grpc_file_is_for_the_virtual_card_only() -> None:
    assert _grpc_config("127.0.0.1:1").virtual_card


def test_a_virtual_card_file_is_refused_by_a_server_answering_like_nis(like_ni) -> None:
    """Guards the README's recipe against a foreign server on the port: before, the doctor
    drove 300 V into it. Now nothing reaches the card: no task, no AO write."""
    with pytest.raises(ConfigError, match="not labrig's virtual card: refused before any write"):
        open_bench(_grpc_config(like_ni.address))
    assert like_ni.device._tasks == {}  # not even a task was made
    assert not like_ni.device.ao_pin_V.any()


def test_the_refusal_is_one_line_and_exit_2_from_the_command_line(like_ni, tmp_path, capsys):
    (tmp_path / "actuators").mkdir()
    (tmp_path / "actuators" / "li2021.toml").write_text(
        (CONFIGS / "actuators" / "li2021.toml").read_text()
    )
    text = (CONFIGS / "sim-grpc.toml").read_text()
    assert 'grpc = "127.0.0.1:31770"' in text
    path = tmp_path / "sim-grpc.toml"
    path.write_text(text.replace("127.0.0.1:31770", like_ni.address))
    assert cli.main(["doctor", "--config", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "virtual_card = true" in err and str(path) in err
    assert like_ni.device._tasks == {} and not like_ni.device.ao_pin_V.any()


def test_labrigs_virtual_card_is_identified_and_opens(labrigs) -> None:
    bench = open_bench(_grpc_config(labrigs.address))
    try:
        assert bench.identity is not None and bench.identity.labrig_virtual
        assert "labrig's virtual card" in bench.identity.describe()
    finally:
        bench.close()


def test_a_bench_file_that_reaches_the_virtual_card_is_told_by_the_doctor(labrigs) -> None:
    """A file for hardware (no virtual_card) talking to labrig's virtual card would measure
    the virtual plant: the doctor's `card` check says so and the bench is not ready."""
    config = dataclasses.replace(_grpc_config(labrigs.address), virtual_card=False)
    checks = {c.name: c for c in run_doctor(config)}
    card = checks["card"]
    assert not card.ok and "labrig's virtual card" in card.value
    assert "not hardware" in card.message
    virtual = {c.name: c for c in run_doctor(_grpc_config(labrigs.address))}["card"]
    assert virtual.ok and virtual.limit == "labrig's virtual card"
