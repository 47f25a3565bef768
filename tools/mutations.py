"""Re-check the mutation table in docs/testing.md: each realistic bug must fail its guard.

For every mutation: copy the checkout (the files git tracks, as they are in the working
tree) to a temporary folder, run the guarding tests there (they must pass), put the bug in
(an exact text replacement that must match exactly once), and run them again (they must
fail). A mutation whose text no longer matches is reported as "stale": the code moved, so
update the mutation rather than trust an old result.

    python tools/mutations.py                  # every mutation against its guarding tests
    python tools/mutations.py --only creep     # the mutations whose name contains "creep"
    python tools/mutations.py --suite --tests-from main
                                               # the whole suite of another revision
                                               # against each mutant: which bugs it missed
    python tools/mutations.py --suite tests/labrig tests/drivers --tests-from main
                                               # the same, on part of the suite

Not part of CI (each mutation runs pytest twice). Exit code 0 when every mutation was
caught (or, with --suite, always: the table is the result), 1 otherwise. With --suite the
suite runs once without any bug first; tests that fail then (timing on a loaded machine)
are not credited to a mutant.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
import tomllib
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


@dataclass(frozen=True)
class Mutation:
    """One deliberate bug: replace `before` (found exactly once in `path`) by `after`."""

    name: str
    bug: str
    path: str
    before: str
    after: str
    guards: tuple[str, ...]  # pytest node ids that must fail with the bug in


LOCKIN = "labrig/measure/lockin.py"
MEASUREMENT = "labrig/measure/measurement.py"
T_LOCKIN = "tests/labrig/measure/test_lockin.py"
T_PREDICTION = "tests/labrig/measure/test_measurement_prediction.py"
T_GUARD = "tests/labrig/bench/test_guard_properties.py"
T_TRACK = "tests/labrig/measure/test_tracking_oracles.py"
T_REF = "tests/drivers/test_daqmx_reference_trigger.py"
T_CODES = "tests/labrig/session/test_codes.py"

MUTATIONS: tuple[Mutation, ...] = (
    Mutation(
        "lockin-start-index",
        "the lock-in ignores the block's start index (every block taken as t = 0)",
        LOCKIN,
        "design = _design(n, start_index, sample_rate_Hz, freq_hz)",
        "design = _design(n, 0, sample_rate_Hz, freq_hz)",
        (f"{T_LOCKIN}::test_phase_is_referred_to_the_absolute_sample_index",),
    ),
    Mutation(
        "lockin-stderr-dof",
        "the lock-in's standard error uses the wrong degrees of freedom (ddof = 0)",
        LOCKIN,
        "axis=0, ddof=1) / math.sqrt(blocks)",
        "axis=0, ddof=0) / math.sqrt(blocks)",
        (f"{T_LOCKIN}::test_stderr_variance_matches_white_noise_theory",),
    ),
    Mutation(
        "fit-no-chi2-widening",
        "the fit's covariance is not widened by the reduced χ²",
        "labrig/measure/fit.py",
        "cov = np.linalg.inv(stage.jac.T @ stage.jac) * max(chi2, 1.0)",
        "cov = np.linalg.inv(stage.jac.T @ stage.jac)",
        (
            "tests/labrig/measure/test_fit.py"
            "::test_errors_widen_by_chi2_when_the_stated_errors_are_too_small",
        ),
    ),
    Mutation(
        "plant-bandwidth-15pct",
        "the virtual amplifier's bandwidth is 15 % low",
        "drivers/sim/plant.py",
        "math.exp(-2 * math.pi * spec.bandwidth_hz * self._dt)",
        "math.exp(-2 * math.pi * 0.85 * spec.bandwidth_hz * self._dt)",
        ("tests/drivers/test_plant.py::test_amplifier_bandwidth_is_the_datasheet_figure",),
    ),
    Mutation(
        "trek-preset-bandwidth-15pct",
        "the 20/20C preset's bandwidth is 15 % high",
        "drivers/trek.py",
        "bandwidth_hz=7.5e3,",
        "bandwidth_hz=8.625e3,",
        (
            "tests/drivers/test_trek.py::test_presets_carry_the_datasheet_values",
            "tests/drivers/test_trek.py::test_the_bandwidth_check_sits_at_the_datasheet_figures",
        ),
    ),
    Mutation(
        "trek-check-bandwidth-15pct",
        "the feasibility check allows 15 % above the large-signal bandwidth",
        "drivers/trek.py",
        "if top_hz > spec.bandwidth_hz:",
        "if top_hz > 1.15 * spec.bandwidth_hz:",
        ("tests/drivers/test_trek.py::test_the_bandwidth_check_sits_at_the_datasheet_figures",),
    ),
    Mutation(
        "settle-check-bypassed",
        "the engine's data-driven settling check is bypassed (first window taken)",
        "labrig/measure/engine.py",
        "if previous is not None and abs(amp - previous) <= req.converge_tol * max(amp, 1e-30):",
        "if True:",
        (
            "tests/labrig/measure/test_engine_settling.py"
            "::test_a_point_is_measured_only_after_the_ring_up_has_settled",
        ),
    ),
    Mutation(
        "creep-sign-resonance",
        "the creep correction of the predicted f_r has the wrong sign",
        MEASUREMENT,
        '    return Prediction(\n        crept,\n        "small-signal + creep",',
        '    return Prediction(\n        2 * fresh - crept,\n        "small-signal + creep",',
        (f"{T_PREDICTION}::test_the_creep_corrected_prediction_is_the_plants_true_resonance",),
    ),
    Mutation(
        "creep-sign-peak",
        "the creep correction of the predicted peak has the wrong sign",
        MEASUREMENT,
        "peak.frequency_hz + (crept - fresh)",
        "peak.frequency_hz - (crept - fresh)",
        (f"{T_PREDICTION}::test_the_peak_prediction_moves_with_the_creep_too",),
    ),
    Mutation(
        "creep-ignored",
        "the creep is ignored (the prediction is for the moment the DC was applied)",
        MEASUREMENT,
        # where the creep is applied: at the fit's reference time (every fit of a sweep has
        # one, since its points carry their sample indices)
        "            t_s = fit.reference_time_s\n",
        "            t_s = 0.0\n",
        (
            f"{T_PREDICTION}::test_the_creep_corrected_prediction_is_the_plants_true_resonance",
            f"{T_PREDICTION}::test_the_peak_prediction_moves_with_the_creep_too",
        ),
    ),
    Mutation(
        "guard-slew-between-blocks",
        "the slew check ignores the last accepted sample: a jump between blocks passes",
        "labrig/bench/safety.py",
        "steps = np.diff(hv, prepend=self.last_hv_V)",
        "steps = np.diff(hv)",
        (
            f"{T_GUARD}::test_a_jump_from_zero_at_the_start_of_the_first_block_is_refused",
            f"{T_GUARD}::test_a_jump_between_two_accepted_blocks_is_refused",
            f"{T_GUARD}::test_no_sequence_of_accepted_blocks_breaks_a_limit",
        ),
    ),
    Mutation(
        "tracking-phase-error-sign",
        "the phase detector's error has the wrong sign",
        "labrig/measure/tracking.py",
        "error = wrap(w.phase_rad - s.phase_setpoint_rad)",
        "error = wrap(s.phase_setpoint_rad - w.phase_rad)",
        (f"{T_TRACK}::test_the_phase_error_after_a_resonance_jump_has_the_resonators_sign",),
    ),
    Mutation(
        "tracking-bandwidth-not-retuned",
        "a bandwidth change during a run is recorded but the loop is not retuned",
        "labrig/measure/tracking.py",
        "            self.bandwidth_Hz = pending\n"
        "            self.loop.retune(self._gains(self.loop.freq_hz))\n",
        "            self.bandwidth_Hz = pending\n",
        (f"{T_TRACK}::test_a_bandwidth_changed_during_the_run_retunes_the_loop",),
    ),
    Mutation(
        "card-reference-trigger-late",
        "the digital reference trigger found after the first block is placed `start` samples late",
        "drivers/sim/daqmx/triggering.py",
        "return max(start + first_ok, math.ceil((t - task.t0) * rate - 1e-9))",
        "return start + max(first_ok, math.ceil((t - task.t0) * rate - 1e-9))",
        (
            f"{T_REF}::test_the_record_after_a_late_digital_edge_starts_at_the_edge",
            f"{T_REF}::test_property_the_record_starts_where_the_digital_trigger_was",
        ),
    ),
    Mutation(
        "fit-chi2-narrows",
        "the fit's covariance is scaled by χ²_red even below 1 (too-large errors shrink)",
        "labrig/measure/fit.py",
        "cov = np.linalg.inv(stage.jac.T @ stage.jac) * max(chi2, 1.0)",
        "cov = np.linalg.inv(stage.jac.T @ stage.jac) * chi2",
        (
            "tests/labrig/measure/test_fit_stated_errors.py"
            "::test_errors_stated_four_times_too_large_do_not_shrink_the_uncertainty",
        ),
    ),
    Mutation(
        "hb-kind-from-stable-side",
        "harmonic balance reads the bifurcation kind from the stable neighbour (always fold)",
        "models/harmonic_balance.py",
        "kind = unstable.floquet.crossing() or \"fold\"",
        "kind = (a if a.stable else b).floquet.crossing() or \"fold\"",
        (
            "tests/models/test_hb_period_doubling.py"
            "::test_the_parametric_resonance_near_twice_f_n_is_labelled_period_doubling",
        ),
    ),
    Mutation(
        "codes-low-clip-is-fill",
        "a value clipped at the low end gets the fill code and reads back as NaN",
        "labrig/session/codes.py",
        "codes = np.clip(exact, FILL_CODE + 1, _MAX_CODE).astype(np.int16)",
        "codes = np.clip(exact, FILL_CODE, _MAX_CODE).astype(np.int16)",
        (
            f"{T_CODES}::test_a_value_clipped_at_the_low_end_reads_back_as_the_lowest_value_not_nan",
            f"{T_CODES}::test_property_every_value_round_trips_to_half_a_step_or_is_counted_as_clipped",
        ),
    ),
)


def checkout_files() -> list[str]:
    """The checkout's files (tracked or new, not ignored) that exist now, repository paths."""
    listed = subprocess.run(
        ["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
        cwd=ROOT,
        check=True,
        capture_output=True,
    ).stdout.decode()
    return [rel for rel in filter(None, listed.split("\0")) if (ROOT / rel).is_file()]


def copy_checkout(dest: Path, tests_from: str | None) -> None:
    """The checkout's files (tracked or new, not ignored) as they are now; tests/ from
    `tests_from` if given."""
    for rel in checkout_files():
        (dest / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / rel, dest / rel)
    if tests_from:
        shutil.rmtree(dest / "tests")
        archive = subprocess.run(
            ["git", "archive", tests_from, "tests"], cwd=ROOT, check=True, capture_output=True
        ).stdout
        subprocess.run(["tar", "-x", "-C", str(dest)], input=archive, check=True)


def failing_tests(copy: Path, targets: list[str], stop_early: bool) -> tuple[list[str], float]:
    """Run pytest on `targets` inside `copy` (its own packages first on the path); the
    node ids that failed or errored (["<pytest exit N>"] if pytest itself failed)."""
    env = dict(os.environ, PYTHONPATH=str(copy), QT_QPA_PLATFORM="offscreen", MPLBACKEND="Agg")
    start = time.monotonic()
    args = ["-q", "-rfE", "-p", "no:cacheprovider", *(["-x"] if stop_early else []), *targets]
    done = subprocess.run(
        [sys.executable, "-m", "pytest", *args], cwd=copy, env=env, capture_output=True, text=True
    )
    failed = [
        line.split()[1]
        for line in done.stdout.splitlines()
        if line.startswith(("FAILED ", "ERROR ")) and len(line.split()) > 1
    ]
    if done.returncode not in (0, 1) or (done.returncode == 1 and not failed):
        failed.append(f"<pytest exit {done.returncode}>")
    return failed, time.monotonic() - start


def link_installed_names(copy: Path) -> None:
    """Make the copy importable by the installed names on PYTHONPATH alone: pyproject maps
    `models/` to `labrig.models` (decision 0025), which only an install resolves, and the
    editable install resolves it to the checkout, not the copy. A symlink per mapped folder
    inside the copy's `labrig/` is found first (the copy is a temporary folder, never the
    repository)."""
    config = tomllib.loads((copy / "pyproject.toml").read_text(encoding="utf-8"))
    for package, folder in config["tool"]["setuptools"]["package-dir"].items():
        head, _, name = package.rpartition(".")
        if head:
            link = copy.joinpath(*head.split("."), name)
            if not link.exists():
                link.symlink_to(copy / folder, target_is_directory=True)


def check_imports_from(copy: Path) -> None:
    """Refuse to run if the packages would be imported from anywhere but the copy."""
    link_installed_names(copy)
    env = dict(os.environ, PYTHONPATH=str(copy))
    code = (
        "import labrig, labrig.drivers, labrig.models\n"
        "for m in (labrig, labrig.drivers, labrig.models): print(m.__file__)"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=copy, env=env, check=True, capture_output=True, text=True
    ).stdout.split()
    stray = [p for p in out if not Path(p).resolve().is_relative_to(copy.resolve())]
    if stray:
        sys.exit(f"mutations: the packages are imported from {stray}, not the copy; stopping")


def run_one(
    m: Mutation, *, suite: list[str] | None, tests_from: str | None, baseline: set[str]
) -> tuple[str, float]:
    with tempfile.TemporaryDirectory(prefix=f"labrig-mutant-{m.name}-") as tmp:
        copy = Path(tmp)
        copy_checkout(copy, tests_from)
        check_imports_from(copy)
        target = copy / m.path
        text = target.read_text(encoding="utf-8")
        if text.count(m.before) != 1:
            return f"stale: the text to replace occurs {text.count(m.before)}× in {m.path}", 0.0
        if suite:
            target.write_text(text.replace(m.before, m.after), encoding="utf-8")
            failed, seconds = failing_tests(copy, suite, stop_early=False)
            new = sorted(set(failed) - baseline)
            return ("caught by " + ", ".join(new) if new else "MISSED by the suite"), seconds
        clean, _ = failing_tests(copy, list(m.guards), stop_early=True)
        if clean:
            return "guard fails without the bug", 0.0
        target.write_text(text.replace(m.before, m.after), encoding="utf-8")
        failed, seconds = failing_tests(copy, list(m.guards), stop_early=True)
        return ("caught" if failed else "MISSED"), seconds


def suite_baseline(suite: list[str], tests_from: str | None) -> set[str]:
    """Tests of the suite that fail without any bug (e.g. timing on a loaded machine):
    a mutant is credited only with failures beyond these."""
    with tempfile.TemporaryDirectory(prefix="labrig-mutant-baseline-") as tmp:
        copy = Path(tmp)
        copy_checkout(copy, tests_from)
        check_imports_from(copy)
        failed, seconds = failing_tests(copy, suite, stop_early=False)
    print(f"{'(no bug)':<28} {len(failed)} failing {seconds:6.1f} s  {' '.join(failed)}")
    return set(failed)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--only", default="", help="run the mutations whose name contains this")
    parser.add_argument(
        "--suite",
        nargs="*",
        default=None,
        metavar="PATH",
        help="run the suite (or these test paths) against each mutant instead of the guards",
    )
    parser.add_argument("--tests-from", default=None, metavar="REV", help="tests/ of this git rev")
    args = parser.parse_args(argv)
    chosen = [m for m in MUTATIONS if args.only in m.name]
    if not chosen:
        print(f"mutations: none matches {args.only!r}", file=sys.stderr)
        return 2
    suite = None if args.suite is None else (args.suite or ["tests"])
    baseline = suite_baseline(suite, args.tests_from) if suite else set()
    verdicts = []
    for m in chosen:
        verdict, seconds = run_one(m, suite=suite, tests_from=args.tests_from, baseline=baseline)
        verdicts.append(verdict)
        guard = " ".join(suite) if suite else ", ".join(g.split("::")[-1] for g in m.guards)
        print(f"{m.name:<28} {verdict:<22} {seconds:6.1f} s  {guard}", flush=True)
    if suite:
        return 0
    return 0 if all(v == "caught" for v in verdicts) else 1


if __name__ == "__main__":
    sys.exit(main())
