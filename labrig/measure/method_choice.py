"""Which model method a use of the application gets: the scene choice, fed by measurements.

`models.scenes.choose` picks the cheapest method whose *measured* error is within a scene's
budget. Measuring runs the reference ODE sweep (seconds to minutes), so the measurements
are made once per actuator with `labrig model compare` and shipped beside the actuator
file as `<actuator>-methods.csv` (the paper's actuator: `configs/actuators/li2021-methods.csv`,
from `labrig model compare --dc-V 1150,2150,3150 --ac-V 150 --damping 0.02,0.05,0.1 --no-grid
--scheduler none`, docs/response-methods.md). Sweep planning
and the GUI's live overlay ask here; without a table they fall back to small-signal, the
cheapest method, and say so.
"""

from __future__ import annotations

import csv
import logging
from functools import lru_cache
from pathlib import Path

from labrig.models import ActuatorModel, ActuatorParams, ModelError, Resonance
from labrig.models.comparison import MethodRow
from labrig.models.methods import OperatingPoint, resonance
from labrig.models.scenes import Choice, choose

log = logging.getLogger(__name__)

FALLBACK = "small-signal"


def table_path(params: ActuatorParams) -> Path:
    """Where the measured method table of this actuator lives (beside its TOML)."""
    source = Path(params.source)
    return source.with_name(f"{source.stem}-methods.csv")


@lru_cache(maxsize=16)
def _rows(path: Path) -> tuple[MethodRow, ...]:
    if not path.is_file():
        return ()
    with open(path, newline="", encoding="utf-8") as fh:
        # "#" lines are the table's header: which revision and command measured it
        return tuple(_row(r) for r in csv.DictReader(line for line in fh
                                                      if not line.startswith("#")))


def _row(r: dict[str, str]) -> MethodRow:
    def number(key: str) -> float | None:
        return float(r[key]) if r.get(key) not in (None, "") else None

    return MethodRow(
        method=r["method"],
        model=r["model"],
        dc_V=float(r["dc_V"]),
        ac_V=float(r["ac_V"]),
        damping=float(r["damping"]),
        frequency_Hz=number("frequency_Hz"),
        reference_Hz=number("reference_Hz"),
        error_Hz=number("error_Hz"),
        elapsed_s=float(r["elapsed_s"]),
        status=r["status"],
        reason=r.get("reason", "") or "",
        reference_kind=r.get("reference_kind", "") or "",
    )


def method_rows(params: ActuatorParams) -> tuple[MethodRow, ...]:
    return _rows(table_path(params))


def choose_for(scene: str, params: ActuatorParams, op: OperatingPoint) -> Choice | None:
    """The scene's choice at `op`, or None when this actuator has no measured table."""
    rows = method_rows(params)
    if not rows:
        return None
    return choose(scene, op, rows)


def scene_method(scene: str, model: ActuatorModel, op: OperatingPoint) -> tuple[str, str]:
    """(method, why) for `model` in this scene; the fallback when the choice does not apply
    to this model (another model won, or nothing fits)."""
    try:
        choice = choose_for(scene, model.params, op)
    except ModelError as exc:
        return FALLBACK, f"scene choice unavailable ({exc}); {FALLBACK} is the cheapest"
    if choice is None:
        return FALLBACK, (
            f"no measured method table ({table_path(model.params).name}); "
            f"{FALLBACK} is the cheapest"
        )
    if choice.method is None or choice.model != model.name:
        return FALLBACK, f"{choice.reason}; using {FALLBACK} on the {model.name} model"
    return choice.method, choice.reason


def predict_for(scene: str, model: ActuatorModel, op: OperatingPoint) -> tuple[Resonance, str]:
    """The resonance by the scene's method, and a label naming the method and why."""
    method, why = scene_method(scene, model, op)
    log.info("%s at %g V: %s (%s)", scene, op.dc_V, method, why)
    return resonance(method, model, op), why
