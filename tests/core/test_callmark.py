"""Call markers (cosim.core.callmark): what a process writes around each unit call, read
by another process — after the writer died, or while its call does not return."""

from __future__ import annotations

import math
import multiprocessing as mp
import os

import pytest

from cosim.core.callmark import HEADER, SIZE, CallMarker, Watch

CALLS = ("fmi2GetReal", "fmi2SetReal", "fmi2DoStep")


def test_a_marked_call_is_read_back_with_its_block_call_and_time() -> None:
    marker = CallMarker()
    base = marker.register("f", "FMU", CALLS)
    assert marker.read().in_call is False
    marker.enter(base + 2, 0.5)
    mark = marker.read()
    assert (mark.block, mark.kind, mark.call, mark.time) == ("f", "FMU", "fmi2DoStep", 0.5)
    assert mark.calls == 1
    assert mark.said("crashed with SIGSEGV") == (
        "block 'f' (FMU) crashed with SIGSEGV in fmi2DoStep near t = 0.5 s"
    )
    marker.leave()
    assert not marker.read().in_call
    assert marker.read().calls == 1  # the counter stays: the calls begun


def test_callers_are_numbered_once_each_and_a_full_directory_gives_no_name() -> None:
    marker = CallMarker()
    a = marker.register("a", "FMU", CALLS)
    b = marker.register("b", "FMU", CALLS)
    assert a != b
    assert marker.register("a", "FMU", CALLS) == a  # the same caller again: its number
    marker.enter(b + 0)
    mark = marker.read()
    assert (mark.block, mark.call) == ("b", "fmi2GetReal")
    assert math.isnan(mark.time)
    assert mark.said("crashed with SIGABRT", where="before its first tick") == (
        "block 'b' (FMU) crashed with SIGABRT in fmi2GetReal before its first tick"
    )
    long = ("x" * 1000,)
    bases = [marker.register(f"block{i}", "FMU", long) for i in range(SIZE // 1000 + 1)]
    assert bases[-1] == 0  # no room left: the caller's calls are a unit's
    assert all(base > 0 for base in bases[: (SIZE - HEADER) // 1100])


def test_a_child_that_dies_in_a_call_leaves_its_mark_for_the_parent() -> None:
    """The marker is shared memory: what a forked child wrote is the parent's to read
    after the child is gone (here it ends with os._exit inside its "call")."""
    marker = CallMarker()
    base = marker.register("servo", "FMU", CALLS)

    def child() -> None:
        marker.enter(base + 1, 0.25)
        os._exit(3)

    process = mp.get_context("fork").Process(target=child)
    process.start()
    process.join(30)
    assert process.exitcode == 3
    mark = marker.read()
    assert (mark.block, mark.call, mark.time) == ("servo", "fmi2SetReal", 0.25)


def test_a_marker_passes_to_a_spawned_process() -> None:
    """A RawArray marker reaches a process started without fork, and its directory too."""
    ctx = mp.get_context("spawn")
    marker = CallMarker.shared(ctx)
    base = marker.register("f", "FMU", CALLS)
    process = ctx.Process(target=_enter_and_exit, args=(marker, base + 2))
    process.start()
    process.join(120)
    assert process.exitcode == 0
    assert marker.read().call == "fmi2DoStep"
    assert marker.read().time == 2.0


def _enter_and_exit(marker: CallMarker, code: int) -> None:
    marker.enter(code, 2.0)


@pytest.mark.parametrize("timeout", [1.0, None])
def test_the_watch_times_one_call_from_the_first_look_that_sees_it(
    timeout: float | None,
) -> None:
    """Time between calls never counts; a call counts from the first look that sees it;
    a new call (the counter moved) starts again; no timeout: never hung."""
    marker = CallMarker()
    base = marker.register("f", "FMU", CALLS)
    watch = Watch(marker, timeout)
    assert watch.look(0.0) is None
    assert not watch.in_call
    assert watch.look(100.0) is None  # however long
    marker.enter(base + 2, 0.5)
    assert watch.look(100.0) is None
    assert watch.in_call
    assert watch.look(100.9) is None
    marker.leave()
    marker.enter(base + 2, 0.51)  # the next doStep: same code, counter moved
    assert watch.look(101.5) is None
    hung = watch.look(102.6)
    if timeout is None:
        assert hung is None
    else:
        assert hung is not None
        assert (hung.call, hung.time) == ("fmi2DoStep", 0.51)
