"""Who may reach the virtual card: one server per port, loopback in the clear, TLS otherwise.

Certificates are made for each test run (tests/drivers/tls_certs.py). The client side is
NI's own (nidaqmx over a gRPC channel) and labrig's NidaqDaq with `GrpcTls`.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
from pathlib import Path

import grpc
import nidaqmx
import nidaqmx.errors
import nidaqmx.system
import numpy as np
import pytest

from labrig.drivers.nidaq import GrpcTls, NidaqDaq, grpc_channel
from labrig.drivers.sim.daqmx import PortInUse, RemoteBindRefused, ServerTls, VirtualDevice, serve
from labrig.drivers.sim.daqmx.limits import (
    MAX_NAME_CHARS,
    MAX_READ_VALUES,
    MAX_REQUEST_BYTES,
    TRANSPORT_MAX_BYTES,
)
from tests.drivers.conftest_grpc import DEVICE, bench_config
from tests.drivers.tls_certs import Pki, make_pki

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def pki(tmp_path_factory: pytest.TempPathFactory) -> Pki:
    return make_pki(tmp_path_factory.mktemp("pki"))


def _device_names(channel: grpc.Channel) -> list[str]:
    system = nidaqmx.system.System.remote(nidaqmx.GrpcSessionOptions(channel, ""))
    return list(system.devices.device_names)


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run(
        [sys.executable, "-m", "labrig.commands.sim_server", *args],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=180,  # a loaded CI machine starts Python slowly
    )


# -- one server per port ---------------------------------------------------------------------
def test_a_second_server_on_the_same_port_is_refused() -> None:
    with serve(VirtualDevice(DEVICE), port=0) as first:
        with pytest.raises(PortInUse, match="in use"):
            serve(VirtualDevice(DEVICE), port=first.port)
        # the first server still answers every connection
        with grpc.insecure_channel(first.address) as ch:
            assert _device_names(ch) == [DEVICE]


def test_a_port_bound_by_anything_else_is_refused() -> None:
    with socket.socket() as sock:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEPORT, 1)  # as gRPC servers do
        sock.bind(("127.0.0.1", 0))
        sock.listen()
        with pytest.raises(PortInUse):
            serve(VirtualDevice(DEVICE), port=sock.getsockname()[1])


def test_cli_on_a_port_in_use_exits_2_with_one_line() -> None:
    with serve(VirtualDevice(DEVICE), port=0) as first:
        proc = _cli("--port", str(first.port))
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "in use" in proc.stderr, proc.stderr
    assert proc.stdout == ""


# -- remote binds need TLS -------------------------------------------------------------------
def test_allow_remote_without_tls_is_refused() -> None:
    with pytest.raises(RemoteBindRefused, match="TLS"):
        serve(VirtualDevice(DEVICE), "0.0.0.0", 0, allow_remote=True)
    proc = _cli("--host", "0.0.0.0", "--port", "0", "--allow-remote")
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "--tls-cert" in proc.stderr, proc.stderr


def test_cli_tls_cert_without_key_is_one_line(pki: Pki) -> None:
    proc = _cli("--port", "0", "--tls-cert", str(pki.server_cert))
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "--tls-key" in proc.stderr, proc.stderr


def test_remote_bind_with_tls_serves_clients_that_trust_its_ca(pki: Pki) -> None:
    tls = ServerTls.from_files(pki.server_cert, pki.server_key)
    with serve(VirtualDevice(DEVICE), "0.0.0.0", 0, allow_remote=True, tls=tls) as server:
        good = grpc_channel(f"localhost:{server.port}", GrpcTls(pki.ca))
        with good:
            assert _device_names(good) == [DEVICE]
        wrong = grpc_channel(f"localhost:{server.port}", GrpcTls(pki.other_ca))
        with wrong, pytest.raises(nidaqmx.errors.RpcError) as err:
            _ = nidaqmx.system.Device(
                DEVICE, grpc_options=nidaqmx.GrpcSessionOptions(wrong, "")
            ).product_type
        assert err.value.rpc_code == grpc.StatusCode.UNAVAILABLE
        plain = grpc.insecure_channel(f"localhost:{server.port}")
        with plain, pytest.raises(nidaqmx.errors.RpcError):
            _ = nidaqmx.system.Device(
                DEVICE, grpc_options=nidaqmx.GrpcSessionOptions(plain, "")
            ).product_type


def test_mutual_tls_refuses_clients_without_a_certificate(pki: Pki) -> None:
    tls = ServerTls.from_files(pki.server_cert, pki.server_key, client_ca=pki.ca)
    with serve(VirtualDevice(DEVICE), port=0, tls=tls) as server:
        address = f"localhost:{server.port}"
        no_cert = grpc_channel(address, GrpcTls(pki.ca))
        with no_cert, pytest.raises(nidaqmx.errors.RpcError):
            _ = nidaqmx.system.Device(
                DEVICE, grpc_options=nidaqmx.GrpcSessionOptions(no_cert, "")
            ).product_type
        with_cert = grpc_channel(address, GrpcTls(pki.ca, pki.client_cert, pki.client_key))
        with with_cert:
            assert _device_names(with_cert) == [DEVICE]


def test_nidaq_backend_runs_over_tls(pki: Pki) -> None:
    """labrig's production backend, configured as [daq.grpc_tls] would, streams over TLS."""
    import numpy as np

    tls = ServerTls.from_files(pki.server_cert, pki.server_key)
    with serve(VirtualDevice(DEVICE, noise_V=0.0), port=0, tls=tls) as server:
        daq = NidaqDaq(f"localhost:{server.port}", tls=GrpcTls(pki.ca))
        try:
            cfg = bench_config(block=200)
            daq.configure(cfg)
            daq.write(np.zeros((1, 4 * cfg.block_size)))
            daq.start()
            buf = np.empty((len(cfg.ai), cfg.block_size))
            assert daq.read(buf) == cfg.block_size
            daq.stop()
        finally:
            daq.close()


def test_server_name_override_verifies_against_the_ca(pki: Pki) -> None:
    """Dialling 127.0.0.1 while the certificate says 'localhost': name override, still checked."""
    tls = ServerTls.from_files(pki.server_cert, pki.server_key)
    with serve(VirtualDevice(DEVICE), port=0, tls=tls) as server:
        ch = grpc_channel(f"127.0.0.1:{server.port}", GrpcTls(pki.ca, server_name="localhost"))
        with ch:
            assert _device_names(ch) == [DEVICE]
        bad = grpc_channel(f"127.0.0.1:{server.port}", GrpcTls(pki.ca, server_name="elsewhere"))
        with bad, pytest.raises(nidaqmx.errors.RpcError):
            _device_names(bad)


# -- what one request may hold ---------------------------------------------------------------
def _ao_task(channel: grpc.Channel, name: str = "ao") -> nidaqmx.Task:
    task = nidaqmx.Task(name, grpc_options=nidaqmx.GrpcSessionOptions(channel, name))
    task.ao_channels.add_ao_voltage_chan(f"{DEVICE}/ao0", min_val=0.0, max_val=2.5)
    task.timing.cfg_samp_clk_timing(20_000.0, samps_per_chan=1000)
    return task


def test_a_write_over_the_request_bound_is_a_daqmx_error_and_changes_nothing() -> None:
    """An 8 MB AO write (1 M doubles) is refused with DAQmx's -200622 and 0 samples written;
    a 3.2 MB one (under MAX_REQUEST_BYTES) still goes through."""
    device = VirtualDevice(DEVICE)
    with serve(device, port=0) as server, grpc.insecure_channel(server.address) as ch:
        with _ao_task(ch) as task:
            with pytest.raises(nidaqmx.errors.DaqWriteError) as err:
                task.write(np.full(1_000_000, 0.5), auto_start=False)
            assert err.value.error_code == -200622
            assert err.value.samps_per_chan_written == 0
            assert "4194304 bytes" in str(err.value)
            assert device.task("ao").written == 0
            n = (MAX_REQUEST_BYTES - 4096) // 8
            assert task.write(np.full(n, 0.5), auto_start=False) == n
        assert _device_names(ch) == [DEVICE]  # the server carries on


def test_a_message_over_the_transport_bound_is_refused_undecoded() -> None:
    """Over TRANSPORT_MAX_BYTES gRPC itself refuses (RESOURCE_EXHAUSTED): the server never
    decodes or holds it, and answers the next call."""
    from nidaqmx._stubs import nidaqmx_pb2 as pb
    from nidaqmx._stubs import nidaqmx_pb2_grpc as pb_grpc
    from session_pb2 import Session

    device = VirtualDevice(DEVICE)
    with serve(device, port=0) as server, grpc.insecure_channel(server.address) as ch:
        stub = pb_grpc.NiDAQmxStub(ch)
        n = TRANSPORT_MAX_BYTES // 8 + 1
        request = pb.WriteAnalogF64Request(
            task=Session(name="ao"), num_samps_per_chan=n, write_array=np.zeros(n)
        )
        with pytest.raises(grpc.RpcError) as err:
            stub.WriteAnalogF64(request)
        assert err.value.code() == grpc.StatusCode.RESOURCE_EXHAUSTED
        assert device.task_names == []
        assert _device_names(ch) == [DEVICE]


@pytest.mark.parametrize(
    ("what", "code"),
    [("task name", -200077), ("channel", -200077), ("device name", -201337)],
)
def test_a_name_over_the_bound_is_a_daqmx_error(what: str, code: int) -> None:
    """A 100 kB name: DAQmx's -201337 (device name too long) where NI has a code, -200077
    naming the field and the bound otherwise; nothing is created."""
    long = "x" * 100_000
    device = VirtualDevice(DEVICE)
    with serve(device, port=0) as server, grpc.insecure_channel(server.address) as ch:
        options = nidaqmx.GrpcSessionOptions(ch, "")
        with pytest.raises(nidaqmx.errors.DaqError) as err:
            if what == "task name":
                nidaqmx.Task(long, grpc_options=nidaqmx.GrpcSessionOptions(ch, long))
            elif what == "channel":
                with nidaqmx.Task("t", grpc_options=nidaqmx.GrpcSessionOptions(ch, "t")) as t:
                    t.ai_channels.add_ai_voltage_chan(f"{DEVICE}/ai0, {long}")
            else:
                nidaqmx.system.Device(long, grpc_options=options).reset_device()
        assert err.value.error_code == code
        assert f"{MAX_NAME_CHARS} characters" in str(err.value)
        assert device.task_names == []


def test_a_read_asking_for_more_than_one_answer_holds_is_refused() -> None:
    device = VirtualDevice(DEVICE)
    with (
        serve(device, port=0) as server,
        grpc.insecure_channel(server.address) as ch,
        nidaqmx.Task("ai", grpc_options=nidaqmx.GrpcSessionOptions(ch, "ai")) as task,
    ):
        task.ai_channels.add_ai_voltage_chan(f"{DEVICE}/ai0")
        task.timing.cfg_samp_clk_timing(1000.0, samps_per_chan=10)
        with pytest.raises(nidaqmx.errors.DaqReadError) as err:
            task.in_stream.read(MAX_READ_VALUES + 1)
        assert err.value.error_code == -200077
        assert not device.task("ai").running
