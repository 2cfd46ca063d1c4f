"""Batched ensembles: B variants of one diagram in one compiled simulation.

A sweep over parameter values of kernel blocks does not need B diagrams, B plans and B
calls of the compiled loop from Python: the structure is the same, only the numbers in
the blocks' parameter tuples ``P`` and initial states differ. :func:`simulate_batch`
takes the diagram and, per member, the blocks that differ (built with the member's
parameters); it stacks every block's ``P`` and ``x`` along a leading batch axis, gives
every member its own signal, slope, loop and record buffers, and runs one generated
function that loops over the members (in parallel threads, ``numba.prange``) and calls
the diagram's compiled tick loop for each — the very function a single run calls, with
the member's views, so each member's results equal its single run bit for bit.

A member may replace any kernel block by another instance of the same type whose ports
(names, widths, feedthrough), kernels and parameter-tuple types are the same as the
template's (a different gain, mass, payload; not a different width or method); anything
else is an InputError naming the block, and the caller (the sweep) runs those members
one by one. A member that fails (a nan, a loop that does not converge) stops alone: its
Results are marked incomplete with the reason, the others run on.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from cosim.core import _tick
from cosim.core.block import Block, KernelBlock
from cosim.core.diagram import Diagram
from cosim.core.loopgen import (
    S_DETAIL,
    S_PHASE,
    S_RECORDS,
    S_STATUS,
    S_TICK,
    STATUS_BLOCK,
    STATUS_LOOP,
)
from cosim.core.master import Run, RunSpec
from cosim.core.results import Results
from cosim.errors import CosimError, InputError, SimulationError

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
    """Run ``len(variants)`` members of ``diagram`` in one compiled simulation.

    Parameters
    ----------
    diagram
        The template: every block a kernel block.
    variants
        Per member, ``{block name: replacement block}`` (an empty mapping: the template).
    t_end, dt, scheme, t0, record, decimation, extrapolation, algebraic_loops
        As for :func:`~cosim.core.master.simulate`, the same for every member.
    parallel
        Run members in parallel threads (``numba.prange``).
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
    if not variants:
        raise InputError("a batch needs at least one member")
    # the template run: validates everything, binds the template's ports and kernels
    run = Run(
        diagram,
        t_end,
        dt,
        scheme,
        t0=t0,
        record=record,
        decimation=decimation,
        engine="interpreted",
        extrapolation=extrapolation,
        algebraic_loops=algebraic_loops,
    )
    try:
        return _Batch(run, variants, parallel).execute(progress)
    finally:
        run._terminate()


class _Batch:
    def __init__(self, run: Run, variants: Sequence[Variant], parallel: bool):
        self.run, self.parallel = run, parallel
        plan, spec = run.plan, run.spec
        python = [b.name for b in plan.order if not isinstance(b, KernelBlock)]
        if python:
            raise InputError(
                f"a batch runs kernel blocks only; these blocks are Python: {', '.join(python)}"
            )
        external = [b.name for b in plan.order if not getattr(b, "batchable", True)]
        if external:
            raise InputError(
                "a batch stacks the blocks' parameters and states; these blocks keep their "
                f"state outside them (an FMU instance): {', '.join(external)}"
            )
        B = len(variants)
        self.B = B
        self.variants = variants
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
        self.P: list[Any] = []
        self.X: list[Any] = []
        # every member's run checks (check_run), as its single run has them: per block
        checks = {b.name: b.check_run(spec.dt) for b in self.blocks}
        self.warnings = [dict(checks) for _ in variants]
        for block in self.blocks:
            h = block.rate * spec.dt
            members_P, members_x = [], []
            for i, v in enumerate(variants):
                other = v.get(block.name)
                args = run.ctx.kernel[block]
                if other is None or other is block:
                    # the template's own P: stacking copies it, so every member still has
                    # its own scratch (no kernel_params per member)
                    P = args.P
                    x0 = args.x0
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
            self.P.append(_stack(members_P))
            self.X.append(np.ascontiguousarray(np.stack(members_x)))
        # per-member buffers of the master (the same layout as the template run's)
        self.ST = np.zeros((B, 6), dtype=np.int64)
        self.SIG = np.zeros((B, plan.width))
        self.SRC = np.zeros((B, plan.width)) if run.jacobi else self.SIG
        self.DSIG = np.zeros((B, plan.width))
        self.DU = np.zeros((B, plan.in_width))
        self.UPREV = np.zeros((B, plan.in_width))
        self.TEAR = np.zeros((B, plan.tear_width))
        self.REC = np.empty((B, rows, run.cols.size))
        self.GROW = np.tile(run.grow, (B, 1))
        slopes = run.slopes
        self.PRIMED = np.zeros((B, 0 if slopes is None else slopes.primed.size), dtype=np.int64)
        self.loops = [_stack([w] * B) for w in run.loops]

    def execute(self, progress: Callable[[int, int], None] | None) -> BatchResults:
        from cosim.core import compiled

        run, spec = self.run, self.run.spec
        fn = compiled.batch_loop(
            run.plan, run.jacobi, run.slopes is not None, self.P, self.parallel
        )
        slopes = run.slopes
        SL = (
            (np.zeros((0, 6), np.int64), np.zeros(0)) if slopes is None else (slopes.spec, slopes.h)
        )
        args: list[Any] = []
        for P in self.P:
            args += compiled._leaves(P)
        args += self.X
        for w in self.loops:
            args += list(w)[1:]
        wall = time.perf_counter()
        k = 0
        n = spec.n
        while k <= n:
            k1 = min(k + 65536, n + 1)
            fn(
                k, k1, n, spec.t0, spec.dt, spec.decimation, self.ST, self.SIG, self.SRC,
                self.DSIG, self.REC, run.cols, run.all_columns, self.GROW, SL[0], SL[1],
                self.DU, self.UPREV, self.PRIMED, self.TEAR, *args,
            )  # fmt: skip
            k = k1
            if progress is not None:
                progress(min(k, n), n)
        wall = time.perf_counter() - wall
        errors = [self._error(b) for b in range(self.B)]
        return BatchResults(self, errors, wall)

    def _error(self, b: int) -> str | None:
        run, st = self.run, self.ST[b]
        if st[S_STATUS] == 0:
            return None
        k, m = int(st[S_TICK]), int(st[S_RECORDS])
        t = run.spec.t0 + k * run.spec.dt
        if st[S_STATUS] == STATUS_LOOP:
            loop = run.plan.loops[int(st[S_DETAIL])]
            what = f"algebraic loop {loop.cycle} did not converge"
        elif st[S_STATUS] == STATUS_BLOCK:  # a kernel reported a failure in P.status
            what = self._block_failure(b, int(st[S_DETAIL]), int(st[S_PHASE]))
        else:
            port, channel = run.plan.port_at(int(st[S_DETAIL]))
            index = f"[{channel}]" if (port.width or 1) > 1 else ""
            value = self.SIG[b, int(st[S_DETAIL])]
            what = f"block '{port.block.name}' output '{port.name}{index}' is {value}"
        return f"{what} at tick {k} (t = {t:.9g} s); {m} samples kept"

    def _block_failure(self, b: int, index: int, phase: int) -> str:
        """The single run's text for member ``b``'s block ``index`` (of ``plan.order``):
        its ``failure_message()`` read with the member's own ``P``."""
        template = self.blocks[index]
        block = self.variants[b].get(template.name) or template
        assert isinstance(block, KernelBlock)
        saved = block.current_kernel_arguments()
        block.use_kernel_arguments(saved._replace(P=_member(self.P[index], b)))
        try:
            detail = block.failure_message()
        except Exception as exc:  # the message must not hide the failure
            detail = f"(its failure message raised {type(exc).__name__}: {exc})"
        finally:
            block.use_kernel_arguments(saved)
        return (
            f"block '{template.name}' failed in {'outputs' if phase == 0 else 'advance'}: {detail}"
        )


class BatchResults:
    """The results of a batch: one member's :class:`Results` by index, or a signal of
    every member at once for vectorised metrics.

    ``batch.time`` (N,), ``batch.signal("arm.q")`` (B, N, 6) — a failed member's rows
    after its failure are not meaningful: ``batch.samples[b]`` rows are (``batch.complete``
    and ``batch.errors`` say which) — and ``batch[b]`` the member's Results, made on
    demand.
    """

    def __init__(self, batch: _Batch, errors: list[str | None], wall: float):
        self._batch, self.errors, self.wall = batch, errors, wall
        run = batch.run
        spec = run.spec
        self.samples = np.array([int(st[S_RECORDS]) for st in batch.ST])
        self.time = spec.t0 + np.arange(batch.REC.shape[1]) * spec.decimation * spec.dt
        self.names = {name: (off, w) for name, off, w in run.recording.names}
        self.units = dict(run.recording.units)
        self.complete = [e is None for e in errors]

    def __len__(self) -> int:
        return self._batch.B

    def signal(self, name: str) -> np.ndarray:
        """Every member's recorded ``"block.port"``: (B, N, width), read-only."""
        if name not in self.names:
            from cosim.errors import did_you_mean

            raise InputError(
                f"no recorded signal '{name}'{did_you_mean(name, self.names)}; recorded: "
                f"{', '.join(self.names)}"
            )
        off, w = self.names[name]
        view = self._batch.REC[:, :, off : off + w]
        view.flags.writeable = False
        return view

    def __getitem__(self, b: int) -> Results:
        batch, run = self._batch, self._batch.run
        if not -batch.B <= b < batch.B:
            raise IndexError(f"member {b} of a batch of {batch.B}")
        b %= batch.B
        error = self.errors[b]
        run.rec, run.m = batch.REC[b], int(self.samples[b])
        run.k = run.spec.n + 1 if error is None else int(batch.ST[b, S_TICK])
        run.grow = batch.GROW[b]
        run.loops = [_tick.LoopWork(*(f[b] for f in w)) for w in batch.loops]
        run.wall = self.wall / batch.B
        run.failure = None if error is None else SimulationError(error)
        run.warnings = [w for ws in batch.warnings[b].values() for w in ws]
        result = run.results()
        meta = dict(result.metadata)
        meta["engine"] = "batch"
        meta["batch"] = {"member": b, "size": batch.B, "parallel": batch.parallel}
        return Results(
            result.time,
            result.data,
            self.names,
            units=self.units,
            metadata=meta,
            complete=error is None,
            error=error,
        )
