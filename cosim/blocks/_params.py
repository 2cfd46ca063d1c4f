"""Parameter checking shared by the block library.

Errors are :class:`~cosim.errors.ConfigError` keyed ``block.parameter`` — the same key
``--set`` and overrides use — so the diagram loader only adds the file name.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from cosim.errors import ConfigError

Array = NDArray[np.float64]


def _key(block: str, name: str) -> str:
    return f"{block}.{name}"


def array(
    block: str, name: str, value: Any, *, ndim: tuple[int, ...] = (0, 1), allow_inf: bool = False
) -> Array:
    """``value`` as a finite float64 array with one of the allowed numbers of dimensions.

    ``allow_inf`` admits ±inf (e.g. a one-sided saturation); nan is always an error.
    """
    if isinstance(value, bool):
        raise ConfigError(
            "must be a number or an array of numbers, not a boolean", key=_key(block, name)
        )
    text = _first_string(value)
    if text is not None:  # numpy would read "1691" as 1691.0: a quoted number is a mistake
        got = (
            f"the string {text!r} (write numbers without quotes)"
            if _reads_as_number(text)
            else repr(value)
        )
        raise ConfigError(
            f"must be a number or an array of numbers, got {got}",
            key=_key(block, name),
        )
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ConfigError(
            f"must be a number or an array of numbers, got {value!r}", key=_key(block, name)
        ) from None
    if arr.ndim not in ndim:
        kinds = {0: "a number", 1: "a list of numbers", 2: "a matrix (list of rows)"}
        want = " or ".join(kinds[d] for d in ndim)
        raise ConfigError(f"must be {want}, got shape {arr.shape}", key=_key(block, name))
    if arr.size == 0:
        raise ConfigError("must not be empty", key=_key(block, name))
    if allow_inf:
        if np.any(np.isnan(arr)):
            raise ConfigError("must not be nan", key=_key(block, name))
    elif not np.all(np.isfinite(arr)):
        raise ConfigError("must be finite (no nan or inf)", key=_key(block, name))
    return arr


def _first_string(value: Any) -> str | None:
    """The first string in ``value`` (a scalar or nested lists), or None."""
    if isinstance(value, str):
        return value
    if isinstance(value, list | tuple):
        for item in value:
            found = _first_string(item)
            if found is not None:
                return found
    return None


def _reads_as_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def vector(block: str, name: str, value: Any, *, allow_inf: bool = False) -> Array:
    """A scalar or 1-D parameter as a 1-D float64 array (a scalar gives shape (1,))."""
    return np.atleast_1d(array(block, name, value, allow_inf=allow_inf))


def broadcast(
    block: str,
    name: str,
    values: Array,
    width: int,
    *,
    what: tuple[str, str] = ("the port width", "channel"),
) -> Array:
    """A parameter of 1 or ``width`` values, as ``width`` values (one per channel).

    ``what`` names the size in the error message: (``"the port width"``, ``"channel"``) or
    e.g. (``"the number of states"``, ``"state"``).
    """
    if values.size == 1:
        return np.full(width, float(values[0]))
    if values.size != width:
        raise ConfigError(
            f"has {values.size} values but {what[0]} is {width} "
            f"(give one value, or one per {what[1]})",
            key=_key(block, name),
        )
    return np.ascontiguousarray(values, dtype=np.float64)


def scalar(block: str, name: str, value: Any, *, positive: bool = False) -> float:
    """A finite float (``positive``: > 0)."""
    x = float(array(block, name, value, ndim=(0,)))
    if positive and not x > 0.0:
        raise ConfigError(f"must be > 0, got {x!r}", key=_key(block, name))
    return x


def integer(block: str, name: str, value: Any, *, minimum: int = 1) -> int:
    """An integer >= ``minimum``."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ConfigError(f"must be an integer >= {minimum}, got {value!r}", key=_key(block, name))
    return int(value)


def choice(block: str, name: str, value: Any, options: tuple[str, ...]) -> str:
    """One of ``options``."""
    if value not in options:
        raise ConfigError(
            f"must be one of {', '.join(repr(o) for o in options)}, got {value!r}",
            key=_key(block, name),
        )
    return str(value)


def unit(block: str, value: Any) -> str | None:
    """An optional unit string."""
    if value is not None and not isinstance(value, str):
        raise ConfigError(f"must be a string, got {value!r}", key=_key(block, "unit"))
    return value


def common_width(block: str, values: dict[str, Array]) -> int | None:
    """The width the vector parameters imply (their common length), or ``None`` when all
    are scalars (the width is then inferred from the connections)."""
    sizes = {a.size for a in values.values()} - {1}
    if len(sizes) > 1:
        detail = ", ".join(f"{k} has {a.size}" for k, a in values.items() if a.size > 1)
        raise ConfigError(f"vector parameters differ in length ({detail})", key=block)
    return sizes.pop() if sizes else None


def broadcast_all(block: str, values: dict[str, Array], width: int) -> dict[str, Array]:
    """Every parameter of ``values`` as one value per channel (see :func:`broadcast`)."""
    return {k: broadcast(block, k, a, width) for k, a in values.items()}
