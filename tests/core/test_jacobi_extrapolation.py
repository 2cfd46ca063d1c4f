"""Jacobi combined with linear extrapolation: the slopes are taken from the inputs set
for the step (cosim/core/master.py's docstring: under "jacobi" the inputs take y_k, then
the slopes of extrapolated inputs are filled, then the blocks step).

A ramp through a feedthrough gain into an integrator that extrapolates its input: the
gain's output has no exact derivative, so the integrator's slope is the difference of
its last two inputs. With dt = 1/8 every value below is exact in binary.
"""

from __future__ import annotations

import numpy as np
import pytest

from cosim.blocks.continuous import Integrator
from cosim.blocks.math import Gain
from cosim.blocks.sources import Ramp
from cosim.core.diagram import Diagram, Settings
from cosim.core.master import simulate

DT = 0.125


def _ramp_gain_integrator(scheme: str) -> Diagram:
    d = Diagram(settings=Settings(t_end=1.0, dt=DT, scheme=scheme))  # type: ignore[arg-type]
    d.add(Ramp("r"), Gain("g", k=1.0), Integrator("i", extrapolation="linear"))
    return d.connect("r.y -> g.u").connect("g.y -> i.u")


@pytest.mark.parametrize("engine", ["interpreted", "compiled"])
def test_jacobi_fills_the_slopes_from_the_inputs_of_the_step(engine: str) -> None:
    """Under jacobi the gain lags one tick, g_k = t_{k-1} (0 at k = 0), and the integrator
    steps with u_k = g_k and the slope s_k = (u_k - u_{k-1}) / dt: 0 at k = 0 and at k = 1
    (u_0 = u_1 = 0), 1 from k = 2. So x_{k+1} = x_k + dt u_k + dt²/2 s_k
    gives x_k = 0 for k <= 2 and x_k = dt² k (k - 2) / 2 after. Slopes taken before the
    inputs are set (from y_{k-1}) would start one tick late: x_k short by dt²/2 from
    k = 3 on."""
    r = simulate(_ramp_gain_integrator("jacobi"), engine=engine, record=["g.y", "i.u", "i.y"])
    k = np.arange(9, dtype=float)
    np.testing.assert_array_equal(r["g.y"][:, 0], np.maximum(k - 1, 0) * DT)
    np.testing.assert_array_equal(r["i.u"][:, 0], r["g.y"][:, 0])  # the input of the step
    expected = np.where(k <= 2, 0.0, DT * DT * k * (k - 2) / 2)
    assert expected[-1] == 0.375  # a real integral, not a run of zeros
    np.testing.assert_array_equal(r["i.y"][:, 0], expected)


@pytest.mark.parametrize("engine", ["interpreted", "compiled"])
def test_gauss_seidel_fills_the_slopes_from_the_inputs_of_the_same_tick(engine: str) -> None:
    """The reference without the lag: u_k = t_k, s_0 = 0 and s_k = 1 after, so
    x_k = dt² (k² - 1) / 2 for k >= 1."""
    r = simulate(_ramp_gain_integrator("gauss-seidel"), engine=engine, record=["i.y"])
    k = np.arange(9, dtype=float)
    np.testing.assert_array_equal(r["i.y"][:, 0], np.where(k == 0, 0.0, DT * DT * (k * k - 1) / 2))
