"""A run's context: everything one run of a diagram changes (Drake's Context/System split).

The :class:`~cosim.core.diagram.Diagram` and its blocks are the *description* of a
system; a :class:`Context` is the state of one run of it: the master's signal, source,
derivative, slope and loop buffers, the record, where the run is (tick and records), the
loop solvers' work, each kernel block's run arguments ``(P, x, x0, u, du, y, dy)``, and
— while another run is computing — the saved state of every block that keeps its state
in its own attributes (a Python block) or outside the master's arrays (an FMU instance).
Any number of contexts of one diagram can be alive at once: every
:class:`~cosim.core.master.Run` owns one.

**Activation.** Blocks are shared by the contexts of their diagram, and user blocks read
``port.value`` and keep their state in attributes (``docs/writing-blocks.md``). Before
the master calls into any block it *activates* the run's context
(:meth:`Context.activate`): every port's ``value``, ``slope`` and ``dvalue`` views are
bound to this context's buffers, every kernel block's arguments are this context's, and
every block that keeps its state outside the context (:attr:`Block.state_outside_context`)
is moved over: if another live context was the last one it computed in, that context
receives the block's ``get_state()``, and this context's saved state goes back in with
``set_state()``. A block without ``get_state`` is moved only between runs that no longer
need it; a live run that lost a block's state so refuses to continue, naming the block.
Activation is a few attribute assignments per port and block, once per chunk of ticks
(and nothing at all when the context is already the active one): it costs no time per
tick, and the compiled loop takes this context's arrays as its arguments.
"""

from __future__ import annotations

import weakref
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from cosim.core import _tick
from cosim.core.block import Block, KernelArguments, KernelBlock, Port
from cosim.errors import InputError

if TYPE_CHECKING:
    from cosim.core.diagram import Plan

Array = NDArray[np.float64]


def _view_layout(plan: Plan) -> list[tuple[Port, str, int, int, int | None, bool]]:
    """Where every port's views are, once per plan: ``(port, buffer, lo, hi, slope
    offset or None, whether it has a derivative view)``; an output's value is in ``sig``
    (its derivative in ``dsig`` at the same columns), an input's in ``src`` or, torn by a
    loop, in ``tear`` (its slope in ``du``)."""
    known = plan.memo.get("context view layout")
    if known is not None:
        return known  # type: ignore[no-any-return]
    layout: list[tuple[Port, str, int, int, int | None, bool]] = []
    for block in plan.order:
        for port in block.out_ports.values():
            o = plan.out_offset[port]
            assert port.width is not None
            layout.append((port, "sig", o, o + port.width, None, port.derivative))
        for port in block.in_ports.values():
            col, width = plan.source[port]
            tear = plan.tear_offset.get(port)
            off = plan.in_offset[port]
            if tear is not None:
                layout.append((port, "tear", tear, tear + width, off, False))
            else:
                layout.append((port, "src", col, col + width, off, False))
    plan.memo["context view layout"] = layout
    return layout


class Context:
    """The state of one run of a plan (see the module docstring).

    Parameters
    ----------
    plan
        The diagram's execution plan: the buffers' layout.
    n_records
        Rows of the record.
    cols
        The signal column of every record column.
    growth_limit
        The growth watch's threshold.
    storage
        The buffers to use instead of new ones (``sig``, ``dsig``, ``du``, ``uprev``,
        ``tear``, ``rec``, ``grow``, ``st`` and ``all_columns``): a batch member's rows of
        a :class:`ContextStack`.
    """

    def __init__(
        self,
        plan: Plan,
        n_records: int,
        cols: NDArray[np.intp],
        growth_limit: float,
        storage: Mapping[str, Any] | None = None,
    ):
        self.plan = plan
        self.order: list[Block] = list(plan.order)
        if storage is None:
            storage = {
                "sig": np.zeros(plan.width),
                "dsig": np.zeros(plan.width),
                "du": np.zeros(plan.in_width),
                "uprev": np.zeros(plan.in_width),
                "tear": np.zeros(plan.tear_width),
                "rec": np.empty((n_records, cols.size)),
                "grow": np.array([growth_limit, 0.0, -1.0, -1.0, -1.0]),
                "st": np.zeros(6, dtype=np.int64),
                "all_columns": bool(np.array_equal(cols, np.arange(plan.width))),
            }
        self.sig = storage["sig"]
        self.src = self.sig  # the Jacobi scheme gives its inputs a buffer of their own
        self.dsig = storage["dsig"]
        self.du = storage["du"]
        self.uprev = storage["uprev"]
        self.tear = storage["tear"]
        self.cols = cols
        self.all_columns: bool = storage["all_columns"]
        self.rec = storage["rec"]
        self.grow = storage["grow"]
        self.st = storage["st"]
        self.slopes: _tick.Slopes | None = None
        self.loops: list[_tick.LoopWork] = []
        self.k = 0  # the next tick to compute
        self.m = 0  # records written
        self.lent = False  # Results hold views of rec
        #: port -> (value, slope, dvalue) views of this context's buffers
        self.views: list[tuple[Port, Array, Array, Array]] = []
        self.kernel: dict[Block, KernelArguments] = {}
        #: states of blocks that keep them outside the context, while another computes
        self.saved: dict[Block, Any] = {}
        #: blocks whose state this context lost (no get_state) -> why
        self.lost: dict[Block, str] = {}
        self.started: list[Block] = []  # blocks initialised in this context
        self.live = True  # False once terminated: its blocks' states are not kept
        self.ref = weakref.ref(self)

    # ------------------------------------------------------------------ binding

    def bind(
        self,
        jacobi: bool,
        extrapolating: Callable[[Block], bool],
        dt: float,
        loop_tolerance: float,
        loop_max_iterations: int,
        guard: Callable[[Block, str, Callable[[], Any]], Any],
    ) -> None:
        """Lay out every port's views, the slope table and loop workspaces, then every
        kernel block's arguments (built with this context active: ``P`` may hold the
        addresses of its views)."""
        plan = self.plan
        if jacobi:
            self.src = np.zeros(plan.width)
        rows: list[list[int]] = []
        steps: list[float] = []
        self.views = self._port_views()
        for block in self.order:
            slopes = extrapolating(block)
            if slopes:
                for port in block.in_ports.values():
                    col, width = plan.source[port]
                    off = plan.in_offset[port]
                    src_port, _ = plan.port_at(col)
                    exact = src_port.derivative and block.rate % src_port.block.rate == 0
                    rows.append([col, width, off, block.rate, int(exact), col])
                    steps.append(block.rate * dt)
            if isinstance(block, KernelBlock) or hasattr(block, "extrapolating"):
                block.extrapolating = slopes  # (a Python block may ask: an isolated FMU)
        if rows:
            self.slopes = _tick.Slopes(
                np.array(rows, dtype=np.int64).reshape(-1, 6),
                np.array(steps),
                self.du,
                self.uprev,
                np.zeros(len(rows), dtype=np.int64),
            )
        for loop in plan.loops:
            start = plan.tear_offset[loop.tears[0]]
            cols = np.concatenate(
                [
                    np.arange(plan.source[p][0], plan.source[p][0] + plan.source[p][1])
                    for p in loop.tears
                ]
            )
            self.loops.append(
                _tick.loop_work(
                    self.tear[start : start + loop.width],
                    cols,
                    loop_tolerance,
                    loop_max_iterations,
                )
            )
        self.activate()
        for block in self.order:
            if isinstance(block, KernelBlock):
                h = block.rate * dt
                self.kernel[block] = guard(
                    block, "setup", lambda b=block, h=h: b.make_kernel_arguments(h)
                )
                block.use_kernel_arguments(self.kernel[block])

    def _port_views(self) -> list[tuple[Port, Array, Array, Array]]:
        """Every port's ``(value, slope, dvalue)`` views of this context's buffers."""
        buffers = {"sig": self.sig, "src": self.src, "tear": self.tear}
        du, dsig = self.du, self.dsig
        empty = dsig[:0]
        return [
            (
                port,
                buffers[kind][lo:hi],
                empty if slope is None else du[slope : slope + hi - lo],
                empty if not dvalue else dsig[lo:hi],
            )
            for port, kind, lo, hi, slope, dvalue in _view_layout(self.plan)
        ]

    # ------------------------------------------------------------------ activation

    def is_active(self) -> bool:
        """Whether every block of the plan computes in this context now."""
        ref = self.ref
        return all(b.bound_context is ref for b in self.order)

    def activate(self) -> None:
        """Bind the ports and blocks to this context (see the module docstring).

        Raises InputError when this context lost a block's state to another run.
        """
        if self.lost:
            block, why = next(iter(self.lost.items()))
            raise InputError(
                f"block '{block.name}' cannot come back to this run: another run of its "
                f"diagram computed with it since, and its state cannot be kept ({why})"
            )
        if self.is_active():
            return
        for port, value, slope, dvalue in self.views:
            port.value = value
            port.slope = slope
            port.dvalue = dvalue
        for block in self.order:
            block.enter_context(self)
        for block, args in self.kernel.items():
            block.use_kernel_arguments(args)

    def holds(self, block: Block) -> bool:
        """Whether this context needs ``block``'s state kept when another takes it."""
        return self.live and block in self.started

    def release(self) -> None:
        """The run ended: its blocks' states need not be kept any more."""
        self.live = False
        self.saved.clear()

    # ------------------------------------------------------------------ copies

    def buffers(self) -> dict[str, Array]:
        """Copies of every buffer a checkpoint needs (the record is append-only)."""
        out = {
            "sig": self.sig.copy(),
            "src": self.src.copy(),
            "dsig": self.dsig.copy(),
            "du": self.du.copy(),
            "uprev": self.uprev.copy(),
            "tear": self.tear.copy(),
            "grow": self.grow.copy(),
        }
        if self.slopes is not None:
            out["primed"] = self.slopes.primed.copy()
        for i, w in enumerate(self.loops):
            out[f"loop{i}.guess"] = w.guess.copy()
            out[f"loop{i}.ist"] = w.ist.copy()
        return out

    def set_buffers(self, buffers: dict[str, Array]) -> None:
        """Copy ``buffers`` (from :meth:`buffers` of this or a like context) in place."""
        for name in ("sig", "src", "dsig", "du", "uprev", "tear", "grow"):
            getattr(self, name)[:] = buffers[name]
        if self.slopes is not None:
            self.slopes.primed[:] = buffers["primed"]
        for i, w in enumerate(self.loops):
            w.guess[:] = buffers[f"loop{i}.guess"]
            w.ist[:] = buffers[f"loop{i}.ist"]


class ContextStack:
    """The buffers of ``size`` contexts of one plan, stacked along a leading axis: the
    storage of a batch (:mod:`cosim.core.batch`).

    Row ``b`` of every array is member ``b``'s; :meth:`member` makes member ``b``'s
    :class:`Context`, whose buffers are views of its rows. So the diagram's compiled loop
    computes each member on its rows, as it computes a single run on its context's, the
    whole batch is checkpointed by copying the stacked arrays, and each member is still a
    context of its own: its buffers can be copied (:meth:`Context.buffers`) into a run,
    saved and put back.

    Parameters
    ----------
    template
        A bound context of the plan (a run's, before its first tick): the layout, the
        slope table, the loop solvers' settings and the first growth watch of every
        member.
    size
        The number of members.
    """

    def __init__(self, template: Context, size: int):
        plan = template.plan
        B = size
        self.template, self.size = template, size
        #: per kernel block: its port tuples' classes and its ports (found once)
        self._tuples: dict[Block, tuple[Any, ...]] = {}
        self.jacobi = template.src is not template.sig
        self.st = np.zeros((B, 6), dtype=np.int64)
        self.sig = np.zeros((B, plan.width))
        self.src = np.zeros((B, plan.width)) if self.jacobi else self.sig
        self.dsig = np.zeros((B, plan.width))
        self.du = np.zeros((B, plan.in_width))
        self.uprev = np.zeros((B, plan.in_width))
        self.tear = np.zeros((B, plan.tear_width))
        self.rec = np.empty((B, *template.rec.shape))
        self.grow = np.tile(template.grow, (B, 1))
        slopes = template.slopes
        self.primed = np.zeros((B, 0 if slopes is None else slopes.primed.size), dtype=np.int64)
        #: per algebraic loop, its solver's work arrays but the torn inputs
        #: (``LoopWork[1:]``), stacked
        self.loops: list[tuple[NDArray[Any], ...]] = [
            tuple(np.ascontiguousarray(np.stack([f] * B)) for f in w[1:]) for w in template.loops
        ]

    def member(self, b: int, kernel: Mapping[Block, tuple[Any, Array, Array]]) -> Context:
        """Member ``b``'s context: views of row ``b`` of every array; ``kernel`` gives
        every kernel block's ``(P, x, x0)`` in it (views of the stacked ones)."""
        t = self.template
        plan = t.plan
        storage = {
            "sig": self.sig[b],
            "dsig": self.dsig[b],
            "du": self.du[b],
            "uprev": self.uprev[b],
            "tear": self.tear[b],
            "rec": self.rec[b],
            "grow": self.grow[b],
            "st": self.st[b],
            "all_columns": t.all_columns,
        }
        ctx = Context(plan, t.rec.shape[0], t.cols, 0.0, storage=storage)
        if self.jacobi:
            ctx.src = self.src[b]
        ctx.views = ctx._port_views()
        if t.slopes is not None:
            ctx.slopes = t.slopes._replace(du=ctx.du, uprev=ctx.uprev, primed=self.primed[b])
        for loop, fields in zip(plan.loops, self.loops, strict=True):
            start = plan.tear_offset[loop.tears[0]]
            tear = ctx.tear[start : start + loop.width]
            ctx.loops.append(_tick.LoopWork(tear, *(f[b] for f in fields)))
        views = {v[0]: v for v in ctx.views}
        for block, (P, x, x0) in kernel.items():
            tuples = self._tuples.get(block)
            if tuples is None:
                assert isinstance(block, KernelBlock)
                ins, outs = block.kernel_ports()
                ders = tuple(p for p in outs if p.derivative)
                tuples = self._tuples[block] = (*block.port_tuples(), ins, outs, ders)
            In, Out, Der, ins, outs, ders = tuples
            ctx.kernel[block] = KernelArguments(
                P,
                x,
                x0,
                In(*(views[p][1] for p in ins)),
                In(*(views[p][2] for p in ins)),
                Out(*(views[p][1] for p in outs)),
                Der(*(views[p][3] for p in ders)),
            )
        return ctx

    def arrays(self) -> dict[str, NDArray[Any]]:
        """Every stacked array a checkpoint of the members needs, by name (the record is
        append-only: not among them)."""
        out: dict[str, NDArray[Any]] = {
            "st": self.st,
            "sig": self.sig,
            "dsig": self.dsig,
            "du": self.du,
            "uprev": self.uprev,
            "tear": self.tear,
            "grow": self.grow,
            "primed": self.primed,
        }
        if self.jacobi:
            out["src"] = self.src
        for j, fields in enumerate(self.loops):
            for i, f in enumerate(fields):
                out[f"loop{j}.{i}"] = f
        return out
