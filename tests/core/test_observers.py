"""Observers: once per chunk of ticks, a read-only view of the new records; start, failure
and end; chunks bounded in wall time for a streaming consumer; the progress callback and
the pacer as observers."""

from __future__ import annotations

import itertools
from typing import Any

import numpy as np
import pytest

from cosim.blocks import Gain, Integrator, Ramp
from cosim.core.block import Block
from cosim.core.diagram import Diagram, Settings
from cosim.core.master import Run, simulate
from cosim.core.observe import Chunk, Observer
from cosim.errors import SimulationError

ENGINES = ["interpreted", "compiled"]


class Log(Observer):
    """Keeps every call, with copies of the chunks' records."""

    def __init__(self, chunk_seconds: float | None = None):
        self.chunk_seconds = chunk_seconds
        self.calls: list[tuple[Any, ...]] = []
        self.rows: list[np.ndarray] = []
        self.times: list[np.ndarray] = []

    def on_start(self, run: Any) -> None:
        self.calls.append(("start", run.k))

    def on_chunk(self, run: Any, k0: int, k1: int, view: Chunk) -> None:
        assert isinstance(view, Chunk)
        assert not view.data.flags.writeable
        assert not view.time.flags.writeable
        with pytest.raises(ValueError, match="read-only"):
            view.data[...] = 0.0  # the run's record cannot be written through the view
        self.calls.append(("chunk", k0, k1, view.m0, view.m1))
        self.rows.append(view.data.copy())
        self.times.append(view.time.copy())

    def on_restore(self, run: Any, snapshot: Any) -> None:
        self.calls.append(("restore", snapshot.k, snapshot.m))

    def on_failure(self, run: Any, error: Any) -> None:
        self.calls.append(("failure", str(error), len(error.result)))

    def on_end(self, run: Any, results: Any) -> None:
        self.calls.append(("end", results.complete, len(results)))


def _ramp(t_end: float = 1.0, dt: float = 1.0 / 1024, decimation: int = 1) -> Diagram:
    d = Diagram(settings=Settings(t_end=t_end, dt=dt, decimation=decimation))
    d.add(Ramp("r"), Gain("g", k=2.0), Integrator("i"))
    d.connect("r.y -> g.u").connect("g.y -> i.u")
    return d


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("decimation", [1, 7])
def test_chunks_cover_every_record_once_in_order(engine: str, decimation: int) -> None:
    log = Log()
    result = simulate(
        _ramp(t_end=10.0, decimation=decimation),
        engine=engine,  # type: ignore[arg-type]
        observers=[log],
    )
    chunks = [c for c in log.calls if c[0] == "chunk"]
    assert log.calls[0] == ("start", 0)
    assert log.calls[-1] == ("end", True, len(result))
    assert [c[0] for c in log.calls].count("end") == 1
    assert len(chunks) > 2  # 10241 ticks: several chunks of 4096
    # ticks and rows: contiguous, from the first to the last, no overlap
    assert chunks[0][1] == 0
    assert chunks[-1][2] == 10 * 1024 + 1
    assert all(a[2] == b[1] and a[4] == b[3] for a, b in itertools.pairwise(chunks))
    assert np.array_equal(np.concatenate(log.rows), result.data)
    assert np.array_equal(np.concatenate(log.times), result.time)
    # and the values are the ramp's: r = t, i = t^2 (Euler sum of 2 t: h^2 k (k - 1))
    h = 1.0 / 1024
    k = np.arange(0, 10 * 1024 + 1, decimation)
    np.testing.assert_array_equal(result["i.y"][:, 0], h * h * k * (k - 1))


def test_a_restore_is_announced_and_its_rows_come_again() -> None:
    log = Log()
    run = Run(_ramp(), engine="interpreted", observers=[log])
    snap = run.step(100).save_state()
    run.step(50)
    run.restore(snap)
    run.step()
    chunks = [c for c in log.calls if c[0] == "chunk"]
    assert ("restore", 100, 100) in log.calls
    assert chunks[-1][3] == 100  # after the restore the rows from 100 come again
    assert np.array_equal(np.concatenate(log.rows[:1] + log.rows[2:]), run.results().data)
    run.close()
    assert [c[0] for c in log.calls].count("end") == 1


class Boom(Block):
    def __init__(self, name: str, at: int):
        super().__init__(name)
        self.u = self.declare_input("u", 1)
        self.at = at

    def outputs(self, k: int, t: float) -> None:
        if k == self.at:
            raise RuntimeError("boom")


@pytest.mark.parametrize("engine", ENGINES)
def test_on_failure_gets_the_error_and_the_results_so_far_then_on_end_once(engine: str) -> None:
    d = _ramp(t_end=10.0)
    d.add(Boom("b", 5000))
    d.connect("i.y -> b.u")
    log = Log()
    with pytest.raises(SimulationError) as info:
        simulate(d, engine=engine, observers=[log])  # type: ignore[arg-type]
    message = "block 'b' raised RuntimeError in outputs: boom at tick 5000 (t = 4.8828125 s)"
    assert str(info.value).startswith(message)
    failures = [c for c in log.calls if c[0] == "failure"]
    assert failures == [("failure", str(info.value), 5000)]
    assert log.calls[-1] == ("end", False, 5000)
    assert [c[0] for c in log.calls].count("end") == 1
    # every row recorded before the failure was delivered, the failing chunk's too
    chunks = [c for c in log.calls if c[0] == "chunk"]
    assert chunks[-1][1:3] == (4096, 5000)
    assert np.array_equal(np.concatenate(log.rows), info.value.result.data)


def test_an_observer_that_raises_stops_the_run_naming_it() -> None:
    class Broken(Observer):
        def on_chunk(self, run: Any, k0: int, k1: int, view: Chunk) -> None:
            raise OSError("socket closed")

    with pytest.raises(SimulationError) as info:
        simulate(_ramp(), engine="interpreted", observers=[Broken()])
    assert str(info.value) == (
        "observer Broken raised OSError in on_chunk: socket closed at tick 1024 "
        "(t = 1 s); 1025 samples kept"
    )
    assert len(info.value.result) == 1025


class Clock:
    """A fake wall clock: each tick of a Python block costs 1 ms."""

    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


class Slow(Block):
    def __init__(self, name: str, clock: Clock):
        super().__init__(name)
        self.u = self.declare_input("u", 1)
        self.clock = clock

    def outputs(self, k: int, t: float) -> None:
        self.clock.now += 1e-3


def test_chunk_seconds_bounds_the_wall_time_between_updates(monkeypatch: Any) -> None:
    """A streaming observer asks for an update at least every 50 ms: with ticks that take
    1 ms (a fake clock: no timing in tests), after the first chunks no chunk is longer
    than 50 ticks, and the ticks still arrive complete and in order."""
    clock = Clock()
    monkeypatch.setattr("cosim.core.master.time.perf_counter", clock)
    d = _ramp(t_end=2.0)
    d.add(Slow("s", clock))
    d.connect("i.y -> s.u")
    log = Log(chunk_seconds=0.05)
    result = simulate(d, engine="interpreted", observers=[log])
    lengths = [c[2] - c[1] for c in log.calls if c[0] == "chunk"]
    assert sum(lengths) == 2049
    assert max(lengths[1:]) <= 50
    assert lengths[0] == 64  # the first chunk has no pace to go by: a short one
    assert np.mean(lengths[5:]) > 40  # and not needlessly short once the pace is known
    assert np.array_equal(np.concatenate(log.rows), result.data)


def test_the_progress_callback_is_an_observer_of_the_same_chunks() -> None:
    calls: list[tuple[int, int]] = []
    simulate(_ramp(t_end=10.0), engine="interpreted", progress=lambda k, n: calls.append((k, n)))
    assert calls == [(4096, 10240), (8192, 10240), (10240, 10240)]


def test_observers_attached_later_see_the_chunks_from_then_on() -> None:
    run = Run(_ramp(), engine="interpreted").step(10)
    log = Log()
    run.observe(log)
    run.step()
    assert log.calls[0] == ("start", 10)
    assert np.array_equal(np.concatenate(log.rows), run.results().data[10:])
    run.close()
