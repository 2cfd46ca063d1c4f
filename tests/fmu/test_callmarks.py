"""The FMU block marks its calls in the process's call marker (cosim.core.callmark), in both
engines, Co-Simulation and Model Exchange, FMI 2.0 and 3.0: the same calls counted by
either engine, none left under way after a run, the results unchanged by the marking."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from cosim.blocks.fmu import FMU
from cosim.core import callmark
from cosim.core.diagram import Diagram
from cosim.core.master import simulate

CASES = [  # (FMU, interface, the version's doStep or derivatives call)
    ("servo", "cs", "fmi2DoStep"),
    ("servo_fmi3", "cs", "fmi3DoStep"),
    ("bouncing_ball", "me", "fmi2GetDerivatives"),
    ("bouncing_ball_fmi3", "me", "fmi3GetContinuousStateDerivatives"),
]


@pytest.fixture
def marker() -> Iterator[callmark.CallMarker]:
    marker = callmark.CallMarker()
    callmark.install(marker)
    try:
        yield marker
    finally:
        callmark.install(None)


class _Looks:
    """Reads the marker at every chunk: between chunks no FMU call is under way."""

    def __init__(self, marker: callmark.CallMarker):
        self.marker = marker
        self.seen: list[callmark.Mark] = []

    def on_chunk(self, run: object, k0: int, k1: int, view: object) -> None:
        self.seen.append(self.marker.read())


def _run(path: Path, interface: str, engine: str, observers: list[object]) -> object:
    d = Diagram("marked").add(FMU("f", path=str(path), interface=interface))
    with d:
        return simulate(d, 0.5, 0.01, engine=engine, observers=observers)  # type: ignore[arg-type]


@pytest.mark.parametrize(("name", "interface", "call"), CASES)
def test_both_engines_mark_the_same_calls_and_leave_none_under_way(
    fmus: dict[str, Path], marker: callmark.CallMarker, name: str, interface: str, call: str
) -> None:
    counts, data = [], []
    for engine in ("interpreted", "compiled"):
        before = marker.read().calls
        looks = _Looks(marker)
        result = _run(fmus[name], interface, engine, [looks])
        after = marker.read()
        assert not after.in_call
        assert looks.seen
        assert not any(m.in_call for m in looks.seen)
        counts.append(after.calls - before)
        data.append(result.data)  # type: ignore[attr-defined]
    assert counts[0] == counts[1]
    assert counts[0] > 50  # a call per step at least (50 steps), set-up and termination
    np.testing.assert_array_equal(data[0], data[1])
    # the directory names the block and the version's functions
    entry = marker._directory()[0]
    assert (entry["block"], entry["kind"]) == ("f", "FMU")
    assert call in entry["calls"]
    # marking changes no value
    callmark.install(None)
    plain = _run(fmus[name], interface, "compiled", [])
    np.testing.assert_array_equal(plain.data, data[0])  # type: ignore[attr-defined]
