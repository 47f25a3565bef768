"""The comparison report: CSV tables, the two charts and a summary in words.

`write_report` runs `models.comparison` (compare at the given DC voltages and dampings,
then the stability grid) and writes into a folder:

- compare.csv: every method and model at each voltage and damping; compare.png: compute
  time against |error| on log axes at the first damping;
- damping.png (when several dampings are given): each method's |error| against ζ_d;
- stability.csv, stability.png: the Φ_DC × Φ_AC grid, per method and model: the error, or why
  it failed;
- summary.md: the comparison in words, the paper's printed values beside ours.

matplotlib lives here, in the application layer (models/ is numpy + scipy only).
"""

from __future__ import annotations

import csv
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

from labrig.models.comparison import (
    GRID_REFERENCE_SETTINGS,
    METHODS,
    MODELS,
    STABILITY_AC_V,
    STABILITY_DC_V,
    STATIC_METHODS,
    VALID_ERROR_HZ,
    Answer,
    CompareSettings,
    MethodRow,
    Reference,
    answer_task,
    grid_reference_task,
    in_one_process,
    reference_task,
    row_of,
)
from labrig.models.errors import ConfigError
from labrig.models.frequency_sweep import SweepSettings
from labrig.models.methods import OperatingPoint
from labrig.models.parameters import ActuatorParams
from labrig.output_file import make_folder, save_figure, write_atomic, write_text
from labrig.result_cache import ResultCache
from labrig.task_runner import SERIAL, Task, TaskRunner

COLUMNS = ("method", "model", "dc_V", "ac_V", "damping", "frequency_Hz", "reference_Hz",
           "error_Hz", "elapsed_s", "status", "reason")
#: The map's rows also say what their reference is (`models.comparison.REFERENCE_KINDS`).
STABILITY_COLUMNS = (*COLUMNS, "reference_kind")

#: The paper's printed values (Li et al. 2021, §4), shown beside ours; never used as results.
PAPER_SWEEP_HZ = {1150.0: 239.2, 2150.0: 237.7, 3150.0: 236.7}  # its (2-9) sweep, 150 V AC
PAPER_ELM_HZ = {1150.0: 278.9, 2150.0: 277.4, 3150.0: 275.1}  # its (3-16)
PAPER_MEASURED_HZ = {2150.0: 246.0}  # experiment, 2150 + 150 sin 2πft

METHOD_MARKERS = {"small-signal": "o", "elm-paper": "X", "elm": "s", "ode-sweep": "^",
                  "harmonic-balance": "D"}
STATUS_COLOURS = {
    "not-physical": "#e377c2", "stretch-limit": "#3b3b3b", "outside-valid-range": "#4a90d9",
    "no-convergence": "#9467bd",
    "linearisation-invalid": "#8c564b", "no-drive": "#bdbdbd", "no-reference": "#e0e0e0",
    "model-error": "#7f7f7f",
}
#: A folded cell's mark (its reference kind), in the cell's upper right corner.
FOLD_MARKERS = {"branch-peak": "^", "orbit-vertex": "v"}
#: Hatching over a not-physical cell, so it stands apart from the failures' colours.
NP_HATCH = "////"
#: The looser boundary on the map: the live overlay's budget (`models.scenes`).
LOOSE_VALID_ERROR_HZ = 1.0
STATUS_CODES = {
    "not-physical": "NP", "stretch-limit": "SL", "outside-valid-range": "VR",
    "no-convergence": "NC",
    "linearisation-invalid": "LI", "no-drive": "ND", "no-reference": "NR", "model-error": "ME",
}


@dataclass(frozen=True)
class ReportTimes:
    compare_s: float
    stability_s: float

    @property
    def total_s(self) -> float:
        return self.compare_s + self.stability_s


# -- the tasks ------------------------------------------------------------------------------
def physics_of(params: ActuatorParams) -> ActuatorParams:
    """The parameters without their labels (name, file): the cache key of the physics."""
    return replace(params, name="", source="")


def _reference_decoder(settings: SweepSettings) -> Callable[[dict], Reference]:
    return lambda d: Reference(**d, settings=settings)


def _encode_reference(ref: Reference) -> dict[str, object]:
    return {k: v for k, v in asdict(ref).items() if k != "settings"}


def _decode_answer(d: dict[str, object]) -> Answer:
    return Answer(**d)  # type: ignore[arg-type]


#: Orders of magnitude of a task's time on the bench PC, for the progress line's first
#: guesses only (docs/investigations/2026-12-24-model-compare-and-studies.md, "Model compare"):
#: replaced by measured means as
#: each method's first tasks finish.
_COST_HINT_S = {"ode-sweep": 5.0, "harmonic-balance": 0.5, "small-signal": 1e-3,
                "elm-paper": 1e-3, "elm": 1e-3}


def drive_order(op: OperatingPoint) -> float:
    """A fraction in [0, 1) that grows with a cell's expected cost: within one priority,
    the dearest cells go first. The cost is Φ_AC + Φ_DC/10: a least-squares fit to the 40
    driven reference sweeps of a cold 9 × 6 map (2026-12-24) gave 0.82 s + 0.72 ms/V·Φ_AC
    + 0.076 ms/V·Φ_DC, a ratio of 0.105."""
    x = (abs(op.ac_V) + 0.1 * abs(op.dc_V)) / 1000.0
    return x / (1.0 + x)


def tasks_at(params: ActuatorParams, op: OperatingPoint, settings: CompareSettings,
             grid: bool = False) -> list[Task]:
    """The reference and every method × model at `op`: independent tasks.

    `grid`: the stability grid's reference (`models.comparison.grid_reference`: from rest,
    the branch peak or the orbits' vertex, as harmonic balance's Floquet analysis says),
    else the comparison's (from rest).

    Every task is cached (kind "reference" or "answer"): a warm run computes nothing and
    starts no cluster; an answer's elapsed time is the one measured when it was computed.
    """
    physics = physics_of(params)
    where = f"{op.dc_V:g} V + {op.ac_V:g} V"
    order = drive_order(op)
    ref_settings = in_one_process(settings.reference)  # what reference_task runs
    tasks = [Task(grid_reference_task if grid else reference_task,
                  (params, op, settings.reference),
                  kind="grid-reference" if grid else "reference",
                  inputs={"params": physics, "op": op, "settings": ref_settings},
                  encode=_encode_reference, decode=_reference_decoder(ref_settings),
                  label=f"reference at {where}", priority=2 + order, group="reference",
                  cost_hint_s=10.0)]
    for method in settings.methods:
        for model in settings.models:
            used = {"ode-sweep": in_one_process(settings.sweep),
                    "harmonic-balance": settings.hb}.get(method)
            tasks.append(Task(
                answer_task, (params, method, model, op, settings),
                kind="answer",
                inputs={"params": physics, "method": method, "model": model, "op": op,
                        "settings": used},
                encode=asdict, decode=_decode_answer, label=f"{method} ({model}) at {where}",
                priority=order + (2 if method == "ode-sweep" else 0 if method in STATIC_METHODS
                                  else 1),
                group=f"{method} ({model})", cost_hint_s=_COST_HINT_S[method]))
    return tasks


def measure_all(params: ActuatorParams, ops: Sequence[OperatingPoint],
                settings: CompareSettings, runner: TaskRunner,
                label: str = "tasks", grid: bool = False
                ) -> tuple[list[Reference], list[MethodRow]]:
    """References and rows at every operating point, run as one batch of tasks (`grid`:
    with the stability grid's references)."""
    per_op = [tasks_at(params, op, settings, grid) for op in ops]
    flat = [t for tasks in per_op for t in tasks]
    results = runner.run(flat, label)
    refs, rows, i = [], [], 0
    for tasks in per_op:
        ref, answers = results[i], results[i + 1 : i + len(tasks)]
        i += len(tasks)
        refs.append(ref)
        rows += [row_of(a, ref) for a in answers]
    return refs, rows


# -- CSV ------------------------------------------------------------------------------------
def _cell(value: object) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ValueError("refusing to write a non-finite number")
        return repr(value)
    return str(value)


def write_rows(path: Path, rows: Sequence[MethodRow], with_reason: bool) -> None:
    columns = STABILITY_COLUMNS if with_reason else COLUMNS

    def write(fh: Any) -> None:
        writer = csv.writer(fh)
        writer.writerow(columns)
        for r in rows:
            writer.writerow([_cell(getattr(r, c)) for c in columns])

    write_atomic(path, write)


def read_rows(path: Path) -> list[MethodRow]:
    """Rows of a compare.csv or stability.csv (the scene choice's measurements)."""
    try:
        with path.open(newline="", encoding="utf-8") as fh:
            data = list(csv.DictReader(line for line in fh if not line.startswith("#")))
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read measurements ({exc.strerror})") from None
    rows = []
    for i, d in enumerate(data, start=2):
        try:
            rows.append(MethodRow(
                method=d["method"], model=d["model"], dc_V=float(d["dc_V"]),
                ac_V=float(d["ac_V"]), damping=float(d["damping"]),
                frequency_Hz=_opt(d["frequency_Hz"]), reference_Hz=_opt(d["reference_Hz"]),
                error_Hz=_opt(d["error_Hz"]), elapsed_s=float(d["elapsed_s"]),
                status=d["status"], reason=d.get("reason", "") or "",
                reference_kind=d.get("reference_kind", "") or "",
            ))
        except (KeyError, ValueError, TypeError) as exc:
            raise ConfigError(f"{path}: line {i}: not a measurement row ({exc})") from None
    return rows


def _opt(text: str) -> float | None:
    return None if text == "" else float(text)


def read_measurements(folder: Path) -> list[MethodRow]:
    """compare.csv and, if present, stability.csv of a report folder."""
    rows = read_rows(folder / "compare.csv")
    if (folder / "stability.csv").is_file():
        rows += read_rows(folder / "stability.csv")
    return rows


# -- charts ---------------------------------------------------------------------------------
def plot_compare(rows: Sequence[MethodRow], refs: Sequence[Reference], path: Path) -> None:
    """Compute time (log) against |error| (log): speed against accuracy at a glance."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    voltages = sorted({r.dc_V for r in rows})
    cmap = plt.get_cmap("viridis")
    colours = {v: cmap(0.15 + 0.7 * i / max(1, len(voltages) - 1)) for i, v in enumerate(voltages)}
    # A fixed layout: a layout engine would measure every tick of both log axes and draw
    # the figure twice (most of this chart's time); the legend gets a fixed right margin.
    fig, ax = plt.subplots(figsize=(11, 7.5))
    fig.subplots_adjust(left=0.8 / 11, right=1 - 2.75 / 11, bottom=0.65 / 7.5, top=1 - 0.6 / 7.5)
    floor = 1e-4
    groups: dict[tuple[str, str], list[tuple[float, float]]] = {}
    for r in rows:
        if r.error_Hz is None:
            continue
        y = max(abs(r.error_Hz), floor)
        filled = r.model == "full"
        ax.scatter(r.elapsed_s, y, s=90, marker=METHOD_MARKERS.get(r.method, "o"),
                   facecolors=colours[r.dc_V] if filled else "none",
                   edgecolors=colours[r.dc_V], linewidths=1.8, zorder=3)
        groups.setdefault((r.method, r.model), []).append((r.elapsed_s, y))
    for (method, model), pts in groups.items():
        x = math.exp(sum(math.log(p[0]) for p in pts) / len(pts))
        y = max(p[1] for p in pts)
        offset = (10, -16) if model == "full" else (8, 8)  # keep the two models' labels apart
        ax.annotate(f"{method} ({model})", (x, y), xytext=offset, textcoords="offset points",
                    fontsize=9, bbox={"boxstyle": "round,pad=0.2", "fc": "white", "alpha": 0.8})
    ax.axhline(0.05, color="0.4", ls="--", lw=1)
    ax.text(2e-6, 0.05, " 0.05 Hz (offline budget)",
            va="bottom", fontsize=8, color="0.3")
    ax.axvline(1e-3, color="0.4", ls=":", lw=1)
    live_label = ax.text(1e-3, 1.0, " 1 ms (live overlay)", rotation=90, va="bottom",
                         fontsize=8, color="0.3")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlim(1e-6, max(100.0, max(r.elapsed_s for r in rows) * 3))
    errors = [abs(r.error_Hz) for r in rows if r.error_Hz is not None]
    ax.set_ylim(max(floor, min(errors, default=floor)) / 4,
                max(200.0, max(errors, default=1.0) * 3))
    live_label.set_y(ax.get_ylim()[0] * 1.3)
    ax.set_xlabel("compute time per answer [s]  (log)")
    ax.set_ylabel("|resonance error| against the reference [Hz]  (log)")
    ac = rows[0].ac_V if rows else 0.0
    damping = rows[0].damping if rows else 0.0
    ax.set_title(f"Resonance methods: speed against accuracy (Φ_AC = {ac:g} V, ζ_d = {damping:g})"
                 "\nreference: ODE sweep of the full model at tight tolerance; lower left is "
                 "better", fontsize=11)
    ax.grid(True, which="major", alpha=0.3)
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], marker=METHOD_MARKERS[m], ls="", color="0.3", markersize=9,
                      label=m) for m in METHODS]
    handles += [Line2D([], [], marker="o", ls="", markerfacecolor=colours[v],
                       markeredgecolor=colours[v], markersize=9, label=f"{v:g} V DC")
                for v in voltages]
    handles += [Line2D([], [], marker="o", ls="", markerfacecolor="0.3", color="0.3",
                       label="full model (filled)"),
                Line2D([], [], marker="o", ls="", markerfacecolor="none", color="0.3",
                       label="cubic model (hollow)")]
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=9,
              title="marker = method, colour = voltage", title_fontsize=9)
    failed = [r for r in rows if r.error_Hz is None]
    if failed:
        ax.text(0.01, 0.01, "no answer: " + "; ".join(
            f"{r.method} ({r.model}) {r.dc_V:g} V: {r.status}" for r in failed),
            transform=ax.transAxes, fontsize=8, color="#d62728", va="bottom")
    save_figure(fig, path, dpi=110)
    plt.close(fig)


def plot_stability(rows: Sequence[MethodRow], path: Path) -> None:
    """One panel per method and model over Φ_DC × Φ_AC: |error|, or a coded failure."""
    fig = stability_figure(rows)  # (selects the Agg backend)
    import matplotlib.pyplot as plt

    save_figure(fig, path, dpi=100)
    plt.close(fig)


def stability_figure(rows: Sequence[MethodRow]) -> Any:
    """The stability chart (a pyplot figure: close it after use).

    Each panel's cells are one `pcolormesh` of RGBA colours (not one patch per cell), its
    labels one collection of outlines (`CellLabels`), and the figure has a fixed layout
    (`_stability_axes`): on the 9 × 6 map these three made drawing about 3× cheaper.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    from matplotlib.collections import LineCollection, PatchCollection
    from matplotlib.colors import LogNorm, to_rgba
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch, Rectangle

    dcs = sorted({r.dc_V for r in rows})
    acs = sorted({r.ac_V for r in rows})
    methods = [m for m in METHODS if any(r.method == m for r in rows)]
    models = [m for m in MODELS if any(r.model == m for r in rows)]
    norm = LogNorm(vmin=1e-2, vmax=1e2)
    cmap = plt.get_cmap("RdYlGn_r")
    fig, axes, cax = _stability_axes(plt, len(models), len(methods))
    index = {(r.method, r.model, r.dc_V, r.ac_V): r for r in rows}
    labels = CellLabels(size_pt=8.0)
    x_edges = np.arange(len(dcs) + 1) - 0.5
    y_edges = np.arange(len(acs) + 1) - 0.5
    for i, model in enumerate(models):
        for j, method in enumerate(methods):
            ax = axes[i][j]
            colours = np.zeros((len(acs), len(dcs), 4))  # transparent where no row
            cell_labels = []
            for xi, dc in enumerate(dcs):
                for yi, ac in enumerate(acs):
                    r = index.get((method, model, dc, ac))
                    if r is None:
                        continue
                    if r.error_Hz is not None and r.status == "ok":
                        colours[yi, xi] = cmap(norm(min(max(abs(r.error_Hz), 1e-2), 1e2)))
                        text = _short(abs(r.error_Hz))
                        txt_colour = "black"
                    else:
                        colours[yi, xi] = to_rgba(STATUS_COLOURS.get(r.status, "#7f7f7f"))
                        text = STATUS_CODES.get(r.status, "?")
                        if r.error_Hz is not None:
                            text += f"\n{_short(abs(r.error_Hz))}"
                        txt_colour = "white" if r.status in ("stretch-limit",
                                                             "linearisation-invalid") else "black"
                    cell_labels.append((xi, yi, text, txt_colour))
            ax.pcolormesh(x_edges, y_edges, colours, edgecolors="white", linewidth=0.7)
            beyond = [(xi, yi) for xi, dc in enumerate(dcs) for yi, ac in enumerate(acs)
                      if (r := index.get((method, model, dc, ac))) is not None
                      and r.status == "not-physical"]
            if beyond:  # beyond the film is an answer, not a failure: hatched, apart
                ax.add_collection(PatchCollection(
                    [Rectangle((x - 0.5, y - 0.5), 1.0, 1.0) for x, y in beyond],
                    facecolor="none", edgecolor="white", hatch=NP_HATCH, linewidth=0.0,
                    zorder=2))
            for kind, marker in FOLD_MARKERS.items():
                at = [(xi + 0.33, yi + 0.3) for xi, dc in enumerate(dcs)
                      for yi, ac in enumerate(acs)
                      if (r := index.get((method, model, dc, ac))) is not None
                      and r.reference_kind == kind]
                if at:
                    ax.scatter(*zip(*at, strict=True), marker=marker, s=16, c="black",
                               linewidths=0, zorder=5)
            labels.draw(ax, cell_labels)
            for limit, style in ((VALID_ERROR_HZ, "-"), (LOOSE_VALID_ERROR_HZ, "--")):
                valid = [[_valid(index.get((method, model, dc, ac)), limit) for ac in acs]
                         for dc in dcs]
                segments = boundary_segments(valid)
                if segments:
                    ax.add_collection(LineCollection(segments, colors="black", linewidths=2.2,
                                                     linestyles=style, zorder=4))
            ax.set_xlim(-0.5, len(dcs) - 0.5)
            ax.set_ylim(-0.5, len(acs) - 0.5)
            ax.set_xticks(range(len(dcs)), [f"{d / 1e3:g}" for d in dcs])
            ax.set_yticks(range(len(acs)), [f"{a / 1e3:g}" for a in acs])
            ax.set_title(f"{method} ({model})", fontsize=10)
            if i == len(models) - 1:
                ax.set_xlabel("Φ_DC [kV]")
            if j == 0:
                ax.set_ylabel("Φ_AC [kV]")
    sm = plt.cm.ScalarMappable(norm=norm, cmap=cmap)
    fig.colorbar(sm, cax=cax, label="|error| against the reference [Hz]  (number in the cell)")
    legend = [Patch(facecolor=STATUS_COLOURS[s], edgecolor="white",
                    hatch=NP_HATCH if s == "not-physical" else None,
                    label=f"{STATUS_CODES[s]}: {s}" + (" (beyond the film at rest: an answer,"
                                                       " not a failure)"
                                                       if s == "not-physical" else ""))
              for s in STATUS_COLOURS]
    legend += [Line2D([], [], marker=FOLD_MARKERS["branch-peak"], ls="", color="black",
                      markersize=5, label="folded: reference = the branch peak"),
               Line2D([], [], marker=FOLD_MARKERS["orbit-vertex"], ls="", color="black",
                      markersize=5, label="folded: reference = the orbits' vertex")]
    legend += [Line2D([], [], color="black", lw=2.2, ls="-",
                      label=f"validity boundary: ok within {VALID_ERROR_HZ:g} Hz"),
               Line2D([], [], color="black", lw=2.2, ls="--",
                      label=f"validity boundary: ok within {LOOSE_VALID_ERROR_HZ:g} Hz")]
    fig.legend(handles=legend, loc="lower center", bbox_to_anchor=(0.5, 0.0), ncol=4,
               fontsize=9,
               title="no trusted answer (code in the cell; a number below it is the error "
                     "of the untrusted answer)", title_fontsize=9)
    damping = rows[0].damping if rows else 0.0
    fig.suptitle(f"Where each method works: |error| in Hz, or why it failed (ζ_d = {damping:g};"
                 " reference: the full model's ODE sweep from rest, or where it folds its "
                 "branch peak)", fontsize=12)
    return fig


class CellLabels:
    """Centred cell labels drawn as one collection of glyph outlines per panel.

    One `Text` per cell (540 on the 9 × 6 map) made text layout most of the chart's time.
    The labels repeat ("NC", "<0.01", "0.012"), so each distinct label becomes a path once
    (`TextPath`, the same font as text) and each panel draws all its labels in one
    `PathCollection`. The offsets place the lines as `ax.text(..., ha="center",
    va="center")` does with matplotlib's default font (checked against it to a pixel).
    """

    LINE_STEP = 1.275  # baseline to baseline, in font sizes (line spacing 1.2)
    BASELINE = -0.3625  # a single line's baseline below the centre, in font sizes
    MULTILINE_RAISE = 0.0875  # several lines sit this much higher, in font sizes

    def __init__(self, size_pt: float) -> None:
        from matplotlib.font_manager import FontProperties

        self.size_pt = size_pt
        self._font = FontProperties(size=size_pt)
        self._paths: dict[str, Any] = {}

    def path(self, text: str) -> Any:
        """The label's outline in points, centred on (0, 0)."""
        if text not in self._paths:
            import numpy as np
            from matplotlib.path import Path as MplPath
            from matplotlib.textpath import TextPath

            lines = text.split("\n")
            size = self.size_pt
            raise_ = self.MULTILINE_RAISE * size if len(lines) > 1 else 0.0
            vertices, codes = [], []
            for k, line in enumerate(lines):
                glyphs = TextPath((0, 0), line, prop=self._font)
                xs = glyphs.vertices[:, 0]  # (`get_extents` is exact but 10× slower)
                dy = ((len(lines) - 1) / 2 - k) * self.LINE_STEP * size + self.BASELINE * size
                shift = np.array([-(xs.min() + xs.max()) / 2 if len(xs) else 0.0, dy + raise_])
                vertices.append(glyphs.vertices + shift)
                codes.append(glyphs.codes)
            self._paths[text] = MplPath(np.concatenate(vertices), np.concatenate(codes))
        return self._paths[text]

    def draw(self, ax: Any, items: Sequence[tuple[float, float, str, str]]) -> None:
        """(x, y, text, colour) labels centred at data points of `ax`."""
        if not items:
            return
        from matplotlib.collections import PathCollection
        from matplotlib.transforms import Affine2D

        fig = ax.figure  # (get_figure(root=True) needs matplotlib 3.10; >= 3.8 is allowed)
        ax.add_collection(PathCollection(
            [self.path(text) for _, _, text, _ in items],
            offsets=[(x, y) for x, y, _, _ in items], offset_transform=ax.transData,
            transform=Affine2D().scale(1 / 72) + fig.dpi_scale_trans,
            facecolors=[colour for *_, colour in items], edgecolors="none", zorder=3),
            autolim=False)


#: The stability chart's fixed layout, inches: margins, gaps between panels, colour bar.
_MAP_LEFT_IN, _MAP_RIGHT_IN, _MAP_TOP_IN, _MAP_BOTTOM_IN = 0.7, 1.35, 0.65, 1.5
_MAP_WSPACE_IN, _MAP_HSPACE_IN = 0.45, 0.6
_MAP_CBAR_GAP_IN, _MAP_CBAR_WIDTH_IN = 0.35, 0.17


def _stability_axes(plt: Any, rows: int, cols: int) -> tuple[Any, list[list[Any]], Any]:
    """The figure, its panels and the colour bar's axes, placed at fixed inches.

    A layout engine (constrained or tight) measures every tick label and then draws the whole
    figure once more before saving; with ten panels of 54 cells that was most of a warm
    `model compare`. The chart's parts have fixed sizes (fonts, labels of at most a few
    characters), so fixed margins hold them.
    """
    width = 3.3 * cols + 1.5
    height = 3.2 * rows + 1.6
    fig = plt.figure(figsize=(width, height))
    panel_w = (width - _MAP_LEFT_IN - _MAP_RIGHT_IN - (cols - 1) * _MAP_WSPACE_IN) / cols
    panel_h = (height - _MAP_TOP_IN - _MAP_BOTTOM_IN - (rows - 1) * _MAP_HSPACE_IN) / rows
    grid = fig.add_gridspec(rows, cols, left=_MAP_LEFT_IN / width,
                            right=1 - _MAP_RIGHT_IN / width, bottom=_MAP_BOTTOM_IN / height,
                            top=1 - _MAP_TOP_IN / height, wspace=_MAP_WSPACE_IN / panel_w,
                            hspace=_MAP_HSPACE_IN / panel_h)
    axes = [[fig.add_subplot(grid[i, j]) for j in range(cols)] for i in range(rows)]
    block_h = 1 - (_MAP_TOP_IN + _MAP_BOTTOM_IN) / height
    cax = fig.add_axes((1 - (_MAP_RIGHT_IN - _MAP_CBAR_GAP_IN) / width,
                        _MAP_BOTTOM_IN / height + 0.2 * block_h,
                        _MAP_CBAR_WIDTH_IN / width, 0.6 * block_h))
    return fig, axes, cax


def _valid(row: MethodRow | None, limit_Hz: float) -> bool:
    """An "ok" answer within `limit_Hz` of the reference."""
    return (row is not None and row.status == "ok" and row.error_Hz is not None
            and abs(row.error_Hz) <= limit_Hz)


def boundary_segments(valid: Sequence[Sequence[bool]]) -> list[tuple[tuple[float, float],
                                                                      tuple[float, float]]]:
    """Cell edges between a valid and an invalid cell; `valid[x][y]`, cells centred on
    integer (x, y). The edges of the map are not boundaries (nothing is known beyond)."""
    out = []
    nx = len(valid)
    ny = len(valid[0]) if nx else 0
    for x in range(nx):
        for y in range(ny):
            if x + 1 < nx and valid[x][y] != valid[x + 1][y]:
                out.append(((x + 0.5, y - 0.5), (x + 0.5, y + 0.5)))
            if y + 1 < ny and valid[x][y] != valid[x][y + 1]:
                out.append(((x - 0.5, y + 0.5), (x + 0.5, y + 0.5)))
    return out


def _short(value: float) -> str:
    """A cell label without exponents: <0.01, 0.012, 0.34, 13, 210."""
    if value >= 10:
        return f"{value:.0f}"
    return f"{value:.2g}" if value >= 0.01 else "<0.01"


# -- error against damping ------------------------------------------------------------------
def plot_damping(rows: Sequence[MethodRow], path: Path) -> None:
    """|error| (log) against ζ_d, one panel per DC voltage, one line per method and model."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    voltages = sorted({r.dc_V for r in rows})
    dampings = sorted({r.damping for r in rows})
    cmap = plt.get_cmap("tab10")
    colours = {m: cmap(i) for i, m in enumerate(METHODS)}
    fig, axes = plt.subplots(1, len(voltages), figsize=(5.2 * len(voltages) + 2.5, 5.5),
                             squeeze=False, sharey=True, constrained_layout=True)
    floor = 1e-4
    for ax, dc in zip(axes[0], voltages, strict=True):
        for method in METHODS:
            for model in MODELS:
                sel = sorted((r for r in rows
                              if (r.method, r.model, r.dc_V) == (method, model, dc)),
                             key=lambda r: r.damping)
                pts = [(r.damping, max(abs(r.error_Hz), floor)) for r in sel
                       if r.error_Hz is not None]
                if not pts:
                    continue
                ax.plot(*zip(*pts, strict=True), marker=METHOD_MARKERS.get(method, "o"),
                        color=colours[method], ls="-" if model == "full" else "--",
                        markerfacecolor=colours[method] if model == "full" else "none",
                        label=f"{method} ({model})")
        failed = [r for r in rows if r.dc_V == dc and r.error_Hz is None]
        if failed:
            ax.text(0.01, 0.01, "no answer: " + "; ".join(
                f"{r.method} ({r.model}) ζ_d {r.damping:g}: {r.status}" for r in failed),
                transform=ax.transAxes, fontsize=7, color="#d62728", va="bottom", wrap=True)
        ax.axhline(0.05, color="0.4", ls=":", lw=1)
        ax.set_yscale("log")
        ax.set_xticks(dampings, [f"{d:g}" for d in dampings])
        ax.set_xlabel("added damping ratio ζ_d")
        ax.set_title(f"Φ_DC = {dc:g} V", fontsize=10)
        ax.grid(True, alpha=0.3)
    axes[0][0].set_ylabel("|resonance error| against the reference [Hz]  (log)")
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside right upper", fontsize=8,
               title="solid: full model, dashed: cubic;\ndotted line: 0.05 Hz", title_fontsize=8)
    ac = rows[0].ac_V if rows else 0.0
    fig.suptitle(f"How each method's error changes with damping (Φ_AC = {ac:g} V)\nreference: "
                 "the full model's ODE sweep at the same damping", fontsize=11)
    save_figure(fig, path, dpi=100)
    plt.close(fig)


# -- summary ----------------------------------------------------------------------------------
def write_summary(path: Path, rows: Sequence[MethodRow], refs: Sequence[Reference],
                  grid_rows: Sequence[MethodRow], times: ReportTimes,
                  settings: CompareSettings) -> None:
    ref_s = settings.reference
    dampings = sorted({r.damping for r in rows})
    lines = [
        "# Resonance methods compared",
        "",
        f"Drive Φ_DC + {rows[0].ac_V:g} V·sin 2πft, added damping ratio ζ_d = "
        f"{', '.join(f'{d:g}' for d in dampings)} (term 2ζ_d ω_n λ̇, ω_n the small-signal "
        "frequency at Φ_DC).",
        "",
        "**Reference**: the numerical stepped sweep of the full model (dashpot live, each "
        f"frequency started from the equilibrium), DOP853 at rtol {ref_s.rtol:g}, amplitude "
        f"converged to {ref_s.amplitude_rtol:g}, peak refined to {ref_s.freq_tol_hz:g} Hz, at "
        "the same damping. Errors are method − reference.",
        "",
        "| Φ_DC | ζ_d | reference | method | model | ours [Hz] | error [Hz] | time | status |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    by_op = {(r.dc_V, r.damping): r for r in refs}
    for r in rows:
        ref = by_op[(r.dc_V, r.damping)]
        lines.append(
            f"| {r.dc_V:g} V | {r.damping:g} | {_hz(ref.frequency_Hz)} | {r.method} | {r.model} | "
            f"{_hz(r.frequency_Hz)} | {_err(r.error_Hz)} | {_time(r.elapsed_s)} | {r.status} |")
    lines += ["", "## In words", ""]
    for dc, damping in sorted(by_op):
        got = [r for r in rows if (r.dc_V, r.damping) == (dc, damping)]
        ref = by_op[(dc, damping)]
        where = f"{dc:g} V" + (f", ζ_d {damping:g}" if len(dampings) > 1 else "")
        if ref.frequency_Hz is None:
            lines.append(f"- **{where}**: no reference ({ref.status}: {ref.reason}).")
            continue
        ok = [r for r in got if r.error_Hz is not None]
        best = min(ok, key=lambda r: abs(r.error_Hz or 0.0)) if ok else None
        # never recommend an untrusted answer as the cheapest
        fastest = sorted((r for r in ok if abs(r.error_Hz or 0.0) <= 0.05 and r.status == "ok"),
                         key=lambda r: r.elapsed_s)
        text = f"- **{where}**: reference {ref.frequency_Hz:.3f} Hz ({ref.elapsed_s:.1f} s)."
        if ref.status == "not-physical":
            text += f" Only on paper: {ref.reason}."
        if best:
            text += (f" Closest: {best.method} ({best.model}), {best.error_Hz:+.3f} Hz"
                     + (f" ({best.status})." if best.status != "ok" else "."))
        if fastest:
            f = fastest[0]
            text += (f" Cheapest within 0.05 Hz: {f.method} ({f.model}) in {_time(f.elapsed_s)}.")
        far = [r for r in ok if abs(r.error_Hz or 0.0) > 10]
        if far:
            text += " Off by more than 10 Hz: " + ", ".join(
                f"{r.method} ({r.model}) {r.error_Hz:+.1f} Hz" for r in far) + "."
        failed = [r for r in got if r.error_Hz is None]
        if failed:
            text += " No answer: " + ", ".join(f"{r.method} ({r.model}): {r.status}"
                                                for r in failed) + "."
        lines.append(text)
    ode = {(r.dc_V, r.damping): r for r in rows
           if r.method == "ode-sweep" and r.model == "full"}
    hb = {(r.dc_V, r.damping): r for r in rows
          if r.method == "harmonic-balance" and r.model == "full"}
    ratios = [ode[k].elapsed_s / hb[k].elapsed_s for k in ode if k in hb and hb[k].elapsed_s > 0]
    if ratios:
        lo, hi = f"{min(ratios):.0f}", f"{max(ratios):.0f}"
        span = f"{lo}×" if lo == hi else f"{lo}–{hi}×"
        lines += ["", f"Harmonic balance is {span} faster than the ODE sweep of the full "
                  "model (each timed where it was computed; a cached answer keeps its time)."]
    if len(dampings) > 1:
        lines += _damping_section(rows, dampings)
    lines += [
        "", "## The paper's printed values beside ours", "",
        "| Φ_DC | paper sweep (2-9) | " + " | ".join(
            f"our reference, ζ_d {d:g} (Δ)" for d in dampings) + " | paper ELM (3-16) | "
        "our elm-paper (full, cubic) | paper measured |",
        "|---|---|" + "---|" * len(dampings) + "---|---|---|",
    ]
    for dc in sorted({r.dc_V for r in refs}):
        elm = {r.model: r.frequency_Hz for r in rows
               if r.dc_V == dc and r.method == "elm-paper"}
        paper = PAPER_SWEEP_HZ.get(dc)
        cells = []
        for d in dampings:
            ref = by_op.get((dc, d))
            f_ref = None if ref is None else ref.frequency_Hz
            delta = "" if paper is None or f_ref is None else f" ({f_ref - paper:+.2f})"
            cells.append(_hz(f_ref) + delta)
        lines.append(
            f"| {dc:g} V | {_hz(paper)} | {' | '.join(cells)} | "
            f"{_hz(PAPER_ELM_HZ.get(dc))} | {_hz(elm.get('full'))}, {_hz(elm.get('cubic'))} | "
            f"{_hz(PAPER_MEASURED_HZ.get(dc))} |")
    lines += [
        "",
        "Why they differ (docs/models.md, \"Where the gap to the paper's numbers comes "
        "from\"): about 1.7 Hz of the gap to the paper's sweep is a 2 % stronger film stress "
        "in our reconstruction than the paper's own cubic and equilibria imply; the rest "
        "(1.8–2.9 Hz) fits an unstated damping of about 0.1 in the paper's sweep in level, "
        "not in its voltage trend. The published equivalent linearisation (3-16) linearises "
        "about λ = 0 with A = λ1p, not about the equilibrium: ours reproduces that formula "
        "(≈ 300 Hz), and the paper's printed ≈ 277 Hz is not reproducible from its own C2 "
        "[open]; both are ~60 Hz from every numerical resonance, a method failure the chart "
        "shows. The experiment (246 Hz) is a real, heavily damped specimen.",
    ]
    if grid_rows:
        lines += _grid_section(grid_rows)
    lines += ["", f"Run time: comparison {times.compare_s:.1f} s, stability grid "
              f"{times.stability_s:.1f} s, total {times.total_s:.1f} s.", ""]
    write_text(path, "\n".join(lines))


def _damping_section(rows: Sequence[MethodRow], dampings: Sequence[float]) -> list[str]:
    """Each method's error at each damping (damping.png in numbers)."""
    lines = ["", "## Error against damping (damping.png)", "",
             "| method | model | Φ_DC | " + " | ".join(f"ζ_d {d:g}" for d in dampings) + " |",
             "|---|---|---|" + "---|" * len(dampings)]
    index = {(r.method, r.model, r.dc_V, r.damping): r for r in rows}
    for method in METHODS:
        for model in MODELS:
            for dc in sorted({r.dc_V for r in rows}):
                cells = []
                for d in dampings:
                    r = index.get((method, model, dc, d))
                    cells.append("" if r is None else _err(r.error_Hz) if r.error_Hz is not None
                                 else r.status)
                if any(cells):
                    lines.append(f"| {method} | {model} | {dc:g} V | " + " | ".join(cells) + " |")
    return lines


def _grid_section(grid_rows: Sequence[MethodRow]) -> list[str]:
    lines = [
        "",
        "## Stability map (stability.png)",
        "",
        f"Φ_DC ∈ {{{', '.join(f'{v / 1e3:g}' for v in sorted({r.dc_V for r in grid_rows}))}}} kV "
        f"× Φ_AC ∈ {{{', '.join(f'{v / 1e3:g}' for v in sorted({r.ac_V for r in grid_rows}))}}} "
        f"kV at ζ_d = {grid_rows[0].damping:g}; reference at rtol "
        f"{GRID_REFERENCE_SETTINGS.rtol:g}, amplitude {GRID_REFERENCE_SETTINGS.amplitude_rtol:g}, "
        f"peak {GRID_REFERENCE_SETTINGS.freq_tol_hz:g} Hz (at Φ_AC = 0: its Φ_AC → 0 limit, "
        "computed at 1 V).",
        "",
        f"Valid: \"ok\" within {VALID_ERROR_HZ:g} Hz (within {LOOSE_VALID_ERROR_HZ:g} Hz) of the "
        "reference; the chart draws the boundary of each region.",
        "",
        f"| method | model | valid ({VALID_ERROR_HZ:g} Hz) | valid ({LOOSE_VALID_ERROR_HZ:g} Hz) | "
        "ok | not physical | outside valid range | stretch limit | no convergence | "
        "linearisation invalid | no drive | no reference |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for method in METHODS:
        for model in MODELS:
            sel = [r for r in grid_rows if r.method == method and r.model == model]
            if not sel:
                continue
            counts = [sum(r.status == s for r in sel) for s in (
                "ok", "not-physical", "outside-valid-range", "stretch-limit", "no-convergence",
                "linearisation-invalid", "no-drive", "no-reference")]
            valid = [sum(_valid(r, limit) for r in sel)
                     for limit in (VALID_ERROR_HZ, LOOSE_VALID_ERROR_HZ)]
            lines.append(f"| {method} | {model} | " + " | ".join(map(str, valid + counts))
                         + " |")
    return lines


def _hz(v: float | None) -> str:
    return "–" if v is None else f"{v:.2f}"


def _err(v: float | None) -> str:
    return "–" if v is None else f"{v:+.3f}"


def _time(s: float) -> str:
    return f"{s * 1e6:.0f} µs" if s < 1e-3 else f"{s * 1e3:.3g} ms" if s < 1 else f"{s:.2f} s"


# -- the whole report -----------------------------------------------------------------------
def write_report(
    params: ActuatorParams,
    out: Path,
    dc_V: Sequence[float],
    ac_V: float,
    dampings: Sequence[float],
    grid: tuple[Sequence[float], Sequence[float]] | None = (STABILITY_DC_V, STABILITY_AC_V),
    settings: CompareSettings | None = None,
    grid_reference: SweepSettings = GRID_REFERENCE_SETTINGS,
    grid_damping: float | None = None,
    runner: TaskRunner | None = None,
) -> tuple[ReportTimes, list[str]]:
    """Run the comparison at each damping and the stability grid (Φ_DC list, Φ_AC list) at
    `grid_damping` (default: the first damping; None for `grid`: no grid); write the files.

    `runner` runs the tasks and holds the cache (default: serial, no cache).
    Returns the times and the names of the files written.
    """
    settings = settings or CompareSettings()
    runner = runner or TaskRunner(SERIAL, ResultCache(enabled=False))
    dampings = tuple(float(d) for d in dampings)
    if not dampings:
        raise ValueError("write_report needs at least one damping ratio")
    make_folder(out)
    t0 = time.perf_counter()
    ops = [OperatingPoint(dc_V=float(dc), ac_V=float(ac_V), damping=d)
           for d in dampings for dc in dc_V]
    refs, rows = measure_all(params, ops, settings, runner, "comparison tasks")
    t1 = time.perf_counter()
    grid_rows: list[MethodRow] = []
    if grid is not None:
        grid_settings = replace(settings, reference=grid_reference)
        damping = dampings[0] if grid_damping is None else float(grid_damping)
        cells = [OperatingPoint(dc_V=float(dc), ac_V=float(ac), damping=damping)
                 for dc in grid[0] for ac in grid[1]]
        _, grid_rows = measure_all(params, cells, grid_settings, runner, "stability map tasks",
                                   grid=True)
    t2 = time.perf_counter()
    times = ReportTimes(t1 - t0, t2 - t1)
    written = write_files(out, rows, refs, grid_rows if grid is not None else None, times,
                          settings)
    return times, written


def write_files(out: Path, rows: Sequence[MethodRow], refs: Sequence[Reference],
                grid_rows: Sequence[MethodRow] | None, times: ReportTimes,
                settings: CompareSettings) -> list[str]:
    """The report's files from measured rows (`grid_rows` None: no map); their names.

    This is all a warm run does after reading the cache; the first damping in `rows` is
    the one compare.png shows.
    """
    dampings = tuple(dict.fromkeys(r.damping for r in rows))
    written = ["compare.csv", "compare.png"]
    write_rows(out / "compare.csv", rows, with_reason=False)
    first = [r for r in rows if r.damping == dampings[0]]
    plot_compare(first, [r for r in refs if r.damping == dampings[0]], out / "compare.png")
    if len(dampings) > 1:
        plot_damping(rows, out / "damping.png")
        written.append("damping.png")
    if grid_rows is not None:
        write_rows(out / "stability.csv", grid_rows, with_reason=True)
        plot_stability(grid_rows, out / "stability.png")
        written += ["stability.csv", "stability.png"]
    write_summary(out / "summary.md", rows, refs, grid_rows or [], times, settings)
    written.append("summary.md")
    return written
