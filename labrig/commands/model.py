"""`labrig model …`: equilibria and resonances of an actuator, from its TOML."""

from __future__ import annotations

import argparse
import importlib
import time

from labrig.cli_support import (
    damping_ratio,
    finite_float,
    nonnegative_float,
    positive_float,
    print_json,
    print_table,
    renamed,
)
from labrig.models import (
    ActuatorModel,
    ActuatorParams,
    FullModel,
    ModelError,
    expand_cubic,
    load_actuator,
    published_cubic,
)
from labrig.models.actuator_bounds import MAX_POLYMER_BREAKDOWN_V_PER_M
from labrig.models.methods import RESONANCE_METHODS, OperatingPoint, resonance
from labrig.models.resonance import METHOD_NOTES
from labrig.models.statics import equilibrium, is_physical

#: Modules that add more `labrig model` subcommands and methods (dynamics, comparison).
EXTENSIONS = (
    "labrig.commands.model_dynamics",
    "labrig.commands.model_study",
    "labrig.commands.model_fit",
)


def register(sub: argparse._SubParsersAction) -> None:
    model = sub.add_parser("model", help="actuator model: equilibria and resonances")
    msub = model.add_subparsers(dest="model_command", metavar="WHAT", parser_class=type(model))
    msub.required = True

    eq = msub.add_parser("equilibrium", help="static equilibrium stretch at a DC voltage")
    add_model_arguments(eq)
    eq.set_defaults(handler=run_equilibrium)

    res = msub.add_parser("resonance", help="resonance frequency and stiffness at a DC voltage")
    add_model_arguments(res)
    _load_extensions()
    res.add_argument(
        "--method",
        default="small-signal",
        choices=sorted(RESONANCE_METHODS),
        help="resonance method (default: small-signal)",
    )
    res.add_argument(
        "--amplitude",
        type=nonnegative_float,
        default=None,
        help="stretch amplitude: elm's a (default 0), elm-paper's A (default λ1p)",
    )
    res.add_argument(
        "--phase-weight",
        dest="s",
        type=positive_float,
        default=2.0,
        metavar="S",
        help="the weight s of the paper's phase average (elm, elm-paper; default 2)",
    )
    res.add_argument(
        "--ac-V", dest="ac", type=nonnegative_float, default=0.0, metavar="VOLTS",
        help="AC amplitude, V (dynamic methods; default 0)"
    )
    renamed(res, "--ac", "--ac-V")  # the spellings before decision 0043
    renamed(res, "--s", "--phase-weight")  # read as seconds beside --hold-s
    res.add_argument(
        "--damping",
        type=damping_ratio,
        default=0.0,
        help="added viscous damping ratio (dynamic methods)",
    )
    res.set_defaults(handler=run_resonance)

    for name in EXTENSIONS:
        module = _optional(name)
        if module is not None:
            module.register(msub)


def add_model_arguments(parser: argparse.ArgumentParser) -> None:
    """--actuator, --model, --cubic, --dc-V and --json: shared by the model commands."""
    parser.add_argument(
        "--actuator",
        default=None,
        metavar="FILE",
        help="actuator TOML (default: the shipped li2021 preset)",
    )
    parser.add_argument(
        "--model",
        choices=("full", "cubic"),
        default="full",
        help="full nonlinear model or Taylor cubic (default: full)",
    )
    parser.add_argument(
        "--cubic",
        choices=("published", "computed"),
        default="published",
        help="cubic coefficients: the paper's, or the full model's expansion",
    )
    parser.add_argument(
        "--dc-V", dest="dc", type=finite_float, default=0.0, metavar="VOLTS",
        help="DC voltage, V (default 0)"
    )
    renamed(parser, "--dc", "--dc-V")  # the spelling before decision 0043
    parser.add_argument("--json", action="store_true", help="print the result as JSON")


def build_model(args: argparse.Namespace) -> ActuatorModel:
    """The model the arguments name, built from the actuator TOML (and its `--dc-V` checked
    against the film, `check_dc`)."""
    params = load_actuator(args.actuator)
    if isinstance(getattr(args, "dc", None), float):
        check_dc(params, args.dc)
    if args.model == "full":
        return FullModel(params)
    if args.cubic == "computed":
        return expand_cubic(FullModel(params))
    return published_cubic(params)


def check_dc(params: ActuatorParams, dc_V: float) -> None:
    """Refuse a DC voltage no state of the film can hold (ModelError, one line).

    Negative: the Maxwell stress goes with Φ², so the sign says nothing; the magnitude is
    asked for. Above `dc_ceiling_V`: the film at rest (pre-stretched, the thickest it is
    under any voltage) would already see more than its breakdown field. Between the
    equilibrium's own field limit and the ceiling the model still answers, with its "not
    physical" warnings.
    """
    if dc_V < 0:
        raise ModelError(
            f"--dc-V {dc_V:g}: must be >= 0 V (the film's Maxwell stress goes with the voltage "
            "squared: give its magnitude)"
        )
    ceiling, field = dc_ceiling_V(params)
    if dc_V > ceiling:
        raise ModelError(
            f"--dc-V {dc_V:g}: must be <= {ceiling:.0f} V: above it even the film at rest "
            f"(pre-stretched, {ceiling / field * 1e6:.3g} µm thick) sees more than its "
            f"breakdown field {field / 1e6:g} MV/m, so no state of it holds that voltage"
        )


def dc_ceiling_V(params: ActuatorParams) -> tuple[float, float]:
    """The voltage at which the pre-stretched film at rest reaches its breakdown field (the
    actuator file's, else the largest any polymer has), and that field."""
    field = params.breakdown_field_V_per_m or MAX_POLYMER_BREAKDOWN_V_PER_M
    return field * params.L3_m / (params.lambda1_pre * params.lambda2_pre), field


def run_equilibrium(args: argparse.Namespace) -> int:
    model = build_model(args)
    eq = equilibrium(model, args.dc)
    if args.json:
        print_json(
            {
                "dc_V": eq.dc_V,
                "stretch": eq.stretch,
                "stable": eq.stable,
                "physical": is_physical(eq.warnings),
                "model": eq.model,
                "warnings": list(eq.warnings),
            }
        )
        return 0
    rows = [
        ("model", _model_label(model)),
        ("DC voltage", f"{eq.dc_V:g} V"),
        ("stretch λ1", f"{eq.stretch:.5f}"),
        ("stable", _stable_text(eq.stable, eq.warnings)),
        ("true field", f"{eq.true_field_V_per_m / 1e6:.2f} MV/m"),
    ]
    print_table(rows + [("warning", w) for w in eq.warnings], title="Equilibrium")
    return 0


def run_resonance(args: argparse.Namespace) -> int:
    model = build_model(args)
    op = OperatingPoint(
        dc_V=args.dc, ac_V=args.ac, damping=args.damping, amplitude=args.amplitude, s=args.s
    )
    start = time.perf_counter()
    res = resonance(args.method, model, op)
    elapsed = time.perf_counter() - start
    if args.json:
        print_json(
            {
                "dc_V": res.dc_V,
                "method": res.method,
                "model": res.model,
                "frequency_Hz": res.frequency_hz,
                "stiffness_N_per_m": res.stiffness_N_per_m,
                "stiffness_paper_N_per_m": res.stiffness_paper_N_per_m,
                "physical": is_physical(res.warnings),
                "elapsed_s": elapsed,
                "warnings": [w for w in res.warnings if w not in METHOD_NOTES],
                "notes": [w for w in res.warnings if w in METHOD_NOTES],
            }
        )
        return 0
    rows = [
        ("model", _model_label(model)),
        ("method", res.method),
        ("DC voltage", f"{res.dc_V:g} V"),
        ("resonance", f"{res.frequency_hz:.2f} Hz"),
        ("stiffness k_end", f"{res.stiffness_N_per_m:.1f} N/m  (free end, (ρΩ/3)·ω²)"),
        (
            "stiffness m·ω²",
            f"{res.stiffness_paper_N_per_m:.0f} N/m  (paper's convention, m = "
            f"{model.params.actuator_mass_kg * 1e3:g} g)",
        ),
        ("computed in", f"{elapsed * 1e3:.3f} ms"),
    ]
    if not is_physical(res.warnings):
        rows.insert(2, ("physical", "NO: beyond the film's limits (see the warnings)"))
    if res.stretch is not None:
        rows.insert(3, ("about stretch", f"{res.stretch:.5f}"))
    print_table(
        rows + [("note" if w in METHOD_NOTES else "warning", w) for w in res.warnings],
        title="Resonance",
    )
    return 0


def _stable_text(stable: bool, warnings: tuple[str, ...]) -> str:
    if not stable:
        return "no"
    if not is_physical(warnings):
        return "only on paper: beyond the film's limits (see the warnings)"
    return "yes"


def _model_label(model: ActuatorModel) -> str:
    origin = getattr(model, "origin", None)
    label = model.name if origin is None else f"{model.name} ({origin})"
    return f"{label}: {model.params.name}"


def _load_extensions() -> None:
    for name in EXTENSIONS:
        _optional(name)


def _optional(name: str) -> object | None:
    try:
        return importlib.import_module(name)
    except ModuleNotFoundError as exc:
        if exc.name != name:
            raise
        return None
