"""Subsystems (Diagram.add_subsystem): a diagram used as a block equals the same blocks
inlined, bit for bit, in both engines; nesting and channel ranges compose; a wrong
exposed port is one error naming the subsystem and the port."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from cosim.blocks.math import Gain, Sum
from cosim.blocks.pid import PID
from cosim.blocks.routing import Mux
from cosim.blocks.servo import ServoPlant
from cosim.blocks.sources import Constant, Sine
from cosim.core.block import Block
from cosim.core.diagram import Diagram, Settings
from cosim.core.master import simulate
from cosim.errors import DiagramError

SETTINGS = Settings(t_end=0.5, dt=2.0**-10)


def servo_axis(prefix: str) -> list[Block]:
    """The blocks of servo_step's loop (models/diagrams/servo_step.toml) named
    ``prefix + name``, without its reference (an input of the subsystem)."""
    return [
        PID(f"{prefix}pid", kp=1691.24, ki=6248.50, kd=57.2196, tf=0.00169165),
        ServoPlant(
            f"{prefix}servo",
            mode="bench",
            gear_ratio=101.0,
            rotor_inertia=1.0e-4,
            motor_viscous=1.0e-4,
            torque_constant=0.11,
        ),
        Constant(f"{prefix}load", value=0.0),
    ]


def axis_wiring(prefix: str) -> list[str]:
    return [
        f"{prefix}servo.theta -> {prefix}pid.meas",
        f"{prefix}pid.u -> {prefix}servo.u",
        f"{prefix}load.y -> {prefix}servo.tau_load",
    ]


def with_subsystem() -> Diagram:
    inner = Diagram("axis")
    inner.add(*servo_axis(""))
    for c in axis_wiring(""):
        inner.connect(c)
    d = Diagram("bench", settings=SETTINGS)
    d.add(Sine("ref", amplitude=0.1, frequency=2.0))
    d.add_subsystem("axis", inner, inputs={"ref": "pid.ref"}, outputs={"theta": "servo.theta"})
    d.add(Gain("g", k=2.0))
    d.connect("ref.y -> axis.ref")
    d.connect("axis.theta -> g.u")
    return d


def inlined() -> Diagram:
    d = Diagram("bench", settings=SETTINGS)
    d.add(Sine("ref", amplitude=0.1, frequency=2.0), *servo_axis("axis__"), Gain("g", k=2.0))
    for c in axis_wiring("axis__"):
        d.connect(c)
    d.connect("ref.y -> axis__pid.ref")
    d.connect("axis__servo.theta -> g.u")
    return d


@pytest.mark.parametrize("engine", ["interpreted", "compiled"])
def test_a_subsystem_equals_the_same_blocks_inlined_bit_for_bit(engine: str) -> None:
    sub, ref = simulate(with_subsystem(), engine=engine), simulate(inlined(), engine=engine)
    assert list(with_subsystem().blocks) == ["ref", "axis__pid", "axis__servo", "axis__load", "g"]
    assert sub.names == ref.names
    np.testing.assert_array_equal(sub.data, ref.data)
    theta = sub["axis__servo.theta"][:, 0]
    assert np.ptp(theta) > 0.05  # the servo follows the 0.1 rad sine
    np.testing.assert_array_equal(sub["g.y"][:, 0], 2.0 * theta)


def test_both_engines_agree_on_a_subsystem() -> None:
    a = simulate(with_subsystem(), engine="interpreted")
    b = simulate(with_subsystem(), engine="compiled")
    np.testing.assert_array_equal(a.data, b.data)


def gain_pair(k1: float, k2: float) -> Diagram:
    """u -> a (k1) -> b (k2); exposed: in u feeds a.u, out y = b.y, out mid = a.y."""
    d = Diagram("pair")
    d.add(Gain("a", k=k1), Gain("b", k=k2))
    d.connect("a.y -> b.u")
    return d


def nested() -> Diagram:
    """Two levels: outer.inner is a gain pair; outer adds a Mux of two exposed outputs;
    the parent reads a channel range of the Mux through two levels of exposed ports."""
    outer = Diagram("outer")
    outer.add_subsystem("inner", gain_pair(3.0, 5.0), {"u": "a.u"}, {"y": "b.y", "mid": "a.y"})
    outer.add(Mux("mux", inputs=[1, 1]), Sum("s", signs="++"))
    outer.connect("inner.y -> mux.u1")
    outer.connect("inner.mid -> mux.u2")
    d = Diagram("top", settings=SETTINGS)
    d.add(Sine("src", amplitude=1.0, frequency=1.0))
    d.add_subsystem(
        "sub",
        outer,
        inputs={"u": ["inner.u", "s.u1", "s.u2"]},  # one source feeds three inner inputs
        outputs={"both": "mux.y", "second": "mux.y[1]", "twice": "s.y"},
    )
    d.add(Gain("p", k=1.0), Gain("q", k=1.0), Gain("r", k=1.0))
    d.connect("src.y -> sub.u")
    d.connect("sub.both[0] -> p.u")
    d.connect("sub.second -> q.u")
    d.connect("sub.twice -> r.u")
    return d


@pytest.mark.parametrize("engine", ["interpreted", "compiled"])
def test_nested_subsystems_and_channel_ranges_compose(engine: str) -> None:
    d = nested()
    assert list(d.blocks) == [
        "src",
        "sub__inner__a",
        "sub__inner__b",
        "sub__mux",
        "sub__s",
        "p",
        "q",
        "r",
    ]
    r = simulate(d, engine=engine)
    u = r["src.y"][:, 0]
    assert np.ptp(u) > 0.5
    np.testing.assert_array_equal(r["p.y"][:, 0], (u * 3.0) * 5.0)  # mux channel 0 = b.y
    np.testing.assert_array_equal(r["q.y"][:, 0], u * 3.0)  # mux channel 1 = a.y
    np.testing.assert_array_equal(r["r.y"][:, 0], u + u)


def _error(make: Callable[[], object]) -> str:
    with pytest.raises(DiagramError) as info:
        make()
    message = str(info.value)
    assert "\n" not in message
    return message


def test_a_wrong_exposed_port_is_one_error_naming_the_subsystem_and_the_port() -> None:
    def add(inputs: dict[str, object], outputs: dict[str, str]) -> None:
        Diagram("top").add_subsystem("sub", gain_pair(1.0, 1.0), inputs, outputs)  # type: ignore[arg-type]

    assert _error(lambda: add({"u": "c.u"}, {})) == (
        "subsystem 'sub': input 'u' -> 'c.u': unknown block 'c'"
    )
    assert _error(lambda: add({"u": "a.uu"}, {})).startswith(
        "subsystem 'sub': input 'u' -> 'a.uu': block 'a' has no port 'uu' (did you mean 'u'?)"
    )
    assert _error(lambda: add({"u": "b.u"}, {})) == (
        "subsystem 'sub': input 'u' -> 'b.u': that input is already connected inside the subsystem"
    )
    assert _error(lambda: add({}, {"y": "a.u"})) == (
        "subsystem 'sub': output 'y' -> 'a.u': 'a.u' is an input, not an output"
    )
    assert _error(lambda: add({"y": "a.u"}, {"y": "b.y"})) == (
        "subsystem 'sub': port 'y' exposed twice"
    )


def test_a_parent_connection_to_an_unknown_subsystem_port_names_the_ports() -> None:
    d = Diagram("top")
    d.add(Constant("c", value=1.0))
    d.add_subsystem("sub", gain_pair(1.0, 1.0), {"u": "a.u"}, {"y": "b.y"})
    assert _error(lambda: d.connect("c.y -> sub.v")) == (
        "connection 'c.y -> sub.v': subsystem 'sub' has no port 'v'; ports: u, y"
    )
    assert _error(lambda: d.connect("sub.u -> c.u")) == (
        "connection 'sub.u -> c.u': 'sub.u' is an input, not an output"
    )
    assert _error(lambda: d.add(Gain("sub", k=1.0))) == "duplicate block name 'sub'"
    assert _error(lambda: d.add_subsystem("c", gain_pair(1.0, 1.0))) == ("duplicate block name 'c'")
