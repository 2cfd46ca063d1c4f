"""Batched ensembles: B contexts of one diagram, each computed by its compiled loop.

A sweep over parameter values of kernel blocks does not need B diagrams and B plans:
the structure is the same, only the numbers in the blocks' parameter tuples ``P`` and
their states differ. A :class:`Batch` is B contexts
(:class:`~cosim.core.context.Context`) of one plan whose buffers are rows of stacked
arrays (:class:`~cosim.core.context.ContextStack`): every block's ``P`` and ``x`` along a
leading batch axis, and every member's own signal, slope, loop and record buffers. Each
member is computed by the single run's compiled loop (:func:`cosim.core.compiled.
compiled_loop`, compiled once for the plan, or loaded from the disk cache a single run
of the diagram wrote) called with the member's context -- the same function on the same
numbers as the member's single run, so its results equal that run's bit for bit, and a
batch compiles nothing a run of its diagram has not compiled already. The loop releases
the GIL: a parallel batch runs a slice of the members per core in threads, side by side
(one call per member and chunk of ticks: the calls' overhead, tens of microseconds,
is nothing against a chunk's work).

A batch is stepped like a run (``batch.step(ticks)``, ``batch.run_until(t)``), its
members checkpointed together (``batch.save_state()`` / ``batch.restore(snapshot)``:
a restored batch replays bit for bit), and any member taken out as a
:class:`~cosim.core.master.Run` of its own (``batch.member(b)``: a copy of its context,
saved, forked or continued alone, bit-identical to the single run with the member's
blocks). A batch can also start from a run's present: ``Batch.from_run(run, variants)``,
B members from its tick, states and records so far, each with its own blocks -- "from
this checkpoint, try 8 gains". :func:`simulate_batch` is a
batch from start to finish.

A member may replace any kernel block by another instance of the same type whose ports
(names, widths, feedthrough), kernels and parameter-tuple types are the same as the
template's (a different gain, mass, payload; not a different width or method); anything
else is an InputError naming the block, and the caller (the sweep) runs those members
one by one. A member that fails (a nan, a loop that does not converge) stops alone: its
Results are marked incomplete with the reason, the others run on.

**Kernel blocks only.** A member's state must be its ``P`` and ``x``: a Python block
(its state in attributes) or an FMU block (its state in the FMU instance,
``batchable = False``) cannot be stacked, and a batch of a diagram with one is an
InputError naming those blocks. The fall-back is explicit: a sweep runs such diagrams
run by run (``cosim.sweep``), and from a run, ``run.fork(replace=...)`` once per
member gives the same members as separate runs.
"""

from __future__ import annotations

import copy
import itertools
import math
import time
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from types import TracebackType
from typing import Any

import numpy as np
from numpy.typing import NDArray

from cosim.core.block import Block, KernelBlock
from cosim.core.context import Context, ContextStack
from cosim.core.diagram import Diagram, Plan
from cosim.core.loopgen import (
    S_DETAIL,
    S_PHASE,
    S_RECORDS,
    S_STATUS,
    S_TICK,
    STATUS_BLOCK,
    STATUS_LOOP,
)
from cosim.core.master import Run, RunSpec, Snapshot
from cosim.core.results import Results
from cosim.errors import CosimError, InputError, SimulationError

#: ticks per call of the loop for each member (between progress reports)
CHUNK = 65536

Variant = Mapping[str, Block]


def _layout(value: Any) -> Any:
    """What numba's type of ``value`` depends on (classes, dtypes, dimensions, layout), as
    a hashable value: two parameter tuples with the same layout compile to the same code."""
    if isinstance(value, tuple):
        return (type(value), tuple(_layout(v) for v in value))
    if isinstance(value, np.ndarray):
        return ("array", value.dtype.str, value.ndim, value.flags.c_contiguous)
    return type(value)


def _stack(values: list[Any]) -> Any:
    """Stack member values with the structure of ``values[0]`` (named tuples, tuples,
    arrays, numbers) along a new leading axis."""
    first = values[0]
    if isinstance(first, tuple) and hasattr(first, "_fields"):
        return type(first)(*(_stack([getattr(v, f) for v in values]) for f in first._fields))
    if isinstance(first, tuple):
        return tuple(_stack([v[i] for v in values]) for i in range(len(first)))
    if isinstance(first, np.ndarray):
        return np.ascontiguousarray(np.stack(values))
    if isinstance(first, (bool, np.bool_)):
        return np.array(values, dtype=np.bool_)
    if isinstance(first, (int, np.integer)):
        return np.array(values, dtype=np.int64)
    if isinstance(first, (float, np.floating)):
        return np.array(values, dtype=np.float64)
    raise InputError(f"cannot batch a parameter of type {type(first).__name__}")


def _member(stacked: Any, b: int) -> Any:
    """Member ``b`` of a value stacked by :func:`_stack` (views of its arrays)."""
    if isinstance(stacked, tuple) and hasattr(stacked, "_fields"):
        return type(stacked)(*(_member(getattr(stacked, f), b) for f in stacked._fields))
    if isinstance(stacked, tuple):
        return tuple(_member(v, b) for v in stacked)
    return stacked[b]


def _members(stacked: Any, size: int) -> list[Any]:
    """Every member's value of ``stacked`` (:func:`_member` of each ``b``, made at once:
    a sweep's batch has hundreds of members)."""
    if isinstance(stacked, tuple):
        parts = [_members(v, size) for v in stacked]
        if hasattr(stacked, "_fields"):
            cls = type(stacked)
            return (
                [cls(*fields) for fields in zip(*parts, strict=True)]
                if parts
                else [cls() for _ in range(size)]
            )
        return (
            [tuple(fields) for fields in zip(*parts, strict=True)]
            if parts
            else [() for _ in range(size)]
        )
    return list(stacked)


def _check_variant(template: Block, block: Block) -> None:
    name = template.name
    if type(block) is not type(template):
        raise InputError(
            f"block '{name}': a member replaces {type(template).__name__} by "
            f"{type(block).__name__}; a batch varies parameters, not types"
        )
    if not isinstance(block, KernelBlock):
        raise InputError(f"block '{name}' has no kernels: it cannot run in a batch")
    if block.kernels() != template.kernels():  # type: ignore[attr-defined]
        raise InputError(f"block '{name}': a member's parameters change its kernels")
    if block.rate != template.rate:
        raise InputError(f"block '{name}': a member changes its rate")
    for a, b in ((template.in_ports, block.in_ports), (template.out_ports, block.out_ports)):
        if list(a) != list(b):
            raise InputError(f"block '{name}': a member's parameters change its ports")
        for key, p in a.items():
            q = b[key]
            if (p.feedthrough, p.derivative, p.depends) != (q.feedthrough, q.derivative, q.depends):
                raise InputError(f"block '{name}': a member changes port '{key}'")
            if q.declared[0] not in (None, p.width):
                raise InputError(
                    f"block '{name}': a member changes the width of port '{key}' "
                    f"({p.width} -> {q.declared[0]})"
                )


def _check_extrapolation(template: Block, block: Block, spec: RunSpec) -> None:
    """The batch fills the template's slopes: a member may not change whether a block
    extrapolates its inputs."""

    def mode(b: Block) -> str:
        return (b.extrapolation or spec.extrapolation) if b.uses_input_derivatives else "hold"

    if mode(block) != mode(template):
        raise InputError(
            f"block '{template.name}': a member changes its extrapolation "
            f"({mode(template)!r} -> {mode(block)!r})"
        )


def _prepare_member(
    template: KernelBlock, block: KernelBlock, h: float, args: Any
) -> tuple[Any, Any]:
    """Set up a member's replacement block like the template (whose arguments in the
    template run's context are ``args``) and return its ``(P, x0)``."""
    for a, b in ((template.in_ports, block.in_ports), (template.out_ports, block.out_ports)):
        for key, p in a.items():
            b[key].width, b[key].unit = p.width, p.unit
    block.setup()
    block.extrapolating = template.extrapolating
    P = block.kernel_params(h)
    x0 = np.ascontiguousarray(block.initial_state(), dtype=np.float64)
    if _layout(P) != _layout(args.P):
        raise InputError(
            f"block '{template.name}': a member's parameters change the types or dimensions "
            "of its kernel parameters"
        )
    if x0.shape != args.x0.shape:
        raise InputError(f"block '{template.name}': a member changes the size of its state")
    return P, x0


def _refuse_unbatchable(plan: Plan, hint: str = "") -> None:
    """InputError naming the blocks whose state is not ``P`` and ``x`` (see the module
    docstring: kernel blocks only)."""
    python = [b.name for b in plan.order if not isinstance(b, KernelBlock)]
    if python:
        raise InputError(
            f"a batch runs kernel blocks only; these blocks are Python: {', '.join(python)}" + hint
        )
    external = [b.name for b in plan.order if not getattr(b, "batchable", True)]
    if external:
        raise InputError(
            "a batch stacks the blocks' parameters and states; these blocks keep their "
            f"state outside them (an FMU instance): {', '.join(external)}" + hint
        )


def simulate_batch(
    diagram: Diagram,
    variants: Sequence[Variant],
    t_end: float | None = None,
    dt: float | None = None,
    scheme: str | None = None,
    *,
    t0: float | None = None,
    record: list[str] | None = None,
    decimation: int | None = None,
    extrapolation: str | None = None,
    algebraic_loops: str | None = None,
    parallel: bool = True,
    progress: Callable[[int, int], None] | None = None,
) -> BatchResults:
    """Run ``len(variants)`` members of ``diagram`` in one compiled simulation, from start
    to finish (a :class:`Batch` stepped to its end).

    Parameters
    ----------
    diagram
        The template: every block a kernel block.
    variants
        Per member, ``{block name: replacement block}`` (an empty mapping: the template).
    t_end, dt, scheme, t0, record, decimation, extrapolation, algebraic_loops
        As for :func:`~cosim.core.master.simulate`, the same for every member.
    parallel
        Run slices of the members side by side, a thread per core (the compiled loop
        releases the GIL); the threads end with each step.
    progress
        ``progress(k, n)`` between chunks of ticks.

    Returns
    -------
    BatchResults
        ``batch[b]`` the Results of member ``b`` (a failed member's is incomplete with its
        ``error``), ``batch.signal(name)`` a signal of every member, (B, N, width).

    Raises
    ------
    InputError
        A member that cannot be batched (names the block), a non-kernel block, a
        recording that does not fit in memory.
    """
    batch = Batch(
        diagram,
        variants,
        t_end,
        dt,
        scheme,
        t0=t0,
        record=record,
        decimation=decimation,
        extrapolation=extrapolation,
        algebraic_loops=algebraic_loops,
        parallel=parallel,
        progress=progress,
    )
    with batch:
        batch.step()
        return batch.results()


@dataclass
class BatchSnapshot:
    """A checkpoint of a :class:`Batch` (see :meth:`Batch.save_state`): copies of every
    member's buffers, states and parameter arrays; it restores only into the batch that
    saved it."""

    k: int  # the batch's next tick
    arrays: dict[str, NDArray[Any]] = field(repr=False)
    states: list[NDArray[np.float64]] = field(repr=False)
    params: list[NDArray[Any]] = field(repr=False)
    batch: object = field(default=None, repr=False, compare=False)  # its Batch's token


class Batch:
    """B members of one diagram, each a context of its own, computed by its compiled loop.

    Constructing it validates the settings and every member (the template run), stacks
    the members' parameters and states and makes their contexts; ``step(ticks)`` and
    ``run_until(t)`` compute every live member; ``results()`` is what was recorded so far
    (:class:`BatchResults`); ``member(b)`` is member ``b`` as a :class:`Run` of its own;
    ``save_state()`` / ``restore(snapshot)`` checkpoint and roll back every member;
    ``close()`` ends it (also the end of a ``with`` block). :meth:`from_run` starts the
    members from a run's present. ``batch.contexts[b]`` is member ``b``'s
    :class:`~cosim.core.context.Context` (views of its rows of ``batch.stack``; its
    kernel arguments keyed by the template's blocks, with the member's own ``P``).

    The arguments are those of :func:`simulate_batch`.

    >>> batch = Batch(diagram, [{"pid": pid} for pid in gains])
    >>> batch.step(300)                    # every member to t = 0.3 s
    >>> snap = batch.save_state()
    >>> alone = batch.member(2)            # member 2 as a Run, continued on its own
    >>> batch.step().results()[2]          # equals alone.step().results(), bit for bit
    """

    def __init__(
        self,
        diagram: Diagram,
        variants: Sequence[Variant],
        t_end: float | None = None,
        dt: float | None = None,
        scheme: str | None = None,
        *,
        t0: float | None = None,
        record: list[str] | None = None,
        decimation: int | None = None,
        extrapolation: str | None = None,
        algebraic_loops: str | None = None,
        parallel: bool = True,
        progress: Callable[[int, int], None] | None = None,
    ):
        if not variants:
            raise InputError("a batch needs at least one member")
        # the template run: validates everything, binds the template's ports and kernels
        template = Run(
            diagram,
            t_end,
            dt,
            scheme,
            t0=t0,
            record=record,
            decimation=decimation,
            engine="compiled",  # its loop computes the members (compiled at the first step)
            extrapolation=extrapolation,
            algebraic_loops=algebraic_loops,
        )
        try:
            self._set_up(template, variants, parallel, progress)
        except BaseException:
            template._terminate()
            raise

    @classmethod
    def from_run(
        cls,
        run: Run,
        variants: Sequence[Variant],
        *,
        parallel: bool = True,
        progress: Callable[[int, int], None] | None = None,
    ) -> Batch:
        """A batch whose members start from ``run``'s present: its tick, every block's
        state, the solvers' and slopes' memory and the records so far; member ``b``
        with the blocks of ``variants[b]`` (the rules of :func:`simulate_batch`). Member
        ``b`` equals ``run.fork(replace=variants[b])`` stepped alone, bit for bit; ``run``
        is not changed."""
        if run._closed or run.failure is not None:
            raise InputError("the run is closed (terminated): it cannot be forked")
        if not variants:
            raise InputError("a batch needs at least one member")
        _refuse_unbatchable(
            run.plan, "; fork the run once per member instead (run.fork(replace=...))"
        )
        snapshot = run.save_state()
        template = Run(run.diagram, **run._options, engine="compiled")
        template.replaced = list(run.replaced)
        batch = cls.__new__(cls)
        try:
            batch._set_up(template, variants, parallel, progress)
            batch._start_from(run, snapshot)
        except BaseException:
            template._terminate()
            raise
        return batch

    # ------------------------------------------------------------------ set-up

    def _set_up(
        self,
        run: Run,
        variants: Sequence[Variant],
        parallel: bool,
        progress: Callable[[int, int], None] | None,
    ) -> None:
        self.template = run
        self.parallel, self.progress = parallel, progress
        plan, spec = run.plan, run.spec
        _refuse_unbatchable(plan)
        self.plan, self.spec = plan, spec
        B = len(variants)
        self.size = B
        self.variants = [dict(v) for v in variants]
        known = run.diagram.blocks
        for v in variants:
            for name in v:
                if name not in known:
                    raise InputError(f"a batch member replaces unknown block '{name}'")
        # the memory of B recordings
        rows = spec.n // spec.decimation + 1
        need = float(B) * rows * max(run.cols.size, 1) * 8
        from cosim.core.master import available_memory

        limit = spec.memory_limit if spec.memory_limit is not None else available_memory() / 2
        if need > limit:
            raise InputError(
                f"a batch of {B} recordings would take {need / 1e9:.1f} GB, more than "
                f"{limit / 1e9:.1f} GB: run smaller batches, record fewer signals or every "
                "N-th tick"
            )
        self.blocks: list[KernelBlock] = [b for b in plan.order if isinstance(b, KernelBlock)]
        #: per kernel block (plan order): its stacked P, x and x0 (leading axis: members)
        self.P: list[Any] = []
        self.X: list[NDArray[np.float64]] = []
        X0: list[NDArray[np.float64]] = []
        # every member's run checks (check_run), as its single run has them: per block
        checks = {b.name: b.check_run(spec.dt) for b in self.blocks}
        self.warnings = [dict(checks) for _ in variants]
        for block in self.blocks:
            h = block.rate * spec.dt
            members_P, members_x = [], []
            args = run.ctx.kernel[block]
            for i, v in enumerate(variants):
                other = v.get(block.name)
                if other is None or other is block:
                    # the template's own P: stacking copies it, so every member still has
                    # its own scratch (no kernel_params per member)
                    P, x0 = args.P, args.x0
                else:
                    _check_variant(block, other)
                    _check_extrapolation(block, other, spec)
                    assert isinstance(other, KernelBlock)
                    P, x0 = _prepare_member(block, other, h, args)
                    try:
                        self.warnings[i][block.name] = other.check_run(spec.dt)
                    except CosimError as exc:  # its single run would refuse it
                        raise InputError(
                            f"block '{block.name}': a member cannot run: {exc}"
                        ) from None
                members_P.append(P)
                members_x.append(x0)
            try:
                self.P.append(_stack(members_P))
            except InputError as exc:  # a parameter numba's batch cannot stack: name it
                raise InputError(f"block '{block.name}': {exc}") from None
            X0.append(np.ascontiguousarray(np.stack(members_x)))
            self.X.append(X0[-1].copy())  # a run starts at x0 (initialize)
        #: the members' buffers, stacked; and every member's context (views of its rows)
        self.stack = ContextStack(run.ctx, B)
        members_P = [_members(P, B) for P in self.P]
        self.contexts: list[Context] = [
            self.stack.member(
                b,
                {
                    blk: (Ps[b], X[b], x0[b])
                    for blk, Ps, X, x0 in zip(self.blocks, members_P, self.X, X0, strict=True)
                },
            )
            for b in range(B)
        ]
        self.k = 0  # the batch's next tick (a failed member stays at its failure)
        self.wall = 0.0  # the batch's ticks' wall time
        self.base_wall = 0.0  # a forked batch: its run's wall time before the fork
        self.start = 0  # the tick the members started from (a fork's)
        self._loops: list[Any] | None = None  # per member, its caller of the loop
        self._kernel_blocks: Sequence[Block] = ()  # the loop's kernel blocks, in its order
        self._lent = False  # results hold views of the record
        self._closed = False
        self._token = object()

    def _start_from(self, run: Run, snapshot: Snapshot) -> None:
        """Every member takes ``run``'s present (``snapshot``, its records so far)."""
        k, m = snapshot.k, snapshot.m
        for ctx in self.contexts:
            ctx.set_buffers(snapshot.buffers)
            for block in self.blocks:
                state = snapshot.states.get(block.name)
                if state is not None:
                    ctx.kernel[block].x[:] = state
            ctx.rec[:m] = run.ctx.rec[:m]
            ctx.st[S_TICK], ctx.st[S_RECORDS] = k, m
            ctx.k, ctx.m = k, m
        self.k = self.start = k
        self.base_wall = run.wall

    # ------------------------------------------------------------------ stepping

    def __len__(self) -> int:
        return self.size

    @property
    def done(self) -> bool:
        """Whether every tick (k = 0 .. n) was computed (for every member still live)."""
        return self.k > self.spec.n

    @property
    def t(self) -> float:
        """The time of the next tick to compute."""
        return self.spec.t0 + self.k * self.spec.dt

    def _check_open(self) -> None:
        if self._closed:
            raise InputError("the batch is closed; start a new Batch")

    def _member_loops(self) -> list[Any]:
        """Per member, a caller of the single run's compiled loop (each keeps its own
        member's argument packs; generated and imported at the first step)."""
        if self._loops is None:
            from cosim.core import compiled

            run = self.template
            loop, code = compiled.compiled_loop(run.plan, run.jacobi, run.slopes is not None, set())
            self._kernel_blocks = code.kernel_blocks
            self._loops = [loop.copy() for _ in range(self.size)]
        return self._loops

    def _call(self, ctx: Context, k0: int, k1: int) -> tuple[Any, ...]:
        """The loop's arguments for member context ``ctx``, ticks ``k0`` to ``k1 - 1``
        (what the member's single run passes, :meth:`Run._chunk`)."""
        spec, run = self.spec, self.template
        args: list[Any] = []
        for block in self._kernel_blocks:
            a = ctx.kernel[block]
            args.extend((a.P, a.x, a.u, a.du, a.y, a.dy))
        return (
            k0, k1, spec.n, spec.t0, spec.dt, spec.decimation, ctx.st, ctx.sig, ctx.src,
            ctx.dsig, ctx.rec, run.cols, run.all_columns, ctx.grow,
            () if ctx.slopes is None else ctx.slopes, tuple(ctx.loops), *args,
        )  # fmt: skip

    def step(self, ticks: int | None = None) -> Batch:
        """Compute the next ``ticks`` ticks of every live member (default: to the end);
        returns the batch. A member that fails stops there, alone (``results()``)."""
        self._check_open()
        if ticks is not None and (
            isinstance(ticks, bool) or not isinstance(ticks, (int, np.integer)) or ticks < 0
        ):
            raise InputError(f"ticks must be an integer >= 0, got {ticks!r}")
        spec = self.spec
        stop = spec.n + 1 if ticks is None else min(self.k + int(ticks), spec.n + 1)
        if self.k >= stop:
            return self
        loops = self._member_loops()
        contexts = self.contexts
        slices = _slices(self.size, _threads(self.size) if self.parallel else 1)
        pool = ThreadPoolExecutor(len(slices)) if len(slices) > 1 else None
        wall = time.perf_counter()
        try:
            while self.k < stop:
                k0, k1 = self.k, min(self.k + CHUNK, stop)
                live = [b for b in range(self.size) if contexts[b].st[S_STATUS] == 0]
                if live and not loops[live[0]].compiled:
                    # compiled here, before any thread: its kernels on every core first
                    loops[live[0]].compile(self._call(contexts[live[0]], k0, k1))

                def compute(members: tuple[int, int], k0: int = k0, k1: int = k1) -> None:
                    for b in range(*members):
                        ctx = contexts[b]
                        if ctx.st[S_STATUS] == 0:  # a failed member stays at its failure
                            loops[b](*self._call(ctx, k0, k1))

                if pool is None:
                    compute(slices[0])
                else:  # the loop releases the GIL: the slices are computed side by side
                    for done in [pool.submit(compute, m) for m in slices]:
                        done.result()
                self.k = k1
                self._sync()
                if self.progress is not None:
                    self.progress(min(self.k, spec.n), spec.n)
        finally:
            self.wall += time.perf_counter() - wall
            if pool is not None:
                pool.shutdown()
        return self

    def run_until(self, t: float) -> Batch:
        """Compute every tick before time ``t`` (afterwards ``batch.t`` is the first tick
        time at or after ``t``, or the end); returns the batch."""
        if (
            isinstance(t, bool)
            or not isinstance(t, (int, float, np.integer, np.floating))
            or not (math.isfinite(t))
        ):
            raise InputError(f"t must be a finite time [s], got {t!r}")
        spec = self.spec
        steps = (float(t) - spec.t0) / spec.dt
        k = round(steps)
        if abs(steps - k) > 1e-9 * max(1.0, abs(steps)):
            k = math.ceil(steps)
        return self.step(max(0, min(k, spec.n + 1) - self.k))

    def _sync(self) -> None:
        """Every member's position from its row of ``st`` (a failed member's: its
        failure's tick)."""
        for ctx in self.contexts:
            ctx.k = int(ctx.st[S_TICK])
            ctx.m = int(ctx.st[S_RECORDS])

    # ------------------------------------------------------------------ failures

    def error(self, b: int) -> str | None:
        """Why member ``b`` stopped (the text its single run's SimulationError has), or
        None while it runs on."""
        run, st = self.template, self.contexts[b].st
        if st[S_STATUS] == 0:
            return None
        k, m = int(st[S_TICK]), int(st[S_RECORDS])
        t = run.spec.t0 + k * run.spec.dt
        if st[S_STATUS] == STATUS_LOOP:
            index = int(st[S_DETAIL])
            what = run._loop_failure(index, self.contexts[b].loops[index])
        elif st[S_STATUS] == STATUS_BLOCK:  # a kernel reported a failure in P.status
            what = self._block_failure(b, int(st[S_DETAIL]), int(st[S_PHASE]))
        else:
            col = int(st[S_DETAIL])
            what = run._non_finite_output(col, self.contexts[b].sig[col])
        return f"{what} at tick {k} (t = {t:.9g} s); {m} samples kept"

    def _block_failure(self, b: int, index: int, phase: int) -> str:
        """The single run's text for member ``b``'s block ``index`` (of ``plan.order``):
        its ``failure_message()`` read with the member's own ``P``."""
        template = self.plan.order[index]
        assert isinstance(template, KernelBlock)
        block = self.variants[b].get(template.name) or template
        assert isinstance(block, KernelBlock)
        saved = block.current_kernel_arguments()
        block.use_kernel_arguments(self.contexts[b].kernel[template])
        try:
            detail = block.failure_message()
        except Exception as exc:  # the message must not hide the failure
            detail = f"(its failure message raised {type(exc).__name__}: {exc})"
        finally:
            block.use_kernel_arguments(saved)
        return (
            f"block '{template.name}' failed in {'outputs' if phase == 0 else 'advance'}: {detail}"
        )

    # ------------------------------------------------------------------ results, members

    def results(self) -> BatchResults:
        """What every member recorded so far (a view of this moment: step on and call it
        again for more)."""
        self._lent = True
        return BatchResults(self)

    def _index(self, b: int) -> int:
        if isinstance(b, bool) or not isinstance(b, (int, np.integer)):
            raise InputError(f"a member is an index, got {b!r}")
        if not -self.size <= b < self.size:
            raise IndexError(f"member {b} of a batch of {self.size}")
        return int(b) % self.size

    def member(
        self,
        b: int,
        *,
        engine: str = "auto",
        observers: Sequence[Any] = (),
        chunk_seconds: float | None = None,
    ) -> Run:
        """Member ``b`` as a live :class:`Run` of its own: the template's diagram with the
        member's blocks, its context a copy of the member's (tick, states, records so
        far). It can be stepped, saved, forked and closed like any run, and equals the
        single run with the member's blocks, bit for bit; the batch is not changed.

        Raises InputError when the member stopped at a failure (its results say why).
        """
        self._check_open()
        b = self._index(b)
        error = self.error(b)
        if error is not None:
            raise InputError(f"member {b} stopped at a failure and cannot continue: {error}")
        ctx, run = self.contexts[b], self.template
        replace = {
            name: blk for name, blk in self.variants[b].items()
            if blk is not run.diagram.blocks.get(name)
        }  # fmt: skip
        child = Run(
            run.diagram,
            **run._options,
            engine=engine,  # type: ignore[arg-type]
            replace=replace or None,
            chunk_seconds=chunk_seconds,
        )
        child.replaced = sorted({*run.replaced, *child.replaced})
        states = {blk.name: ctx.kernel[blk].x.copy() for blk in self.blocks if blk.has_state}
        try:
            child._adopt(self.plan, ctx, Snapshot(ctx.k, ctx.m, ctx.buffers(), states), replace)
        except BaseException:
            child._terminate()
            raise
        child.wall = self.base_wall + self.wall / self.size
        for obs in observers:
            child.observe(obs)
        return child

    # ------------------------------------------------------------------ checkpoints

    def _param_arrays(self) -> list[NDArray[Any]]:
        """The array leaves of the stacked P (scratch and status; numbers are constant)."""
        from cosim.core import compiled

        return [a for P in self.P for a in compiled._leaves(P) if isinstance(a, np.ndarray)]

    def save_state(self) -> BatchSnapshot:
        """A checkpoint of every member: copies of the stacked buffers (each member's
        position and failure status among them), states and parameter arrays."""
        self._check_open()
        return BatchSnapshot(
            self.k,
            {name: a.copy() for name, a in self.stack.arrays().items()},
            [x.copy() for x in self.X],
            [a.copy() for a in self._param_arrays()],
            self._token,
        )

    def restore(self, snapshot: BatchSnapshot) -> Batch:
        """Roll every member back to ``snapshot`` (of this batch; a member that failed
        since runs again); the records after it are discarded. A restored batch replays
        bit for bit."""
        self._check_open()
        if snapshot.batch is not self._token:
            raise InputError(
                "the snapshot was saved by another batch: restore it in the batch that saved it"
            )
        for name, a in self.stack.arrays().items():
            a[...] = snapshot.arrays[name]
        for x, saved in zip(self.X, snapshot.states, strict=True):
            x[...] = saved
        for a, saved in zip(self._param_arrays(), snapshot.params, strict=True):
            a[...] = saved
        if self._lent:  # the replay rewrites rows that results handed out before show
            self.stack.rec = self.stack.rec.copy()
            for b, ctx in enumerate(self.contexts):
                ctx.rec = self.stack.rec[b]
            self._lent = False
        self.k = snapshot.k
        self._sync()
        return self

    # ------------------------------------------------------------------ the end

    def close(self) -> None:
        """End the batch (its template run's blocks are terminated); the members' Runs
        made by :meth:`member` live on."""
        if self._closed:
            return
        self._closed = True
        failure = self.template._terminate()
        if failure is not None:
            raise failure

    def __enter__(self) -> Batch:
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
            self._closed = True
            self.template._terminate()


def _threads(members: int) -> int:
    """The threads a parallel batch of ``members`` runs in: one per core it may use."""
    from cosim.core.forking import cores

    return max(1, min(members, cores()))


def _slices(members: int, parts: int) -> list[tuple[int, int]]:
    """``range(members)`` cut into ``parts`` contiguous slices ``(b0, b1)`` of sizes that
    differ by one at most."""
    edges = [members * i // parts for i in range(parts + 1)]
    return [(a, b) for a, b in itertools.pairwise(edges) if b > a]


def _frozen(ctx: Context) -> Context:
    """A shallow copy of a member's context that keeps what its results read as it is now
    (position, growth watch, loop statistics; the record rows so far are append-only)."""
    out = copy.copy(ctx)
    out.grow = ctx.grow.copy()
    out.loops = [w._replace(ist=w.ist.copy(), fst=w.fst.copy()) for w in ctx.loops]
    return out


class BatchResults:
    """The results of a batch: one member's :class:`Results` by index, or a signal of
    every member at once for vectorised metrics.

    ``batch.time`` (N,), ``batch.signal("arm.q")`` (B, N, 6) -- a member's rows past
    ``batch.samples[b]`` (a failed member's, or a batch stepped part of the way) are not
    meaningful; ``batch.complete`` and ``batch.errors`` say which -- and ``batch[b]`` the
    member's Results, made on demand, as the batch was when the results were taken.
    """

    def __init__(self, batch: Batch):
        self._batch = batch
        self.wall = batch.wall
        B, spec, run = batch.size, batch.spec, batch.template
        self.errors: list[str | None] = [batch.error(b) for b in range(B)]
        self._contexts = [_frozen(c) for c in batch.contexts]
        self._rec = batch.stack.rec
        self.samples = np.array([c.m for c in self._contexts])
        self.time = spec.t0 + np.arange(self._rec.shape[1]) * spec.decimation * spec.dt
        self.names = {name: (off, w) for name, off, w in run.recording.names}
        self.units = dict(run.recording.units)
        self.complete = [
            e is None and c.k > spec.n for e, c in zip(self.errors, self._contexts, strict=True)
        ]

    def __len__(self) -> int:
        return self._batch.size

    def signal(self, name: str) -> np.ndarray:
        """Every member's recorded ``"block.port"``: (B, N, width), read-only."""
        if name not in self.names:
            from cosim.errors import did_you_mean

            raise InputError(
                f"no recorded signal '{name}'{did_you_mean(name, self.names)}; recorded: "
                f"{', '.join(self.names)}"
            )
        off, w = self.names[name]
        view = self._rec[:, :, off : off + w]
        view.flags.writeable = False
        return view

    def __getitem__(self, b: int) -> Results:
        batch = self._batch
        b = batch._index(b)
        error = self.errors[b]
        # the template run read through member b's context: its results are the member's
        run = batch.template
        saved = (run.ctx, run.failure, run.warnings, run.wall)
        run.ctx = self._contexts[b]
        run.failure = None if error is None else SimulationError(error)
        run.warnings = [w for ws in batch.warnings[b].values() for w in ws]
        run.wall = batch.base_wall + self.wall / batch.size
        try:
            result = run.results()
        finally:
            run.ctx, run.failure, run.warnings, run.wall = saved
        meta = dict(result.metadata)
        meta["engine"] = "batch"
        meta["batch"] = {"member": b, "size": batch.size, "parallel": batch.parallel}
        if batch.start:
            meta["batch"]["forked_at_tick"] = batch.start
        meta["replaced"] = sorted({*run.replaced, *(
            n for n, blk in batch.variants[b].items() if blk is not run.diagram.blocks.get(n)
        )})  # fmt: skip
        return Results(
            result.time,
            result.data,
            self.names,
            units=self.units,
            metadata=meta,
            complete=result.complete,
            error=result.error,
        )
