"""The command line speaks one dialect (decision 0043), checked over every subcommand's
parser, nested ones (`model fit`, `model response`) included.

The expected values here are the decision's tables, written down independently of the
parsers: the vocabulary of concepts and their one spelling, which `--out` is a FILE and
which a DIR, the units a physical flag ends in, every old spelling and its new one. A
flag added later that breaks a convention, or a command added without a place in these
tables, fails here until the decision says what it is.
"""

from __future__ import annotations

import argparse
import json
import re

import pytest

from labrig.cli import build_parser, main, subcommands

PARSER = build_parser()
#: Every command that runs (a parser with a handler, not a group such as `model`), by name.
COMMANDS: dict[str, argparse.ArgumentParser] = {
    p.prog.removeprefix("labrig "): p
    for p in subcommands(PARSER)
    if not any(isinstance(a, argparse._SubParsersAction) for a in p._actions)
}

#: The commands the decision classifies; a new one must be added to its tables.
EXPECTED_COMMANDS = {
    "init", "doctor", "sweep", "track", "campaign", "replay", "export", "check-config",
    "sim-server", "gui", "bench", "model equilibrium", "model resonance", "model response",
    "model compare", "model scene", "model study", "model fit",
}

#: `--out` names one file for these commands ...
OUT_FILE = {"sweep", "track", "export", "model response", "model fit"}
#: ... and a folder the command writes several files into for these.
OUT_DIR = {"campaign", "model compare", "model study"}

#: Commands that print no result to make JSON of: a window, and a server that runs until
#: stopped (its start line is the one NI's tools wait for).
NO_RESULT = {"gui", "sim-server"}

#: Spellings of an agreed concept that are not its one name (the concept's name after ->).
SYNONYMS = {
    "--bench": "--config", "--bench-file": "--config", "--config-file": "--config",
    "--csv": "--out", "--output": "--out", "--out-dir": "--out", "--output-dir": "--out",
    "-o": "--out", "--as-json": "--json", "--format": "--json",
    "--dc": "--dc-V", "--ac": "--ac-V", "--hold": "--hold-s", "--start": "--start-Hz",
    "--stop": "--stop-Hz", "--from": "--from-s", "--to": "--to-s", "--run-for": "--run-for-s",
    "--bandwidth": "--bandwidth-Hz", "--band": "--band-Hz",
}

#: The unit a physical flag's name ends in, and the metavars that unit's values go by.
UNITS = {"-V": {"VOLTS", "LIST"}, "-Hz": {"HZ", "HZ,HZ,…"}, "-s": {"SECONDS"}}

#: Numeric flags that are no physical quantity, so carry no unit: what each one is.
DIMENSIONLESS = {
    "--points": "a count of frequencies",
    "--windows-per-block": "a count of loop updates per DAQ block",
    "--damping": "a damping ratio",
    "--grid-damping": "a damping ratio",
    "--amplitude": "a stretch amplitude",
    "--phase-weight": "the weight s of the paper's phase average",
    "--speed": "a multiple of real time",
    "--port": "a TCP port number",
    "--walkers": "a count of MCMC walkers",
    "--chain-steps": "a count of MCMC steps per walker",
    "--processes": "a count of processes",
}

#: Every spelling renamed by the decision, per command: old -> new.
RENAMED = {
    "sweep": {"--dc": "--dc-V", "--ac": "--ac-V", "--start": "--start-Hz", "--stop": "--stop-Hz"},
    "track": {"--ac": "--ac-V", "--hold": "--hold-s", "--bandwidths": "--bandwidths-Hz"},
    "export": {"--from": "--from-s", "--to": "--to-s", "--csv": "--out"},
    "check-config": {"--bench": "--config"},
    "gui": {"--run-for": "--run-for-s"},
    "model equilibrium": {"--dc": "--dc-V"},
    "model resonance": {"--dc": "--dc-V", "--ac": "--ac-V", "--s": "--phase-weight"},
    "model response": {"--dc": "--dc-V", "--ac": "--ac-V", "--start": "--start-Hz",
                       "--stop": "--stop-Hz", "--csv": "--out"},
    "model compare": {"--dc": "--dc-V", "--ac": "--ac-V", "--grid-dc": "--grid-dc-V",
                      "--grid-ac": "--grid-ac-V"},
    "model scene": {"--dc": "--dc-V", "--ac": "--ac-V"},
}


def flags(parser: argparse.ArgumentParser) -> dict[str, argparse.Action]:
    return {s: a for a in parser._actions for s in a.option_strings}


def mentions(text: str, flag: str) -> bool:
    """Does `text` hold `flag` as a whole flag (`--dc` is not in `--dc-V`)?"""
    return re.search(rf"(?<![\w-]){re.escape(flag)}(?![\w-])", text) is not None


def is_numeric(action: argparse.Action) -> bool:
    """Does the flag take a number (or a list of numbers)? Asked of its converter."""
    if action.type is None or action.nargs == 0:
        return False
    try:
        value = action.type("1")
    except (argparse.ArgumentTypeError, ValueError, TypeError):
        return False
    if isinstance(value, tuple):
        return bool(value) and all(isinstance(v, int | float) for v in value)
    return isinstance(value, int | float) and not isinstance(value, bool)


def test_the_walk_finds_every_command_nested_ones_included() -> None:
    assert set(COMMANDS) == EXPECTED_COMMANDS
    assert OUT_FILE | OUT_DIR | NO_RESULT <= EXPECTED_COMMANDS
    assert set(RENAMED) <= EXPECTED_COMMANDS


@pytest.mark.parametrize("name", sorted(EXPECTED_COMMANDS))
def test_no_flag_is_another_spelling_of_an_agreed_concept(name: str) -> None:
    used = set(flags(COMMANDS[name]))
    wrong = {f"{f} (say {SYNONYMS[f]})" for f in used & set(SYNONYMS)}
    assert not wrong, f"labrig {name}: {sorted(wrong)}"


@pytest.mark.parametrize("name", sorted(EXPECTED_COMMANDS))
def test_the_bench_file_is_config_file(name: str) -> None:
    """Every command that reads a bench TOML takes it as `--config FILE`."""
    action = flags(COMMANDS[name]).get("--config")
    if action is not None:
        assert action.metavar == "FILE" and "bench TOML" in (action.help or "")
    text = COMMANDS[name].format_help()
    assert "bench TOML" not in text or action is not None, f"labrig {name} reads a bench elsewhere"


@pytest.mark.parametrize("name", sorted(EXPECTED_COMMANDS))
def test_out_is_a_file_or_a_folder_as_its_family_says(name: str) -> None:
    action = flags(COMMANDS[name]).get("--out")
    if name not in OUT_FILE | OUT_DIR:
        assert action is None, f"labrig {name} has --out but no family"
        return
    kind = "FILE" if name in OUT_FILE else "DIR"
    assert action is not None, f"labrig {name} writes its output without --out"
    assert action.metavar == kind, (name, action.metavar)
    assert kind in (action.help or ""), f"labrig {name} --help does not say --out is a {kind}"
    assert f"--out {kind}" in COMMANDS[name].format_help()


@pytest.mark.parametrize("name", sorted(EXPECTED_COMMANDS - NO_RESULT))
def test_every_command_that_prints_a_result_has_json(name: str) -> None:
    action = flags(COMMANDS[name]).get("--json")
    assert action is not None and action.nargs == 0 and "JSON" in (action.help or "")


@pytest.mark.parametrize("name", sorted(EXPECTED_COMMANDS))
def test_a_physical_number_says_its_unit_in_the_flag(name: str) -> None:
    """A flag taking a physical quantity ends in its SI unit (`--dc-V`, `--hold-s`,
    `--start-Hz`), its metavar naming the same unit; a dimensionless number is one of the
    decision's listed ones."""
    problems = []
    for flag, action in flags(COMMANDS[name]).items():
        if not flag.startswith("--") or action.help == argparse.SUPPRESS:
            continue
        unit = next((u for u in UNITS if flag.endswith(u)), None)
        if unit is not None:
            if action.metavar not in UNITS[unit]:
                problems.append(f"{flag} {action.metavar} (say {' or '.join(UNITS[unit])})")
        elif is_numeric(action) and flag not in DIMENSIONLESS:
            problems.append(f"{flag} takes a number but names no unit")
    assert not problems, f"labrig {name}: {problems}"


def _argv_for(parser: argparse.ArgumentParser, flag: str, value: str) -> list[str]:
    """A command line the parser accepts: `flag value` and every required argument."""
    words: list[str] = []
    for action in parser._actions:
        sample = str(next(iter(action.choices)) if action.choices else "1")
        if not action.option_strings and not isinstance(action, argparse._SubParsersAction):
            words.append(sample)
        elif action.required and flag not in action.option_strings:
            words += [action.option_strings[0], sample]
    return [*words, flag, value]


@pytest.mark.parametrize(
    ("name", "old", "new"),
    [(name, old, new) for name, table in RENAMED.items() for old, new in table.items()],
)
def test_an_old_spelling_is_hidden_warns_once_and_still_works(
    name: str, old: str, new: str, capsys: pytest.CaptureFixture[str]
) -> None:
    parser = COMMANDS[name]
    help_text = parser.format_help()
    assert mentions(help_text, new) and not mentions(help_text, old)
    assert old not in flags(parser)  # not an argument at all: --help cannot show it
    value = "1"
    expected = parser.parse_args(_argv_for(parser, new, value))
    assert capsys.readouterr().err == ""
    got = parser.parse_args(_argv_for(parser, old, value))
    assert vars(got) == vars(expected)
    assert capsys.readouterr().err == (
        f"labrig {name}: warning: {old} is deprecated, use {new}\n"
    )
    assert vars(parser.parse_args(_argv_for(parser, f"{old}={value}", "")[:-1])) == vars(expected)


def test_every_renamed_spelling_is_in_the_decision_table() -> None:
    """No command keeps an old spelling the decision does not list (or lacks one it does)."""
    kept = {name: dict(getattr(p, "renamed", {})) for name, p in COMMANDS.items()}
    assert {n: t for n, t in kept.items() if t} == RENAMED


def test_an_old_spelling_works_end_to_end_through_main(
    capsys: pytest.CaptureFixture[str],
) -> None:
    """`labrig model equilibrium --dc 2150` answers as `--dc-V 2150` does, with one line
    on stderr saying what to type instead."""
    assert main(["model", "equilibrium", "--dc-V", "2150", "--json"]) == 0
    new = capsys.readouterr()
    assert main(["model", "equilibrium", "--dc", "2150", "--json"]) == 0
    old = capsys.readouterr()
    assert json.loads(old.out) == json.loads(new.out) and new.err == ""
    assert old.err == "labrig model equilibrium: warning: --dc is deprecated, use --dc-V\n"


def test_words_after_a_double_dash_are_not_rewritten() -> None:
    parser = COMMANDS["check-config"]
    assert parser.parse_args(["--", "--bench"]).files[0].name == "--bench"


@pytest.mark.parametrize("name", sorted(EXPECTED_COMMANDS))
def test_a_usage_error_is_one_line_under_the_commands_name(
    name: str, capsys: pytest.CaptureFixture[str]
) -> None:
    """An unknown flag (or a missing required argument before it), through main():
    `labrig <command>: error: ...` on one line, exit 2."""
    with pytest.raises(SystemExit) as ended:
        main([*name.split(), "--no-such-flag"])
    assert ended.value.code == 2
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"labrig {name}: error: "), lines
    assert lines[0].count("error:") == 1


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["model", "equilibrium", "--dc-V", "-5"], "--dc-V -5: must be >= 0 V"),
        (["model", "response", "--ac-V", "150", "--start-Hz", "250", "--stop-Hz", "240"],
         "--stop-Hz 240 must be above --start-Hz 250"),
        (["sweep", "--sim", "--dc-V", "2150", "--ac-V", "150", "--points", "5",
          "--mode", "adaptive"], "--points sets the grid of a uniform sweep"),
        (["track", "--sim", "--ac-V", "100", "--steps", "1500"], "--steps needs --hold-s"),
        (["check-config", "no-such-file.toml"], "no-such-file.toml"),
        (["sweep", "--config", "no-such-bench.toml", "--dc-V", "1", "--ac-V", "1"],
         "no-such-bench.toml"),
    ],
)
def test_a_refusal_is_one_line_under_the_commands_name(
    argv: list[str], needle: str, capsys: pytest.CaptureFixture[str]
) -> None:
    """A value the command refuses (not argparse): the same prefix, once, never the old
    `labrig: error: labrig sweep: ...`."""
    assert main(argv) == 2
    lines = capsys.readouterr().err.splitlines()
    prog = "labrig " + " ".join(argv[:2] if argv[0] == "model" else argv[:1])
    errors = [line for line in lines if "error" in line]
    assert len(errors) == 1 and errors[0].startswith(f"{prog}: error: "), lines
    assert needle in errors[0] and errors[0].count("labrig") == 1, errors[0]
