"""Discrete-time blocks: UnitDelay (ZeroOrderHold in :mod:`cosim.blocks.hold`)."""

from __future__ import annotations

from typing import Any

from numba import njit

from cosim.blocks import _params as prm
from cosim.blocks.continuous import _state_out
from cosim.core.block import Array, Index, KernelBlock, Params


@njit(cache=True)
def _delay_advance(t: float, h: float, P: Params, x: Array, src: Array, ui: Index) -> None:
    for i in range(x.shape[0]):
        x[i] = src[ui[i]]


class UnitDelay(KernelBlock):
    """Delay by one block step (``rate`` base ticks).

    ====  =========  =====  ============
    port  direction  width  unit
    ====  =========  =====  ============
    u     in         n      any
    y     out        n      that of u
    ====  =========  =====  ============

    Equation: ``y_k = x_k, x_{k+1} = u_k, x_0 = x0`` (so ``y_k = u_{k-1}``). No feedthrough.
    """

    output_kernel = _state_out
    advance_kernel = _delay_advance

    def __init__(self, name: str, *, x0: Any = 0.0, rate: int = 1):
        super().__init__(name, rate=rate)
        self.declare_parameter("x0", x0)
        self._x0_raw = prm.vector(name, "x0", x0)
        w = self._x0_raw.size if self._x0_raw.size > 1 else None
        self.u = self.declare_input("u", w, inherit_width=True)
        self.y = self.declare_output("y", w, inherit_width=True)

    def initial_state(self) -> Array:
        assert self.y.width is not None
        return prm.broadcast(self.name, "x0", self._x0_raw, self.y.width)
