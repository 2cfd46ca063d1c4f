"""Diagram: blocks and connections, checked once at build time into an execution plan.

``Diagram.build(scheme)`` validates the whole wiring and returns a :class:`Plan`:

1. every connection names an existing output (source) and input (destination);
2. every input has exactly one source;
3. open port widths and units are inferred along connections and inside element-wise
   blocks until nothing changes; a conflict is a width/unit mismatch, a port left open
   is an error asking for an explicit width;
4. every block's ``setup()`` validates its parameters against the resolved widths;
5. under ``"gauss-seidel"`` the output groups of the blocks are sorted so that every
   group comes after the sources of the inputs it depends on (:mod:`cosim.core.schedule`:
   the graph is over output groups, so a block's state-only outputs are available before
   its inputs are); a cycle is an algebraic loop, reported port by port, or with
   ``algebraic_loops = "solve"`` cut and solved every tick. Under ``"jacobi"`` every link
   is delayed by one tick, so there are no loops and the order is the order of
   declaration;
6. every output port gets a slice of the signal buffer (in execution order, so the first
   non-finite column belongs to the block where a nan started), every input a slice of
   the slope buffer, every torn input a slice of the loop buffer.

The diagram owns its blocks' external resources: :meth:`Diagram.open` calls every
block's ``open()`` once (the first run does it implicitly) and :meth:`Diagram.close`
every ``close()`` — at the end of a ``with`` block, or when the diagram is garbage
collected or the interpreter exits.

Error messages name the file (when the diagram came from one), the block and the port.
"""

from __future__ import annotations

import re
import weakref
from collections import deque
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Any, Literal

from cosim.core.block import _NAME, Block, Port, suggest
from cosim.core.schedule import (
    AlgebraicLoopError,
    Loop,
    Node,
    Schedule,
    make_edges,
    make_nodes,
    schedule,
)
from cosim.core.subsystem import SubsystemPorts, compose, flatten_into
from cosim.errors import ConfigError, DiagramError

Scheme = Literal["gauss-seidel", "jacobi"]
SCHEMES: tuple[str, ...] = ("gauss-seidel", "jacobi")
LOOP_MODES: tuple[str, ...] = ("error", "solve")

_ENDPOINT = re.compile(
    r"^\s*(?P<block>[A-Za-z_][A-Za-z0-9_]*)\.(?P<port>[A-Za-z_][A-Za-z0-9_]*)"
    r"\s*(?:\[\s*(?P<lo>\d+)\s*(?::\s*(?P<hi>\d+)\s*)?\])?\s*$"
)


@dataclass(frozen=True)
class Endpoint:
    """A parsed ``block.port`` or ``block.port[i]`` / ``block.port[i:j]`` reference."""

    block: str
    port: str
    lo: int | None = None  # channel selection [lo:hi); None = whole port
    hi: int | None = None

    @staticmethod
    def parse(text: str) -> Endpoint:
        m = _ENDPOINT.match(text)
        if m is None:
            raise DiagramError(
                f"malformed signal reference {text!r}: expected 'block.port', "
                "'block.port[i]' or 'block.port[i:j]'"
            )
        lo = None if m["lo"] is None else int(m["lo"])
        hi = None if lo is None else (lo + 1 if m["hi"] is None else int(m["hi"]))
        return Endpoint(m["block"], m["port"], lo, hi)

    def __str__(self) -> str:
        if self.lo is None:
            return f"{self.block}.{self.port}"
        if self.hi == self.lo + 1:
            return f"{self.block}.{self.port}[{self.lo}]"
        return f"{self.block}.{self.port}[{self.lo}:{self.hi}]"


@dataclass(eq=False)
class Connection:
    """``src -> dst``: an output (or a channel range of it) feeding a whole input port."""

    src: Port
    dst: Port
    lo: int | None = None
    hi: int | None = None

    @property
    def width(self) -> int | None:
        """Width carried by the link (the selected channels, or the whole source)."""
        if self.lo is not None and self.hi is not None:
            return self.hi - self.lo
        return self.src.width

    @property
    def src_text(self) -> str:
        return str(Endpoint(self.src.block.name, self.src.name, self.lo, self.hi))

    def __str__(self) -> str:
        return f"{self.src_text} -> {self.dst.path}"


@dataclass
class Plan:
    """The build product: execution order and buffer layout. Read-only for the master."""

    scheme: Scheme
    schedule: Schedule  # the output phase: nodes (output groups) and loops, in order
    order: list[Block]  # blocks in the order of their first output group
    out_offset: dict[Port, int]  # output port -> first column in the signal buffer
    width: int  # total width of the signal buffer
    source: dict[Port, tuple[int, int]]  # input port -> (column, width) it reads
    in_offset: dict[Port, int]  # input port -> first column of its slope in the slope buffer
    in_width: int  # total width of the inputs
    tear_offset: dict[Port, int]  # torn input -> first column in the loop buffer
    tear_width: int
    memo: dict[str, Any] = field(default_factory=dict, repr=False, compare=False)  # engines'

    @property
    def nodes(self) -> list[Node]:
        """Every output group in execution order."""
        return self.schedule.nodes

    @property
    def loops(self) -> list[Loop]:
        """The algebraic loops solved every tick (``algebraic_loops = "solve"``)."""
        return self.schedule.loops

    def port_at(self, col: int) -> tuple[Port, int]:
        """The output port owning signal column ``col``, and the channel in it."""
        for port, o in self.out_offset.items():
            assert port.width is not None
            if o <= col < o + port.width:
                return port, col - o
        raise AssertionError(f"signal column {col} belongs to no output")


@dataclass
class Settings:
    """Run settings a diagram carries (from its file); arguments of ``simulate`` win.

    ``extrapolation``: how inputs are continued over a step by the blocks that use input
    derivatives (``"hold"``, or ``"linear"`` with slopes from the source's exact
    derivative or the last two communication points); a block's own ``extrapolation``
    overrides it. ``algebraic_loops``: ``"error"`` or ``"solve"`` (Newton's method with a
    finite-difference Jacobian on the torn inputs, to ``loop_tolerance`` in at most
    ``loop_max_iterations`` iterations per tick). ``growth_limit``: a signal whose size
    passes it is reported once after the run (unstable?). ``memory_limit``: the largest
    recording a run may allocate, bytes (``None``: half of the memory available).
    ``unit_timeout``: seconds one FMU call of a supervised run (``cosim run``, a sweep's
    run) may take before the run is stopped (``None``: no limit; ``--unit-timeout``
    wins); an in-process ``simulate`` has no supervisor and ignores it.
    """

    t_end: float | None = None
    dt: float | None = None
    t0: float = 0.0
    scheme: Scheme = "gauss-seidel"
    record: list[str] | None = None  # None: every output
    decimation: int = 1
    extrapolation: str = "hold"
    algebraic_loops: str = "error"
    loop_tolerance: float = 1e-12
    loop_max_iterations: int = 50
    growth_limit: float = 1e12
    memory_limit: float | None = None
    unit_timeout: float | None = None


class Diagram:
    """A block diagram.

    Parameters
    ----------
    name
        Shown in results and figures.
    file
        The file it was read from, if any; prefixed to every build error.
    text
        The file's text, stored in the results' metadata.
    settings
        Default run settings (t_end, dt, scheme, ...).
    """

    def __init__(
        self,
        name: str = "diagram",
        *,
        file: str | Path | None = None,
        text: str | None = None,
        settings: Settings | None = None,
    ):
        self.name = name
        self.file = None if file is None else str(file)
        self.text = text
        self.settings = settings or Settings()
        self.blocks: dict[str, Block] = {}
        self.connections: list[Connection] = []
        #: the ``block.param`` overrides it was built with (kept in the run metadata)
        self.overrides: dict[str, Any] = {}
        self._plans: dict[str, Plan] = {}
        self._finalizer: weakref.finalize | None = None
        self._opened_blocks: list[Block] = []
        #: the subsystems flattened into it, by name (:mod:`cosim.core.subsystem`)
        self.subsystems: dict[str, SubsystemPorts] = {}

    # ------------------------------------------------------------------ construction

    def add(self, *blocks: Block) -> Diagram:
        """Add blocks (names must be unique); returns the diagram for chaining."""
        for b in blocks:
            if not isinstance(b, Block):
                raise DiagramError(self._where(f"not a Block: {b!r}"))
            if b.name in self.blocks or b.name in self.subsystems:
                raise DiagramError(self._where(f"duplicate block name '{b.name}'"))
            self.blocks[b.name] = b
        self._plans.clear()
        return self

    def add_subsystem(
        self,
        name: str,
        diagram: Diagram,
        inputs: Mapping[str, str | Sequence[str]] | None = None,
        outputs: Mapping[str, str] | None = None,
    ) -> Diagram:
        """Use ``diagram`` as a block ``name`` of this one, with the exposed ports
        ``inputs`` (``{"ref": "err.u1"}``: an exposed input feeds inner inputs) and
        ``outputs`` (``{"y": "plant.y"}``: an exposed output is an inner output).

        The subsystem is flattened now (:mod:`cosim.core.subsystem`): its blocks join
        this diagram as ``name__<block>`` and connections to ``name.port`` are rewritten
        onto the inner ports, so a run equals the same blocks inlined, bit for bit.
        ``diagram`` is consumed. Returns this diagram for chaining.
        """
        if not isinstance(name, str) or not _NAME.match(name):
            raise DiagramError(
                self._where(f"invalid subsystem name {name!r}: use letters, digits and '_'")
            )
        if name in self.blocks or name in self.subsystems:
            raise DiagramError(self._where(f"duplicate block name '{name}'"))
        try:
            ports = flatten_into(
                self, name, diagram, inputs or {}, outputs or {}, parse=Endpoint.parse
            )
        except DiagramError as exc:
            raise DiagramError(self._where(str(exc))) from None
        self.subsystems[name] = ports
        return self

    def __getitem__(self, name: str) -> Block:
        try:
            return self.blocks[name]
        except KeyError:
            raise DiagramError(
                self._where(f"unknown block '{name}'{suggest(name, self.blocks)}")
            ) from None

    def connect(self, src: str | Port, dst: str | Port | None = None) -> Diagram:
        """Connect ``"a.y -> b.u"`` (one string), or ``connect("a.y[2]", "b.u")``, or ports."""
        if dst is None:
            if not isinstance(src, str) or src.count("->") != 1:
                raise DiagramError(
                    self._where(
                        f"malformed connection {src!r}: expected 'block.port -> block.port'"
                    )
                )
            src, dst = (s.strip() for s in src.split("->"))
        text = f"{src} -> {dst}"
        s_end = self._endpoint(src, text)
        d_end = self._endpoint(dst, text)
        s_port, lo, hi = self._source(s_end, text)
        d_ports = self._destinations(d_end, text)
        if s_port.direction != "out":
            raise DiagramError(
                self._where(f"connection '{text}': '{s_port.path}' is an input, not an output")
            )
        for d_port in d_ports:
            if d_port.direction != "in":
                raise DiagramError(
                    self._where(f"connection '{text}': '{d_port.path}' is an output, not an input")
                )
        if d_end.lo is not None:
            raise DiagramError(
                self._where(
                    f"connection '{text}': a destination is a whole input port; "
                    "combine channels with a Mux block"
                )
            )
        if s_end.lo is not None and (s_end.hi is None or s_end.hi <= s_end.lo):
            raise DiagramError(self._where(f"connection '{text}': empty channel range"))
        for d_port in d_ports:
            self.connections.append(Connection(s_port, d_port, lo, hi))
        self._plans.clear()
        return self

    def _source(self, end: Endpoint, text: str) -> tuple[Port, int | None, int | None]:
        """The output port and channels a connection's source names (through a
        subsystem's exposed output)."""
        sub = self.subsystems.get(end.block)
        if sub is None:
            return self._resolve(end, text), end.lo, end.hi
        if end.port not in sub.outputs:
            raise DiagramError(
                self._where(f"connection '{text}': {_no_port(sub, end.port, 'out')}")
            )
        try:
            return compose(sub.outputs[end.port], end.lo, end.hi, f"connection '{text}'")
        except DiagramError as exc:
            raise DiagramError(self._where(str(exc))) from None

    def _destinations(self, end: Endpoint, text: str) -> tuple[Port, ...]:
        """The input ports a connection's destination names (all the inner inputs a
        subsystem's exposed input feeds)."""
        sub = self.subsystems.get(end.block)
        if sub is None:
            return (self._resolve(end, text),)
        if end.port not in sub.inputs:
            raise DiagramError(self._where(f"connection '{text}': {_no_port(sub, end.port, 'in')}"))
        return sub.inputs[end.port]

    def _endpoint(self, ref: str | Port, text: str) -> Endpoint:
        if isinstance(ref, Port):
            return Endpoint(ref.block.name, ref.name)
        try:
            return Endpoint.parse(ref)
        except DiagramError as exc:
            raise DiagramError(self._where(f"connection '{text}': {exc}")) from None

    def _resolve(self, end: Endpoint, text: str) -> Port:
        block = self.blocks.get(end.block)
        if block is None:
            known = [*self.blocks, *self.subsystems]
            raise DiagramError(
                self._where(
                    f"connection '{text}': unknown block '{end.block}'{suggest(end.block, known)}"
                )
            )
        try:
            return block.port(end.port)
        except DiagramError as exc:
            raise DiagramError(self._where(f"connection '{text}': {exc}")) from None

    def _where(self, message: str) -> str:
        return f"{self.file}: {message}" if self.file else message

    # ------------------------------------------------------------------ build

    def invalidate(self) -> None:
        """Forget cached plans (after changing a block's parameters)."""
        self._plans.clear()

    def build(self, scheme: str | None = None, algebraic_loops: str | None = None) -> Plan:
        """Validate the diagram and return its execution plan (cached per scheme and loop
        mode; both default to the diagram's settings)."""
        scheme = scheme or self.settings.scheme
        loops = algebraic_loops or self.settings.algebraic_loops
        if scheme not in SCHEMES:
            raise DiagramError(
                self._where(
                    f"unknown scheme {scheme!r}{suggest(scheme, SCHEMES)}; "
                    f"valid: {', '.join(SCHEMES)}"
                )
            )
        if loops not in LOOP_MODES:
            raise DiagramError(
                self._where(
                    f"algebraic_loops must be one of {', '.join(LOOP_MODES)}, got {loops!r}"
                    f"{suggest(str(loops), LOOP_MODES)}"
                )
            )
        key = f"{scheme}/{loops}"
        plan = self._plans.get(key)
        if plan is None:
            plan = self._build(scheme, loops == "solve")  # type: ignore[arg-type]
            self._plans[key] = plan
        return plan

    def _build(self, scheme: Scheme, solve: bool) -> Plan:
        if not self.blocks:
            raise DiagramError(self._where("the diagram has no blocks"))
        incoming = self._check_sources()
        for block in self.blocks.values():  # forget what an earlier build inferred
            for port in (*block.in_ports.values(), *block.out_ports.values()):
                port.width, port.unit = port.declared
        self._resolve_ports("width")
        self._resolve_ports("unit")
        for block in self.blocks.values():
            try:
                block.setup()
            except ConfigError as exc:  # a parameter that does not fit the resolved widths
                key = exc.key if exc.key is None or not self.file else f"blocks.{exc.key}"
                raise ConfigError(exc.reason, file=self.file, key=key) from None
            except DiagramError as exc:
                raise DiagramError(self._where(str(exc))) from None
        blocks = list(self.blocks.values())
        try:
            nodes = make_nodes(blocks)
        except DiagramError as exc:
            raise DiagramError(self._where(str(exc))) from None
        if scheme == "gauss-seidel":
            sources = {dst: (c.src, c.src_text) for dst, c in incoming.items()}
            try:
                sched = schedule(nodes, make_edges(nodes, sources), solve)
            except AlgebraicLoopError as exc:
                raise DiagramError(self._where(str(exc))) from None
        else:  # every link is delayed by a tick: no dependencies within a tick
            sched = Schedule(list(nodes))
        order: list[Block] = []
        seen: set[int] = set()  # a set, not `in order`: that was quadratic in the blocks
        for node in sched.nodes:
            if id(node.block) not in seen:
                seen.add(id(node.block))
                order.append(node.block)

        out_offset: dict[Port, int] = {}
        col = 0
        for node in sched.nodes:
            for port in node.group.ports:
                assert port.width is not None
                out_offset[port] = col
                col += port.width
        source: dict[Port, tuple[int, int]] = {}
        for dst, conn in incoming.items():
            width = conn.width
            assert width is not None
            source[dst] = (out_offset[conn.src] + (conn.lo or 0), width)
        in_offset: dict[Port, int] = {}
        in_col = 0
        for block in order:
            for port in block.in_ports.values():
                assert port.width is not None
                in_offset[port] = in_col
                in_col += port.width
        tear_offset: dict[Port, int] = {}
        tear_col = 0
        for loop in sched.loops:
            for port in loop.tears:
                assert port.width is not None
                tear_offset[port] = tear_col
                tear_col += port.width
        return Plan(
            scheme, sched, order, out_offset, col, source, in_offset, in_col, tear_offset, tear_col
        )

    def _check_sources(self) -> dict[Port, Connection]:
        incoming: dict[Port, Connection] = {}
        for conn in self.connections:
            prior = incoming.get(conn.dst)
            if prior is not None:
                raise DiagramError(
                    self._where(
                        f"input '{conn.dst.path}' has two sources: '{prior.src_text}' and "
                        f"'{conn.src_text}'"
                    )
                )
            incoming[conn.dst] = conn
        for block in self.blocks.values():
            missing = [p for p in block.in_ports.values() if p not in incoming]
            released = set(block.release_inputs([p.name for p in missing]) if missing else ())
            for port in missing:
                if port.name not in released:
                    raise DiagramError(self._where(f"input '{port.path}' is not connected"))
        return incoming

    def _resolve_ports(self, attr: Literal["width", "unit"]) -> None:
        """Give every port its width (or unit), from the ports that know theirs.

        A worklist over the port graph: every connection and block is visited once, then
        again only when one of the ports it touches has just been given its width, so the
        work grows with the size of the diagram (repeated sweeps over all connections took
        one sweep per link of a chain listed backwards: quadratic). A block's own
        ``resolve_widths``/``resolve_units`` passes widths between its ports. When nothing
        moves and widths are still open, the first block with a fallback applies it
        (``default_widths``) and the propagation resumes from there.
        """
        touching: dict[Port, list[Connection]] = {}
        for conn in self.connections:
            touching.setdefault(conn.src, []).append(conn)
            touching.setdefault(conn.dst, []).append(conn)
        work: deque[Connection | Block] = deque((*self.connections, *self.blocks.values()))
        queued = {id(item) for item in work}

        def ports_of(block: Block) -> tuple[Port, ...]:
            return (*block.in_ports.values(), *block.out_ports.values())

        def changed(ports: Iterable[Port], before: list[Any]) -> None:
            """Queue what touches each port of ``ports`` whose value is not ``before``'s."""
            for port, old in zip(ports, before, strict=True):
                if getattr(port, attr) != old:
                    for item in (port.block, *touching.get(port, ())):
                        if id(item) not in queued:
                            queued.add(id(item))
                            work.append(item)

        while True:
            while work:
                item = work.popleft()
                queued.discard(id(item))
                if isinstance(item, Connection):
                    ports: tuple[Port, ...] = (item.src, item.dst)
                    before = [getattr(p, attr) for p in ports]
                    if self._propagate(item, attr):
                        changed(ports, before)
                    continue
                ports = ports_of(item)
                before = [getattr(p, attr) for p in ports]
                try:
                    moved = item.resolve_widths() if attr == "width" else item.resolve_units()
                except DiagramError as exc:
                    raise DiagramError(self._where(str(exc))) from None
                if moved:
                    changed(ports, before)
                    if id(item) not in queued:  # its own ports may tell it more now
                        queued.add(id(item))
                        work.append(item)
            if attr == "unit":
                return
            # stuck with open widths: the first block that has a fallback applies it
            # (next() stops there), then propagation resumes from its ports
            stuck = (b for b in self.blocks.values() if _has_open_width(b))
            try:
                fallback = next((b for b in stuck if b.default_widths()), None)
            except DiagramError as exc:
                raise DiagramError(self._where(str(exc))) from None
            if fallback is None:
                break
            for conn in (c for p in ports_of(fallback) for c in touching.get(p, ())):
                if id(conn) not in queued:
                    queued.add(id(conn))
                    work.append(conn)
            queued.add(id(fallback))
            work.append(fallback)
        for block in self.blocks.values():
            for port in (*block.in_ports.values(), *block.out_ports.values()):
                if port.width is None:
                    raise DiagramError(
                        self._where(
                            f"cannot infer the width of '{port.path}': nothing connected to it "
                            f"has a known width; give block '{block.name}' an explicit width"
                        )
                    )

    def _propagate(self, conn: Connection, attr: Literal["width", "unit"]) -> bool:
        if attr == "width":
            if conn.lo is not None and conn.src.width is not None:
                assert conn.hi is not None
                if conn.hi > conn.src.width:
                    raise DiagramError(
                        self._where(
                            f"connection '{conn}': channel {conn.hi - 1} out of range "
                            f"('{conn.src.path}' has width {conn.src.width})"
                        )
                    )
            width = conn.width
            if width is not None and conn.dst.width is None:
                conn.dst.width = width
                return True
            if width is None and conn.dst.width is not None and conn.lo is None:
                conn.src.width = conn.dst.width
                return True
            if width is not None and conn.dst.width is not None and width != conn.dst.width:
                raise DiagramError(
                    self._where(
                        f"width mismatch: '{conn.src_text}' has width {width} but "
                        f"'{conn.dst.path}' has width {conn.dst.width}"
                    )
                )
            return False
        su, du = conn.src.unit, conn.dst.unit
        if su is not None and du is None:
            conn.dst.unit = su
            return True
        if su is None and du is not None:
            conn.src.unit = du
            return True
        if su is not None and du is not None and su != du:
            raise DiagramError(
                self._where(
                    f"unit mismatch: '{conn.src_text}' is in '{su}' "
                    f"but '{conn.dst.path}' expects '{du}'"
                )
            )
        return False

    # ------------------------------------------------------------------ inspection

    def describe(self, scheme: str | None = None, algebraic_loops: str | None = None) -> str:
        """A text summary: the blocks in execution order with rates, ports, widths, units,
        sources, and how their outputs are scheduled (groups, loops)."""
        plan = self.build(scheme, algebraic_loops)
        lines = [
            f"diagram '{self.name}' ({plan.scheme}): {len(plan.order)} blocks, "
            f"{len(self.connections)} connection{'' if len(self.connections) == 1 else 's'}, "
            f"{plan.width} output channels in all"
        ]
        position = {id(n): i for i, n in enumerate(plan.nodes)}
        loop_of = {id(n): loop for loop in plan.loops for n in loop.nodes}
        groups_of: dict[int, list[Any]] = {}  # block -> its nodes (one pass: linear)
        for n in plan.nodes:
            groups_of.setdefault(id(n.block), []).append(n)
        feeding = {id(c.dst): c for c in self.connections}
        for i, block in enumerate(plan.order, 1):
            rate = f", every {block.rate} ticks" if block.rate > 1 else ""
            kind = "feedthrough" if block.feedthrough else "no feedthrough"
            lines.append(f"{i:3d}. {block.name} ({type(block).__name__}, {kind}{rate})")
            groups = groups_of.get(id(block), [])
            if len(groups) > 1:
                for n in groups:
                    ports = ", ".join(p.name for p in n.group.ports)
                    needs = ", ".join(p.name for p in n.group.depends) or "nothing"
                    lines.append(
                        f"       step {position[id(n)] + 1}: {n.group.kind} outputs {ports} "
                        f"(need {needs})"
                    )
            for n in groups:
                loop = loop_of.get(id(n))
                if loop is not None and n is loop.nodes[0]:
                    cut = ", ".join(p.path for p in loop.tears)
                    lines.append(f"       algebraic loop {loop.index + 1}, solved at {cut}")
            for port in (*block.in_ports.values(), *block.out_ports.values()):
                unit = f" [{port.unit}]" if port.unit else ""
                arrow = "<-" if port.direction == "in" else "->"
                src = ""
                if port.direction == "in":
                    conn = feeding.get(id(port))
                    src = f" from {conn.src_text}" if conn is not None else ""
                lines.append(f"       {arrow} {port.name} ({port.width}){unit}{src}")
        return "\n".join(lines)

    # ------------------------------------------------------------------ lifecycle

    @property
    def is_open(self) -> bool:
        """Whether :meth:`open` ran and :meth:`close` did not since."""
        return self._finalizer is not None and self._finalizer.alive

    def open(self) -> Diagram:
        """Call ``open()`` of every block not opened yet (building the diagram first if no
        plan was built yet).

        Idempotent; :func:`~cosim.core.master.simulate` calls it. The blocks are closed by
        :meth:`close`, at the end of a ``with`` block, or when the diagram is garbage
        collected or the interpreter exits, whichever comes first. A block whose ``open``
        raises closes the ones this call opened before it.
        """
        if not self._plans:  # the blocks' widths must be resolved before they open
            self.build()
        opened: list[Block] = []
        try:
            for block in self.blocks.values():
                if block.ensure_open():
                    opened.append(block)
                    self._opened_blocks.append(block)
        except BaseException:
            _close_blocks(opened)
            raise
        if self._finalizer is None or not self._finalizer.alive:
            # the list is shared: blocks opened later (a replaced block) are closed too
            self._finalizer = weakref.finalize(self, _close_blocks, self._opened_blocks)
        return self

    def close(self) -> None:
        """Call every opened block's ``close()`` (once; later calls do nothing)."""
        if self._finalizer is not None:
            self._finalizer()
        _close_blocks(list(self.blocks.values()))
        self._opened_blocks.clear()

    def replace(self, block: Block) -> Block:
        """Put ``block`` in the place of the block of the same name; returns the old one.

        The connections move to the new block's ports of the same names (a missing port is
        a DiagramError naming it); the plans are rebuilt at the next run. The old block is
        closed if it was opened. A sweep replaces the blocks it varies and keeps the others
        (an FMU instance is reset between runs, not created again).
        """
        old = self._put(block)
        if old.is_open:
            _close_blocks([old])
            if old in self._opened_blocks:
                self._opened_blocks.remove(old)
        return old

    def variant(self, blocks: Any) -> Diagram:
        """A diagram sharing this one's blocks and settings, with ``blocks`` (an iterable
        of blocks, or a mapping of names to blocks) each in the place of the block of its
        name, rewired as :meth:`replace` does; this diagram is not changed and no shared
        block is closed. A run's own overrides (``Run(..., replace=...)``, ``fork``) are
        variants of its diagram."""
        new = blocks.values() if hasattr(blocks, "values") else blocks
        other = Diagram(self.name, file=self.file, text=self.text, settings=self.settings)
        other.overrides = dict(self.overrides)
        other.blocks = dict(self.blocks)
        other.connections = [Connection(c.src, c.dst, c.lo, c.hi) for c in self.connections]
        for block in new:
            if not isinstance(block, Block):
                raise DiagramError(self._where(f"not a Block: {block!r}"))
            other._put(block)
        return other

    def _put(self, block: Block) -> Block:
        old = self[block.name]
        for conn in self.connections:
            for attr in ("src", "dst"):
                port = getattr(conn, attr)
                if port.block is old:
                    new = (block.out_ports if attr == "src" else block.in_ports).get(port.name)
                    if new is None:
                        raise DiagramError(
                            self._where(
                                f"block '{block.name}': the replacement has no "
                                f"{'output' if attr == 'src' else 'input'} '{port.name}' "
                                f"(connection '{conn}')"
                            )
                        )
        for conn in self.connections:
            if conn.src.block is old:
                conn.src = block.out_ports[conn.src.name]
            if conn.dst.block is old:
                conn.dst = block.in_ports[conn.dst.name]
        self.blocks[block.name] = block
        self._plans.clear()
        return old

    def __enter__(self) -> Diagram:
        # the blocks open at the first run (the diagram may still be wired in the block)
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


def _no_port(sub: SubsystemPorts, port: str, direction: str) -> str:
    if direction == "out" and port in sub.inputs:
        return f"'{sub.name}.{port}' is an input, not an output"
    if direction == "in" and port in sub.outputs:
        return f"'{sub.name}.{port}' is an output, not an input"
    names = sub.port_names()
    return (
        f"subsystem '{sub.name}' has no port '{port}'{suggest(port, names)}; "
        f"ports: {', '.join(names) or 'none'}"
    )


def _close_blocks(blocks: list[Block]) -> None:
    """Close every opened block; the first error is raised after all were closed."""
    first: BaseException | None = None
    for block in blocks:
        try:
            block.ensure_closed()
        except Exception as exc:
            first = first or exc
    if first is not None:
        raise first


def parameters_of(diagram: Diagram) -> dict[str, Any]:
    """Every declared parameter as ``{"block.param": value}``."""
    return {f"{b.name}.{k}": v for b in diagram.blocks.values() for k, v in b.parameters.items()}


def _has_open_width(block: Block) -> bool:
    return any(p.width is None for p in (*block.in_ports.values(), *block.out_ports.values()))
