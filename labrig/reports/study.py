"""Design studies: a grid of actuator designs × DC voltages, on the task engine.

A study TOML names a base actuator, the DC voltages and the design grid (pre-stretch,
spring stiffness, number of films, material); every design × voltage is one independent
task (`models.design_study.design_point`), run serially or on Dask by `TaskRunner` and
cached like the comparison's. The report folder gets:

- designs.csv: one row per design: its values, the stiffness tuning range Δk/k, the f_r
  range, the highest valid voltage and the first limit met (breakdown, stretch limit,
  pull-in, a slack spring);
- points.csv: every design at every voltage: stretch, true field, f_r, k_end, status;
- study.png: k_end against voltage per design, and Δk/k against the f_r range.

Bad input is one `ConfigError` line naming the file, the key, the value and what is allowed.
"""

from __future__ import annotations

import csv
import itertools
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

from labrig.models.actuator_bounds import RANGES
from labrig.models.config_reader import ConfigReader
from labrig.models.design_study import (
    DESIGN_FIELDS,
    MATERIAL_FIELDS,
    DesignPoint,
    DesignSummary,
    design_params,
    design_sweep,
    summarise,
)
from labrig.models.errors import ConfigError
from labrig.models.parameters import ActuatorParams, load_actuator, preset_path
from labrig.output_file import make_folder, save_figure, write_atomic
from labrig.reports.compare import physics_of
from labrig.task_runner import Task, TaskRunner

#: Study grid key → the actuator file's key whose plausible range applies.
GRID_RANGES = {
    "prestretch_lambda1": "prestretch.lambda1",
    "prestretch_lambda2": "prestretch.lambda2",
    "spring_stiffness_N_per_m": "spring.stiffness_N_per_m",
    "films": "geometry.films",
}
STUDY_METHODS = ("small-signal", "harmonic-balance")
#: The actuator's own material, always available by this name.
OWN_MATERIAL = "actuator"
MAX_DESIGNS = 10000


@dataclass(frozen=True)
class Design:
    """One design of the grid: its index, the values it sets and its parameters."""

    index: int
    values: dict[str, float | int]
    material: str
    params: ActuatorParams


@dataclass(frozen=True)
class Study:
    """A parsed study file."""

    source: str
    name: str
    base: ActuatorParams
    voltages_V: tuple[float, ...]
    method: str
    ac_V: float
    damping: float
    grid: dict[str, tuple[float | int, ...]]
    materials: dict[str, dict[str, float]]

    def designs(self) -> list[Design]:
        """Every combination of the grid's values and materials, in file order."""
        keys = list(self.grid)
        out = []
        for i, combo in enumerate(itertools.product(
                *(self.grid[k] for k in keys), list(self.materials))):
            values = dict(zip(keys, combo[:-1], strict=True))
            material = combo[-1]
            out.append(Design(i, values, material, design_params(
                self.base, values, self.materials[material], name=f"{self.name} #{i}")))
        return out


def read_study(path: str | Path) -> Study:
    """Parse and validate a study TOML (see configs/studies/ and docs/model-studies.md)."""
    path = Path(path)
    doc = ConfigReader.open(path)
    study = doc.table("study")
    name = study.string("name", default=path.stem)
    actuator = study.string("actuator", default="li2021")
    candidate = (path.parent / actuator) if actuator.endswith(".toml") else None
    try:
        base = load_actuator(candidate if candidate is not None else preset_path(actuator))
    except ConfigError as exc:
        raise ConfigError(f"{doc.source}: study.actuator = {actuator!r}: {exc}") from None
    voltages = study.number_list("voltages_V", ge=0.0)
    if list(voltages) != sorted(set(voltages)):
        raise study.fail("voltages_V", list(voltages), "must be increasing, without repeats")
    method = study.string("method", default="small-signal", choices=STUDY_METHODS)
    dynamic = method == "harmonic-balance"
    ac_V = study.number("ac_V", default=150.0 if dynamic else 0.0, ge=0.0,
                        why="the AC amplitude harmonic balance is driven at")
    damping = study.number("damping", default=0.02 if dynamic else 0.0, ge=0.0, lt=1.0,
                           why="a damping ratio")
    if dynamic and (ac_V <= 0 or damping <= 0):
        raise study.fail("ac_V" if ac_V <= 0 else "damping", ac_V if ac_V <= 0 else damping,
                         "must be > 0 with method = 'harmonic-balance' (a forced response)")
    study.done()
    grid_doc = doc.table("grid", required=False)
    raw = grid_doc.mapping_all()
    allowed_keys = (*DESIGN_FIELDS, "material")
    for key in raw:
        if key not in allowed_keys:
            raise ConfigError(f"{doc.source}: {grid_doc.dotted(key)}: unknown key (allowed "
                              f"here: {', '.join(allowed_keys)})")
    grid = {key: _grid_values(grid_doc, key, raw[key]) for key in DESIGN_FIELDS if key in raw}
    material_names: tuple[str, ...] = (OWN_MATERIAL,)
    if "material" in raw:
        material_names = _names(grid_doc, "material", raw["material"])
    tables = doc.table("materials", required=False)
    materials: dict[str, dict[str, float]] = {}
    for mname in material_names:
        if mname == OWN_MATERIAL and not tables.has(mname):
            materials[mname] = {}
            continue
        if not tables.has(mname):
            raise grid_doc.fail("material", list(material_names),
                                f"names a material {mname!r} with no [materials.{mname}] table "
                                f"(or use {OWN_MATERIAL!r}, the actuator's own)")
        materials[mname] = _material(tables.table(mname))
    tables.done()
    doc.done()
    count = math.prod(len(v) for v in grid.values()) * len(materials)
    if count * len(voltages) > MAX_DESIGNS * 10:
        raise ConfigError(f"{doc.source}: grid: {count} designs × {len(voltages)} voltages is "
                          f"more than {MAX_DESIGNS * 10} points; split the study")
    return Study(doc.source, name, base, voltages, method, ac_V, damping, grid, materials)


def _grid_values(doc: ConfigReader, key: str, raw: Any) -> tuple[float | int, ...]:
    rng = RANGES[GRID_RANGES[key]]
    integer = key == "films"
    kind = "whole numbers" if integer else "finite numbers"
    allowed = (f"must be a non-empty list of {kind} in [{rng.lo:g}, {rng.hi:g}], without "
               f"repeats ({rng.why})")
    if not isinstance(raw, list) or not raw or len(set(raw)) != len(raw):
        raise doc.fail(key, raw, allowed)
    for item in raw:
        ok = (isinstance(item, int) if integer else isinstance(item, int | float))
        if (not ok or isinstance(item, bool) or not math.isfinite(item)
                or not rng.lo <= item <= rng.hi):
            raise doc.fail(key, raw, allowed)
    return tuple(int(v) if integer else float(v) for v in raw)


def _names(doc: ConfigReader, key: str, raw: Any) -> tuple[str, ...]:
    if (not isinstance(raw, list) or not raw or not all(isinstance(v, str) for v in raw)
            or len(set(raw)) != len(raw)):
        raise doc.fail(key, raw, "must be a non-empty list of material names without repeats")
    return tuple(raw)


def _material(doc: ConfigReader) -> dict[str, float]:
    out = {}
    for key in MATERIAL_FIELDS:
        if doc.has(key):
            out[key] = doc.number(key, **RANGES[f"material.{key}"].bounds())
    doc.done()
    return out


# -- running ----------------------------------------------------------------------------------
def _encode_points(points: Sequence[DesignPoint]) -> list[dict[str, Any]]:
    return [asdict(p) for p in points]


def _decode_points(d: list[dict[str, Any]]) -> list[DesignPoint]:
    return [DesignPoint(**p) for p in d]


def study_tasks(study: Study, designs: Sequence[Design]) -> list[Task]:
    """One task per design (all its voltages), cached by the design's physics."""
    return [Task(design_sweep, (d.index, d.params, study.voltages_V, study.method, study.ac_V,
                                study.damping),
                 kind="design-sweep",
                 inputs={"params": physics_of(d.params), "voltages_V": study.voltages_V,
                         "method": study.method, "ac_V": study.ac_V, "damping": study.damping,
                         "design": d.index},
                 encode=_encode_points, decode=_decode_points, label=f"design {d.index}")
            for d in designs]


def run_study(study: Study, runner: TaskRunner) -> tuple[list[Design], list[DesignPoint],
                                                         list[DesignSummary]]:
    """Every design at every voltage, and each design's summary."""
    designs = study.designs()
    per_design = runner.run(study_tasks(study, designs), "designs")
    points = [p for pts in per_design for p in pts]
    summaries = [summarise(d.index, pts) for d, pts in zip(designs, per_design, strict=True)]
    return designs, points, summaries


# -- output -----------------------------------------------------------------------------------
def design_columns(study: Study) -> tuple[str, ...]:
    summary = tuple(f.name for f in fields(DesignSummary) if f.name != "design")
    return ("design", *study.grid, "material", *summary)


POINT_COLUMNS = tuple(f.name for f in fields(DesignPoint))


def _cell(value: object) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ""
    return str(value)


def write_study(study: Study, out: Path, designs: Sequence[Design],
                points: Sequence[DesignPoint], summaries: Sequence[DesignSummary]) -> list[str]:
    """designs.csv, points.csv and study.png into `out`; returns the names written."""
    make_folder(out)

    def write_designs(fh: Any) -> None:
        writer = csv.writer(fh)
        columns = design_columns(study)
        writer.writerow(columns)
        for d, s in zip(designs, summaries, strict=True):
            row = {"design": d.index, **d.values, "material": d.material} | asdict(s)
            writer.writerow([_cell(row[c]) for c in columns])

    def write_points(fh: Any) -> None:
        writer = csv.writer(fh)
        writer.writerow(POINT_COLUMNS)
        for p in points:
            writer.writerow([_cell(getattr(p, c)) for c in POINT_COLUMNS])

    write_atomic(out / "designs.csv", write_designs)
    write_atomic(out / "points.csv", write_points)
    plot_study(study, designs, points, summaries, out / "study.png")
    return ["designs.csv", "points.csv", "study.png"]


def _design_label(d: Design) -> str:
    short = {"prestretch_lambda1": "λ1p", "prestretch_lambda2": "λ2p",
             "spring_stiffness_N_per_m": "k_s", "films": "films"}
    parts = [f"{short[k]} {v:g}" for k, v in d.values.items()]
    if d.material != OWN_MATERIAL or len(parts) == 0:
        parts.append(d.material)
    return ", ".join(parts)


def plot_study(study: Study, designs: Sequence[Design], points: Sequence[DesignPoint],
               summaries: Sequence[DesignSummary], path: Path) -> None:
    """Left: k_end against Φ_DC per design (valid points joined, the limit marked ×).
    Right: each design's Δk/k against its f_r range (a bar from f_min to f_max)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (left, right) = plt.subplots(1, 2, figsize=(15, 6.5), constrained_layout=True)
    cmap = plt.get_cmap("viridis")
    n = max(1, len(designs) - 1)
    by_design: dict[int, list[DesignPoint]] = {}
    for p in points:
        by_design.setdefault(p.design, []).append(p)
    show_labels = len(designs) <= 12
    for d, s in zip(designs, summaries, strict=True):
        colour = cmap(d.index / n)
        pts = sorted(by_design.get(d.index, []), key=lambda p: p.dc_V)
        ok = [p for p in pts if p.status == "ok" and p.stiffness_N_per_m is not None]
        if ok:
            left.plot([p.dc_V / 1e3 for p in ok], [p.stiffness_N_per_m for p in ok], "-o",
                      ms=3, color=colour, label=_design_label(d) if show_labels else None)
        if s.limit_dc_V is not None and ok:
            left.plot(s.limit_dc_V / 1e3, ok[-1].stiffness_N_per_m, "x", ms=9, color=colour)
        if s.stiffness_tuning is not None and s.f_min_Hz is not None:
            right.plot([s.f_min_Hz, s.f_max_Hz], [s.stiffness_tuning * 100] * 2, "-|",
                       color=colour, lw=2, ms=8)
    left.set_yscale("log")
    left.set_xlabel("Φ_DC [kV]")
    left.set_ylabel("stiffness k_end [N/m]  (free end, (ρΩ/3)·ω²)")
    left.set_title("Stiffness against voltage, while the film survives\n"
                   "(× at the voltage of the first limit: breakdown, stretch limit, pull-in)",
                   fontsize=10)
    left.grid(True, alpha=0.3)
    if show_labels:
        left.legend(fontsize=8, title="design", title_fontsize=8)
    right.set_xlabel("resonance range f_r [Hz] over the valid voltages")
    right.set_ylabel("stiffness tuning range Δk/k [%]")
    right.set_title("Tuning range against the resonance range (one bar per design)",
                    fontsize=10)
    right.grid(True, alpha=0.3)
    invalid = sum(1 for s in summaries if s.valid_points == 0)
    if invalid:
        right.text(0.01, 0.01, f"{invalid} design(s) valid at no voltage (designs.csv says why)",
                   transform=right.transAxes, fontsize=8, color="#d62728")
    fig.suptitle(f"Design study {study.name!r}: {len(designs)} designs × "
                 f"{len(study.voltages_V)} voltages, f_r by {study.method}", fontsize=12)
    fig.colorbar(plt.cm.ScalarMappable(norm=plt.Normalize(0, n), cmap=cmap), ax=right,
                 label="design number (designs.csv)")
    save_figure(fig, path, dpi=100)
    plt.close(fig)
