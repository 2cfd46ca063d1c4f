"""Supervised runs on Dask: each Dask worker runs its tasks in a supervised local pool.

A Dask worker that runs a simulation in its own process cannot stop a call that never
returns (an FMU hung in ``doStep`` holds the worker, and the scheduler waits for it for
ever), and a run that crashes the process costs the worker and, after retries, the whole
task. So every Dask worker keeps a :class:`~cosim.sweep.pool.LocalPool` of its own
(this module's worker plugin, created on the worker's first task): the task
(:func:`run_supervised`) hands its :class:`~cosim.sweep.runner.Job` to the pool and waits,
and the pool does what it does on a local sweep — a run that crashes or whose FMU call
passes the unit timeout is a failed row with its reason (``block 'f' (FMU) made no
progress in fmi2DoStep for 1 s (--unit-timeout) near t = 0.5 s: stopped``), the task's
other runs go on in a fresh process. The task's result is that of ``run_job``; its rows
name the Dask worker's process as theirs.

A worker started by a nanny is a daemonic process, which :mod:`multiprocessing` does not
let start children (they would outlive it). The pool's processes die with their parent
(``PR_SET_PDEATHSIG``, see :mod:`cosim.sweep.pool`), so the plugin lifts that flag.

dask is imported here only: by :class:`~cosim.sweep.engines.DaskEngine`, and in the
Dask workers.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing as mp
import threading
from typing import Any

from distributed import get_worker
from distributed.diagnostics.plugin import WorkerPlugin

#: the plugin's name on the workers
NAME = "cosim-supervised-runs"
#: seconds between the task's looks at its pool (a dead pool process is replaced)
POLL = 0.1


class SupervisedRuns(WorkerPlugin):
    """The worker plugin that keeps the worker's supervised pool (see the module)."""

    name = NAME

    def __init__(self, unit_timeout: float | None, timeout_key: str = "--unit-timeout"):
        self.unit_timeout, self.timeout_key = unit_timeout, timeout_key
        self.pool: Any = None
        self.processes = 1
        self._lock: Any = None

    def __getstate__(self) -> dict[str, Any]:
        return {"unit_timeout": self.unit_timeout, "timeout_key": self.timeout_key}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__init__(state["unit_timeout"], state["timeout_key"])  # type: ignore[misc]

    def setup(self, worker: Any) -> None:
        self.processes = max(1, int(getattr(worker.state, "nthreads", 1) or 1))
        self._lock = threading.Lock()

    def teardown(self, worker: Any) -> None:
        if self.pool is not None:
            self.pool.kill()
            self.pool = None

    def run(self, job: Any) -> Any:
        """``run_job(job)`` in the worker's pool."""
        from cosim.sweep import runner
        from cosim.sweep.pool import LocalPool

        with self._lock or threading.Lock():
            if self.pool is None:
                mp.current_process().daemon = False  # see the module docstring
                self.pool = LocalPool(
                    self.processes, unit_timeout=self.unit_timeout, timeout_key=self.timeout_key
                )
            pool = self.pool
        future = pool.submit(runner.run_job, job)
        while True:
            try:
                result = future.result(timeout=POLL)
                break
            except cf.TimeoutError:
                pool.maintain()  # a process lost to a crash or a hang: its place filled
        here = runner._worker_name()
        for row in result.rows:
            row.worker = here
        result.worker = here
        return result


def run_supervised(job: Any) -> Any:
    """The Dask task of a sweep: ``run_job(job)`` in the worker's supervised pool."""
    plugin = get_worker().plugins[NAME]
    return plugin.run(job)
