"""Imports flow one way: models ← drivers ← labrig ← labrig.gui, and inside labrig
bench ← session ← measure ← (replay, campaign, reports) ← commands.

The folders `models/` and `drivers/` install as `labrig.models` and `labrig.drivers`
(pyproject's package-dir, docs/decisions/0025-import-names.md), so a module's name is
its installed one.

Parsed from the source with `ast`, so a lazy import inside a function counts too.
"""

from __future__ import annotations

import ast
import graphlib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# Rank of each stage: a module may import only from stages of equal or lower rank.
STAGES: dict[str, int] = {
    "labrig.configs": 0,  # the shipped files; imports nothing of labrig
    "labrig.models": 0,
    "labrig.drivers": 1,
    "labrig.bench": 2,
    "labrig.session": 3,
    "labrig.output_file": 3,  # the one atomic write, for the session exports and every report
    "labrig.measure": 4,
    "labrig.replay": 5,
    "labrig.campaign": 5,
    "labrig.identify": 5,  # reads sessions and models
    "labrig.campaign_result": 5,
    "labrig.reports": 5,
    "labrig.progress": 5,
    "labrig.result_cache": 5,
    "labrig.task_runner": 5,
    "labrig.commands": 6,
    "labrig.cli": 6,
    "labrig.console": 6,  # the command's start: one BLAS thread, then labrig.cli
    "labrig.cli_support": 6,
    "labrig.benchmarking": 6,
    "labrig.benchmark_results": 6,
    "labrig.gui": 7,
}
# The one sanctioned upward import: the CLI's gui command starts the Qt program.
ALLOWED_UPWARD = {("labrig.commands.gui", "labrig.gui")}
# Imports of third-party packages that only one place may make.
CONFINED = {
    "nidaqmx": ("labrig.drivers.nidaq", "labrig.drivers.sim.daqmx"),
    "pyvisa": ("labrig.drivers.keyence",),
    "PySide6": ("labrig.gui",),
    "pyqtgraph": ("labrig.gui",),
    "distributed": ("labrig.task_runner",),
    "dask": ("labrig.task_runner",),
}


def stage_of(module: str) -> str | None:
    """The longest stage prefix of a dotted module name."""
    best = None
    for stage in STAGES:
        if (module == stage or module.startswith(stage + ".")) and (
            best is None or len(stage) > len(best)
        ):
            best = stage
    return best


def imports_of(path: Path) -> list[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
    names: list[str] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.extend(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.append(node.module)
            names.extend(f"{node.module}.{alias.name}" for alias in node.names)
    return names


#: Each source folder and the package it installs as (pyproject's package-dir).
INSTALLED_AS = {
    "models": "labrig.models",
    "drivers": "labrig.drivers",
    "configs": "labrig.configs",
    "labrig": "labrig",
}


def sources() -> list[tuple[str, Path]]:
    out = []
    for top, package in INSTALLED_AS.items():
        for path in sorted((ROOT / top).rglob("*.py")):
            parts = path.relative_to(ROOT / top).with_suffix("").parts
            module = ".".join((package, *parts))
            out.append((module.removesuffix(".__init__"), path))
    return out


@pytest.mark.parametrize(("module", "path"), sources(), ids=lambda v: str(v))
def test_imports_flow_one_way(module: str, path: Path) -> None:
    own = stage_of(module)
    if own is None:  # labrig/__init__.py: the version only
        return
    upward = []
    for name in imports_of(path):
        target = stage_of(name)
        if (
            target is not None
            and STAGES[target] > STAGES[own]
            and (module, target) not in ALLOWED_UPWARD
        ):
            upward.append(name)
    assert not upward, f"{module} ({own}) imports from a higher layer: {sorted(set(upward))}"


@pytest.mark.parametrize(("module", "path"), sources(), ids=lambda v: str(v))
def test_third_party_imports_stay_where_they_belong(module: str, path: Path) -> None:
    wrong = [
        name
        for name in imports_of(path)
        for package, allowed in CONFINED.items()
        if (name == package or name.startswith(package + "."))
        and not module.startswith(allowed)
    ]
    assert not wrong, f"{module} imports {sorted(set(wrong))} outside its confined place"


def test_no_generic_top_level_package_is_imported() -> None:
    """`models` and `drivers` are folders, not installed names: an import of either would
    work in the checkout by accident and fail from the wheel (or load another project's)."""
    bare = [
        (module, name)
        for module, path in sources()
        for name in imports_of(path)
        if name.split(".")[0] in ("models", "drivers")
    ]
    assert not bare, f"imports of a bare top-level name: {bare}"


def test_the_layer_table_covers_every_module() -> None:
    """A new top-level module must be placed in the layer table, or this test guards nothing."""
    unplaced = [m for m, _ in sources() if stage_of(m) is None and m != "labrig"]
    assert not unplaced, f"modules missing from STAGES: {unplaced}"


def _longest_module(name: str, modules: set[str]) -> str | None:
    parts = name.split(".")
    for n in range(len(parts), 0, -1):
        if ".".join(parts[:n]) in modules:
            return ".".join(parts[:n])
    return None


def imported_modules(module: str, path: Path, modules: set[str]) -> set[str]:
    """The project's modules `module` imports: `import a.b` and `from a import b` give
    the module a.b when it is one (`from pkg import submodule` needs the submodule, not
    the package's namespace), else the longest module prefix; relative imports resolved
    against the module's package; lazy and type-checking imports count too."""
    tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    names: list[str] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.extend(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                base = ".".join([*anchor, *([base] if base else [])])
            for alias in node.names:
                full = f"{base}.{alias.name}"
                names.append(full if full in modules else base)
    found = {_longest_module(name, modules) for name in names}
    return {m for m in found if m is not None and m != module}


def import_graph() -> dict[str, set[str]]:
    """Each module of the project and the project's modules it imports."""
    paths = dict(sources())
    modules = set(paths)
    return {m: imported_modules(m, p, modules) for m, p in paths.items()}


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import circle of `graph` (its modules in order, the first repeated at the end),
    or None."""
    try:
        graphlib.TopologicalSorter(graph).prepare()
    except graphlib.CycleError as exc:
        return list(exc.args[1])
    return None


def test_the_import_graph_sees_the_kinds_of_import(tmp_path) -> None:
    """The graph's reading of each form of import, on a module written for it."""
    path = tmp_path / "m.py"
    path.write_text(
        "import p.a\n"
        "from p import b\n"  # a submodule: that module
        "from p.c import name\n"  # a name: its module
        "from . import d\n"  # relative, a submodule
        "from .e import name\n"
        "from typing import TYPE_CHECKING\n"
        "if TYPE_CHECKING:\n    from p.f import T\n"
        "def lazy():\n    from p.g import x\n"
    )
    modules = {"p", "p.m", "p.a", "p.b", "p.c", "p.d", "p.e", "p.f", "p.g"}
    assert imported_modules("p.m", path, modules) == {
        "p.a", "p.b", "p.c", "p.d", "p.e", "p.f", "p.g"
    }


def test_find_cycle_finds_a_circle_and_passes_a_tree() -> None:
    """The detector itself, on graphs whose answer is known by eye."""
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": set()}) is None
    cycle = find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}})
    assert cycle is not None and set(cycle) == {"a", "b", "c"} and cycle[0] == cycle[-1]


def test_no_import_circle_between_modules() -> None:
    """No module imports, however indirectly, one that imports it back (a circle works only
    by the order of the imports, and makes neither module readable alone)."""
    cycle = find_cycle(import_graph())
    assert cycle is None, "import circle: " + " -> ".join(cycle or [])
