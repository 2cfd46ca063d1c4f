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
        P_pid, x_pid, u_pid, y_pid, dy_pid, ...   the arguments each kernel block uses,
        run0_Gain, ..., blocks0_axis, ..., RB, SB the runs' typed lists of packs and the
                                                  segments' packs (below), where their
                                                  calls are)

named after the blocks (``out_pid`` is block ``pid``'s output kernel, ``adv_servo`` the
advance kernel of ``servo``); only the arguments a block's kernels read are passed. A
compiled loop that yields takes each kernel block's argument pack instead, ``A_pid``
(:attr:`LoopCode.packs`), and calls ``out_pid(t, A_pid.P, A_pid.x, ...)``.
``st`` (int64) is where the loop is: ``st[S_TICK], st[S_RECORDS], st[S_NODE],
st[S_PHASE], st[S_STATUS], st[S_DETAIL]``, the status ``OK``, ``NON_FINITE`` (detail: the
column), ``LOOP_FAILED`` (detail: the loop's index) or ``BLOCK_FAILED`` (detail: the
block's index in ``plan.order``); the generated module defines these names. ``S`` is the
slope work (:class:`~cosim.core._tick.Slopes`) or ``()``, ``L`` the tuple of loop
workspaces. The master passes every kernel block's ``(P, x, u, du, y, dy)`` in
``kernel_blocks`` order; :attr:`LoopCode.arguments` says which of them the loop takes.

**Runs** (compiled loop only): like calls — the same kernels on arguments of the same
types at the same rate (a chain of Gain blocks, a bank of PIDs) — are made by one loop
over a typed list (``numba.typed.List``) of the blocks' argument packs
(:class:`~cosim.core.argpack.KernelArgs`)::

    for j, A in enumerate(run0_Gain):  # a run of Gain blocks
        st[S_NODE] = RB[0][j]
        out_Gain(t, A.P, A.x, A.u, A.y, A.dy)

whatever the order the blocks were declared in: the calls the schedule leaves
independent are first reordered so that like calls come together (:func:`regroup`; the
order of independent computations changes no number), then cut (:func:`patterns`) into
runs of at least :data:`RUN_MIN` like calls and repeated patterns of groups of like calls
(Gain, Sum, Gain, Sum, ...: one loop over the repetitions whose body has a loop per
group, each group's packs one list, read in call order through an iterator)::

    I0 = iter(run1_Gain_Sum[0])
    I1 = iter(run1_Gain_Sum[1])
    for j in range(len(RB[1][0])):  # a pattern of (Gain, Sum) blocks, repeated
        for q in range(RB[1][0].shape[1]):
            A = next(I0)
            st[S_NODE] = RB[1][0][j, q]
            out_Gain(t, A.P, A.x, A.u, A.y, A.dy)
        for q in range(RB[1][1].shape[1]):
            A = next(I1)
            ...

The source names no member and no count (where each call is, for error messages, is the
data ``RB``, int64 arrays; in a loop with runs or segments, where each call alone is too,
``st[S_NODE] = NB[i]``, as a literal would move with the length of a run before it), and
a list's numba type does not carry its length: the loop's source, its numba signature
and so its compilation grow with the block types, not the blocks, and a diagram whose
runs differ only in length calls the loop already compiled (in the process, and from
numba's disk cache in another). A list is iterated, never indexed (``enumerate``,
``next``: the cost of a tuple's element, where indexing a typed list costs ten times
more). Runs and segments are made for the compiled loop (``signatures`` given; a batch
calls the same loop for each of its members). Blocks that report failures or compute
output groups
by dependency (FMUs), Python blocks and algebraic loops are always called one by one, in
their order, and nothing moves across a Python block's call.

**Segments** (compiled loop only): consecutive calls of one subsystem's blocks
(:func:`cosim.core.subsystem.subsystem_of`) are made by a function of their own
(:class:`Segment`), whose source is the subsystem's structure only and which numba caches
apart from the loops that call it (:mod:`cosim.core.compiled`). Within a subsystem the
regrouping brings like calls together too, and the segment makes them as runs (the same
loops, over its argument ``A[i]``): its source, and so its cache entry, does not depend
on how many like blocks the subsystem has.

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

import heapq
import itertools
from collections.abc import Callable, Hashable, Mapping
from dataclasses import dataclass, field, replace
from typing import Any

from cosim.core.block import Block, KernelBlock
from cosim.core.diagram import Plan
from cosim.core.schedule import Loop, Node
from cosim.core.subsystem import subsystem_of

#: st fields
S_TICK, S_RECORDS, S_NODE, S_PHASE, S_STATUS, S_DETAIL = range(6)
STATUS_OK, STATUS_NON_FINITE, STATUS_LOOP, STATUS_BLOCK = 0, 1, 2, 3
#: the names the generated source uses for them (defined in the generated module)
CONSTANTS: dict[str, int] = {
    "S_TICK": S_TICK,
    "S_RECORDS": S_RECORDS,
    "S_NODE": S_NODE,
    "S_PHASE": S_PHASE,
    "S_STATUS": S_STATUS,
    "S_DETAIL": S_DETAIL,
    "OK": STATUS_OK,
    "NON_FINITE": STATUS_NON_FINITE,
    "LOOP_FAILED": STATUS_LOOP,
    "BLOCK_FAILED": STATUS_BLOCK,
}
_ST = {v: k for k, v in CONSTANTS.items() if k.startswith("S_")}
_STATUS = {
    STATUS_NON_FINITE: "NON_FINITE",
    STATUS_LOOP: "LOOP_FAILED",
    STATUS_BLOCK: "BLOCK_FAILED",
}
#: the fields of a block's run arguments, in the order the master passes them
FIELDS = ("P", "x", "u", "du", "y", "dy")
_OUT_FIELDS = ("P", "x", "u", "y", "dy")
_ADV_FIELDS = ("P", "x", "u", "du")
#: the fewest consecutive calls the compiled loop makes a run of
RUN_MIN = 4


@dataclass
class Site:
    """A call of a block without kernels: what the master does when the loop yields it."""

    block: Block
    node: int  # index into plan.nodes (outputs) or -1 (advance)
    phase: str  # "outputs" or "advance"
    fn: Any = None  # bound per run


@dataclass(frozen=True)
class KernelRef:
    """A kernel the loop calls under a local name."""

    kernel: Any
    ref: str  # "module:qualname"
    kind: str  # "out", "state_out", "adv" or "grp"
    block: int  # index in kernel_blocks of the (first) block it is called for


@dataclass(frozen=True)
class Run:
    """Like calls made by one loop over typed lists of argument packs (see the module
    docstring). ``period`` 1: ``counts[0]`` calls of the same kernels, one list of a pack
    per call. ``period`` p > 1: a pattern of p groups of like calls (group i: ``counts[i]``
    calls of ``calls[i]``) repeated; a tuple of one list per group, of the group's packs
    of every repetition in call order. ``period`` 0 (a segment's call made alone): one
    call, its pack itself. A list's numba type does not carry its length: runs that differ
    in length only have the same type, and the loop is compiled once for them."""

    name: str  # the argument's (or a segment's part's) name in the source
    members: tuple[int, ...]  # indices in kernel_blocks, in call order
    calls: tuple[tuple[tuple[Any, str], ...], ...]  # per group: its (kernel, kind) calls
    counts: tuple[int, ...]  # per group: its calls per repetition (a call alone: ())
    nodes: tuple[int, ...]  # st[S_NODE] of each member's call (advance: -1 - order index)
    classes: tuple[str, ...] = ()  # per group: the blocks' class (the kernels' names)
    rates: tuple[int, ...] = ()  # per group: the blocks' rate

    @property
    def period(self) -> int:
        return len(self.counts)

    @property
    def makers(self) -> tuple[tuple[Any, str], ...]:
        """Per group, the first kernel called (its wrapper module makes the packs)."""
        return tuple(c[0] for c in self.calls)

    def groups(self, values: list[Any]) -> list[list[Any]]:
        """``values`` (one per member, in call order) per group, each in call order: a
        pattern's group i holds its calls of every repetition."""
        if self.period <= 1:
            return [list(values)]
        out: list[list[Any]] = [[] for _ in self.counts]
        i = 0
        while i < len(values):
            for g, c in enumerate(self.counts):
                out[g] += values[i : i + c]
                i += c
        return out


@dataclass(frozen=True)
class Segment:
    """Consecutive calls of one subsystem's blocks, made by a function of their own
    (``source``, module-level names: ``segment`` and its kernels) that the loop calls as
    ``name(t, dt, k, st, arg, SB[i])``: ``arg`` the tuple of its parts' packs (a call
    alone: its pack; a run of like calls: the run's typed lists, :class:`Run`), ``SB[i]``
    where each call is (``st[S_NODE]``), per part. The source names no block, no parameter
    value, no wiring and no count of like blocks (the packs carry them): subsystems of the
    same structure share it, whatever the length of their runs, and numba caches it apart
    from the loops that call it."""

    name: str  # the function's local name in the loop
    arg: str  # the loop's argument holding the packs
    members: tuple[int, ...]  # indices in kernel_blocks, in call order
    parts: tuple[Run, ...]  # its calls alone (period 0) and runs, in call order
    source: str  # the segment function
    kernels: dict[str, KernelRef]  # its local names -> kernels

    @property
    def nodes(self) -> tuple[int, ...]:
        """``st[S_NODE]`` of each call, in call order (advance: -1 - order index)."""
        return tuple(n for p in self.parts for n in p.nodes)


@dataclass
class LoopCode:
    """A generated loop's source and what it refers to."""

    source: str
    kernel_blocks: list[KernelBlock]  # the master passes their arguments in this order
    kernel_names: dict[str, KernelRef]  # local name -> kernel
    sites: list[Site] = field(default_factory=list)  # yield codes (compiled) / callables
    yields: bool = False  # compiled mode: the loop is a generator
    #: interpreted mode: line number of the source -> (node, phase) of that line
    where: dict[int, tuple[int, int]] = field(default_factory=dict)
    #: the loop's arguments after ``L``: ``(block, field)`` (indices in kernel_blocks and
    #: FIELDS) of a block argument, or a run's or segment's name (then ``RB``, ``SB`` and
    #: ``NB``, when there are runs or segments)
    arguments: list[tuple[int, int] | str] = field(default_factory=list)
    runs: list[Run] = field(default_factory=list)
    segments: list[Segment] = field(default_factory=list)
    #: a loop with runs or segments: where its calls alone are (``st[S_NODE]``, a failing
    #: block's ``st[S_DETAIL]``), the int64 array ``NB`` it takes last; literals in the
    #: source would change with the length of any run before them (None: literals)
    places: list[int] | None = None
    #: a compiled loop that yields: the kernel blocks (indices in kernel_blocks) whose
    #: argument pack it takes, ``A_<block>``, in place of their arrays (see ``_Gen``)
    packs: list[int] = field(default_factory=list)


def block_index(plan: Plan) -> dict[int, int]:
    """Position of every block in ``plan.order`` (the kernels' argument order)."""
    return {id(b): i for i, b in enumerate(plan.order)}


def loop_source(
    plan: Plan,
    *,
    compiled: bool,
    jacobi: bool,
    slopes: bool,
    python_blocks: set[int],
    signatures: Mapping[int, Hashable] | None = None,
) -> LoopCode:
    """The tick loop of ``plan`` as source (see the module docstring).

    ``python_blocks``: ids of the blocks called from Python (no kernels, or forced).
    ``signatures``: the types of every kernel block's arguments, by block id (compiled
    loop: blocks of equal signatures may form runs); None: no runs.
    """
    code = _Gen(plan, compiled, jacobi, slopes, python_blocks, signatures).code()
    places, packed = bool(code.runs or code.segments), code.yields
    if places or packed:  # where its calls alone are: data (LoopCode.places); packs (_Gen)
        code = _Gen(plan, compiled, jacobi, slopes, python_blocks, signatures, places, packed)
        code = code.code()
    return code


class _Gen:
    def __init__(
        self,
        plan: Plan,
        compiled: bool,
        jacobi: bool,
        slopes: bool,
        python_blocks: set[int],
        signatures: Mapping[int, Hashable] | None,
        places: bool = False,
        packed: bool = False,
    ):
        self.plan, self.compiled, self.jacobi, self.slopes = plan, compiled, jacobi, slopes
        #: where the calls alone are (``st[S_NODE]``, a failing block's ``st[S_DETAIL]``),
        #: as the loop's data ``NB`` rather than literals (None: literals)
        self.places: list[int] | None = [] if places else None
        #: a compiled loop that yields (a generator) takes each kernel block's argument
        #: pack (:class:`~cosim.core.argpack.KernelArgs`, one pointer) and calls its
        #: kernels with the pack's fields, not its arrays: numba keeps a generator's
        #: arguments in one aggregate, whose machine code LLVM selects in time that grows
        #: much faster than the number of fields (11 s for a 5-block loop with one
        #: Python block and its 45 arrays, 1.7 s for the same loop without the yield)
        self.packed = packed
        self.python = python_blocks
        self.signatures = signatures if compiled else None
        self.lines: list[str] = []
        self.sites: list[Site] = []
        self.kernels: dict[str, KernelRef] = {}
        self.kblocks = [
            b for b in plan.order if isinstance(b, KernelBlock) and id(b) not in python_blocks
        ]
        self.karg = {id(b): i for i, b in enumerate(self.kblocks)}
        self.order_index = block_index(plan)
        self.node_index = {id(n): i for i, n in enumerate(plan.nodes)}
        self.constants: set[int] = set()  # int64 group indices the loop passes
        self.where: dict[int, tuple[int, int]] = {}  # line index -> (node, phase)
        self.node, self.phase = -1, 0
        self.used: dict[int, set[str]] = {}  # kernel block -> the fields its calls read
        self.runs: list[Run] = []
        self.segments: list[Segment] = []

    # ---------------------------------------------------------------- emitting

    def emit(self, depth: int, text: str) -> None:
        if not self.compiled:  # where this line is, for the master's error messages
            self.where[len(self.lines)] = (self.node, self.phase)
        self.lines.append("    " * depth + text)

    def mark(self, depth: int, field_: str, value: int | str) -> None:
        """Bookkeeping of where the loop is: ``st[...] = value`` in the compiled loop
        (kernels cannot say where they failed); nothing in the interpreted one, where the
        master reads the failing line from the traceback (:attr:`LoopCode.where`)."""
        if isinstance(value, int):
            if field_ == "node":
                self.node = value
            else:
                self.phase = value
        if self.compiled:
            index = {"node": "S_NODE", "phase": "S_PHASE"}[field_]
            if field_ == "node" and isinstance(value, int):
                value = self.place(value)
            self.emit(depth, f"st[{index}] = {value}")

    def place(self, value: int) -> str:
        """``value`` (a node or a block's index) as the loop reads it: the literal, or an
        element of ``NB`` (a loop with runs: its source then does not depend on how many
        calls its runs make before this one)."""
        if self.places is None:
            return str(value)
        self.places.append(value)
        return f"NB[{len(self.places) - 1}]"

    def due(self, block: Block, depth: int) -> int:
        if block.rate > 1:
            self.emit(depth, f"if k % {block.rate} == 0:")
            return depth + 1
        return depth

    def kernel(self, fn: Any, kind: str, owner: str, b: int) -> str:
        """The local name of kernel ``fn`` called for ``owner`` (a block or a run)."""
        py = getattr(fn, "py_func", None)
        if py is None:
            raise TypeError(f"kernel {fn!r} is not a numba @njit function")
        ref = f"{py.__module__}:{py.__qualname__}"
        name, n = f"{kind}_{owner}", 1
        while name in self.kernels and self.kernels[name].ref != ref:
            n += 1
            name = f"{kind}_{owner}_{n}"
        self.kernels.setdefault(name, KernelRef(fn, ref, kind, b))
        return name

    def operands(self, b: int, names: tuple[str, ...]) -> str:
        """Kernel block ``b``'s run arguments ``names`` after ``t`` (and ``h``): the
        arrays in the compiled loop, the block's argument pack in the interpreted one
        (argpack.py: its compiled wrapper unpacks it)."""
        self.used.setdefault(b, set()).update(names)
        block = self.kblocks[b].name
        if not self.compiled:
            return f"A_{block}"
        if self.packed:
            return ", ".join(f"A_{block}.{f}" for f in names)
        return ", ".join(f"{f}_{block}" for f in names)

    def output_calls(self, block: KernelBlock, node: Node) -> list[tuple[Any, str]]:
        """``(kernel, kind)`` of the calls that compute ``node``'s outputs."""
        out, state_out, _ = block.kernels()
        if state_out is not None and node.group.kind == "state":
            return [(state_out, "state_out")]
        if state_out is not None and node.group.kind == "all":  # one kind of outputs
            return [(state_out, "state_out"), (out, "out")]
        return [(out, "out")]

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
            name = self.kernel(group_kernel, "grp", block.name, b)
            self.emit(d, f"{name}(t, {self.operands(b, _OUT_FIELDS)}, G{g})")
            self.check_failure(block, b, d)
            return
        for fn, kind in self.output_calls(block, node):
            name = self.kernel(fn, kind, block.name, b)
            self.emit(d, f"{name}(t, {self.operands(b, _OUT_FIELDS)})")
            self.check_failure(block, b, d)

    def check_failure(self, block: KernelBlock, b: int, depth: int) -> None:
        """After a call of a block that reports failures: stop when its status is set."""
        if block.reports_failures:
            if self.compiled:
                self.emit(depth, f"if {self.operands(b, ('P',))}.status[0] != 0:")
            else:  # the status array itself (bound by the interpreted loop)
                self.emit(depth, f"if status_{block.name}[0] != 0:")
            self.fail(depth + 1, STATUS_BLOCK, self.place(self.order_index[id(block)]))

    def call_python(self, block: Block, node: int, phase: str, n: Node | None, d: int) -> None:
        code = len(self.sites)
        self.sites.append(Site(block, node, phase))
        if self.compiled:
            self.emit(d, f"yield {code}  # {block.name}.{phase}")
        elif phase == "outputs":
            self.emit(d, f"site_{code}(k, t)  # {block.name}.outputs")
        else:
            h = f"{block.rate}.0 * dt" if block.rate > 1 else "dt"
            self.emit(d, f"site_{code}(k, t, {h})  # {block.name}.advance")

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
        self.emit(depth, "st[S_TICK] = k")
        self.emit(depth, "st[S_RECORDS] = m")
        self.emit(depth, f"st[S_STATUS] = {_STATUS[status]}")
        self.emit(depth, f"st[S_DETAIL] = {detail}")
        if not self.compiled:  # known here: where this exit is
            self.emit(depth, f"st[S_NODE] = {self.node}")
            self.emit(depth, f"st[S_PHASE] = {self.phase}")
        self.emit(depth, "return")

    # ---------------------------------------------------------------- runs

    def run_key(self, block: Block, calls: tuple[Any, ...]) -> Hashable | None:
        """What the calls of one position of a run share (None: the block is called on
        its own, where the schedule put it)."""
        if self.signatures is None or id(block) in self.python:
            return None
        if not isinstance(block, KernelBlock):
            return None
        if block.reports_failures or block.groups_by_dependency:
            return None
        sig = self.signatures.get(id(block))
        if sig is None:
            return None
        return (calls, block.rate, sig)

    def node_key(self, step: Any) -> Hashable | None:
        if not isinstance(step, Node) or not isinstance(step.block, KernelBlock):
            return None
        if id(step.block) in self.python:
            return None
        calls = tuple((fn, kind) for fn, kind in self.output_calls(step.block, step))
        return self.run_key(step.block, calls)

    def output_dependencies(self, steps: list[Any]) -> list[set[int]]:
        """For every step, the earlier steps it must follow: those computing the outputs
        its nodes read this tick (none under Jacobi, where every input reads the previous
        tick's copy), the block's own earlier output group, and the last call of a Python
        block before it (every step before such a call stays before it)."""
        plan = self.plan
        owner = [-1] * plan.width  # signal column -> the step computing it
        last_of_block: dict[int, int] = {}
        deps: list[set[int]] = [set() for _ in steps]
        for i, step in enumerate(steps):
            for node in step.nodes if isinstance(step, Loop) else [step]:
                for port in node.group.ports:
                    o = plan.out_offset[port]
                    owner[o : o + (port.width or 0)] = [i] * (port.width or 0)
                prior = last_of_block.get(id(node.block))
                if prior is not None and prior != i:
                    deps[i].add(prior)
                last_of_block[id(node.block)] = i
        # a Python block's call is a barrier: its outputs() may read more than its groups
        # declare, as the schedule's order let it (nothing moves across it)
        barrier = -1
        for i, step in enumerate(steps):
            if isinstance(step, Node) and id(step.block) in self.python:
                deps[i].update(range(barrier + 1, i))
                barrier = i
            elif barrier >= 0:
                deps[i].add(barrier)
        if self.jacobi:
            return deps
        for i, step in enumerate(steps):
            for node in step.nodes if isinstance(step, Loop) else [step]:
                for port in node.group.depends:
                    read = plan.source.get(port)
                    if read is None or port in plan.tear_offset:
                        continue
                    col, width = read
                    deps[i].update(c for c in set(owner[col : col + width]) if c != i)
        return deps

    def make_run(self, name: str, items: list[Any], counts: tuple[int, ...], advance: bool) -> Run:
        """The :class:`Run` of ``items`` (``counts``: the calls of each group of the
        pattern; ``()``: one call alone, in a segment)."""
        blocks = [_block(s) for s in items]
        members = tuple(self.karg[id(b)] for b in blocks)
        firsts = [sum(counts[:i]) for i in range(len(counts))] or [0]  # each group's first
        if advance:
            calls = [((blocks[f].kernels()[2], "adv"),) for f in firsts]
            nodes = tuple(-1 - self.order_index[id(b)] for b in blocks)
        else:
            calls = [tuple(self.output_calls(items[f].block, items[f])) for f in firsts]
            nodes = tuple(self.node_index[id(s)] for s in items)
        classes = tuple(type(blocks[f]).__name__ for f in firsts)
        rates = tuple(blocks[f].rate for f in firsts)
        return Run(name, members, tuple(calls), counts, nodes, classes, rates)

    def run(self, items: list[Any], counts: tuple[int, ...], d: int, advance: bool) -> None:
        """One loop over the typed lists of the argument packs of the blocks of
        ``items`` (``counts``: the calls of each group of the pattern; see :class:`Run`)."""
        r = len(self.runs)
        run = self.make_run("", items, counts, advance)
        run = replace(run, name=f"run{r}_{'_'.join(dict.fromkeys(run.classes))}")
        self.runs.append(run)
        self.node = run.nodes[0]
        # no block names here: a diagram whose runs differ in length only reuses the loop
        run_lines(run, run.name, f"RB[{r}]", "A", advance, self.kernel, self.emit, d)

    def grouped(
        self, items: list[Any], keys: list[Hashable | None], deps: list[set[int]]
    ) -> list[tuple[list[Any], tuple[int, ...] | str]]:
        """``items`` reordered (:func:`regroup`: a subsystem's calls together, then like
        calls together) and cut into segments of one subsystem's calls ``(items, name)``,
        runs (:func:`patterns`) ``(items, counts)`` and single calls ``(items, ())``."""
        subs = [
            subsystem_of(_block(it)) if k is not None else None
            for it, k in zip(items, keys, strict=True)
        ]
        order = regroup(keys, deps, subs)
        items = [items[i] for i in order]
        keys = [keys[i] for i in order]
        subs = [subs[i] for i in order]
        out: list[tuple[list[Any], tuple[int, ...] | str]] = []

        def starts_segment(j: int) -> bool:
            return j + 1 < len(items) and subs[j] is not None and subs[j + 1] == subs[j]

        i = 0
        while i < len(items):
            j = i
            while j < len(items) and subs[j] is not None and subs[j] == subs[i]:
                j += 1
            if j - i >= 2:  # a segment (one call alone is made where it is)
                out.append((items[i:j], subs[i]))  # type: ignore[arg-type]
                i = j
                continue
            j = i + 1
            while j < len(items) and not starts_segment(j):
                j += 1
            free = items[i:j]
            out += [
                (free[start : start + length], counts)
                for start, length, counts in patterns(keys[i:j], RUN_MIN)
            ]
            i = j
        return out

    def segment(self, items: list[Any], sub: str, d: int, advance: bool) -> None:
        """A call of the segment function of ``items`` (see :class:`Segment`): its like
        calls made as runs (:func:`patterns`), the others one by one."""
        keys = [self.advance_key(it) if advance else self.node_key(it) for it in items]
        lines = ["def segment(t, dt, k, st, A, RB):"]
        kernels: dict[str, KernelRef] = {}

        def local(fn: Any, kind: str, cls: str, b: int) -> str:
            py = fn.py_func
            ref = f"{py.__module__}:{py.__qualname__}"
            name, n = f"{kind}_{cls}", 1
            while name in kernels and kernels[name].ref != ref:
                n += 1
                name = f"{kind}_{cls}_{n}"
            kernels.setdefault(name, KernelRef(fn, ref, kind, b))
            return name

        def emit(depth: int, text: str) -> None:
            lines.append("    " * depth + text)

        parts = []
        for start, length, counts in patterns(keys, RUN_MIN):
            i = len(parts)
            part = self.make_run(f"A[{i}]", items[start : start + length], counts, advance)
            parts.append(part)
            run_lines(part, part.name, f"RB[{i}]", "B", advance, local, emit, 1)
        members = tuple(m for p in parts for m in p.members)
        n = len(self.segments)
        name, arg = f"seg{n}_{sub}", f"blocks{n}_{sub}"
        self.segments.append(
            Segment(name, arg, members, tuple(parts), "\n".join(lines) + "\n", kernels)
        )
        self.node = parts[0].nodes[0]
        what = "advance" if advance else "outputs"
        self.emit(d, f"{name}(t, dt, k, st, {arg}, SB[{n}])  # subsystem {sub}: {what}")

    def output_steps(self, steps: list[Any], d: int) -> None:
        parts: list[tuple[list[Any], tuple[int, ...] | str]] = [([s], ()) for s in steps]
        if self.signatures is not None:  # the compiled loop: regrouped into runs
            keys = [self.node_key(s) for s in steps]
            parts = self.grouped(steps, keys, self.output_dependencies(steps))
        self.emit_parts(parts, d, False, self.output_step)

    def output_step(self, step: Any, d: int) -> None:
        if isinstance(step, Loop):
            self.loop_step(step, d)
        else:
            self.node_call(step, d)

    def emit_parts(
        self,
        parts: list[tuple[list[Any], tuple[int, ...] | str]],
        d: int,
        advance: bool,
        one: Callable[[Any, int], None],
    ) -> None:
        """Emit a phase's parts: a subsystem's segment (``counts`` its key), a run of like
        calls (``counts`` its group sizes), else each call by ``one``."""
        for part, counts in parts:
            if isinstance(counts, str):
                self.segment(part, counts, d, advance=advance)
            elif counts:
                self.run(part, counts, d, advance=advance)
            else:
                for item in part:
                    one(item, d)

    def advance_key(self, block: Block) -> Hashable | None:
        if not isinstance(block, KernelBlock):
            return None
        return self.run_key(block, ((block.kernels()[2], "adv"),))

    def advance_steps(self, d: int) -> bool:
        """The advance phase: every block with state, in plan order (the compiled loop
        groups kernel blocks into runs: advances are independent of each other — each
        reads its inputs, this tick's outputs, and writes only its own state)."""
        blocks = [b for b in self.plan.order if b.has_state]
        parts: list[tuple[list[Any], tuple[int, ...] | str]] = [([b], ()) for b in blocks]
        if self.signatures is not None:
            keys = [self.advance_key(b) for b in blocks]
            parts = self.grouped(blocks, keys, [set() for _ in blocks])
        self.emit_parts(parts, d, True, self.advance_call)
        return bool(blocks)

    def advance_call(self, block: Block, d: int) -> None:
        dd = self.due(block, d)
        self.mark(dd, "node", -1 - self.order_index[id(block)])
        if id(block) in self.python:
            self.call_python(block, -1, "advance", None, dd)
            return
        assert isinstance(block, KernelBlock)
        b = self.karg[id(block)]
        name = self.kernel(block.kernels()[2], "adv", block.name, b)
        h = f"{block.rate}.0 * dt" if block.rate > 1 else "dt"
        self.emit(dd, f"{name}(t, {h}, {self.operands(b, _ADV_FIELDS)})")
        self.check_failure(block, b, dd)

    # ---------------------------------------------------------------- the loop

    def code(self) -> LoopCode:
        plan = self.plan
        self.emit(0, "def run():")  # the arguments are known at the end
        if not self.compiled:
            self.emit(1, "k = k0")
        self.emit(1, "m = st[S_RECORDS]")
        d = 1
        self.emit(d, "for k in range(k0, k1):")
        d += 1
        self.emit(d, "t = t0 + k * dt")
        if self.compiled:
            self.emit(d, "st[S_TICK] = k")
        self.mark(d, "phase", 0)
        self.output_steps(list(plan.schedule.steps), d)
        if self.compiled:
            self.emit(d, "m2 = check_record(sig, rec, m, cols, all_cols, k % dec == 0, grow, k)")
        else:
            self.emit(d, "m2 = check_record_packed(MA, m, k % dec == 0, k)")
        self.emit(d, "if m2 < 0:")
        self.fail(d + 1, STATUS_NON_FINITE, "-1 - m2")
        self.emit(d, "m = m2")
        if self.compiled:
            self.emit(d, "st[S_RECORDS] = m")
        self.emit(d, "if k < n:")
        d += 1
        if self.jacobi:
            self.emit(d, "copy_into(src, sig)")
        if self.slopes:
            self.emit(d, "fill_slopes(k, src, dsig, S)")
        self.mark(d, "phase", 1)
        advancing = self.advance_steps(d)
        if not advancing and not self.jacobi and not self.slopes:
            self.emit(d, "pass")
        self.emit(1, "st[S_TICK] = k1")
        self.emit(1, "st[S_RECORDS] = m")
        arguments: list[tuple[int, int] | str] = []
        names = []
        packs = sorted(self.used) if self.packed else []
        if self.compiled and self.packed:
            arguments += [f"A_{self.kblocks[b].name}" for b in packs]
            names += arguments
        elif self.compiled:
            for b, block in enumerate(self.kblocks):
                for f, field_ in enumerate(FIELDS):
                    if field_ in self.used.get(b, ()):
                        arguments.append((b, f))
                        names.append(f"{field_}_{block.name}")
        if self.compiled:
            arguments += [r.name for r in self.runs] + [g.arg for g in self.segments]
            names += [r.name for r in self.runs] + [g.arg for g in self.segments]
            names += (["RB"] if self.runs else []) + (["SB"] if self.segments else [])
            names += ["NB"] if self.places is not None else []
        args = "k0, k1, n, t0, dt, dec, st, sig, src, dsig, rec, cols, all_cols, grow, S, L"
        if self.compiled:
            args += "".join(f", {a}" for a in names)
        else:  # the master passes the blocks' arrays; this loop has them bound as packs
            args += ", *arrays"
        self.lines[0] = f"def run({args}):"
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
            arguments=arguments,
            runs=self.runs,
            segments=self.segments,
            places=self.places,
            packs=packs,
        )


#: the longest pattern of calls a run repeats
PERIOD_MAX = 8


def regroup(
    keys: list[Hashable | None], deps: list[set[int]], groups: list[Hashable | None] | None = None
) -> list[int]:
    """An order of the items ``0 .. len(keys) - 1`` that respects ``deps`` (item i after
    every item of ``deps[i]``) and brings items together: after an item of group G (not
    None: a subsystem) and key K the next is the first ready item of group G and key K,
    else of group G, if any; else after an item of key K the first ready item of key K,
    if any; else the first ready item. Items of key
    None (called on their own: Python blocks, FMUs, algebraic loops) keep their order
    among themselves. Items whose order is free are independent computations, so the
    results do not depend on the order chosen, to the bit."""
    n = len(keys)
    deps = [set(d) for d in deps]
    fixed = [i for i in range(n) if keys[i] is None]
    for a, b in itertools.pairwise(fixed):
        deps[b].add(a)
    succ: list[list[int]] = [[] for _ in range(n)]
    indeg = [0] * n
    for i, d in enumerate(deps):
        for j in d:
            succ[j].append(i)
        indeg[i] = len(d)
    ready: list[int] = []
    by_key: dict[Hashable, list[int]] = {}
    by_group: dict[Hashable, list[int]] = {}
    by_group_key: dict[tuple[Hashable, Hashable], list[int]] = {}
    done = [False] * n
    groups = groups or [None] * n

    def push(i: int) -> None:
        heapq.heappush(ready, i)
        if keys[i] is not None:
            heapq.heappush(by_key.setdefault(keys[i], []), i)
        if groups[i] is not None:
            heapq.heappush(by_group.setdefault(groups[i], []), i)
            if keys[i] is not None:
                heapq.heappush(by_group_key.setdefault((groups[i], keys[i]), []), i)

    def first(heap: list[int] | None) -> int:
        while heap and done[heap[0]]:
            heapq.heappop(heap)
        return heapq.heappop(heap) if heap else -1

    for i in range(n):
        if indeg[i] == 0:
            push(i)
    order: list[int] = []
    last: Hashable | None = None
    last_group: Hashable | None = None
    while ready:
        pick = -1
        if last_group is not None:  # within a group, like items together too
            pick = first(by_group_key.get((last_group, last)))
            if pick < 0:
                pick = first(by_group.get(last_group))
        if pick < 0 and last is not None:
            pick = first(by_key.get(last))
        if pick < 0:
            pick = first(ready)
        if groups[pick] is not None and groups[pick] != last_group:  # entering a group:
            heapq.heappush(ready, pick)  # at its first ready item, whatever led here
            pick = first(by_group.get(groups[pick]))
        done[pick] = True
        order.append(pick)
        last, last_group = keys[pick], groups[pick]
        for j in succ[pick]:
            indeg[j] -= 1
            if indeg[j] == 0:
                push(j)
        while ready and done[ready[0]]:
            heapq.heappop(ready)
    assert len(order) == n, "the dependencies have a cycle"
    return order


def patterns(keys: list[Hashable | None], min_calls: int) -> list[tuple[int, int, tuple[int, ...]]]:
    """``keys`` cut into ``(start, length, counts)``: runs of like calls and single calls
    (``counts`` empty).

    Consecutive equal keys (never None) form groups; a run is either one group of at
    least ``min_calls`` calls (``counts = (c,)``), or a pattern of 2 to
    :data:`PERIOD_MAX` groups repeated at least twice with the same counts, at least
    ``min_calls`` calls in all (``counts`` the groups' sizes): from each group, the choice
    that covers the most calls (the shorter pattern on a tie)."""
    groups: list[list[Any]] = []  # [start, key, count]
    for i, k in enumerate(keys):
        if groups and k is not None and groups[-1][1] == k:
            groups[-1][2] += 1
        else:
            groups.append([i, k, 1])
    gkeys = [None if k is None else (k, c) for _, k, c in groups]
    out: list[tuple[int, int, tuple[int, ...]]] = []
    g = 0
    while g < len(groups):
        start, key, count = groups[g]
        best: tuple[int, int, int] = (count if key is not None and count >= min_calls else 0, 1, 1)
        for p in range(2, PERIOD_MAX + 1):
            if key is None or g + 2 * p > len(groups) or gkeys[g + p - 1] is None:
                break
            pattern = gkeys[g : g + p]
            r = 1
            while g + (r + 1) * p <= len(groups) and gkeys[g + r * p : g + (r + 1) * p] == pattern:
                r += 1
            calls = r * sum(c for _, c in pattern)  # type: ignore[misc]
            if r >= 2 and calls >= min_calls and calls > best[0]:
                best = (calls, p, r)
        calls, p, r = best
        if calls == 0:  # called one by one
            out.extend((i, 1, ()) for i in range(start, start + count))
            g += 1
            continue
        counts = tuple(groups[g + i][2] for i in range(p))
        out.append((start, calls, counts))
        g += p * r
    return out


def run_lines(
    run: Run,
    packs: str,
    where: str,
    var: str,
    advance: bool,
    name: Callable[[Any, str, str, int], str],
    emit: Callable[[int, str], None],
    d: int,
) -> None:
    """Emit the calls of ``run`` at depth ``d``: ``packs`` the expression of its packs
    (:class:`Run`), ``where`` of its calls' ``st[S_NODE]`` (a call alone: an int64; a run:
    an int64 array; a pattern: per group an array (repetition, call)), ``var`` the pack's
    local name; ``name(kernel, kind, class, block)`` the local name of a kernel."""

    def due(g: int, depth: int) -> int:
        if run.rates[g] > 1:
            emit(depth, f"if k % {run.rates[g]} == 0:")
            return depth + 1
        return depth

    def calls(g: int, b: int, depth: int) -> None:
        for fn, kind in run.calls[g]:
            local = name(fn, kind, run.classes[g], b)
            if advance:
                h = f"{run.rates[g]}.0 * dt" if run.rates[g] > 1 else "dt"
                emit(depth, f"{local}(t, {h}, {var}.P, {var}.x, {var}.u, {var}.du)")
            else:
                emit(depth, f"{local}(t, {var}.P, {var}.x, {var}.u, {var}.y, {var}.dy)")

    if run.period == 0:  # a call alone
        d = due(0, d)
        emit(d, f"st[S_NODE] = {where}")
        emit(d, f"{var} = {packs}")
        calls(0, run.members[0], d)
        return
    if run.period == 1:
        d = due(0, d)
        emit(d, f"for j, {var} in enumerate({packs}):  # a run of {run.classes[0]} blocks")
        emit(d + 1, f"st[S_NODE] = {where}[j]")
        calls(0, run.members[0], d + 1)
        return
    # a pattern: one iterator per group, advanced by the group's calls of each repetition
    for g in range(run.period):
        emit(d, f"I{g} = iter({packs}[{g}])")
    what = ", ".join(run.classes)
    emit(d, f"for j in range(len({where}[0])):  # a pattern of ({what}) blocks, repeated")
    first = 0
    for g, count in enumerate(run.counts):
        dd = due(g, d + 1)
        emit(dd, f"for q in range({where}[{g}].shape[1]):")
        emit(dd + 1, f"{var} = next(I{g})")
        emit(dd + 1, f"st[S_NODE] = {where}[{g}][j, q]")
        calls(g, run.members[first], dd + 1)
        first += count


def _block(item: Any) -> Block:
    """The block of an output step (a Node) or of an advance (the block itself)."""
    return item.block if isinstance(item, Node) else item  # type: ignore[no-any-return]
