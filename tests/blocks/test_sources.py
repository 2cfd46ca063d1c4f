"""Sources alone against their closed forms: Constant, Step, Ramp, Sine."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cosim.blocks import Constant, Gain, Integrator, Ramp, Recorder, Sine, Step, Sum
from cosim.core.diagram import Diagram
from cosim.errors import ConfigError, DiagramError


def test_constant_scalar_and_vector(run) -> None:
    r = run([Constant("a", value=2.5), Constant("b", value=[1.0, -2.0, 3.0], unit="rad")], (),
            1.0, 0.25)  # fmt: skip
    assert r["a.y"].shape == (5, 1)
    assert np.all(r["a.y"] == 2.5)
    assert np.array_equal(r["b.y"], np.tile([1.0, -2.0, 3.0], (5, 1)))
    assert r.units["b.y"] == "rad"


def test_step_switches_at_the_first_tick_at_or_after_its_time(run) -> None:
    r = run([Step("s", time=0.3, before=-1.0, after=[2.0, 4.0])], (), 0.6, 0.1)
    k = np.arange(7)
    want = np.where((k >= 3)[:, None], [2.0, 4.0], [-1.0, -1.0])
    assert np.array_equal(r["s.y"], want)


def test_step_does_not_miss_its_tick_to_rounding(run) -> None:
    # 3 * 0.3 == 0.8999999999999999 < 0.9: the tick of t = 0.9 must still switch
    assert 3 * 0.3 < 0.9
    r = run([Step("s", time=0.9)], (), 1.5, 0.3)
    assert np.array_equal(r["s.y"][:, 0], [0.0, 0.0, 0.0, 1.0, 1.0, 1.0])


def test_step_per_channel_times(run) -> None:
    r = run([Step("s", time=[0.0, 0.5, 2.0], before=0.0, after=1.0)], (), 1.0, 0.25)
    t = r.time[:, None]
    assert np.array_equal(r["s.y"], (t >= np.array([0.0, 0.5, 2.0])).astype(float))


def test_ramp(run) -> None:
    r = run([Ramp("r", slope=[2.0, -1.0], start=[0.5, 0.0], offset=[1.0, 0.0])], (), 1.0, 0.125)
    t = r.time
    want = np.c_[1.0 + 2.0 * np.maximum(0.0, t - 0.5), -t]
    np.testing.assert_allclose(r["r.y"], want, rtol=0, atol=1e-15)


def test_sine(run) -> None:
    r = run([Sine("s", amplitude=[1.0, 2.0], frequency=[1.0, 0.5], phase=[0.0, 1.0],
                  offset=[0.0, -3.0])], (), 2.0, 0.01)  # fmt: skip
    t = r.time
    want = np.c_[np.sin(2 * math.pi * t), -3.0 + 2.0 * np.sin(math.pi * t + 1.0)]
    np.testing.assert_allclose(r["s.y"], want, rtol=0, atol=1e-14)
    assert r["s.y"][25, 0] == pytest.approx(1.0, abs=1e-15)  # a quarter period


def test_scalar_source_defaults_to_width_one(run) -> None:
    r = run([Sine("s"), Recorder("rec")], ("s.y -> rec.u",), 0.5, 0.25)
    assert r["s.y"].shape == (3, 1)
    assert r["rec.u"].shape == (3, 1)


def test_scalar_expansion_from_a_six_wide_consumer(run) -> None:
    # Constant and Gain are scalar; the 6 initial states of the Integrator fix the width
    blocks = [Constant("c", value=2.0), Gain("g", k=3.0), Integrator("i", x0=np.arange(6.0))]
    r = run(blocks, ("c.y -> g.u", "g.y -> i.u"), 1.0, 0.5)
    assert r["c.y"].shape == (3, 6)
    assert np.array_equal(r["g.y"], np.full((3, 6), 6.0))
    assert np.array_equal(r["i.y"], np.arange(6.0) + 6.0 * r.time[:, None])


def test_scalar_expansion_into_a_sum_with_a_vector_input(run) -> None:
    blocks = [Step("s", time=0.5), Constant("c", value=[1.0, 2.0, 3.0]), Sum("sum", signs="+-")]
    r = run(blocks, ("s.y -> sum.u1", "c.y -> sum.u2"), 1.0, 0.5)
    want = (r.time >= 0.5)[:, None] - np.array([1.0, 2.0, 3.0])
    assert np.array_equal(r["sum.y"], want)


def test_vector_parameters_of_different_lengths() -> None:
    with pytest.raises(ConfigError) as info:
        Step("s", time=[0.0, 1.0], after=[1.0, 2.0, 3.0])
    assert str(info.value) == "s: vector parameters differ in length (time has 2, after has 3)"


def test_vector_source_into_a_narrower_port_is_a_width_mismatch() -> None:
    d = Diagram().add(Constant("c", value=[1.0, 2.0, 3.0]), Integrator("i", x0=[0.0, 0.0]))
    d.connect("c.y -> i.u")
    with pytest.raises(DiagramError) as info:
        d.build()
    assert str(info.value) == "width mismatch: 'c.y' has width 3 but 'i.u' has width 2"


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda: Constant("c", value="one"), "c.value: must be a number or an array of numbers, "
                                             "got 'one'"),
        (lambda: Constant("c", value=True), "c.value: must be a number or an array of numbers, "
                                            "not a boolean"),
        (lambda: Constant("c", value=[]), "c.value: must not be empty"),
        (lambda: Step("s", after=math.nan), "s.after: must be finite (no nan or inf)"),
        (lambda: Ramp("r", slope=[[1.0, 2.0]]), "r.slope: must be a number or a list of "
                                                "numbers, got shape (1, 2)"),
        (lambda: Sine("s", unit=3), "s.unit: must be a string, got 3"),
    ],
)  # fmt: skip
def test_parameter_errors_word_for_word(make, message: str) -> None:
    with pytest.raises(ConfigError) as info:
        make()
    assert str(info.value) == message
