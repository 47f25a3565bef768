"""The benchmark harness: discovery, results and the `labrig bench` table."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

from labrig.benchmark_results import load_all
from labrig.benchmarking import BenchResult, discover, per_call_seconds, run
from labrig.cli import main
from labrig.reports.performance import render

QUICK_BENCH = Path(__file__).resolve().parents[2] / ".ci" / "quick-bench"

#: A benchmark folder of two quick benchmarks, one of which misses its target, and a slow
#: one (not quick) that would fail loudly if run.
DELIBERATE_MISS = {
    "good.py": (
        "from labrig.benchmarking import BenchResult, quick, record_details, output_path\n"
        "SUMMARY = 'A figure that meets its target.'\n"
        "@quick\n"
        "def bench_fine():\n"
        "    record_details('seen', [1, 2])\n"
        "    output_path('chart.png').write_bytes(b'png')\n"
        "    return BenchResult('fine', 1.5, 'ms', '< 2 ms', True)\n"
        "def bench_slow():\n    raise AssertionError('not in the quick set')\n"
    ),
    "bad.py": (
        "from labrig.benchmarking import BenchResult, quick\n"
        "@quick\n"
        "def bench_missed():\n"
        "    return [BenchResult('missed', 3.0, 'x', '>= 4', False),\n"
        "            BenchResult('told', 2.0, 's', 'reference')]\n"
    ),
}


def _folder(root: Path, files: dict[str, str]) -> Path:
    root.mkdir(parents=True, exist_ok=True)
    for name, text in files.items():
        (root / name).write_text(text)
    return root


def test_discovers_and_runs_bench_functions(tmp_path, capsys) -> None:
    (tmp_path / "demo.py").write_text(
        "from labrig.benchmarking import BenchResult\n"
        "def bench_one():\n    return BenchResult('one', 1.5, 'ms', '< 2 ms', True)\n"
        "def bench_two():\n    return [BenchResult('two', 3.0, 'x', '>= 4', False)]\n"
        "def helper():\n    raise AssertionError('not a benchmark')\n"
    )
    (tmp_path / "_private.py").write_text("raise AssertionError('skipped')\n")
    found = discover(tmp_path)
    assert [name for name, _ in found] == ["demo.bench_one", "demo.bench_two"]
    results = run(found)
    assert [r.verdict for r in results] == ["ok", "MISSED"]
    assert main(["bench", "--dir", str(tmp_path), "--only", "two"]) == 1  # a missed target
    printed = capsys.readouterr()
    out = printed.out
    assert "two" in out and "MISSED" in out and "one" not in out.split("\n", 1)[1]
    assert "[1/1] demo.bench_two:" in printed.err  # progress on stderr, the table on stdout
    assert main(["bench", "--dir", str(tmp_path), "--only", "one"]) == 0
    assert main(["bench", "--dir", str(tmp_path)]) == 1
    err = capsys.readouterr().err
    assert "[1/2] demo.bench_one:" in err and "s left at the mean so far" in err
    assert main(["bench", "--dir", str(tmp_path), "--only", "zzz"]) == 2


def test_per_call_seconds_is_positive_and_small_for_a_cheap_call() -> None:
    seconds = per_call_seconds(lambda: sum(range(10)), repeat=2, min_time_s=0.01)
    assert 0 < seconds < 0.01
    assert BenchResult("x", 1.0, "s").verdict == ""


def test_a_benchmark_module_may_define_dataclasses(tmp_path) -> None:
    """A dataclass looks its module up in sys.modules: discovery registers it as an import
    would (it did not, and `bench_hb_grid_tally` failed at its first line)."""
    (tmp_path / "records.py").write_text(
        "from __future__ import annotations\n"
        "from dataclasses import dataclass\n"
        "from labrig.benchmarking import BenchResult\n"
        "@dataclass(frozen=True)\nclass Row:\n    value: float\n"
        "def bench_row():\n    return BenchResult('row', Row(2.0).value, 'x')\n"
    )
    results = run(discover(tmp_path))
    assert [r.value for r in results] == [2.0]


def test_a_benchmark_class_can_be_sent_to_another_process(tmp_path) -> None:
    """pickle imports `benchmarks.<module>` to find a class; without the package itself in
    sys.modules that import failed, and a benchmark that sent its own model wrapper to a
    sweep's process pool hung (`bench_hb_grid_tally`'s numpy-path ODE sweep). Run in a
    fresh interpreter whose path has no `benchmarks` folder, as `labrig bench` runs."""
    import os
    import subprocess
    import sys

    (tmp_path / "benches").mkdir()
    (tmp_path / "benches" / "wrapped.py").write_text(
        "import pickle\n"
        "from labrig.benchmarking import BenchResult\n"
        "class Wrapper:\n    def __init__(self, v):\n        self.v = v\n"
        "def bench_pickled():\n"
        "    back = pickle.loads(pickle.dumps(Wrapper(3.0)))\n"
        "    return BenchResult('pickled', back.v, 'x')\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    out = subprocess.run(
        [sys.executable, "-c", "from pathlib import Path; from labrig.benchmarking import "
         "discover, run; print([r.value for r in run(discover(Path('benches')))])"],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-800:]
    assert out.stdout.strip() == "[3.0]"


def test_a_deliberate_miss_in_the_quick_set_fails_the_run(tmp_path, capsys) -> None:
    """The quick set runs only the @quick benchmarks, exits 1 on a missed target and says
    which; without the miss it exits 0."""
    benches = _folder(tmp_path / "benches", DELIBERATE_MISS)
    results = tmp_path / "results"
    assert main(["bench", "--dir", str(benches), "--quick", "--results", str(results)]) == 1
    err = capsys.readouterr().err
    assert "1 target(s) missed: missed = 3 x (target >= 4)" in err
    assert "[2/2]" in err and "bench_slow" not in err
    (benches / "bad.py").unlink()
    assert main(["bench", "--dir", str(benches), "--quick", "--results", str(results)]) == 0


def test_each_run_writes_its_figures_revision_date_and_machine(tmp_path) -> None:
    benches = _folder(tmp_path / "benches", DELIBERATE_MISS)
    results = tmp_path / "results"
    main(["bench", "--dir", str(benches), "--quick", "--results", str(results)])
    good = json.loads((results / "good.json").read_text())
    run_ = good["functions"]["bench_fine"]
    assert run_["figures"] == [
        {"name": "fine", "value": 1.5, "unit": "ms", "target": "< 2 ms", "verdict": "ok"}
    ]
    assert run_["details"] == {"seen": [1, 2]}
    assert run_["revision"] and run_["date"].endswith("Z") and run_["machine"]["cores"] >= 1
    assert (results / "images" / "chart.png").read_bytes() == b"png"  # not into docs/
    bad = json.loads((results / "bad.json").read_text())
    assert [f["verdict"] for f in bad["functions"]["bench_missed"]["figures"]] == ["MISSED", ""]


def test_the_report_is_the_results_files_and_copies_the_charts(tmp_path) -> None:
    benches = _folder(tmp_path / "benches", DELIBERATE_MISS)
    results, docs = tmp_path / "results", tmp_path / "docs"
    main(["bench", "--dir", str(benches), "--quick", "--results", str(results)])
    assert main(["bench", "--dir", str(benches), "--results", str(results), "--report",
                 "--docs", str(docs)]) == 0
    pages = render(load_all(results), benches)
    for relative, text in pages.items():
        assert (docs / relative).read_text() == text
    good = (docs / "performance" / "good.md").read_text()
    bad = (docs / "performance" / "bad.md").read_text()
    assert "| fine | 1.5 ms | < 2 ms | ok |" in good
    assert "| missed | 3 x | >= 4 | MISSED |" in bad
    assert "A figure that meets its target." in (docs / "performance.md").read_text()
    # the first page lists the miss, and a benchmark's page left from an earlier report goes
    assert "| missed | 3 x | >= 4 |" in (docs / "performance.md").read_text()
    (docs / "performance" / "gone.md").write_text("left over")
    assert main(["bench", "--dir", str(benches), "--results", str(results), "--report",
                 "--docs", str(docs)]) == 0
    assert not (docs / "performance" / "gone.md").exists()
    assert (docs / "images" / "chart.png").read_bytes() == b"png"
    assert main(["bench", "--dir", str(benches), "--results", str(tmp_path / "none"),
                 "--report", "--docs", str(docs)]) == 2


def test_the_ci_script_fails_on_a_deliberate_miss(tmp_path) -> None:
    """.ci/quick-bench with this venv's labrig: exit 1 with the miss, 0 without it."""
    benches = _folder(tmp_path / "benches", DELIBERATE_MISS)
    labrig = Path(sys.executable).with_name("labrig")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}

    def ci() -> subprocess.CompletedProcess[str]:
        return subprocess.run([str(QUICK_BENCH), str(labrig), "--dir", str(benches)],
                              capture_output=True, text=True, timeout=300, env=env)

    failed = ci()
    assert failed.returncode == 1, failed.stderr[-800:]
    assert "target(s) missed" in failed.stderr
    (benches / "bad.py").unlink()
    passed = ci()
    assert passed.returncode == 0, passed.stderr[-800:]
    assert not (benches / "results").exists()  # CI leaves the checkout's results alone
