"""The `labrig` command line: one entry point, a subcommand per job.

Errors a user can act on (bad config, bad values, a request the model cannot answer) are one
line on stderr and exit code 2; nothing prints a traceback for them. A run the hardware or
the disk could not complete is one line and exit 1; SIGINT ends with 130 and another
terminating signal with 128 + its number (SIGTERM 143, SIGHUP 129, SIGQUIT 131), each after
the output was brought to 0 V (docs/measuring.md has the whole table). An
unexpected error is one line too (exit 1); `LABRIG_DEBUG=1` shows its traceback.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import logging
import os
import sys
from collections.abc import Sequence

from labrig.bench.lab_folder import keep_matplotlib_in_the_cache
from labrig.bench.safety import GuardViolation, Terminated
from labrig.cli_support import (
    EXIT_BAD_INPUT,
    EXIT_FAILED,
    OneLineParser,
    command_prog,
    error_line,
)
from labrig.drivers.daq import DaqFault
from labrig.models.errors import ConfigError, ModelError
from labrig.session.errors import StorageError
from labrig.session.provenance import version_text

#: Subcommand modules, each with `register(subparsers)`; imported lazily so that a command
#: needing Qt or h5py does not slow or break the others.
COMMAND_MODULES = (
    "labrig.commands.init",
    "labrig.commands.model",
    "labrig.commands.doctor",
    "labrig.commands.sweep",
    "labrig.commands.track",
    "labrig.commands.campaign",
    "labrig.commands.replay",
    "labrig.commands.export",
    "labrig.commands.check_config",
    "labrig.commands.sim_server",
    "labrig.commands.gui",
    "labrig.commands.bench",
)


class VersionAction(argparse.Action):
    """`--version`: the provenance line (labrig.session.provenance), unwrapped, asked only
    when given (it runs git in a checkout)."""

    def __init__(self, option_strings: Sequence[str], dest: str, help: str | None = None):
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS, help=help)

    def __call__(self, parser: argparse.ArgumentParser, *_: object) -> None:
        print(version_text())
        parser.exit()


def build_parser() -> OneLineParser:
    parser = OneLineParser(
        prog="labrig",
        description="Resonance and stiffness test bench for cylindrical DEAs (Li et al. 2021).",
    )
    parser.add_argument(
        "--version",
        action=VersionAction,
        help="labrig's version, git revision (from a checkout) and its libraries' versions",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=OneLineParser)
    sub.required = True
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    name_commands(parser)
    return parser


def subcommands(parser: argparse.ArgumentParser) -> list[argparse.ArgumentParser]:
    """Every command parser under `parser`, nested ones (`model fit`) included, each once."""
    found: list[argparse.ArgumentParser] = []
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for child in dict.fromkeys(action.choices.values()):
                found += [child, *subcommands(child)]
    return found


def name_commands(parser: argparse.ArgumentParser) -> None:
    """Give each command's namespace its name (`labrig model fit`), which every error line
    starts with: the innermost command's default wins, as argparse applies it last."""
    for child in subcommands(parser):
        child.set_defaults(command_prog=child.prog)


def main(argv: Sequence[str] | None = None) -> int:
    keep_matplotlib_in_the_cache()  # before any command imports matplotlib
    parser = build_parser()
    args = parser.parse_args(argv)
    prog = command_prog(args)
    try:
        return int(args.handler(args) or 0)
    except (ConfigError, ModelError, GuardViolation) as exc:  # refused before any voltage
        print(error_line(prog, exc), file=sys.stderr)
        return EXIT_BAD_INPUT
    except (DaqFault, StorageError) as exc:  # the hardware or the disk could not do it
        print(error_line(prog, exc), file=sys.stderr)
        return EXIT_FAILED
    except BrokenPipeError:  # `labrig … | head`: the reader left; nothing more to say
        _quiet_stdout()
        return EXIT_FAILED
    except KeyboardInterrupt:
        _say(f"{prog}: interrupted (SIGINT)")
        return 130
    except Terminated as exc:
        _say(f"{prog}: terminated ({exc.name}, exit {exc.code})")
        return int(exc.code)  # type: ignore[arg-type]
    except Exception as exc:
        if os.environ.get("LABRIG_DEBUG"):
            raise
        logging.getLogger(__name__).debug("unexpected error", exc_info=True)
        print(
            error_line(prog, f"internal error ({type(exc).__name__}: {exc}); set "
                       "LABRIG_DEBUG=1 for the traceback"),
            file=sys.stderr,
        )
        return EXIT_FAILED


def _say(line: str) -> None:
    """One line on stderr, unless stderr is gone (SIGHUP after the terminal closed): the
    output is at 0 V already and the exit code still tells."""
    with contextlib.suppress(OSError, ValueError):
        print(line, file=sys.stderr)


def _quiet_stdout() -> None:
    """Point stdout at /dev/null, so that the interpreter's own flush at exit does not
    raise a second BrokenPipeError (Python's documented way, `signal` docs)."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
