"""Port tuples: how kernels see their ports, whatever the ports are called."""

from __future__ import annotations

import numpy as np
import pytest
from numba import njit

from cosim.blocks import Ramp
from cosim.core.block import KernelBlock
from cosim.core.diagram import Diagram, Settings
from cosim.core.master import simulate


@njit(cache=True)
def _double_by_position(t, P, x, u, y, dy):  # type: ignore[no-untyped-def]
    y[0][0] = 2.0 * u[0][0]


class Keywords(KernelBlock):
    """y = 2 u through ports named as Python keywords (an FMU's variables ``lambda`` and
    ``yield``: valid port names, not valid attribute names); the kernel reads them by
    position."""

    output_kernel = _double_by_position

    def __init__(self, name: str):
        super().__init__(name)
        self.declare_input("lambda", 1)
        self.declare_output("yield", 1, feedthrough=True)


@pytest.mark.parametrize("engine", ["interpreted", "compiled"])
def test_ports_named_as_python_keywords_reach_the_kernels(engine: str) -> None:
    """namedtuple refuses keyword fields, so a kernel block with such a port could not
    run at all (ValueError while binding); the port tuple renames such fields and the
    kernel indexes them."""
    d = Diagram(settings=Settings(t_end=1.0, dt=0.25)).add(Ramp("r"), Keywords("k"))
    d.connect("r.y -> k.lambda")
    r = simulate(d, engine=engine)  # type: ignore[arg-type]
    np.testing.assert_array_equal(r["k.yield"][:, 0], 2.0 * r.time)
