"""Independent model computations run serially, on a local Dask cluster, or on a remote one.

A `Task` is a module-level function and its arguments (picklable, so a Dask worker in another
process or on another machine can run it), with an optional cache kind and inputs: a task
whose result the `ResultCache` holds is not run at all. `run_tasks` returns the results in
task order whatever order they finish in, so a serial run and a Dask run give the same list.

Schedulers: `SERIAL` (the default) runs in this process; `LOCAL` starts a `LocalCluster` of
one single-threaded worker process per core (spawned, as on Windows, which has no fork) and
closes it afterwards; any other text is the address of a running Dask scheduler
(`tcp://host:8786`), whose workers must have this labrig installed. Dask is the optional
`labrig[cluster]` extra: asking for a cluster without it is one line (`ConfigError`).
Results are stored in the cache as they arrive, so an interrupted run
keeps what it finished.
"""

from __future__ import annotations

import importlib.util
import logging
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any
from uuid import uuid4

from labrig.models.errors import ConfigError
from labrig.progress import TaskProgress
from labrig.result_cache import ResultCache

log = logging.getLogger(__name__)

SERIAL = "none"
LOCAL = "local"
#: How long to wait for a remote scheduler before giving up, s.
CONNECT_TIMEOUT_S = 20.0


@dataclass(frozen=True)
class Task:
    """One independent computation: `func(*args)`; cached under (`kind`, `inputs`) if kind."""

    func: Callable[..., Any]
    args: tuple[Any, ...]
    kind: str | None = None
    inputs: Any = None
    encode: Callable[[Any], Any] | None = None  # result → plain JSON values
    decode: Callable[[Any], Any] | None = None  # plain JSON values → result
    label: str = ""
    # higher first: the long ones first, so no worker idles at the end, and the progress
    # line's first measured times are the dear ones (its time left errs high, then settles)
    priority: float = 0.0
    #: For the progress line's time left only: tasks of one group cost alike, and a task of
    #: a group none of whose tasks has finished yet is guessed at about this (its order of
    #: magnitude on the bench PC; the measured times of other groups rescale it).
    group: str = ""
    cost_hint_s: float = 1.0


#: How a cluster's worker processes start: spawn everywhere, so Linux runs what Windows runs.
WORKER_START_METHOD = "spawn"


def check_scheduler(scheduler: str) -> None:
    """Refuse a cluster when Dask is not installed (the `cluster` extra), before any work."""
    if scheduler != SERIAL and importlib.util.find_spec("distributed") is None:
        raise ConfigError(
            f"--scheduler {scheduler!r} needs Dask, which this labrig install lacks: "
            "pip install 'labrig[cluster]', or give --scheduler none (the default)"
        )


def timed_call(func: Callable[..., Any], *args: Any) -> tuple[float, Any]:
    """(compute seconds, func(*args)): run where the task runs, so the time is the task's
    own, not its wait in a queue."""
    start = time.perf_counter()
    result = func(*args)
    return time.perf_counter() - start, result


@dataclass
class RunStats:
    """What a run did: tasks computed, taken from the cache, where they ran."""

    computed: int = 0
    cached: int = 0
    workers: int = 0
    scheduler: str = SERIAL
    notes: list[str] = field(default_factory=list)


def local_workers() -> int:
    """One worker per core this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


class TaskRunner:
    """Runs batches of tasks on one scheduler; a Dask cluster starts at the first batch
    that has something to compute (a fully cached run starts none) and closes on exit."""

    def __init__(self, scheduler: str = SERIAL, cache: ResultCache | None = None) -> None:
        check_scheduler(scheduler)
        self.scheduler = scheduler
        self.cache = cache or ResultCache(enabled=False)
        self.stats = RunStats(scheduler=scheduler)
        self._dask: _DaskClient | None = None

    def __enter__(self) -> TaskRunner:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        if self._dask is not None:
            self._dask.__exit__()
            self._dask = None

    def run(self, tasks: Sequence[Task], label: str = "tasks") -> list[Any]:
        """Every task's result, in task order: from the cache, or computed."""
        results: list[Any] = [None] * len(tasks)
        todo = [i for i, task in enumerate(tasks) if not self._from_cache(task, results, i)]
        todo.sort(key=lambda i: -tasks[i].priority)
        progress = TaskProgress(len(todo), label,
                                costs=[(tasks[i].group, tasks[i].cost_hint_s) for i in todo])
        try:
            if todo and self.scheduler == SERIAL:
                self.stats.workers = 1
                progress.draw()
                for i in todo:
                    seconds, results[i] = timed_call(tasks[i].func, *tasks[i].args)
                    self._store(tasks[i], results[i])
                    progress.step(tasks[i].label, tasks[i].group, seconds)
            elif todo:
                self._run_on_dask(tasks, todo, results, progress)
        finally:
            progress.close()
        self.stats.computed += len(todo)
        self.stats.notes = list(self.cache.notes)
        return results

    def _from_cache(self, task: Task, results: list[Any], i: int) -> bool:
        if task.kind is None or task.decode is None:
            return False
        hit = self.cache.get(task.kind, task.inputs)
        if hit is None:
            return False
        try:
            results[i] = task.decode(hit)
        except (KeyError, TypeError, ValueError) as exc:
            note = (f"cache entry for {task.label or task.kind} does not decode ({exc}): "
                    "computing it again")
            log.warning(note)
            self.cache.notes.append(note)
            return False
        self.stats.cached += 1
        return True

    def _store(self, task: Task, result: Any) -> None:
        if task.kind is not None and task.encode is not None:
            self.cache.put(task.kind, task.inputs, task.encode(result))

    def _run_on_dask(self, tasks: Sequence[Task], todo: list[int], results: list[Any],
                     progress: TaskProgress) -> None:
        from distributed import as_completed

        if self._dask is None:
            progress.draw("starting Dask")
            dask = _DaskClient(self.scheduler)
            dask.__enter__()
            self._dask = dask
        client = self._dask.client
        self.stats.workers = len(client.scheduler_info(n_workers=-1).get("workers", {}))
        progress.draw(f"on {self.stats.workers} Dask worker(s)")
        index, futures = {}, []
        for i in todo:
            task = tasks[i]
            # Keyed by the task's own function, not by the timing wrapper (the dashboard).
            future = client.submit(timed_call, task.func, *task.args, pure=False,
                                   priority=task.priority,
                                   key=f"{getattr(task.func, '__name__', 'task')}-{uuid4().hex}")
            index[future.key] = i
            futures.append(future)
        for future in as_completed(futures):
            i = index[future.key]
            seconds, results[i] = future.result()
            self._store(tasks[i], results[i])
            future.release()
            progress.step(tasks[i].label, tasks[i].group, seconds)


def run_tasks(tasks: Sequence[Task], cache: ResultCache | None = None,
              scheduler: str = SERIAL, label: str = "tasks") -> list[Any]:
    """`TaskRunner.run` of one batch."""
    with TaskRunner(scheduler, cache) as runner:
        return runner.run(tasks, label)


class _DaskClient:
    """A Dask client on a fresh LocalCluster (closed on exit) or on a running scheduler."""

    def __init__(self, scheduler: str) -> None:
        self.scheduler = scheduler
        self.cluster: Any = None
        self.client: Any = None

    def __enter__(self) -> Any:
        import dask
        from distributed import Client, LocalCluster

        if self.scheduler == LOCAL:
            with dask.config.set({"distributed.worker.multiprocessing-method":
                                  WORKER_START_METHOD}):
                self.cluster = LocalCluster(n_workers=local_workers(), threads_per_worker=1,
                                            processes=True, dashboard_address=":0",
                                            silence_logs=logging.ERROR)
            self.client = Client(self.cluster)
            return self.client
        try:
            self.client = Client(self.scheduler, timeout=CONNECT_TIMEOUT_S)
        except (OSError, TimeoutError, ValueError) as exc:
            raise ConfigError(f"--scheduler {self.scheduler!r}: cannot reach a Dask scheduler "
                              f"there ({exc}); give tcp://HOST:PORT of a running `dask "
                              "scheduler`, 'local' or 'none'") from None
        try:
            self.client.wait_for_workers(1, timeout=CONNECT_TIMEOUT_S)
        except TimeoutError:
            self.client.close()
            raise ConfigError(f"--scheduler {self.scheduler!r}: the scheduler has no workers "
                              f"after {CONNECT_TIMEOUT_S:g} s; start some with `dask worker "
                              f"{self.scheduler}`") from None
        return self.client

    def __exit__(self, *exc: object) -> None:
        if self.client is not None:
            self.client.close()
        if self.cluster is not None:
            self.cluster.close()
