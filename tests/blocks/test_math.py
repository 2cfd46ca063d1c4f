"""Gain, Sum and Product alone against their equations."""

from __future__ import annotations

import numpy as np
import pytest

from cosim.blocks import Constant, Gain, Product, Ramp, Sine, Step, Sum
from cosim.core.diagram import Diagram
from cosim.core.master import simulate
from cosim.errors import ConfigError, DiagramError, SimulationError


def test_gain_scalar(run) -> None:
    r = run([Sine("s", frequency=0.7), Gain("g", k=-2.5)], ("s.y -> g.u",), 1.0, 0.01)
    assert np.array_equal(r["g.y"], -2.5 * r["s.y"])


def test_gain_vector_one_value_per_channel(run) -> None:
    r = run([Ramp("r", slope=[1.0, 2.0, 3.0]), Gain("g", k=[10.0, -1.0, 0.5], unit="N")],
            ("r.y -> g.u",), 1.0, 0.25)  # fmt: skip
    assert np.array_equal(r["g.y"], r["r.y"] * np.array([10.0, -1.0, 0.5]))
    assert r.units["g.y"] == "N"


def test_gain_matrix(run) -> None:
    K = np.array([[1.0, 2.0, 3.0], [0.0, -1.0, 0.5]])
    r = run([Ramp("r", slope=[1.0, -2.0, 0.25], offset=[0.5, 0.0, 1.0]), Gain("g", k=K)],
            ("r.y -> g.u",), 1.0, 0.25)  # fmt: skip
    assert r["g.y"].shape == (5, 2)
    np.testing.assert_allclose(r["g.y"], r["r.y"] @ K.T, rtol=1e-15, atol=1e-15)


def test_sum_signs(run) -> None:
    blocks = [Constant("a", value=[1.0, 2.0]), Ramp("b", slope=1.0), Step("c", time=0.5,
              after=[10.0, 20.0]), Sum("s", signs="+-+")]  # fmt: skip
    r = run(blocks, ("a.y -> s.u1", "b.y -> s.u2", "c.y -> s.u3"), 1.0, 0.25)
    want = np.array([1.0, 2.0]) - r.time[:, None] + r["c.y"]
    assert np.array_equal(r["s.y"], want)


def test_product_multiplies_and_divides_left_to_right(run) -> None:
    blocks = [Ramp("a", slope=[1.0, 2.0], offset=1.0), Constant("b", value=[3.0, -4.0]),
              Sine("c", offset=5.0), Product("p", ops="*/*"), Product("inv", ops="/")]  # fmt: skip
    conns = ("a.y -> p.u1", "b.y -> p.u2", "c.y -> p.u3", "a.y -> inv.u1")
    r = run(blocks, conns, 1.0, 0.125)
    a, b, c = r["a.y"], r["b.y"], r["c.y"]
    assert np.array_equal(r["p.y"], a / b * c)
    assert np.array_equal(r["inv.y"], 1.0 / a)


def test_product_unit_is_its_parameter(run) -> None:
    blocks = [Constant("i", value=2.0, unit="A"), Constant("kt", value=0.1, unit="N m/A"),
              Product("p", unit="N m")]  # fmt: skip
    r = run(blocks, ("i.y -> p.u1", "kt.y -> p.u2"), 0.0, 0.1)
    assert r.units["p.y"] == "N m"
    assert r["p.y"][0, 0] == 2.0 * 0.1


@pytest.mark.parametrize("engine", ["interpreted", "compiled"])
def test_division_by_zero_stops_the_run_naming_the_block(engine: str) -> None:
    # u2 = t - 0.5 crosses zero at tick 2 (t = 0.5): 1/0 = inf, not a ZeroDivisionError
    d = Diagram().add(Constant("one", value=1.0), Ramp("r", offset=-0.5), Product("p", ops="*/"))
    d.connect("one.y -> p.u1").connect("r.y -> p.u2")
    with pytest.raises(SimulationError) as info:
        simulate(d, 1.0, 0.25, engine=engine)
    assert str(info.value) == ("block 'p' output 'y' is inf at tick 2 (t = 0.5 s); 2 samples kept")
    result = info.value.result
    assert not result.complete
    assert np.array_equal(result["p.y"][:, 0], [-2.0, -4.0])


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda: Sum("s", signs="+*"), "s.signs: must be a string of '+' and '-', got '+*'"),
        (lambda: Sum("s", signs=""), "s.signs: must be a string of '+' and '-', got ''"),
        (lambda: Product("p", ops="*x"), "p.ops: must be a string of '*' and '/', got '*x'"),
        (lambda: Product("p", ops=2), "p.ops: must be a string of '*' and '/', got 2"),
        (lambda: Gain("g", k=[[[1.0]]]), "g.k: must be a number or a list of numbers or a "
                                         "matrix (list of rows), got shape (1, 1, 1)"),
    ],
)  # fmt: skip
def test_parameter_errors_word_for_word(make, message: str) -> None:
    with pytest.raises(ConfigError) as info:
        make()
    assert str(info.value) == message


def test_product_inputs_share_one_width() -> None:
    d = Diagram().add(Constant("a", value=[1.0, 2.0]), Constant("b", value=[1.0, 2.0, 3.0]),
                      Product("p"))  # fmt: skip
    d.connect("a.y -> p.u1").connect("b.y -> p.u2")
    with pytest.raises(DiagramError) as info:
        d.build()
    assert str(info.value) == "width mismatch in block 'p': p.u1 is 2 but p.u2 is 3"
