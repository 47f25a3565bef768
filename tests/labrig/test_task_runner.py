"""The task engine: the same results serially and on a Dask cluster, in task order, cached.

The cluster is a LocalCluster started here (two single-threaded worker processes) and
reached by its address, the `--scheduler ADDRESS` path; the tasks are a tiny comparison
(one cell, the cheap methods and harmonic balance, a loose reference) so the module takes
seconds.
"""

from __future__ import annotations

from dataclasses import replace

import pytest

import labrig.task_runner as task_runner
from labrig.models import load_actuator
from labrig.models.comparison import CompareSettings
from labrig.models.errors import ConfigError
from labrig.models.frequency_sweep import SweepSettings
from labrig.models.methods import OperatingPoint
from labrig.reports.compare import measure_all, tasks_at
from labrig.result_cache import ResultCache
from labrig.task_runner import SERIAL, Task, TaskRunner, run_tasks

#: Loose enough that the reference's answer (no convergence at this damping) comes in
#: seconds; it is still the reference's code path.
TINY = CompareSettings(
    reference=SweepSettings(rtol=1e-5, atol=1e-7, amplitude_rtol=1e-3, freq_tol_hz=3.0,
                            points_per_level=5, samples_per_period=16),
    methods=("small-signal", "elm", "harmonic-balance"), static_repeats=1,
)
OPS = (OperatingPoint(dc_V=2150.0, ac_V=150.0, damping=0.3),)


def _without_times(rows: list) -> list:
    return [replace(r, elapsed_s=0.0) for r in rows]


#: Set True in this process before the cluster starts: a forked worker would inherit it, a
#: spawned one (the only kind Windows has) imports this module afresh and sees False.
_SET_IN_THE_PARENT = False


def _set_in_the_parent() -> bool:
    return _SET_IN_THE_PARENT


@pytest.fixture(scope="module")
def cluster():
    """Two worker processes started as labrig starts its own: spawned."""
    global _SET_IN_THE_PARENT
    distributed = pytest.importorskip("distributed")
    import dask

    _SET_IN_THE_PARENT = True
    with dask.config.set({"distributed.worker.multiprocessing-method":
                          task_runner.WORKER_START_METHOD}), distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0",
    ) as cluster:
        yield cluster


def test_the_workers_are_spawned_not_forked(cluster) -> None:
    with distributed_client(cluster) as client:
        seen = client.run(_set_in_the_parent)
    assert len(seen) == 2 and not any(seen.values()), seen


def test_labrigs_own_local_cluster_spawns_its_workers(monkeypatch) -> None:
    """`--scheduler local`'s own LocalCluster: its worker did not inherit this process's
    state, so it was spawned."""
    pytest.importorskip("distributed")
    seen = []
    real = task_runner._DaskClient.__enter__

    def enter(self):
        client = real(self)
        seen.append(client.run(_set_in_the_parent))
        return client

    monkeypatch.setattr(task_runner, "local_workers", lambda: 1)
    monkeypatch.setattr(task_runner._DaskClient, "__enter__", enter)
    global _SET_IN_THE_PARENT
    _SET_IN_THE_PARENT = True
    assert run_tasks([Task(pow, (2, 5))], scheduler=task_runner.LOCAL) == [32]
    assert len(seen) == 1 and len(seen[0]) == 1 and not any(seen[0].values()), seen


def distributed_client(cluster):
    import distributed

    return distributed.Client(cluster)


def test_serial_is_the_default() -> None:
    assert TaskRunner().scheduler == SERIAL
    assert run_tasks([Task(pow, (3, 2))]) == [9]


def test_a_cluster_without_dask_installed_is_one_line(monkeypatch) -> None:
    """As from `pip install labrig` without the cluster extra: the import machinery finds
    no `distributed` (a stand-in for find_spec), so a cluster is refused before any work,
    and the serial path still runs."""
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "distributed" else real(name, *a))
    for scheduler in (task_runner.LOCAL, "tcp://127.0.0.1:8786"):
        with pytest.raises(ConfigError) as err:
            TaskRunner(scheduler)
        text = str(err.value)
        assert "\n" not in text and "labrig[cluster]" in text and scheduler in text
    assert run_tasks([Task(pow, (2, 3))], scheduler=SERIAL) == [8]


@pytest.fixture(scope="module")
def serial():
    with TaskRunner(SERIAL) as runner:
        return measure_all(load_actuator(), OPS, TINY, runner)


def test_serial_and_dask_give_identical_results(cluster, serial) -> None:
    with TaskRunner(cluster.scheduler_address) as runner:
        refs, rows = measure_all(load_actuator(), OPS, TINY, runner)
        assert runner.stats.workers == 2 and runner.stats.computed == len(rows) + len(refs)
    assert [replace(r, elapsed_s=0.0) for r in refs] == [
        replace(r, elapsed_s=0.0) for r in serial[0]]
    assert _without_times(rows) == _without_times(serial[1])
    answered = [r for r in rows if r.frequency_Hz is not None]
    assert {r.method for r in answered} >= {"small-signal", "harmonic-balance"}


def test_results_come_back_in_task_order(cluster) -> None:
    tasks = [Task(pow, (2, n)) for n in range(12)]
    assert run_tasks(tasks, scheduler=cluster.scheduler_address) == [2**n for n in range(12)]
    assert run_tasks(tasks, scheduler=SERIAL) == [2**n for n in range(12)]


def test_a_second_run_takes_everything_from_the_cache(tmp_path, serial) -> None:
    cache = ResultCache(tmp_path)
    with TaskRunner(SERIAL, cache) as first:
        refs, rows = measure_all(load_actuator(), OPS, TINY, first)
    with TaskRunner("tcp://127.0.0.1:9", ResultCache(tmp_path)) as second:  # never reached
        again = measure_all(load_actuator(), OPS, TINY, second)
        assert (second.stats.computed, second.stats.cached) == (0, len(tasks_at(
            load_actuator(), OPS[0], TINY)))
    assert again == (refs, rows)  # the stored answers, elapsed times included
    assert _without_times(rows) == _without_times(serial[1])


def test_an_unreachable_scheduler_is_one_line(monkeypatch) -> None:
    monkeypatch.setattr(task_runner, "CONNECT_TIMEOUT_S", 1.0)
    with pytest.raises(ConfigError) as info:
        run_tasks([Task(pow, (2, 3))], scheduler="tcp://127.0.0.1:9")
    text = str(info.value)
    assert "\n" not in text and "tcp://127.0.0.1:9" in text and "dask scheduler" in text


def test_the_map_submits_its_dearest_cells_first_within_each_kind() -> None:
    """Wiring of the order only (the costs behind it are measured: drive_order's
    docstring): within a kind, the larger Φ_AC + Φ_DC/10 comes first (20 kV + 400 V before
    2.5 kV + 2 kV); the kinds keep their levels (sweeps, harmonic balance, formulas)."""
    params = load_actuator()
    ops = [OperatingPoint(dc_V=dc, ac_V=ac, damping=0.02)
           for dc in (2500.0, 20000.0) for ac in (400.0, 2000.0)]
    tasks = [t for op in ops for t in tasks_at(params, op, TINY)]
    refs = sorted((t for t in tasks if t.group == "reference"), key=lambda t: -t.priority)
    assert [t.label for t in refs] == [f"reference at {w}" for w in (
        "20000 V + 2000 V", "20000 V + 400 V", "2500 V + 2000 V", "2500 V + 400 V")]
    levels = {t.group: int(t.priority) for t in tasks}
    assert levels["reference"] == 2 and levels["harmonic-balance (full)"] == 1
    assert levels["small-signal (full)"] == 0
