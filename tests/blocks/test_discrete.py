"""UnitDelay and ZeroOrderHold alone: y_k = u_{k-1}, and sample-and-hold at the block rate."""

from __future__ import annotations

import numpy as np
import pytest

from cosim.blocks import Constant, Gain, Ramp, Sine, Sum, UnitDelay, ZeroOrderHold
from cosim.core.diagram import Diagram
from cosim.errors import ConfigError, DiagramError


def test_unit_delay_shifts_by_one_tick(run) -> None:
    r = run([Sine("s", frequency=[0.3, 1.1]), UnitDelay("d", x0=[7.0, -7.0])], ("s.y -> d.u",),
            1.0, 0.05)  # fmt: skip
    assert np.array_equal(r["d.y"][0], [7.0, -7.0])
    assert np.array_equal(r["d.y"][1:], r["s.y"][:-1])


def test_unit_delay_at_a_slower_rate_delays_by_one_block_step(run) -> None:
    # rate 2: x_{k+2} = u_k at the due ticks, held in between
    r = run([Ramp("r"), UnitDelay("d", rate=2)], ("r.y -> d.u",), 1.0, 0.125)
    k = np.arange(9)
    due = 2 * (k // 2)  # the last due tick at or before k
    want = np.where(due >= 2, (due - 2) * 0.125, 0.0)
    assert np.array_equal(r["d.y"][:, 0], want)


def test_unit_delay_closes_a_discrete_integrator(run) -> None:
    # x_{k+1} = x_k + u with u = 0.5: the delay breaks the loop (no feedthrough)
    blocks = [Constant("u", value=0.5), Sum("s"), UnitDelay("d", x0=1.0)]
    r = run(blocks, ("u.y -> s.u1", "d.y -> s.u2", "s.y -> d.u"), 1.0, 0.1)
    assert np.array_equal(r["d.y"][:, 0], 1.0 + 0.5 * np.arange(11))


@pytest.mark.parametrize("rate", [1, 3, 4])
def test_zero_order_hold_samples_at_its_rate_and_holds(run, rate: int) -> None:
    dt = 0.05
    r = run([Sine("s", frequency=[0.7, 2.0], unit="rad"), ZeroOrderHold("z", rate=rate)],
            ("s.y -> z.u",), 1.0, dt)  # fmt: skip
    k = np.arange(21)
    sampled = rate * (k // rate)  # y_k = u at tick r*floor(k/r)
    assert np.array_equal(r["z.y"], r["s.y"][sampled])
    assert r.units["z.y"] == "rad"  # units pass through
    if rate > 1:
        assert not np.array_equal(r["z.y"], r["s.y"])


def test_zero_order_hold_gives_the_values_of_a_rate_r_unit_gain(run) -> None:
    blocks = [Sine("s", frequency=1.3), ZeroOrderHold("z", rate=3), Gain("g", k=1.0, rate=3)]
    r = run(blocks, ("s.y -> z.u", "s.y -> g.u"), 1.0, 0.02)
    assert np.array_equal(r["z.y"], r["g.y"])


def test_zero_order_hold_passes_units_backwards() -> None:
    # the hold's output feeds a port in 'm': its input (and the open source) take 'm'
    d = Diagram().add(Constant("c", value=1.0), ZeroOrderHold("z", rate=2),
                      Constant("m", value=0.0, unit="m"), Sum("s"))  # fmt: skip
    d.connect("c.y -> z.u").connect("z.y -> s.u1").connect("m.y -> s.u2")
    d.build()
    assert d["z"].port("u").unit == "m"
    assert d["c"].port("y").unit == "m"


def test_zero_order_hold_unit_mismatch() -> None:
    d = Diagram().add(Constant("c", value=1.0, unit="s"), ZeroOrderHold("z"),
                      Constant("m", value=0.0, unit="m"), Sum("s"))  # fmt: skip
    d.connect("c.y -> z.u").connect("z.y -> s.u1").connect("m.y -> s.u2")
    with pytest.raises(DiagramError, match=r"^unit mismatch"):
        d.build()


@pytest.mark.parametrize(
    ("make", "message", "error"),
    [
        (lambda: UnitDelay("d", x0="a"), "d.x0: must be a number or an array of numbers, "
                                         "got 'a'", ConfigError),
        (lambda: ZeroOrderHold("z", rate=0), "block 'z': rate must be an integer >= 1, got 0",
         DiagramError),
        (lambda: ZeroOrderHold("z", rate=1.5), "block 'z': rate must be an integer >= 1, "
                                               "got 1.5", DiagramError),
    ],
)  # fmt: skip
def test_parameter_errors_word_for_word(make, message: str, error: type) -> None:
    with pytest.raises(error) as info:
        make()
    assert str(info.value) == message
