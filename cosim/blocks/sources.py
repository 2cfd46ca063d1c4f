"""Signal sources: Constant, Step, Ramp, Sine (and Table in :mod:`cosim.blocks.table`).

Every source has one output ``y`` and no inputs. Its width is the length of its vector
parameters; when they are all scalars the width is taken from what ``y`` feeds (scalar
expansion), or 1. Every parameter is a scalar or one value per channel.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit

from cosim.blocks import _params as prm
from cosim.core.block import Array, Index, KernelBlock, Params

#: a time is reached at the first tick with t_k + TIME_EPS * |t_k| >= time (see
#: :func:`reached`), so that t_k = t0 + k*dt computed in floating point does not miss its tick
TIME_EPS = 1e-12


@njit(cache=True)
def reached(t: float, time: float) -> bool:
    """Whether ``time`` is reached at ``t``: the one rule of Step, Table and every event."""
    return t + TIME_EPS * abs(t) >= time


class _Source(KernelBlock):
    """One output ``y`` whose width comes from the vector parameters (or scalar expansion)."""

    def __init__(self, name: str, params: dict[str, Any], *, unit: str | None, rate: int):
        super().__init__(name, rate=rate)
        self._raw = {k: prm.vector(name, k, v) for k, v in params.items()}
        for k, v in params.items():
            self.declare_parameter(k, v)
        self.declare_parameter("unit", prm.unit(name, unit))
        width = prm.common_width(name, self._raw)
        self.y = self.declare_output("y", width, unit, inherit_width=False, inherit_unit=False)
        self.values: dict[str, Array] = {}

    def default_widths(self) -> bool:
        if self.y.width is None:
            self.y.width = 1
            return True
        return False

    def setup(self) -> None:
        assert self.y.width is not None
        w = self.y.width
        self.values = prm.broadcast_all(self.name, self._raw, w)


# ---------------------------------------------------------------------------- Constant


@njit(cache=True)
def _constant_out(t: float, P: Params, x: Array, src: Array, ui: Index, y: Array) -> None:
    value = P[0]
    for i in range(y.shape[0]):
        y[i] = value[i]


class Constant(_Source):
    """A constant signal.

    ========  =========  =====  =======================
    port      direction  width  unit
    ========  =========  =====  =======================
    y         out        n      ``unit`` (open if none)
    ========  =========  =====  =======================

    Equation: ``y(t) = value``.
    """

    output_kernel = _constant_out

    def __init__(self, name: str, *, value: Any = 0.0, unit: str | None = None, rate: int = 1):
        super().__init__(name, {"value": value}, unit=unit, rate=rate)

    def kernel_params(self, h: float) -> tuple[Array, ...]:
        return (self.values["value"],)


# ---------------------------------------------------------------------------- Step


@njit(cache=True)
def _step_out(t: float, P: Params, x: Array, src: Array, ui: Index, y: Array) -> None:
    time, before, after = P[0], P[1], P[2]
    for i in range(y.shape[0]):
        if reached(t, time[i]):
            y[i] = after[i]
        else:
            y[i] = before[i]


class Step(_Source):
    """A step from ``before`` to ``after`` at ``time``.

    ====  =========  =====  ====
    port  direction  width  unit
    ====  =========  =====  ====
    y     out        n      unit
    ====  =========  =====  ====

    Equation: ``y(t) = before`` for ``t < time``, ``after`` from the first tick with
    ``t_k >= time`` (to 1e-12 relative) on.
    """

    output_kernel = _step_out

    def __init__(
        self,
        name: str,
        *,
        time: Any = 0.0,
        before: Any = 0.0,
        after: Any = 1.0,
        unit: str | None = None,
        rate: int = 1,
    ):
        super().__init__(
            name, {"time": time, "before": before, "after": after}, unit=unit, rate=rate
        )

    def kernel_params(self, h: float) -> tuple[Array, ...]:
        v = self.values
        return (v["time"], v["before"], v["after"])


# ---------------------------------------------------------------------------- Ramp


@njit(cache=True)
def _ramp_out(t: float, P: Params, x: Array, src: Array, ui: Index, y: Array) -> None:
    slope, start, offset = P[0], P[1], P[2]
    for i in range(y.shape[0]):
        if t >= start[i]:
            y[i] = offset[i] + slope[i] * (t - start[i])
        else:
            y[i] = offset[i]


class Ramp(_Source):
    """A ramp of ``slope`` starting at ``start``.

    ====  =========  =====  ====
    port  direction  width  unit
    ====  =========  =====  ====
    y     out        n      unit
    ====  =========  =====  ====

    Equation: ``y(t) = offset + slope * max(0, t - start)``.
    """

    output_kernel = _ramp_out

    def __init__(
        self,
        name: str,
        *,
        slope: Any = 1.0,
        start: Any = 0.0,
        offset: Any = 0.0,
        unit: str | None = None,
        rate: int = 1,
    ):
        super().__init__(
            name, {"slope": slope, "start": start, "offset": offset}, unit=unit, rate=rate
        )

    def kernel_params(self, h: float) -> tuple[Array, ...]:
        v = self.values
        return (v["slope"], v["start"], v["offset"])


# ---------------------------------------------------------------------------- Sine


@njit(cache=True)
def _sine_out(t: float, P: Params, x: Array, src: Array, ui: Index, y: Array) -> None:
    amplitude, omega, phase, offset = P[0], P[1], P[2], P[3]
    for i in range(y.shape[0]):
        y[i] = offset[i] + amplitude[i] * np.sin(omega[i] * t + phase[i])


class Sine(_Source):
    """A sine wave.

    ====  =========  =====  ====
    port  direction  width  unit
    ====  =========  =====  ====
    y     out        n      unit
    ====  =========  =====  ====

    Equation: ``y(t) = offset + amplitude * sin(2π * frequency * t + phase)``
    (frequency in Hz, phase in rad).
    """

    output_kernel = _sine_out

    def __init__(
        self,
        name: str,
        *,
        amplitude: Any = 1.0,
        frequency: Any = 1.0,
        phase: Any = 0.0,
        offset: Any = 0.0,
        unit: str | None = None,
        rate: int = 1,
    ):
        params = {"amplitude": amplitude, "frequency": frequency, "phase": phase, "offset": offset}
        super().__init__(name, params, unit=unit, rate=rate)

    def kernel_params(self, h: float) -> tuple[Array, ...]:
        v = self.values
        return (v["amplitude"], 2.0 * math.pi * v["frequency"], v["phase"], v["offset"])
