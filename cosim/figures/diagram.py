"""The block diagram drawn from its wiring (``cosim diagram``), pure matplotlib.

Layout
------
1. The diagram is built (:meth:`cosim.core.diagram.Diagram.build`), so every port has
   its width.
2. **Feedback edges.** A depth-first search over the block graph (one edge per
   connection, from its source block to its destination block) starts from the blocks
   without inputs, in declaration order, then from any block not yet reached; an edge
   to a block still on the search stack closes a cycle and is a feedback edge (a
   self-loop too). The others form an acyclic graph.
3. **Layers.** A block's layer is the longest path to it over the non-feedback edges
   (sources in layer 0); layers are laid out left to right.
4. **Order.** Within a layer blocks start in declaration order, then a few sweeps sort
   them by the mean position of their neighbours in the previous layer (barycentre
   heuristic, fewer crossings).
5. **Boxes.** One rounded box per block: its name and type in a band across its top
   (:data:`HEADER` high, above every port, so the type never runs into a port's name),
   the input ports evenly along the left side below it, the outputs along the right
   side, named; a multi-rate block's ``every N ticks`` at the bottom.
6. **Routes.** Orthogonal polylines (one line per connection) with one arrow head
   (:class:`~matplotlib.patches.FancyArrowPatch`) at the input port. A connection to
   the next layer turns once in the gap between the layers; a longer forward one runs
   above all boxes; a feedback edge leaves its source to the right, runs back *below*
   all boxes and enters its destination from the left. Every vertical segment has its
   own lane in its gap, and long routes nest: the longest span takes the outermost
   corridor and lanes (then, below, the higher source port; above, the lower one), so
   nested routes do not cross.
7. **Labels.** Each connected output is labelled once, just right of its port, with the
   signal name and width: ``q [6]`` (a channel selection: ``y[0:2] [2]``).

Artists carry ``gid`` values so that they can be found again: ``"block:<name>"`` on the
boxes, ``"connection:<src> -> <dst>"`` on the routes, ``"arrow:<src> -> <dst>"`` on their
heads, ``"label:<src>"`` on the labels, ``"name:<block>"``, ``"type:<block>"`` and
``"port:<block>.<port>"`` on the texts in the boxes.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from cosim.figures import style
from cosim.figures.style import styled

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from cosim.core.block import Block
    from cosim.core.diagram import Connection, Diagram

# Geometry in data units (1 unit = SCALE inches on the page).
SCALE = 0.5
BOX_W = 2.2
PORT_PITCH = 0.5
BOX_MIN_H = 1.1
HEADER = 0.75  # the band at a box's top holding its name and type, above every port
V_GAP = 0.8  # between boxes of one layer
LABEL_ROOM = 1.7  # right of an output port, before the first lane
LANE = 0.22  # spacing of vertical lanes in a gap
LANE_MARGIN = 0.35  # last lane to the next layer's boxes
CORRIDOR = 0.45  # first corridor above/below the boxes, and their spacing
SWEEPS = 4


@dataclass
class _Node:
    block: Block
    index: int  # declaration order
    layer: int = 0
    order: float = 0.0
    x: float = 0.0  # left edge
    y: float = 0.0  # top edge
    h: float = BOX_MIN_H
    port_y: dict[str, float] = field(default_factory=dict)  # port path -> y

    @property
    def name(self) -> str:
        return self.block.name


@dataclass
class _Edge:
    conn: Connection
    src: str
    dst: str
    feedback: bool = False


def feedback_edges(names: Sequence[str], edges: Sequence[tuple[str, str]]) -> set[int]:
    """Indices of the feedback edges among ``edges`` (src, dst) over the blocks ``names``
    (declaration order): the back edges of a depth-first search from the blocks without
    incoming edges, then from any block not yet reached (module docstring)."""
    succ: dict[str, list[int]] = {n: [] for n in names}
    indeg = dict.fromkeys(names, 0)
    for i, (s, d) in enumerate(edges):
        succ[s].append(i)
        indeg[d] += 1
    state = dict.fromkeys(names, 0)  # 0 new, 1 on the stack, 2 done
    back: set[int] = set()
    roots = [n for n in names if indeg[n] == 0] + list(names)
    for root in roots:
        if state[root]:
            continue
        state[root] = 1
        stack = [(root, iter(succ[root]))]
        while stack:
            node, it = stack[-1]
            i = next(it, None)
            if i is None:
                state[node] = 2
                stack.pop()
                continue
            d = edges[i][1]
            if state[d] == 1:
                back.add(i)
            elif state[d] == 0:
                state[d] = 1
                stack.append((d, iter(succ[d])))
    return back


def layers(names: Sequence[str], edges: Sequence[tuple[str, str]], feedback: set[int]) -> dict[
    str, int
]:  # fmt: skip
    """Longest-path layer of every block over the non-feedback edges (sources: 0)."""
    fwd = [e for i, e in enumerate(edges) if i not in feedback]
    layer = dict.fromkeys(names, 0)
    # the forward graph is acyclic: relaxing |V| times reaches the longest paths
    for _ in range(len(names)):
        changed = False
        for s, d in fwd:
            if layer[d] < layer[s] + 1:
                layer[d] = layer[s] + 1
                changed = True
        if not changed:
            break
    return layer


def _signal_text(conn: Connection) -> str:
    return f"{conn.src_text.split('.', 1)[1]} [{conn.width}]"


@styled
def diagram_figure(
    diagram: Diagram, *, scheme: str | None = None, title: str | None = None
) -> Figure:
    """Draw a diagram's blocks and connections (layout: module docstring).

    Parameters
    ----------
    diagram
        The diagram; it is built (checked) first, so a wiring error raises
        :class:`~cosim.errors.DiagramError` / :class:`~cosim.errors.ConfigError`.
    scheme
        Coupling scheme it is built for (default: the diagram's own); named in the title.
    title
        Figure title (default: the diagram's name and scheme).

    Returns
    -------
    Figure
        One axes without frame, equal aspect: one box per block, one arrow per
        connection, one label per connected output.
    """
    from matplotlib.patches import FancyArrowPatch, FancyBboxPatch

    plan = diagram.build(scheme)
    nodes, edges = _place_blocks(diagram)
    routes = _route(nodes, edges)
    y_top, y_bottom = _extent(nodes)

    fig = style.figure(1.0, 1.0, layout=None)
    ax = fig.add_axes((0.0, 0.0, 1.0, 1.0))
    ax.set_axis_off()
    ax.grid(False)

    for e, pts in zip(edges, routes, strict=True):
        color = "0.15" if not e.feedback else "#7a1f1f"
        ax.plot([p[0] for p in pts], [p[1] for p in pts], color=color, linewidth=1.1,
                solid_joinstyle="miter", gid=f"connection:{e.conn}", zorder=2)  # fmt: skip
        head = FancyArrowPatch(pts[-2], pts[-1], arrowstyle="-|>", mutation_scale=9,
                               shrinkA=0.0, shrinkB=0.0, color=color, linewidth=1.1,
                               gid=f"arrow:{e.conn}", zorder=2)  # fmt: skip
        ax.add_patch(head)

    labelled: set[str] = set()
    for e in edges:
        key = e.conn.src_text
        if key in labelled:
            continue
        labelled.add(key)
        src = nodes[e.src]
        ax.text(src.x + BOX_W + 0.1, src.port_y[e.conn.src.path] + 0.06, _signal_text(e.conn),
                fontsize=7, ha="left", va="bottom", color="#1a3e72", gid=f"label:{key}",
                zorder=4)  # fmt: skip

    for node in nodes.values():
        box = FancyBboxPatch((node.x, node.y - node.h), BOX_W, node.h,
                             boxstyle="round,pad=0,rounding_size=0.12", facecolor="#eef3fa",
                             edgecolor="#2f4b7c", linewidth=1.2, gid=f"block:{node.name}",
                             zorder=3)  # fmt: skip
        ax.add_patch(box)
        cx = node.x + BOX_W / 2
        ax.text(cx, node.y - 0.1, node.name, ha="center", va="top", fontsize=8,
                fontweight="bold", zorder=4, gid=f"name:{node.name}")  # fmt: skip
        ax.text(cx, node.y - 0.42, type(node.block).__name__, ha="center", va="top",
                fontsize=6.5, style="italic", color="0.3", zorder=4,
                gid=f"type:{node.name}")  # fmt: skip
        if node.block.rate > 1:
            ax.text(cx, node.y - node.h + 0.06, f"every {node.block.rate} ticks", ha="center",
                    va="bottom", fontsize=6, color="0.3", zorder=4)  # fmt: skip
        for port in node.block.in_ports.values():
            ax.text(node.x + 0.07, node.port_y[port.path], port.name, ha="left", va="center",
                    fontsize=6, color="0.35", zorder=4, gid=f"port:{port.path}")  # fmt: skip
        for port in node.block.out_ports.values():
            ax.text(node.x + BOX_W - 0.07, node.port_y[port.path], port.name, ha="right",
                    va="center", fontsize=6, color="0.35", zorder=4,
                    gid=f"port:{port.path}")  # fmt: skip

    xs = [p[0] for r in routes for p in r] + [n.x for n in nodes.values()]
    xs += [n.x + BOX_W + LABEL_ROOM for n in nodes.values()]
    ys = [p[1] for r in routes for p in r] + [y_top, y_bottom]
    x_lo, x_hi = min(xs) - 0.3, max(xs) + 0.1
    y_lo, y_hi = min(ys) - 0.35, max(ys) + 0.9
    ax.set_xlim(x_lo, x_hi)
    ax.set_ylim(y_lo, y_hi)
    ax.set_aspect("equal")
    fig.set_size_inches(SCALE * (x_hi - x_lo), SCALE * (y_hi - y_lo))
    heading = title if title is not None else (
        f"{diagram.name} ({plan.scheme}): {len(nodes)} blocks, "
        f"{len(edges)} connection{'s' if len(edges) != 1 else ''}"
    )  # fmt: skip
    ax.text(0.5 * (x_lo + x_hi), y_hi - 0.15, heading, ha="center", va="top", fontsize=9,
            fontweight="bold")  # fmt: skip
    return fig


def _place_blocks(diagram: Diagram) -> tuple[dict[str, _Node], list[_Edge]]:
    """Steps 2-5: feedback edges, layers, order within the layers, box heights and the
    vertical positions (each layer centred on y = 0; x is set by :func:`_route`)."""
    nodes = {b.name: _Node(b, i) for i, b in enumerate(diagram.blocks.values())}
    edges = [_Edge(c, c.src.block.name, c.dst.block.name) for c in diagram.connections]
    pairs = [(e.src, e.dst) for e in edges]
    back = feedback_edges(list(nodes), pairs)
    for i in back:
        edges[i].feedback = True
    layer_of = layers(list(nodes), pairs, back)
    columns: list[list[_Node]] = [[] for _ in range(max(layer_of.values(), default=0) + 1)]
    for node in nodes.values():
        node.layer = layer_of[node.name]
        columns[node.layer].append(node)
    _order(columns, edges, nodes)
    for col in columns:
        for node in col:
            n_ports = max(len(node.block.in_ports), len(node.block.out_ports), 1)
            node.h = max(BOX_MIN_H, HEADER + PORT_PITCH * (n_ports + 1) - 0.25)
        top = (sum(n.h for n in col) + V_GAP * (len(col) - 1)) / 2
        for node in col:
            node.y = top
            top -= node.h + V_GAP
            _place_ports(node)
    return nodes, edges


def _route(nodes: dict[str, _Node], edges: list[_Edge]) -> list[list[tuple[float, float]]]:
    """Step 6: the lanes of every gap, the gaps' widths (so the layers' x) and each
    connection's polyline, from its output port to its input port.

    Kinds: "turn" (to the next layer), "above" (a longer forward edge), "below"
    (feedback). Long edges nest: the longest span (then the highest source port below,
    the lowest above) takes the outermost corridor and the outermost lanes.
    """
    n_layers = max((n.layer for n in nodes.values()), default=0) + 1

    def span(e: _Edge) -> int:
        return abs(nodes[e.dst].layer - nodes[e.src].layer)

    def y_src(e: _Edge) -> float:
        return nodes[e.src].port_y[e.conn.src.path]

    kind = ["below" if e.feedback else ("turn" if span(e) == 1 else "above") for e in edges]
    outer: dict[int, int] = {}  # edge -> rank among its kind, 0 = innermost
    for side, sign in (("below", 1.0), ("above", -1.0)):
        group = [i for i in range(len(edges)) if kind[i] == side]
        group.sort(key=lambda i, sign=sign: (span(edges[i]), sign * y_src(edges[i])))
        for r, i in enumerate(group):
            outer[i] = r
    # lanes of gap k (right of layer k; gap -1 left of layer 0), left to right:
    # above-exits (outer left), turns, below-exits (outer right), below-entries (outer
    # left), above-entries (outer right)
    slots: dict[int, list[tuple[tuple[int, float], int, str]]] = {}
    for i, e in enumerate(edges):
        s_, d_ = nodes[e.src].layer, nodes[e.dst].layer
        if kind[i] == "turn":
            slots.setdefault(s_, []).append(((1, 0.0), i, "turn"))
            continue
        r = outer[i]
        exit_key = (0, -r) if kind[i] == "above" else (2, r)
        entry_key = (4, r) if kind[i] == "above" else (3, -r)
        slots.setdefault(s_, []).append((exit_key, i, "exit"))
        slots.setdefault(d_ - 1, []).append((entry_key, i, "entry"))
    lanes = {k: [(i, role) for _, i, role in sorted(v, key=lambda m: m[0])]
             for k, v in slots.items()}  # fmt: skip
    gap_w = {k: LABEL_ROOM + LANE * max(len(v) - 1, 0) + LANE_MARGIN for k, v in lanes.items()}
    layer_x = [LANE * len(lanes[-1]) + LANE_MARGIN if -1 in lanes else 0.0]
    for k in range(n_layers - 1):
        layer_x.append(layer_x[-1] + BOX_W + gap_w.get(k, LABEL_ROOM))
    for node in nodes.values():
        node.x = layer_x[node.layer]
    lane_x: dict[tuple[int, str], float] = {}
    for k, members in lanes.items():
        first = layer_x[k] + BOX_W + LABEL_ROOM if k >= 0 else 0.0
        for j, (i, role) in enumerate(members):
            lane_x[(i, role)] = first + LANE * j

    y_top, y_bottom = _extent(nodes)
    routes = []
    for i, e in enumerate(edges):
        src, dst = nodes[e.src], nodes[e.dst]
        x0, y0 = src.x + BOX_W, src.port_y[e.conn.src.path]
        x1, y1 = dst.x, dst.port_y[e.conn.dst.path]
        if kind[i] == "turn":
            xm = lane_x[(i, "turn")]
            pts = [(x0, y0), (xm, y0), (xm, y1), (x1, y1)]
        else:
            yc = (y_bottom - CORRIDOR * (outer[i] + 1) if kind[i] == "below"
                  else y_top + CORRIDOR * (outer[i] + 1))  # fmt: skip
            xa, xb = lane_x[(i, "exit")], lane_x[(i, "entry")]
            pts = [(x0, y0), (xa, y0), (xa, yc), (xb, yc), (xb, y1), (x1, y1)]
        routes.append(_simplify(pts))
    return routes


def _extent(nodes: dict[str, _Node]) -> tuple[float, float]:
    """The top of the highest box and the bottom of the lowest (0, 0 without blocks)."""
    return (max((n.y for n in nodes.values()), default=0.0),
            min((n.y - n.h for n in nodes.values()), default=0.0))  # fmt: skip


def _place_ports(node: _Node) -> None:
    for ports in (node.block.in_ports, node.block.out_ports):
        k = len(ports)
        for j, port in enumerate(ports.values()):
            node.port_y[port.path] = node.y - HEADER - (node.h - HEADER) * (j + 1) / (k + 1)


def _order(columns: list[list[_Node]], edges: list[_Edge], nodes: dict[str, _Node]) -> None:
    """Barycentre sweeps over the forward edges (module docstring, step 4)."""
    for col in columns:
        for j, node in enumerate(col):
            node.order = float(j)
    preds: dict[str, list[str]] = {}
    for e in edges:
        if not e.feedback:
            preds.setdefault(e.dst, []).append(e.src)
    for _ in range(SWEEPS):
        for col in columns[1:]:
            for node in col:
                ps = preds.get(node.name, [])
                if ps:
                    node.order = sum(nodes[p].order for p in ps) / len(ps)
            col.sort(key=lambda n: (n.order, n.index))
            for j, node in enumerate(col):
                node.order = float(j)


def _simplify(pts: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """Drop repeated points and the middle one of three collinear points."""
    out: list[tuple[float, float]] = []
    for p in pts:
        if out and abs(out[-1][0] - p[0]) < 1e-12 and abs(out[-1][1] - p[1]) < 1e-12:
            continue
        if len(out) >= 2:
            (ax_, ay), (bx, by) = out[-2], out[-1]
            if (abs(ax_ - bx) < 1e-12 and abs(bx - p[0]) < 1e-12) or (
                abs(ay - by) < 1e-12 and abs(by - p[1]) < 1e-12
            ):
                out[-1] = p
                continue
        out.append(p)
    return out


__all__ = ["diagram_figure", "feedback_edges", "layers"]
