"""Mux and Demux alone: concatenation, splitting, and their width and unit rules."""

from __future__ import annotations

import numpy as np
import pytest

from cosim.blocks import Constant, Demux, Integrator, Mux, Ramp, Recorder, Sine, Sum
from cosim.core.diagram import Diagram
from cosim.errors import ConfigError, DiagramError


def _build_error(d: Diagram) -> str:
    with pytest.raises(DiagramError) as info:
        d.build()
    return str(info.value)


# ---------------------------------------------------------------------------- Mux


def test_mux_concatenates_in_input_order(run) -> None:
    blocks = [Constant("a", value=[1.0, 2.0]), Ramp("b", slope=3.0),
              Sine("c", frequency=[0.5, 1.0, 2.0]), Mux("mx", inputs=3)]  # fmt: skip
    r = run(blocks, ("a.y -> mx.u1", "b.y -> mx.u2", "c.y -> mx.u3"), 1.0, 0.125)
    assert r["mx.y"].shape == (9, 6)
    assert np.array_equal(r["mx.y"], np.hstack([r["a.y"], r["b.y"], r["c.y"]]))


def test_mux_with_declared_widths(run) -> None:
    blocks = [Constant("a", value=4.0), Ramp("b"), Mux("mx", inputs=[3, 1])]
    r = run(blocks, ("a.y -> mx.u1", "b.y -> mx.u2"), 0.5, 0.25)
    assert r["a.y"].shape == (3, 3)  # the declared width expands the scalar source
    assert np.array_equal(r["mx.y"], np.c_[np.full((3, 3), 4.0), r.time])


def test_mux_open_input_takes_the_rest_of_the_output_width(run) -> None:
    blocks = [Constant("a", value=[1.0, 2.0]), Constant("b", value=5.0), Mux("mx"),
              Integrator("i", x0=np.zeros(5))]  # fmt: skip
    r = run(blocks, ("a.y -> mx.u1", "b.y -> mx.u2", "mx.y -> i.u"), 0.0, 0.1)
    assert r["b.y"].shape == (1, 3)
    assert np.array_equal(r["mx.y"][0], [1.0, 2.0, 5.0, 5.0, 5.0])


def test_mux_units() -> None:
    same = Diagram().add(Constant("a", value=0.0, unit="rad"), Constant("b", value=0.0,
                         unit="rad"), Mux("mx"), Recorder("rec"))  # fmt: skip
    same.connect("a.y -> mx.u1").connect("b.y -> mx.u2").connect("mx.y -> rec.u")
    same.build()
    assert same["mx"].port("y").unit == "rad"
    assert same["rec"].port("u").unit == "rad"

    mixed = Diagram().add(Constant("q", value=0.0, unit="rad"), Constant("qd", value=0.0,
                          unit="rad/s"), Mux("mx"), Recorder("rec"))  # fmt: skip
    mixed.connect("q.y -> mx.u1").connect("qd.y -> mx.u2").connect("mx.y -> rec.u")
    mixed.build()
    assert mixed["mx"].port("y").unit is None  # mixed units: left unchecked

    mixed.add(Constant("ref", value=0.0, unit="rad"), Sum("s"))
    mixed.connect("mx.y -> s.u1").connect("ref.y -> s.u2")
    assert _build_error(mixed) == "unit mismatch in block 'mx': mx.u2 is 'rad/s' but mx.y is 'rad'"


def test_mux_total_width_mismatch() -> None:
    d = Diagram().add(Constant("a", value=[1.0, 2.0]), Constant("b", value=[3.0, 4.0]), Mux("mx"),
                      Integrator("i", x0=[0.0, 0.0, 0.0]))  # fmt: skip
    d.connect("a.y -> mx.u1").connect("b.y -> mx.u2").connect("mx.y -> i.u")
    assert _build_error(d) == (
        "width mismatch in block 'mx': its inputs have total width 4 (2 + 2) but mx.y is 3"
    )


def test_mux_no_room_for_the_open_input() -> None:
    d = Diagram().add(Constant("a", value=[1.0, 2.0, 3.0]), Constant("b", value=0.0), Mux("mx"),
                      Integrator("i", x0=[0.0, 0.0, 0.0]))  # fmt: skip
    d.connect("a.y -> mx.u1").connect("b.y -> mx.u2").connect("mx.y -> i.u")
    assert _build_error(d) == (
        "width mismatch in block 'mx': mx.y is 3 but the inputs other than u2 already have "
        "total width 3"
    )


# ---------------------------------------------------------------------------- Demux


def test_demux_with_declared_widths(run) -> None:
    c = Sine("c", frequency=[0.5, 1.0, 2.0])
    r = run([c, Demux("dm", outputs=[1, 2])], ("c.y -> dm.u",), 1.0, 0.125)
    assert np.array_equal(r["dm.y1"], r["c.y"][:, :1])
    assert np.array_equal(r["dm.y2"], r["c.y"][:, 1:])


def test_demux_splits_evenly_when_nothing_else_decides(run) -> None:
    r = run([Constant("c", value=np.arange(6.0)), Demux("dm", outputs=3)], ("c.y -> dm.u",),
            0.0, 0.1)  # fmt: skip
    for j, want in enumerate(([0.0, 1.0], [2.0, 3.0], [4.0, 5.0]), 1):
        assert np.array_equal(r[f"dm.y{j}"][0], want)


def test_demux_open_output_takes_the_rest(run) -> None:
    blocks = [Constant("c", value=np.arange(6.0)), Demux("dm"), Integrator("i", x0=np.zeros(4))]
    r = run(blocks, ("c.y -> dm.u", "dm.y1 -> i.u"), 0.0, 0.1)
    assert np.array_equal(r["dm.y1"][0], [0.0, 1.0, 2.0, 3.0])
    assert np.array_equal(r["dm.y2"][0], [4.0, 5.0])


def test_demux_passes_the_unit(run) -> None:
    blocks = [Constant("c", value=[1.0, 2.0], unit="N m"), Demux("dm")]
    r = run(blocks, ("c.y -> dm.u",), 0.0, 0.1)
    assert r.units["dm.y1"] == r.units["dm.y2"] == "N m"


def test_mux_then_demux_is_the_identity(run) -> None:
    blocks = [Sine("a", frequency=[0.5, 1.5]), Ramp("b", slope=[1.0, 2.0, 3.0]), Mux("mx"),
              Demux("dm", outputs=[2, 3])]  # fmt: skip
    r = run(blocks, ("a.y -> mx.u1", "b.y -> mx.u2", "mx.y -> dm.u"), 1.0, 0.1)
    assert np.array_equal(r["dm.y1"], r["a.y"])
    assert np.array_equal(r["dm.y2"], r["b.y"])


def test_demux_uneven_split_asks_for_widths() -> None:
    d = Diagram().add(Constant("c", value=np.arange(5.0)), Demux("dm"))
    d.connect("c.y -> dm.u")
    assert _build_error(d) == (
        "cannot infer the width of 'dm.y1': nothing connected to it has a known width; "
        "give block 'dm' an explicit width"
    )


def test_demux_total_width_mismatch() -> None:
    sinks = Integrator("i1", x0=np.zeros(4)), Integrator("i2", x0=np.zeros(3))
    d = Diagram().add(Constant("c", value=np.arange(6.0)), Demux("dm"), *sinks)
    d.connect("c.y -> dm.u").connect("dm.y1 -> i1.u").connect("dm.y2 -> i2.u")
    assert _build_error(d) == (
        "width mismatch in block 'dm': dm.u is 6 but its outputs have total width 7 (4 + 3)"
    )


def test_demux_input_too_narrow_for_its_outputs() -> None:
    d = Diagram().add(Constant("c", value=[1.0, 2.0]), Demux("dm", outputs=3))
    d.connect("c.y -> dm.u")
    assert _build_error(d) == (
        "width mismatch in block 'dm': dm.u is 2 but its outputs need at least 3 "
        "(y1 is open, y2 is open, y3 is open)"
    )


def test_demux_declared_widths_fix_the_input() -> None:
    d = Diagram().add(Constant("c", value=[1.0, 2.0, 3.0]), Demux("dm", outputs=[2, 2]))
    d.connect("c.y -> dm.u")
    assert _build_error(d) == "width mismatch: 'c.y' has width 3 but 'dm.u' has width 4"


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda: Mux("mx", inputs=0), "mx.inputs: must be a number of inputs (an integer >= 1) "
                                      "or a list of their widths (integers >= 1), got 0"),
        (lambda: Mux("mx", inputs=[2, 0]), "mx.inputs: must be a number of inputs (an integer "
                                           ">= 1) or a list of their widths (integers >= 1), "
                                           "got [2, 0]"),
        (lambda: Demux("dm", outputs="2"), "dm.outputs: must be a number of outputs (an integer "
                                           ">= 1) or a list of their widths (integers >= 1), "
                                           "got '2'"),
        (lambda: Demux("dm", outputs=True), "dm.outputs: must be a number of outputs (an "
                                            "integer >= 1) or a list of their widths (integers "
                                            ">= 1), got True"),
    ],
)  # fmt: skip
def test_parameter_errors_word_for_word(make, message: str) -> None:
    with pytest.raises(ConfigError) as info:
        make()
    assert str(info.value) == message
