"""The tick loop, written once: generated from a plan, run by both engines.

:func:`loop_source` writes the master's tick loop (the pseudocode of
:mod:`cosim.core.master`) for one plan as Python source. The same source runs in both
engines:

* **interpreted** — executed by CPython: every kernel is called through a small compiled
  wrapper that takes the block's run arguments packed in one object
  (:mod:`cosim.core.argpack`: one pointer to unbox instead of a dozen arrays), every
  Python block directly; nothing is compiled per diagram (a wrapper per kernel, once);
* **compiled** — ``numba.njit``-compiled (and cached on disk, :mod:`cosim.core.compiled`)
  as a generator: kernels are fused into one machine-code loop, and at every call of a
  block without kernels the loop *yields* its site number; the master calls the block
  from Python and resumes the loop (about 0.1 µs a yield), so one Python block in a
  diagram costs its own time, not the whole diagram's interpretation.

The two differ only in bookkeeping (where the loop is, for error messages: the compiled
loop writes it to ``st``, the interpreted one leaves it to the traceback, whose line the
master maps to its node and phase): the calls,
their order and arguments, and the master's arithmetic (:mod:`cosim.core._tick`) are the
same, so the engines are bit-identical by construction. The loop's arguments::

    run(k0, k1, n, t0, dt, dec, st, sig, src, dsig, rec, cols, all_cols, grow, S, L,
        P_i, x_i, u_i, du_i, y_i, dy_i   for every kernel block i)

``st`` (int64) is where the loop is: ``[tick, records, node, phase, status, detail]``,
status 0 ok, 1 a non-finite signal (detail: its column), 2 an algebraic loop that did not
converge (detail: its index), 3 a kernel block reported a failure (detail: its index in
``plan.order``). ``S`` is the slope work (:class:`~cosim.core._tick.Slopes`) or ``()``,
``L`` the tuple of loop workspaces.

**Kernel blocks that can fail** (an FMU whose C function returns an error status) set
``reports_failures``: their ``P`` has a field ``status``, an int64 array whose element 0 a
kernel sets non-zero (and returns) when it fails; the loop checks it after every call of
that block's kernels and stops with status 3, and the master asks the block for the
message (:meth:`~cosim.core.block.KernelBlock.failure_message`). Kernels cannot raise
with details; this is the one channel from a kernel to the error message.

**Output groups of kernel blocks** with ``groups_by_dependency`` are computed by their
``group_output_kernel(t, P, x, u, y, dy, g)``, ``g`` the group's index (an int64
constant of the loop, so numba compiles the kernel once, not once per group).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from cosim.core.block import Block, KernelBlock
from cosim.core.diagram import Plan
from cosim.core.schedule import Loop, Node

#: st fields
S_TICK, S_RECORDS, S_NODE, S_PHASE, S_STATUS, S_DETAIL = range(6)
STATUS_OK, STATUS_NON_FINITE, STATUS_LOOP, STATUS_BLOCK = 0, 1, 2, 3


@dataclass
class Site:
    """A call of a block without kernels: what the master does when the loop yields it."""

    block: Block
    node: int  # index into plan.nodes (outputs) or -1 (advance)
    phase: str  # "outputs" or "advance"
    fn: Any = None  # bound per run


@dataclass
class LoopCode:
    """A generated loop's source and what it refers to."""

    source: str
    kernel_blocks: list[KernelBlock]  # in argument order
    kernel_names: dict[str, tuple[Any, str]]  # local name -> (kernel, "module:qualname")
    sites: list[Site] = field(default_factory=list)  # yield codes (compiled) / callables
    yields: bool = False  # compiled mode: the loop is a generator
    #: interpreted mode: line number of the source -> (node, phase) of that line
    where: dict[int, tuple[int, int]] = field(default_factory=dict)


def block_index(plan: Plan) -> dict[int, int]:
    """Position of every block in ``plan.order`` (the kernels' argument order)."""
    return {id(b): i for i, b in enumerate(plan.order)}


def loop_source(
    plan: Plan, *, compiled: bool, jacobi: bool, slopes: bool, python_blocks: set[int]
) -> LoopCode:
    """The tick loop of ``plan`` as source (see the module docstring).

    ``python_blocks``: ids of the blocks called from Python (no kernels, or forced).
    """
    g = _Gen(plan, compiled, jacobi, slopes, python_blocks)
    return g.code()


class _Gen:
    def __init__(
        self, plan: Plan, compiled: bool, jacobi: bool, slopes: bool, python_blocks: set[int]
    ):
        self.plan, self.compiled, self.jacobi, self.slopes = plan, compiled, jacobi, slopes
        self.python = python_blocks
        self.lines: list[str] = []
        self.sites: list[Site] = []
        self.kernels: dict[str, tuple[Any, str]] = {}
        self.kblocks = [
            b for b in plan.order if isinstance(b, KernelBlock) and id(b) not in python_blocks
        ]
        self.karg = {id(b): i for i, b in enumerate(self.kblocks)}
        self.node_index = {id(n): i for i, n in enumerate(plan.nodes)}
        self.constants: set[int] = set()  # int64 group indices the loop passes
        self.where: dict[int, tuple[int, int]] = {}  # line index -> (node, phase)
        self.node, self.phase = -1, 0

    # ---------------------------------------------------------------- emitting

    def emit(self, depth: int, text: str) -> None:
        if not self.compiled:  # where this line is, for the master's error messages
            self.where[len(self.lines)] = (self.node, self.phase)
        self.lines.append("    " * depth + text)

    def mark(self, depth: int, field_: str, value: int) -> None:
        """Bookkeeping of where the loop is: ``st[...] = value`` in the compiled loop
        (kernels cannot say where they failed); nothing in the interpreted one, where the
        master reads the failing line from the traceback (:attr:`LoopCode.where`)."""
        if field_ == "node":
            self.node = value
        else:
            self.phase = value
        if self.compiled:
            index = {"node": S_NODE, "phase": S_PHASE}[field_]
            self.emit(depth, f"st[{index}] = {value}")

    def due(self, block: Block, depth: int) -> int:
        if block.rate > 1:
            self.emit(depth, f"if k % {block.rate} == 0:")
            return depth + 1
        return depth

    def kernel(self, fn: Any, prefix: str, i: int) -> str:
        name = f"{prefix}_{i}"
        py = getattr(fn, "py_func", None)
        if py is None:
            raise TypeError(f"kernel {fn!r} is not a numba @njit function")
        self.kernels[name] = (fn, f"{py.__module__}:{py.__qualname__}")
        return name

    def operands(self, b: int, advance: bool = False) -> str:
        """Kernel block ``b``'s run arguments after ``t`` (and ``h``): the arrays in the
        compiled loop, the block's argument pack in the interpreted one (argpack.py)."""
        if not self.compiled:
            return f"A_{b}"
        return f"P_{b}, x_{b}, u_{b}, du_{b}" if advance else f"P_{b}, x_{b}, u_{b}, y_{b}, dy_{b}"

    def node_call(self, node: Node, depth: int) -> None:
        block = node.block
        i = self.node_index[id(node)]
        d = self.due(block, depth)
        self.mark(d, "node", i)
        if id(block) in self.python:
            self.call_python(block, i, "outputs", node, d)
            return
        assert isinstance(block, KernelBlock)
        b = self.karg[id(block)]
        group_kernel = block.group_kernel() if block.groups_by_dependency else None
        if group_kernel is not None:
            g = node.group.index
            self.constants.add(g)
            name = self.kernel(group_kernel, "grp", b)
            self.emit(d, f"{name}(t, {self.operands(b)}, G{g})")
        else:
            out, state_out, _ = block.kernels()
            calls = [(out, "out")]
            if state_out is not None and node.group.kind == "state":
                calls = [(state_out, "state_out")]
            elif state_out is not None and node.group.kind == "all":  # one kind of outputs
                calls = [(state_out, "state_out"), (out, "out")]
            for fn, prefix in calls:
                self.emit(d, f"{self.kernel(fn, prefix, b)}(t, {self.operands(b)})")
                self.check_failure(block, b, d)
            return
        self.check_failure(block, b, d)

    def check_failure(self, block: KernelBlock, b: int, depth: int) -> None:
        """After a call of a block that reports failures: stop when its status is set."""
        if block.reports_failures:
            self.emit(depth, f"if P_{b}.status[0] != 0:")
            self.fail(depth + 1, STATUS_BLOCK, str(self.plan.order.index(block)))

    def call_python(self, block: Block, node: int, phase: str, n: Node | None, d: int) -> None:
        code = len(self.sites)
        self.sites.append(Site(block, node, phase))
        if self.compiled:
            self.emit(d, f"yield {code}")
        elif phase == "outputs":
            self.emit(d, f"site_{code}(k, t)")
        else:
            h = f"{block.rate}.0 * dt" if block.rate > 1 else "dt"
            self.emit(d, f"site_{code}(k, t, {h})")

    def loop_step(self, loop: Loop, depth: int) -> None:
        j = loop.index
        self.emit(depth, f"loop_start(L[{j}])")
        self.emit(depth, "while True:")
        for node in loop.nodes:
            self.node_call(node, depth + 1)
        self.emit(depth + 1, f"status = loop_next(L[{j}], sig)")
        self.emit(depth + 1, "if status != 0:")
        self.emit(depth + 2, "break")
        self.emit(depth, "if status < 0:")
        self.fail(depth + 1, STATUS_LOOP, str(j))

    def fail(self, depth: int, status: int, detail: str) -> None:
        self.emit(depth, f"st[{S_TICK}] = k")
        self.emit(depth, f"st[{S_RECORDS}] = m")
        self.emit(depth, f"st[{S_STATUS}] = {status}")
        self.emit(depth, f"st[{S_DETAIL}] = {detail}")
        if not self.compiled:  # known here: where this exit is
            self.emit(depth, f"st[{S_NODE}] = {self.node}")
            self.emit(depth, f"st[{S_PHASE}] = {self.phase}")
        self.emit(depth, "return")

    # ---------------------------------------------------------------- the loop

    def code(self) -> LoopCode:
        plan = self.plan
        params = []
        for b in range(len(self.kblocks)):
            params.append(f"P_{b}, x_{b}, u_{b}, du_{b}, y_{b}, dy_{b}")
        args = (
            "k0, k1, n, t0, dt, dec, st, sig, src, dsig, rec, cols, all_cols, grow, S, L"
            + "".join(f", {p}" for p in params)
        )
        self.emit(0, f"def run({args}):")
        if not self.compiled:
            self.emit(1, "k = k0")
        self.emit(1, f"m = st[{S_RECORDS}]")
        d = 1
        self.emit(d, "for k in range(k0, k1):")
        d += 1
        self.emit(d, "t = t0 + k * dt")
        if self.compiled:
            self.emit(d, f"st[{S_TICK}] = k")
        self.mark(d, "phase", 0)
        for step in plan.schedule.steps:
            if isinstance(step, Loop):
                self.loop_step(step, d)
            else:
                self.node_call(step, d)
        if self.compiled:
            self.emit(d, "m2 = check_record(sig, rec, m, cols, all_cols, k % dec == 0, grow, k)")
        else:
            self.emit(d, "m2 = check_record_packed(MA, m, k % dec == 0, k)")
        self.emit(d, "if m2 < 0:")
        self.fail(d + 1, STATUS_NON_FINITE, "-1 - m2")
        self.emit(d, "m = m2")
        if self.compiled:
            self.emit(d, f"st[{S_RECORDS}] = m")
        self.emit(d, "if k < n:")
        d += 1
        if self.jacobi:
            self.emit(d, "copy_into(src, sig)")
        if self.slopes:
            self.emit(d, "fill_slopes(k, src, dsig, S)")
        self.mark(d, "phase", 1)
        advancing = False
        for block in plan.order:
            if not block.has_state:
                continue
            advancing = True
            dd = self.due(block, d)
            self.mark(dd, "node", -1 - plan.order.index(block))
            if id(block) in self.python:
                self.call_python(block, -1, "advance", None, dd)
                continue
            assert isinstance(block, KernelBlock)
            b = self.karg[id(block)]
            adv = block.kernels()[2]
            name = self.kernel(adv, "adv", b)
            h = f"{block.rate}.0 * dt" if block.rate > 1 else "dt"
            self.emit(dd, f"{name}(t, {h}, {self.operands(b, advance=True)})")
            self.check_failure(block, b, dd)
        if not advancing and not self.jacobi and not self.slopes:
            self.emit(d, "pass")
        self.emit(1, f"st[{S_TICK}] = k1")
        self.emit(1, f"st[{S_RECORDS}] = m")
        # the group indices as int64 values (a literal would make numba compile the group
        # kernel once per value)
        constants = [f"    G{g} = int64({g})" for g in sorted(self.constants)]
        self.lines[1:1] = constants
        shift = len(constants)
        where = {  # 1-based line numbers of the source, after the constants went in
            (i + shift if i >= 1 else i) + 1: w for i, w in self.where.items()
        }
        return LoopCode(
            "\n".join(self.lines) + "\n",
            self.kblocks,
            self.kernels,
            self.sites,
            yields=self.compiled and bool(self.sites),
            where=where,
        )
