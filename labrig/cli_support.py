"""Shared CLI plumbing: an argument parser whose errors are one line, exit codes, and the
old spellings of renamed flags (decision 0043).

Exit codes (architecture.md): 0 success, 1 a run that failed, 2 bad input.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, NoReturn

if TYPE_CHECKING:
    from labrig.bench.config import BenchConfig
    from labrig.bench.lab_folder import BenchChoice

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_BAD_INPUT = 2


class OneLineParser(argparse.ArgumentParser):
    """argparse, but a usage error is a single line on stderr and exit code 2, and a flag
    renamed in this release still works under its old spelling (`renamed`)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        #: old spelling -> new spelling of this command's renamed flags (decision 0043)
        self.renamed: dict[str, str] = {}

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message} (see {self.prog} --help)\n")

    def parse_args(  # type: ignore[override]
        self, args: Sequence[str] | None = None, namespace: argparse.Namespace | None = None
    ) -> argparse.Namespace:
        """argparse's, but words no command knows are refused under the command's own name
        (`labrig doctor: error: unrecognized arguments: ...`), not the top parser's."""
        parsed, extra = self.parse_known_args(args, namespace)
        if extra:
            prog = str(getattr(parsed, "command_prog", self.prog))
            self.exit(
                EXIT_BAD_INPUT,
                f"{prog}: error: unrecognized arguments: {' '.join(extra)} (see {prog} --help)\n",
            )
        return parsed

    def parse_known_args(  # type: ignore[override]
        self, args: Sequence[str] | None = None, namespace: argparse.Namespace | None = None
    ) -> tuple[argparse.Namespace, list[str]]:
        words = list(sys.argv[1:] if args is None else args)
        return super().parse_known_args(self._modernised(words), namespace)

    def _modernised(self, words: list[str]) -> list[str]:
        """`words` with every old spelling of a renamed flag replaced by the new one (also
        `--old=VALUE`), each old spelling warned about once on stderr. Words after `--` are
        values, left alone. The old spellings are not arguments of the parser, so `--help`
        never shows them."""
        if not self.renamed:
            return words
        out: list[str] = []
        warned: set[str] = set()
        for i, word in enumerate(words):
            if word == "--":
                return out + words[i:]
            flag, eq, value = word.partition("=")
            new = self.renamed.get(flag) if word.startswith("--") else None
            if new is None:
                out.append(word)
                continue
            if flag not in warned:
                warned.add(flag)
                print(f"{self.prog}: warning: {flag} is deprecated, use {new}", file=sys.stderr)
            out.append(new + eq + value)
        return out


def renamed(parser: argparse.ArgumentParser, old: str, new: str) -> None:
    """Accept `old`, the previous spelling of the flag `new`, for one release: hidden from
    --help, it prints one deprecation line and works as `new` (decision 0043)."""
    if not isinstance(parser, OneLineParser):
        raise TypeError(f"{parser.prog}: renamed flags need a OneLineParser")
    if not any(new in action.option_strings for action in parser._actions):
        raise ValueError(f"{parser.prog}: {new} is not one of its flags")
    parser.renamed[old] = new


def error_line(prog: str, message: object, kind: str = "error") -> str:
    """`labrig sweep: error: MESSAGE`, the one prefix every error has (decision 0043). A
    message that already names the command (`labrig sweep: ...`, or the bare `labrig: `)
    is not prefixed twice."""
    text = str(message)
    for prefix in (f"{prog}: ", "labrig: "):
        if text.startswith(prefix):
            text = text[len(prefix):]
            break
    return f"{prog}: {kind}: {text}"


def command_prog(args: argparse.Namespace) -> str:
    """The command a parsed command line ran, as its messages name it (`labrig model fit`)."""
    return str(getattr(args, "command_prog", "labrig"))


def say_error(args: argparse.Namespace, message: object) -> None:
    """One error line on stderr, under the command's prefix."""
    print(error_line(command_prog(args), message), file=sys.stderr)


def positive_float(text: str) -> float:
    value = finite_float(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"{text!r} must be a number > 0")
    return value


def nonnegative_float(text: str) -> float:
    value = finite_float(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"{text!r} must be a number >= 0")
    return value


def damping_ratio(text: str) -> float:
    """A viscous damping ratio ζ in [0, 1): the actuator is underdamped (it resonates)."""
    value = finite_float(text)
    if not 0 <= value < 1:
        raise argparse.ArgumentTypeError(
            f"{text!r} must be a damping ratio in [0, 1) (1 and above do not resonate)"
        )
    return value


def finite_float(text: str) -> float:
    """A finite number, read strictly: no underscores ("1_000"), spaces or hex."""
    from labrig.models.config_reader import decimal

    try:
        value = decimal(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if value != value or value in (float("inf"), float("-inf")):
        raise argparse.ArgumentTypeError(f"{text!r} must be a finite number")
    return value


def whole_number(text: str) -> int:
    """A whole number, read strictly (digits and a sign: no "1_000", "2.0" or spaces)."""
    from labrig.models.config_reader import whole

    try:
        return whole(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None


def float_list(text: str) -> tuple[float, ...]:
    """A comma-separated list of finite numbers: '1150,2150,3150'."""
    try:
        return tuple(finite_float(part.strip()) for part in text.split(",") if part.strip())
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(f"{text!r} must be numbers separated by commas") from None


def print_json(obj: Any) -> None:
    json.dump(obj, sys.stdout, indent=2, allow_nan=False)
    sys.stdout.write("\n")


def print_table(rows: list[tuple[str, str]], title: str | None = None) -> None:
    """A two-column, human-readable table."""
    if title:
        print(title)
    width = max(len(k) for k, _ in rows)
    for key, value in rows:
        print(f"  {key:<{width}}  {value}")


def add_bench_arguments(parser: argparse.ArgumentParser, faults: bool = True) -> None:
    """--config FILE | --sim, and --fault KIND@SECONDS for the virtual bench."""
    group = parser.add_mutually_exclusive_group()
    group.add_argument(
        "--config",
        metavar="FILE",
        help="bench TOML (default: bench.toml in the current folder, in $LABRIG_HOME or in "
        "the user config folder; else the virtual bench)",
    )
    group.add_argument(
        "--sim",
        action="store_true",
        help="the virtual bench shipped with labrig: no hardware needed",
    )
    if faults:
        parser.add_argument(
            "--fault",
            action="append",
            default=[],
            type=fault_argument,
            metavar="KIND@SECONDS",
            help="virtual bench only: inject a fault (laser-alarm, interlock-open, overcurrent, "
            "monitor-offset, buffer-overrun, output-underrun, …) at that time",
        )


def fault_argument(text: str) -> tuple[str, float]:
    from labrig.drivers.sim.faults import parse_fault

    try:
        return parse_fault(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def bench_choice(args: argparse.Namespace) -> BenchChoice:
    """The bench file the arguments name: --config FILE, --sim, or the lab folder's
    bench.toml (labrig.bench.lab_folder); found once per command."""
    from labrig.bench.lab_folder import choose_bench

    choice = getattr(args, "_bench_choice", None)
    if choice is None:
        choice = choose_bench(args.config, bool(getattr(args, "sim", False)))
        args._bench_choice = choice
    return choice


def bench_config_path(args: argparse.Namespace) -> str:
    """The path of the bench file `bench_choice` picks."""
    return str(bench_choice(args).path)


def load_chosen_bench(args: argparse.Namespace) -> BenchConfig:
    """Load the bench file `bench_choice` picks; one line on stderr says which file it was
    when the command line did not name it (a lab folder's bench.toml, or the virtual bench
    when none was found). An error in the file is its own one line instead."""
    from labrig.bench.config import load_bench

    choice = bench_choice(args)
    config = load_bench(choice.path)
    if choice.how not in ("--config", "--sim"):
        print(choice.line(), file=sys.stderr)
    return config


def output_problem(path: Path, *, folder: bool, make_parents: bool = False) -> str | None:
    """Why the command cannot create `path` (a file, or with `folder` a folder), or None.

    Checked before any voltage, so a run never starts only to fail at its first write: the
    name must fit the file system, the path must not exist (a folder may, to hold new
    files), the folder it goes in must exist (with `make_parents`, its nearest existing
    ancestor) and be writable. Writability is probed with an anonymous temporary file,
    which leaves nothing behind and also catches a read-only file system.
    """
    where = path.parent if str(path.parent) else Path(".")
    try:
        if make_parents:
            while not where.exists() and where != where.parent:
                where = where.parent
        name_max = _pathconf(where, "PC_NAME_MAX", 255)
        if len(os.fsencode(path.name)) > name_max:
            return f"the name is {len(path.name)} characters; the file system allows {name_max}"
        path_max = _pathconf(where, "PC_PATH_MAX", 4096)
        if len(os.fsencode(str(path.absolute()))) >= path_max:
            return f"the path is longer than the file system's {path_max} bytes"
        if path.is_symlink():
            return "is a symbolic link (a session is always a new file: name a new path)"
        if path.exists():
            if not folder:
                from labrig.output_file import kind_of

                kind = "a file" if path.is_file() else kind_of(path.stat().st_mode)
                return f"is {kind} that exists already (sessions are never overwritten)"
            if not path.is_dir():
                return "is a file, not a folder"
            where = path
        elif not where.exists():
            return f"its folder {where} does not exist"
        elif not where.is_dir():
            return f"{where} is a file, not a folder"
        tempfile.TemporaryFile(dir=where).close()
    except OSError as exc:
        return f"cannot write there ({exc.strerror or exc})"
    return None


def _pathconf(where: Path, name: str, default: int) -> int:
    try:
        return os.pathconf(where, name)
    except (OSError, ValueError, AttributeError):
        return default


def clock_note(config: BenchConfig) -> str:
    """How the virtual bench's clock ran, said beside a wall time whenever it was not the
    card's real time (measurement time and wall time then differ)."""
    if config.backend == "sim" and not config.paced:
        return " (the virtual bench's clock runs as fast as the program reads)"
    return ""
