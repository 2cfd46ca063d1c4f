"""Runs of like blocks in the compiled loop (cosim.core.loopgen): a chain of integrators
or gains is one loop over the blocks' argument packs, its source does not grow with the
chain (nor change with its length), and the results equal the closed form and the
interpreted engine bit for bit — rates, Jacobi and linear extrapolation included."""

from __future__ import annotations

from math import comb

import numpy as np
import pytest

from cosim.blocks.continuous import Integrator
from cosim.blocks.math import Gain, Sum
from cosim.blocks.sources import Constant, Sine
from cosim.core import compiled
from cosim.core.diagram import Diagram, Settings
from cosim.core.master import Run, simulate

H = 2.0**-4  # dyadic: the integrators' sums are exact in floating point
TICKS = 40


def integrators(n: int) -> Diagram:
    """``1 -> ∫ -> ∫ -> ... (n)``: integrator i holds ``h^i C(k, i)`` at tick k."""
    d = Diagram(f"integrators-{n}", settings=Settings(t_end=TICKS * H, dt=H))
    d.add(Constant("one", value=1.0), *(Integrator(f"i{j}") for j in range(1, n + 1)))
    d.connect("one.y -> i1.u")
    for j in range(2, n + 1):
        d.connect(f"i{j - 1}.y -> i{j}.u")
    return d


def source(d: Diagram) -> str:
    """The compiled loop's source for ``d`` as the engine makes it (blocks bound)."""
    run = Run(d, engine="interpreted")
    code, _, _ = compiled.compiled_code(run.plan, False, False, set())
    return code.source


def test_a_chain_is_one_run_whose_source_does_not_depend_on_its_length() -> None:
    five, eight = source(integrators(5)), source(integrators(8))
    assert five == eight
    assert "for j, A in enumerate(run0_Integrator):" in five  # the outputs
    assert "for j, A in enumerate(run1_Integrator):" in five  # the advance
    assert "i3" not in five  # no member is named: the run is data


@pytest.mark.parametrize("engine", ["interpreted", "compiled"])
def test_a_run_of_integrators_equals_the_closed_form_exactly(engine: str) -> None:
    r = simulate(integrators(6), engine=engine)
    k = np.arange(TICKS + 1)
    for i in range(1, 7):
        exact = np.array([H**i * comb(int(kk), i) for kk in k])
        np.testing.assert_array_equal(r[f"i{i}.y"][:, 0], exact)


def mixed() -> Diagram:
    """A sine through a run of gains at rate 2, a run of integrators with linear
    extrapolation, and a feedback sum: runs among single calls, a multi-rate run."""
    d = Diagram("mixed", settings=Settings(t_end=0.5, dt=2.0**-8, extrapolation="linear"))
    d.add(Sine("s", amplitude=1.0, frequency=3.0), Sum("e", signs="+-"))
    d.add(*(Gain(f"g{j}", k=1.0 + j / 8, rate=2) for j in range(5)))
    d.add(*(Integrator(f"i{j}") for j in range(5)))
    d.connect("s.y -> e.u1")
    d.connect("i4.y -> e.u2")
    d.connect("e.y -> g0.u")
    for j in range(1, 5):
        d.connect(f"g{j - 1}.y -> g{j}.u")
    d.connect("g4.y -> i0.u")
    for j in range(1, 5):
        d.connect(f"i{j - 1}.y -> i{j}.u")
    return d


@pytest.mark.parametrize("scheme", ["gauss-seidel", "jacobi"])
def test_runs_give_the_interpreted_engines_results_bit_for_bit(scheme: str) -> None:
    run = Run(mixed(), scheme=scheme, engine="interpreted")
    code, _, _ = compiled.compiled_code(run.plan, scheme == "jacobi", True, set())
    assert len(code.runs) >= 3  # gains, integrators' outputs, integrators' advance
    a = simulate(mixed(), scheme=scheme, engine="interpreted")
    b = simulate(mixed(), scheme=scheme, engine="compiled")
    assert a.names == b.names
    np.testing.assert_array_equal(a.data, b.data)
    g4 = a["g4.y"][:, 0]
    assert np.ptp(g4) > 0.1
    assert np.array_equal(g4[1::2], g4[0:-1:2])  # rate 2: held between its ticks
