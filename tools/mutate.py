"""Mutation testing of the modules where a bug costs most, with mutmut (decision 0037).

For each module: copy the checkout (the files git tracks or would track, as they are now)
to a temporary folder laid out as the wheel installs it (`models/` and `drivers/` moved to
`labrig/models` and `labrig/drivers`, decision 0025, so the file path of every module is
its import name, as mutmut assumes), write a `[tool.mutmut]` section that mutates that one
module and runs only its mirrored tests, run `mutmut run` there (one worker, under the
caller's niceness), and read the result of every mutant. A survivor is either listed in
`tests/mutation-equivalents.toml` with the reason it cannot change behaviour, or counted
against the module.

    python tools/mutate.py                      # every module below, in order
    python tools/mutate.py --only codes pll     # the modules whose path contains a word
    python tools/mutate.py --report out/mutation
    python tools/mutate.py --only tracking --sample 200 --seed 1
                                                # a random sample of 200 mutants: an
                                                # estimate of the score, with its interval

Writes `<report>/<module>.md` (every survivor with its diff) and `<report>/summary.json`,
and prints one line per module: mutants, killed, survived (equivalent / not), the score
(killed over the non-equivalent mutants) and the time. Exit code 0 when every module
reached `--min-score` (default 90 %), 1 otherwise, 2 on bad arguments. Not part of CI:
it runs the mirrored tests once per mutant (mutmut forks a warmed-up process for each).

`--sample N` checks a random sample of N of a module's mutants (drawn with `--seed` from
all of them, once mutmut has made them) instead of every one: on a loaded machine a module
of 1000–1700 mutants whose mirrored tests run full tracking sessions takes hours in full.
The score is then an estimate over the sample, printed with its 95 % Wilson interval; the
report says so. A sample chosen after tests were written for its survivors is no longer
random for those tests: check with a fresh seed.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import random
import re
import shutil
import subprocess
import sys
import tempfile
import time
import tomllib
from dataclasses import asdict, dataclass, field
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from mutations import ROOT, checkout_files

EQUIVALENTS = ROOT / "tests" / "mutation-equivalents.toml"

#: module (repository path) → its mirrored tests (tests/… for the module's package)
MODULES: dict[str, tuple[str, ...]] = {
    "labrig/bench/safety.py": (
        "tests/labrig/bench/test_safety.py",
        "tests/labrig/bench/test_guard_properties.py",
        "tests/labrig/bench/test_guard_limits.py",
        "tests/labrig/bench/test_monitor_check.py",
        "tests/labrig/bench/test_stop_control.py",
        "tests/labrig/bench/test_safety_requests.py",
        "tests/labrig/bench/test_signal_routing.py",
    ),
    "labrig/session/codes.py": (
        "tests/labrig/session/test_codes.py",
        "tests/labrig/session/test_format2.py",
    ),
    "labrig/measure/lockin.py": (
        "tests/labrig/measure/test_lockin.py",
        "tests/labrig/measure/test_lockin_transfer.py",
        "tests/labrig/measure/test_lockin_blocks.py",
    ),
    "labrig/measure/pll.py": (
        "tests/labrig/measure/test_pll.py",
        "tests/labrig/measure/test_pll_loop.py",
    ),
    "labrig/measure/shutdown.py": (
        "tests/labrig/measure/test_shutdown.py",
        "tests/labrig/measure/test_doctor_shutdown.py",
        "tests/labrig/measure/test_shutdown_protocol.py",
    ),
    "labrig/measure/tracking.py": (
        "tests/labrig/measure/test_tracking_units.py",
        "tests/labrig/measure/test_tracking.py",
        "tests/labrig/measure/test_tracking_oracles.py",
        "tests/labrig/measure/test_tracking_search.py",
        "tests/labrig/measure/test_tracking_settings.py",
        "tests/labrig/measure/test_tracking_lock_property.py",
    ),
    "labrig/measure/fit.py": (
        "tests/labrig/measure/test_fit.py",
        "tests/labrig/measure/test_fit_quality.py",
        "tests/labrig/measure/test_fit_stated_errors.py",
        "tests/labrig/measure/test_fit_points.py",
        "tests/labrig/measure/test_fit_terms.py",
        "tests/labrig/measure/test_fit_oracles.py",
    ),
    # the in-process tests only: the SIGKILL, follower and subprocess runs of these files
    # take 2-30 s each and reach every writer function (mutmut would rerun them per mutant)
    "labrig/session/store.py": (
        "tests/labrig/session/test_store_oracles.py",
        "tests/labrig/session/test_store_protocol.py",
        "tests/labrig/session/test_store.py::test_round_trip_of_the_documented_layout",
        "tests/labrig/session/test_store.py::test_context_manager_records_the_exit_status",
        "tests/labrig/session/test_store.py::test_never_overwrites_and_refuses_foreign_files",
        "tests/labrig/session/test_store.py::test_a_reader_follows_the_file_while_it_is_written",
        "tests/labrig/session/test_store.py::test_a_failed_last_write_still_marks_the_file_failed",
        "tests/labrig/session/test_store.py::test_an_unwritable_location_is_one_clear_error",
        "tests/labrig/session/test_format2.py::test_a_version_1_file_is_still_read",
        "tests/labrig/session/test_storage_failures.py::"
        "test_a_file_removed_while_recording_is_a_storage_error",
        "tests/labrig/session/test_storage_failures.py::"
        "test_an_append_cut_short_leaves_no_blank_event_row",
        "tests/labrig/session/test_storage_failures.py::test_no_room_to_start_writes_no_file",
        "tests/labrig/session/test_storage_failures.py::"
        "test_a_disk_filling_up_stops_recording_but_still_takes_the_ending",
    ),
    # the trigger tests of test_daqmx_semantics only (every start reaches the triggers),
    # and the one counter test whose AI task is clocked by a counter output
    "drivers/sim/daqmx/triggering.py": (
        "tests/drivers/test_daqmx_reference_trigger.py",
        "tests/drivers/test_daqmx_trigger_oracles.py",
        "tests/drivers/test_daqmx_counters.py::test_a_counter_output_clocks_ao_and_ai",
        *(
            f"tests/drivers/test_daqmx_semantics.py::{name}"
            for name in (
                "test_digital_start_trigger_waits_for_its_edge",
                "test_a_trigger_on_a_terminal_nothing_drives_never_fires",
                "test_retriggerable_acquisition_runs_once_per_edge",
                "test_reference_trigger_keeps_the_pretrigger_samples",
                "test_a_reference_trigger_before_the_pretrigger_samples_is_ignored",
                "test_a_reference_trigger_after_the_first_block_cuts_the_record_there",
                "test_analog_edge_start_trigger_fires_on_the_level_crossing",
            )
        ),
    ),
    # without the two tests that bound a read's wall-clock time (they fail at random on a
    # loaded machine, and mutmut stops at a failing clean run)
    "drivers/sim/daqmx/streams.py": (
        "tests/drivers/test_daqmx_stream_oracles.py",
        "tests/drivers/test_daqmx_stream_edges.py",
        "tests/drivers/test_daqmx_semantics.py",
        "tests/drivers/test_daqmx_reference_trigger.py",
        *(
            arg
            for name in (
                "test_a_read_waiting_for_the_record_lets_another_call_make_the_trigger",
                "test_polling_a_record_before_it_is_complete_reads_nothing_at_once",
            )
            for arg in ("--deselect", f"tests/drivers/test_daqmx_semantics.py::{name}")
        ),
    ),
    "models/harmonic_balance.py": (
        "tests/models/test_harmonic_balance.py",
        "tests/models/test_harmonic_balance_numerics.py",
        "tests/models/test_hb_period_doubling.py",
        "tests/models/test_floquet.py",
        "tests/models/test_hb_floquet.py",
        "tests/models/test_hb_start.py",
        "tests/models/test_hb_peak_orbits.py",
        "tests/models/test_hb_settings.py",
        "tests/models/test_peak_band.py",
        "tests/models/test_harmonic_balance_oracles.py",
        "tests/models/test_harmonic_balance_oracles2.py",
        # the film's limits on a peak, without the two that integrate for 20-40 s each
        *(
            f"tests/models/test_film_limits_of_vibrations.py::{name}"
            for name in (
                "test_a_peak_the_film_survives_carries_no_flag",
                "test_a_peak_above_the_breakdown_voltage_is_flagged_with_the_field",
            )
        ),
    ),
    "models/creep.py": ("tests/models/test_creep.py", "tests/models/test_creep_oracles.py"),
}

#: mutmut's exit codes per mutant (mutmut.stats.status_by_exit_code), grouped
KILLED_CODES = {1, 3, 36, -24, 24, 152, 255, 37}  # a failure, a timeout, a type error
SURVIVED_CODES = {0}
NO_TESTS_CODES = {5, 33}


@dataclass
class Survivor:
    name: str  # mutmut's mutant name: module.x_function__mutmut_N
    function: str  # the function or method it is in (Class.method)
    diff: str
    equivalent: str | None = None  # the reason, when listed as equivalent


@dataclass
class ModuleResult:
    module: str
    mutants: int = 0
    killed: int = 0
    survived: int = 0
    no_tests: int = 0
    other: int = 0
    equivalent: int = 0
    seconds: float = 0.0
    error: str = ""
    survivors: list[Survivor] = field(default_factory=list)
    #: with --sample: how many mutants the module has (`mutants` is then the sample's size)
    sampled_from: int | None = None
    seed: int | None = None

    @property
    def score(self) -> float:
        """Killed over the mutants that are not argued equivalent (no tests = not killed)."""
        counted = self.mutants - self.equivalent
        return self.killed / counted if counted else 1.0

    def interval(self) -> tuple[float, float]:
        """The score's 95 % Wilson interval (for a sample; a full run's score is exact)."""
        n = self.mutants - self.equivalent
        if self.sampled_from is None or n == 0:
            return self.score, self.score
        z, p = 1.96, self.score
        centre = (p + z * z / (2 * n)) / (1 + z * z / n)
        half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
        return max(0.0, centre - half), min(1.0, centre + half)


def installed_path(repo_path: str) -> str:
    """The module's path in the wheel's layout (models/x.py → labrig/models/x.py)."""
    head = repo_path.split("/", 1)[0]
    return f"labrig/{repo_path}" if head in ("models", "drivers") else repo_path


def copy_installed_layout(dest: Path) -> None:
    """The checkout's files (tracked or new, not ignored) in the wheel's layout."""
    for rel in checkout_files():
        target = dest / installed_path(rel)
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / rel, target)


def _toml_list(items: list[str]) -> str:
    return "[" + ", ".join(json.dumps(i) for i in items) + "]"


def configure(copy: Path, module: str, tests: tuple[str, ...]) -> None:
    """Append the `[tool.mutmut]` section: this module only, its mirrored tests only, in
    one process (pyproject's `-n auto` would start a worker per core in every check)."""
    section = "\n".join(
        [
            "",
            "[tool.mutmut]",
            'source_paths = ["labrig"]',
            f"only_mutate = {_toml_list([installed_path(module)])}",
            f"pytest_add_cli_args_test_selection = {_toml_list(list(tests))}",
            'pytest_add_cli_args = ["-n", "0", "-q"]',
            'also_copy = ["configs", "benchmarks", "recordings"]',
            "",
        ]
    )
    with (copy / "pyproject.toml").open("a", encoding="utf-8") as f:
        f.write(section)


def load_equivalents() -> list[dict[str, str]]:
    """The checked-in list of equivalent mutants: module, function, the mutated line, why."""
    if not EQUIVALENTS.is_file():
        return []
    data = tomllib.loads(EQUIVALENTS.read_text(encoding="utf-8"))
    entries = data.get("equivalent", [])
    for i, e in enumerate(entries):
        missing = {"module", "function", "line", "why"} - set(e)
        if missing:
            sys.exit(f"{EQUIVALENTS}: equivalent[{i}] lacks {', '.join(sorted(missing))}")
    return entries


def _added_lines(diff: str, sign: str = "+") -> list[str]:
    return [
        line[1:].strip()
        for line in diff.splitlines()
        if line.startswith(sign) and not line.startswith(sign * 3)
    ]


def _function_of(name: str) -> str:
    """`labrig.bench.safety.x_Guard__command__mutmut_3` → `Guard.command`."""
    tail = name.rsplit(".", 1)[-1]
    tail = re.sub(r"__mutmut_\d+$", "", tail)
    if tail.startswith("xǁ"):  # mutmut names a method xǁClassǁmethod
        return ".".join(p for p in tail[2:].split("ǁ") if p)
    return tail[2:] if tail.startswith("x_") else tail


def _log_text(out: str) -> str:
    """mutmut's output without its spinner frames (one line per carriage return)."""
    lines = out.replace("\r", "\n").splitlines()
    return "\n".join(
        line
        for line in lines
        if not line.startswith(("⠋", "⠙", "⠹", "⠸", "⠼", "⠴", "⠦", "⠧", "⠇", "⠏"))
    )


#: a mutant name no module has: `mutmut run` with it makes the mutants and the test stats,
#: then stops (nothing matches), so the names can be drawn from
_NO_MUTANT = "labrig_mutate_lists_the_mutants_only"


def _meta_codes(copy: Path, module: str) -> dict[str, int | None] | None:
    meta = copy / "mutants" / (installed_path(module) + ".meta")
    if not meta.is_file():
        return None
    return json.loads(meta.read_text(encoding="utf-8"))["exit_code_by_key"]


def run_module(
    module: str,
    tests: tuple[str, ...],
    equivalents: list[dict[str, str]],
    log: Path,
    sample: int = 0,
    seed: int = 0,
) -> ModuleResult:
    result = ModuleResult(module)
    mutmut = shutil.which("mutmut") or str(Path(sys.executable).with_name("mutmut"))
    with tempfile.TemporaryDirectory(prefix="labrig-mutmut-") as tmp:
        copy = Path(tmp)
        copy_installed_layout(copy)
        configure(copy, module, tests)
        # exists before Python starts: a PYTHONPATH folder missing then is never searched
        (copy / "mutants").mkdir()
        env = dict(
            os.environ,
            # the mutated copy first, for the tests' own subprocesses too
            PYTHONPATH=str(copy / "mutants"),
            QT_QPA_PLATFORM="offscreen",
            MPLBACKEND="Agg",
            OMP_NUM_THREADS="1",
            OPENBLAS_NUM_THREADS="1",
        )
        start = time.monotonic()
        chosen: list[str] = []
        listed = ""
        if sample > 0:
            # make the mutants and the stats, then draw the sample from all the names
            first = subprocess.run(
                [mutmut, "run", "--max-children", "1", _NO_MUTANT],
                cwd=copy,
                env=env,
                capture_output=True,
                text=True,
            )
            listed = first.stdout + "\n" + first.stderr
            names = sorted(_meta_codes(copy, module) or {})
            if not names:
                tail = listed.strip().splitlines()[-15:]
                result.error = "mutmut made no mutants: " + " | ".join(tail)
                return result
            chosen = sorted(random.Random(seed).sample(names, min(sample, len(names))))
            result.sampled_from, result.seed = len(names), seed
        done = subprocess.run(
            [mutmut, "run", "--max-children", "1", *chosen],
            cwd=copy,
            env=env,
            capture_output=True,
            text=True,
        )
        result.seconds = time.monotonic() - start
        log.parent.mkdir(parents=True, exist_ok=True)
        log.write_text(_log_text(listed + done.stdout + "\n" + done.stderr), encoding="utf-8")
        codes = _meta_codes(copy, module)
        if codes is None:
            tail = (done.stdout + done.stderr).strip().splitlines()[-15:]
            result.error = "mutmut did not run: " + " | ".join(tail)
            return result
        if chosen:
            codes = {name: codes.get(name) for name in chosen}
        if codes and all(c is None for c in codes.values()):
            tail = (done.stdout + done.stderr).replace("\r", "\n").strip().splitlines()[-5:]
            result.error = "no mutant was checked: " + " | ".join(tail)
            result.mutants = len(codes)
            return result
        for name, code in sorted(codes.items()):
            result.mutants += 1
            if code in KILLED_CODES:
                result.killed += 1
                continue
            if code in NO_TESTS_CODES:
                result.no_tests += 1
            elif code in SURVIVED_CODES:
                result.survived += 1
            else:
                result.other += 1
            survivor = Survivor(name, _function_of(name), "")
            result.survivors.append(survivor)
        diffs = _diffs(copy, env, installed_path(module), [s.name for s in result.survivors])
        for survivor in result.survivors:
            survivor.diff = diffs.get(survivor.name, "(no diff)")
            added = _added_lines(survivor.diff)
            removed = _added_lines(survivor.diff, "-")
            for e in equivalents:
                if (
                    e["module"] == module
                    and e["function"] == survivor.function
                    and e["line"].strip() in added
                    # a line as plain as "None," needs the line it replaced to say which
                    and ("replaces" not in e or e["replaces"].strip() in removed)
                ):
                    survivor.equivalent = e["why"]
                    result.equivalent += 1
                    break
    return result


_DIFFS = """
import json, sys
from pathlib import Path
from mutmut.mutation.diff_apply import get_diff_for_mutant
path, names = sys.argv[1], json.load(sys.stdin)
print(json.dumps({n: get_diff_for_mutant(n, path=Path(path)) for n in names}))
"""


def _diffs(copy: Path, env: dict[str, str], path: str, names: list[str]) -> dict[str, str]:
    """Each mutant's diff, from mutmut's own function, in one process (`mutmut show` per
    mutant would start an interpreter for each)."""
    if not names:
        return {}
    done = subprocess.run(
        [sys.executable, "-c", _DIFFS, path],
        cwd=copy,
        env=env,
        input=json.dumps(names),
        capture_output=True,
        text=True,
    )
    if done.returncode != 0:
        return {n: f"(diff failed: {done.stderr.strip().splitlines()[-1:]})" for n in names}
    return json.loads(done.stdout)


def write_report(results: list[ModuleResult], folder: Path) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    for r in results:
        lines = [
            f"# Mutation report: {r.module}",
            "",
            f"mutants {r.mutants}, killed {r.killed}, survived {r.survived}, "
            f"no tests {r.no_tests}, other {r.other}, equivalent {r.equivalent}, "
            f"score {r.score:.1%} ({r.seconds:.0f} s)",
            "",
        ]
        if r.sampled_from is not None:
            low, high = r.interval()
            lines += [
                f"A random sample (seed {r.seed}) of {r.mutants} of the module's "
                f"{r.sampled_from} mutants: the score is an estimate, 95 % interval "
                f"{low:.1%} … {high:.1%}.",
                "",
            ]
        if r.error:
            lines += [r.error, ""]
        for s in r.survivors:
            state = f"equivalent: {s.equivalent}" if s.equivalent else "NOT KILLED"
            lines += [f"## {s.name} ({s.function}): {state}", "", "```diff", s.diff, "```", ""]
        stem = r.module.replace("/", "_").removesuffix(".py")
        (folder / f"{stem}.md").write_text("\n".join(lines), encoding="utf-8")
    summary = [asdict(r) | {"score": r.score, "interval": r.interval()} for r in results]
    (folder / "summary.json").write_text(json.dumps(summary, indent=1), encoding="utf-8")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--only", nargs="*", default=[], help="modules whose path has a word")
    parser.add_argument("--report", default="out/mutation", help="folder for the reports")
    parser.add_argument("--min-score", type=float, default=0.9)
    parser.add_argument(
        "--sample",
        type=int,
        default=0,
        help="check a random sample of this many mutants per module",
    )
    parser.add_argument("--seed", type=int, default=0, help="the sample's seed")
    args = parser.parse_args(argv)
    if args.sample < 0:
        print(
            f"mutate: --sample {args.sample}: must be a count of mutants >= 0 (0: all)",
            file=sys.stderr,
        )
        return 2
    chosen = [m for m in MODULES if not args.only or any(w in m for w in args.only)]
    if not chosen:
        print(
            f"mutate: no module matches {args.only}; modules: {', '.join(MODULES)}", file=sys.stderr
        )
        return 2
    equivalents = load_equivalents()
    results = []
    print(
        f"{'module':<34} {'mutants':>7} {'killed':>6} {'surv':>5} {'equiv':>5} "
        f"{'score':>6} {'time':>7}"
    )
    for module in chosen:
        stem = module.replace("/", "_").removesuffix(".py")
        r = run_module(
            module,
            MODULES[module],
            equivalents,
            ROOT / args.report / f"{stem}.log",
            args.sample,
            args.seed,
        )
        results.append(r)
        not_killed = r.mutants - r.killed
        sampled = ""
        if r.sampled_from is not None:
            low, high = r.interval()
            sampled = f"  sample of {r.sampled_from}, 95 % {low:.1%} … {high:.1%}"
        print(
            f"{module:<34} {r.mutants:>7} {r.killed:>6} {not_killed:>5} {r.equivalent:>5} "
            f"{r.score:>6.1%} {r.seconds:>6.0f}s{sampled}  {r.error}",
            flush=True,
        )
        write_report(results, ROOT / args.report)
    return 0 if all(r.score >= args.min_score and not r.error for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
