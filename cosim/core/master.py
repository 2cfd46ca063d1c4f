"""The fixed-step co-simulation master.

Time is an integer tick ``k``; ``t_k = t0 + k*dt`` (never accumulated). A block with
``rate = r`` is *due* at the ticks ``k % r == 0``; in between it holds its outputs.
For ``k = 0, 1, ..., n`` with ``n = (t_end - t0) / dt``::

    for every block in plan order (sources of feedthrough inputs first):
        if due: block.outputs(k, t_k)            # y_k
    stop with SimulationError if any output is nan or inf
    record the chosen signals if k % decimation == 0
    if k == n: stop                              # the last tick has outputs, no step
    for every block with state:
        if due: block.advance(k, t_k, rate*dt)   # x over [t_k, t_k + rate*dt], u_k held
    under "jacobi": the link buffer takes y_k    # every input reads y_{k-1}

Under ``"gauss-seidel"`` (the default) an input reads its source's value of the same tick,
so a chain of feedthrough blocks settles within one tick and ``advance`` sees ``u_k =
y_k``. Under ``"jacobi"`` every input reads the value its source had at the previous tick
(zero before tick 0): each link is a one-tick delay, as when every unit of a parallel
co-simulation steps with its inputs from the last communication point.

Two engines run this same loop and give bit-identical results:

* ``"interpreted"`` calls each block's Python methods (any block works: FMUs, user code);
* ``"compiled"`` fuses the numba kernels of a diagram made only of
  :class:`~cosim.core.block.KernelBlock` into one compiled loop
  (:mod:`cosim.core.compiled`), generated and cached on disk per diagram structure.

``engine="auto"`` compiles when every block has kernels and the run is long enough to
repay the compilation, or its loop is already cached (:func:`compile_pays`).

A block that raises, produces nan/inf, or a Ctrl-C stops the run at that tick: the
:class:`~cosim.errors.SimulationError` names the block, port, tick and time and carries
the results recorded so far (marked incomplete).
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
from cosim.core.block import KernelBlock, Port, entry_point
from cosim.core.diagram import SCHEMES, Diagram, Endpoint, Plan
from cosim.core.results import Results
from cosim.errors import DiagramError, InputError, SimulationError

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
    DiagramError, InputError
        Invalid diagram or settings (before anything runs).
    SimulationError
        The run stopped early; ``exc.result`` holds what was recorded.
    """
    spec = _spec(diagram, t_end, dt, scheme, t0, record, decimation)
    plan = diagram.build(spec.scheme)
    if engine not in ("auto", "interpreted", "compiled"):
        raise InputError(f"engine must be 'auto', 'interpreted' or 'compiled', got {engine!r}")
    run = _Run(diagram, plan, spec)
    chosen = run.choose_engine(engine)
    wall = time.perf_counter()
    try:
        for block in plan.order:
            block.initialize(spec.t0)
        if chosen == "compiled":
            run.loop_compiled(progress)
        else:
            run.loop_interpreted(progress)
    except SimulationError as exc:
        exc.result = run.results(chosen, time.perf_counter() - wall, error=str(exc))
        raise
    finally:
        for block in plan.order:
            block.terminate()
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
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise InputError(f"{where}{name} must be a number, got {value!r}")
        if not math.isfinite(value):
            raise InputError(f"{where}{name} must be finite, got {value!r}")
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
    if isinstance(decimation, bool) or not isinstance(decimation, int) or decimation < 1:
        raise InputError(f"{where}decimation must be an integer >= 1, got {decimation!r}")
    return RunSpec(float(t0), float(dt), int(n), scheme, decimation, record)


class _Run:
    """Buffers and bindings of one run; shared by both engines."""

    def __init__(self, diagram: Diagram, plan: Plan, spec: RunSpec):
        self.diagram, self.plan, self.spec = diagram, plan, spec
        self.sig = np.zeros(plan.width)
        self.jacobi = spec.scheme == "jacobi"
        # under jacobi every input reads the previous tick's buffer
        self.src = np.zeros(plan.width) if self.jacobi else self.sig
        self._bind()
        self.names, self.cols, self.units = self._recording()
        self.all_columns = bool(np.array_equal(self.cols, np.arange(plan.width)))
        n_rec = spec.n // spec.decimation + 1
        self.rec = np.empty((n_rec, self.cols.size))
        self.m = 0  # records written
        self.k = 0  # tick reached

    def _bind(self) -> None:
        plan = self.plan
        for block in plan.order:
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

    def _recording(self) -> tuple[list[tuple[str, int, int]], NDArray[np.intp], dict[str, str]]:
        plan, where = self.plan, (f"{self.diagram.file}: " if self.diagram.file else "")
        ports: list[tuple[str, Port, int, int]] = []
        if self.spec.record is None:
            for block in plan.order:
                recorded = block.out_ports.values()
                if block.records_inputs:  # sinks (Recorder) record what they receive
                    recorded = (*block.in_ports.values(), *recorded)
                for port in recorded:
                    assert port.width is not None
                    ports.append((port.path, port, 0, port.width))
        else:
            for ref in self.spec.record:
                try:
                    end = Endpoint.parse(ref)
                    port = self.diagram[end.block].port(end.port)
                except DiagramError as exc:
                    msg = str(exc).removeprefix(where)
                    raise DiagramError(f"{where}record: {msg}") from None
                assert port.width is not None
                if end.hi is not None and end.hi > port.width:
                    raise DiagramError(
                        f"{where}record: '{ref}' is out of range ('{port.path}' has width "
                        f"{port.width})"
                    )
                # a channel selection records its whole port (signals are whole ports)
                if all(p is not port for _, p, _, _ in ports):
                    ports.append((port.path, port, 0, port.width))
        names, cols, units = [], [], {}
        offset = 0
        for name, port, lo, hi in ports:
            base = plan.out_offset[port] if port.direction == "out" else plan.source[port][0]
            cols.extend(range(base + lo, base + hi))
            names.append((name, offset, hi - lo))
            units[name] = port.unit or ""
            offset += hi - lo
        return names, np.array(cols, dtype=np.intp), units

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
        adv_h = dt
        all_cols, jacobi, prev = self.all_columns, self.jacobi, self.src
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
                status = tick(sig, rec, m, cols, all_cols, k % dec == 0)
                if status < 0:
                    self._check_finite(k, t)
                m = status
                if k == n:
                    break
                phase = "advance"
                if single_rate:
                    for current in adv_fns:
                        current(k, t, adv_h)
                else:
                    for r, current, h in advs:
                        if k % r == 0:
                            current(k, t, h)
                if jacobi:
                    prev[:] = sig
                if progress is not None and k % CHUNK == 0:
                    progress(k, n)
        except SimulationError:
            raise
        except KeyboardInterrupt:
            raise SimulationError(self._at(k, f"interrupted (Ctrl-C) in {phase}")) from None
        except Exception as exc:
            block = owner.get(id(current))
            who = f"block '{block.name}'" if block is not None else "a block"
            raise SimulationError(
                self._at(k, f"{who} raised {type(exc).__name__} in {phase}: {exc}")
            ) from exc
        finally:
            errstate.__exit__(None, None, None)
            self.m, self.k = m, k
        if progress is not None:
            progress(n, n)

    def loop_compiled(self, progress: Progress | None) -> None:
        from cosim.core import compiled

        loop = compiled.loop_for(self.plan, self.jacobi)
        args = compiled.arguments(self.plan, self.sig, self.src, self.rec, self.cols)
        spec = self.spec
        k, m = 0, self.m
        try:
            while k <= spec.n:
                k_stop = min(k + CHUNK, spec.n + 1)
                k_next, m, status, _col = loop(
                    k, k_stop, spec.n, spec.t0, spec.dt, spec.decimation,
                    self.all_columns, m, *args,
                )  # fmt: skip
                if status != 0:
                    self.m, self.k = m, k_next
                    self._check_finite(k_next, spec.t0 + k_next * spec.dt)
                k = k_next
                if progress is not None:
                    progress(min(k, spec.n), spec.n)
        except KeyboardInterrupt:
            raise SimulationError(self._at(k, "interrupted (Ctrl-C)")) from None
        finally:
            self.m, self.k = m, k

    # ------------------------------------------------------------------ failures, results

    def _at(self, k: int, what: str) -> str:
        t = self.spec.t0 + k * self.spec.dt
        return f"{what} at tick {k} (t = {t:.9g} s); results up to tick {k - 1} kept"

    def _check_finite(self, k: int, t: float) -> None:
        """Raise the SimulationError naming where the first nan/inf of tick ``k`` is."""
        bad = np.flatnonzero(~np.isfinite(self.sig))
        for block in self.plan.order:  # the first in plan order is where it started
            for port in block.out_ports.values():
                o = self.plan.out_offset[port]
                assert port.width is not None
                hit = bad[(bad >= o) & (bad < o + port.width)]
                if hit.size:
                    value = self.sig[int(hit[0])]
                    channel = f"[{int(hit[0]) - o}]" if port.width > 1 else ""
                    raise SimulationError(
                        self._at(
                            k, f"block '{block.name}' output '{port.name}{channel}' is {value}"
                        )
                    )
        raise AssertionError(f"no non-finite signal at tick {k}")  # callers checked first

    def results(self, engine: str, wall: float, error: str | None = None) -> Results:
        import cosim

        spec, m = self.spec, self.m
        ticks = np.arange(m) * spec.decimation
        time_ = spec.t0 + ticks * spec.dt
        meta = {
            "diagram": self.diagram.name,
            "file": self.diagram.file,
            "diagram_text": self.diagram.text,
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
            {name: (off, w) for name, off, w in self.names},
            units=self.units,
            metadata=meta,
            complete=error is None,
            error=error,
        )
