"""Helpers for the block tests: run one block alone in a tiny diagram."""

from __future__ import annotations

from collections.abc import Callable

import pytest

from cosim.core.block import Block
from cosim.core.diagram import Diagram
from cosim.core.master import simulate
from cosim.core.results import Results

Run = Callable[..., Results]


def diagram(*blocks: Block, connections: tuple[str, ...] = ()) -> Diagram:
    """A diagram of ``blocks`` wired by ``connections`` ("a.y -> b.u")."""
    d = Diagram("block_test").add(*blocks)
    for c in connections:
        d.connect(c)
    return d


@pytest.fixture
def run() -> Run:
    """``run(blocks, connections, t_end, dt, **simulate_kwargs)`` with the interpreted engine.

    The compiled engine is exercised once per block in test_engines.py (each diagram
    structure costs a numba compilation).
    """

    def _run(
        blocks: list[Block] | tuple[Block, ...],
        connections: tuple[str, ...] | list[str],
        t_end: float,
        dt: float,
        **kw: object,
    ) -> Results:
        d = diagram(*blocks, connections=tuple(connections))
        return simulate(d, t_end, dt, engine="interpreted", **kw)  # type: ignore[arg-type]

    return _run
