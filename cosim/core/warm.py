"""Compiling a run's kernels on every core: the first run of a diagram, in a fraction of the time.

A run's set-up compiles (or loads from numba's disk cache) each kernel block's compiled
code: for the interpreted engine the block's argument pack constructor and one wrapper
per kernel (:func:`cosim.core.compiled.kernel_wrapper`), which compile the kernels and
everything they call. These compilations are independent of each other, and numba
compiles on one core: on a new machine (or after an edit of a kernel) the set-up of the
UR5e job is ~20 s of one core's work, the arm's forward dynamics the largest single
piece of it.

:func:`compile_all` takes the set-up's compilations as :class:`Job`\\ s and, when at
least two of them are missing from numba's disk cache and a second core is free, forks
helper processes that compile a share of the missing ones into the disk cache, while
this process compiles its own share. Then this process does every job itself, in order:
its own are compiled already, a helper's load from the disk cache (numba's
``Dispatcher.compile`` loads a cached overload when there is one), so the run uses
exactly the machine code a single process would have compiled; a job whose helper
failed or was too slow is compiled here as it would have been without helpers.

Shares are balanced by an estimate of each job's compile cost (the byte code of the
jitted functions it reaches that are neither compiled in this process nor cached),
jobs that reach a common jitted function not yet compiled stay in one process (so
nothing is compiled twice), and the largest go first (longest-processing-time
scheduling). A fork copies the process as it is, the blocks' bound arguments included:
a helper imports nothing and pickles nothing. Helpers are used where ``os.fork`` is
(Linux; elsewhere everything compiles in this process), by a process with no other
thread (a forked child has only the forking thread, and would wait forever for a lock
another one held: ``cosim serve``'s runs, a test worker's, compile in one process),
never in a helper, and not at all with ``COSIM_COMPILE_PROCESSES=1`` (the number of
processes that compile, this one included; default: the cores this process may run on,
at most :data:`MAX_PROCESSES`).
"""

from __future__ import annotations

import contextlib
import os
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

from numba.core.dispatcher import Dispatcher

from cosim.core.fingerprint import _reach
from cosim.core.forking import alone, cores
from cosim.errors import ConfigError

#: processes that compile at most (this one and its helpers)
MAX_PROCESSES = 4
#: a helper is waited for at most this long after this process did its own share, plus
#: as long again as its share was estimated to take relative to this process's [s]
HELPER_GRACE_S = 30.0
_ENV = "COSIM_COMPILE_PROCESSES"
#: set in a helper: it never forks helpers of its own
_IN_HELPER = "_COSIM_COMPILE_HELPER"


class Job(NamedTuple):
    """One compilation of a run's set-up.

    ``compile`` compiles (or loads) it in the calling process, exactly as the set-up
    would without helpers; ``roots`` are the numba dispatchers it compiles (what it
    reaches, for the cost estimate and for keeping jobs with common callees together);
    ``signatures`` are ``(dispatcher, numba signature)`` pairs whose presence in numba's
    disk cache makes the job warm (nothing for a helper to do)."""

    name: str
    compile: Callable[[], Any]
    roots: tuple[Any, ...]
    signatures: tuple[tuple[Any, tuple[Any, ...]], ...]


def processes() -> int:
    """How many processes compile a set-up: ``COSIM_COMPILE_PROCESSES`` (an integer >= 1),
    else the cores this process may run on, at most :data:`MAX_PROCESSES`; 1 where
    ``os.fork`` is not available, in a process with other threads and inside a helper."""
    if not hasattr(os, "fork") or not sys.platform.startswith("linux") or _IN_HELPER in os.environ:
        return 1
    if _other_threads():
        return 1
    text = os.environ.get(_ENV, "").strip()
    if text:
        try:
            n = int(text)
        except ValueError:
            n = 0
        if n < 1:
            raise ConfigError(f"{_ENV}: must be an integer >= 1, got {text!r}")
        return n
    return max(1, min(cores(), MAX_PROCESSES))


def compile_all(jobs: Sequence[Job]) -> None:
    """Run every job's ``compile`` in this process, in order, having had helper processes
    compile a share of the missing ones into numba's disk cache first (see the module
    docstring). A job that does not compile is left as it is: the set-up binds its
    function to the dispatcher, whose first call raises the error where the run names
    the block and the phase (as it does without this pre-pass)."""
    n = processes()
    cold = [j for j in jobs if not _cached(j)] if n > 1 else []
    if len(cold) >= 2:
        shares = _shares(cold, n)
        helpers = [_fork(share) for share in shares[1:] if share]
        try:
            for job in shares[0]:
                _attempt(job)
            _wait(helpers)
        finally:
            for pid, _ in helpers:
                _reap(pid)
    for job in jobs:  # compiled above, or loaded now from a helper's cache entries
        _attempt(job)


def _attempt(job: Job) -> None:
    """``job.compile()``; its compile error is the set-up's to raise in its place."""
    with contextlib.suppress(Exception):
        job.compile()


# ---------------------------------------------------------------------------- helpers


def _other_threads() -> bool:
    """Whether another thread runs in this process (a fork copies only this one, and
    none of the locks another may hold; :func:`cosim.core.forking.alone`)."""
    return not alone()


def _fork(share: list[Job]) -> tuple[int, float]:
    """Fork a helper compiling ``share`` (its output discarded); ``(pid, start time)``."""
    sys.stdout.flush()
    sys.stderr.flush()
    pid = os.fork()
    if pid == 0:  # the helper: compile, never return into the caller's code
        code = 0
        try:
            os.environ[_IN_HELPER] = "1"
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, 1)
            os.dup2(devnull, 2)
            for job in share:
                job.compile()
        except BaseException:
            code = 1  # this process's own compile reports it
        finally:
            os._exit(code)
    return pid, time.monotonic()


def _wait(helpers: list[tuple[int, float]]) -> None:
    """Wait for the helpers; one still busy :data:`HELPER_GRACE_S` after this process
    finished its share (plus the time its share has taken so far) is killed: this
    process compiles what it left."""
    done = time.monotonic()
    for pid, start in helpers:
        deadline = done + HELPER_GRACE_S + (done - start)
        while time.monotonic() < deadline:
            finished, _ = os.waitpid(pid, os.WNOHANG)
            if finished:
                break
            time.sleep(0.005)


def _reap(pid: int) -> None:
    """Kill the helper ``pid`` if it still runs, and collect it."""
    with contextlib.suppress(ChildProcessError):
        finished, _ = os.waitpid(pid, os.WNOHANG)
        if finished:
            return
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, 9)
        os.waitpid(pid, 0)


# ---------------------------------------------------------------------------- planning


def _cached(job: Job) -> bool:
    """Whether every signature of ``job`` is compiled in this process or in numba's disk
    cache (a cache that cannot be read counts as missing)."""
    for dispatcher, signature in job.signatures:
        if tuple(signature) in getattr(dispatcher, "overloads", {}):
            continue
        try:
            cache = dispatcher._cache
            key = cache._index_key(tuple(signature), dispatcher.targetctx.codegen())
            if key not in cache._cache_file._load_index():
                return False
        except Exception:
            return False
    return True


def _reached(roots: Sequence[Any]) -> set[Any]:
    """The dispatchers ``roots`` compile that are not compiled in this process yet."""
    seen: set[int] = set()
    out: set[Any] = set()
    stack = list(roots)
    while stack:
        obj = stack.pop()
        if obj is None or id(obj) in seen:
            continue
        seen.add(id(obj))
        if isinstance(obj, Dispatcher):
            if obj.overloads:
                continue
            out.add(obj)
        stack.extend(_reach(obj).callees)
    return out


def _cost(dispatcher: Any) -> int:
    """The compile-cost estimate of a dispatcher: its function's byte code, in bytes."""
    code = getattr(getattr(dispatcher, "py_func", None), "__code__", None)
    return len(code.co_code) if code is not None else 0


def _shares(jobs: list[Job], n: int) -> list[list[Job]]:
    """``jobs`` in ``n`` shares of about equal estimated cost, this process's first: jobs
    that reach a common dispatcher are one group, groups go largest first to the share
    with the least so far."""
    reached = [_reached(j.roots) for j in jobs]
    group = list(range(len(jobs)))  # union-find over common dispatchers

    def find(i: int) -> int:
        while group[i] != i:
            group[i] = group[group[i]]
            i = group[i]
        return i

    owner: dict[int, int] = {}
    for i, found in enumerate(reached):
        for d in found:
            j = owner.setdefault(id(d), i)
            group[find(i)] = find(j)
    members: dict[int, list[int]] = {}
    for i in range(len(jobs)):
        members.setdefault(find(i), []).append(i)
    groups = []
    for idx in members.values():
        dispatchers = {id(d): d for i in idx for d in reached[i]}
        groups.append((sum(_cost(d) for d in dispatchers.values()), idx))
    groups.sort(key=lambda g: -g[0])
    loads = [0] * n
    shares: list[list[int]] = [[] for _ in range(n)]
    for cost, idx in groups:
        k = loads.index(min(loads))
        loads[k] += cost
        shares[k].extend(idx)
    return [[jobs[i] for i in sorted(s)] for s in shares]
