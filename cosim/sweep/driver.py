"""A sweep from start to finish: plan the runs, choose batched or per-run, farm out tasks,
write the table as results arrive, stop cleanly on Ctrl-C, resume.

:func:`prepare` reads the diagram, checks every key against it (an unknown block or
parameter, an element out of range: one line naming the option and the key), plans the
runs (values and seeds: :mod:`cosim.sweep.spec`) and decides how they run:

* **batched** (``batch="auto"``) when every varied key is a parameter of a kernel block
  and every block of the diagram is a kernel block: B runs per
  :func:`~cosim.core.batch.simulate_batch` call, recording only the signals the metrics
  read; B is chosen so that a task's recordings take at most :data:`BATCH_MEMORY` bytes.
  A probe batch of the first and last run is run first (it compiles the diagram's loop
  once, in this process, into the shared loop cache); if it refuses a member (the
  variant changes the structure, e.g. the order of a transfer function) the sweep runs
  per-run and says so.
* **per-run** otherwise, saying which key or block is the reason (``batch="off"`` forces
  it): each run builds the varied blocks, replaces them in the worker's diagram and runs
  the compiled loop (compiled once per worker, from the shared cache).

:func:`run_sweep` submits the tasks (a few per worker at a time), appends each task's
rows to the table when its result arrives, and at the end writes the table in index
order (:mod:`cosim.sweep.table`). Ctrl-C (SIGINT) stops it between tasks: the tasks in
flight are cancelled (their runs are not recorded), the table keeps every finished run,
and :class:`SweepInterrupted` says how many; ``resume=True`` then runs only what is
missing.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import hashlib
import json
import math
import signal
import threading
import time
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from cosim.config.loader import (
    _SIM_KEYS,
    DiagramSpec,
    apply_overrides,
    build_diagram,
    parse_diagram,
)
from cosim.core.block import KernelBlock
from cosim.errors import ConfigError, SimulationError, did_you_mean
from cosim.sweep import table as tbl
from cosim.sweep.metrics import Signals, find_signals, metric_index
from cosim.sweep.runner import ChunkResult, Job, Row, member, overrides_of, run_job
from cosim.sweep.spec import Key, RunSpec, SpecError, Sweep

#: bytes of recordings one batched task may hold
BATCH_MEMORY = 256e6
#: at most this many members per batched task, runs per per-run task
MAX_BATCH, MAX_CHUNK = 512, 32
#: seconds a cluster may have no worker before the sweep gives up (run_sweep's worker_wait)
WORKER_WAIT = 30.0


class _NoWorkersError(Exception):
    """Every worker of a cluster engine is gone (turned into a SimulationError)."""


class SweepInterrupted(SimulationError):  # noqa: N818 (it is not an error of the user's)
    """Ctrl-C stopped the sweep; the table keeps every finished run."""

    def __init__(self, message: str):
        super().__init__(message, interrupted=True)


@dataclass
class Prepared:
    """A planned sweep, ready to run."""

    spec: DiagramSpec
    sweep: Sweep
    runs: list[RunSpec]
    bases: dict[str, Any]
    signals: Signals
    batch: bool
    mode: str  # the one line that says batched or per-run, and why
    token: str

    @property
    def definition(self) -> dict[str, Any]:
        """What the sweep is, as ``sweep.json`` says (``--resume`` compares it)."""
        return _definition(self)

    @property
    def keys(self) -> tuple[Key, ...]:
        return self.sweep.keys

    @property
    def columns(self) -> list[str]:
        return tbl.header([k.text for k in self.keys], self.signals.columns)


# --------------------------------------------------------------------------- planning


def load_spec(path: str | Path, fixed: Mapping[str, Any] | None = None) -> DiagramSpec:
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError("no such diagram file", file=p) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"cannot read: {exc}", file=p) from None
    spec = parse_diagram(text, file=p, base_dir=p.resolve().parent)
    return apply_overrides(spec, dict(fixed or {}))


#: the settings a sweep may vary (the unit timeout is the supervisor's, not a run's)
_SWEPT_SETTINGS = tuple(k for k in _SIM_KEYS if k != "unit_timeout")


def _option(key: Key, sweep: Sweep) -> str:
    return "--grid" if any(a.key is key for a in sweep.axes) else "--random"


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _resolve(spec: DiagramSpec, sweep: Sweep, widths: Mapping[str, int]) -> tuple[dict, dict]:
    """Check every key against the diagram; the base values element/factor keys edit
    (by target) and the file values relative draws scale (by key text)."""
    from cosim.blocks.registry import REQUIRED, block_type, parameters_of_type

    blocks = {b.name: b for b in spec.blocks}
    bases: dict[str, Any] = {}
    draw_bases: dict[str, Any] = {}
    relative = {d.key.text for d in sweep.draws if d.kind == "relative"}
    for key in sweep.keys:
        opt = f"{_option(key, sweep)} {key.text}"
        if key.setting:
            if key.param == "unit_timeout":  # the supervisor's, one for the whole sweep
                raise SpecError(f"{opt}: the unit timeout bounds every run of the sweep; give "
                                "it once (--unit-timeout, or simulation.unit_timeout in the "
                                "file)")  # fmt: skip
            if key.param not in _SWEPT_SETTINGS:
                raise SpecError(f"{opt}: unknown setting"
                                f"{did_you_mean(key.param, _SWEPT_SETTINGS)}; "
                                f"settings: {', '.join(_SWEPT_SETTINGS)}")  # fmt: skip
            value = getattr(spec.settings, key.param)
        else:
            if key.block not in blocks:
                raise SpecError(f"{opt}: unknown block '{key.block}'"
                                f"{did_you_mean(key.block, blocks)}; blocks: "
                                f"{', '.join(blocks)}")  # fmt: skip
            b = blocks[key.block]
            valid = parameters_of_type(block_type(b.type))
            if key.param not in valid:
                raise SpecError(f"{opt}: {b.type} block '{b.name}' has no parameter "
                                f"'{key.param}'{did_you_mean(key.param, valid)}")  # fmt: skip
            value = b.params.get(key.param, valid[key.param])
            if value is REQUIRED:
                value = None
        needs_base = key.index is not None or key.scale or key.text in relative
        if not needs_base:
            continue
        if value is None:
            raise SpecError(f"{opt}: the diagram gives no value to edit (set it in the file "
                            "or with --set)")  # fmt: skip
        if key.index is not None:
            if _is_number(value):
                value = [value] * widths.get(key.block, 1)
            if not isinstance(value, list) or not all(_is_number(v) for v in value):
                raise SpecError(f"{opt}: the value {value!r} is not a number or a list of numbers")
            if key.index >= len(value):
                s = "s" if len(value) != 1 else ""
                raise SpecError(f"{opt}: index {key.index} out of range (the value has "
                                f"{len(value)} element{s})")  # fmt: skip
            bases.setdefault(key.target, value)
            draw_bases[key.text] = value[key.index]
        else:
            ok = _is_number(value) or (
                isinstance(value, list) and value and all(_is_number(v) for v in value)
            )
            if not ok:
                raise SpecError(f"{opt}: the value {value!r} is not a number or a list of numbers")
            if key.scale:
                bases.setdefault(key.target, value)
            draw_bases[key.text] = value
    return bases, draw_bases


def _widths(diagram: Any) -> dict[str, int]:
    out = {}
    for name, block in diagram.blocks.items():
        ports = list(block.in_ports.values()) or list(block.out_ports.values())
        if ports and ports[0].width is not None:
            out[name] = int(ports[0].width)
    return out


def _token(spec: DiagramSpec) -> str:
    text = json.dumps([spec.file, str(spec.base_dir), spec.text,
                       sorted((k, repr(v)) for k, v in spec.overrides.items())])  # fmt: skip
    return hashlib.sha256(text.encode()).hexdigest()[:20]


def _batch_mode(batch: str, spec: DiagramSpec, diagram: Any, sweep: Sweep) -> tuple[bool, str]:
    if batch == "off":
        return False, "per-run (--batch off)"
    settings = [k.text for k in sweep.keys if k.setting]
    if settings:
        return False, (f"per-run: {settings[0]} is a run setting (the members of a batch "
                       "share the settings)")  # fmt: skip
    python = [(n, type(b).__name__) for n, b in diagram.blocks.items()
              if not isinstance(b, KernelBlock)]  # fmt: skip
    if python:
        n, t = python[0]
        return False, (f"per-run: block '{n}' ({t}) has no kernels (a batch runs kernel "
                       "blocks only)")  # fmt: skip
    return True, "batched: every varied key is a parameter of a kernel block"


def prepare(
    diagram: str | Path | DiagramSpec,
    sweep: Sweep,
    *,
    fixed: Mapping[str, Any] | None = None,
    reference: str | None = None,
    actual: str | None = None,
    torque: str | None = None,
    torque_limit: Sequence[float] | None = None,
    batch: str = "auto",
    probe: bool = True,
) -> Prepared:
    """Read and check everything, plan the runs, decide batched or per-run.

    ``probe`` runs the probe batch (and compiles the loops) in this process.
    """
    from cosim.core.master import check

    if batch not in ("auto", "off"):
        raise SpecError(f"--batch must be 'auto' or 'off', got {batch!r}")
    spec = diagram if isinstance(diagram, DiagramSpec) else load_spec(diagram, fixed)
    template = build_diagram(spec)
    check(template)  # wiring, settings, memory of one run: before anything runs
    signals = find_signals(template, reference, actual, torque, torque_limit)
    r = template[signals.reference.split(".")[0]].port(signals.reference.split(".")[1])
    y = template[signals.actual.split(".")[0]].port(signals.actual.split(".")[1])
    if r.width != y.width:
        raise ConfigError(f"the reference {signals.reference} has width {r.width} but the "
                          f"actual {signals.actual} has {y.width}", file=spec.file)  # fmt: skip
    bases, draw_bases = _resolve(spec, sweep, _widths(template))
    runs = sweep.runs(draw_bases)
    first = overrides_of(sweep.keys, runs[0].values, bases)
    try:
        apply_overrides(spec, first)  # unknown keys and settings fail here, for every run
    except ConfigError as exc:
        raise SpecError(f"run 0 ({_describe(sweep.keys, runs[0].values)}): {exc}") from None
    use_batch, mode = _batch_mode(batch, spec, template, sweep)
    token = _token(spec)
    prepared = Prepared(spec, sweep, runs, bases, signals, use_batch, mode, token)
    if probe:
        _probe(prepared, template)
    template.close()
    return prepared


def _describe(keys: Sequence[Key], values: Sequence[Any]) -> str:
    return ", ".join(f"{k.text}={json.dumps(v)}" for k, v in zip(keys, values, strict=True))


def _probe(p: Prepared, template: Any) -> None:
    """Compile what the workers will load from the cache, in this process: the batch
    function (a probe batch of the first and last run), or the compiled loop."""
    from cosim.core.batch import simulate_batch
    from cosim.core.master import simulate
    from cosim.errors import InputError

    job = Job(p.token, p.spec, p.keys, p.bases, (), p.signals, p.batch)
    if p.batch:
        members = []
        for run in (p.runs[0], p.runs[-1]):
            try:
                members.append(member(job, run)[1])
            except Exception:
                continue
        if members:
            try:
                simulate_batch(template, members, record=p.signals.record, parallel=False)
            except InputError as exc:
                p.batch = False
                p.mode = f"per-run: a batch refuses the variants ({exc})"
    if not p.batch:
        with contextlib.suppress(SimulationError):  # the template may fail; its runs say so
            simulate(template, engine="compiled", record=p.signals.record)


def _definition(p: Prepared) -> dict[str, Any]:
    import cosim

    return {
        "format": "cosim-sweep",
        "version": 1,
        "diagram": p.spec.file,
        "diagram_sha256": hashlib.sha256((p.spec.text or "").encode()).hexdigest(),
        "fixed_overrides": {k: p.spec.overrides[k] for k in sorted(p.spec.overrides)},
        "grid": [f"{a.key.text}={a.spec}" for a in p.sweep.axes],
        "random": [f"{d.key.text}={d.spec}" for d in p.sweep.draws],
        "samples": p.sweep.samples,
        "seed": p.sweep.seed,
        "runs": len(p.runs),
        "signals": {
            "reference": p.signals.reference,
            "actual": p.signals.actual,
            "torque": p.signals.torque,
            "torque_limit": list(p.signals.torque_limit or []) or None,
            "saturation": p.signals.saturation,
        },
        "columns": p.columns,
        "cosim_version": cosim.__version__,
    }


# --------------------------------------------------------------------------- running


@dataclass
class SweepResult:
    """What :func:`run_sweep` did."""

    prepared: Prepared
    rows: list[Row]  # every run, in index order
    table: Path | None
    parquet: Path | None
    executed: int  # runs executed by this call (not kept from a resumed table)
    fallbacks: list[str]
    engine: str
    wall: float

    @property
    def failed(self) -> list[Row]:
        return [r for r in self.rows if r.status != "ok"]

    def best(self, metric: str) -> Row | None:
        """The ok run with the smallest ``metric`` (nan excluded; ties: lowest index)."""
        i = metric_index("--best", metric, self.prepared.signals.columns)
        ok = [r for r in self.rows if r.status == "ok" and not math.isnan(r.metrics[i])]
        return min(ok, key=lambda r: (r.metrics[i], r.index)) if ok else None

    def metric(self, name: str) -> np.ndarray:
        """Column ``name`` of every run (nan for a failed one), in index order."""
        i = self.prepared.signals.columns.index(name)
        return np.array([r.metrics[i] if r.status == "ok" else np.nan for r in self.rows])


def chunk_size(p: Prepared, todo: int, workers: int) -> int:
    """Runs per task: batched, as many as fit :data:`BATCH_MEMORY` and leave every
    worker at least two tasks; per-run, about four tasks per worker, at most
    :data:`MAX_CHUNK` runs."""
    if p.batch:
        s = p.spec.settings
        n = round(((s.t_end or 0.0) - s.t0) / (s.dt or 1.0))
        rows = n // max(s.decimation, 1) + 1
        per = rows * 8 * 24  # generously: the signals the metrics read, every buffer
        fit = max(1, int(BATCH_MEMORY // per))
        return max(1, min(MAX_BATCH, fit, math.ceil(todo / (2 * workers))))
    return max(1, min(MAX_CHUNK, math.ceil(todo / (4 * workers))))


def _resume_rows(p: Prepared, directory: Path) -> list[Row]:
    """The finished rows of an earlier run of the same sweep."""
    path = directory / tbl.DEFINITION
    try:
        old = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(
            f"--resume: no sweep to resume in {directory} (no {tbl.DEFINITION})"
        ) from None
    except (OSError, json.JSONDecodeError) as exc:
        raise ConfigError(f"--resume: cannot read {path}: {exc}") from None
    for k, v in p.definition.items():
        if k != "cosim_version" and old.get(k) != v:
            raise ConfigError(f"--resume: the sweep in {directory} is another one ({k}: "
                              f"{json.dumps(old.get(k))} there, {json.dumps(v)} now); "
                              "use another --out")  # fmt: skip
    t = tbl.read_table(directory / tbl.TABLE)
    if t.columns != p.columns:
        raise ConfigError(f"--resume: {directory / tbl.TABLE} has other columns")
    n_keys, n_metrics = len(p.keys), len(p.signals.columns)
    kept: dict[int, Row] = {}
    for cells in t.rows:
        index, seed = int(cells[0]), int(cells[1])
        values = tuple(tbl.decode(c) for c in cells[2 : 2 + n_keys])
        status = cells[2 + n_keys]
        if not 0 <= index < len(p.runs):
            continue
        run = p.runs[index]
        if run.seed != seed or json.dumps(list(run.values)) != json.dumps(list(values)):
            raise ConfigError(f"--resume: row {index} of {directory / tbl.TABLE} is not the "
                              "planned run (other values or seed); use another --out")  # fmt: skip
        metrics = tuple(float(tbl.decode(c)) for c in cells[3 + n_keys : 3 + n_keys + n_metrics])
        kept[index] = Row(index, seed, run.values, status, metrics, cells[-1])
    return [kept[i] for i in sorted(kept)]


def run_sweep(
    p: Prepared,
    engine: Any = None,
    *,
    out: str | Path | None = None,
    resume: bool = False,
    overwrite: bool = True,
    chunk: int | None = None,
    save_results: bool = False,
    progress: Callable[[int, int], None] | None = None,
    on_result: Callable[[ChunkResult], None] | None = None,
    note: Callable[[str], None] | None = None,
    worker_wait: float = WORKER_WAIT,
) -> SweepResult:
    """Run the planned sweep on ``engine`` (default :class:`~cosim.sweep.engines.Serial`).

    Parameters
    ----------
    out
        Directory of the table (``sweep.csv``, ``sweep.json``, ``sweep_log.csv``); None:
        no files.
    resume
        Keep the finished runs of the table in ``out`` and run the rest.
    overwrite
        Without ``resume``, replace an existing table (False: refuse).
    chunk
        Runs per task (default :func:`chunk_size`).
    save_results
        Also write every run's Results to ``out/runs/run_NNNNNN.npz``.
    progress, on_result, note
        ``progress(done, total)`` after each task; ``on_result(chunk_result)`` with each
        task's result; ``note(line)`` for what the user should read (fallbacks).
    worker_wait
        Seconds a cluster engine may have no worker at all before the sweep stops (a
        Dask cluster whose every worker is gone would otherwise wait for ever).

    Raises
    ------
    SweepInterrupted
        Ctrl-C (SIGINT in the main thread) stopped the sweep between tasks.
    """
    from cosim.sweep.engines import Serial

    engine = engine if engine is not None else Serial()
    t_start = time.perf_counter()
    directory = None if out is None else Path(out)
    writer = None
    kept: list[Row] = []
    if directory is not None:
        if resume:
            kept = _resume_rows(p, directory)
        else:
            table = directory / tbl.TABLE
            if table.exists() and not overwrite:
                raise ConfigError(f"{table} exists (an earlier sweep): --resume continues it, "
                                  "--overwrite starts again")  # fmt: skip
        directory.mkdir(parents=True, exist_ok=True)
        if not resume:
            (directory / tbl.LOG).unlink(missing_ok=True)
        (directory / tbl.DEFINITION).write_text(json.dumps(p.definition, indent=2) + "\n")
        writer = tbl.TableWriter(directory, p.columns)
        writer.start(kept)
    save_dir = None
    if save_results:
        if directory is None:
            raise ConfigError("save_results needs an output directory")
        (directory / "runs").mkdir(exist_ok=True)
        save_dir = str(directory / "runs")
    done_index = {r.index for r in kept}
    todo = [r for r in p.runs if r.index not in done_index]
    workers = max(1, int(getattr(engine, "workers", 1)))
    size = chunk or chunk_size(p, len(todo), workers)
    jobs = deque(
        Job(p.token, p.spec, p.keys, p.bases, tuple(todo[i : i + size]), p.signals, p.batch,
            save_dir)
        for i in range(0, len(todo), size)
    )  # fmt: skip
    rows: dict[int, Row] = {r.index: r for r in kept}
    total = len(p.runs)
    fallbacks: list[str] = []
    stop = threading.Event()
    previous = None
    if threading.current_thread() is threading.main_thread():

        def on_sigint(signum: int, frame: Any) -> None:
            stop.set()
            signal.signal(signal.SIGINT, previous or signal.default_int_handler)

        previous = signal.signal(signal.SIGINT, on_sigint)
    window = 1 if isinstance(engine, Serial) else 2 * workers
    pending: dict[cf.Future, Job] = {}
    executed = 0
    maintain = getattr(engine, "maintain", None)  # the local pool replaces dead workers
    alive = getattr(engine, "alive_workers", None)  # a cluster: are there workers at all?
    looked = last_worker = time.monotonic()
    try:
        while (jobs or pending) and not stop.is_set():
            if maintain is not None:
                maintain()
            while jobs and len(pending) < window and not stop.is_set():
                job = jobs.popleft()
                pending[engine.submit(run_job, job)] = job
            if stop.is_set():
                break
            finished, _ = cf.wait(pending, timeout=0.25, return_when=cf.FIRST_COMPLETED)
            if not finished and alive is not None:
                now = time.monotonic()
                if now - looked >= 1.0:
                    looked = now
                    if alive() > 0:
                        last_worker = now
                    elif now - last_worker > worker_wait:
                        raise _NoWorkersError(
                            f"every worker of the {getattr(engine, 'name', 'cluster')} is "
                            f"gone (none for {worker_wait:g} s): {len(rows):,} of {total:,} "
                            "runs done"
                        )
            for fut in finished:
                job = pending.pop(fut)
                try:
                    result: ChunkResult = fut.result()
                except cf.CancelledError:
                    jobs.appendleft(job)
                    continue
                except Exception as exc:  # the task itself failed (a worker killed 3 times, ...)
                    msg = f"the task failed: {type(exc).__name__}: {' '.join(str(exc).split())}"
                    result = ChunkResult([Row(r.index, r.seed, r.values, "failed",
                                              (math.nan,) * len(p.signals.columns), msg)
                                          for r in job.runs])  # fmt: skip
                if result.fallback is not None and result.fallback not in fallbacks:
                    fallbacks.append(result.fallback)
                    if note is not None:
                        note(f"per-run for a task: {result.fallback}")
                if writer is not None:
                    writer.append(result.rows)
                for r in result.rows:
                    rows[r.index] = r
                executed += len(result.rows)
                if on_result is not None:
                    on_result(result)
                if progress is not None:
                    progress(len(rows), total)
    except _NoWorkersError as exc:
        engine.kill()
        ordered = [rows[i] for i in sorted(rows)]
        where = ""
        if writer is not None:
            writer.finish(ordered)
            where = f"; the table in {writer.path} keeps them, --resume continues it"
        raise SimulationError(f"{exc}{where}") from None
    except BaseException:
        engine.kill()
        raise
    finally:
        if previous is not None:
            signal.signal(signal.SIGINT, previous)
    ordered = [rows[i] for i in sorted(rows)]
    if stop.is_set():
        engine.kill()
        if writer is not None:
            writer.finish(ordered)
        where = f" in {writer.path}" if writer is not None else ""
        resume_hint = "; --resume continues it" if writer is not None else ""
        raise SweepInterrupted(
            f"sweep interrupted (Ctrl-C) after {len(ordered):,} of {total:,} runs; the table"
            f"{where} keeps them{resume_hint}"
        )
    table_path = parquet = None
    if writer is not None:
        table_path = writer.finish(ordered)
        parquet = tbl.write_parquet(directory, p.columns, ordered, [k.text for k in p.keys])
    return SweepResult(p, ordered, table_path, parquet, executed, fallbacks,
                       getattr(engine, "name", type(engine).__name__),
                       time.perf_counter() - t_start)  # fmt: skip
