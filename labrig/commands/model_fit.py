"""`labrig model fit SESSION... --actuator START.toml --out FITTED.toml`: learn the film.

Reads every quantity the model predicts from the sessions (labrig.identify.datasets),
fits the free parameters by weighted least squares, states which the data determine (and
what measurement would determine the others), with `--posterior` samples their posterior
by MCMC from the optimum (labrig.identify.posterior), and writes the fitted actuator file
atomically. Bad input is one line and exit 2; a fit that ran and did not converge, exit 1.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from labrig.cli_support import EXIT_FAILED, output_problem, print_json, print_table, say_error
from labrig.models import ConfigError

if TYPE_CHECKING:
    from labrig.identify.posterior import PosteriorSettings


#: A data set's fitted noise scale above this says the model misses what the data
#: resolve, not that the stated σ were a little off: healthy fits on the virtual bench
#: give 1.0-5.4 (docs/decisions/0045-each-points-own-standard-error-and-a-fitted-noise-model.md).
NOISE_SCALE_WARN = 10.0

def register(msub: argparse._SubParsersAction) -> None:
    p = msub.add_parser("fit", help="fit the film's material and damping to sessions")
    p.add_argument("sessions", nargs="+", metavar="SESSION",
                   help="session files (tracking runs, sweeps), campaign folders, or a CSV "
                   "of published points (series, dc_V, ac_V, resonance_Hz)")
    p.add_argument("--series", default=None, metavar="TEXT",
                   help="of a published-points CSV, only the series containing TEXT")
    p.add_argument("--actuator", required=True, metavar="START.toml",
                   help="the start actuator file (geometry, spring and mass stay as given)")
    p.add_argument("--free", default=None, metavar="NAME,...",
                   help="parameters to fit (default: mu_alpha_Pa, J_alpha, mu_beta_Pa, "
                   "J_beta, tau_v_s, permittivity_F_per_m, damping_ratio)")
    p.add_argument("--damping", type=float, default=None, metavar="ZETA",
                   help="start damping ratio (default: the start file's [fit] value, else 0.05)")
    p.add_argument("--out", required=True, type=Path, metavar="FILE",
                   help="the fitted actuator FILE (TOML) to write (never written half-way)")
    p.add_argument("--report", type=Path, default=None, metavar="DIR",
                   help="write the residuals, Fig. 3 with the fitted model's band and a CSV "
                   "of every point into DIR")
    p.add_argument("--posterior", action="store_true",
                   help="also sample the posterior by MCMC (emcee) from the least-squares "
                   "optimum: medians and 16/84 %% quantiles, the pair plot in the report")
    p.add_argument("--walkers", type=int, default=None, metavar="N",
                   help="with --posterior: walkers of the ensemble (default 20, at least "
                   "twice the sampled dimensions)")
    p.add_argument("--chain-steps", dest="steps", type=int, default=None, metavar="N",
                   help="with --posterior: steps per walker (default 300; the first 40 are "
                   "burn-in)")
    p.add_argument("--processes", type=int, default=None, metavar="N",
                   help="with --posterior: processes the walkers are spread over (default 1)")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from labrig.identify.fit import FitFailed
    from labrig.identify.output import (
        as_json,
        fitted_text,
        noise_json,
        posterior_json,
        write_atomically,
    )
    from labrig.identify.parameters import PARAMETERS, parse_free
    from labrig.identify.residuals import datasets, models_used
    from labrig.identify.session_fit import load_problem
    from labrig.identify.suggest import suggestions

    free = parse_free(args.free)
    settings = _posterior_settings(args)
    out = Path(args.out)
    problem = (
        "exists already; a fitted file is never overwritten (choose another --out)"
        if out.exists()
        else output_problem(out, folder=False)
    )
    if problem:
        raise ConfigError(f"labrig model fit: --out {out}: {problem}")
    if args.report is not None and args.report.exists() and not args.report.is_dir():
        raise ConfigError(f"labrig model fit: --report {args.report}: is a file, not a folder")
    start_path = Path(args.actuator)
    problem_set = load_problem(start_path, args.sessions, free, args.damping, args.series)
    for file, why in problem_set.skipped:
        print(f"labrig model fit: warning: skipped {file}: {why}", file=sys.stderr)
    try:
        result = problem_set.fit()
    except FitFailed as exc:
        say_error(args, exc)
        return EXIT_FAILED
    if not any(result.identified(n) for n in free):
        raise ConfigError(
            "labrig model fit: the data determine none of the free parameters "
            f"({', '.join(free)}); free fewer (--free) or measure more"
        )
    for d, scale in zip(datasets(problem_set.sessions), result.noise_scales
                        if result.noise_scales is not None else (), strict=False):
        if scale > NOISE_SCALE_WARN:
            print(f"labrig model fit: warning: noise of {d.name}: σ × {scale:.3g}: the model, "
                  "with the parameters these data identify, misses what they resolve (free "
                  "what sets them, or measure as suggested below)", file=sys.stderr)
    posterior = None
    if settings is not None:
        from labrig.identify.posterior import sample_posterior

        posterior = sample_posterior(result, problem_set.sessions, settings, _progress)
        if not posterior.converged:
            print(f"labrig model fit: warning: the posterior did not converge (acceptance "
                  f"{posterior.acceptance:.2f}, τ up to {max(posterior.autocorr_steps):.1f} "
                  f"of {posterior.kept_steps} steps kept): raise --chain-steps", file=sys.stderr)
    advice = suggestions(result, problem_set.sessions)
    models = models_used(datasets(problem_set.sessions))
    notes = [n for s in problem_set.sessions for n in s.notes]
    text = fitted_text(start_path.read_text(encoding="utf-8"), result, problem_set.files,
                       posterior)
    write_atomically(out, text)
    report = []
    if args.report is not None:
        from labrig.reports.identification import write_report

        report = [str(p) for p in write_report(args.report, result, problem_set.sessions,
                                               posterior)]
    if args.json:
        summary = as_json(result, models)
        summary["noise"] = noise_json(result, datasets(problem_set.sessions))
        if posterior is not None:
            summary["posterior"] = posterior_json(posterior)
        summary["file"] = str(out)
        summary["measure_next"] = advice
        summary["report"] = report
        summary["skipped"] = [str(f) for f, _ in problem_set.skipped]
        summary["not_used"] = notes
        print_json(summary)
        return 0
    rows: list[tuple[str, str]] = []
    for n in free:
        unit = PARAMETERS[n].unit
        start = f"{result.start.value(n):.5g}"
        if result.identified(n):
            err = result.stderr(n)
            rows.append((n, f"{result.film.value(n):.5g} ± {err:.2g} {unit} (start {start})"))
        else:
            rows.append((n, f"not identified: start value {start} {unit} kept"))
    if posterior is not None:
        for n in posterior.parameters():
            lo, mid, hi = posterior.quantiles(n)
            rows.append((f"posterior {n}", f"{mid:.5g} (16-84 %: {lo:.5g} … {hi:.5g})"))
        rows.append(("posterior", (
            f"{posterior.walkers} walkers × {posterior.kept_steps} steps kept, acceptance "
            f"{posterior.acceptance:.2f}, τ ≤ {max(posterior.autocorr_steps):.1f} steps, "
            f"{'converged' if posterior.converged else 'NOT converged'}, "
            f"{posterior.seconds:.0f} s")))
    for name, noise in noise_json(result, datasets(problem_set.sessions)).items():
        if noise["scale"] != 1.0 or noise["correlated"] != 0.0:
            rows.append((f"noise of {name}",
                         f"σ × {noise['scale']:.3g}, correlated {noise['correlated']:.3g} "
                         f"within a hold (ρ {noise['rho']:.2f})"))
    rows += [
        ("χ²_red", f"{result.chi2_red:.3g} ({result.n_points} points)"),
        ("fit time", f"{result.seconds:.1f} s ({result.evaluations} model evaluations)"),
    ]
    rows += [(f"model for {k}", m) for k, m in models.items()]
    rows += [("not used", n) for n in notes]
    rows += [("combination", c.text()) for c in result.fisher.combinations]
    for n, what in advice.items():
        rows.append((f"to identify {n}", what or "none of the standard measurements would"))
    rows.append(("written", str(out)))
    rows += [("report", p) for p in report]
    print_table(rows, title="Film fit")
    return 0


def _posterior_settings(args: argparse.Namespace) -> PosteriorSettings | None:
    """The MCMC's settings from the options; its options without --posterior are refused."""
    given = {k: getattr(args, k) for k in ("walkers", "steps", "processes")
             if getattr(args, k) is not None}
    if not args.posterior:
        if given:
            flag = {"walkers": "--walkers", "steps": "--chain-steps",
                    "processes": "--processes"}[next(iter(given))]
            raise ConfigError(f"labrig model fit: {flag} needs --posterior")
        return None
    from labrig.identify.posterior import PosteriorSettings

    settings = PosteriorSettings(**given)
    settings.check()  # before the fit: what does not need the sampled dimensions
    return settings


def _progress(step: int, steps: int) -> None:
    """A line on stderr at every tenth of the chain."""
    if step == steps or step % max(1, steps // 10) == 0:
        print(f"labrig model fit: posterior {100 * step // steps} % ({step}/{steps} steps)",
              file=sys.stderr, flush=True)
