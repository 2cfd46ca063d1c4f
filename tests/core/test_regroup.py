"""Like blocks share a loop whatever the order (cosim.core.loopgen): the compiled loop
reorders the calls the schedule leaves independent so that like calls come together, then
calls repeated patterns of like calls (Gain, Sum, Gain, Sum, ...) as one loop. The
generated source does not grow with the diagram (O(distinct block types) calls), and the
results equal, to the bit, a reference computed in Python with the same operations and
the interpreted engine (which calls every block one by one in the schedule's order)."""

from __future__ import annotations

import random
from typing import Any, NamedTuple

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numba import njit
from numpy.typing import NDArray

from cosim.blocks.continuous import Integrator
from cosim.blocks.math import Gain, Sum
from cosim.blocks.sources import Constant, Sine
from cosim.core import compiled
from cosim.core.block import Block, KernelBlock
from cosim.core.diagram import Diagram, Settings
from cosim.core.loopgen import patterns, regroup
from cosim.core.master import Run, simulate
from cosim.errors import SimulationError

DT = 2.0**-8
TICKS = 64
C = 0.375  # the constant every Sum subtracts


def interleaved(n: int, chains: str = "ab") -> Diagram:
    """Parallel chains ``sine -> Gain -> Sum(-c) -> Gain -> Sum(-c) -> ...`` of ``n``
    Gain/Sum pairs each, declared alternating between the chains (a0, b0, a1, b1, ...)."""
    d = Diagram(f"interleaved-{n}", settings=Settings(t_end=TICKS * DT, dt=DT))
    d.add(Sine("s", amplitude=1.0, frequency=3.0), Constant("c", value=C))
    for j in range(n):
        for ch in chains:
            d.add(Gain(f"{ch}g{j}", k=1.0 + j / 7), Sum(f"{ch}s{j}", signs="+-"))
    for ch in chains:
        d.connect(f"s.y -> {ch}g0.u")
        for j in range(n):
            d.connect(f"{ch}g{j}.y -> {ch}s{j}.u1")
            d.connect(f"c.y -> {ch}s{j}.u2")
            if j + 1 < n:
                d.connect(f"{ch}s{j}.y -> {ch}g{j + 1}.u")
    return d


def code_of(d: Diagram, jacobi: bool = False) -> Any:
    """The compiled loop's code for ``d`` as the engine makes it (blocks bound)."""
    run = Run(d, engine="interpreted", scheme="jacobi" if jacobi else "gauss-seidel")
    code, _, _ = compiled.compiled_code(run.plan, jacobi, False, set())
    return code


def calls(source: str) -> int:
    """The kernel calls in a loop's source."""
    return sum(1 for line in source.splitlines() if line.strip().startswith(("out_", "adv_")))


def test_interleaved_chains_compile_to_one_pattern_whatever_their_length() -> None:
    five, twelve = code_of(interleaved(5)), code_of(interleaved(12))
    assert five.source == twelve.source  # the source does not grow with the chains
    # the sine, the constant, then one Gain call and one Sum call for every pair
    assert calls(twelve.source) == 4
    assert "ag3" not in twelve.source  # no member is named: the run is data
    assert "bs7" not in twelve.source
    (run,) = twelve.runs
    assert len(run.members) == 4 * 12
    # more parallel chains: still one call per block type
    assert calls(code_of(interleaved(6, "abcd")).source) == 4


def test_blocks_declared_in_any_order_group_by_type() -> None:
    """Independent gains, sums and integrators shuffled: a run per type in each phase."""
    rng = random.Random(17)
    blocks: list[Block] = []
    for j in range(12):
        blocks += [Gain(f"g{j}", k=0.5 + j), Sum(f"s{j}", signs="+-"), Integrator(f"i{j}")]
    rng.shuffle(blocks)
    d = Diagram("shuffled", settings=Settings(t_end=TICKS * DT, dt=DT))
    d.add(Sine("src", amplitude=1.0, frequency=2.0), *blocks)
    for j in range(12):
        d.connect(f"src.y -> g{j}.u")
        d.connect(f"src.y -> s{j}.u1")
        d.connect(f"src.y -> s{j}.u2")
        d.connect(f"src.y -> i{j}.u")
    code = code_of(d)
    # sine, integrators' outputs, gains, sums; the integrators' advance
    assert calls(code.source) == 5
    a = simulate(d, engine="interpreted")
    b = simulate(d, engine="compiled")
    np.testing.assert_array_equal(a.data, b.data)
    s = a["src.y"][:, 0]
    for j in range(12):
        np.testing.assert_array_equal(a[f"g{j}.y"][:, 0], (0.5 + j) * s)
        np.testing.assert_array_equal(a[f"s{j}.y"][:, 0], s - s)


def reference(d: Diagram, n: int, chains: str) -> dict[str, NDArray[np.float64]]:
    """Each chain computed in Python floats with the blocks' operations, from the sine's
    recorded values (the sine itself is the same kernel in both engines)."""
    r = simulate(d, engine="interpreted")
    s = r["s.y"][:, 0]
    out = {}
    for ch in chains:
        v = s.copy()
        for j in range(n):
            g = (1.0 + j / 7) * v  # Gain: k u
            v = (0.0 + 1.0 * g) + -1.0 * C  # Sum "+-": acc = 0, += 1 u1, += -1 u2
            out[f"{ch}g{j}.y"], out[f"{ch}s{j}.y"] = g, v
    return out


@pytest.mark.parametrize("engine", ["interpreted", "compiled"])
def test_a_pattern_run_equals_the_chains_computed_by_hand(engine: str) -> None:
    n = 9
    ref = reference(interleaved(n), n, "ab")
    r = simulate(interleaved(n), engine=engine)
    for name, values in ref.items():
        np.testing.assert_array_equal(r[name][:, 0], values, err_msg=name)
    assert np.ptp(r["bs8.y"]) > 1.0


def test_the_pattern_gives_the_interpreted_engines_results_bit_for_bit() -> None:
    a = simulate(interleaved(9), engine="interpreted")
    b = simulate(interleaved(9), engine="compiled")
    assert a.names == b.names
    np.testing.assert_array_equal(a.data, b.data)


def mixed_rates() -> Diagram:
    """Chains of Gain (rate 2) -> Integrator feeding a Sum through an algebraic loop
    solved every tick, under linear extrapolation: patterns beside a Loop step."""
    d = Diagram(
        "mixed-rates",
        settings=Settings(t_end=TICKS * DT, dt=DT, extrapolation="linear", algebraic_loops="solve"),
    )
    d.add(Sine("s", amplitude=1.0, frequency=3.0))
    for j in range(6):
        d.add(Gain(f"g{j}", k=4.0 + j, rate=2), Integrator(f"i{j}"))
    d.add(Sum("e", signs="+-"), Gain("fb", k=0.25))
    d.connect("s.y -> g0.u")
    for j in range(6):
        d.connect(f"g{j}.y -> i{j}.u")
        if j + 1 < 6:
            d.connect(f"i{j}.y -> g{j + 1}.u")
    d.connect("i5.y -> e.u1")
    d.connect("fb.y -> e.u2")
    d.connect("e.y -> fb.u")  # e = i5 - 0.25 e: an algebraic loop
    return d


@pytest.mark.parametrize("scheme", ["gauss-seidel", "jacobi"])
def test_patterns_among_rates_loops_and_slopes_are_bit_identical(scheme: str) -> None:
    code = code_of(mixed_rates(), jacobi=scheme == "jacobi")
    assert code.runs  # the Gain/Integrator chain is a pattern
    for run in code.runs:  # every call of a run says where it is, for error messages
        nodes = [code.kernel_blocks[m] for m in run.members]
        plan = Run(mixed_rates(), engine="interpreted").plan
        where = [plan.nodes[i].block if i >= 0 else plan.order[-1 - i] for i in run.nodes]
        assert [b.name for b in nodes] == [b.name for b in where]
    a = simulate(mixed_rates(), scheme=scheme, engine="interpreted")
    b = simulate(mixed_rates(), scheme=scheme, engine="compiled")
    np.testing.assert_array_equal(a.data, b.data)
    g0 = a["g0.y"][:, 0]
    assert np.array_equal(g0[1::2], g0[0:-1:2])  # rate 2: held between its ticks
    if scheme == "gauss-seidel":  # the loop's solution: e = i5 / 1.25
        # (to the solver's tolerance, |r| <= 1e-12 (1 + |e|))
        np.testing.assert_allclose(a["e.y"][:, 0], a["i5.y"][:, 0] / 1.25, atol=1e-11)
        assert np.ptp(a["e.y"]) > 1e-3


class LimitP(NamedTuple):
    limit: float


@njit(cache=True)
def _limit_out(t, P, x, u, y, dy):  # type: ignore[no-untyped-def]
    if abs(u.u[0]) > P.limit:
        raise ValueError("input beyond the limit")
    y.y[0] = u.u[0]


class Limited(KernelBlock):
    """``y = u``; its kernel raises once ``|u|`` passes ``limit``."""

    output_kernel = _limit_out

    def __init__(self, name: str, *, limit: float):
        super().__init__(name)
        self.limit = limit
        self.declare_input("u", 1)
        self.declare_output("y", 1, feedthrough=True)

    def kernel_params(self, h: float) -> Any:
        return LimitP(self.limit)


def test_a_kernel_raising_inside_a_pattern_is_named_in_both_engines() -> None:
    def diagram() -> Diagram:
        d = Diagram("limited", settings=Settings(t_end=TICKS * DT, dt=DT))
        d.add(Sine("s", amplitude=1.0, frequency=3.0))
        for j in range(6):  # a chain Gain(1.5) -> Limited -> Gain(1.5) -> Limited ...
            d.add(Gain(f"g{j}", k=1.5), Limited(f"l{j}", limit=1.5 if j == 3 else 1e9))
        d.connect("s.y -> g0.u")
        for j in range(6):
            d.connect(f"g{j}.y -> l{j}.u")
            if j + 1 < 6:
                d.connect(f"l{j}.y -> g{j + 1}.u")
        return d

    assert code_of(diagram()).runs
    messages = []
    for engine in ("interpreted", "compiled"):
        with pytest.raises(SimulationError) as info:
            simulate(diagram(), engine=engine)
        messages.append(str(info.value))
    # l3 (the one finite limit) sees 1.5^4 sin(3 t), past 1.5 once sin(3 t) > 0.296
    assert "block 'l3' raised ValueError in outputs" in messages[0]
    assert messages[0] == messages[1]


# ---------------------------------------------------------------------------- the pieces


@settings(max_examples=60, deadline=None)
@given(st.data())
def test_regroup_is_a_topological_order_that_keeps_fixed_items_in_order(data: Any) -> None:
    n = data.draw(st.integers(1, 30))
    keys = [data.draw(st.sampled_from([None, "a", "b", "c"])) for _ in range(n)]
    deps = [
        set(data.draw(st.lists(st.integers(0, i - 1), max_size=3))) if i else set()
        for i in range(n)
    ]
    order = regroup(keys, deps)
    assert sorted(order) == list(range(n))
    at = {item: pos for pos, item in enumerate(order)}
    assert all(at[j] < at[i] for i in range(n) for j in deps[i])
    fixed = [i for i in order if keys[i] is None]
    assert fixed == sorted(fixed)


def test_regroup_brings_independent_like_items_together() -> None:
    keys = ["a", "b", "a", "b", "a", "b"]
    order = regroup(keys, [set() for _ in keys])
    assert [keys[i] for i in order] == ["a"] * 3 + ["b"] * 3


def test_patterns_cover_the_sequence_with_the_longest_runs() -> None:
    keys: list[Any] = ["x", *("ab" * 5), None, *"cccc", "d", "d"]
    cut = patterns(keys, 4)
    assert cut[0] == (0, 1, ())  # a lone x
    assert cut[1] == (1, 10, (1, 1))  # (a, b) five times
    assert cut[2] == (11, 1, ())  # None: always alone
    assert cut[3] == (12, 4, (4,))  # four c
    assert cut[4:] == [(16, 1, ()), (17, 1, ())]  # two d: too few for a run
    covered = [i for s, length, _ in cut for i in range(s, s + length)]
    assert covered == list(range(len(keys)))


class Peek(Block):
    """A Python block that reads its input in ``outputs()`` although it declares no
    feedthrough: it sees whatever the schedule's order gives it."""

    def __init__(self, name: str):
        super().__init__(name)
        self.u = self.declare_input("u", 1)
        self.y = self.declare_output("y", 1)

    def outputs(self, k: int, t: float) -> None:
        self.y.value[:] = self.u.value


def test_nothing_moves_across_a_python_blocks_call() -> None:
    """A chain of gains with a Python block declared within it, reading a gain further
    down: the gains are not regrouped past it, so it sees what the schedule gives it (the
    interpreted engine's values) in the compiled loop too."""

    def diagram() -> Diagram:
        d = Diagram("peek", settings=Settings(t_end=TICKS * DT, dt=DT))
        d.add(Sine("s", amplitude=1.0, frequency=3.0))
        d.add(*(Gain(f"g{j}", k=1.0 + j) for j in range(3)), Peek("p"))
        d.add(*(Gain(f"g{j}", k=1.0 + j) for j in range(3, 8)))
        d.connect("s.y -> g0.u")
        for j in range(1, 8):
            d.connect(f"g{j - 1}.y -> g{j}.u")
        d.connect("g5.y -> p.u")
        return d

    a = simulate(diagram(), engine="interpreted")
    b = simulate(diagram(), engine="compiled")
    np.testing.assert_array_equal(a.data, b.data)
    # p ran before g5 in the tick: it holds g5's value of the tick before
    np.testing.assert_array_equal(a["p.y"][1:, 0], a["g5.y"][:-1, 0])
