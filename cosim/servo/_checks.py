"""The argument checks the servo modules share: a number, finite, > 0 or >= 0, a SISO
plant.

Each raises :class:`~cosim.errors.InputError` naming the argument and the value given:
``"<name>: expected a number, got <value>"`` for a value ``float()`` does not take (or a
bool), ``"<name>: must be finite and > 0, got <value>"`` and the like for one out of range.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from cosim.errors import InputError

Array = NDArray[np.float64]


def number(name: str, value: object) -> float:
    """``value`` as a float (not a bool)."""
    if isinstance(value, bool):
        raise InputError(f"{name}: expected a number, got {value!r}")
    try:
        return float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise InputError(f"{name}: expected a number, got {value!r}") from None


def finite(name: str, value: object) -> float:
    """``value`` as a finite float."""
    x = number(name, value)
    if not math.isfinite(x):
        raise InputError(f"{name}: must be finite, got {value!r}")
    return x


def positive(
    name: str, value: object, *, upper: float = math.inf, allow_inf: bool = False
) -> float:
    """``value`` as a float in (0, upper) (``allow_inf``: or inf)."""
    x = number(name, value)
    if not (0.0 < x < upper or (allow_inf and x == math.inf)):
        if allow_inf:
            raise InputError(f"{name}: must be > 0 (or inf), got {value!r}")
        bound = "" if upper == math.inf else f" and < {upper:g}"
        raise InputError(f"{name}: must be finite and > 0{bound}, got {value!r}")
    return x


def nonnegative(name: str, value: object) -> float:
    """``value`` as a finite float >= 0."""
    x = number(name, value)
    if not (math.isfinite(x) and x >= 0.0):
        raise InputError(f"{name}: must be finite and >= 0, got {value!r}")
    return x


def siso(plant: object, name: str = "plant") -> tuple[Array, Array]:
    """(num, den) of a continuous SISO control system or a (num, den) pair."""
    import control

    if isinstance(plant, tuple) and len(plant) == 2:
        num = np.atleast_1d(np.asarray(plant[0], dtype=np.float64))
        den = np.atleast_1d(np.asarray(plant[1], dtype=np.float64))
    elif isinstance(plant, control.TransferFunction | control.StateSpace):
        if plant.ninputs != 1 or plant.noutputs != 1:
            raise InputError(
                f"{name}: expected a SISO system, got {plant.noutputs} outputs x "
                f"{plant.ninputs} inputs"
            )
        if plant.isdtime(strict=True):
            raise InputError(
                f"{name}: expected a continuous-time system, got a discrete one (dt = "
                f"{plant.dt}); the sampled loop is analysed by cosim.servo.evaluate"
            )
        tf = control.tf(plant) if isinstance(plant, control.StateSpace) else plant
        num = np.asarray(tf.num[0][0], dtype=np.float64)
        den = np.asarray(tf.den[0][0], dtype=np.float64)
    else:
        raise InputError(
            f"{name}: expected a control.TransferFunction, StateSpace or (num, den), got "
            f"{type(plant).__name__}"
        )
    if not (np.all(np.isfinite(num)) and np.all(np.isfinite(den))):
        raise InputError(f"{name}: coefficients must be finite")
    num, den = np.trim_zeros(num, "f"), np.trim_zeros(den, "f")
    if den.size == 0:
        raise InputError(f"{name}: the denominator is zero")
    if num.size == 0:
        raise InputError(f"{name}: the plant is zero")
    if num.size > den.size:
        raise InputError(
            f"{name}: improper (numerator degree {num.size - 1} > denominator degree "
            f"{den.size - 1})"
        )
    return num, den
