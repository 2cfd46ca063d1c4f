"""The argument checks the servo modules share: a number, finite, > 0 or >= 0.

Each raises :class:`~cosim.errors.InputError` naming the argument and the value given:
``"<name>: expected a number, got <value>"`` for a value ``float()`` does not take (or a
bool), ``"<name>: must be finite and > 0, got <value>"`` and the like for one out of range.
"""

from __future__ import annotations

import math

from cosim.errors import InputError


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
