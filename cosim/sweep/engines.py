"""Where the tasks of a sweep run: in this process, a local process pool, or Dask.

Every engine is a :class:`concurrent.futures.Executor` of tasks ``run_job(job)``:

* :class:`Serial` — in this process, one task at a time (``--workers 1``);
* :class:`LocalPool` (:mod:`cosim.sweep.pool`) — a supervised pool of N worker
  processes (``--workers N``, default every core; the CLI's ``--workers 1`` is a pool of
  one, so that a crashing run cannot take the sweep with it). Workers are forked from
  this process when it runs no other thread (they inherit the loaded modules and the
  compiled loops: a worker is ready in milliseconds, where a fresh process needs about a
  second to import numba and load the cached kernels); with other threads alive (a Dask
  client, numba's parallel threads, a GUI), forking could inherit a lock held by one of
  them, and the workers come from a ``forkserver`` instead. ``start_method`` chooses
  explicitly. A run whose worker dies (SIGSEGV, abort, exit) or makes no progress for
  ``unit_timeout`` seconds is a failed row with the reason; the task's other runs go on
  in a fresh worker;
* :func:`dask_client` — a Dask ``distributed`` client of an existing scheduler
  (``--scheduler tcp://HOST:PORT``; workers started with ``dask worker ADDRESS
  --nthreads 1``: a simulation holds the GIL) or of a ``LocalCluster`` of N worker
  processes of one thread (``--dask-local N``), as ``client.get_executor()``. Each Dask
  worker runs its tasks in a supervised local pool of its own (:mod:`cosim.sweep._dask`),
  so a run that crashes or hangs (``unit_timeout``) is a failed row with its reason, as
  on the local pool. A worker that dies mid-task is Dask's to handle: the scheduler runs
  its tasks again elsewhere.

dask is imported only here (and in :mod:`cosim.sweep._dask`), only for the Dask engines.
"""

from __future__ import annotations

import concurrent.futures as cf
import re
from collections.abc import Callable
from typing import Any

from cosim.core.forking import cores
from cosim.errors import ConfigError
from cosim.sweep.pool import LocalPool

__all__ = ["DaskEngine", "EngineError", "LocalPool", "Serial", "check_address", "cores"]

#: seconds to wait for a Dask scheduler before giving up
CONNECT_TIMEOUT = 3.0
_ADDRESS = re.compile(r"^(?:(?:tcp|tls|inproc|ws|wss)://)?[A-Za-z0-9_.\-\[\]:]+:\d+$")


class EngineError(ConfigError):
    """An engine that cannot start (bad address, unreachable scheduler, no dask)."""


class Serial(cf.Executor):
    """Runs each task when it is submitted, in this process."""

    workers = 1
    name = "serial (this process)"

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> cf.Future:
        fut: cf.Future = cf.Future()
        try:
            fut.set_result(fn(*args, **kwargs))
        except KeyboardInterrupt:
            raise
        except BaseException as exc:
            fut.set_exception(exc)
        return fut

    def kill(self) -> None:
        """Nothing runs in the background."""

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        """Nothing to stop."""


def check_address(address: str) -> str:
    """``tcp://HOST:PORT`` (``HOST:PORT`` is taken as tcp)."""
    if not _ADDRESS.match(address.strip()):
        raise EngineError(
            f"--scheduler {address!r}: not a scheduler address (expected tcp://HOST:PORT)"
        )
    a = address.strip()
    return a if "://" in a else f"tcp://{a}"


class DaskEngine:
    """A Dask client (of a scheduler, or of a LocalCluster it started) as an executor;
    its workers run the sweep's tasks supervised (``unit_timeout``: seconds one FMU call
    may take, None: no limit; ``timeout_key`` names it in a failed row's reason)."""

    def __init__(
        self,
        address: str | None = None,
        local_workers: int | None = None,
        unit_timeout: float | None = None,
        timeout_key: str = "--unit-timeout",
    ):
        try:
            from distributed import Client
        except ImportError:
            raise EngineError(
                "the Dask engines need dask[distributed]: pip install 'armcosim[dask]'"
            ) from None
        self.cluster: Any = None
        if address is not None:
            address = check_address(address)
            try:
                self.client = Client(address, timeout=CONNECT_TIMEOUT, set_as_default=False)
            except (OSError, TimeoutError) as exc:
                reason = " ".join(str(exc).split()) or type(exc).__name__
                if len(reason) > 160:
                    reason = reason[:157] + "..."
                raise EngineError(
                    f"--scheduler {address}: no Dask scheduler answered within "
                    f"{CONNECT_TIMEOUT:g} s ({reason})"
                ) from None
            self.name = f"Dask scheduler {address}"
        else:
            from distributed import LocalCluster

            n = int(local_workers or 1)
            self.cluster = LocalCluster(
                n_workers=n,
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
                silence_logs=40,
            )
            self.client = Client(self.cluster, set_as_default=False)
            self.name = f"Dask LocalCluster of {n} workers"
        from cosim.sweep._dask import SupervisedRuns

        self.client.register_plugin(SupervisedRuns(unit_timeout, timeout_key))
        self.executor = self.client.get_executor(pure=False)

    @property
    def workers(self) -> int:
        try:
            info = self.client.scheduler_info()
            n = sum(int(w.get("nthreads", 1)) for w in info.get("workers", {}).values())
            return max(n, 1)
        except Exception:
            return 1

    def alive_workers(self) -> int:
        """Worker threads the scheduler has now (0: every worker is gone)."""
        try:
            return sum(int(n) for n in self.client.nthreads().values())
        except Exception:
            return 0

    def submit(self, fn: Callable[..., Any], /, *args: Any) -> cf.Future:
        """``fn(*args)`` on a worker; a sweep's task (``run_job``) in its supervised pool."""
        from cosim.sweep._dask import run_supervised
        from cosim.sweep.runner import run_job

        return self.executor.submit(run_supervised if fn is run_job else fn, *args)

    def kill(self) -> None:
        if self.client is not None:
            self.executor.shutdown(wait=False)
        self.shutdown()

    def shutdown(self) -> None:
        client, cluster = self.client, self.cluster
        self.client = self.cluster = None
        try:
            if client is not None:
                client.close()
        finally:
            if cluster is not None:
                cluster.close()
