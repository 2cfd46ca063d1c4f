"""The block diagram's geometry for the page's SVG, from the layout of ``cosim diagram``.

:mod:`cosim.figures.diagram` places the blocks (feedback edges, layers, barycentre order)
and routes the connections; this module runs the same two steps and hands the result to
the page as plain numbers (data units, y up), without matplotlib.
"""

from __future__ import annotations

from typing import Any

from cosim.core.diagram import Diagram


def diagram_layout(diagram: Diagram) -> dict[str, Any]:
    """Boxes, ports, routes and labels of ``diagram`` (built first, so ports have widths).

    Returns
    -------
    dict
        ``blocks``: ``{name, type, rate, x, y, w, h, inputs: [{name, y}], outputs: [...]}``
        (x the left edge, y the top edge); ``connections``: ``{src, dst, feedback,
        points: [[x, y], ...]}``; ``labels``: ``{text, x, y}``; ``extent``: ``[x0, y0, x1,
        y1]``.
    """
    from cosim.figures.diagram import BOX_W, LABEL_ROOM, _extent, _place_blocks, _route

    diagram.build()
    nodes, edges = _place_blocks(diagram)
    routes = _route(nodes, edges)
    y_top, y_bottom = _extent(nodes)
    blocks = []
    for node in nodes.values():
        b = node.block
        blocks.append(
            {
                "name": node.name,
                "type": type(b).__name__,
                "rate": b.rate,
                "x": node.x,
                "y": node.y,
                "w": BOX_W,
                "h": node.h,
                "inputs": [{"name": p.name, "y": node.port_y[p.path]} for p in b.in_ports.values()],
                "outputs": [
                    {"name": p.name, "y": node.port_y[p.path]} for p in b.out_ports.values()
                ],
            }
        )
    connections = [
        {
            "src": e.conn.src_text,
            "dst": str(e.conn).split("->")[-1].strip(),
            "feedback": e.feedback,
            "points": [[x, y] for x, y in pts],
        }
        for e, pts in zip(edges, routes, strict=True)
    ]
    labels, seen = [], set()
    for e in edges:
        key = e.conn.src_text
        if key in seen:
            continue
        seen.add(key)
        src = nodes[e.src]
        labels.append(
            {
                "text": f"{key.split('.', 1)[1]} [{e.conn.width}]",
                "x": src.x + BOX_W + 0.1,
                "y": src.port_y[e.conn.src.path] + 0.06,
            }
        )
    xs = [p[0] for r in routes for p in r] + [n.x for n in nodes.values()]
    xs += [n.x + BOX_W + LABEL_ROOM for n in nodes.values()]
    ys = [p[1] for r in routes for p in r] + [y_top, y_bottom]
    extent = [min(xs) - 0.3, min(ys) - 0.35, max(xs) + 0.1, max(ys) + 0.3]
    return {"blocks": blocks, "connections": connections, "labels": labels, "extent": extent}
