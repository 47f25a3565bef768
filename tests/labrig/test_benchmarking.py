"""The benchmark harness: discovery, results and the `labrig bench` table."""

from __future__ import annotations

from labrig.benchmarking import BenchResult, discover, per_call_seconds, run
from labrig.cli import main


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
    assert main(["bench", "--dir", str(tmp_path), "--only", "two"]) == 0
    printed = capsys.readouterr()
    out = printed.out
    assert "two" in out and "MISSED" in out and "one" not in out.split("\n", 1)[1]
    assert "[1/1] demo.bench_two:" in printed.err  # progress on stderr, the table on stdout
    assert main(["bench", "--dir", str(tmp_path)]) == 0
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
