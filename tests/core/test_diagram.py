"""Build-time errors of Diagram, asserted word for word, and inference of widths/units."""

from __future__ import annotations

import itertools

import pytest

from cosim.blocks.continuous import Integrator, TransferFunction
from cosim.blocks.math import Gain, Sum
from cosim.blocks.sources import Constant, Step
from cosim.core.block import Block
from cosim.core.diagram import Diagram, Settings
from cosim.errors import DiagramError


def _error(d: Diagram, scheme: str | None = None) -> str:
    with pytest.raises(DiagramError) as info:
        d.build(scheme)
    return str(info.value)


def test_unknown_block_in_connection_suggests_the_closest() -> None:
    d = Diagram(file="d.toml").add(Step("ref"), Gain("gain"))
    with pytest.raises(DiagramError) as info:
        d.connect("ref.y -> gian.u")
    assert str(info.value) == (
        "d.toml: connection 'ref.y -> gian.u': unknown block 'gian' (did you mean 'gain'?)"
    )


def test_unknown_port_lists_the_ports() -> None:
    d = Diagram(file="d.toml").add(Step("ref"), Gain("gain"))
    with pytest.raises(DiagramError) as info:
        d.connect("ref.y -> gain.v")
    assert str(info.value) == (
        "d.toml: connection 'ref.y -> gain.v': block 'gain' has no port 'v'; ports: u, y"
    )


def test_direction_errors() -> None:
    d = Diagram().add(Step("ref"), Gain("g"))
    with pytest.raises(DiagramError, match=r"^connection 'g.u -> ref.y': 'g.u' is an input"):
        d.connect("g.u -> ref.y")


def test_input_with_two_sources() -> None:
    d = Diagram(file="d.toml").add(Step("a"), Step("b"), Gain("g"))
    d.connect("a.y -> g.u").connect("b.y -> g.u")
    assert _error(d) == "d.toml: input 'g.u' has two sources: 'a.y' and 'b.y'"


def test_unconnected_input() -> None:
    d = Diagram(file="d.toml").add(Step("a"), Sum("s", signs="+-"))
    d.connect("a.y -> s.u1")
    assert _error(d) == "d.toml: input 's.u2' is not connected"


def test_width_mismatch() -> None:
    d = Diagram(file="d.toml").add(Constant("c", value=[1.0, 2.0, 3.0]), Gain("g", k=[1.0, 2.0]))
    d.connect("c.y -> g.u")
    assert _error(d) == "d.toml: width mismatch: 'c.y' has width 3 but 'g.u' has width 2"


def test_width_mismatch_inside_an_elementwise_block() -> None:
    d = Diagram(file="d.toml").add(Constant("a", value=[1.0, 2.0]), Constant("b", value=[1.0] * 3),
                                   Sum("s"))  # fmt: skip
    d.connect("a.y -> s.u1").connect("b.y -> s.u2")
    assert _error(d) == "d.toml: width mismatch in block 's': s.u1 is 2 but s.u2 is 3"


def test_unit_mismatch() -> None:
    d = Diagram(file="d.toml").add(Constant("q", value=0.0, unit="rad"),
                                   Constant("tau", value=0.0, unit="N·m"), Sum("s"))  # fmt: skip
    d.connect("q.y -> s.u1").connect("tau.y -> s.u2")
    assert _error(d) == "d.toml: unit mismatch in block 's': s.u1 is 'rad' but s.u2 is 'N m'"


def test_channel_out_of_range() -> None:
    d = Diagram(file="d.toml").add(Constant("c", value=[1.0, 2.0]), Gain("g"))
    d.connect("c.y[2] -> g.u")
    assert _error(d) == (
        "d.toml: connection 'c.y[2] -> g.u': channel 2 out of range ('c.y' has width 2)"
    )


def test_algebraic_loop_lists_the_cycle_of_ports() -> None:
    d = Diagram(file="d.toml").add(Step("r"), Sum("s", signs="+-"), Gain("g", k=2.0))
    d.connect("r.y -> s.u1").connect("s.y -> g.u").connect("g.y -> s.u2")
    assert _error(d) == (
        "d.toml: algebraic loop (a cycle of direct-feedthrough ports): "
        "s.y -> g.u -> g.y -> s.u2 -> s.y"
    )
    d.build("jacobi")  # every link is delayed: no loop


def test_a_strictly_proper_block_breaks_the_loop() -> None:
    d = Diagram().add(Step("r"), Sum("s", signs="+-"), TransferFunction("p", num=[1], den=[1, 1]))
    d.connect("r.y -> s.u1").connect("s.y -> p.u").connect("p.y -> s.u2")
    plan = d.build()
    assert [b.name for b in plan.order] == ["r", "p", "s"]


def test_rate_must_be_an_integer_at_least_one() -> None:
    with pytest.raises(DiagramError) as info:
        Gain("g", rate=0)
    assert str(info.value) == "block 'g': rate must be an integer >= 1, got 0"
    with pytest.raises(DiagramError, match=r"got 1\.5$"):
        Gain("g", rate=1.5)  # type: ignore[arg-type]


def test_duplicate_block_and_bad_names() -> None:
    d = Diagram().add(Step("a"))
    with pytest.raises(DiagramError, match=r"^duplicate block name 'a'$"):
        d.add(Step("a"))
    with pytest.raises(DiagramError, match=r"^invalid block name 'a b'"):
        Step("a b")


def test_unknown_scheme() -> None:
    d = Diagram(file="d.toml").add(Step("a"))
    assert _error(d, "jacoby") == (
        "d.toml: unknown scheme 'jacoby' (did you mean 'jacobi'?); valid: gauss-seidel, jacobi"
    )


def test_width_that_cannot_be_inferred() -> None:
    class Open(Block):  # a sink whose input width nothing determines
        def __init__(self, name: str):
            super().__init__(name)
            self.declare_input("u")
            self.declare_output("y")

    d = Diagram(file="d.toml").add(Open("a"), Open("b"))
    d.connect("a.y -> b.u").connect("b.y -> a.u")
    assert _error(d) == (
        "d.toml: cannot infer the width of 'a.u': nothing connected to it has a known width; "
        "give block 'a' an explicit width"
    )


def test_scalar_sources_expand_to_the_width_they_feed() -> None:
    d = Diagram().add(Constant("c", value=2.0), Gain("g", k=[1.0] * 6), Integrator("i"))
    d.connect("c.y -> g.u").connect("g.y -> i.u")
    d.build()
    assert d["c"].port("y").width == 6
    assert d["i"].port("y").width == 6


def test_units_propagate_through_elementwise_blocks() -> None:
    d = Diagram().add(Constant("q", value=1.0, unit="rad"), Constant("c", value=0.0), Sum("s"),
                      Gain("g", k=3.0, unit="N m"))  # fmt: skip
    d.connect("q.y -> s.u1").connect("c.y -> s.u2").connect("s.y -> g.u")
    d.build()
    assert d["s"].port("y").unit == "rad"
    assert d["c"].port("y").unit == "rad"  # inferred backwards from what it feeds
    assert d["g"].port("y").unit == "N m"


def test_describe_lists_order_and_sources() -> None:
    d = Diagram("demo").add(Step("r"), Gain("g"))
    d.connect("r.y -> g.u")
    text = d.describe()
    assert text.splitlines()[0] == (
        "diagram 'demo' (gauss-seidel): 2 blocks, 1 connection, 2 output channels in all"
    )
    assert "<- u (1) from r.y" in text


def test_settings_are_plain_data() -> None:
    s = Settings(t_end=1.0, dt=0.5)
    assert s.scheme == "gauss-seidel"
    assert s.record is None


@pytest.mark.parametrize("n", [50, 400])
def test_width_resolution_visits_each_block_a_bounded_number_of_times(
    n: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A chain c -> g1 -> ... -> gn listed backwards: sweeping the connections in list order
    resolved one link per sweep (n sweeps of n blocks); the worklist visits each block a
    few times whatever n, and the widths come out as the constant's."""
    calls = 0
    resolve = Block.resolve_widths

    def counted(self: Block) -> bool:
        nonlocal calls
        calls += 1
        return resolve(self)

    monkeypatch.setattr(Block, "resolve_widths", counted)
    d = Diagram().add(Constant("c", value=[1.0, 2.0, 3.0]))
    d.add(*(Gain(f"g{i}", k=2.0) for i in range(1, n + 1)))
    names = ["c", *(f"g{i}" for i in range(1, n + 1))]
    for a, b in reversed(list(itertools.pairwise(names))):
        d.connect(f"{a}.y", f"{b}.u")
    plan = d.build()
    assert plan.width == 3 * (n + 1)
    assert all(d.blocks[f"g{i}"].out_ports["y"].width == 3 for i in range(1, n + 1))
    assert calls <= 3 * (n + 1)
