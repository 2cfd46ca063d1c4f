"""The parameter helpers every block uses: their messages word for word."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cosim.blocks import _params as prm
from cosim.errors import ConfigError


def _error(fn, *args, **kw) -> str:
    with pytest.raises(ConfigError) as info:
        fn(*args, **kw)
    return str(info.value)


def test_broadcast_one_value_or_one_per_channel() -> None:
    assert np.array_equal(prm.broadcast("g", "k", np.array([2.0]), 3), [2.0, 2.0, 2.0])
    assert np.array_equal(prm.broadcast("g", "k", np.array([1.0, 2.0]), 2), [1.0, 2.0])
    assert _error(prm.broadcast, "g", "k", np.array([1.0, 2.0, 3.0]), 6) == (
        "g.k: has 3 values but the port width is 6 (give one value, or one per channel)"
    )
    assert _error(
        prm.broadcast, "ss", "x0", np.zeros(3), 2, what=("the number of states", "state")
    ) == ("ss.x0: has 3 values but the number of states is 2 (give one value, or one per state)")


def test_array_and_vector() -> None:
    assert prm.vector("b", "p", 2.0).shape == (1,)
    assert prm.array("b", "p", [[1, 2]], ndim=(2,)).dtype == np.float64
    assert _error(prm.array, "b", "p", math.inf) == "b.p: must be finite (no nan or inf)"
    assert prm.array("b", "p", -math.inf, allow_inf=True) == -math.inf
    assert _error(prm.array, "b", "p", math.nan, allow_inf=True) == "b.p: must not be nan"
    assert _error(prm.array, "b", "p", [1.0], ndim=(0,)) == (
        "b.p: must be a number, got shape (1,)"
    )
    assert _error(prm.vector, "b", "p", "x") == (
        "b.p: must be a number or an array of numbers, got 'x'"
    )


def test_scalar_integer_choice_unit() -> None:
    assert prm.scalar("b", "p", 3) == 3.0
    assert _error(prm.scalar, "b", "p", 0.0, positive=True) == "b.p: must be > 0, got 0.0"
    assert prm.integer("b", "n", 2) == 2
    assert _error(prm.integer, "b", "n", 2.0) == "b.n: must be an integer >= 1, got 2.0"
    assert _error(prm.integer, "b", "n", True) == "b.n: must be an integer >= 1, got True"
    assert prm.choice("b", "m", "zoh", ("zoh", "rk4")) == "zoh"
    assert _error(prm.choice, "b", "m", "x", ("zoh", "rk4")) == (
        "b.m: must be one of 'zoh', 'rk4', got 'x'"
    )
    assert prm.unit("b", None) is None
    assert _error(prm.unit, "b", 1) == "b.unit: must be a string, got 1"
