"""The virtual NI gRPC Device Server, driven by NI's own nidaqmx client (no labrig backend).

What a DAQmx program sees must be what the PXIe-6361 shows: its channels and limits, the
continuous-buffer and regeneration semantics, and the error codes (hardware.md §1, §2.2).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import grpc
import nidaqmx
import numpy as np
import pytest
from nidaqmx._stubs import nidaqmx_pb2 as pb
from nidaqmx.constants import AcquisitionType, RegenerationMode, TerminalConfiguration
from nidaqmx.errors import DaqError, DaqReadError
from nidaqmx.stream_readers import AnalogMultiChannelReader
from nidaqmx.stream_writers import AnalogMultiChannelWriter

from labrig.drivers.sim import plant as plant_mod
from labrig.drivers.sim.daqmx import (
    PlantSource,
    RemoteBindRefused,
    VirtualDevice,
    encode_read_f64_response,
    is_loopback,
    serve,
)
from tests.drivers.conftest_grpc import DEVICE, LOOP_GAIN, VirtualCard, virtual_card

__all__ = ["virtual_card"]  # the fixture, imported for pytest

FS = 20_000.0


@pytest.fixture
def channel(virtual_card: VirtualCard):
    ch = grpc.insecure_channel(virtual_card.address)
    yield ch
    ch.close()


def _task(channel, name: str) -> nidaqmx.Task:
    return nidaqmx.Task(name, grpc_options=nidaqmx.GrpcSessionOptions(channel, name))


def _ai_ao(channel, *, ai_buffer: int = 20_000, regen: bool = False, n_ao: int = 4000):
    """An AI task (ai0:1) and an AO task (ao0) on the AI sample clock, not started."""
    ai, ao = _task(channel, "ai"), _task(channel, "ao")
    ai.ai_channels.add_ai_voltage_chan(
        f"{DEVICE}/ai0:1", terminal_config=TerminalConfiguration.DIFF, min_val=-10, max_val=10
    )
    ai.timing.cfg_samp_clk_timing(FS, sample_mode=AcquisitionType.CONTINUOUS, samps_per_chan=1000)
    ai.in_stream.input_buf_size = ai_buffer
    ao.ao_channels.add_ao_voltage_chan(f"{DEVICE}/ao0", min_val=0.0, max_val=5.0)
    ao.timing.cfg_samp_clk_timing(
        FS,
        source=f"/{DEVICE}/ai/SampleClock",
        sample_mode=AcquisitionType.CONTINUOUS,
        samps_per_chan=n_ao,
    )
    ao.out_stream.regen_mode = (
        RegenerationMode.ALLOW_REGENERATION if regen else RegenerationMode.DONT_ALLOW_REGENERATION
    )
    return ai, ao


# -- the card as the client sees it ---------------------------------------------------------
def test_device_presents_a_pxie_6361(channel) -> None:
    options = nidaqmx.GrpcSessionOptions(channel, "")
    system = nidaqmx.system.System.remote(options)
    assert system.driver_version.major_version >= 20
    assert DEVICE in system.devices.device_names
    dev = nidaqmx.system.Device(DEVICE, grpc_options=options)
    assert dev.product_type == "PXIe-6361"
    assert len(dev.ai_physical_chans) == 16 and len(dev.ao_physical_chans) == 2
    assert dev.ai_max_multi_chan_rate == 1e6 and dev.ai_max_single_chan_rate == 2e6
    assert max(dev.ao_voltage_rngs) == 10.0
    assert f"/{DEVICE}/ai/SampleClock" in dev.terminals
    assert f"/{DEVICE}/ai/StartTrigger" in dev.terminals


def test_task_read_returns_the_loopback_of_the_written_ao(channel) -> None:
    ai, ao = _ai_ao(channel)
    with ai, ao:
        ramp = np.linspace(0.0, 4.0, 2000)
        AnalogMultiChannelWriter(ao.out_stream).write_many_sample(ramp[None, :])
        ao.start()
        ai.start()
        data = np.empty((2, 1500))
        n = AnalogMultiChannelReader(ai.in_stream).read_many_sample(data, 1500, timeout=5)
        assert n == 1500
        np.testing.assert_allclose(data[0], LOOP_GAIN * ramp[:1500], atol=1e-12)
        np.testing.assert_allclose(data[1], LOOP_GAIN * ramp[:1500] + 1e-3, atol=1e-12)
        assert ai.in_stream.total_samp_per_chan_acquired >= 1500
        assert ai.channel_names == [f"{DEVICE}/ai0", f"{DEVICE}/ai1"]


def test_regeneration_repeats_the_buffer(channel) -> None:
    ai, ao = _ai_ao(channel, regen=True, n_ao=400)
    with ai, ao:
        wave = np.arange(400) / 100.0
        AnalogMultiChannelWriter(ao.out_stream).write_many_sample(wave[None, :])
        ao.start()
        ai.start()
        data = np.empty((2, 1200))
        AnalogMultiChannelReader(ai.in_stream).read_many_sample(data, 1200, timeout=5)
        np.testing.assert_allclose(data[0], LOOP_GAIN * np.tile(wave, 3), atol=1e-12)


def test_non_regeneration_underflows_with_200290(channel) -> None:
    ai, ao = _ai_ao(channel)
    with ai, ao:
        AnalogMultiChannelWriter(ao.out_stream).write_many_sample(np.ones((1, 500)))
        ao.start()
        ai.start()
        data = np.empty((2, 1000))
        AnalogMultiChannelReader(ai.in_stream).read_many_sample(data, 1000, timeout=5)
        # the AI went on; the AO stopped at its last sample and holds it
        np.testing.assert_allclose(data[0, 500:], LOOP_GAIN * 1.0)
        with pytest.raises(DaqError) as err:
            ao.is_task_done()
        assert err.value.error_code == -200290
        with pytest.raises(DaqError) as err:
            AnalogMultiChannelWriter(ao.out_stream).write_many_sample(np.ones((1, 10)))
        assert err.value.error_code == -200290


def test_slow_reader_overflows_with_200279(channel) -> None:
    ai, ao = _ai_ao(channel, ai_buffer=1000)
    with ai, ao:
        AnalogMultiChannelWriter(ao.out_stream).write_many_sample(np.ones((1, 4000)))
        ao.start()
        ai.start()
        time.sleep(0.1)  # 2000 samples at 20 kS/s into a 1000-sample buffer
        with pytest.raises(DaqReadError) as err:
            AnalogMultiChannelReader(ai.in_stream).read_many_sample(np.empty((2, 100)), 100)
        assert err.value.error_code == -200279
        assert "not able to keep up" in str(err.value)


def test_read_timeout_gives_200284_and_the_samples_so_far(channel) -> None:
    ai, ao = _ai_ao(channel)
    with ai, ao:
        AnalogMultiChannelWriter(ao.out_stream).write_many_sample(np.ones((1, 4000)))
        ao.start()
        ai.start()
        with pytest.raises(DaqReadError) as err:
            AnalogMultiChannelReader(ai.in_stream).read_many_sample(
                np.empty((2, 100_000)), 100_000, timeout=0.05
            )
        assert err.value.error_code == -200284
        assert 0 < err.value.samps_per_chan_read < 100_000


def test_wrong_device_and_channel_names(virtual_card: VirtualCard, channel) -> None:
    with _task(channel, "t1") as t:
        with pytest.raises(DaqError) as err:
            t.ai_channels.add_ai_voltage_chan("Dev1/ai0")
        assert err.value.error_code == -200220
        with pytest.raises(DaqError) as err:
            t.ai_channels.add_ai_voltage_chan(f"{DEVICE}/ai16")
        assert err.value.error_code == -200170  # what DAQmx says for a channel name
        with pytest.raises(DaqError) as err:  # ai8 is ai0's negative input when differential
            t.ai_channels.add_ai_voltage_chan(
                f"{DEVICE}/ai8", terminal_config=TerminalConfiguration.DIFF
            )
        assert err.value.error_code == -200077
    virtual_card.device.remove()
    with _task(channel, "t2") as t, pytest.raises(DaqError) as err:
        t.ai_channels.add_ai_voltage_chan(f"{DEVICE}/ai0")
    assert err.value.error_code == -201003


def test_second_task_on_a_reserved_channel_gets_50103(channel) -> None:
    ai, ao = _ai_ao(channel)
    with ai, ao, _task(channel, "ondemand") as other:
        AnalogMultiChannelWriter(ao.out_stream).write_many_sample(np.ones((1, 4000)))
        ao.start()
        other.ao_channels.add_ao_voltage_chan(f"{DEVICE}/ao0", min_val=0.0, max_val=5.0)
        with pytest.raises(DaqError) as err:
            other.write(0.0)
        assert err.value.error_code == -50103
        ao.stop()  # released: the on-demand write now goes through
        other.write(0.0)


def test_ai_rate_above_the_aggregate_limit_is_refused(channel) -> None:
    with _task(channel, "fast") as t:
        t.ai_channels.add_ai_voltage_chan(f"{DEVICE}/ai0:3")
        t.timing.cfg_samp_clk_timing(300_000.0, sample_mode=AcquisitionType.CONTINUOUS)
        with pytest.raises(DaqError) as err:
            t.start()  # 4 × 300 kS/s > 1 MS/s aggregate
        assert err.value.error_code == -200077
        t.timing.cfg_samp_clk_timing(250_000.0, sample_mode=AcquisitionType.CONTINUOUS)
        t.start()
        t.stop()


def test_unknown_task_and_duplicate_session_semantics(channel) -> None:
    with _task(channel, "same") as a:
        b = _task(channel, "same")  # AUTO attaches to the existing session, as NI's server
        assert b.name == a.name == "same"


def test_hand_encoded_read_response_matches_protobuf() -> None:
    data = np.array([1.5, -2.25, 1e-300, 3.0])
    for status, n in ((0, 2), (-200284, 1), (0, 0)):
        raw = encode_read_f64_response(status, data if n else data[:0], n)
        msg = pb.ReadAnalogF64Response.FromString(raw)
        assert msg.status == status and msg.samps_per_chan_read == n
        assert list(msg.read_array) == (list(data) if n else [])


# -- the real plant behind the server -------------------------------------------------------
def test_the_virtual_bench_plant_through_the_server() -> None:
    from labrig.models import load_actuator

    params, cfg = load_actuator(), plant_mod.PlantConfig()
    source = PlantSource(
        lambda rate: plant_mod.Plant(cfg, params, rate),
        {"ai0": "laser", "ai1": "hv_monitor", "ai2": "current_monitor"},
    )
    device = VirtualDevice(DEVICE, source, noise_V=0.0)
    with serve(device, port=0) as server, grpc.insecure_channel(server.address) as ch:
        ai, ao = _task(ch, "ai"), _task(ch, "ao")
        with ai, ao:
            ai.ai_channels.add_ai_voltage_chan(f"{DEVICE}/ai0:2", min_val=-10, max_val=10)
            ai.timing.cfg_samp_clk_timing(FS, sample_mode=AcquisitionType.CONTINUOUS)
            ao.ao_channels.add_ao_voltage_chan(f"{DEVICE}/ao0", min_val=0.0, max_val=5.0)
            ao.timing.cfg_samp_clk_timing(
                FS, source=f"/{DEVICE}/ai/SampleClock", sample_mode=AcquisitionType.CONTINUOUS
            )
            AnalogMultiChannelWriter(ao.out_stream).write_many_sample(np.full((1, 4000), 1.0))
            ao.start()
            ai.start()
            data = np.empty((3, 2000))
            AnalogMultiChannelReader(ai.in_stream).read_many_sample(data, 2000, timeout=5)
    assert source.plant is not None and source.plant.samples_processed >= 2000
    gain = cfg.amplifier.spec.gain_V_per_V
    hv_V = data[1, -200:].mean() * 2000.0  # monitor: 1 V per 2 kV (hardware.md §3 [R])
    assert hv_V == pytest.approx(1.0 * gain, rel=0.05)  # 1 V AO × 2000 V/V, settled
    assert np.all(np.isfinite(data))


# -- binding and the command line -----------------------------------------------------------
def test_non_loopback_bind_is_refused_without_the_flag_and_without_tls() -> None:
    assert is_loopback("127.0.0.1") and is_loopback("::1") and is_loopback("localhost")
    assert not is_loopback("0.0.0.0") and not is_loopback("192.168.1.20")
    with pytest.raises(RemoteBindRefused, match="allow-remote"):
        serve(VirtualDevice(DEVICE), "0.0.0.0", 0)
    with pytest.raises(RemoteBindRefused, match="TLS"):
        serve(VirtualDevice(DEVICE), "0.0.0.0", 0, allow_remote=True)


def _cli(*args: str) -> subprocess.Popen:
    root = Path(__file__).resolve().parents[2]
    env = dict(os.environ, PYTHONPATH=str(root))
    return subprocess.Popen(
        [sys.executable, "-m", "labrig.commands.sim_server", *args],
        cwd=root,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def test_cli_default_port_is_the_servers_and_not_nis() -> None:
    """Guards the virtual bench's port against NI's gRPC Device Server's (31763, NI's
    default): a sim file on NI's port reaches a real card when NI's server runs there."""
    from labrig.bench.config import NI_GRPC_PORT, SIM_SERVER_PORT, load_bench, shipped_config
    from labrig.drivers.sim.daqmx import DEFAULT_PORT

    assert SIM_SERVER_PORT == DEFAULT_PORT != NI_GRPC_PORT == 31763
    assert load_bench(shipped_config("sim.toml")).sim_server_port == DEFAULT_PORT
    grpc = load_bench(shipped_config("sim-grpc.toml")).grpc
    assert grpc is not None and grpc.endswith(f":{DEFAULT_PORT}")


def test_cli_refuses_a_non_loopback_bind() -> None:
    proc = _cli("--host", "0.0.0.0", "--port", "0")
    _out, err = proc.communicate(timeout=180)  # a loaded CI machine starts Python slowly
    assert proc.returncode == 2
    assert err.count("\n") == 1 and "--allow-remote" in err


def test_cli_serves_the_configured_device_and_stops_on_sigterm(tmp_path: Path) -> None:
    from labrig.bench.config import shipped_config

    shipped = shipped_config("sim.toml")
    (tmp_path / "actuators").mkdir()
    (tmp_path / "actuators" / "li2021.toml").write_text(
        (shipped.parent / "actuators" / "li2021.toml").read_text()
    )
    cfg = tmp_path / "sim.toml"
    text = shipped.read_text().replace('device = "PXI1Slot2"', 'device = "SimSlot3"')
    cfg.write_text(text + "\n[sim_server]\nport = 0\n")
    proc = _cli("--config", str(cfg))
    try:
        line = proc.stdout.readline()
        assert "'SimSlot3'" in line, line
        address = line.split(" on ")[1].split(" ")[0]
        announced = proc.stdout.readline()  # NI's server prints this line too
        assert announced.strip() == f"Server listening on port {address.rsplit(':', 1)[1]}"
        with grpc.insecure_channel(address) as ch:
            dev = nidaqmx.system.Device("SimSlot3", grpc_options=nidaqmx.GrpcSessionOptions(ch, ""))
            assert dev.product_type == "PXIe-6361"
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=60) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
