"""The worker side of a sweep: one task runs a batch of runs and returns their rows.

A task (:class:`Job`) carries the diagram as data (its parsed :class:`DiagramSpec`,
text included), the sweep's keys and the runs. :func:`run_job` is a pure function of
it: each worker process (thread) builds the template diagram once and keeps it (keyed
by the job's ``token``), and per run builds only the blocks the run varies, with the
loader's own block construction (so a bad value is an error naming the key), puts them
in the diagram with :meth:`Diagram.replace`, and runs; the blocks it does not vary are
reset by the master between runs, FMU instances included (not instantiated again).
A replacement block is kept in a small cache by its parameter values, so a grid over two
blocks builds every variant of each block once.

Batched: when the job says so, the runs of the task are the members of one
:func:`~cosim.core.batch.simulate_batch` (every member bit-identical to its single run)
and the metrics are computed for all members at once from ``BatchResults.signal``; if
the batch refuses a member (it changes the structure: the message names the block), the
task runs its runs one by one instead and says why (``ChunkResult.fallback``).

A run that fails (a bad value, a nan, an unstable loop) is a row with status
``"failed"`` and its error; it does not stop the task. A Ctrl-C inside a run is not a
failure: it propagates, and the run is not recorded.
"""

from __future__ import annotations

import os
import socket
import threading
import time
from collections import OrderedDict
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from dataclasses import replace as dc_replace
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from cosim.config.loader import DiagramSpec, _make_block, apply_overrides, build_diagram
from cosim.core.block import Block
from cosim.core.diagram import Diagram, Endpoint
from cosim.errors import CosimError, InputError, SimulationError
from cosim.sweep.metrics import Signals, block_limits, compute
from cosim.sweep.spec import Key, RunSpec

#: replacement blocks kept per worker thread (by block name and parameter values)
BLOCK_CACHE = 2048


@dataclass(frozen=True)
class Job:
    """One task: runs of one sweep, everything a worker needs (picklable)."""

    token: str  # identity of the template (spec + fixed overrides) for the worker's cache
    spec: DiagramSpec  # the diagram, fixed overrides applied
    keys: tuple[Key, ...]
    bases: Mapping[str, Any]  # override target -> the value an element/factor key edits
    runs: tuple[RunSpec, ...]
    signals: Signals
    batch: bool = False
    save_dir: str | None = None  # write every run's Results here (npz)

    @cached_property
    def varied(self) -> tuple[str, ...]:
        """The blocks the keys vary (settings aside), in key order."""
        return tuple(dict.fromkeys(k.block for k in self.keys if not k.setting))


@dataclass
class Row:
    """The outcome of one run."""

    index: int
    seed: int
    values: tuple[Any, ...]
    status: str  # "ok" | "failed"
    metrics: tuple[float, ...]
    error: str = ""
    # provenance (the log, not the table): where, how and when it ran
    worker: str = ""
    mode: str = ""  # "batch" | "run"
    wall: float = 0.0
    finished: float = 0.0


@dataclass
class ChunkResult:
    rows: list[Row]
    fallback: str | None = None  # why a batched job ran per-run
    worker: str = field(default="")


def overrides_of(keys: Sequence[Key], values: Sequence[Any], bases: Mapping[str, Any]) -> dict:
    """The diagram overrides of one run: ``{"pid.kp": value, ...}`` (element and factor
    keys edit the current value of their parameter, in key order)."""
    out: dict[str, Any] = {}
    for key, v in zip(keys, values, strict=True):
        if key.index is None and not key.scale:
            out[key.target] = v
            continue
        cur = out.get(key.target, bases[key.target])
        if key.scale:
            arr = np.asarray(cur, dtype=np.float64) * v
            cur = float(arr) if arr.ndim == 0 else [float(x) for x in arr]
        else:
            cur = list(cur)
            cur[key.index] = v
        out[key.target] = cur
    return out


# --------------------------------------------------------------------------- worker state

_local = threading.local()


_names: dict[int, str] = {}


def _worker_name() -> str:
    """``host:pid`` of this process (looked up once per process: every row carries it)."""
    pid = os.getpid()
    name = _names.get(pid)
    if name is None:
        name = _names[pid] = f"{socket.gethostname()}:{pid}"
    return name


def _state() -> dict[str, Any]:
    """This thread's templates and block cache (a Dask worker may run tasks in threads)."""
    st = getattr(_local, "state", None)
    if st is None:
        st = {"templates": {}, "blocks": OrderedDict()}
        _local.state = st
    return st


def template(job: Job) -> Diagram:
    """This worker's diagram for ``job`` (built once per worker thread)."""
    templates: dict[str, Diagram] = _state()["templates"]
    d = templates.get(job.token)
    if d is None:
        if len(templates) > 4:  # another sweep's: let it go
            for old in templates.values():
                old.close()
            templates.clear()
        d = build_diagram(job.spec)
        templates[job.token] = d
    return d


def spec_of(job: Job, overrides: Mapping[str, Any]) -> DiagramSpec:
    """The diagram spec of one run. Without setting keys the varied block tables are
    edited directly: the keys were checked when the sweep was planned, and each block's
    constructor checks its values (naming the key)."""
    if any(k.setting for k in job.keys):
        return apply_overrides(job.spec, overrides)
    edits: dict[str, dict[str, Any]] = {}
    for target, value in overrides.items():
        name, _, param = target.partition(".")
        edits.setdefault(name, {})[param] = value
    blocks = tuple(
        dc_replace(b, params={**b.params, **edits[b.name]}) if b.name in edits else b
        for b in job.spec.blocks
    )
    return dc_replace(job.spec, blocks=blocks, overrides={**job.spec.overrides, **overrides})


def _block(job: Job, spec: DiagramSpec, name: str) -> Block:
    """The block ``name`` of ``spec`` (built by the loader; cached by its parameters)."""
    b = next(b for b in spec.blocks if b.name == name)
    cache: OrderedDict[Any, Block] = _state()["blocks"]
    key = (job.token, name, b.type, repr(sorted(b.params.items())))
    block = cache.get(key)
    if block is None:
        block = _make_block(b, spec)
        cache[key] = block
        if len(cache) > BLOCK_CACHE:
            cache.popitem(last=False)
    else:
        cache.move_to_end(key)
    return block


def member(job: Job, run: RunSpec) -> tuple[DiagramSpec, dict[str, Block]]:
    """The diagram spec of ``run`` and the blocks it varies (built, or from the cache)."""
    spec = spec_of(job, overrides_of(job.keys, run.values, job.bases))
    return spec, {name: _block(job, spec, name) for name in job.varied}


def _record(job: Job, diagram: Diagram) -> list[str] | None:
    if job.save_dir is None:
        return job.signals.record
    if diagram.settings.record is None:
        return None  # every output (the metrics' signals are among them)
    return list(dict.fromkeys([*diagram.settings.record, *job.signals.record]))


def _limits(diagram: Diagram, blocks: Mapping[str, Block], signals: Signals, width: int) -> Any:
    """The limits of the saturation signal in this run (a varied block's own)."""
    if signals.torque_limit is not None:
        L = np.broadcast_to(np.asarray(signals.torque_limit, dtype=np.float64), (width,))
        return -L, L
    if signals.saturation is None:
        return np.full(width, -np.inf), np.full(width, np.inf)
    end = Endpoint.parse(signals.saturation)
    block = blocks.get(end.block, diagram.blocks[end.block])
    return block_limits(block, end.port, width)


def failed_row(job: Job, run: RunSpec, error: str) -> Row:
    """The row of a run that did not finish in its worker (it crashed or hung: the
    supervised pool, :mod:`cosim.sweep.pool`, says why)."""
    return _failed(job, run, error, "run", time.perf_counter())


def _failed(job: Job, run: RunSpec, error: str, mode: str, t0: float) -> Row:
    n = len(job.signals.columns)
    return Row(run.index, run.seed, run.values, "failed", (float("nan"),) * n,
               " ".join(error.split()), _worker_name(), mode, time.perf_counter() - t0,
               time.time())  # fmt: skip


# --------------------------------------------------------------------------- per run


def _run_one(
    job: Job,
    diagram: Diagram,
    run: RunSpec,
    started: Callable[[int], None] | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> Row:
    from cosim.core.master import simulate

    if started is not None:
        started(run.index)
    t0 = time.perf_counter()
    try:
        spec, varied = member(job, run)
        for block in varied.values():
            if diagram.blocks[block.name] is not block:
                diagram.replace(block)
        diagram.settings = dc_replace(spec.settings)
        diagram.overrides = dict(spec.overrides)
        result = simulate(
            diagram, engine="compiled", record=_record(job, diagram), progress=progress
        )
    except SimulationError as exc:
        if exc.interrupted:
            raise KeyboardInterrupt from None
        return _failed(job, run, str(exc), "run", t0)
    except Exception as exc:  # a bad value, a block that raised: this run fails alone
        return _failed(job, run, _message(exc), "run", t0)
    sig = job.signals
    m = result.metadata
    h = float(m["decimation"]) * float(m["dt"])
    r, y = result[sig.reference], result[sig.actual]
    tau = None if sig.torque is None else result[sig.torque][None]
    u = limits = None
    if sig.saturation is not None:
        u = result[sig.saturation][None]
        lo, hi = _limits(diagram, varied, sig, u.shape[2])
        limits = (lo[None, :], hi[None, :])
    values = compute(r[None], y[None], h, tau, limits, u)[0]
    if job.save_dir is not None:
        result.save(Path(job.save_dir) / f"run_{run.index:06d}.npz")
    return Row(run.index, run.seed, run.values, "ok", tuple(float(v) for v in values), "",
               _worker_name(), "run", time.perf_counter() - t0, time.time())  # fmt: skip


def _message(exc: BaseException) -> str:
    text = str(exc)
    return text if isinstance(exc, CosimError) else f"{type(exc).__name__}: {text}"


# --------------------------------------------------------------------------- batched


def _run_batch(job: Job, diagram: Diagram) -> ChunkResult:
    from cosim.core.batch import simulate_batch

    t0 = time.perf_counter()
    rows: dict[int, Row] = {}
    members: list[tuple[RunSpec, dict[str, Block]]] = []
    for run in job.runs:
        try:
            members.append((run, member(job, run)[1]))
        except Exception as exc:
            rows[run.index] = _failed(job, run, _message(exc), "batch", t0)
    if members:
        try:
            batch = simulate_batch(
                diagram, [v for _, v in members], record=_record(job, diagram), parallel=False
            )
        except InputError as exc:
            per_run = [_run_one(job, diagram, run) for run, _ in members]
            rows.update({r.index: r for r in per_run})
            return ChunkResult(
                [rows[r.index] for r in job.runs], f"a batch refused a member: {exc}",
                _worker_name(),
            )  # fmt: skip
        sig = job.signals
        h = float(diagram.settings.decimation) * float(diagram.settings.dt or 0.0)
        tau = None if sig.torque is None else batch.signal(sig.torque)
        u = limits = None
        if sig.saturation is not None:
            u = batch.signal(sig.saturation)
            lims = [_limits(diagram, v, sig, u.shape[2]) for _, v in members]
            limits = (np.array([lo for lo, _ in lims]), np.array([hi for _, hi in lims]))
        values = compute(batch.signal(sig.reference), batch.signal(sig.actual), h, tau,
                         limits, u, valid=batch.complete)  # fmt: skip
        wall = (time.perf_counter() - t0) / len(job.runs)
        now = time.time()
        for b, (run, _) in enumerate(members):
            error = batch.errors[b]
            if error is not None:
                rows[run.index] = _failed(job, run, error, "batch", t0)
                rows[run.index].wall = wall
                continue
            rows[run.index] = Row(run.index, run.seed, run.values, "ok",
                                  tuple(float(v) for v in values[b]), "", _worker_name(),
                                  "batch", wall, now)  # fmt: skip
            if job.save_dir is not None:
                batch[b].save(Path(job.save_dir) / f"run_{run.index:06d}.npz")
    return ChunkResult([rows[r.index] for r in job.runs], None, _worker_name())


# --------------------------------------------------------------------------- the task


def run_job(
    job: Job,
    *,
    started: Callable[[int], None] | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> ChunkResult:
    """Run every run of ``job``; the rows come back in the job's order.

    ``started(index)`` is called as each run starts (a batch: with its first run's index)
    and ``progress(k, n)`` every few thousand ticks of a run: the supervised pool
    (:mod:`cosim.sweep.pool`) learns from them which run its worker is on, and that it
    still makes progress.
    """
    diagram = template(job)
    if job.batch:
        if started is not None and job.runs:
            started(job.runs[0].index)
        return _run_batch(job, diagram)
    rows = [_run_one(job, diagram, run, started, progress) for run in job.runs]
    return ChunkResult(rows, None, _worker_name())


def worker_init() -> None:
    """A pool worker ignores Ctrl-C: the sweep's process stops it (and records nothing of
    a run it did not finish)."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
