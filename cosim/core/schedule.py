"""The execution order of a diagram's outputs: a graph over output groups, not blocks.

Every block contributes one node per output group (:meth:`Block.output_groups`): a group
of state-only outputs needs no input, a feedthrough group needs the inputs it depends on.
A connection ``a.y -> b.u`` is an edge from the node that computes ``a.y`` to every node of
``b`` whose group depends on ``b.u``. The order is a topological sort of that graph, ties
broken by declaration order (block, then group), so it is deterministic.

A strongly connected component of more than one node (or a node feeding itself) is an
algebraic loop. With ``algebraic_loops = "error"`` it is a build error that names one
cycle through it port by port; with ``"solve"`` it becomes a :class:`Loop` step: the loop is
cut at input ports (the targets of the back edges of a depth-first search from its first
declared node), its nodes are ordered without those edges, and the master solves for the
values of the cut inputs every tick (:mod:`cosim.core.loops`).
"""

from __future__ import annotations

import heapq
from collections.abc import Iterator
from dataclasses import dataclass, field

from cosim.core.block import Block, OutputGroup, Port


@dataclass(eq=False)
class Node:
    """One output group of one block: a call of the tick's output phase."""

    block: Block
    group: OutputGroup
    position: int  # declaration order: the tie-breaker of the sort

    @property
    def label(self) -> str:
        """``"arm"``, or ``"arm (state outputs)"`` for a block with two groups."""
        if self.group.kind == "all":
            return self.block.name
        if self.group.kind == "dependency":
            return f"{self.block.name} (outputs {', '.join(p.name for p in self.group.ports)})"
        return f"{self.block.name} ({self.group.kind} outputs)"

    def __repr__(self) -> str:
        return f"Node({self.label})"


@dataclass(eq=False)
class Edge:
    """``src`` computes the output that feeds input ``port`` of ``dst``."""

    src: Node
    dst: Node
    port: Port  # the destination input
    text: str  # the connection's source reference, "a.y" or "a.y[2:4]"


@dataclass(eq=False)
class Loop:
    """An algebraic loop solved every tick: its nodes in evaluation order and the cut
    (torn) inputs whose values the solver iterates on."""

    index: int
    nodes: list[Node]
    tears: list[Port]
    cycle: str  # one cycle through the loop, port by port

    @property
    def width(self) -> int:
        """The number of unknowns: the channels of the torn inputs."""
        return sum(p.width or 0 for p in self.tears)


Step = Node | Loop


@dataclass
class Schedule:
    """The output phase of a tick: nodes and loops in order."""

    steps: list[Step]
    nodes: list[Node] = field(default_factory=list)  # every node, in execution order

    def __post_init__(self) -> None:
        if not self.nodes:
            for s in self.steps:
                self.nodes.extend(s.nodes if isinstance(s, Loop) else [s])

    @property
    def loops(self) -> list[Loop]:
        return [s for s in self.steps if isinstance(s, Loop)]


class AlgebraicLoopError(Exception):
    """Raised by :func:`schedule` with the message naming the cycle's ports."""


def make_nodes(blocks: list[Block]) -> list[Node]:
    """Every output group of every block, in declaration order."""
    nodes: list[Node] = []
    for block in blocks:
        for group in block.output_groups():
            nodes.append(Node(block, group, len(nodes)))
    return nodes


def make_edges(nodes: list[Node], incoming: dict[Port, tuple[Port, str]]) -> list[Edge]:
    """The dependency edges; ``incoming`` maps each input to (source output, source text)."""
    of_output: dict[int, Node] = {id(p): n for n in nodes for p in n.group.ports}
    edges = []
    for node in nodes:
        for dst in node.group.depends:
            src_port, text = incoming[dst]
            edges.append(Edge(of_output[id(src_port)], node, dst, text))
    return edges


def schedule(nodes: list[Node], edges: list[Edge], solve: bool) -> Schedule:
    """Order ``nodes``; algebraic loops become :class:`Loop` steps (``solve``) or raise
    :class:`AlgebraicLoopError`."""
    succ: dict[int, list[Edge]] = {id(n): [] for n in nodes}
    for e in edges:
        succ[id(e.src)].append(e)
    comps = _components(nodes, succ)
    comp_of = {id(n): i for i, c in enumerate(comps) for n in c}
    # Kahn's algorithm on the condensation, the smallest declaration position first
    indeg = [0] * len(comps)
    out: list[set[int]] = [set() for _ in comps]
    for e in edges:
        a, b = comp_of[id(e.src)], comp_of[id(e.dst)]
        if a != b and b not in out[a]:
            out[a].add(b)
            indeg[b] += 1
    ready = [(min(n.position for n in c), i) for i, c in enumerate(comps) if indeg[i] == 0]
    heapq.heapify(ready)
    steps: list[Step] = []
    while ready:
        _, i = heapq.heappop(ready)
        comp = comps[i]
        inner = [e for n in comp for e in succ[id(n)] if comp_of[id(e.dst)] == i]
        if len(comp) == 1 and not inner:
            steps.append(comp[0])
        else:
            cycle = _describe_cycle(comp, inner)
            if not solve:
                raise AlgebraicLoopError(
                    f"algebraic loop (a cycle of direct-feedthrough ports): {cycle}"
                    + _unsplit_hint(inner)
                )
            steps.append(_tear(len([s for s in steps if isinstance(s, Loop)]), comp, inner, cycle))
        for j in sorted(out[i]):
            indeg[j] -= 1
            if indeg[j] == 0:
                heapq.heappush(ready, (min(n.position for n in comps[j]), j))
    return Schedule(steps)


def _components(nodes: list[Node], succ: dict[int, list[Edge]]) -> list[list[Node]]:
    """Tarjan's strongly connected components (iterative), each sorted by position."""
    index: dict[int, int] = {}
    low: dict[int, int] = {}
    on_stack: set[int] = set()
    stack: list[Node] = []
    comps: list[list[Node]] = []
    counter = 0
    for root in nodes:
        if id(root) in index:
            continue
        work: list[tuple[Node, Iterator[Edge]]] = [(root, iter(succ[id(root)]))]
        index[id(root)] = low[id(root)] = counter
        counter += 1
        stack.append(root)
        on_stack.add(id(root))
        while work:
            node, it = work[-1]
            advanced = False
            for e in it:
                w = e.dst
                if id(w) not in index:
                    index[id(w)] = low[id(w)] = counter
                    counter += 1
                    stack.append(w)
                    on_stack.add(id(w))
                    work.append((w, iter(succ[id(w)])))
                    advanced = True
                    break
                if id(w) in on_stack:
                    low[id(node)] = min(low[id(node)], index[id(w)])
            if advanced:
                continue
            work.pop()
            if work:
                parent = work[-1][0]
                low[id(parent)] = min(low[id(parent)], low[id(node)])
            if low[id(node)] == index[id(node)]:
                comp = []
                while True:
                    w = stack.pop()
                    on_stack.discard(id(w))
                    comp.append(w)
                    if w is node:
                        break
                comps.append(sorted(comp, key=lambda n: n.position))
    return comps


def _unsplit_hint(inner: list[Edge]) -> str:
    """Why a port declared without feedthrough is in a loop: its block computes every
    output in ``outputs()`` (one group, which needs the inputs), so the port's declaration
    cannot take effect until the block splits its outputs (``state_outputs``)."""
    for e in inner:
        if e.src.group.kind != "all":
            continue
        name = e.text.split("[", 1)[0].rsplit(".", 1)[-1]
        port = e.src.block.out_ports.get(name)
        if port is not None and not port.feedthrough:
            block = e.src.block
            return (
                f"; {block.name}.{name} is declared without feedthrough, but "
                f"{type(block).__name__} computes every output in one call, after its "
                "inputs: to break the loop there it must split its outputs (state_outputs(), "
                "or a kernel block's state_output_kernel; docs/writing-blocks.md)"
            )
    return ""


def _describe_cycle(comp: list[Node], inner: list[Edge]) -> str:
    """One shortest cycle through the first-declared node, as ``a.y -> b.u -> b.y -> ...``."""
    start = comp[0]
    succ: dict[int, list[Edge]] = {}
    for e in inner:
        succ.setdefault(id(e.src), []).append(e)
    # breadth-first from start back to start
    back: dict[int, Edge] = {}
    frontier = [start]
    found: Edge | None = None
    while frontier and found is None:
        nxt = []
        for node in frontier:
            for e in succ.get(id(node), []):
                if e.dst is start:
                    found = e
                    break
                if id(e.dst) not in back:
                    back[id(e.dst)] = e
                    nxt.append(e.dst)
            if found is not None:
                break
        frontier = nxt
    assert found is not None
    links = [found]
    while links[-1].src is not start:
        links.append(back[id(links[-1].src)])
    links.reverse()
    # each link leaves its source node through an output; name the output it comes from
    parts: list[str] = []
    for e in links:
        parts += [e.text, e.port.path]
    parts.append(links[0].text)
    return " -> ".join(parts)


def _tear(index: int, comp: list[Node], inner: list[Edge], cycle: str) -> Loop:
    """Cut the loop at the inputs of the back edges of a depth-first search, then order."""
    succ: dict[int, list[Edge]] = {}
    for e in inner:
        succ.setdefault(id(e.src), []).append(e)
    torn: dict[int, Port] = {}
    state: dict[int, int] = {}  # 1 on the DFS stack, 2 done
    for root in comp:
        if id(root) in state:
            continue
        state[id(root)] = 1
        work: list[tuple[Node, Iterator[Edge]]] = [(root, iter(succ.get(id(root), [])))]
        while work:
            node, it = work[-1]
            for e in it:
                if id(e.port) in torn:
                    continue
                s = state.get(id(e.dst))
                if s == 1:  # a back edge closes a cycle: cut its input
                    torn[id(e.port)] = e.port
                elif s is None:
                    state[id(e.dst)] = 1
                    work.append((e.dst, iter(succ.get(id(e.dst), []))))
                    break
            else:
                state[id(node)] = 2
                work.pop()
    kept = [e for e in inner if id(e.port) not in torn]
    indeg = {id(n): 0 for n in comp}
    for e in kept:
        indeg[id(e.dst)] += 1
    ready = [(n.position, n) for n in comp if indeg[id(n)] == 0]
    heapq.heapify(ready)
    order: list[Node] = []
    out = {id(n): [e for e in kept if e.src is n] for n in comp}
    while ready:
        _, node = heapq.heappop(ready)
        order.append(node)
        for e in out[id(node)]:
            indeg[id(e.dst)] -= 1
            if indeg[id(e.dst)] == 0:
                heapq.heappush(ready, (e.dst.position, e.dst))
    assert len(order) == len(comp), "tearing left a cycle"
    tears = sorted(torn.values(), key=lambda p: (comp.index(_node_of(comp, p)), p.name))
    return Loop(index, order, tears, cycle)


def _node_of(comp: list[Node], port: Port) -> Node:
    return next(n for n in comp if port in n.group.depends)
