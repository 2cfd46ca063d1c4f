"""The block-diagram drawing: one box per block, one arrow per connection ending at its
input port, labels with the built widths, layers left to right, feedback routed below.

Reference: the diagram's own wiring (the connections, the widths ``build()`` resolves)
and the hand-derived layering and feedback sets of small graphs.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cosim.config import load_diagram
from cosim.core.block import Block
from cosim.core.diagram import Diagram
from cosim.errors import DiagramError
from cosim.figures.diagram import diagram_figure, feedback_edges, layers

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = sorted((ROOT / "models" / "diagrams").glob("*.toml"))


class _Mock(Block):
    """A block with the given ports (no behaviour: only drawn)."""

    def __init__(self, name: str, ins: list[tuple[str, int]], outs: list[tuple[str, int]]):
        super().__init__(name)
        for port, width in ins:
            self.declare_input(port, width)
        for port, width in outs:
            self.declare_output(port, width, feedthrough=bool(ins))


def arm_loop() -> Diagram:
    """planner -> pid -> servo -> arm, with arm.q -> pid.meas and the flexible-joint
    feedback arm.q, arm.qd -> servo."""
    d = Diagram("arm_loop")
    d.add(
        _Mock("planner", [], [("q", 6), ("qd", 6), ("qdd", 6)]),
        _Mock("pid", [("ref", 6), ("meas", 6)], [("u", 6)]),
        _Mock("servo", [("u", 6), ("q", 6), ("qd", 6)], [("tau", 6), ("theta", 6)]),
        _Mock("arm", [("tau", 6)], [("q", 6), ("qd", 6), ("pose", 16)]),
    )
    d["arm"].out_ports["q"].feedthrough = False  # state outputs: no algebraic loop
    d["arm"].out_ports["qd"].feedthrough = False
    d["arm"].out_ports["pose"].feedthrough = False
    for c in ("planner.q -> pid.ref", "arm.q -> pid.meas", "pid.u -> servo.u",
              "servo.tau -> arm.tau", "arm.q -> servo.q", "arm.qd -> servo.qd"):  # fmt: skip
        d.connect(c)
    return d


def _parts(fig):  # type: ignore[no-untyped-def]
    (ax,) = fig.axes
    boxes = {p.get_gid()[6:]: p for p in ax.patches if str(p.get_gid()).startswith("block:")}
    routes = {ln.get_gid()[11:]: ln for ln in ax.get_lines()
              if str(ln.get_gid()).startswith("connection:")}  # fmt: skip
    heads = [p for p in ax.patches if str(p.get_gid()).startswith("arrow:")]
    # one arrow head per route, at its end
    assert sorted(p.get_gid()[6:] for p in heads) == sorted(routes)
    for p in heads:
        # every route enters its port from the left: the head's right-most vertex is its
        # tip, at the route's end (less the line-width allowance matplotlib makes)
        end = _vertices(routes[p.get_gid()[6:]])[-1]
        outline = p.get_path().vertices[:-1]  # the last vertex closes the path
        tip = outline[np.argmax(outline[:, 0])]
        assert tip[1] == pytest.approx(end[1])
        assert end[0] - 0.05 < tip[0] <= end[0]
    labels = {t.get_gid()[6:]: t.get_text() for t in ax.texts
              if str(t.get_gid()).startswith("label:")}  # fmt: skip
    return ax, boxes, routes, labels


def _vertices(route) -> np.ndarray:  # type: ignore[no-untyped-def]
    return np.column_stack(route.get_data())


def _box(box) -> tuple[float, float, float, float]:  # type: ignore[no-untyped-def]
    x, y, w, h = box.get_x(), box.get_y(), box.get_width(), box.get_height()
    return x, y, x + w, y + h


def test_graph_helpers_on_small_graphs() -> None:
    # a -> b -> c, a -> c: no feedback; c is two layers in (the longest path)
    edges = [("a", "b"), ("b", "c"), ("a", "c")]
    assert feedback_edges("abc", edges) == set()
    assert layers("abc", edges, set()) == {"a": 0, "b": 1, "c": 2}
    # r -> e -> c -> j -> e: the edge back to e closes the loop
    edges = [("r", "e"), ("e", "c"), ("c", "j"), ("j", "e")]
    assert feedback_edges(["r", "e", "c", "j"], edges) == {3}
    assert layers(["r", "e", "c", "j"], edges, {3}) == {"r": 0, "e": 1, "c": 2, "j": 3}
    # a self-loop is feedback; a cycle without a source starts at the first block declared
    assert feedback_edges(["x"], [("x", "x")]) == {0}
    assert feedback_edges(["p", "q"], [("q", "p"), ("p", "q")]) == {0}


@pytest.mark.parametrize("path", SHIPPED, ids=[p.stem for p in SHIPPED])
def test_every_shipped_diagram_one_box_per_block_one_arrow_per_connection(path: Path) -> None:
    diagram = load_diagram(path)
    fig = diagram_figure(diagram)
    ax, boxes, arrows, labels = _parts(fig)
    assert set(boxes) == set(diagram.blocks)
    assert set(arrows) == {str(c) for c in diagram.connections}
    assert len(arrows) == len(diagram.connections)
    assert ax.get_aspect() == 1.0
    for c in diagram.connections:
        v = _vertices(arrows[str(c)])
        # the arrow ends at the input port: on the left edge of its box, within its height
        x0, y0, _x1, y1 = _box(boxes[c.dst.block.name])
        assert v[-1, 0] == pytest.approx(x0)
        assert y0 < v[-1, 1] < y1
        # and starts on the right edge of the source's box
        _sx0, sy0, sx1, sy1 = _box(boxes[c.src.block.name])
        assert v[0, 0] == pytest.approx(sx1)
        assert sy0 < v[0, 1] < sy1
        # orthogonal routing: every segment horizontal or vertical
        d = np.diff(v, axis=0)
        assert np.all((np.abs(d[:, 0]) < 1e-12) | (np.abs(d[:, 1]) < 1e-12))
        # one label per source port: signal name and the width build() resolved
        assert labels[c.src_text] == f"{c.src_text.split('.', 1)[1]} [{c.width}]"


def test_servo_loop_layers_and_feedback_below() -> None:
    diagram = load_diagram(ROOT / "models" / "diagrams" / "servo_tf.toml")
    _, boxes, arrows, labels = _parts(diagram_figure(diagram))
    # layers left to right along the chain ref -> err -> ctl -> joint
    xs = [boxes[name].get_x() for name in ("ref", "err", "ctl", "joint")]
    assert xs == sorted(xs)
    assert len(set(xs)) == 4
    bottom = min(b.get_y() for b in boxes.values())
    top = max(b.get_y() + b.get_height() for b in boxes.values())
    feedback = _vertices(arrows["joint.y -> err.u2"])
    assert feedback[:, 1].min() < bottom  # routed back below the blocks
    assert feedback[-1, 0] < boxes["joint"].get_x()  # into err, left of the joint
    for name in ("ref.y -> err.u1", "err.y -> ctl.u", "ctl.y -> joint.u"):
        v = _vertices(arrows[name])
        assert bottom < v[:, 1].min()
        assert v[:, 1].max() < top
    assert labels["joint.y"] == "y [1]"


def test_arm_loop_feedback_edges_and_six_wide_labels() -> None:
    _, boxes, arrows, labels = _parts(diagram_figure(arm_loop()))
    xs = [boxes[name].get_x() for name in ("planner", "pid", "servo", "arm")]
    assert xs == sorted(xs)
    assert len(set(xs)) == 4
    bottom = min(b.get_y() for b in boxes.values())
    feedback = {"arm.q -> pid.meas", "arm.q -> servo.q", "arm.qd -> servo.qd"}
    depths = {}
    for name, arrow in arrows.items():
        low = _vertices(arrow)[:, 1].min()
        assert (low < bottom) == (name in feedback), name
        depths[name] = low
    # nested corridors: the longest feedback (arm -> pid) runs lowest
    assert depths["arm.q -> pid.meas"] < min(depths["arm.q -> servo.q"],
                                             depths["arm.qd -> servo.qd"])  # fmt: skip
    # distinct corridors: no two feedback routes share a horizontal level
    assert len({round(depths[n], 9) for n in feedback}) == 3
    assert labels == {"planner.q": "q [6]", "arm.q": "q [6]", "pid.u": "u [6]",
                      "servo.tau": "tau [6]", "arm.qd": "qd [6]"}  # fmt: skip


def test_a_forward_edge_over_two_layers_runs_above() -> None:
    d = Diagram("skip")
    d.add(_Mock("a", [], [("y", 2)]), _Mock("b", [("u", 2)], [("y", 2)]),
          _Mock("c", [("u1", 2), ("u2", 2)], [("y", 4)]))  # fmt: skip
    for c in ("a.y -> b.u", "b.y -> c.u1", "a.y -> c.u2"):
        d.connect(c)
    _, boxes, arrows, labels = _parts(diagram_figure(d))
    top = max(b.get_y() + b.get_height() for b in boxes.values())
    assert _vertices(arrows["a.y -> c.u2"])[:, 1].max() > top
    assert _vertices(arrows["a.y -> b.u"])[:, 1].max() < top
    assert labels["a.y"] == "y [2]"  # one label for the port that fans out


def test_wiring_errors_surface_before_drawing() -> None:
    d = Diagram("open")
    d.add(_Mock("a", [("u", 1)], [("y", 1)]))
    with pytest.raises(DiagramError, match=r"a\.u"):
        diagram_figure(d)


@pytest.mark.parametrize("path", SHIPPED, ids=[p.stem for p in SHIPPED])
def test_block_name_and_type_clear_of_the_port_names(path: Path) -> None:
    """Issue 19: "ServoPlant" ran into "current", "ArmDynamics" into "pose". Measured on
    the renderer: each block's name and type lie inside its box and overlap none of its
    port names."""
    diagram = load_diagram(path)
    fig = diagram_figure(diagram)
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    (ax,) = fig.axes
    texts = {t.get_gid(): t.get_window_extent(renderer) for t in ax.texts if t.get_gid()}
    boxes = {p.get_gid(): p.get_window_extent(renderer) for p in ax.patches if p.get_gid()}
    for name, block in diagram.blocks.items():
        heading = [texts[f"name:{name}"], texts[f"type:{name}"]]
        ports = [texts[f"port:{p.path}"] for p in (*block.in_ports.values(),
                                                    *block.out_ports.values())]  # fmt: skip
        assert ports, name
        box = boxes[f"block:{name}"]
        for h in heading:
            assert box.x0 <= h.x0, name
            assert h.x1 <= box.x1, name
            assert box.y0 <= h.y0, name
            assert h.y1 <= box.y1, name
            for p in ports:
                assert not h.overlaps(p), (name, p)
        assert not heading[0].overlaps(heading[1])
