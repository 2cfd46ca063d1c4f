"""A supervised local process pool: a run that crashes, exits or hangs is a failed row.

:class:`concurrent.futures.ProcessPoolExecutor` treats a worker that dies as the end of
the pool (every pending future fails with ``BrokenProcessPool``) and cannot stop a task
that never returns. A sweep needs the opposite: an FMU that dereferences NULL, calls
``abort()`` or ``exit(0)``, or never returns from ``doStep`` is one bad run among
hundreds, to be reported as such while every good run is kept. So the pool here keeps its
own worker processes and watches each one:

* a worker runs one task (:class:`~cosim.sweep.runner.Job`) at a time and tells the
  parent, through its pipe, which run it starts (``("start", index)``); it marks every
  FMU call it makes in a call marker shared with the parent
  (:mod:`cosim.core.callmark`: the block, the call, the simulation time), and a thread of
  the worker beats a shared heartbeat every 0.1 s for as long as it gets the GIL;
* the parent's supervisor thread waits on every worker's pipe and process sentinel at
  once. A worker that dies (a signal, or an exit without its result) has its current run
  recorded as failed with what its marker says (``block 'f' (FMU) crashed with SIGSEGV
  in fmi2DoStep near t = 0.5 s``; ``the worker process died with SIGSEGV during the
  run`` outside an FMU call) and the task's other runs submitted again, without it, to a
  fresh worker (the runs are pure functions of their seeds: a run done twice gives the
  same row); a worker whose FMU call has not returned for ``unit_timeout`` seconds (set-up
  included; the build and the compile are no FMU call and never count), or which outside
  FMU calls gives no heartbeat for that long (other code holding the GIL), is killed and
  its run failed the same way (``block 'f' (FMU) made no progress in fmi2DoStep for 5 s
  (--unit-timeout) near t = 0.5 s: stopped``);
* workers die with the parent: Linux's ``PR_SET_PDEATHSIG`` sends them SIGKILL when the
  process that started them ends, however it ends (``kill -9`` included), and a worker
  whose pipe to the parent closes exits.

Futures complete with the task's :class:`~cosim.sweep.runner.ChunkResult`, its rows in
the task's order, as ``run_job`` would return them; an exception a task raises (not a
crash) fails its future, as in a ProcessPoolExecutor.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import multiprocessing as mp
import os
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from dataclasses import replace as dc_replace
from typing import Any

from cosim.core.callmark import die_with_parent, signal_name
from cosim.core.forking import alone

#: seconds between the supervisor's looks at the workers (and at the timeouts)
POLL = 0.05
#: seconds between a worker's heartbeats
PULSE = 0.1
#: seconds a killed or ending worker gets to exit before SIGKILL
GRACE = 2.0


def _pulse(beat: Any) -> None:
    """The worker's heartbeat: while this thread gets the GIL, the worker's interpreter is
    alive. Code that holds the GIL without end — an FMU that never returns from doStep,
    called from a compiled kernel — stops it; Python code, compiling and waiting do not
    (they let the thread run every few milliseconds), so building the diagram and
    compiling its loop never count against ``unit_timeout``."""
    while True:
        beat.value = time.monotonic()
        time.sleep(PULSE)


def _worker_main(conn: Any, beat: Any, parent: int, marker: Any = None) -> None:
    """A worker's life: take a task, run it (reporting each run and its progress), send
    the result; exit when the pipe closes or the parent is gone."""
    import faulthandler

    from cosim.core import callmark
    from cosim.sweep import runner

    callmark.install(marker)
    faulthandler.disable()  # a crash is reported by the parent, in one line
    die_with_parent()  # the parent: the pool's process (fork), or its forkserver
    if parent and os.getppid() != parent:  # forked, and the pool died before prctl
        os._exit(1)
    runner.worker_init()
    threading.Thread(target=_pulse, args=(beat,), name="cosim-pulse", daemon=True).start()

    def started(index: int) -> None:
        beat.value = time.monotonic()
        conn.send(("start", index))

    def progress(k: int, n: int) -> None:
        beat.value = time.monotonic()

    while True:
        try:
            task = conn.recv()
        except (EOFError, OSError):
            os._exit(0)
        if task is None:
            os._exit(0)
        ident, fn, args = task
        try:
            if fn is runner.run_job:
                result = runner.run_job(*args, started=started, progress=progress)
            else:
                result = fn(*args)
        except BaseException as exc:
            try:
                conn.send(("error", ident, exc))
            except Exception:  # an exception that does not pickle
                conn.send(("error", ident, RuntimeError(f"{type(exc).__name__}: {exc}")))
            continue
        conn.send(("done", ident, result))


@dataclass
class _Task:
    """A submitted task and what is known of it so far."""

    ident: int
    fn: Any
    args: tuple[Any, ...]
    future: cf.Future
    failed: dict[int, Any] = field(default_factory=dict)  # run index -> failed Row
    order: tuple[int, ...] = ()  # the run indices of the task as submitted


@dataclass
class _Worker:
    process: Any
    conn: Any
    beat: Any
    marker: Any  # its call marker (cosim.core.callmark.CallMarker)
    watch: Any  # the supervisor's look at it (callmark.Watch)
    task: _Task | None = None
    current: int | None = None  # the run index it works on
    killed: str | None = None  # why the supervisor killed it


class LocalPool:
    """A supervised pool of ``workers`` processes (see the module's docstring).

    Parameters
    ----------
    workers
        Worker processes (>= 1).
    start_method
        ``"fork"`` (default when this process runs no other thread: the workers inherit
        the loaded modules and compiled loops), else ``"forkserver"`` (``"spawn"`` where
        there is none).
    unit_timeout
        Seconds one FMU call of a run may take (or, outside FMU calls, the run may hold
        the GIL) before its worker is killed and the run failed; None: no limit.
    timeout_key
        Where ``unit_timeout`` came from, for the failed row's reason.
    """

    def __init__(
        self,
        workers: int,
        start_method: str | None = None,
        unit_timeout: float | None = None,
        timeout_key: str = "--unit-timeout",
    ):
        if workers < 1:
            raise ValueError(f"workers must be >= 1, got {workers}")
        if unit_timeout is not None and not unit_timeout > 0:
            raise ValueError(f"unit_timeout must be > 0 seconds, got {unit_timeout}")
        self.workers = int(workers)
        self.unit_timeout = unit_timeout
        self.timeout_key = timeout_key
        if start_method is None:
            methods = mp.get_all_start_methods()
            if alone() and "fork" in methods:
                start_method = "fork"
            else:
                start_method = "forkserver" if "forkserver" in methods else "spawn"
        self.start_method = start_method
        self.name = f"local pool of {workers} processes ({start_method})"
        self.restarts = 0  # workers replaced after a crash or a hang
        self._ctx = mp.get_context(start_method)
        if start_method == "forkserver":
            self._ctx.set_forkserver_preload(["cosim.sweep.runner", "cosim.blocks"])
        self._broken: BaseException | None = None
        self._lock = threading.Lock()
        self._queue: deque[_Task] = deque()
        self._next = 0
        self._closing = False
        # the workers are started here, in the calling thread, before the supervisor
        # thread exists: a fork then copies a process of one thread
        self._pool: list[_Worker | None] = [self._spawn() for _ in range(self.workers)]
        self._wake_r, self._wake_w = os.pipe()
        self._thread = threading.Thread(target=self._supervise, name="cosim-pool", daemon=True)
        self._thread.start()

    # ------------------------------------------------------------------ workers

    def _spawn(self) -> _Worker:
        ctx = self._ctx
        ours, theirs = ctx.Pipe(duplex=True)
        from cosim.core.callmark import CallMarker, Watch

        beat = ctx.RawValue("d", time.monotonic())
        marker = CallMarker.shared(ctx)
        parent = os.getpid() if self.start_method == "fork" else 0
        process = ctx.Process(target=_worker_main, args=(theirs, beat, parent, marker), daemon=True)
        process.start()
        theirs.close()
        return _Worker(process, ours, beat, marker, Watch(marker, self.unit_timeout))

    def _retire(self, worker: _Worker) -> None:
        with contextlib.suppress(OSError):
            worker.conn.close()
        worker.process.join(timeout=GRACE)
        if worker.process.is_alive():
            worker.process.kill()
            worker.process.join(timeout=GRACE)

    # ------------------------------------------------------------------ the executor

    def submit(self, fn: Any, /, *args: Any) -> cf.Future:
        """Queue ``fn(*args)`` (``run_job(job)`` is supervised run by run)."""
        self.maintain()
        future: cf.Future = cf.Future()
        with self._lock:
            if self._broken is not None:
                raise RuntimeError(f"the pool's supervisor failed: {self._broken}")
            if self._closing:
                raise RuntimeError("the pool is shut down")
            self._next += 1
            runs = getattr(args[0], "runs", ()) if args else ()
            order = tuple(getattr(r, "index", i) for i, r in enumerate(runs))
            self._queue.append(_Task(self._next, fn, args, future, order=order))
        os.write(self._wake_w, b"x")
        return future

    def maintain(self) -> None:
        """Start a worker in the place of each dead one. Called from the thread that uses
        the pool (``submit``, and the sweep's wait loop), never from the supervisor
        thread: a fork copies only the thread that calls it, and the supervisor holds
        ``_lock`` only outside its waits, so forking under the lock copies no lock in use."""
        with self._lock:
            if self._closing:
                return
            missing = [i for i, w in enumerate(self._pool) if w is None]
            for i in missing:
                self._pool[i] = self._spawn()
        if missing:
            os.write(self._wake_w, b"x")

    def kill(self) -> None:
        """Stop now: cancel what waits, kill the workers."""
        self._stop(kill=True)

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        """Finish the queued tasks (``wait``), then end the workers."""
        if wait and not cancel_futures:
            while True:
                self.maintain()
                with self._lock:
                    busy = self._queue or any(w and w.task is not None for w in self._pool)
                if not busy or not self._thread.is_alive():
                    break
                time.sleep(POLL)
        self._stop(kill=cancel_futures)

    def _stop(self, kill: bool) -> None:
        with self._lock:
            if self._closing:
                return
            self._closing = True
            queued = list(self._queue)
            self._queue.clear()
        for task in queued:
            task.future.cancel()
        os.write(self._wake_w, b"x")
        self._thread.join(timeout=GRACE + 1)
        for worker in self._pool:
            if worker is None:
                continue
            if worker.task is not None:
                worker.task.future.cancel()
            if kill and worker.process.is_alive():
                worker.process.kill()
            else:
                with contextlib.suppress(OSError):
                    worker.conn.send(None)
            self._retire(worker)
        os.close(self._wake_r)
        os.close(self._wake_w)

    # ------------------------------------------------------------------ supervision

    def _supervise(self) -> None:
        try:
            self._watch()
        except BaseException as exc:  # a bug here must not leave the sweep waiting forever
            with self._lock:
                self._broken = exc
                tasks = [w.task for w in self._pool if w is not None and w.task is not None]
                tasks += list(self._queue)
                self._queue.clear()
            for task in tasks:
                if not task.future.done():
                    task.future.set_exception(RuntimeError(f"the pool's supervisor failed: {exc}"))

    def _watch(self) -> None:
        from multiprocessing.connection import wait

        while True:
            with self._lock:
                if self._closing:
                    return
                self._dispatch()
                live = [w for w in self._pool if w is not None]
            waits: list[Any] = [self._wake_r]
            for w in live:
                waits += [w.conn, w.process.sentinel]
            ready = wait(waits, timeout=POLL)
            if self._wake_r in ready:
                os.read(self._wake_r, 4096)
            with self._lock:
                if self._closing:
                    return
                for i, worker in enumerate(self._pool):
                    if worker is None:
                        continue
                    if worker.conn in ready:
                        self._receive(worker)
                    if worker.process.sentinel in ready or not worker.process.is_alive():
                        self._bury(worker)
                        self._pool[i] = None
                    elif self._hung(worker):
                        worker.process.kill()
                        worker.process.join(timeout=GRACE)
                        self._bury(worker)
                        self._pool[i] = None

    def _dispatch(self) -> None:
        for worker in self._pool:
            if worker is not None and worker.task is None and self._queue:
                task = self._queue.popleft()
                # a task put back after a crash is running already
                if not task.future.running() and not task.future.set_running_or_notify_cancel():
                    continue
                worker.task, worker.current = task, None
                worker.beat.value = time.monotonic()
                # a worker that died meanwhile: its sentinel says so at the next look
                with contextlib.suppress(OSError):
                    worker.conn.send((task.ident, task.fn, task.args))

    def _receive(self, worker: _Worker) -> None:
        while True:
            try:
                if not worker.conn.poll():
                    return
                message = worker.conn.recv()
            except (EOFError, OSError):
                return
            kind = message[0]
            if kind == "start":
                worker.current = message[1]
                continue
            task, worker.task, worker.current = worker.task, None, None
            if task is None:
                continue
            if kind == "error":
                task.future.set_exception(message[2])
            else:
                task.future.set_result(self._merge(task, message[2]))

    def _hung(self, worker: _Worker) -> bool:
        """Whether ``worker`` is hung (and why, in ``worker.killed``): in one FMU call for
        longer than the unit timeout, or, outside FMU calls, without a heartbeat that
        long."""
        if self.unit_timeout is None or worker.task is None:
            return False
        now = time.monotonic()
        mark = worker.watch.look(now)
        if mark is not None:
            detail = f" for {self.unit_timeout:g} s ({self.timeout_key})"
            worker.killed = mark.said("made no progress", detail, "").rstrip() + ": stopped"
            return True
        if not worker.watch.in_call and now - worker.beat.value > self.unit_timeout:
            worker.killed = f"no progress for {self.unit_timeout:g} s ({self.timeout_key}): stopped"
            return True
        return False

    def _bury(self, worker: _Worker) -> None:
        """``worker`` is dead: fail its current run and put the task's other runs back at
        the front of the queue (:meth:`maintain` starts a worker in its place)."""
        self._receive(worker)  # a result it sent just before dying is still good
        task = worker.task
        self._retire(worker)  # joined: its exit code is known
        code = worker.process.exitcode
        self.restarts += 1
        if task is not None:
            mark = worker.marker.read()
            if worker.killed is not None:
                reason = worker.killed
            elif mark.in_call and code is not None and code < 0:
                reason = mark.said(f"crashed with {signal_name(code)}", "", "").rstrip()
            elif mark.in_call:
                reason = mark.said(f"ended its worker process (exit code {code})", "", "")
                reason = reason.rstrip()
            elif code is not None and code < 0:
                reason = f"the worker process died with {signal_name(code)} during the run"
            else:
                reason = (
                    f"the worker process exited (code {code}) during the run, without its result"
                )
            self._requeue(task, worker.current, reason)

    def _requeue(self, task: _Task, current: int | None, reason: str) -> None:
        from cosim.sweep import runner

        if task.fn is not runner.run_job:
            task.future.set_exception(RuntimeError(reason))
            return
        job = task.args[0]
        runs = [r for r in job.runs if r.index not in task.failed]
        if job.batch:  # a batch that died: its runs again one by one, to find the culprit
            task.args = (dc_replace(job, batch=False), *task.args[1:])
            self._queue.appendleft(task)
            return
        if current is None:  # died before its first run started: blame the first
            current = runs[0].index if runs else None
        for run in runs:
            if run.index == current:
                task.failed[run.index] = runner.failed_row(job, run, reason)
        left = tuple(r for r in runs if r.index not in task.failed)
        if not left:
            task.future.set_result(self._merge(task, runner.ChunkResult([], None)))
            return
        task.args = (dc_replace(job, runs=left), *task.args[1:])
        self._queue.appendleft(task)

    @staticmethod
    def _merge(task: _Task, result: Any) -> Any:
        """The task's rows in its original order: those computed and those that failed."""
        if not task.failed:
            return result
        from cosim.sweep import runner

        rows = {r.index: r for r in result.rows}
        rows.update(task.failed)
        return runner.ChunkResult([rows[i] for i in task.order], result.fallback, result.worker)
