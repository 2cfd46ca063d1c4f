"""Diagram: blocks and connections, checked once at build time into an execution plan.

``Diagram.build(scheme)`` validates the whole wiring and returns a :class:`Plan`:

1. every connection names an existing output (source) and input (destination);
2. every input has exactly one source;
3. open port widths and units are inferred along connections and inside element-wise
   blocks until nothing changes; a conflict is a width/unit mismatch, a port left open
   is an error asking for an explicit width;
4. every block's ``setup()`` validates its parameters against the resolved widths;
5. under ``"gauss-seidel"`` the blocks are sorted so that a block whose outputs have
   direct feedthrough comes after the sources of its inputs; a cycle of feedthrough
   edges is an algebraic loop, reported with its ports. Under ``"jacobi"`` every link is
   delayed by one tick, so there are no loops and the order is the order of declaration;
6. every block's outputs get one contiguous slice of the signal buffer.

Error messages name the file (when the diagram came from one), the block and the port.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from cosim.core.block import Block, Port, suggest
from cosim.errors import ConfigError, DiagramError

Scheme = Literal["gauss-seidel", "jacobi"]
SCHEMES: tuple[str, ...] = ("gauss-seidel", "jacobi")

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
    """The build product: execution order and signal layout. Read-only for the master."""

    scheme: Scheme
    order: list[Block]  # outputs are computed in this order
    out_offset: dict[Port, int]  # output port -> first column in the signal buffer
    width: int  # total width of the signal buffer
    source: dict[Port, tuple[int, int]]  # input port -> (column, width) it reads
    block_columns: dict[str, tuple[int, int]]  # block -> (first column, total output width)
    memo: dict[str, Any] = field(default_factory=dict, repr=False, compare=False)  # engines'


@dataclass
class Settings:
    """Run settings a diagram carries (from its file); arguments of ``simulate`` win."""

    t_end: float | None = None
    dt: float | None = None
    t0: float = 0.0
    scheme: Scheme = "gauss-seidel"
    record: list[str] | None = None  # None: every output
    decimation: int = 1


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

    # ------------------------------------------------------------------ construction

    def add(self, *blocks: Block) -> Diagram:
        """Add blocks (names must be unique); returns the diagram for chaining."""
        for b in blocks:
            if not isinstance(b, Block):
                raise DiagramError(self._where(f"not a Block: {b!r}"))
            if b.name in self.blocks:
                raise DiagramError(self._where(f"duplicate block name '{b.name}'"))
            self.blocks[b.name] = b
        self._plans.clear()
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
        s_port = self._resolve(s_end, text)
        d_port = self._resolve(d_end, text)
        if s_port.direction != "out":
            raise DiagramError(
                self._where(f"connection '{text}': '{s_port.path}' is an input, not an output")
            )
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
        self.connections.append(Connection(s_port, d_port, s_end.lo, s_end.hi))
        self._plans.clear()
        return self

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
            raise DiagramError(
                self._where(
                    f"connection '{text}': unknown block "
                    f"'{end.block}'{suggest(end.block, self.blocks)}"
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

    def build(self, scheme: str | None = None) -> Plan:
        """Validate the diagram and return its execution plan (cached per scheme)."""
        scheme = scheme or self.settings.scheme
        if scheme not in SCHEMES:
            raise DiagramError(
                self._where(
                    f"unknown scheme {scheme!r}{suggest(scheme, SCHEMES)}; "
                    f"valid: {', '.join(SCHEMES)}"
                )
            )
        plan = self._plans.get(scheme)
        if plan is None:
            plan = self._build(scheme)  # type: ignore[arg-type]
            self._plans[scheme] = plan
        return plan

    def _build(self, scheme: Scheme) -> Plan:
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
        order = self._order(incoming) if scheme == "gauss-seidel" else list(self.blocks.values())

        out_offset: dict[Port, int] = {}
        block_columns: dict[str, tuple[int, int]] = {}
        col = 0
        for block in order:
            start = col
            for port in block.out_ports.values():
                assert port.width is not None
                out_offset[port] = col
                col += port.width
            block_columns[block.name] = (start, col - start)
        source: dict[Port, tuple[int, int]] = {}
        for dst, conn in incoming.items():
            width = conn.width
            assert width is not None
            source[dst] = (out_offset[conn.src] + (conn.lo or 0), width)
        return Plan(scheme, order, out_offset, col, source, block_columns)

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
            for port in block.in_ports.values():
                if port not in incoming:
                    raise DiagramError(self._where(f"input '{port.path}' is not connected"))
        return incoming

    def _resolve_ports(self, attr: Literal["width", "unit"]) -> None:
        while True:
            changed = True
            while changed:
                changed = False
                for conn in self.connections:
                    changed |= self._propagate(conn, attr)
                for block in self.blocks.values():
                    try:
                        changed |= (
                            block.resolve_widths() if attr == "width" else block.resolve_units()
                        )
                    except DiagramError as exc:
                        raise DiagramError(self._where(str(exc))) from None
            if attr == "unit":
                return
            # stuck with open widths: the first block that has a fallback applies it
            # (any() stops there), then propagation resumes
            stuck = (b for b in self.blocks.values() if _has_open_width(b))
            try:
                if not any(b.default_widths() for b in stuck):
                    break
            except DiagramError as exc:
                raise DiagramError(self._where(str(exc))) from None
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

    def _order(self, incoming: dict[Port, Connection]) -> list[Block]:
        """Kahn's algorithm over feedthrough edges, ties broken by declaration order."""
        blocks = list(self.blocks.values())
        index = {b.name: i for i, b in enumerate(blocks)}
        succ: dict[str, list[Connection]] = {b.name: [] for b in blocks}
        indeg = dict.fromkeys(index, 0)
        for dst, conn in incoming.items():
            if dst.block.feedthrough and conn.src.block is not dst.block:
                succ[conn.src.block.name].append(conn)
                indeg[dst.block.name] += 1
            elif dst.block.feedthrough:  # a feedthrough block fed by itself
                raise DiagramError(
                    self._where(
                        "algebraic loop (a cycle of direct-feedthrough ports): "
                        f"{conn.src_text} -> {dst.path} -> {conn.src_text}"
                    )
                )
        ready = sorted((index[n] for n, d in indeg.items() if d == 0))
        order: list[Block] = []
        while ready:
            i = ready.pop(0)
            block = blocks[i]
            order.append(block)
            for conn in succ[block.name]:
                name = conn.dst.block.name
                indeg[name] -= 1
                if indeg[name] == 0:
                    ready.append(index[name])
                    ready.sort()
        if len(order) < len(blocks):
            raise DiagramError(self._where(self._describe_loop(succ, indeg)))
        return order

    def _describe_loop(self, succ: dict[str, list[Connection]], indeg: dict[str, int]) -> str:
        remaining = {n for n, d in indeg.items() if d > 0}
        # walk backwards along remaining feedthrough edges until a block repeats: a cycle
        pred: dict[str, Connection] = {}
        for name in remaining:
            for conn in succ[name]:
                if conn.dst.block.name in remaining:
                    pred.setdefault(conn.dst.block.name, conn)
        start = min(remaining, key=lambda n: list(self.blocks).index(n))
        seen: list[str] = []
        node = start
        while node not in seen:
            seen.append(node)
            node = pred[node].src.block.name
        cycle = seen[seen.index(node) :]
        cycle.reverse()  # in signal-flow order
        # rotate so the cycle starts at its first-declared block
        first = min(range(len(cycle)), key=lambda i: list(self.blocks).index(cycle[i]))
        cycle = cycle[first:] + cycle[:first]
        links = [pred[cycle[(i + 1) % len(cycle)]] for i in range(len(cycle))]
        parts = []
        for conn in links:
            parts += [conn.src_text, conn.dst.path]
        parts.append(links[0].src_text)
        return "algebraic loop (a cycle of direct-feedthrough ports): " + " -> ".join(parts)

    # ------------------------------------------------------------------ inspection

    def describe(self, scheme: str | None = None) -> str:
        """A text summary: blocks in execution order with rates, ports, widths and units."""
        plan = self.build(scheme)
        lines = [
            f"diagram '{self.name}' ({plan.scheme}): {len(plan.order)} blocks, "
            f"{len(self.connections)} connection{'' if len(self.connections) == 1 else 's'}, "
            f"{plan.width} output channels in all"
        ]
        for i, block in enumerate(plan.order, 1):
            rate = f", every {block.rate} ticks" if block.rate > 1 else ""
            kind = "feedthrough" if block.feedthrough else "no feedthrough"
            lines.append(f"{i:3d}. {block.name} ({type(block).__name__}, {kind}{rate})")
            for port in (*block.in_ports.values(), *block.out_ports.values()):
                unit = f" [{port.unit}]" if port.unit else ""
                arrow = "<-" if port.direction == "in" else "->"
                src = ""
                if port.direction == "in":
                    conn = next(c for c in self.connections if c.dst is port)
                    src = f" from {conn.src_text}"
                lines.append(f"       {arrow} {port.name} ({port.width}){unit}{src}")
        return "\n".join(lines)


def parameters_of(diagram: Diagram) -> dict[str, Any]:
    """Every declared parameter as ``{"block.param": value}``."""
    return {f"{b.name}.{k}": v for b in diagram.blocks.values() for k, v in b.parameters.items()}


def _has_open_width(block: Block) -> bool:
    return any(p.width is None for p in (*block.in_ports.values(), *block.out_ports.values()))
