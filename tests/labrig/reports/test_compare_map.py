"""The stability map: its validity boundary (the cell edges between valid and invalid
cells) and its chart (cell colours, a layout whose parts do not collide)."""

from __future__ import annotations

import numpy as np

from labrig.models.comparison import METHODS, MODELS, STABILITY_AC_V, STABILITY_DC_V, MethodRow
from labrig.reports.compare import STATUS_COLOURS, boundary_segments, stability_figure


def test_the_default_map_is_at_least_9_by_6_over_0_to_20_kv_and_0_to_2_kv() -> None:
    assert len(STABILITY_DC_V) >= 9 and len(STABILITY_AC_V) >= 6
    assert (min(STABILITY_DC_V), max(STABILITY_DC_V)) == (0.0, 20000.0)
    assert (min(STABILITY_AC_V), max(STABILITY_AC_V)) == (0.0, 2000.0)


def test_boundary_segments_separate_valid_from_invalid_cells() -> None:
    # valid[x][y]: a method valid at the two low-DC columns' lower cells only
    valid = [[True, False], [True, False], [False, False]]
    segments = set(boundary_segments(valid))
    assert segments == {
        ((-0.5, 0.5), (0.5, 0.5)),  # above (0, 0)
        ((0.5, 0.5), (1.5, 0.5)),  # above (1, 0)
        ((1.5, -0.5), (1.5, 0.5)),  # right of (1, 0)
    }
    assert boundary_segments([[True, True], [True, True]]) == []  # map edges are no boundary


# -- the chart ------------------------------------------------------------------------------
def _row(method: str, model: str, dc: float, ac: float, status: str,
         error: float | None) -> MethodRow:
    f = None if error is None else 240.0 + error
    return MethodRow(method, model, dc, ac, 0.02, f, 240.0, error, 1e-3, status)


def _pixel(fig, ax, x: float, y: float) -> tuple[float, ...]:
    """The RGBA colour (0–1) drawn at data point (x, y) of `ax`."""
    buf = np.asarray(fig.canvas.buffer_rgba())
    px, py = ax.transData.transform((x, y))
    return tuple(buf[buf.shape[0] - 1 - round(float(py)), round(float(px))] / 255.0)


def test_each_cell_is_drawn_in_its_colour_and_a_missing_cell_is_left_blank() -> None:
    """The cells are one mesh per panel: a cell's colour at its corner (away from its label)
    is its status colour or the |error| colour; a cell without a row shows the background."""
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm, to_rgba

    rows = [_row("small-signal", "full", 0.0, 0.0, "ok", 0.02),
            _row("small-signal", "full", 10000.0, 0.0, "stretch-limit", None),
            _row("small-signal", "full", 0.0, 400.0, "no-convergence", 3.0)]
    # (10 kV, 400 V) has no row
    fig = stability_figure(rows)
    try:
        fig.canvas.draw()
        (ax,) = [a for a in fig.axes if a.get_title() == "small-signal (full)"]
        expected_ok = plt.get_cmap("RdYlGn_r")(LogNorm(1e-2, 1e2)(0.02))
        for (x, y), colour in (((0, 0), expected_ok),
                               ((1, 0), to_rgba(STATUS_COLOURS["stretch-limit"])),
                               ((0, 1), to_rgba(STATUS_COLOURS["no-convergence"])),
                               ((1, 1), to_rgba(ax.get_facecolor()))):
            got = _pixel(fig, ax, x + 0.3, y - 0.3)
            assert np.allclose(got[:3], colour[:3], atol=2 / 255), (x, y, got, colour)
    finally:
        plt.close(fig)


def test_the_fixed_layout_keeps_panels_legend_and_colour_bar_apart_on_the_full_map() -> None:
    """Ten panels over the default 9 × 6 map: no panel's ticks, labels or title run into
    another's, the legend and the suptitle clear every panel, all inside the figure."""
    import matplotlib.pyplot as plt

    rows = [_row("harmonic-balance", "full", dc, ac, "ok", 0.5)
            for dc in STABILITY_DC_V for ac in STABILITY_AC_V]
    rows += [_row(m, mo, 0.0, 0.0, "no-convergence", None) for m in METHODS for mo in MODELS]
    fig = stability_figure(rows)
    try:
        fig.canvas.draw()
        renderer = fig.canvas.get_renderer()
        panels = [a for a in fig.axes if a.get_title()]
        assert len(panels) == len(METHODS) * len(MODELS)
        boxes = [a.get_tightbbox(renderer) for a in panels]
        colour_bar = next(a for a in fig.axes if not a.get_title()).get_tightbbox(renderer)
        legend = fig.legends[0].get_window_extent(renderer)
        title = fig._suptitle.get_window_extent(renderer)
        whole = fig.bbox
        for i, box in enumerate(boxes):
            assert all(not box.overlaps(other) for other in boxes[i + 1:])
            assert not box.overlaps(legend) and not box.overlaps(title)
            assert not box.overlaps(colour_bar)
        for box in [*boxes, colour_bar, legend, title]:
            assert whole.x0 <= box.x0 and box.x1 <= whole.x1
            assert whole.y0 <= box.y0 and box.y1 <= whole.y1
    finally:
        plt.close(fig)


def test_the_summary_states_one_speed_ratio_as_one_number(tmp_path) -> None:
    """One DC voltage gives one ratio: "57×", not a range "57–57×" (the ratio is the two
    rows' own elapsed times, 4.0 s / 0.07 s)."""
    from labrig.models.comparison import CompareSettings, Reference
    from labrig.reports.compare import ReportTimes, write_summary

    def row(method: str, model: str, elapsed_s: float) -> MethodRow:
        return MethodRow(method, model, 2150.0, 150.0, 0.02, 242.17, 242.18, -0.01, elapsed_s,
                         "ok")

    rows = [row("ode-sweep", "full", 4.0), row("harmonic-balance", "full", 0.07),
            row("ode-sweep", "cubic", 2.0), row("harmonic-balance", "cubic", 0.001)]
    settings = CompareSettings()
    refs = [Reference(2150.0, 150.0, 0.02, 242.18, 5.8, "ok", "", settings.reference)]
    path = tmp_path / "summary.md"
    write_summary(path, rows, refs, [], ReportTimes(1.0, 0.0), settings)
    text = path.read_text()
    assert "Harmonic balance is 57× faster than the ODE sweep of the full model" in text


def test_a_folded_cell_carries_a_mark_and_a_not_physical_cell_is_hatched() -> None:
    """A row whose reference is the branch peak or the orbits' vertex gets a small marker
    (one scatter point at the cell's upper right); a not-physical cell gets a hatched
    rectangle over it, so it stands apart from the failures' flat colours; a plain ok
    cell gets neither."""
    import matplotlib.pyplot as plt
    from matplotlib.collections import PatchCollection, PathCollection

    from labrig.reports.compare import FOLD_MARKERS, NP_HATCH

    def row(dc: float, ac: float, status: str, kind: str) -> MethodRow:
        return MethodRow("harmonic-balance", "full", dc, ac, 0.02, 240.0, 240.0, 0.0, 1e-3,
                         status, "", kind)

    rows = [row(2500.0, 400.0, "ok", "branch-peak"), row(2500.0, 800.0, "ok", "orbit-vertex"),
            row(0.0, 400.0, "ok", "from-rest"), row(0.0, 800.0, "not-physical", "from-rest")]
    fig = stability_figure(rows)
    try:
        (ax,) = [a for a in fig.axes if a.get_title() == "harmonic-balance (full)"]
        marks = [c for c in ax.collections if isinstance(c, PathCollection)
                 and len(c.get_offsets()) == 1 and c.get_sizes()[0] == 16]
        where = sorted(tuple(np.round(c.get_offsets()[0], 2)) for c in marks)
        assert where == [(1.33, 0.3), (1.33, 1.3)]  # the two folded cells only
        assert set(FOLD_MARKERS) == {"branch-peak", "orbit-vertex"}
        hatched = [c for c in ax.collections if isinstance(c, PatchCollection)]
        assert len(hatched) == 1 and hatched[0].get_hatch() == NP_HATCH
        (path,) = hatched[0].get_paths()
        box = path.get_extents(hatched[0].get_transforms()[0] if len(
            hatched[0].get_transforms()) else None)
        assert (box.x0, box.y0, box.x1, box.y1) == (-0.5, 0.5, 0.5, 1.5)  # the (0 V, 800 V) cell
    finally:
        plt.close(fig)


def test_compare_csv_rows_say_why_and_stability_csv_rows_say_their_reference(tmp_path) -> None:
    """compare.csv has a `reason` column on every row; stability.csv also `reference_kind`;
    both read back to the same rows (the "#" header lines of a shipped table skipped)."""
    import csv

    from labrig.reports.compare import COLUMNS, STABILITY_COLUMNS, read_rows, write_rows

    rows = [MethodRow("harmonic-balance", "full", 5000.0, 400.0, 0.02, None, 253.0, None, 0.1,
                      "no-convergence", "continuation stopped", "branch-peak"),
            MethodRow("elm", "cubic", 20000.0, 2000.0, 0.02, 500.0, 400.0, 100.0, 1e-4,
                      "not-physical", "the reference: beyond the film", "from-rest")]
    compare, stab = tmp_path / "compare.csv", tmp_path / "stability.csv"
    write_rows(compare, rows, with_reason=False)
    write_rows(stab, rows, with_reason=True)
    with compare.open() as fh:
        header = next(csv.reader(fh))
    assert tuple(header) == COLUMNS and "reason" in header and "reference_kind" not in header
    with stab.open() as fh:
        assert tuple(next(csv.reader(fh))) == STABILITY_COLUMNS
    assert STABILITY_COLUMNS[-1] == "reference_kind"
    assert [r.reason for r in read_rows(compare)] == [r.reason for r in rows]
    assert read_rows(stab) == rows
    shipped = tmp_path / "shipped.csv"
    shipped.write_text("# measured by labrig model compare ...\n# at revision abc\n"
                       + stab.read_text(), encoding="utf-8")
    assert read_rows(shipped) == rows


def test_the_shipped_method_table_names_its_revision_and_command_and_each_cells_reference(
) -> None:
    """configs/actuators/li2021-methods.csv (the map the scene choice reads): its header
    says the command and the revision it was measured by; every stability row with AC drive
    and a reference says which kind (decision 0048), and every row that is not ok says why.
    The rows without a reference are the Φ_DC = 0 column only, where the primary resonance
    (force at 2f) lies below every method's band."""
    import re

    from labrig.measure.method_choice import table_path
    from labrig.models import load_actuator
    from labrig.reports.compare import read_rows

    path = table_path(load_actuator())
    header = [line for line in path.read_text(encoding="utf-8").splitlines()
              if line.startswith("#")]
    assert any("labrig model compare" in line for line in header), header
    assert any(re.search(r"at revision [0-9a-f]{7,40}\b", line) for line in header), header
    rows = read_rows(path)
    grid = [r for r in rows if r.reference_kind]
    assert grid and {r.reference_kind for r in grid} <= {"from-rest", "orbit-vertex",
                                                         "branch-peak"}
    assert {"orbit-vertex", "branch-peak"} <= {r.reference_kind for r in grid}
    assert all(r.reason for r in rows if r.status != "ok")
    driven = [r for r in grid if r.ac_V > 0 and r.dc_V > 0]
    missing = [r for r in driven if r.reference_Hz is None
               and r.status not in ("not-physical", "stretch-limit")]
    assert not missing, [(r.method, r.model, r.dc_V, r.ac_V, r.status) for r in missing[:5]]
