"""Every resonance method against one reference, and where each one fails.

`compare` runs every method (small-signal, elm-paper, elm, ode-sweep, harmonic-balance) on
both models at given operating points and measures its compute time and its error against
the reference: the numerical sweep of the **full model at tight tolerance**
(`frequency_sweep.REFERENCE_SETTINGS`: DOP853 at rtol 1e-10, amplitude converged to 1e-6,
peak refined to 0.005 Hz), with the dashpot live, each frequency started from the
equilibrium, at the same Φ_AC and damping.

`stability` does the same over a grid of Φ_DC × Φ_AC and records, per method, whether it gave
an answer, how far off it was, or why it failed. The rows of both are the measurements the
scene choice (`models.scenes`) works from.

The elm method is given the amplitude the operating point drives: the linear resonant
amplitude |F_f|/(2 ζ_d ω_n²), F_f the drive's force at f at the equilibrium (so elm
evaluates its backbone where the forced peak lies). elm-paper keeps its published A = λ1p.
No plotting here (numpy + scipy only); the report is `labrig.reports.compare`.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field, replace

from labrig.models.cubic import published_cubic
from labrig.models.dynamics import beyond_film, start_state
from labrig.models.errors import (
    LinearisationError,
    ModelError,
    NoConvergenceError,
    StretchLimitError,
)
from labrig.models.frequency_sweep import (
    JUMP_WARNING,
    REFERENCE_SETTINGS,
    SweepSettings,
    find_resonance,
)
from labrig.models.full import FullModel
from labrig.models.harmonic_balance import HBPeak, HBSettings, find_peak, hb_resonance
from labrig.models.methods import OperatingPoint, resonance
from labrig.models.parameters import ActuatorParams
from labrig.models.protocol import ActuatorModel
from labrig.models.resonance import Resonance
from labrig.models.statics import NOT_PHYSICAL, film_stretch_limit, is_physical

log = logging.getLogger(__name__)

METHODS = ("small-signal", "elm-paper", "elm", "ode-sweep", "harmonic-balance")
MODELS = ("full", "cubic")
#: Methods cheap enough to time as the best of repeated calls (the others: one call).
STATIC_METHODS = ("small-signal", "elm-paper", "elm")
#: At Φ_AC = 0 nothing drives a sweep; the reference there is its Φ_AC → 0 limit,
#: computed at this drive.
REFERENCE_AC_FLOOR_V = 1.0

#: Statuses of a row. "ok": an answer inside the model's valid range.
#: "not-physical": an answer the equations give but the film would not survive (its
#: orbit, or the reference's, past the film's stretch limit; its equilibrium past the
#: breakdown field): `models.statics.NOT_PHYSICAL` warnings, decision 0024.
STATUSES = ("ok", "not-physical", "outside-valid-range", "stretch-limit", "no-convergence",
            "linearisation-invalid", "no-drive", "model-error", "no-reference")

#: What a reference is: the sweep from rest at each frequency (where the response is
#: single-valued), the peak a stepped sweep reaches following its branch (where it folds,
#: `models.hysteresis.branch_peak`), or the vertex of integrated periodic orbits (a folded
#: cell whose branch peaks inside the branch, not at its end: `models.orbit_vertex`).
REFERENCE_KINDS = ("from-rest", "branch-peak", "orbit-vertex")

#: The stability map: 9 × 6 cells over Φ_DC 0–20 kV × Φ_AC 0–2 kV.
STABILITY_DC_V = (0.0, 2500.0, 5000.0, 7500.0, 10000.0, 12500.0, 15000.0, 17500.0, 20000.0)
STABILITY_AC_V = (0.0, 400.0, 800.0, 1200.0, 1600.0, 2000.0)
#: A method is valid at a cell when it answers "ok" within this of the reference (the
#: offline budget of `models.scenes`); the map draws the boundary of that region.
VALID_ERROR_HZ = 0.05
#: The stability grid's reference: one decade looser than the comparison's (the grid maps
#: failures and Hz-scale errors; at 10 kV and 2 kV the tight reference costs minutes).
GRID_REFERENCE_SETTINGS = SweepSettings(rtol=1e-9, atol=1e-11, amplitude_rtol=1e-5,
                                        freq_tol_hz=0.02)


@dataclass(frozen=True)
class CompareSettings:
    """Accuracy of the reference and of the methods under test."""

    reference: SweepSettings = REFERENCE_SETTINGS
    sweep: SweepSettings = field(default_factory=SweepSettings)
    hb: HBSettings = field(default_factory=HBSettings)
    methods: tuple[str, ...] = METHODS
    models: tuple[str, ...] = MODELS
    static_repeats: int = 5


@dataclass(frozen=True)
class MethodRow:
    """One method on one model at one operating point: answer, error, cost, status."""

    method: str
    model: str
    dc_V: float
    ac_V: float
    damping: float
    frequency_Hz: float | None
    reference_Hz: float | None
    error_Hz: float | None
    elapsed_s: float
    status: str
    reason: str = ""
    reference_kind: str = ""  # the reference's kind (REFERENCE_KINDS; "" without one)

    @property
    def answered(self) -> bool:
        return self.frequency_Hz is not None


@dataclass(frozen=True)
class Reference:
    """The reference resonance at one operating point, or why there is none."""

    dc_V: float
    ac_V: float
    damping: float
    frequency_Hz: float | None
    elapsed_s: float
    status: str
    reason: str
    settings: SweepSettings
    kind: str = "from-rest"  # REFERENCE_KINDS


def build_models(params: ActuatorParams, names: Sequence[str] = MODELS) -> dict[str, ActuatorModel]:
    """The full model and the published cubic (with its measured valid range)."""
    out: dict[str, ActuatorModel] = {}
    for name in names:
        if name == "full":
            out[name] = FullModel(params)
        elif name == "cubic":
            out[name] = published_cubic(params)
        else:
            raise ModelError(f"unknown model {name!r} (known: {', '.join(MODELS)})")
    return out


def forced_amplitude(model: ActuatorModel, op: OperatingPoint) -> float:
    """|F_f|/(2 ζ_d ω_n²): the linear resonant stretch amplitude the drive produces.

    g is quadratic in Φ, so the f-component of g(λ_eq, Φ_DC + Φ_AC sin τ) is exactly
    (g(λ_eq, Φ_DC + Φ_AC) − g(λ_eq, Φ_DC − Φ_AC))/2.
    """
    start = start_state(model, op.dc_V)
    if op.damping <= 0:
        raise LinearisationError("elm: without damping the forced amplitude is unbounded; "
                                 "give an amplitude or a damping ratio")
    lam = start.stretch
    force = 0.5 * abs(float(model.accel(lam, op.dc_V + op.ac_V, start.zeta))
                      - float(model.accel(lam, op.dc_V - op.ac_V, start.zeta)))
    return force / (2.0 * op.damping * start.omega_n_rad_s**2)


def reference(params: ActuatorParams, op: OperatingPoint,
              settings: SweepSettings = REFERENCE_SETTINGS,
              model: ActuatorModel | None = None) -> Reference:
    """The tight numerical sweep of the full model (or of `model`) from rest at each
    frequency (never raises: failures are a status)."""
    drive = op.ac_V if op.ac_V != 0 else REFERENCE_AC_FLOOR_V
    start = time.perf_counter()
    try:
        found = find_resonance(model or FullModel(params), op.dc_V, drive, op.damping, settings)
    except ModelError as exc:
        status, reason = classify_error(exc)
        return Reference(op.dc_V, op.ac_V, op.damping, None, time.perf_counter() - start,
                         status, reason, settings)
    note = "" if op.ac_V != 0 else f"Φ_AC → 0 limit, computed at {drive:g} V"
    beyond = [w for w in found.warnings if w.startswith(NOT_PHYSICAL)]
    jump = [w for w in found.warnings if w.startswith(JUMP_WARNING)]
    status = "not-physical" if beyond else "ok"
    note = "; ".join(x for x in (*beyond, *jump, note) if x)
    return Reference(op.dc_V, op.ac_V, op.damping, found.freq_hz, time.perf_counter() - start,
                     status, note, settings)


def grid_reference(params: ActuatorParams, op: OperatingPoint,
                   settings: SweepSettings = GRID_REFERENCE_SETTINGS,
                   model: ActuatorModel | None = None) -> Reference:
    """The stability grid's reference at `op`: the peak a bench would reach (never raises).

    Harmonic balance's Floquet analysis of the full model at `op` decides the kind. Where
    the response is single-valued (no fold on its curve), the sweep from rest (`reference`).
    Where it folds, a sweep from rest measures a basin boundary, not a peak: the reference
    is the top of the branch a bench follows up. Where that top lies inside the branch (a
    flat top), the vertex of the amplitudes of harmonic balance's orbits around it, each
    integrated by scipy from its own state (`models.orbit_vertex`); where it is the fold
    where the branch ends (no vertex), the peak a stepped, state-carrying sweep reaches
    following its branch to its end (`models.hysteresis.branch_peak`, dashpot frozen as
    harmonic balance has it). Where harmonic balance
    does not converge, the branch peak (whether the curve folds is unknown there); where it
    says the response passes the film's limits, the sweep from rest, which says the same
    (`not-physical`) or gives the peak of a response the film survives; but where that
    peak is a jump (the sweep from rest fell off a branch there: a basin's edge, not a
    top) the branch sweep decides, `not-physical` where the branch it follows passes the
    film's stretch limit (`statics.film_stretch_limit`, where every branch sweep stops:
    the film tears there). At Φ_AC = 0: the
    sweep from rest's Φ_AC → 0 limit. `model`: another model's own reference (default the
    full model's, the map's).
    """
    model = model or FullModel(params)
    if op.ac_V == 0:
        return reference(params, op, settings, model)
    start = time.perf_counter()
    try:
        peak = find_peak(model, op.dc_V, op.ac_V, op.damping)
    except StretchLimitError as exc:
        return _past_film(model, op, settings, start, f"harmonic balance: {exc}")
    except ModelError as exc:
        return _branch_reference(model, op, settings, start, None,
                                 f"harmonic balance did not answer ({classify_error(exc)[0]})")
    if not is_physical(peak.curve.warnings):
        return _from_rest(model, op, settings, start,
                          "harmonic balance: its peak is beyond the film")
    if not peak.curve.folds_hz:
        return _from_rest(model, op, settings, start, "")
    folds = ", ".join(f"{f:.2f}" for f in sorted(peak.curve.folds_hz))
    return _branch_reference(model, op, settings, start, peak,
                             f"folded (harmonic balance's folds at {folds} Hz)")


def _from_rest(model: ActuatorModel, op: OperatingPoint, settings: SweepSettings,
               start: float, why: str) -> Reference:
    ref = reference(model.params, op, settings, model)
    reason = "; ".join(x for x in (ref.reason, why) if x)
    return replace(ref, elapsed_s=time.perf_counter() - start, reason=reason)


def _past_film(model: ActuatorModel, op: OperatingPoint, settings: SweepSettings,
               start: float, why: str) -> Reference:
    """Harmonic balance's curve passes the film's limit before its peak: the sweep from
    rest, unless its peak is a jump. There it fell off the branch harmonic balance follows
    (a basin's edge: at 7.5 kV + 2 kV, full model, ζ_d 0.02, the sweep from rest drops from
    3.26 to 1.44 at 306.06 Hz, where a stepped sweep carries on along the branch, 3.59 at
    410 Hz), so the branch sweep decides: `not-physical` where it reaches the film's limit."""
    ref = _from_rest(model, op, settings, start, why)
    if ref.status != "ok" or JUMP_WARNING not in ref.reason:
        return ref
    jumped = f"the sweep from rest's peak {ref.frequency_Hz:.4f} Hz is a jump"
    return _branch_reference(model, op, settings, start, None, f"{why}; {jumped}",
                             fallback=False)


def _branch_reference(model: ActuatorModel, op: OperatingPoint,
                      settings: SweepSettings, start: float, peak: HBPeak | None,
                      why: str, fallback: bool = True) -> Reference:
    """A folded cell's reference: the orbits' vertex where the branch peaks inside it (a
    flat top), else the branch peak (its largest amplitude at the fold where it ends).

    The orbit check comes first: where harmonic balance's orbits around its peak, each
    integrated from its own state, hold and their amplitudes have a vertex, that vertex is
    the top of the branch, and the stepped sweep (1e-3 settling, steps bisected from
    0.01 f_n) can fall off that branch before it gets there (7.5 kV + 0.4 kV: 2.4 Hz
    early, docs/investigations/2026-12-25-the-maps-oracle-at-the-folds.md).

    A branch sweep that reaches the film's stretch limit is `not-physical` (no frequency);
    one that fails otherwise falls back on the sweep from rest where nothing says the cell
    folds (`peak` None, and `fallback`).
    """
    from labrig.models.hysteresis import branch_peak
    from labrig.models.orbit_vertex import orbit_vertex

    text = why
    if peak is not None:
        vertex = orbit_vertex(model, op.dc_V, op.ac_V, op.damping, peak)
        if vertex.vertex_hz is not None:
            beyond = list(beyond_film(model, start_state(model, op.dc_V), vertex.max_stretch))
            return Reference(
                op.dc_V, op.ac_V, op.damping, vertex.vertex_hz, time.perf_counter() - start,
                "not-physical" if beyond else "ok",
                "; ".join([*beyond, f"{why}; orbits' vertex {vertex.vertex_hz:.4f} Hz "
                                    f"({vertex.note})"]), settings, "orbit-vertex")
        text += f"; no orbits' vertex ({vertex.note})"
    try:
        found = branch_peak(model, op.dc_V, op.ac_V, op.damping,
                            stop_stretch=film_stretch_limit(model.params))
    except StretchLimitError as exc:
        return Reference(op.dc_V, op.ac_V, op.damping, None, time.perf_counter() - start,
                         "not-physical", f"{NOT_PHYSICAL}{exc}; {text}", settings,
                         "branch-peak")
    except ModelError as exc:
        if peak is None and fallback:  # nothing says the cell folds: the sweep from rest
            return _from_rest(model, op, settings, start,
                              f"{text}; the branch sweep failed too: {exc}")
        status, reason = classify_error(exc)
        return Reference(op.dc_V, op.ac_V, op.damping, None, time.perf_counter() - start,
                         status, f"{text}; branch sweep: {reason}", settings, "branch-peak")
    end = (f"the fold where the {found.direction} branch ends (jump to "
           f"{found.jump_to_hz:.3f} Hz)" if found.jumped else
           f"a maximum inside the {found.direction} branch")
    text += (f"; branch peak {found.freq_hz:.4f} ± {found.resolution_hz:.3f} Hz at {end}, "
             f"{found.steps} steps, {found.unsettled} unsettled")
    beyond = list(beyond_film(model, start_state(model, op.dc_V), found.max_stretch))
    return Reference(op.dc_V, op.ac_V, op.damping, found.freq_hz, time.perf_counter() - start,
                     "not-physical" if beyond else "ok", "; ".join([*beyond, text]),
                     settings, "branch-peak")


def grid_reference_task(params: ActuatorParams, op: OperatingPoint,
                        settings: SweepSettings) -> Reference:
    """`grid_reference` in one process (a picklable task)."""
    return grid_reference(params, op, in_one_process(settings))


def classify_error(exc: Exception) -> tuple[str, str]:
    """(status, reason) of a failed method."""
    text = str(exc)
    if isinstance(exc, StretchLimitError):
        return "stretch-limit", text
    if isinstance(exc, LinearisationError):
        return "linearisation-invalid", text
    if isinstance(exc, NoConvergenceError):
        return "no-convergence", text
    if "Φ_AC = 0" in text:
        return "no-drive", text
    return "model-error", text


def _method_call(method: str, model: ActuatorModel, op: OperatingPoint,
                 settings: CompareSettings) -> Callable[[], Resonance]:
    if method == "ode-sweep":
        from labrig.models.frequency_sweep import sweep_resonance

        return lambda: sweep_resonance(model, op, settings.sweep)
    if method == "harmonic-balance":
        return lambda: hb_resonance(model, op, settings.hb)
    if method == "elm":
        amp = op.amplitude if op.amplitude is not None else forced_amplitude(model, op)
        elm_op = replace(op, amplitude=amp)
        return lambda: resonance("elm", model, elm_op)
    return lambda: resonance(method, model, op)


def _timed(method: str, call: Callable[[], Resonance], repeats: int) -> tuple[Resonance, float]:
    """The result and its compute time: best of `repeats` batches for the cheap methods."""
    start = time.perf_counter()
    result = call()
    elapsed = time.perf_counter() - start
    if method in STATIC_METHODS and repeats > 1:
        number = max(1, int(0.02 / max(elapsed, 1e-7)))
        for _ in range(repeats):
            t0 = time.perf_counter()
            for _ in range(number):
                call()
            elapsed = min(elapsed, (time.perf_counter() - t0) / number)
    return result, elapsed


@dataclass(frozen=True)
class Answer:
    """A method's answer on one model at one operating point, before any reference.

    `elapsed_s` is the compute time of one answer on a built model: the best of repeated
    batches for the cheap methods, one call for the sweeps and harmonic balance.
    """

    method: str
    model: str
    dc_V: float
    ac_V: float
    damping: float
    frequency_Hz: float | None
    elapsed_s: float
    status: str
    reason: str = ""


def answer(method: str, model: ActuatorModel, op: OperatingPoint,
           settings: CompareSettings) -> Answer:
    """The method's answer and cost at `op` (never raises on a model failure: a status)."""
    call = _method_call(method, model, op, settings)
    start = time.perf_counter()
    try:
        result, elapsed = _timed(method, call, settings.static_repeats)
    except ModelError as exc:
        status, reason = classify_error(exc)
        return Answer(method, model.name, op.dc_V, op.ac_V, op.damping, None,
                      time.perf_counter() - start, status, reason)
    freq = result.frequency_hz
    if not math.isfinite(freq):  # never let a non-finite value through
        return Answer(method, model.name, op.dc_V, op.ac_V, op.damping, None, elapsed,
                      "model-error", "the method returned a non-finite frequency")
    beyond = [w for w in result.warnings if w.startswith(NOT_PHYSICAL)]
    outside = [w for w in result.warnings if "valid range" in w]
    jumps = [w for w in result.warnings if "jump" in w]
    # the strongest status names the row; its reason keeps every warning behind the others
    status = "not-physical" if beyond else "outside-valid-range" if outside else "ok"
    reason = "; ".join([*beyond, *outside, *jumps[:1]])
    return Answer(method, model.name, op.dc_V, op.ac_V, op.damping, freq, elapsed, status,
                  reason)


def row_of(ans: Answer, ref: Reference) -> MethodRow:
    """The answer's row: its error against `ref`, or why there is none."""
    if ans.frequency_Hz is None:
        return MethodRow(ans.method, ans.model, ans.dc_V, ans.ac_V, ans.damping, None,
                         ref.frequency_Hz, None, ans.elapsed_s, ans.status, ans.reason,
                         ref.kind)
    if ref.frequency_Hz is None:
        status = "no-reference" if ans.status == "ok" else ans.status
        reason = f"reference failed ({ref.status}): {ref.reason}" + (
            f"; {ans.reason}" if ans.reason else "")
        if ref.status == "not-physical":  # the true response tears the film before a peak
            status, reason = "not-physical", f"the reference: {ref.reason}" + (
                f"; {ans.reason}" if ans.reason else "")
        return MethodRow(ans.method, ans.model, ans.dc_V, ans.ac_V, ans.damping,
                         ans.frequency_Hz, None, None, ans.elapsed_s, status, reason, ref.kind)
    status, reason = ans.status, ans.reason
    if ref.status == "not-physical" and status != "not-physical":
        # the true response tears the film: no method's answer is an actuator's here
        status, reason = "not-physical", f"the reference: {ref.reason}" + (
            f"; {ans.reason}" if ans.reason else "")
    return MethodRow(ans.method, ans.model, ans.dc_V, ans.ac_V, ans.damping, ans.frequency_Hz,
                     ref.frequency_Hz, ans.frequency_Hz - ref.frequency_Hz, ans.elapsed_s,
                     status, reason, ref.kind)


def run_method(method: str, model: ActuatorModel, op: OperatingPoint, ref: Reference,
               settings: CompareSettings) -> MethodRow:
    """One row: the method's answer, its error against `ref`, cost and status."""
    return row_of(answer(method, model, op, settings), ref)


# -- independent tasks (the engine in labrig.task_runner runs them serially or on Dask) ----
def in_one_process(settings: SweepSettings) -> SweepSettings:
    """The sweep settings with one process: the tasks are the parallel units, and a sweep's
    batches integrate together, so the worker count must not change between runs."""
    return replace(settings, workers=1)


def reference_task(params: ActuatorParams, op: OperatingPoint,
                   settings: SweepSettings) -> Reference:
    """`reference` in one process (a picklable task)."""
    return reference(params, op, in_one_process(settings))


def answer_task(params: ActuatorParams, method: str, model_name: str, op: OperatingPoint,
                settings: CompareSettings) -> Answer:
    """`answer` of one method on one model, built here (a picklable task)."""
    model = build_models(params, (model_name,))[model_name]
    one = replace(settings, sweep=in_one_process(settings.sweep))
    return answer(method, model, op, one)


def measure(params: ActuatorParams, op: OperatingPoint,
            settings: CompareSettings | None = None,
            ref: Reference | None = None,
            on_step: Callable[[str], None] | None = None) -> tuple[Reference, list[MethodRow]]:
    """Every method and model at one operating point, against the reference.

    `on_step(what)` after the reference and after each method and model (1 + methods ×
    models steps; `measure_steps` counts them), for a progress display."""
    settings = settings or CompareSettings()
    ref = ref or reference(params, op, settings.reference)
    if on_step is not None:
        on_step("reference")
    models = build_models(params, settings.models)
    rows = []
    for method in settings.methods:
        for name in settings.models:
            row = run_method(method, models[name], op, ref, settings)
            if on_step is not None:
                on_step(f"{method}/{name}")
            log.info("%s/%s at %g V DC, %g V AC: %s %s", method, name, op.dc_V, op.ac_V,
                     row.status, "" if row.error_Hz is None else f"error {row.error_Hz:+.3g} Hz")
            rows.append(row)
    return ref, rows


def measure_steps(settings: CompareSettings | None = None) -> int:
    """How many times `measure` calls its `on_step`."""
    settings = settings or CompareSettings()
    return 1 + len(settings.methods) * len(settings.models)


def compare(params: ActuatorParams, dc_V: Iterable[float], ac_V: float, damping: float,
            settings: CompareSettings | None = None) -> tuple[list[Reference], list[MethodRow]]:
    """`measure` at each DC voltage."""
    refs, rows = [], []
    for dc in dc_V:
        ref, got = measure(params, OperatingPoint(dc_V=float(dc), ac_V=float(ac_V),
                                                  damping=float(damping)), settings)
        refs.append(ref)
        rows.extend(got)
    return refs, rows


def stability(params: ActuatorParams, damping: float,
              dc_V: Sequence[float] = STABILITY_DC_V, ac_V: Sequence[float] = STABILITY_AC_V,
              settings: CompareSettings | None = None) -> tuple[list[Reference], list[MethodRow]]:
    """`measure` over the Φ_DC × Φ_AC grid: answers, errors and reasons for failures.

    The reference is `grid_reference` (from rest, the branch peak or the orbits' vertex),
    unless `settings` say otherwise at `GRID_REFERENCE_SETTINGS`.
    """
    settings = settings or CompareSettings(reference=GRID_REFERENCE_SETTINGS)
    refs, rows = [], []
    for dc in dc_V:
        for ac in ac_V:
            op = OperatingPoint(dc_V=float(dc), ac_V=float(ac), damping=float(damping))
            ref, got = measure(params, op, settings,
                               ref=grid_reference(params, op, settings.reference))
            refs.append(ref)
            rows.extend(got)
    return refs, rows
