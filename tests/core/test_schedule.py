"""Feedthrough scheduled per output group, and algebraic loops solved on request.

The references are closed forms of the discrete recursions the master runs, and
scipy.optimize for the nonlinear loop.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import pytest
import scipy.optimize
from numba import njit

from cosim.blocks import Constant, Gain, Ramp, Step, Sum
from cosim.core.block import Block, KernelBlock, OutputGroup
from cosim.core.diagram import Diagram, Settings
from cosim.core.master import simulate
from cosim.errors import DiagramError, SimulationError

ENGINES = ["interpreted", "compiled"]


# ---------------------------------------------------------------------------- test blocks


class _AccParams(NamedTuple):
    g: float


@njit(cache=True)
def _acc_state(t, P, x, u, y, dy):  # type: ignore[no-untyped-def]
    y.x[0] = x[0]


@njit(cache=True)
def _acc_ft(t, P, x, u, y, dy):  # type: ignore[no-untyped-def]
    y.z[0] = P.g * u.u[0]


@njit(cache=True)
def _acc_all(t, P, x, u, y, dy):  # type: ignore[no-untyped-def]
    y.x[0] = x[0]
    y.z[0] = P.g * u.u[0]


@njit(cache=True)
def _acc_advance(t, h, P, x, u, du):  # type: ignore[no-untyped-def]
    x[0] += h * u.u[0]


class Accumulator(KernelBlock):
    """``x_{k+1} = x_k + h u_k``; outputs ``x`` (state) and ``z = g u`` (feedthrough).

    With ``split`` the two outputs are computed in two calls (two groups), without it in
    one call that must wait for ``u``.
    """

    output_kernel = _acc_ft
    state_output_kernel = _acc_state
    advance_kernel = _acc_advance

    def __init__(self, name: str, *, split: bool = True, x0: float = 1.0, g: float = 2.0):
        super().__init__(name)
        if not split:
            self.output_kernel = _acc_all  # type: ignore[misc]
            self.state_output_kernel = None  # type: ignore[misc]
        self.x0, self.g = x0, g
        self.declare_input("u", 1)
        self.declare_output("x", 1)
        self.declare_output("z", 1, feedthrough=True)

    def kernel_params(self, h: float) -> _AccParams:
        return _AccParams(self.g)

    def initial_state(self) -> np.ndarray:
        return np.array([self.x0])


def _accumulator_loop(split: bool) -> Diagram:
    d = Diagram(settings=Settings(t_end=1.0, dt=0.125))
    d.add(Accumulator("a", split=split), Gain("k", k=-0.5))
    d.connect("a.x -> k.u").connect("k.y -> a.u")
    return d


@pytest.mark.parametrize("engine", ENGINES)
def test_a_loop_through_a_state_output_is_no_algebraic_loop(engine: str) -> None:
    r = simulate(_accumulator_loop(split=True), engine=engine)  # type: ignore[arg-type]
    k = np.arange(len(r))
    # x_{k+1} = x_k + h (-0.5 x_k): x_k = (1 - h/2)^k, and z = 2 u = -x
    np.testing.assert_allclose(r["a.x"][:, 0], (1 - 0.125 / 2) ** k, rtol=1e-14)
    np.testing.assert_allclose(r["a.z"][:, 0], -r["a.x"][:, 0], rtol=1e-15)


def test_without_the_split_the_same_wiring_is_a_loop() -> None:
    with pytest.raises(DiagramError) as info:
        _accumulator_loop(split=False).build()
    assert str(info.value) == (
        "algebraic loop (a cycle of direct-feedthrough ports): a.x -> k.u -> k.y -> a.u -> a.x"
        # issue 19: the loop runs through a port declared without feedthrough; say why
        "; a.x is declared without feedthrough, but Accumulator computes every output in one "
        "call, after its inputs: to break the loop there it must split its outputs "
        "(state_outputs(), or a kernel block's state_output_kernel; docs/writing-blocks.md)"
    )


def test_a_genuine_loop_through_the_feedthrough_output_names_every_port() -> None:
    d = Diagram(file="d.toml").add(Accumulator("a"), Gain("k", k=-0.5), Sum("s"), Constant("c"))
    d.connect("a.z -> s.u1").connect("c.y -> s.u2").connect("s.y -> k.u").connect("k.y -> a.u")
    with pytest.raises(DiagramError) as info:
        d.build()
    assert str(info.value) == (
        "d.toml: algebraic loop (a cycle of direct-feedthrough ports): "
        "a.z -> s.u1 -> s.y -> k.u -> k.y -> a.u -> a.z"
    )


def test_describe_shows_both_groups_in_their_places() -> None:
    text = _accumulator_loop(split=True).describe()
    assert "step 1: state outputs x (need nothing)" in text
    assert "step 3: feedthrough outputs z (need u)" in text


class StateOnly(Block):
    """x' = 1, y = x: a Python block that computes its state output in state_outputs (the
    split way) but has no feedthrough output, so its outputs are one group."""

    def __init__(self, name: str):
        super().__init__(name)
        self.y = self.declare_output("y", 1)
        self.x = 0.0

    def initialize(self, t0: float) -> None:
        self.x = 0.0

    def state_outputs(self, k: int, t: float) -> None:
        self.y.value[0] = self.x

    def advance(self, k: int, t: float, h: float) -> None:
        self.x += h


@njit(cache=True)
def _no_feedthrough_out(t, P, x, u, y, dy):  # type: ignore[no-untyped-def]
    pass  # the feedthrough outputs, when split: this block has none


class StateOnlyKernel(KernelBlock):
    """x' = u, x an output of the state output kernel; the output kernel writes the
    feedthrough outputs, of which there are none."""

    output_kernel = _no_feedthrough_out
    state_output_kernel = _acc_state
    advance_kernel = _acc_advance

    def __init__(self, name: str):
        super().__init__(name)
        self.declare_input("u", 1)
        self.declare_output("x", 1)

    def initial_state(self) -> np.ndarray:
        return np.zeros(1)


@pytest.mark.parametrize("engine", ENGINES)
def test_state_outputs_are_computed_when_a_splitting_block_has_no_feedthrough_output(
    engine: str,
) -> None:
    """Every due tick calls state_outputs (docs/writing-blocks.md, the lifecycle table),
    also when the block has state outputs only (one group): y = t and x = t under a unit
    input, where they stayed 0."""
    d = Diagram(settings=Settings(t_end=1.0, dt=0.125))
    d.add(StateOnly("p"), Constant("one", value=1.0), StateOnlyKernel("a"))
    d.connect("one.y -> a.u")
    r = simulate(d, engine=engine)  # type: ignore[arg-type]
    np.testing.assert_allclose(r["p.y"][:, 0], r.time, rtol=0, atol=1e-15)
    np.testing.assert_allclose(r["a.x"][:, 0], r.time, rtol=0, atol=1e-15)


class TwoInputs(Block):
    """ModelStructure-style dependencies: y1 = 3 u2 (depends on u2 only), y2 = u1 + u2."""

    groups_by_dependency = True

    def __init__(self, name: str):
        super().__init__(name)
        self.u1 = self.declare_input("u1", 1)
        self.u2 = self.declare_input("u2", 1)
        self.y1 = self.declare_output("y1", 1, feedthrough=True, depends=["u2"])
        self.y2 = self.declare_output("y2", 1, feedthrough=True)
        self.calls: list[str] = []

    def group_outputs(self, group: OutputGroup, k: int, t: float) -> None:
        for p in group.ports:
            self.calls.append(p.name)
            if p is self.y1:
                p.value[0] = 3.0 * self.u2.value[0]
            else:
                p.value[0] = self.u1.value[0] + self.u2.value[0]


@pytest.mark.parametrize("engine", ENGINES)
def test_model_structure_dependencies_are_honoured(engine: str) -> None:
    """y1 feeds u1 back through a gain: no loop, since y1 does not depend on u1."""
    d = Diagram(settings=Settings(t_end=0.5, dt=0.125))
    block = TwoInputs("f")
    d.add(Ramp("r", slope=2.0), block, Gain("g", k=0.5))
    d.connect("r.y -> f.u2").connect("f.y1 -> g.u").connect("g.y -> f.u1")
    r = simulate(d, engine=engine)  # type: ignore[arg-type]
    u2 = 2.0 * r.time
    np.testing.assert_array_equal(r["f.y1"][:, 0], 3.0 * u2)
    np.testing.assert_array_equal(r["f.y2"][:, 0], 0.5 * 3.0 * u2 + u2)
    assert block.calls[:2] == ["y1", "y2"]  # two calls per tick, in dependency order
    # ... while feeding y1 into u2 would be a loop, named port by port
    d2 = Diagram().add(Constant("c"), TwoInputs("f"))
    d2.connect("c.y -> f.u1").connect("f.y1 -> f.u2")
    with pytest.raises(DiagramError) as info:
        d2.build()
    assert str(info.value) == (
        "algebraic loop (a cycle of direct-feedthrough ports): f.y1 -> f.u2 -> f.y1"
    )


def test_an_unknown_dependency_is_named() -> None:
    class Bad(Block):
        def __init__(self, name: str):
            super().__init__(name)
            self.declare_input("u", 1)
            self.declare_output("y", 1, feedthrough=True, depends=["v"])

    d = Diagram(file="d.toml").add(Constant("c"), Bad("b"))
    d.connect("c.y -> b.u")
    with pytest.raises(DiagramError) as info:
        d.build()
    assert str(info.value) == (
        "d.toml: block 'b': output 'y' depends on 'v', which is not an input; inputs: u"
    )


# ---------------------------------------------------------------------------- loops


def _linear_loop(u: float = 3.0) -> Diagram:
    """y = u - 0.5 y: s.y = r.y - g.y, g.y = 0.5 s.y; the solution is y = 2u/3."""
    d = Diagram(settings=Settings(t_end=0.25, dt=0.125, algebraic_loops="solve"))
    d.add(Ramp("r", slope=4.0, offset=u), Sum("s", signs="+-"), Gain("g", k=0.5))
    d.connect("r.y -> s.u1").connect("s.y -> g.u").connect("g.y -> s.u2")
    return d


@pytest.mark.parametrize("engine", ENGINES)
def test_a_linear_loop_is_solved_to_the_closed_form(engine: str) -> None:
    r = simulate(_linear_loop(), engine=engine)  # type: ignore[arg-type]
    u = 3.0 + 4.0 * r.time
    np.testing.assert_allclose(r["s.y"][:, 0], 2.0 * u / 3.0, rtol=1e-12, atol=0)
    np.testing.assert_allclose(r["g.y"][:, 0], u / 3.0, rtol=1e-12, atol=0)
    (loop,) = r.metadata["loops"]
    assert loop["cut"] == ["s.u2"]
    assert loop["max_iterations"] <= 3  # Newton on a linear residual: one step, to rounding


def test_the_engines_solve_loops_bit_identically() -> None:
    a = simulate(_linear_loop(), engine="interpreted")
    b = simulate(_linear_loop(), engine="compiled")
    assert np.array_equal(a.data, b.data)
    assert a.metadata["loops"] == b.metadata["loops"]


class _NoParams(NamedTuple):
    pass


@njit(cache=True)
def _cos_out(t, P, x, u, y, dy):  # type: ignore[no-untyped-def]
    y.y[0] = math.cos(u.u[0])


class Cos(KernelBlock):
    """``y = cos(u)`` (direct feedthrough)."""

    output_kernel = _cos_out

    def __init__(self, name: str):
        super().__init__(name)
        self.declare_input("u", 1)
        self.declare_output("y", 1, feedthrough=True)


def _cos_loop() -> Diagram:
    """y = cos(y) + u."""
    d = Diagram(settings=Settings(t_end=1.0, dt=0.125, algebraic_loops="solve"))
    d.add(Ramp("u", slope=2.0, offset=-1.0), Sum("s"), Cos("c"))
    d.connect("u.y -> s.u1").connect("c.y -> s.u2").connect("s.y -> c.u")
    return d


@pytest.mark.parametrize("engine", ENGINES)
def test_a_nonlinear_loop_is_solved_as_scipy_solves_it(engine: str) -> None:
    r = simulate(_cos_loop(), engine=engine)  # type: ignore[arg-type]
    for t, y in zip(r.time, r["s.y"][:, 0], strict=True):
        u = -1.0 + 2.0 * t
        ref = scipy.optimize.brentq(lambda v, u=u: v - math.cos(v) - u, -10.0, 10.0, xtol=1e-15)
        assert abs(y - ref) <= 1e-12 * (1 + abs(ref))


def test_the_nonlinear_loop_is_bit_identical_across_engines() -> None:
    a = simulate(_cos_loop(), engine="interpreted")
    b = simulate(_cos_loop(), engine="compiled")
    assert np.array_equal(a.data, b.data)


@pytest.mark.parametrize("engine", ENGINES)
def test_a_loop_without_a_solution_stops_the_run_at_its_tick(engine: str) -> None:
    """y = y + 1 has no solution: the Jacobian of r(v) = 1 is 0, fixed-point steps
    diverge, and after the iteration limit the run stops with the loop and the residual,
    keeping what it recorded."""
    d = Diagram(settings=Settings(t_end=1.0, dt=0.125, algebraic_loops="solve"))
    d.add(Step("c", time=0.25, before=0.0, after=1.0), Sum("s"), Gain("g", k=1.0))
    d.connect("c.y -> s.u1").connect("s.y -> g.u").connect("g.y -> s.u2")
    d.settings.loop_max_iterations = 5
    with pytest.raises(SimulationError) as info:
        simulate(d, engine=engine)  # type: ignore[arg-type]
    assert str(info.value) == (
        "algebraic loop s.y -> g.u -> g.y -> s.u2 -> s.y did not converge: residual 1 after "
        "5 iterations (loop_tolerance 1e-12, loop_max_iterations 5) at tick 2 (t = 0.25 s); "
        "2 samples kept"
    )
    assert len(info.value.result) == 2  # ticks 0 and 1 were solved (y = y has v = 0)


def test_loops_are_an_error_by_default_and_solve_is_a_setting() -> None:
    d = _linear_loop()
    d.settings.algebraic_loops = "error"
    with pytest.raises(DiagramError, match=r"^algebraic loop \(a cycle"):
        simulate(d)
    r = simulate(d, algebraic_loops="solve", engine="interpreted")
    assert r.metadata["loops"][0]["cycle"] == "s.y -> g.u -> g.y -> s.u2 -> s.y"
