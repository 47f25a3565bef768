"""[daq.grpc_tls]: TLS to an NI gRPC Device Server, and its one-line errors."""

from __future__ import annotations

from pathlib import Path

import pytest

from labrig.bench.config import load_bench, load_bench_text
from labrig.models import ConfigError

CONFIGS = Path(__file__).parents[3] / "configs"
PEM = b"-----BEGIN CERTIFICATE-----\nMIIB\n-----END CERTIFICATE-----\n"


def _bench(tmp_path: Path, tls: str, grpc: bool = True) -> Path:
    (tmp_path / "actuators").mkdir(exist_ok=True)
    (tmp_path / "actuators" / "li2021.toml").write_text(
        (CONFIGS / "actuators" / "li2021.toml").read_text()
    )
    text = (CONFIGS / "sim-grpc.toml").read_text()
    if not grpc:
        text = text.replace('grpc = "127.0.0.1:31770"', "")
    text = text.replace("[daq.ai.laser]", f"{tls}\n[daq.ai.laser]")
    path = tmp_path / "bench.toml"
    path.write_text(text)
    return path


def test_tls_keys_name_files_beside_the_config(tmp_path: Path) -> None:
    (tmp_path / "certs").mkdir()
    for name in ("ca.pem", "me.pem", "me.key"):
        (tmp_path / "certs" / name).write_bytes(PEM)
    path = _bench(
        tmp_path,
        '[daq.grpc_tls]\nroot_cert = "certs/ca.pem"\nclient_cert = "certs/me.pem"\n'
        'client_key = "certs/me.key"\nserver_name = "pxi-controller"\n',
    )
    tls = load_bench(path).grpc_tls
    assert tls is not None
    assert tls.root_cert == tmp_path / "certs" / "ca.pem"
    assert tls.client_key == tmp_path / "certs" / "me.key"
    assert tls.server_name == "pxi-controller"


def test_without_the_table_the_channel_is_plain(tmp_path: Path) -> None:
    assert load_bench(_bench(tmp_path, "")).grpc_tls is None


@pytest.mark.parametrize(
    ("table", "expected"),
    [
        (
            '[daq.grpc_tls]\nroot_cert = "missing.pem"\n',
            r"daq\.grpc_tls\.root_cert = 'missing\.pem': cannot read",
        ),
        ('[daq.grpc_tls]\nroot_cert = "notpem.txt"\n', r"not a PEM file"),
        ("[daq.grpc_tls]\n", r"daq\.grpc_tls\.root_cert is missing"),
        (
            '[daq.grpc_tls]\nroot_cert = "ca.pem"\nclient_cert = "ca.pem"\n',
            r"client_key is missing",
        ),
        ('[daq.grpc_tls]\nroot_cert = "ca.pem"\nroot = 1\n', r"daq\.grpc_tls\.root: unknown key"),
    ],
)
def test_bad_tls_keys_are_one_line(tmp_path: Path, table: str, expected: str) -> None:
    (tmp_path / "ca.pem").write_bytes(PEM)
    (tmp_path / "notpem.txt").write_text("hello")
    with pytest.raises(ConfigError, match=expected) as err:
        load_bench(_bench(tmp_path, table))
    assert "\n" not in str(err.value)


def test_tls_without_a_grpc_address_is_refused(tmp_path: Path) -> None:
    (tmp_path / "ca.pem").write_bytes(PEM)
    with pytest.raises(ConfigError, match=r"needs daq\.grpc"):
        load_bench(_bench(tmp_path, '[daq.grpc_tls]\nroot_cert = "ca.pem"\n', grpc=False))


def test_a_stored_session_copy_loads_without_the_certificate_files(tmp_path: Path) -> None:
    """A replay on another machine reads the recorded text; the files need not exist there."""
    path = _bench(tmp_path, '[daq.grpc_tls]\nroot_cert = "gone.pem"\n')
    actuator = (CONFIGS / "actuators" / "li2021.toml").read_text()
    config = load_bench_text(path.read_text(), path, actuator)
    assert config.grpc_tls is not None and not config.grpc_tls.root_cert.exists()
