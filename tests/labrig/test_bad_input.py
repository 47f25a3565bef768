"""Bad input of every kind is refused in one line, exit code 2, with nothing written.

Each case is one kind of bad configuration key, command-line value or file (issue 10's
list and more; docs/configuration.md tabulates them). A case runs every command that reads
the input: a bench file through `check-config` and again through `sweep` (the check before
any voltage), an actuator file through `check-config`, `model` and a bench that uses it, a
campaign through a run and `check-config --config`. Every run goes in-process through
`labrig.cli.main` (a few through a subprocess, for the real exit code) and must:

- return 2 with exactly one line on stderr that names what is wrong (the needle);
- leave the folder exactly as it was (no session file, no campaign folder, nothing);
- never open a bench: `open_bench` is replaced by a tripwire, so no voltage can be applied.
"""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pytest

import labrig.bench.instruments as instruments
import labrig.campaign as campaign_module
import labrig.measure.doctor as doctor_module
from labrig.bench.config import shipped_config
from labrig.cli import main

SIM = shipped_config("sim.toml")
#: A tracking programme: two steps held for 1 s each.
TRACK = ("--ac-V", "100", "--steps", "1500", "--hold-s", "1")
BENCH = shipped_config("bench.toml")
ACTUATOR = shipped_config("actuators/li2021.toml")

SWEEP = ["sweep", "--dc-V", "2150", "--ac-V", "20", "--start-Hz", "225", "--stop-Hz", "260"]
SWEEP += ["--points", "8"]

CAMPAIGN = """name = "quick"
[defaults]
ac_V = 20
start_hz = 225
stop_hz = 260
mode = "uniform"
points = 6
[defaults.settle]
min_s = 0.05
max_s = 0.3
[defaults.integrate]
min_s = 0.1
max_s = 0.2
[[sweep]]
dc_V = 1150
[[sweep]]
dc_V = 2150
"""


@dataclass
class Folder:
    """A scratch folder with a copy of the shipped bench, actuator and a quick campaign."""

    root: Path

    @property
    def cfg(self) -> Path:
        return self.root / "cfg"

    @property
    def out(self) -> Path:
        return self.root / "session.h5"

    @property
    def recordings(self) -> Path:
        return self.root / "recordings"

    def write(self, name: str, text: str | bytes) -> Path:
        path = self.cfg / name
        path.parent.mkdir(parents=True, exist_ok=True)
        if isinstance(text, bytes):
            path.write_bytes(text)
        else:
            path.write_text(text, encoding="utf-8")
        return path

    def bench(self, *edits: tuple[str, str], base: Path = SIM) -> Path:
        return self.write("bad-bench.toml", _edited(base.read_text(), edits))

    def actuator(self, old: str, new: str) -> Path:
        text = ACTUATOR.read_text()
        assert old in text, old
        return self.write("actuators/bad.toml", text.replace(old, new, 1))

    def campaign(self, *edits: tuple[str, str]) -> Path:
        return self.write("bad-campaign.toml", _edited(CAMPAIGN, edits))


def _edited(text: str, edits: tuple[tuple[str, str], ...]) -> str:
    for old, new in edits:
        assert old in text, old
        text = text.replace(old, new, 1)
    return text


Runs = Callable[[Folder], list[list[str]]]


def bench_edit(old: str, new: str, *more: tuple[str, str]) -> Runs:
    """check-config of the edited bench, and a sweep on it (refused before any voltage)."""

    def runs(f: Folder) -> list[list[str]]:
        path = f.bench((old, new), *more)
        return [["check-config", str(path)], [*SWEEP, "--config", str(path), "--out", str(f.out)]]

    return runs


def actuator_edit(old: str, new: str) -> Runs:
    """check-config and `model` of the edited actuator, and a sweep on a bench using it."""

    def runs(f: Folder) -> list[list[str]]:
        path = f.actuator(old, new)
        bench = f.bench(('file = "actuators/li2021.toml"', 'file = "actuators/bad.toml"'))
        return [
            ["check-config", str(path)],
            ["model", "equilibrium", "--dc-V", "2150", "--actuator", str(path)],
            [*SWEEP, "--config", str(bench), "--out", str(f.out)],
        ]

    return runs


def campaign_edit(old: str, new: str, *more: tuple[str, str]) -> Runs:
    """A run of the edited campaign (into recordings/), and check-config against the bench."""

    def runs(f: Folder) -> list[list[str]]:
        path = f.campaign((old, new), *more)
        return [
            ["campaign", str(path), "--sim", "--out", str(f.recordings)],
            ["check-config", str(path), "--config", str(SIM)],
        ]

    return runs


def sweep_args(*extra: str) -> Runs:
    """The quick sweep with some flags replaced or added."""

    def runs(f: Folder) -> list[list[str]]:
        argv = [*SWEEP, "--sim", "--out", str(f.out)]
        items = list(extra)
        while items:
            flag, value = items.pop(0), items.pop(0)
            value = value.format(root=f.root, long="x" * 300)
            if flag in argv:
                argv[argv.index(flag) + 1] = value
            else:
                argv += [flag, value]
        return [argv]

    return runs


def command(*argv: str) -> Runs:
    return lambda f: [[a.format(root=f.root, cfg=f.cfg) for a in argv]]


def with_file(make: Callable[[Folder], Path], *argv: str) -> Runs:
    """Commands that take a file made by `make` (`{file}` in argv)."""

    def runs(f: Folder) -> list[list[str]]:
        path = make(f)
        return [[a.format(file=path, root=f.root, out=f.out) for a in argv]]

    return runs


def unwritable(f: Folder) -> Path:
    """A folder nobody may write in: a read-only one, or /proc, where not even root can
    create a file (permissions do not stop root)."""
    if os.geteuid() == 0:
        return Path("/proc")
    folder = f.root / "locked"
    folder.mkdir()
    folder.chmod(0o555)
    return folder


def _fifo(f: Folder) -> Path:
    """A FIFO where a config file is expected (reading one blocks until a writer comes)."""
    path = f.cfg / "fifo.toml"
    path.parent.mkdir(parents=True, exist_ok=True)
    if not path.exists():
        os.mkfifo(path)
    return path


def _link(f: Folder, name: str) -> Path:
    """A symbolic link `name` in the folder, to a file beside it."""
    link = f.root / name
    link.symlink_to(f.write("elsewhere.h5", "precious"))
    return link


# (id, runs, needle in the one line of stderr)
CASES: list[tuple[str, Runs, str]] = [
    # -- wiring ------------------------------------------------------------------------
    ("two-roles-one-channel", bench_edit('channel = "ai1"', 'channel = "ai0"'),
     "daq.ai.hv_monitor.channel = 'PXI1Slot2/ai0': ai0 is already the laser input"),
    ("ao-on-an-ai-pin", bench_edit('channel = "ao0"', 'channel = "ai3"'),
     "daq.ao.drive.channel = 'ai3': must be one analog output pin"),
    ("ai-on-an-ao-pin", bench_edit('channel = "ai0"', 'channel = "ao0"'),
     "daq.ai.laser.channel = 'ao0': must be one analog input pin"),
    ("ai99", bench_edit('channel = "ai2"', 'channel = "ai99"'),
     "daq.ai.current_monitor.channel = 'ai99': the PXIe-6361 has analog inputs ai0..ai15"),
    ("differential-on-a-negative-line", bench_edit('channel = "ai2"', 'channel = "ai8"'),
     "ai8 is the negative line of ai0"),
    ("single-ended-on-a-pair-line",
     bench_edit('channel = "ai2"', 'channel = "ai8"\nterminal = "rse"'),
     "ai8 is the negative line of the laser input (differential ai0)"),
    ("terminal-the-card-lacks",
     bench_edit('channel = "ai2"', 'channel = "ai2"\nterminal = "pseudodifferential"'),
     "has no 'pseudodifferential' input mode"),
    ("empty-device-name", bench_edit('device = "PXI1Slot2"', 'device = ""'),
     "daq.device = '': must be the card's name in NI MAX"),
    ("device-name-with-slash", bench_edit('device = "PXI1Slot2"', 'device = "PXI1/Slot2"'),
     "daq.device = 'PXI1/Slot2'"),
    ("channel-on-another-device", bench_edit('channel = "ai2"', 'channel = "PXI1Slot3/ai2"'),
     "names device 'PXI1Slot3', but [daq] device = 'PXI1Slot2'"),
    ("channel-range-for-one-role", bench_edit('channel = "ai2"', 'channel = "ai2:4"'),
     "daq.ai.current_monitor.channel = 'ai2:4': must be one analog input pin"),
    ("ao2", bench_edit('channel = "ao0"', 'channel = "ao2"'), "analog outputs ao0..ao1 only"),
    ("unknown-card", bench_edit('card = "PXIe-6361"', 'card = "PXIe-9999"'),
     "daq.card = 'PXIe-9999': must be one of 'PXIe-6361'"),
    # -- buffers and rates ---------------------------------------------------------------
    ("input-buffer-under-4-blocks", bench_edit("input_buffer_s = 2.0", "input_buffer_s = 0.2"),
     "daq.input_buffer_s = 0.2: must be a finite number >= 0.4"),
    ("block-longer-than-the-buffer",
     bench_edit("block_size = 2000 ", "block_size = 20000 ",
                ("input_buffer_s = 2.0", "input_buffer_s = 0.5")),
     "daq.input_buffer_s = 0.5: must be a finite number >= 4"),
    ("block-too-long-for-the-monitors", bench_edit("block_size = 2000 ", "block_size = 40000 "),
     "daq.block_size = 40000: must be a whole number >= 200 and <= 20000"),
    ("block-too-short-for-the-host", bench_edit("block_size = 2000 ", "block_size = 100 "),
     "daq.block_size = 100"),
    ("3-channels-at-2-MS/s", bench_edit("sample_rate_Hz = 20000", "sample_rate_Hz = 2e6"),
     "daq.sample_rate_Hz = 2000000.0: must be a finite number >= 1000 and <= 333333"),
    ("3-channels-at-400-kS/s", bench_edit("sample_rate_Hz = 20000", "sample_rate_Hz = 400000"),
     "1e+06 S/s in total"),
    ("rate-too-low-for-the-monitors",
     bench_edit("sample_rate_Hz = 20000", "sample_rate_Hz = 100"),
     "daq.sample_rate_Hz = 100"),
    ("input-buffer-beyond-memory",
     bench_edit("sample_rate_Hz = 20000", "sample_rate_Hz = 300000",
                ("block_size = 2000 ", "block_size = 30000 "),
                ("input_buffer_s = 2.0", "input_buffer_s = 600")),
     "GiB of host memory"),
    # -- safety limits -------------------------------------------------------------------
    ("load-capacitance-1e-30",
     bench_edit("load_capacitance_F = 25e-9", "load_capacitance_F = 1e-30"),
     "limits.load_capacitance_F = 1e-30: must be a finite number >= 2.12"),
    ("load-capacitance-1e-3", bench_edit("load_capacitance_F = 25e-9", "load_capacitance_F = 1e-3"),
     "limits.load_capacitance_F = 0.001"),
    ("load-capacitance-below-the-film-at-max-hv",
     bench_edit("load_capacitance_F = 25e-9", "load_capacitance_F = 15e-9"),
     "the film's own capacitance"),
    ("hv-tolerance-1e9", bench_edit("hv_tolerance_V = 50", "hv_tolerance_V = 1e9"),
     "monitor_check.hv_tolerance_V = 1000000000.0: must be a finite number >= 0 and < 141"),
    ("hv-tolerance-fraction-0.9",
     bench_edit("hv_tolerance_fraction = 0.03", "hv_tolerance_fraction = 0.9"),
     "monitor_check.hv_tolerance_fraction = 0.9"),
    ("dc-ramp-1e-9", bench_edit("dc_ramp_V_per_s = 2000", "dc_ramp_V_per_s = 1e-9"),
     "limits.dc_ramp_V_per_s = 1e-09: must be a finite number >= 166.667"),
    ("dc-ramp-beyond-the-current", bench_edit("dc_ramp_V_per_s = 2000", "dc_ramp_V_per_s = 5e5"),
     "limits.dc_ramp_V_per_s = 500000.0"),
    ("slew-below-the-ramps", bench_edit("max_slew_V_per_s = 2.0e6", "max_slew_V_per_s = 1000"),
     "limits.dc_ramp_V_per_s = 2000: must be a finite number >= 166.667 and <= 500"),
    ("current-above-the-amplifier", bench_edit("max_current_A = 0.018", "max_current_A = 0.03"),
     "limits.max_current_A = 0.03: must be a finite number > 0 and <= 0.02"),
    ("max-hv-above-20-kV", bench_edit("max_hv_V = 5000", "max_hv_V = 30000"),
     "limits.max_hv_V = 30000: must be a finite number > 0 and <= 20000"),
    ("current-limit-at-the-amplifiers",
     bench_edit("current_limit_A = 0.018", "current_limit_A = 0.02"), "never trips"),
    ("current-limit-below-the-drive",
     bench_edit("current_limit_A = 0.018", "current_limit_A = 0.005"),
     "monitor_check.current_limit_A = 0.005"),
    ("current-monitor-saturates-below-the-limit",
     bench_edit('channel = "ai2"', 'channel = "ai2"\nmax_V = 5'),
     "daq.ai.current_monitor.max_V = 5.0"),
    ("current-monitor-scale-blinds-the-check",
     bench_edit("current_monitor_A_per_V = 0.002", "current_monitor_A_per_V = 2e-9"),
     "amplifier.current_monitor_A_per_V = 2e-09"),
    ("hv-monitor-scale-beyond-the-ai-range",
     bench_edit("hv_monitor_V_per_V = 0.0005", "hv_monitor_V_per_V = 1"),
     "amplifier.hv_monitor_V_per_V = 1"),
    ("doctor-frequency-above-the-sample-rate",
     bench_edit("frequency_Hz = 60", "frequency_Hz = 9000"),
     "doctor.frequency_Hz = 9000"),
    ("hv-monitor-clips-below-max-hv", bench_edit('channel = "ai1"', 'channel = "ai1"\nmax_V = 2'),
     "daq.ai.hv_monitor.max_V = 2.0"),
    ("laser-range-short-of-out-of-range",
     bench_edit('channel = "ai0"', 'channel = "ai0"\nmax_V = 5'),
     "daq.ai.laser.max_V = 5.0: the range must reach ±laser.out_of_range_V"),
    ("field-limit-above-the-films-breakdown",
     bench_edit("max_field_V_per_m = 150e6", "max_field_V_per_m = 300e6"),
     "limits.max_field_V_per_m = 300000000.0: must be a finite number > 0 and <= 2e+08"),
    ("monitor-delay-beyond-a-block", bench_edit("delay_s = 0.0001", "delay_s = 0.1"),
     "monitor_check.delay_s = 0.1"),
    ("laser-noise-1-m", bench_edit("offset_V = 0.0", "offset_V = 0.0\nnoise_m = 1"),
     "laser.noise_m = 1"),
    ("doctor-ac-above-dc", bench_edit("ac_V = 100", "ac_V = 300"),
     "doctor.ac_V = 300.0: must be <= doctor.dc_V"),
    ("bench-unknown-key", bench_edit("[limits]\n", "[limits]\nmispelt_key = 1\n"),
     "limits.mispelt_key: unknown key"),
    ("bench-wrong-type", bench_edit("sample_rate_Hz = 20000", 'sample_rate_Hz = "fast"'),
     "daq.sample_rate_Hz = 'fast'"),
    ("bench-actuator-file-missing",
     bench_edit('file = "actuators/li2021.toml"', 'file = "nope.toml"'),
     "actuator.file = 'nope.toml': no such actuator file"),
    # -- actuator parameters -----------------------------------------------------------
    ("permittivity-1e-3",
     actuator_edit("permittivity_F_per_m = 3.98e-11", "permittivity_F_per_m = 1e-3"),
     "material.permittivity_F_per_m = 0.001: must be a finite number >= 8.85419e-12"),
    ("permittivity-below-vacuum",
     actuator_edit("permittivity_F_per_m = 3.98e-11", "permittivity_F_per_m = 1e-12"),
     "no dielectric is below vacuum"),
    ("shear-modulus-1e300", actuator_edit("mu_alpha_Pa = 55000", "mu_alpha_Pa = 1e300"),
     "material.mu_alpha_Pa = 1e+300: must be a finite number >= 1000 and <= 1e+07"),
    ("viscous-modulus-1e-3", actuator_edit("mu_beta_Pa = 45000", "mu_beta_Pa = 1e-3"),
     "material.mu_beta_Pa = 0.001"),
    ("spring-free-length-1-mm", actuator_edit("free_length_m = 0.070", "free_length_m = 0.001"),
     "spring.free_length_m = 0.001: must be a finite number > 0.042"),
    ("spring-free-length-10-m", actuator_edit("free_length_m = 0.070", "free_length_m = 10"),
     "no coil spring compresses below 0.1"),
    ("density-1e5", actuator_edit("density_kg_per_m3 = 1200", "density_kg_per_m3 = 1e5"),
     "material.density_kg_per_m3 = 100000.0"),
    ("gent-J-1e6", actuator_edit("J_alpha = 90", "J_alpha = 1e6"), "material.J_alpha = 1000000.0"),
    ("creep-time-1-ns", actuator_edit("tau_v_s = 50", "tau_v_s = 1e-9"),
     "material.tau_v_s = 1e-09"),
    ("film-1-m-thick", actuator_edit("L3_m = 0.001 ", "L3_m = 1.0 "), "geometry.L3_m = 1.0"),
    ("breakdown-field-1e12",
     actuator_edit("breakdown_field_V_per_m = 200e6", "breakdown_field_V_per_m = 1e12"),
     "no polymer film holds 1 GV/m"),
    ("spring-1e9-N/m", actuator_edit("stiffness_N_per_m = 289.02", "stiffness_N_per_m = 1e9"),
     "spring.stiffness_N_per_m = 1000000000.0"),
    ("a-million-turns", actuator_edit("turns = 6 ", "turns = 1000000 "),
     "geometry.turns = 1000000: must be a whole number >= 1 and <= 1000"),
    ("actuator-lighter-than-its-film",
     actuator_edit("actuator_kg = 0.01408", "actuator_kg = 0.001"),
     "the actuator includes its film"),
    ("prestretch-20", actuator_edit("lambda1 = 3.0", "lambda1 = 20"), "prestretch.lambda1 = 20"),
    ("prestretch-beyond-gent", actuator_edit("lambda1 = 3.0", "lambda1 = 9.0"),
     "exceeds the Gent limit"),
    # -- campaigns -----------------------------------------------------------------------
    ("settle-min-1e9", campaign_edit("min_s = 0.05", "min_s = 1e9"),
     "sweep[0].settle.min_s = 1000000000.0: must be > 0 and <= 600"),
    ("settle-min-above-max", campaign_edit("min_s = 0.05", "min_s = 0.5"),
     "sweep[0].settle.min_s = 0.5: must be <= settle.max_s = 0.3 s"),
    ("integrate-target-500-percent",
     campaign_edit("max_s = 0.2", "max_s = 0.2\ntarget_rel_stderr = 5"),
     "sweep[0].integrate.target_rel_stderr = 5.0"),
    ("converge-tolerance-2", campaign_edit("max_s = 0.3", "max_s = 0.3\nconverge_tol = 2"),
     "sweep[0].settle.converge_tol = 2.0"),
    ("ring-constants-1e6", campaign_edit("max_s = 0.3", "max_s = 0.3\nring_constants = 1e6"),
     "sweep[0].settle.ring_constants = 1000000.0"),
    ("start-below-the-lock-in", campaign_edit("start_hz = 225", "start_hz = 1e-6"),
     "sweep[0].start_hz = 1e-06: must be >= 10 Hz"),
    ("stop-above-nyquist", campaign_edit("stop_hz = 260", "stop_hz = 5000"),
     "sweep[0].stop_hz = 5000.0: must be <= 2500 Hz"),
    ("campaign-ac-below-the-floor", campaign_edit("ac_V = 20", "ac_V = 1e-300"),
     "sweep[0].ac_V = 1e-300: must be >="),
    ("campaign-longer-than-a-day",
     campaign_edit("points = 6", "points = 100",
                   ("min_s = 0.05\nmax_s = 0.3", "min_s = 500\nmax_s = 600")),
     "exceeds 24.0 h"),
    ("resolution-wider-than-the-range",
     campaign_edit('mode = "uniform"', 'mode = "adaptive"\nresolution_hz = 50'),
     "sweep[0].resolution_hz = 50.0"),
    ("campaign-above-the-bench-limit", campaign_edit("dc_V = 2150", "dc_V = 4990"),
     "exceeds the bench limit"),
    ("campaign-name-300-characters", campaign_edit('name = "quick"', f'name = "{"q" * 300}"'),
     "must be 1 to 200 letters"),
    ("campaign-with-a-bench-table",
     campaign_edit("[[sweep]]", "[limits]\nmax_hv_V = 1\n[[sweep]]"),
     "cannot change the bench"),
    ("campaign-without-sweeps",
     lambda f: [["campaign", str(f.campaign(("[[sweep]]\ndc_V = 1150\n[[sweep]]\ndc_V = 2150\n",
                                             ""))), "--sim"]],
     "sweep is missing"),
    # -- sweep command line --------------------------------------------------------------
    ("ac-1e-300", sweep_args("--ac-V", "1e-300"), "--ac-V 1e-300: must be >="),
    ("ac-1-mV", sweep_args("--ac-V", "0.001"), "--ac-V 0.001: must be >="),
    ("ac-zero", sweep_args("--ac-V", "0"), "--ac-V 0.0: must be > 0 V"),
    ("dc-negative", sweep_args("--dc-V", "-1"), "--dc-V -1.0: must be >= 0 V"),
    ("start-1e-300", sweep_args("--start-Hz", "1e-300"), "--start-Hz 1e-300: must be >= 1 Hz"),
    ("stop-below-start", sweep_args("--start-Hz", "300", "--stop-Hz", "200"),
     "--stop-Hz 200.0: must be above --start-Hz 300 Hz"),
    ("stop-above-nyquist-cli", sweep_args("--stop-Hz", "5000"),
     "--stop-Hz 5000.0: must be <= 2500 Hz"),
    ("points-1", sweep_args("--points", "1"), "--points 1: must be 2"),
    ("points-a-million", sweep_args("--points", "1000000"), "--points 1000000"),
    ("points-not-whole", sweep_args("--points", "2.5"), "argument --points"),
    ("dc-plus-ac-above-the-limit", sweep_args("--dc-V", "4950", "--ac-V", "200"),
     "exceeds the bench limit"),
    ("ac-above-dc-unipolar", sweep_args("--dc-V", "100", "--ac-V", "150"), "would go negative"),
    ("dc-nan", sweep_args("--dc-V", "nan"), "argument --dc-V: 'nan' must be a finite number"),
    ("ac-inf", sweep_args("--ac-V", "inf"), "argument --ac-V: 'inf' must be a finite number"),
    ("start-not-a-number", sweep_args("--start-Hz", "abc"),
     "argument --start-Hz: 'abc' is not a number"),
    ("sweep-longer-than-a-day",
     sweep_args("--start-Hz", "1", "--stop-Hz", "10", "--points", "20000", "--spacing", "log"),
     "pass --yes"),
    ("fault-unknown", sweep_args("--fault", "smoke@1"), "unknown fault 'smoke'"),
    ("fault-negative-time", sweep_args("--fault", "overcurrent@-1"), "the time must be >= 0 s"),
    ("fault-nan-time", sweep_args("--fault", "overcurrent@nan"), "the time must be >= 0 s"),
    ("fault-time-not-a-number", sweep_args("--fault", "overcurrent@soon"),
     "the time after @ must be seconds"),
    ("fault-on-the-real-bench",
     command(*SWEEP, "--config", str(BENCH), "--fault", "overcurrent@1", "--out", "{root}/s.h5"),
     "faults can only be injected on the virtual bench"),
    ("out-300-characters", sweep_args("--out", "{root}/{long}.h5"),
     "the name is 303 characters; the file system allows"),
    ("out-in-a-missing-folder", sweep_args("--out", "{root}/nope/s.h5"), "does not exist"),
    ("out-is-a-folder", sweep_args("--out", "{root}"), "is a folder that exists already"),
    ("out-under-a-file", with_file(lambda f: f.write("x.txt", "x"), *SWEEP, "--sim", "--out",
                                   "{file}/s.h5"), "is a file, not a folder"),
    ("out-exists-already", with_file(lambda f: f.write("old.h5", "precious"), *SWEEP, "--sim",
                                     "--out", "{file}"), "exists already"),
    ("out-is-a-device", sweep_args("--out", "/dev/null"),
     "is a character device that exists already"),
    ("out-is-a-symbolic-link",
     with_file(lambda f: _link(f, "s.h5"), *SWEEP, "--sim", "--out", "{file}"),
     "is a symbolic link"),
    ("out-in-an-unwritable-folder",
     with_file(unwritable, *SWEEP, "--sim", "--out", "{file}/s.h5"), "cannot write there"),
    # -- campaign command line -----------------------------------------------------------
    ("campaign-out-is-a-file",
     with_file(lambda f: f.campaign(), "campaign", "{file}", "--sim", "--out", "{file}"),
     "is a file, not a folder"),
    ("campaign-out-missing-parent",
     with_file(lambda f: f.campaign(), "campaign", "{file}", "--sim", "--out", "{root}/a/b"),
     "does not exist"),
    ("campaign-out-unwritable",
     lambda f: [["campaign", str(f.campaign()), "--sim", "--out", f"{unwritable(f)}/runs"]],
     "cannot write there"),
    ("campaign-fault-on-the-real-bench",
     with_file(lambda f: f.campaign(), "campaign", "{file}", "--config", str(BENCH),
               "--fault", "overcurrent@1", "--out", "{root}/recordings"),
     "faults can only be injected on the virtual bench"),
    ("campaign-fault-unknown",
     with_file(lambda f: f.campaign(), "campaign", "{file}", "--sim", "--fault", "smoke"),
     "unknown fault 'smoke'"),
    # -- track command line --------------------------------------------------------------
    ("track-out-in-a-missing-folder",
     command("track", "--sim", *TRACK, "--out", "{root}/nope/t.h5"), "does not exist"),
    ("track-out-exists-already", with_file(lambda f: f.write("old.h5", "precious"), "track", *TRACK,
                                           "--sim", "--out", "{file}"), "exists already"),
    ("track-out-unwritable",
     with_file(unwritable, "track", "--sim", *TRACK, "--out", "{file}/t.h5"), "cannot write there"),
    # -- model command line ---------------------------------------------------------------
    ("damping-negative", command("model", "resonance", "--damping", "-0.5"),
     "must be a damping ratio in [0, 1)"),
    ("damping-overdamped", command("model", "resonance", "--damping", "1.5"),
     "must be a damping ratio in [0, 1)"),
    ("model-ac-negative", command("model", "resonance", "--ac-V", "-5"), "must be a number >= 0"),
    ("model-dc-nan", command("model", "equilibrium", "--dc-V", "nan"), "must be a finite number"),
    ("model-method-unknown", command("model", "resonance", "--method", "guess"),
     "invalid choice: 'guess'"),
    ("model-actuator-missing", command("model", "equilibrium", "--actuator", "{root}/nope.toml"),
     "cannot read the file"),
    ("model-amplitude-beyond-the-stretch-limit",
     command("model", "resonance", "--method", "elm", "--amplitude", "100"),
     "reaches the stretch limit"),
    # -- files ---------------------------------------------------------------------------
    ("toml-syntax-error",
     lambda f: [["check-config", str(f.write("a.toml", "[daq\n"))],
                [*SWEEP, "--config", str(f.cfg / "a.toml"), "--out", str(f.out)]],
     "not valid TOML"),
    ("not-utf-8",
     lambda f: [["check-config", str(f.write("b.toml", b"name = \"\xff\xfe\"\n"))],
                [*SWEEP, "--config", str(f.cfg / "b.toml"), "--out", str(f.out)]],
     "not a text file (TOML must be UTF-8)"),
    ("config-is-a-folder",
     lambda f: [["check-config", str(f.root)], [*SWEEP, "--config", str(f.root), "--out",
                                                str(f.out)]],
     "cannot read the file"),
    ("config-missing", lambda f: [[*SWEEP, "--config", f"{f.root}/nope.toml", "--out", str(f.out)]],
     "cannot read the file"),
    ("empty-file", lambda f: [["check-config", str(f.write("e.toml", ""))]],
     "neither a bench ([daq]), a campaign ([[sweep]]) nor an actuator ([geometry]) file"),
    ("empty-bench", lambda f: [[*SWEEP, "--config", str(f.write("e.toml", "")), "--out",
                                str(f.out)]],
     "table [actuator] is missing"),
    ("binary-file",
     lambda f: [["check-config", str(f.write("g.toml", bytes(range(256))))]],
     "not a text file"),
    # -- numbers read strictly, and what physics refuses ----------------------------------
    ("dc-with-underscores", sweep_args("--dc-V", "1_000"),
     "argument --dc-V: '1_000' is not a number"),
    ("dc-with-spaces", sweep_args("--dc-V", " 1000"), "argument --dc-V: ' 1000' is not a number"),
    ("points-with-underscores", sweep_args("--points", "1_0"),
     "argument --points: '1_0' is not a whole number"),
    ("fault-time-with-underscores", sweep_args("--fault", "overcurrent@1_0"),
     "the time after @ must be seconds"),
    ("ramp-with-underscores", command("track", "--sim", "--ac-V", "100", "--ramp", "1_000:2000@20",
                                      "--out", "{root}/t.h5"), "--ramp: '1_000' is not a number"),
    ("sim-server-port-with-underscores", command("sim-server", "--port", "3_1770"),
     "'3_1770' is not a port number"),
    ("model-dc-negative", command("model", "equilibrium", "--dc-V", "-5"),
     "--dc-V -5: must be >= 0 V"),
    ("model-dc-1e9", command("model", "equilibrium", "--dc-V", "1e9"),
     "no state of it holds that voltage"),
    ("model-resonance-dc-beyond-breakdown", command("model", "resonance", "--dc-V", "20000"),
     "--dc-V 20000: must be <= 13333 V"),
    ("laser-scaling-negative", bench_edit("mm_per_V = 1.0", "mm_per_V = -1.0"),
     "laser.mm_per_V = -1.0: must be a finite number > 0"),
    ("sample-rate-not-whole", bench_edit("sample_rate_Hz = 20000", "sample_rate_Hz = 20000.5"),
     "daq.sample_rate_Hz = 20000.5: must be a whole number of samples per second"),
    # -- config files that are not files, too big or too deep ------------------------------
    ("config-is-dev-zero",
     lambda f: [["check-config", "/dev/zero"], [*SWEEP, "--config", "/dev/zero", "--out",
                                                 str(f.out)]],
     "/dev/zero: cannot read the file (it is a device, FIFO or socket, not a regular file)"),
    ("config-is-a-fifo",
     lambda f: [["check-config", str(_fifo(f))], [*SWEEP, "--config", str(f.cfg / "fifo.toml"),
                                                   "--out", str(f.out)]],
     "fifo.toml: cannot read the file (it is a device, FIFO or socket"),
    ("config-nested-5000-deep",
     lambda f: [["check-config", str(f.write("deep.toml", "a = " + "[" * 5000 + "]" * 5000))],
                [*SWEEP, "--config", str(f.cfg / "deep.toml"), "--out", str(f.out)]],
     "nested deeper than 32 levels"),
    ("config-of-2-MB",
     lambda f: [["check-config", str(f.write("big.toml", "# " + "x" * (2 << 20) + "\n"))]],
     "a configuration file may have at most 1048576 bytes"),
    ("actuator-is-a-fifo", lambda f: [["model", "equilibrium", "--actuator", str(_fifo(f))]],
     "cannot read the file (it is a device, FIFO or socket"),
    ("bench-file-as-campaign",
     lambda f: [["campaign", str(SIM), "--sim", "--out", str(f.recordings)]],
     "a sweep or campaign file cannot change the bench"),
]


@pytest.fixture
def folder(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Folder:
    """The scratch folder as the working directory, and a tripwire on opening a bench."""

    def tripwire(*args: object, **kwargs: object) -> None:
        raise AssertionError("a bench was opened: bad input reached the hardware")

    for module in (instruments, campaign_module, doctor_module):
        if hasattr(module, "open_bench"):
            monkeypatch.setattr(module, "open_bench", tripwire)
    monkeypatch.chdir(tmp_path)
    f = Folder(tmp_path)
    f.write("actuators/li2021.toml", ACTUATOR.read_text())
    return f


def snapshot(root: Path) -> dict[str, int]:
    return {str(p.relative_to(root)): p.stat().st_size for p in root.rglob("*")}


def test_at_least_sixty_kinds_of_bad_input() -> None:
    assert len(CASES) >= 60 and len({c[0] for c in CASES}) == len(CASES)


@pytest.mark.parametrize(("runs", "needle"), [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_refused_in_one_line_with_exit_2_and_nothing_written(
    folder: Folder, capsys: pytest.CaptureFixture[str], runs: Runs, needle: str
) -> None:
    argvs = runs(folder)
    capsys.readouterr()
    before = snapshot(folder.root)
    for argv in argvs:
        try:
            code = main(argv)
        except SystemExit as exc:  # argparse's own refusals
            code = exc.code
        err = capsys.readouterr().err
        lines = err.strip().splitlines()
        assert code == 2, f"{argv}: exit {code}, stderr {err!r}"
        assert len(lines) == 1 and needle in lines[0], f"{argv}: {err!r}"
        assert "Traceback" not in err
        assert snapshot(folder.root) == before, f"{argv} wrote into {folder.root}"


def test_the_real_exit_code_is_2(tmp_path: Path) -> None:
    """The same refusals through the entry point (`python -m labrig.cli`), two at once."""
    bad = tmp_path / "bad.toml"
    (tmp_path / "actuators").mkdir()
    (tmp_path / "actuators" / "li2021.toml").write_text(ACTUATOR.read_text())
    bad.write_text(
        SIM.read_text().replace("load_capacitance_F = 25e-9", "load_capacitance_F = 1e-30")
    )
    argvs = [
        [*SWEEP, "--sim", "--ac-V", "1e-300", "--out", str(tmp_path / ("x" * 300 + ".h5"))],
        ["check-config", str(bad)],
    ]
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).parents[2])}
    before = snapshot(tmp_path)
    procs = [
        subprocess.Popen(
            [sys.executable, "-m", "labrig.cli", *argv],
            cwd=tmp_path,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=env,
        )
        for argv in argvs
    ]
    for argv, proc in zip(argvs, procs, strict=True):
        _, err = proc.communicate(timeout=120)
        assert proc.returncode == 2, (argv, err)
        assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert snapshot(tmp_path) == before
