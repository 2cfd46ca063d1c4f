"""The fixed-step co-simulation master.

Time is an integer tick ``k``; ``t_k = t0 + k*dt`` (never accumulated). A block with
``rate = r`` is *due* at the ticks ``k % r == 0``; in between it holds its outputs.
For ``k = 0, 1, ..., n`` with ``n = (t_end - t0) / dt``::

    for every block in plan order (sources of feedthrough inputs first):
        if due: block.outputs(k, t_k)            # y_k
    stop with SimulationError if any output is nan or inf
    record the chosen signals if k % decimation == 0
    if k == n: stop                              # the last tick has outputs, no step
    under "jacobi": the inputs take y_k          # (they held y_{k-1} until now)
    for every block with state:
        if due: block.advance(k, t_k, rate*dt)   # x over [t_k, t_k + rate*dt], u_k = y_k held

Under ``"gauss-seidel"`` (the default) an input reads its source's value of the same tick:
a chain of feedthrough blocks settles within one tick (the blocks are sorted so), and
``advance`` sees ``u_k = y_k``. Under ``"jacobi"`` the outputs of tick ``k`` are computed
from the inputs set at the previous communication point, ``y_k = g(x_k, y_{k-1})`` (zero
before tick 0), and then every input is set to ``y_k`` before all blocks step — the
parallel scheme of FMI masters: a feedthrough link lags one tick (a chain of ``m``
feedthrough blocks lags ``m`` ticks, and there are no algebraic loops), while a block
without feedthrough steps with its inputs of the same tick, as under gauss-seidel. A
recorded input is the value set for the step (``u_k = y_k`` of its source).

Two engines run this same loop and give bit-identical results:

* ``"interpreted"`` calls each block's Python methods (any block works: FMUs, user code);
* ``"compiled"`` fuses the numba kernels of a diagram made only of
  :class:`~cosim.core.block.KernelBlock` into one compiled loop
  (:mod:`cosim.core.compiled`), generated and cached on disk per diagram structure.

``engine="auto"`` compiles when every block has kernels and the run is long enough to
repay the compilation, or its loop is already cached (:func:`compile_pays`).

A block that raises (in ``initialize``, ``outputs``, ``advance`` or ``terminate``),
produces nan/inf, or a Ctrl-C stops the run at that tick: the
:class:`~cosim.errors.SimulationError` names the block, port, tick and time and carries
the results recorded so far (marked incomplete). Every block is terminated, also after a
failure. A block that ran before is ``reset()`` before it is initialised again.

:func:`check` validates everything :func:`simulate` would (settings, wiring, recorded
signals) without running.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from cosim.core._tick import check_and_record
from cosim.core.block import Block, KernelBlock, Port, entry_point
from cosim.core.diagram import SCHEMES, Diagram, Endpoint, Plan
from cosim.core.results import Results
from cosim.errors import CosimError, DiagramError, InputError, SimulationError

Array = NDArray[np.float64]
Engine = Literal["auto", "interpreted", "compiled"]
Progress = Callable[[int, int], None]

#: ticks between progress reports (and chances for Ctrl-C in the compiled engine)
CHUNK = 4096
#: auto engine, measured on 2 slow cores (benchmarks/engine.py): the interpreted engine
#: costs about this per block and tick ...
INTERPRETED_SECONDS_PER_BLOCK_TICK = 3e-6
#: ... and compiling a loop of B blocks about 4 s + 0.006 s * B² (it grows faster than B)
COMPILE_SECONDS = (4.0, 0.006)
#: a loop compiled before loads in ~0.1 s: worth it above this many block-ticks
CACHED_WORK = 20_000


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


def check(
    diagram: Diagram,
    t_end: float | None = None,
    dt: float | None = None,
    scheme: str | None = None,
    *,
    t0: float | None = None,
    record: list[str] | None = None,
    decimation: int | None = None,
) -> RunSpec:
    """Validate what :func:`simulate` would run, without running; returns the run settings.

    Raises the same DiagramError / InputError / ConfigError as :func:`simulate` would
    before its first tick.
    """
    spec = _spec(diagram, t_end, dt, scheme, t0, record, decimation)
    _recording(diagram, diagram.build(spec.scheme), spec.record)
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
    progress: Progress | None = None,
) -> Results:
    """Run ``diagram`` from ``t0`` to ``t_end`` with base step ``dt``.

    Parameters
    ----------
    diagram
        The diagram; arguments left ``None`` come from its settings (its file).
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
    progress
        Called as ``progress(k, n)`` every few thousand ticks.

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
    if engine not in ("auto", "interpreted", "compiled"):
        raise InputError(f"engine must be 'auto', 'interpreted' or 'compiled', got {engine!r}")
    spec = _spec(diagram, t_end, dt, scheme, t0, record, decimation)
    plan = diagram.build(spec.scheme)
    recording = _recording(diagram, plan, spec.record)
    run = _Run(diagram, plan, spec, recording)
    chosen = run.choose_engine(engine)
    wall = time.perf_counter()
    failure: SimulationError | None = None
    try:
        run.start()
        if chosen == "compiled":
            run.loop_compiled(progress)
        else:
            run.loop_interpreted(progress)
    except SimulationError as exc:
        failure = exc
    finally:
        late = run.stop()  # every block is terminated, whatever happened
    failure = failure or late
    if failure is not None:
        failure.result = run.results(chosen, time.perf_counter() - wall, error=str(failure))
        raise failure
    return run.results(chosen, time.perf_counter() - wall)


def _spec(
    diagram: Diagram,
    t_end: float | None,
    dt: float | None,
    scheme: str | None,
    t0: float | None,
    record: list[str] | None,
    decimation: int | None,
) -> RunSpec:
    s = diagram.settings
    where = f"{diagram.file}: " if diagram.file else ""
    t_end = s.t_end if t_end is None else t_end
    dt = s.dt if dt is None else dt
    t0 = s.t0 if t0 is None else t0
    scheme = s.scheme if scheme is None else scheme
    decimation = s.decimation if decimation is None else decimation
    record = s.record if record is None else record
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
    return RunSpec(t0, dt, int(n), scheme, int(decimation), record)


@dataclass
class Recording:
    """What a run records: signal names with their record columns, and units."""

    names: list[tuple[str, int, int]]  # (name, first record column, width)
    cols: NDArray[np.intp]  # signal-buffer column of every record column
    units: dict[str, str]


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


class _Run:
    """Buffers and bindings of one run; shared by both engines."""

    def __init__(self, diagram: Diagram, plan: Plan, spec: RunSpec, recording: Recording):
        self.diagram, self.plan, self.spec, self.recording = diagram, plan, spec, recording
        self.sig = np.zeros(plan.width)
        self.jacobi = spec.scheme == "jacobi"
        # under jacobi the inputs live in their own buffer, set from sig once per tick
        self.src = np.zeros(plan.width) if self.jacobi else self.sig
        self.cols = recording.cols
        self.all_columns = bool(np.array_equal(self.cols, np.arange(plan.width)))
        n_rec = spec.n // spec.decimation + 1
        self.rec = np.empty((n_rec, self.cols.size))
        self.m = 0  # records written
        self.started: list[Block] = []

    # ------------------------------------------------------------------ lifecycle

    def start(self) -> None:
        """Bind every port, reset blocks that ran before, initialise; errors are typed."""
        plan, t0 = self.plan, self.spec.t0
        for block in plan.order:
            try:
                self._bind(block)
                if block._has_run:
                    block.reset()
                block._has_run = True
                self.started.append(block)
                block.initialize(t0)
            except CosimError:
                raise
            except Exception as exc:
                raise SimulationError(
                    self._at(
                        0, f"block '{block.name}' raised {type(exc).__name__} in initialize: {exc}"
                    )
                ) from exc

    def stop(self) -> SimulationError | None:
        """Terminate every started block; the first failure, if any, as an error."""
        first: SimulationError | None = None
        for block in self.started:
            try:
                block.terminate()
            except Exception as exc:  # every block must get its terminate
                if first is None:
                    first = SimulationError(
                        f"block '{block.name}' raised {type(exc).__name__} in terminate: {exc}; "
                        f"{self.m} samples kept"
                    )
        return first

    def _bind(self, block: Block) -> None:
        plan = self.plan
        for port in block.out_ports.values():
            o = plan.out_offset[port]
            assert port.width is not None
            port.value = self.sig[o : o + port.width]
        for port in block.in_ports.values():
            col, width = plan.source[port]
            port.value = self.src[col : col + width]
        if isinstance(block, KernelBlock):
            ui = [
                np.arange(plan.source[p][0], plan.source[p][0] + plan.source[p][1])
                for p in block.in_ports.values()
            ]
            ui_all = np.concatenate(ui).astype(np.intp) if ui else np.zeros(0, np.intp)
            start, width = plan.block_columns[block.name]
            block.bind_kernel(
                self.src, ui_all, self.sig[start : start + width], block.rate * self.spec.dt
            )

    # ------------------------------------------------------------------ engines

    def choose_engine(self, engine: Engine) -> Literal["interpreted", "compiled"]:
        blocks = self.plan.order
        kernels = all(isinstance(b, KernelBlock) for b in blocks)
        if engine == "compiled":
            if not kernels:
                python = [b.name for b in blocks if not isinstance(b, KernelBlock)]
                raise InputError(
                    "engine='compiled' needs numba kernels in every block; these blocks run "
                    f"Python code: {', '.join(python)}"
                )
            return "compiled"
        if engine == "interpreted" or not kernels:
            return "interpreted"
        from cosim.core import compiled

        cached = compiled.is_cached(self.plan, self.jacobi)
        if compile_pays(len(blocks), self.spec.n + 1, cached):
            return "compiled"
        return "interpreted"

    def loop_interpreted(self, progress: Progress | None) -> None:
        spec, sig, rec, cols = self.spec, self.sig, self.rec, self.cols
        t0, dt, n, dec = spec.t0, spec.dt, spec.n, spec.decimation
        order = self.plan.order
        single_rate = all(b.rate == 1 for b in order)
        fns = [(b, *b.tick_functions()) for b in order]
        owner = {id(f): b for b, o, a in fns for f in (o, a) if f is not None}
        outs = [(b.rate, o) for b, o, _ in fns]
        out_fns = [o for _, o in outs]
        advs = [(b.rate, a, b.rate * dt) for b, _, a in fns if a is not None]
        adv_fns = [a for _, a, _ in advs]
        all_cols, jacobi, src = self.all_columns, self.jacobi, self.src
        tick = entry_point(check_and_record, (sig, rec, 0, cols, all_cols, True))
        m = self.m
        k = 0
        phase, current = "outputs", None
        # non-finite values become a SimulationError, not numpy warnings
        errstate = np.errstate(over="ignore", invalid="ignore", divide="ignore")
        errstate.__enter__()
        try:
            for k in range(n + 1):
                t = t0 + k * dt
                phase = "outputs"
                if single_rate:
                    for current in out_fns:
                        current(k, t)
                else:
                    for r, current in outs:
                        if k % r == 0:
                            current(k, t)
                current = None
                status = tick(sig, rec, m, cols, all_cols, k % dec == 0)
                if status < 0:
                    self.m = m
                    self._raise_non_finite(k, -1 - status)
                m = status
                if k == n:
                    break
                if jacobi:
                    src[:] = sig
                phase = "advance"
                if single_rate:
                    for current in adv_fns:
                        current(k, t, dt)
                else:
                    for r, current, h in advs:
                        if k % r == 0:
                            current(k, t, h)
                current = None
                if progress is not None and k % CHUNK == 0:
                    phase = "progress"
                    progress(k, n)
            if progress is not None:
                phase = "progress"
                progress(n, n)
        except SimulationError:
            raise
        except KeyboardInterrupt:
            self.m = m
            exc = SimulationError(self._at(k, f"interrupted (Ctrl-C) in {phase}"))
            exc.interrupted = True
            raise exc from None
        except Exception as exc:
            self.m = m
            block = owner.get(id(current))
            who = f"block '{block.name}'" if block is not None else "the progress callback"
            raise SimulationError(
                self._at(k, f"{who} raised {type(exc).__name__} in {phase}: {exc}")
            ) from exc
        finally:
            errstate.__exit__(None, None, None)
            self.m = m

    def loop_compiled(self, progress: Progress | None) -> None:
        from cosim.core import compiled

        loop = compiled.loop_for(self.plan, self.jacobi)
        # where the loop is, for failures: tick, records written, block index, phase
        state = np.zeros(4, dtype=np.int64)
        args = compiled.arguments(self.plan, self.sig, self.src, self.rec, self.cols)
        spec = self.spec
        k = 0
        try:
            while k <= spec.n:
                k_stop = min(k + CHUNK, spec.n + 1)
                k_next, m, status, col = loop(
                    k, k_stop, spec.n, spec.t0, spec.dt, spec.decimation,
                    self.all_columns, self.m, state, *args,
                )  # fmt: skip
                self.m = m
                if status != 0:
                    self._raise_non_finite(k_next, col)
                k = k_next
                if progress is not None:
                    progress(min(k, spec.n), spec.n)
        except SimulationError:
            raise
        except KeyboardInterrupt:
            self.m = int(state[1])
            exc = SimulationError(self._at(int(state[0]), "interrupted (Ctrl-C)"))
            exc.interrupted = True
            raise exc from None
        except Exception as exc:
            k, self.m = int(state[0]), int(state[1])
            block = self.plan.order[int(state[2])]
            phase = "outputs" if state[3] == 0 else "advance"
            raise SimulationError(
                self._at(k, f"block '{block.name}' raised {type(exc).__name__} in {phase}: {exc}")
            ) from exc

    # ------------------------------------------------------------------ failures, results

    def _at(self, k: int, what: str) -> str:
        t = self.spec.t0 + k * self.spec.dt
        return f"{what} at tick {k} (t = {t:.9g} s); {self.m} samples kept"

    def _raise_non_finite(self, k: int, col: int) -> None:
        """Raise the SimulationError naming the output at signal column ``col``.

        ``col`` is the first non-finite column; columns are laid out in plan order, so
        its block is the first in the plan to produce a nan/inf: where it started.
        """
        for block in self.plan.order:
            for port in block.out_ports.values():
                o = self.plan.out_offset[port]
                assert port.width is not None
                if o <= col < o + port.width:
                    channel = f"[{col - o}]" if port.width > 1 else ""
                    raise SimulationError(
                        self._at(
                            k,
                            f"block '{block.name}' output '{port.name}{channel}' is "
                            f"{self.sig[col]}",
                        )
                    )
        raise AssertionError(f"signal column {col} belongs to no output")

    def results(self, engine: str, wall: float, error: str | None = None) -> Results:
        import cosim

        spec, m = self.spec, self.m
        ticks = np.arange(m) * spec.decimation
        time_ = spec.t0 + ticks * spec.dt
        meta = {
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
            "engine": engine,
            "wall_time_s": wall,
            "rates": {b.name: b.rate for b in self.plan.order},
        }
        return Results(
            time_,
            self.rec[:m],
            {name: (off, w) for name, off, w in self.recording.names},
            units=self.recording.units,
            metadata=meta,
            complete=error is None,
            error=error,
        )
