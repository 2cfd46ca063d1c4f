"""The fixed-step co-simulation master.

Time is an integer tick ``k``; ``t_k = t0 + k*dt`` (never accumulated). A block with
``rate = r`` is *due* at the ticks ``k % r == 0``; in between it holds its outputs.
For ``k = 0, 1, ..., n`` with ``n = (t_end - t0) / dt``::

    for every step of the plan (output groups in dependency order):
        node:  if its block is due: compute the group's outputs y_k
        loop:  solve the algebraic loop: Newton on its torn inputs, evaluating its nodes
    stop with SimulationError if any output is nan or inf (and watch for growth)
    record the chosen signals if k % decimation == 0
    if k == n: stop                              # the last tick has outputs, no step
    under "jacobi": the inputs take y_k          # (they held y_{k-1} until now)
    the slopes of extrapolated inputs: exact derivative of the source, or the difference
        of the input's last two values at its block's steps
    for every block with state:
        if due: advance over [t_k, t_k + rate*dt] with u_k = y_k (held or extrapolated)

Under ``"gauss-seidel"`` (the default) an input reads its source's value of the same tick:
a chain of feedthrough outputs settles within one tick (the output groups are sorted so;
a block's state-only outputs come before its inputs are known), and ``advance`` sees
``u_k = y_k``. Under ``"jacobi"`` the outputs of tick ``k`` are computed from the inputs
set at the previous communication point, ``y_k = g(x_k, y_{k-1})`` (zero before tick 0),
and then every input is set to ``y_k`` before all blocks step — the parallel scheme of FMI
masters: a feedthrough link lags one tick (a chain of ``m`` feedthrough blocks lags ``m``
ticks, and there are no algebraic loops), while a block without feedthrough steps with its
inputs of the same tick, as under gauss-seidel. A recorded input is the value set for the
step (``u_k = y_k`` of its source).

**Input derivatives belong to the master** (``extrapolation = "hold" | "linear"``, per
block overridable): a block that reads input slopes (``uses_input_derivatives``) gets,
before each of its steps, the exact derivative of the source where the source writes one
(Ramp, Sine, the planner; ``derivative=True`` outputs) and runs at a rate that divides
the block's, else ``(u_k - u_prev) / h`` from the input's last two values at the block's
steps (zero at the first step). Coupling through held inputs is first order in ``dt``,
through extrapolated inputs second order.

**Algebraic loops** (``algebraic_loops = "solve"``) are cut at input ports at build time
and solved every tick by Newton's method with a forward-difference Jacobian (a fixed-point
step where it is singular) to ``loop_tolerance`` (``|r_i| <= tol (1 + |v_i|)``), at most
``loop_max_iterations`` iterations; a tick that does not converge stops the run.

Two engines run the one generated loop (:mod:`cosim.core.loopgen`) and give bit-identical
results: ``"interpreted"`` runs it in CPython, calling every kernel's compiled entry
point; ``"compiled"`` runs it as one numba loop, which calls any block without kernels (a
user's Python block, an FMU) by yielding to the master. ``engine="auto"`` compiles when
the run is long enough to repay the compilation, or its loop is already cached
(:func:`compile_pays`).

A :class:`Run` is one run that can be stepped (``run.step(n)``), checkpointed
(``run.save_state()``), rolled back (``run.restore(snapshot)``: a restored run replays
bit for bit) and forked (``run.fork()``; ``Batch.from_run(run, variants)``: B members
from its present, :mod:`cosim.core.batch`). Everything a run changes lives in its
:class:`~cosim.core.context.Context`, so runs of one diagram can be alive at once and
stepped interleaved, each equal to itself alone. Observers
(:mod:`cosim.core.observe`) are called once per chunk of ticks with a read-only view of
the new records. :func:`simulate` is a Run from start to finish.

A block that raises (in ``initialize``, ``outputs``, ``advance`` or ``terminate``), a
kernel block whose kernel reports a failure (``reports_failures``: an FMU's C call that
returned an error), produces nan/inf, a loop that does not converge, or a Ctrl-C stops the
run at that tick:
the :class:`~cosim.errors.SimulationError` names the block, port (or loop), tick and time
and carries the results recorded so far (marked incomplete). Every block is terminated,
also after a failure. A block that ran before is ``reset()`` before it is initialised
again. Before a run starts, the size of its recording is checked against
``memory_limit``; a run whose signals pass ``growth_limit`` is reported once in its
results' warnings.

:func:`check` validates everything :func:`simulate` would (settings, wiring, recorded
signals, memory) without running.
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from types import TracebackType
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from cosim.core import _tick
from cosim.core.block import (
    EXTRAPOLATIONS,
    Block,
    BlockFailure,
    KernelBlock,
    Port,
    StopRequest,
    entry_point,
)
from cosim.core.context import Context
from cosim.core.diagram import LOOP_MODES, SCHEMES, Diagram, Endpoint, Plan
from cosim.core.loopgen import (
    S_DETAIL,
    S_NODE,
    S_PHASE,
    S_RECORDS,
    S_STATUS,
    S_TICK,
    STATUS_BLOCK,
    STATUS_LOOP,
    STATUS_NON_FINITE,
    LoopCode,
)
from cosim.core.observe import Chunk, Pacer, ProgressCallback
from cosim.core.results import Results
from cosim.errors import ConfigError, CosimError, DiagramError, InputError, SimulationError

Array = NDArray[np.float64]
Engine = Literal["auto", "interpreted", "compiled"]
Progress = Callable[[int, int], None]

#: ticks between progress reports (and chances for Ctrl-C in the compiled engine)
CHUNK = 4096
#: auto engine, measured on 2 slow cores (benchmarks/engine.py): the interpreted engine
#: costs about this per block and tick ...
INTERPRETED_SECONDS_PER_BLOCK_TICK = 1e-6
#: ... and compiling a loop of B blocks about 1.5 s + 0.003 s * B² (it grows with B)
COMPILE_SECONDS = (1.5, 0.003)
#: a loop compiled before loads in ~0.1 s: worth it above this many block-ticks
CACHED_WORK = 20_000
#: realtime pacing: the wall time between two checks of the clock
PACE = 1e-3


def compile_pays(blocks: int, ticks: int, cached: bool) -> bool:
    """The auto engine's rule: compile when the interpreted run would take at least twice
    as long as compiling (or the loop is cached and the run is not tiny)."""
    work = blocks * ticks
    if cached:
        return work >= CACHED_WORK
    base, per_square = COMPILE_SECONDS
    return work * INTERPRETED_SECONDS_PER_BLOCK_TICK >= 2.0 * (base + per_square * blocks**2)


@dataclass
class RunSpec:
    """The validated settings of one run."""

    t0: float
    dt: float
    n: int  # ticks: k = 0 .. n
    scheme: str
    decimation: int
    record: list[str] | None
    extrapolation: str = "hold"
    algebraic_loops: str = "error"
    loop_tolerance: float = 1e-12
    loop_max_iterations: int = 50
    growth_limit: float = 1e12
    memory_limit: float | None = None
    realtime: float | None = None


def check(
    diagram: Diagram,
    t_end: float | None = None,
    dt: float | None = None,
    scheme: str | None = None,
    *,
    t0: float | None = None,
    record: list[str] | None = None,
    decimation: int | None = None,
    extrapolation: str | None = None,
    algebraic_loops: str | None = None,
) -> RunSpec:
    """Validate what :func:`simulate` would run, without running; returns the run settings.

    Raises the same DiagramError / InputError / ConfigError as :func:`simulate` would
    before its first tick (memory included).
    """
    spec = _spec(
        diagram,
        t_end,
        dt,
        scheme,
        t0=t0,
        record=record,
        decimation=decimation,
        extrapolation=extrapolation,
        algebraic_loops=algebraic_loops,
    )
    plan = diagram.build(spec.scheme, spec.algebraic_loops)
    recording = _recording(diagram, plan, spec.record)
    _check_memory(diagram, spec, recording)
    _check_blocks(plan, spec, diagram.file)
    return spec


def simulate(
    diagram: Diagram,
    t_end: float | None = None,
    dt: float | None = None,
    scheme: str | None = None,
    *,
    t0: float | None = None,
    record: list[str] | None = None,
    decimation: int | None = None,
    engine: Engine = "auto",
    extrapolation: str | None = None,
    algebraic_loops: str | None = None,
    realtime: float | None = None,
    progress: Progress | None = None,
    observers: Sequence[Any] = (),
    chunk_seconds: float | None = None,
) -> Results:
    """Run ``diagram`` from ``t0`` to ``t_end`` with base step ``dt``.

    Parameters
    ----------
    diagram
        The diagram; arguments left ``None`` come from its settings (its file). It is
        opened if it is not (its blocks' ``open()``) and stays open for further runs
        until it is closed (``with`` block, ``diagram.close()``, or at exit).
    t_end, dt, t0
        Final time, base step and initial time [s]; ``t_end - t0`` must be a whole number
        of steps.
    scheme
        ``"gauss-seidel"`` or ``"jacobi"`` (see the module docstring).
    record
        Ports to record (``"block.port"``; inputs allowed; ``"block.port[i]"`` records the
        whole port); default every output of every block and the inputs of sinks that
        record (``records_inputs``, e.g. Recorder).
    decimation
        Record every ``decimation``-th tick (ticks ``k % decimation == 0``).
    engine
        ``"auto"``, ``"interpreted"`` or ``"compiled"``.
    extrapolation
        ``"hold"`` or ``"linear"``: the default for blocks that use input derivatives.
    algebraic_loops
        ``"error"`` or ``"solve"``.
    realtime
        Pace the run to the wall clock, ``realtime`` simulated seconds per second (1.0:
        real time); overruns are reported in ``result.metadata["realtime"]``.
    progress
        Called as ``progress(k, n)`` every few thousand ticks.
    observers
        Observers of the run (:mod:`cosim.core.observe`): ``on_start``, ``on_chunk`` once
        per chunk of ticks with a read-only view of the new records, ``on_failure``,
        ``on_end``.
    chunk_seconds
        At most this much wall time between two chunks (a live view: 0.05).

    Returns
    -------
    Results
        Time-major records: ``result.time`` (N,), ``result["block.port"]`` (N, width).

    Raises
    ------
    DiagramError, InputError, ConfigError
        Invalid diagram or settings (before anything runs).
    SimulationError
        The run stopped early; ``exc.result`` holds what was recorded.
    """
    run = Run(
        diagram,
        t_end,
        dt,
        scheme,
        t0=t0,
        record=record,
        decimation=decimation,
        engine=engine,
        extrapolation=extrapolation,
        algebraic_loops=algebraic_loops,
        realtime=realtime,
        progress=progress,
        observers=observers,
        chunk_seconds=chunk_seconds,
    )
    with run:
        run.step()
    return run.results()


# ---------------------------------------------------------------------------- settings


def _spec(
    diagram: Diagram,
    t_end: float | None,
    dt: float | None,
    scheme: str | None,
    *,
    t0: float | None = None,
    record: list[str] | None = None,
    decimation: int | None = None,
    extrapolation: str | None = None,
    algebraic_loops: str | None = None,
    realtime: float | None = None,
) -> RunSpec:
    s = diagram.settings
    where = f"{diagram.file}: " if diagram.file else ""
    t_end = s.t_end if t_end is None else t_end
    dt = s.dt if dt is None else dt
    t0 = s.t0 if t0 is None else t0
    scheme = s.scheme if scheme is None else scheme
    decimation = s.decimation if decimation is None else decimation
    record = s.record if record is None else record
    extrapolation = s.extrapolation if extrapolation is None else extrapolation
    algebraic_loops = s.algebraic_loops if algebraic_loops is None else algebraic_loops
    if dt is None:
        raise InputError(f"{where}dt is not set (neither in the diagram nor as an argument)")
    if t_end is None:
        raise InputError(f"{where}t_end is not set (neither in the diagram nor as an argument)")
    for name, value in (("dt", dt), ("t_end", t_end), ("t0", t0)):
        if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
            raise InputError(f"{where}{name} must be a number, got {value!r}")
        if not math.isfinite(value):
            raise InputError(f"{where}{name} must be finite, got {value!r}")
    dt, t_end, t0 = float(dt), float(t_end), float(t0)
    if dt <= 0:
        raise InputError(f"{where}dt must be > 0, got {dt!r}")
    if t_end < 0:
        raise InputError(f"{where}t_end must be >= 0, got {t_end!r}")
    if t_end < t0:
        raise InputError(f"{where}t_end ({t_end!r}) must be >= t0 ({t0!r})")
    steps = (t_end - t0) / dt
    if not math.isfinite(steps) or steps > 2**62:
        raise InputError(f"{where}(t_end - t0) / dt = {steps:g} ticks is too many to count")
    n = round(steps)
    if abs(steps - n) > 1e-9 * max(1.0, abs(steps)):
        raise InputError(
            f"{where}t_end - t0 = {t_end - t0!r} is not a whole number of steps dt = {dt!r}"
        )
    if scheme not in SCHEMES:
        raise InputError(f"{where}scheme must be one of {', '.join(SCHEMES)}, got {scheme!r}")
    if isinstance(decimation, bool) or not isinstance(decimation, (int, np.integer)):
        raise InputError(f"{where}decimation must be an integer >= 1, got {decimation!r}")
    if decimation < 1:
        raise InputError(f"{where}decimation must be an integer >= 1, got {decimation!r}")
    if decimation > max(n, 1):  # checked here: a huge one overflowed the loop after the run
        raise InputError(
            f"{where}decimation must be at most the number of ticks {max(n, 1)}, got {decimation}"
        )
    if extrapolation not in EXTRAPOLATIONS:
        raise InputError(
            f"{where}extrapolation must be one of {', '.join(EXTRAPOLATIONS)}, "
            f"got {extrapolation!r}"
        )
    if algebraic_loops not in LOOP_MODES:
        raise InputError(
            f"{where}algebraic_loops must be one of {', '.join(LOOP_MODES)}, "
            f"got {algebraic_loops!r}"
        )
    for name, value in (
        ("loop_tolerance", s.loop_tolerance),
        ("growth_limit", s.growth_limit),
        ("memory_limit", s.memory_limit),
    ):
        if name == "memory_limit" and value is None:
            continue
        if (
            isinstance(value, bool)
            or not isinstance(value, (int, float, np.integer, np.floating))
            or not math.isfinite(value)
            or value <= 0
        ):
            raise InputError(f"{where}{name} must be a finite number > 0, got {value!r}")
    iterations = s.loop_max_iterations
    if (
        isinstance(iterations, bool)
        or not isinstance(iterations, (int, np.integer))
        or not 1 <= iterations < 1 << 31
    ):
        raise InputError(
            f"{where}loop_max_iterations must be an integer in 1 .. {(1 << 31) - 1}, "
            f"got {iterations!r}"
        )
    if realtime is not None and (
        isinstance(realtime, bool)
        or not isinstance(realtime, (int, float))
        or not math.isfinite(realtime)
        or realtime <= 0
    ):
        raise InputError(f"realtime must be a factor > 0, got {realtime!r}")
    return RunSpec(
        t0,
        dt,
        int(n),
        scheme,
        int(decimation),
        record,
        extrapolation,
        algebraic_loops,
        float(s.loop_tolerance),
        int(s.loop_max_iterations),
        float(s.growth_limit),
        s.memory_limit,
        None if realtime is None else float(realtime),
    )


@dataclass
class Recording:
    """What a run records: signal names with their record columns, and units."""

    names: list[tuple[str, int, int]]  # (name, first record column, width)
    cols: NDArray[np.intp]  # signal-buffer column of every record column
    units: dict[str, str]


def recorded(diagram: Diagram, record: list[str] | None = None) -> dict[str, int]:
    """The signals a run of ``diagram`` records (``record``: the settings' list, None for
    every output and every sink's inputs): ``{"block.port": width}`` in record order."""
    plan = diagram.build()
    return {name: width for name, _, width in _recording(diagram, plan, record).names}


def _recording(diagram: Diagram, plan: Plan, record: list[str] | None) -> Recording:
    where = f"{diagram.file}: " if diagram.file else ""
    ports: list[Port] = []
    if record is None:
        for block in plan.order:
            recorded = list(block.out_ports.values())
            if block.records_inputs:  # sinks (Recorder) record what they receive
                recorded = [*block.in_ports.values(), *recorded]
            ports.extend(recorded)
    else:
        for ref in record:
            try:
                end = Endpoint.parse(ref)
                port = diagram[end.block].port(end.port)
            except DiagramError as exc:
                msg = str(exc).removeprefix(where)
                raise DiagramError(f"{where}record: {msg}") from None
            assert port.width is not None
            if end.hi is not None and end.hi > port.width:
                raise DiagramError(
                    f"{where}record: '{ref}' is out of range ('{port.path}' has width {port.width})"
                )
            # a channel selection records its whole port (signals are whole ports)
            if all(p is not port for p in ports):
                ports.append(port)
    names, cols, units = [], [], {}
    offset = 0
    for port in ports:
        assert port.width is not None
        base = plan.out_offset[port] if port.direction == "out" else plan.source[port][0]
        cols.extend(range(base, base + port.width))
        names.append((port.path, offset, port.width))
        units[port.path] = port.unit or ""
        offset += port.width
    return Recording(names, np.array(cols, dtype=np.intp), units)


def available_memory() -> int:
    """Bytes of memory available to a new allocation (Linux: MemAvailable)."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        import os

        return int(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return 8 * 2**30


def _size(nbytes: float) -> str:
    for unit, scale in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if nbytes >= scale:
            return f"{nbytes / scale:.1f} {unit}"
    return f"{nbytes:.0f} B"


def _check_memory(diagram: Diagram, spec: RunSpec, recording: Recording) -> None:
    """Refuse a run whose recording would not fit (one line naming the way out)."""
    rows = spec.n // spec.decimation + 1
    nbytes = float(rows) * max(int(recording.cols.size), 1) * 8
    if spec.memory_limit is not None:
        limit, what = float(spec.memory_limit), "memory_limit"
    else:
        limit, what = available_memory() / 2, "half the memory available"
    if nbytes > limit:
        where = f"{diagram.file}: " if diagram.file else ""
        raise InputError(
            f"{where}the recording would take {_size(nbytes)} ({rows:,} samples x "
            f"{recording.cols.size} channels), more than {_size(limit)} ({what}): record "
            "every N-th tick (--decimation N), fewer signals (simulation.record = [...]) "
            "or a shorter t_end"
        )


def _check_blocks(plan: Plan, spec: RunSpec, file: str | None = None) -> list[str]:
    warnings: list[str] = []
    for block in plan.order:
        try:
            warnings.extend(block.check_run(spec.dt))
        except ConfigError as exc:  # a parameter that cannot run at dt: keyed as in setup
            key = exc.key if exc.key is None or not file else f"blocks.{exc.key}"
            raise ConfigError(exc.reason, file=file, key=key) from None
    return warnings


def _effective_extrapolation(block: Block, spec: RunSpec) -> bool:
    """Whether ``block``'s inputs carry slopes in this run."""
    if not block.uses_input_derivatives:
        return False
    mode = block.extrapolation or spec.extrapolation
    return mode == "linear"


# ---------------------------------------------------------------------------- the run


def _build_variant(base: Diagram, variant: Diagram, spec: RunSpec) -> Plan:
    """Build a variant of ``base`` (a run's replaced blocks): the blocks it shares with
    ``base`` must keep their ports' widths and units (the runs of ``base`` use them);
    otherwise, or when it does not build, they are put back and the error raised."""
    shared = [
        p
        for name, b in variant.blocks.items()
        if base.blocks.get(name) is b
        for p in (*b.in_ports.values(), *b.out_ports.values())
    ]
    before = [(p.width, p.unit) for p in shared]

    def put_back() -> None:
        for p, (width, unit) in zip(shared, before, strict=True):
            p.width, p.unit = width, unit

    try:
        plan = variant.build(spec.scheme, spec.algebraic_loops)
    except BaseException:
        put_back()
        raise
    for p, (width, unit) in zip(shared, before, strict=True):
        if width is not None and (p.width, p.unit) != (width, unit):
            now = (p.width, p.unit)
            put_back()
            replaced = sorted(n for n, b in variant.blocks.items() if base.blocks.get(n) is not b)
            raise InputError(
                f"replacing {', '.join(repr(n) for n in replaced)} would change '{p.path}' "
                f"from (width {width}, unit {unit!r}) to (width {now[0]}, unit {now[1]!r}), "
                "a port of a block the run shares with its diagram: load a diagram of its "
                "own for it"
            )
    return plan


@dataclass
class Snapshot:
    """A checkpoint of a :class:`Run`: a copy of its context (see :meth:`Run.save_state`).

    ``k`` is the next tick to compute, ``m`` the records written; ``buffers`` copies of
    the master's buffers, ``states`` every stateful block's ``get_state()`` by name (a
    kernel block's state vector, an FMU's FMU states). It restores only into the run that
    saved it (``run.restore``); ``run.fork()`` branches a new run from the present.
    """

    k: int  # the next tick to compute
    m: int  # samples recorded
    buffers: dict[str, Array] = field(repr=False)
    states: dict[str, Any] = field(repr=False)
    run: object = field(default=None, repr=False, compare=False)  # the token of its Run


def _context_property(name: str, doc: str) -> property:
    def get(self: Run) -> Any:
        return getattr(self.ctx, name)

    def set_(self: Run, value: Any) -> None:
        setattr(self.ctx, name, value)

    return property(get, set_, doc=doc)


class Run:
    """One run of a diagram that can be stepped, checkpointed, rolled back and forked.

    Constructing it validates the settings, builds and opens the diagram, makes the run's
    :class:`~cosim.core.context.Context` (everything the run changes: buffers, record,
    kernel arguments; the diagram's blocks are only its description, so any number of
    runs of one diagram can be alive and stepped interleaved), picks the engine and
    initialises every block; ``step(ticks)`` runs ticks; ``save_state()`` /
    ``restore(snapshot)`` checkpoint and roll back (a restored run replays bit for bit);
    ``fork()`` branches a new run from the present (``Batch.from_run``: a batch of
    them); ``results()`` is what was recorded;
    ``close()`` terminates the blocks (also the end of a ``with`` block). Arguments as for
    :func:`simulate`, and:

    replace
        Blocks (a sequence, or a mapping of names to blocks) that take the place of the
        diagram's blocks of their names in this run only (:meth:`Diagram.variant`: the
        diagram is not changed).
    observers
        :mod:`cosim.core.observe` observers, called once per chunk of ticks
        (:meth:`observe` attaches more).
    chunk_seconds
        At most this much wall time between two chunks (observers may ask for less, with
        their ``chunk_seconds``); default: chunks of 4096 ticks.

    >>> run = Run(load_diagram("models/diagrams/servo_tf.toml"), engine="interpreted")
    >>> snap = run.step(500).save_state()
    >>> first = run.step().results()            # to the end
    >>> run.restore(snap); again = run.step().results()   # the same, bit for bit
    """

    sig = _context_property("sig", "The signal buffer (every output's values).")
    src = _context_property("src", "The buffer the inputs read (sig but under Jacobi).")
    dsig = _context_property("dsig", "The derivative buffer of the outputs that write one.")
    du = _context_property("du", "The input slope buffer.")
    uprev = _context_property("uprev", "The inputs at their blocks' previous steps.")
    tear = _context_property("tear", "The torn inputs of the algebraic loops.")
    rec = _context_property("rec", "The record (rows x recorded columns).")
    cols = _context_property("cols", "The signal column of every record column.")
    all_columns = _context_property("all_columns", "Whether every signal column is recorded.")
    grow = _context_property("grow", "The growth watch.")
    st = _context_property("st", "Where the loop is (tick, records, node, phase, status).")
    slopes = _context_property("slopes", "The slope table, or None.")
    loops = _context_property("loops", "The loop solvers' workspaces.")
    k = _context_property("k", "The next tick to compute.")
    m = _context_property("m", "The records written.")

    def __init__(
        self,
        diagram: Diagram,
        t_end: float | None = None,
        dt: float | None = None,
        scheme: str | None = None,
        *,
        t0: float | None = None,
        record: list[str] | None = None,
        decimation: int | None = None,
        engine: Engine = "auto",
        extrapolation: str | None = None,
        algebraic_loops: str | None = None,
        realtime: float | None = None,
        progress: Progress | None = None,
        replace: Mapping[str, Block] | Sequence[Block] | None = None,
        observers: Sequence[Any] = (),
        chunk_seconds: float | None = None,
    ):
        if engine not in ("auto", "interpreted", "compiled"):
            raise InputError(f"engine must be 'auto', 'interpreted' or 'compiled', got {engine!r}")
        if chunk_seconds is not None and (
            isinstance(chunk_seconds, bool)
            or not isinstance(chunk_seconds, (int, float))
            or not math.isfinite(chunk_seconds)
            or chunk_seconds <= 0
        ):
            raise InputError(f"chunk_seconds must be a number > 0, got {chunk_seconds!r}")
        base = None
        #: the blocks this run replaced (``replace``; a fork's included)
        self.replaced: list[str] = []
        if replace:
            base, diagram = diagram, diagram.variant(replace)
            self.replaced = sorted(
                n for n, b in diagram.blocks.items() if base.blocks.get(n) is not b
            )
        spec = _spec(
            diagram,
            t_end,
            dt,
            scheme,
            t0=t0,
            record=record,
            decimation=decimation,
            extrapolation=extrapolation,
            algebraic_loops=algebraic_loops,
            realtime=realtime,
        )
        #: the settings as given, for fork()
        self._options: dict[str, Any] = dict(
            t_end=t_end, dt=dt, scheme=scheme, t0=t0, record=record, decimation=decimation,
            extrapolation=extrapolation, algebraic_loops=algebraic_loops,
        )  # fmt: skip
        if base is None:
            plan = diagram.build(spec.scheme, spec.algebraic_loops)
        else:
            plan = _build_variant(base, diagram, spec)
        self.recording = _recording(diagram, plan, spec.record)
        _check_memory(diagram, spec, self.recording)
        self.warnings: list[str] = _check_blocks(plan, spec, diagram.file)
        self.diagram, self.plan, self.spec = diagram, plan, spec
        self.jacobi = spec.scheme == "jacobi"
        self.wall = 0.0  # the ticks' wall time, without compiling the loop (compile_time)
        self.compile_time = 0.0
        self.failure: SimulationError | None = None
        #: a block that ended the run normally before its end (Block.stop_request)
        self.stopped: dict[str, Any] | None = None
        self.chunk_seconds = None if chunk_seconds is None else float(chunk_seconds)
        self.observers: list[Any] = []
        self._delivered = (0, 0)  # (tick, records) the observers have seen up to
        self.pacer = None if spec.realtime is None else Pacer(spec.realtime, spec.dt, PACE)
        self._names = {name: (off, w) for name, off, w in self.recording.names}
        self._tick_wall = 0.0  # the latest chunk's wall time per tick [s] (0: unknown)
        self._last_chunk = 0  # the latest chunk's ticks
        self._closed = False
        self._ended = False  # on_end was called
        self._token = object()  # what its snapshots carry
        setup = time.perf_counter()
        self.ctx = Context(
            plan, spec.n // spec.decimation + 1, self.recording.cols, spec.growth_limit
        )
        diagram.open()
        try:
            self.ctx.bind(
                self.jacobi,
                lambda b: _effective_extrapolation(b, spec),
                spec.dt,
                spec.loop_tolerance,
                spec.loop_max_iterations,
                self._guard,
            )
            self.engine = self._choose_engine(engine)
            self._make_loop()
            self._start()
        except BaseException:
            self._terminate()
            raise
        #: the set-up's wall time: binding, discretising, and compiling (or loading) kernels
        self.setup_time = time.perf_counter() - setup
        try:
            if self.pacer is not None:
                self.observe(self.pacer)
            if progress is not None:
                self.observe(ProgressCallback(progress, CHUNK))
            for obs in observers:
                self.observe(obs)
        except BaseException:
            self._terminate()
            raise

    @property
    def started(self) -> list[Block]:
        """The blocks initialised in this run (terminated at its end)."""
        return self.ctx.started

    # ------------------------------------------------------------------ set-up

    def _guard(self, block: Block, phase: str, fn: Callable[[], Any]) -> Any:
        try:
            return fn()
        except CosimError:
            raise
        except Exception as exc:
            raise SimulationError(self._at(0, _failure(block, exc, phase))) from exc

    def _choose_engine(self, engine: Engine) -> Literal["interpreted", "compiled"]:
        self.engine_reason = "asked for" if engine != "auto" else "auto: no kernel blocks"
        if engine != "auto":
            return engine
        kernels = [b for b in self.plan.order if isinstance(b, KernelBlock)]
        if not kernels:
            return "interpreted"
        from cosim.core import compiled

        cached = compiled.is_cached(
            self.plan, self.jacobi, self.slopes is not None, self._python_blocks()
        )
        chosen = compile_pays(len(kernels), self.spec.n + 1, cached)
        self.engine_reason = (
            ("auto: its loop is compiled" if chosen else "auto: a run too short to use it")
            if cached
            else ("auto: long enough to pay the compile" if chosen
                  else "auto: too short to pay compiling its loop")
        )  # fmt: skip
        return "compiled" if chosen else "interpreted"

    def _python_blocks(self) -> set[int]:
        return {id(b) for b in self.plan.order if not isinstance(b, KernelBlock)}

    def _make_loop(self) -> None:
        from cosim.core import compiled

        python = self._python_blocks()
        slopes = self.slopes is not None
        ctx = self.ctx
        if self.engine == "compiled":
            fn, code = compiled.compiled_loop(self.plan, self.jacobi, slopes, python)
            self._bind_sites(code)
        else:
            _, code = compiled.interpreted_code(self.plan, self.jacobi, slopes, python)
            self._bind_sites(code)
            # the record goes through check_record_packed and the master's pack
            helper_args: dict[str, tuple[Any, ...]] = {"copy_into": (ctx.src, ctx.sig)}
            if ctx.slopes is not None:
                helper_args["fill_slopes"] = (0, ctx.src, ctx.dsig, ctx.slopes)
            if ctx.loops:
                helper_args["loop_start"] = (ctx.loops[0],)
                helper_args["loop_next"] = (ctx.loops[0], ctx.sig)
            # this context is active: the packs are made of its kernel arguments
            fn, code = compiled.interpreted_loop(
                self.plan,
                self.jacobi,
                slopes,
                python,
                helper_args,
                [s.fn for s in code.sites],
                self._master_pack(),
            )
        self.code: LoopCode = code
        self.loop_fn = fn
        #: the compiled loop is called through numba's dispatcher until its first call
        #: compiled it, then through its entry point (no type dispatch: ~70 us a chunk of
        #: the arm's loop, which takes a hundred arrays)
        self._dispatching = self.engine == "compiled" and not code.yields
        if self._dispatching:
            known = self.plan.memo.get(("entry point", id(fn.fn)))
            if known is not None and known[0] is fn.fn:  # the plan's runs share types
                self.loop_fn, self._dispatching = fn.through(known[1]), False
        args: list[Any] = []
        for block in code.kernel_blocks:
            a = ctx.kernel[block]
            args.extend((a.P, a.x, a.u, a.du, a.y, a.dy))
        self.loop_args = tuple(args)

    def _entry_point(self, call: tuple[Any, ...]) -> Any:
        """The compiled loop's entry point for the types of ``call`` (found once per plan:
        typing a hundred arguments costs milliseconds), as the loop to call."""
        fn = self.loop_fn  # the compiled loop's caller (compiled._Loop)
        ep = entry_point(fn.fn, fn.loop_arguments(call))
        self.plan.memo[("entry point", id(fn.fn))] = (fn.fn, ep)
        return fn.through(ep)

    def _master_pack(self) -> Any:
        """The interpreted loop's pack of the record's buffers (argpack.MasterArgs)."""
        from cosim.core.argpack import MasterArgs

        ctx = self.ctx
        return MasterArgs(ctx.sig, ctx.rec, ctx.cols, ctx.all_columns, ctx.grow)

    def _bind_sites(self, code: LoopCode) -> None:
        """The callable of every call site, and for the compiled loop's yields the list
        ``(callable, h)`` it indexes (h = 0: an outputs call)."""
        self._calls: list[tuple[Callable[..., None], float]] = []
        self._site_fns: list[Callable[..., None]] = []
        for site in code.sites:
            block = site.block
            if site.phase == "advance":
                fn: Callable[..., None] = block.advance
                self._calls.append((fn, block.rate * self.spec.dt))
            else:
                group = self.plan.nodes[site.node].group
                fn = block.group_function(group)
                self._calls.append((fn, 0.0))
            site.fn = fn  # the same bound callables in every run of the plan
            self._site_fns.append(fn)

    def _start(self) -> None:
        """Reset blocks that ran before and initialise every block; errors are typed."""
        t0 = self.spec.t0
        for block in self.plan.order:
            phase = "reset"
            try:
                block.prepare_run()
                self.ctx.started.append(block)
                phase = "initialize"
                block.initialize(t0)
            except CosimError:
                raise
            except Exception as exc:
                raise SimulationError(self._at(0, _failure(block, exc, phase))) from exc

    # ------------------------------------------------------------------ observers

    def observe(self, observer: Any) -> Run:
        """Attach an observer (:mod:`cosim.core.observe`): its ``on_start(run)`` now, then
        ``on_chunk`` after every chunk, ``on_restore``, ``on_failure``, ``on_end``."""
        self.observers.append(observer)
        self._notify(observer, "on_start")
        return self

    def _notify(self, observer: Any, method: str, *args: Any) -> None:
        fn = getattr(observer, method, None)
        if fn is None:
            return
        phase = getattr(observer, "phase", method)
        try:
            fn(self, *args)
        except KeyboardInterrupt:
            raise self._interrupted(phase) from None
        except Exception as exc:
            who = getattr(observer, "who", f"observer {type(observer).__name__}")
            raise SimulationError(
                self._at(
                    min(self.k, self.spec.n),
                    f"{who} raised {type(exc).__name__} in {phase}: {exc}",
                )
            ) from exc

    def _chunk_length(self) -> int:
        """Ticks in the next chunk: CHUNK, or fewer as the observers and chunk_seconds
        ask (a wall-time bound is turned into ticks by the latest chunk's pace, growing
        at most fourfold a chunk)."""
        n = CHUNK
        seconds = self.chunk_seconds
        for obs in self.observers:
            ticks = getattr(obs, "chunk_ticks", None)
            if ticks is not None:
                n = min(n, int(ticks))
            s = getattr(obs, "chunk_seconds", None)
            if s is not None:
                seconds = s if seconds is None else min(seconds, s)
        if seconds is not None:
            last = self._last_chunk
            if self._tick_wall <= 0.0:
                n = min(n, 64)
            else:
                n = min(n, 4 * max(last, 1), int(seconds / self._tick_wall))
        return max(1, n)

    # ------------------------------------------------------------------ stepping

    @property
    def done(self) -> bool:
        """Whether every tick (k = 0 .. n) was computed."""
        return self.k > self.spec.n

    @property
    def t(self) -> float:
        """The time of the next tick to compute."""
        return self.spec.t0 + self.k * self.spec.dt

    def step(self, ticks: int | None = None) -> Run:
        """Compute the next ``ticks`` ticks (default: to the end); returns the run.

        A failure terminates the run and raises SimulationError with the results so far
        (``exc.result``).
        """
        if self.failure is not None:
            raise InputError(f"the run stopped at a failure and cannot continue: {self.failure}")
        if self._closed:
            raise InputError("the run is closed (terminated); start a new Run")
        if ticks is not None and (
            isinstance(ticks, bool) or not isinstance(ticks, (int, np.integer)) or ticks < 0
        ):
            raise InputError(f"ticks must be an integer >= 0, got {ticks!r}")
        stop = self.spec.n + 1 if ticks is None else min(self.k + int(ticks), self.spec.n + 1)
        wall, compiled0 = time.perf_counter(), self._compiling()
        try:
            try:
                for obs in self.observers:
                    self._notify(obs, "on_resume")
                self._run_to(stop)
            except KeyboardInterrupt:  # between chunks
                raise self._interrupted("between ticks") from None
        except SimulationError as exc:
            self.failure = exc
            self._add_wall(wall, compiled0)
            try:  # the records up to the failure, to the observers first
                self._deliver()
            except SimulationError as again:
                exc.add_note(f"then {again}")
            late = self._terminate()
            if late is not None:
                exc = SimulationError(f"{exc}; then {late}", interrupted=exc.interrupted)
                self.failure = exc
            exc.result = self.results()
            for obs in self.observers:
                try:
                    self._notify(obs, "on_failure", exc)
                except SimulationError as again:  # the failure stays the news
                    exc.add_note(f"then {again}")
            partial = exc.result
            self._end(lambda: partial)
            raise exc from None
        self._add_wall(wall, compiled0)
        if self.done and not self._ended:
            self._end(self.results)
        return self

    def _end(self, make_results: Callable[[], Results]) -> None:
        """Every observer's on_end, once (a raising observer does not stop the others);
        the results are made only when an observer is there to take them."""
        if self._ended:
            return
        self._ended = True
        if not self.observers:
            return
        results = make_results()
        first: SimulationError | None = None
        for obs in self.observers:
            try:
                self._notify(obs, "on_end", results)
            except SimulationError as exc:
                first = first or exc
        if first is not None and self.failure is None:
            raise first

    def _compiling(self) -> float:
        """Seconds the compiled loop has spent compiling in this process so far."""
        return float(getattr(getattr(self, "loop_fn", None), "compile_seconds", 0.0))

    def _add_wall(self, wall: float, compiled0: float) -> None:
        """Book the time since ``wall``: the loop's first-call compile apart from the run."""
        compiling = self._compiling() - compiled0
        self.compile_time += compiling
        self.wall += time.perf_counter() - wall - compiling

    def _run_to(self, stop: int) -> None:
        ctx = self.ctx
        while ctx.k < stop:
            ctx.activate()  # an observer may have stepped another run of the diagram
            k0 = ctx.k
            length = self._chunk_length()
            wall = time.perf_counter()
            self._chunk(k0, min(k0 + length, stop))
            ticks = ctx.k - k0
            if ticks > 0:
                self._tick_wall = (time.perf_counter() - wall) / ticks
                self._last_chunk = ticks
            self._deliver()

    def _deliver(self) -> None:
        """Every observer's on_chunk with the ticks and records since the last one."""
        ctx = self.ctx
        k0, m0 = self._delivered
        self._delivered = (ctx.k, ctx.m)
        if not self.observers or ctx.k <= k0:
            return
        rows = ctx.rec[m0 : ctx.m]
        rows.flags.writeable = False
        spec = self.spec
        times = spec.t0 + (np.arange(m0, ctx.m) * spec.decimation) * spec.dt
        times.flags.writeable = False
        view = Chunk(m0, ctx.m, times, rows, self._names)
        for obs in self.observers:
            self._notify(obs, "on_chunk", k0, ctx.k, view)

    def _chunk(self, k0: int, k1: int) -> None:
        spec, st = self.spec, self.st
        st[S_STATUS] = 0
        st[S_RECORDS] = self.m
        call = (
            k0, k1, spec.n, spec.t0, spec.dt, spec.decimation, st, self.sig, self.src,
            self.dsig, self.rec, self.cols, self.all_columns, self.grow,
            () if self.slopes is None else self.slopes, tuple(self.loops), *self.loop_args,
        )  # fmt: skip
        errstate = np.errstate(over="ignore", invalid="ignore", divide="ignore")
        code = -1  # the site being called (compiled loop yielding to Python), or -1
        try:
            with errstate:
                if self.code.yields:
                    t0, dt, calls = spec.t0, spec.dt, self._calls
                    for code in self.loop_fn(*call):
                        fn, h = calls[code]
                        k = st.item(S_TICK)
                        if h == 0.0:
                            fn(k, t0 + k * dt)
                        else:
                            fn(k, t0 + k * dt, h)
                        code = -1
                else:
                    self.loop_fn(*call)
                    if self._dispatching:  # compiled now: its entry point from here on
                        self._dispatching = False
                        self.loop_fn = self._entry_point(call)
        except KeyboardInterrupt as exc:
            self._locate(exc)
            self._sync()
            raise self._interrupted("outputs" if st[S_PHASE] == 0 else "advance") from None
        except StopRequest as exc:  # a Python block ended the run normally at this tick
            self._locate(exc)
            self._sync()
            block = self.code.sites[code].block if code >= 0 else self._where_in_loop()[0]
            self._stop_at(block, int(st[S_TICK]), str(exc))
            return
        except SimulationError:
            self._sync()
            raise
        except Exception as exc:
            self._locate(exc)
            self._sync()
            if code >= 0:  # raised by the Python block the loop yielded to
                site = self.code.sites[code]
                block, phase = site.block, site.phase
            else:
                block, phase = self._uncompilable(exc) or self._where_in_loop()
            raise SimulationError(
                self._at(
                    int(st[S_TICK]),
                    _failure(block, exc, phase),
                )
            ) from exc
        self._sync()
        status = int(st[S_STATUS])
        if status == STATUS_NON_FINITE:
            self._raise_non_finite(int(st[S_TICK]), int(st[S_DETAIL]))
        if status == STATUS_LOOP:
            self._raise_loop(int(st[S_TICK]), int(st[S_DETAIL]))
        if status == STATUS_BLOCK:
            if self._stop_requested(int(st[S_TICK]), int(st[S_DETAIL])):
                return
            self._raise_block_failure(int(st[S_TICK]), int(st[S_DETAIL]))

    def _stop_requested(self, k: int, index: int) -> bool:
        """Whether the kernel block that stopped the loop asked to end the run normally
        (:meth:`~cosim.core.block.Block.stop_request`): the run is then done at tick k,
        with the samples recorded up to it."""
        block = self.plan.order[index]
        reason = block.stop_request()
        if not reason:
            return False
        self._stop_at(block, k, reason)
        return True

    def _stop_at(self, block: Block, k: int, reason: str) -> None:
        """End the run normally at tick k, as ``block`` asked (results complete to it)."""
        t = self.spec.t0 + k * self.spec.dt
        self.stopped = {"block": block.name, "tick": k, "t": t, "reason": reason}
        self.k = self.spec.n + 1  # done: nothing more to compute

    def _locate(self, exc: BaseException) -> None:
        """Where the interpreted loop was when ``exc`` came through it: its frame's tick and
        records and the failing line's node and phase, into ``st`` (the compiled loop
        keeps ``st`` up to date itself)."""
        if self.engine != "interpreted":
            return
        code, tb = self.loop_fn.__code__, exc.__traceback__
        while tb is not None and tb.tb_frame.f_code is not code:
            tb = tb.tb_next
        if tb is None:
            return
        frame = tb.tb_frame.f_locals
        st = self.st
        st[S_TICK] = int(frame.get("k", st[S_TICK]))
        st[S_RECORDS] = int(frame.get("m", st[S_RECORDS]))
        node, phase = self.code.where.get(tb.tb_lineno, (-1, 0))
        st[S_NODE], st[S_PHASE] = node, phase

    def _sync(self) -> None:
        """The loop's position: the next tick (or the failing one) and the records."""
        self.m = int(self.st[S_RECORDS])
        self.k = int(self.st[S_TICK])

    def _uncompilable(self, exc: Exception) -> tuple[Block, str] | None:
        """The block and phase of the first kernel numba cannot compile, when ``exc`` is a
        compilation error of the compiled loop (it compiles as a whole at its first call,
        before any tick sets where it is)."""
        if self.engine != "compiled":
            return None
        from numba.core.errors import NumbaError

        if not isinstance(exc, NumbaError):
            return None
        from cosim.core import compiled

        for _, block, phase, kernel, args in compiled.kernel_calls(self.code):
            try:
                compiled.compile_kernel(kernel, args)
            except Exception:
                return block, phase
        return None

    def _where_in_loop(self) -> tuple[Block, str]:
        node = int(self.st[S_NODE])
        if node >= 0:
            return self.plan.nodes[node].block, "outputs"
        return self.plan.order[-1 - node], "advance"

    def _interrupted(self, phase: str) -> SimulationError:
        exc = SimulationError(self._at(int(self.st[S_TICK]), f"interrupted (Ctrl-C) in {phase}"))
        exc.interrupted = True
        return exc

    # ------------------------------------------------------------------ checkpoints

    def _activate(self) -> None:
        self.ctx.activate()

    def save_state(self) -> Snapshot:
        """A checkpoint: a copy of the run's context (the master's buffers and every
        stateful block's state; an FMU's through its FMU state).

        Raises InputError when a block with state cannot report it (no ``get_state``, an
        FMU whose canGetAndSetFMUstate is false).
        """
        self._activate()
        states = {}
        for block in self.plan.order:
            if block.has_state:
                try:
                    states[block.name] = block.get_state()
                except NotImplementedError as exc:
                    raise InputError(str(exc)) from None
        return Snapshot(self.k, self.m, self.ctx.buffers(), states, self._token)

    def restore(self, snapshot: Snapshot) -> Run:
        """Roll back to ``snapshot`` (of this run); the records after it are discarded."""
        if self._closed or self.failure is not None:
            raise InputError("the run is closed (terminated); start a new Run")
        if snapshot.run is not self._token:  # its records, rows and layout are another's
            raise InputError(
                "the snapshot was saved by another run: restore it in the run that saved it"
            )
        self._activate()
        self._put(snapshot)
        for obs in self.observers:
            self._notify(obs, "on_restore", snapshot)
        return self

    def _put(self, snapshot: Snapshot) -> None:
        ctx = self.ctx
        ctx.set_buffers(snapshot.buffers)
        for block in self.plan.order:
            if block.name in snapshot.states:
                block.set_state(snapshot.states[block.name])
        ctx.k, ctx.m = snapshot.k, snapshot.m
        self._delivered = (ctx.k, ctx.m)
        if ctx.lent:  # the replay rewrites rows that Results handed out before show
            ctx.rec = ctx.rec.copy()
            ctx.lent = False
            if self.engine != "compiled":  # its loop records through a pack of the buffers
                self.loop_fn.__globals__["MA"] = self._master_pack()

    def fork(
        self,
        replace: Mapping[str, Block] | Sequence[Block] | None = None,
        *,
        observers: Sequence[Any] = (),
        chunk_seconds: float | None = None,
    ) -> Run:
        """A new live run that starts from this run's present: the same settings and
        engine, its context a copy of this one's (records so far included), stepped on
        its own from here; this run is not changed.

        ``replace``: blocks that take the place of blocks of the same names in the fork
        only (other gains for a PID: the same type and structure, so that the state
        carries over; a replacement that changes the layout of the signals or the size
        of a state is an InputError naming it).
        """
        if self._closed or self.failure is not None:
            raise InputError("the run is closed (terminated): it cannot be forked")
        snapshot = self.save_state()
        child = Run(
            self.diagram,
            **self._options,
            engine=self.engine,
            replace=replace,
            chunk_seconds=self.chunk_seconds if chunk_seconds is None else chunk_seconds,
        )
        child.replaced = sorted({*self.replaced, *child.replaced})
        try:
            child._adopt(self.plan, self.ctx, snapshot, replace)
        except BaseException:
            child._terminate()
            raise
        child.wall = self.wall
        for obs in observers:
            child.observe(obs)
        return child

    def _adopt(self, theirs: Plan, source: Context, snapshot: Snapshot, replace: Any) -> None:
        """Take the present of ``source`` (a context of plan ``theirs``: ``snapshot``, its
        records so far) as this run's."""
        mine = self.plan
        names = sorted(replace.keys() if hasattr(replace, "keys") else
                       (b.name for b in replace or ()))  # fmt: skip
        same = (
            mine.width == theirs.width
            and mine.in_width == theirs.in_width
            and mine.tear_width == theirs.tear_width
            and sorted((p.path, o) for p, o in mine.out_offset.items())
            == sorted((p.path, o) for p, o in theirs.out_offset.items())
            and np.array_equal(self.cols, source.cols)
            and (self.slopes is None) == (source.slopes is None)
            and (self.slopes is None or np.array_equal(self.slopes.spec, source.slopes.spec))
        )
        if not same:
            raise InputError(
                f"fork: replacing {', '.join(repr(n) for n in names)} changes the layout of "
                "the diagram's signals: a fork replaces blocks by blocks of the same structure"
            )
        self._activate()
        try:
            self._put(Snapshot(snapshot.k, snapshot.m, snapshot.buffers, snapshot.states))
        except InputError as exc:
            raise InputError(f"fork: {exc}") from None
        self.ctx.rec[: snapshot.m] = source.rec[: snapshot.m]

    # ------------------------------------------------------------------ the end

    def close(self) -> None:
        """Terminate every started block (once); the first failure, if any, is raised.
        Observers get their on_end (incomplete results when the run is not at its end)."""
        failure = self._terminate()
        if failure is not None and self.failure is None:
            self.failure = failure
            failure.result = self.results()
            partial = failure.result
            self._end(lambda: partial)
            raise failure
        if not self._ended:
            self._end(self.results)

    def _terminate(self) -> SimulationError | None:
        if self._closed:
            return None
        self._closed = True
        ctx = getattr(self, "ctx", None)
        if ctx is None:
            return None
        lost = set(ctx.lost)
        ctx.lost.clear()  # terminate what this run still holds
        first: SimulationError | None = None
        try:
            ctx.activate()
        except CosimError as exc:  # a block's state could not come back: still terminate
            first = SimulationError(f"{exc}; {self.m} samples kept")
        for block in ctx.started:
            if block in lost:
                continue
            try:
                block.terminate()
            except Exception as exc:  # every block must get its terminate
                if first is None:
                    first = SimulationError(
                        f"block '{block.name}' raised {type(exc).__name__} in terminate: {exc}; "
                        f"{self.m} samples kept"
                    )
        ctx.release()
        return first

    def __enter__(self) -> Run:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if exc is None:
            self.close()
        else:
            self._terminate()
            if not self._ended:  # the exception that ends the block stays the news
                with contextlib.suppress(SimulationError):
                    self._end(self.results)

    # ------------------------------------------------------------------ failures, results

    def _at(self, k: int, what: str) -> str:
        t = self.spec.t0 + k * self.spec.dt
        return f"{what} at tick {k} (t = {t:.9g} s); {self.m} samples kept"

    def _raise_non_finite(self, k: int, col: int) -> None:
        """Raise the SimulationError naming the output at signal column ``col``.

        ``col`` is the first non-finite column; columns are laid out in execution order,
        so its block is the first in the plan to produce a nan/inf: where it started.
        """
        port, channel = self.plan.port_at(col)
        index = f"[{channel}]" if (port.width or 1) > 1 else ""
        raise SimulationError(
            self._at(k, f"block '{port.block.name}' output '{port.name}{index}' is {self.sig[col]}")
        )

    def _raise_block_failure(self, k: int, index: int) -> None:
        """Raise the SimulationError of a kernel block that reported a failure."""
        block = self.plan.order[index]
        phase = "outputs" if int(self.st[S_PHASE]) == 0 else "advance"
        try:
            what = block.failure_message()  # type: ignore[attr-defined]
        except Exception as exc:  # the message must not hide the failure
            what = f"(its failure message raised {type(exc).__name__}: {exc})"
        raise SimulationError(self._at(k, f"block '{block.name}' failed in {phase}: {what}"))

    def _raise_loop(self, k: int, index: int) -> None:
        loop, work = self.plan.loops[index], self.loops[index]
        residual = float(work.fst[_tick.F_RESIDUAL])
        raise SimulationError(
            self._at(
                k,
                f"algebraic loop {loop.cycle} did not converge: residual {residual:.3g} after "
                f"{int(work.ist[_tick.I_ITER])} iterations (loop_tolerance "
                f"{self.spec.loop_tolerance:g}, loop_max_iterations "
                f"{self.spec.loop_max_iterations})",
            )
        )

    def growth_warning(self) -> str | None:
        """``"ctl.y reached 3.1e29 at t = 0.82 s: unstable?"`` once a signal passed
        ``growth_limit``, else None."""
        if self.grow[4] < 0:
            return None
        port, channel = self.plan.port_at(int(self.grow[2]))
        index = f"[{channel}]" if (port.width or 1) > 1 else ""
        t = self.spec.t0 + self.grow[3] * self.spec.dt
        return f"{port.path}{index} reached {_short(self.grow[1])} at t = {t:.3g} s: unstable?"

    def results(self) -> Results:
        """What was recorded so far (complete once every tick ran)."""
        import cosim

        spec, m = self.spec, self.m
        ticks = np.arange(m) * spec.decimation
        time_ = spec.t0 + ticks * spec.dt
        warnings = list(self.warnings)
        growth = self.growth_warning()
        if growth is not None:
            warnings.append(growth)
        meta: dict[str, Any] = {
            "diagram": self.diagram.name,
            "file": self.diagram.file,
            "diagram_text": self.diagram.text,
            "overrides": dict(self.diagram.overrides),
            "cosim_version": cosim.__version__,
            "t0": spec.t0,
            "t_end": spec.t0 + spec.n * spec.dt,
            "dt": spec.dt,
            "ticks": spec.n,
            "scheme": spec.scheme,
            "decimation": spec.decimation,
            "engine": getattr(self, "engine", "interpreted"),
            "engine_reason": getattr(self, "engine_reason", ""),
            "extrapolation": spec.extrapolation,
            "wall_time_s": self.wall,
            "setup_time_s": getattr(self, "setup_time", 0.0),
            "compile_time_s": getattr(self, "compile_time", 0.0),
            "rates": {b.name: b.rate for b in self.plan.order},
            "replaced": list(self.replaced),
            "warnings": warnings,
        }
        if self.stopped is not None:
            meta["stopped"] = dict(self.stopped)
        if self.loops:
            meta["loops"] = [
                {
                    "cycle": loop.cycle,
                    "cut": [p.path for p in loop.tears],
                    "ticks": int(w.ist[_tick.I_TICKS]),
                    "iterations": int(w.ist[_tick.I_TOTAL]),
                    "max_iterations": int(w.ist[_tick.I_MAX]),
                    "evaluations": int(w.ist[_tick.I_EVALS]),
                }
                for loop, w in zip(self.plan.loops, self.loops, strict=True)
            ]
        if spec.realtime is not None:
            assert self.pacer is not None
            meta["realtime"] = self.pacer.report()
        self.ctx.lent = True
        error = None if self.failure is None else str(self.failure)
        if error is None and not self.done:  # stepped part of the way: say where it is
            error = (
                f"the run is at tick {self.k} of {spec.n} (t = {self.t:.9g} s), not at its end; "
                f"{m} samples kept"
            )
        return Results(
            time_,
            self.rec[:m],
            {name: (off, w) for name, off, w in self.recording.names},
            units=self.recording.units,
            metadata=meta,
            complete=error is None and self.done,
            error=error,
        )


def _short(x: float) -> str:
    """``3.1e29`` rather than ``3.1e+29``."""
    text = f"{x:.2g}"
    mantissa, e, exponent = text.partition("e")
    if not e:
        return text
    return f"{mantissa}e{int(exponent)}"


def _failure(block: Any, exc: BaseException, phase: str) -> str:
    """How a block's exception reads in the run's error: its own words after its name for
    a :class:`~cosim.core.block.BlockFailure`, else the exception's type and the phase."""
    if isinstance(exc, BlockFailure):
        return f"block '{block.name}' {exc}"
    return f"block '{block.name}' raised {type(exc).__name__} in {phase}: {exc}"
