"""Bench configuration: the shipped files load, and every key's bad value is one clear line."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from labrig.bench.config import load_bench, load_bench_text
from labrig.models import ConfigError, FullModel, equilibrium
from tests.toml_cases import leaf_keys, replace_line, wrong_kind

CONFIGS = Path(__file__).parents[3] / "configs"
SHIPPED = ["sim.toml", "bench.toml"]


def copy_config(tmp_path: Path, name: str, text: str) -> Path:
    (tmp_path / "actuators").mkdir(exist_ok=True)
    (tmp_path / "actuators" / "li2021.toml").write_text(
        (CONFIGS / "actuators" / "li2021.toml").read_text()
    )
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_configs_load(name) -> None:
    bench = load_bench(CONFIGS / name)
    assert [c.name for c in bench.daq.ai] == ["laser", "hv_monitor", "current_monitor"]
    assert bench.daq.ao[0].max_V == pytest.approx(bench.limits.max_hv_V / 2000.0)
    assert (bench.plant is not None) == (bench.backend == "sim")
    assert bench.actuator.name.startswith("Li et al.")


CASES = [(name, *key) for name in SHIPPED for key in leaf_keys((CONFIGS / name).read_text())]


@pytest.mark.parametrize(
    ("name", "line", "dotted", "key", "value"), CASES, ids=[f"{c[0]}:{c[2]}" for c in CASES]
)
def test_every_key_refuses_a_value_of_the_wrong_kind(
    tmp_path, name, line, dotted, key, value
) -> None:
    text = (CONFIGS / name).read_text()
    path = copy_config(tmp_path, name, replace_line(text, line, f"{key} = {wrong_kind(value)}"))
    with pytest.raises(ConfigError) as info:
        load_bench(path)
    message = str(info.value)
    assert str(path) in message and "\n" not in message
    assert dotted in message or key in message


@pytest.mark.parametrize("name", SHIPPED)
def test_unknown_keys_are_refused_in_every_table(tmp_path, name) -> None:
    text = (CONFIGS / name).read_text()
    tables = re.findall(r"^\[([^\]]+)\]", text, flags=re.M)
    for table in tables:
        header = re.compile(rf"^\[{re.escape(table)}\][^\n]*\n", flags=re.M)
        edited = header.sub(lambda m: m.group(0) + "mispelt_key = 1\n", text, count=1)
        assert edited != text
        path = copy_config(tmp_path, name, edited)
        with pytest.raises(ConfigError, match=rf"{re.escape(table)}\.mispelt_key: unknown key"):
            load_bench(path)


@pytest.mark.parametrize(
    ("old", "new", "needle"),
    [
        ("max_hv_V = 5000", "max_hv_V = 30000", "limits.max_hv_V = 30000: must be a finite number"),
        ("max_current_A = 0.018", "max_current_A = 0.5", "limits.max_current_A = 0.5"),
        ('backend = "sim"', 'backend = "labview"', "daq.backend = 'labview': must be one of"),
        ('model = "20/20C"', 'model = "10/10B"', "amplifier.model = '10/10B'"),
        ("ac_V = 100", "ac_V = 300", "doctor.ac_V = 300.0: must be <= doctor.dc_V"),
        ('file = "actuators/li2021.toml"', 'file = "nope.toml"', "actuator.file = 'nope.toml'"),
        ("damping_ratio = 0.05", "damping_ratio = 1.5", "damping ratio 1.5 must be in [0, 1)"),
        ("alarm_V = 10.5", "alarm_V = 5", "need 0 < out_of_range_V"),
    ],
)
def test_values_out_of_range(tmp_path, old, new, needle) -> None:
    text = (CONFIGS / "sim.toml").read_text()
    assert old in text
    path = copy_config(tmp_path, "sim.toml", text.replace(old, new, 1))
    with pytest.raises(ConfigError) as info:
        load_bench(path)
    assert needle in str(info.value) and str(path) in str(info.value)


def test_grpc_only_with_nidaqmx(tmp_path) -> None:
    text = (
        (CONFIGS / "sim.toml")
        .read_text()
        .replace('backend = "sim"', 'backend = "sim"\ngrpc = "127.0.0.1:31763"')
    )
    with pytest.raises(ConfigError, match='only with backend = "nidaqmx"'):
        load_bench(copy_config(tmp_path, "sim.toml", text))


def test_the_monitor_delay_must_sit_well_inside_one_block(tmp_path) -> None:
    text = (CONFIGS / "sim.toml").read_text().replace("delay_s = 0.0001", "delay_s = 0.1")
    with pytest.raises(ConfigError, match=r"monitor_check.delay_s = 0.1: must be a finite number"):
        load_bench(copy_config(tmp_path, "sim.toml", text))


def _edited(tmp_path, *edits: tuple[str, str], name: str = "sim.toml") -> Path:
    text = (CONFIGS / name).read_text()
    for old, new in edits:
        assert old in text, old
        text = text.replace(old, new, 1)
    return copy_config(tmp_path, name, text)


def test_the_load_capacitance_floor_is_the_films_own_capacitance_at_max_hv(tmp_path) -> None:
    """C = ε·films·L1·L2·(λ1 λ2)²/L3 written out from the geometry (the stretch at 5 kV is
    the model's, tested in tests/models); sim.toml's comment says ≈ 21 nF."""
    bench = load_bench(CONFIGS / "sim.toml")
    p = bench.actuator
    stretch = equilibrium(FullModel(p), bench.limits.max_hv_V).stretch
    film = (
        p.permittivity_F_per_m * p.films * p.L1_m * p.L2_m * (stretch * p.lambda2_pre) ** 2
    ) / p.L3_m
    assert film == pytest.approx(21e-9, rel=0.05)
    below = f"load_capacitance_F = {film * 0.999:.6g}"
    with pytest.raises(ConfigError, match=r"limits\.load_capacitance_F = .*the film's own"):
        load_bench(_edited(tmp_path, ("load_capacitance_F = 25e-9", below)))
    above = f"load_capacitance_F = {film * 1.001:.6g}"
    path = _edited(tmp_path, ("load_capacitance_F = 25e-9", above))
    assert load_bench(path).limits.load_capacitance_F > film


def test_the_hs_peak_rating_does_not_widen_the_current_limit(tmp_path) -> None:
    """The 20/20C-HS gives 60 mA for 1 ms only; the guard's limit holds for whole ramps."""
    path = _edited(tmp_path, ("max_current_A = 0.018", "max_current_A = 0.05"), name="bench.toml")
    with pytest.raises(ConfigError, match=r"max_current_A = 0.05: .* <= 0.02 \(the TREK 20/20C-HS"):
        load_bench(path)


def test_a_bipolar_bench_needs_both_monitor_polarities(tmp_path) -> None:
    path = _edited(
        tmp_path,
        ("unipolar = true", "unipolar = false"),
        ('channel = "ai1"', 'channel = "ai1"\nmin_V = 0.0'),
    )
    with pytest.raises(ConfigError, match=r"daq\.ai\.hv_monitor\.min_V = 0\.0: the range must"):
        load_bench(path)


def test_channel_names_are_normalised_to_the_device(tmp_path) -> None:
    bench = load_bench(
        _edited(tmp_path, ('channel = "ai0"', 'channel = "AI0"'),
                ('channel = "ai1"', 'channel = "PXI1Slot2/ai1"'))
    )
    assert [c.physical for c in bench.daq.ai] == [f"PXI1Slot2/ai{i}" for i in range(3)]
    assert bench.card.product_type == "PXIe-6361"


def test_sessions_written_before_the_card_key_still_load() -> None:
    """A session stores its bench text; the card then defaults to the PXIe-6361."""
    text = (CONFIGS / "sim.toml").read_text().replace('card = "PXIe-6361"\n', "")
    assert "card =" not in text
    actuator = (CONFIGS / "actuators" / "li2021.toml").read_text()
    bench = load_bench_text(text, CONFIGS / "sim.toml", actuator)
    assert bench.card.product_type == "PXIe-6361"


def _grpc_text(extra: str) -> str:
    return (CONFIGS / "sim-grpc.toml").read_text() + extra


@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        ('[safety]\nwatchdog_line = "port3/line0"\n', "safety.watchdog_line = 'port3/line0'"),
        ('[safety]\nwatchdog_line = "port0/line8"\n', "port0 of the PXIe-6361 has lines 0..7"),
        ('[safety]\nwatchdog_line = "ao0"\n', "must name one digital line"),
        (
            '[safety]\nwatchdog_line = "port0/line0"\nwatchdog_timeout_s = 0.1\n',
            "safety.watchdog_timeout_s = 0.1: must be a finite number >= 0.2",
        ),
        ("[safety]\nwatchdog_timeout_s = 0.5\n", "needs [safety] watchdog_line"),
    ],
)
def test_the_dead_man_keys_refuse_what_cannot_work(tmp_path, extra, needle) -> None:
    path = copy_config(tmp_path, "bench.toml", _grpc_text(extra))
    with pytest.raises(ConfigError) as info:
        load_bench(path)
    assert needle in str(info.value) and "\n" not in str(info.value)


def test_the_dead_man_needs_the_card_and_defaults_to_two_blocks(tmp_path) -> None:
    """Two blocks of the shipped 0.1 s (the loop refreshes once per block); an explicit
    timeout is kept; the in-process virtual bench cannot have one (it dies with labrig)."""
    line = '[safety]\nwatchdog_line = "port0/line0"\n'
    bench = load_bench(copy_config(tmp_path, "bench.toml", _grpc_text(line)))
    assert bench.daq.watchdog_line == "port0/line0"
    assert bench.daq.watchdog_timeout_s == pytest.approx(0.2)
    bench = load_bench(
        copy_config(tmp_path, "b2.toml", _grpc_text(line + "watchdog_timeout_s = 0.35\n"))
    )
    assert bench.daq.watchdog_timeout_s == 0.35
    assert load_bench(CONFIGS / "sim-grpc.toml").daq.watchdog_line is None
    sim = (CONFIGS / "sim.toml").read_text() + line
    with pytest.raises(ConfigError, match="needs backend = 'nidaqmx'"):
        load_bench(copy_config(tmp_path, "sim.toml", sim))
