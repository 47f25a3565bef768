"""`labrig init [DIR]`: write a lab folder a user then edits.

The folder holds the lab's own files, apart from labrig's installed ones: `bench.toml` (the
bench template with the questions of docs/first-bench.md as comments, or with `--sim` the
virtual bench), `actuators/` (a copy of the paper's preset with its published and method
tables, to edit for the lab's actuator), `campaigns/` (the paper's campaign) and an empty
`recordings/`. It is written into a temporary folder beside DIR and renamed into place, so a
failure leaves nothing half-written; an existing non-empty DIR is refused.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
from pathlib import Path

from labrig.bench.lab_folder import BENCH_FILE, RECORDINGS
from labrig.cli_support import print_json
from labrig.configs import shipped_file
from labrig.models.errors import ConfigError

#: The shipped files a lab folder starts with (lab-relative name, shipped name).
COPIES = (
    ("actuators/li2021.toml", "actuators/li2021.toml"),
    ("actuators/li2021-published.csv", "actuators/li2021-published.csv"),
    ("actuators/li2021-methods.csv", "actuators/li2021-methods.csv"),
    ("campaigns/li2021.toml", "campaigns/li2021.toml"),
)

#: The head of a real bench's bench.toml: what to find out before the first high voltage
#: (docs/first-bench.md, steps 3, 4 and 6), each answer going into the key it names.
BENCH_QUESTIONS = """\
# This lab's bench: edit every value below from the instruments themselves before any high
# voltage (docs/first-bench.md walks through it). Questions to answer first:
#
#   [daq] device       What is the card's name in NI MAX (PXI1Slot2, ...)?
#   [daq] grpc         Does the card sit in a remote PXI controller running NI's gRPC Device
#                      Server? Then "host:31763", and [daq.grpc_tls] off the private network.
#   [amplifier] model  20/20C or 20/20C-HS?
#   [amplifier] hv_monitor_V_per_V, current_monitor_A_per_V
#                      What do the monitors read, checked with a calibrated HV probe?
#   [amplifier] output_noise_V_rms, [monitor_check] delay_s
#                      How noisy is the output, and how far does the monitor lag it?
#   [laser] mm_per_V, offset_V
#                      What analog scaling is set on the LK-G3001 (a controller setting)?
#   [laser] alarm_V, out_of_range_V
#                      What does OUT1 do with the beam blocked, and out of range?
#   [laser] serial_resource
#                      Which serial port is the LK-G3001 on (and does its baud rate match)?
#   [limits] max_hv_V, load_capacitance_F, max_field_V_per_m, max_current_A
#                      What voltage may this actuator see, what is its capacitance with the
#                      cable at its largest stretch, the film's breakdown field with margin,
#                      and the current limit below the amplifier's 20 mA?
#   [actuator] file    Which actuator? actuators/li2021.toml is the paper's: copy and edit.
#
# Then: `labrig check-config bench.toml` (every mistake is one line naming the key), and
# `labrig doctor` (low voltage only) before the first sweep.
#
"""

SIM_HEAD = """\
# This lab folder runs on labrig's virtual bench (a simulated PXIe-6361, TREK and laser):
# every command works here without hardware. For the real bench, run `labrig init` into
# another folder and answer the questions at the top of its bench.toml.
#
"""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("init", help="write a lab folder (bench.toml, actuators, campaigns, "
                       "recordings) to edit")
    p.add_argument("folder", nargs="?", type=Path, default=Path("."), metavar="DIR",
                   help="the lab folder to write (default: the current folder); it must be "
                   "empty or not exist yet")
    p.add_argument("--sim", action="store_true",
                   help="a virtual-bench lab folder: runs without hardware")
    p.add_argument("--json", action="store_true",
                   help="print {folder, sim, files} as JSON on stdout")
    p.set_defaults(handler=run)


def refusal(folder: Path) -> str | None:
    """Why `folder` cannot become a lab folder, or None."""
    if folder.exists():
        if not folder.is_dir():
            return "is a file; name a new or empty folder"
        try:
            entries = os.listdir(folder)
        except OSError as exc:
            return f"cannot read it ({exc.strerror or exc})"
        if entries:
            return (f"is not empty ({len(entries)} entries, e.g. {sorted(entries)[0]!r}); "
                    "labrig init never overwrites: name a new or empty folder")
        return None
    parent = folder.absolute().parent
    if not parent.is_dir():
        return f"its folder {parent} does not exist"
    return None


def bench_text(sim: bool) -> str:
    """bench.toml of a new lab folder: the shipped file under its head of comments."""
    source = shipped_file("sim.toml") if sim else shipped_file("bench.toml")
    return (SIM_HEAD if sim else BENCH_QUESTIONS) + source.read_text(encoding="utf-8")


def write_lab(folder: Path, sim: bool) -> None:
    """Write the lab folder at `folder` whole, or nothing (ConfigError says why not)."""
    problem = refusal(folder)
    if problem:
        raise ConfigError(f"labrig init: {folder}: {problem}")
    parent = folder.absolute().parent
    try:
        staging = Path(tempfile.mkdtemp(prefix=".labrig-init-", dir=parent))
    except OSError as exc:
        raise ConfigError(
            f"labrig init: {folder}: cannot write in {parent} ({exc.strerror or exc})"
        ) from None
    try:
        (staging / BENCH_FILE).write_text(bench_text(sim), encoding="utf-8")
        for name, shipped in COPIES:
            target = staging / name
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(shipped_file(shipped), target)
        (staging / RECORDINGS).mkdir()
        if folder.exists():
            folder.rmdir()  # empty (checked): the staged folder takes its place
        staging.rename(folder)
    except OSError as exc:
        raise ConfigError(
            f"labrig init: {folder}: {exc.strerror or exc}; nothing written"
        ) from None
    finally:
        if staging.exists():
            shutil.rmtree(staging, ignore_errors=True)
    os.chmod(folder, 0o777 & ~_umask())  # mkdtemp made it private; a lab folder is not


def _umask() -> int:
    current = os.umask(0)
    os.umask(current)
    return current


def run(args: argparse.Namespace) -> int:
    write_lab(args.folder, args.sim)
    if args.json:
        files = sorted(p.relative_to(args.folder).as_posix() for p in args.folder.rglob("*"))
        print_json({"folder": str(args.folder.absolute()), "sim": args.sim, "files": files})
        return 0
    kind = "virtual-bench" if args.sim else "bench"
    print(f"labrig init: wrote the {kind} lab folder {args.folder.absolute()}", file=sys.stderr)
    if args.sim:
        print(f"next: cd {args.folder} && labrig doctor")
    else:
        print(f"next: answer the questions at the top of {args.folder / BENCH_FILE}, then "
              f"`labrig check-config {args.folder / BENCH_FILE}` and `labrig doctor` there")
    return 0
