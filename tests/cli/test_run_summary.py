"""What ``cosim run`` says about time: the loop's compile apart from the run (the
real-time factor is the ticks'), and the progress bar's time left from the ticks' own
rate, not from the set-up before them."""

from __future__ import annotations

import io
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

import cosim.cli._args as args_module
from cosim.cli._args import ProgressBar
from cosim.cli.run import summary
from cosim.config import loads_diagram
from cosim.core.master import simulate
from cosim.core.results import Results

# a structure no other test builds (its own loop, compiled in this test's process)
_DIAGRAM = """
name = "summary_probe"
connections = ["c.y -> g.u", "g.y -> i.u"]
[simulation]
t_end = 0.5
dt = 0.001
[blocks.c]
type = "Constant"
value = 2.0
[blocks.g]
type = "Gain"
k = 0.5
[blocks.i]
type = "Integrator"
"""


def test_the_compile_is_booked_apart_from_the_run(tmp_path: Path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    monkeypatch.setenv("COSIM_CACHE_DIR", str(tmp_path))  # a cold loop cache
    diagram = loads_diagram(_DIAGRAM)
    start = time.perf_counter()
    first = simulate(diagram, engine="compiled")
    elapsed = time.perf_counter() - start
    m = first.metadata
    assert m["engine"] == "compiled"
    assert m["compile_time_s"] > 0.0  # the first call compiled the loop
    # the two add up to at most what the call took: the compile is not counted twice
    assert m["wall_time_s"] + m["compile_time_s"] + m["setup_time_s"] <= elapsed
    np.testing.assert_allclose(first["i.y"][-1], 0.5, rtol=1e-12)  # ∫ 1 dt over 0.5 s
    again = simulate(diagram, engine="compiled")  # loaded in this process: nothing to compile
    assert again.metadata["compile_time_s"] == 0.0
    interpreted = simulate(diagram, engine="interpreted")
    assert interpreted.metadata["compile_time_s"] == 0.0
    assert interpreted.metadata["engine_reason"] == "asked for"
    # auto: the loop is cached now, so a run long enough to use it runs compiled
    long = simulate(diagram, engine="auto", t_end=7.0)  # 3 blocks x 7001 ticks
    assert (long.metadata["engine"], long.metadata["engine_reason"]) == (
        "compiled", "auto: its loop is compiled")  # fmt: skip
    short = simulate(diagram, engine="auto", t_end=0.1)
    assert (short.metadata["engine"], short.metadata["engine_reason"]) == (
        "interpreted", "auto: a run too short to use it")  # fmt: skip


def test_auto_says_why_it_does_not_compile(tmp_path: Path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    monkeypatch.setenv("COSIM_CACHE_DIR", str(tmp_path))  # nothing compiled
    # another structure than the other tests' (whose loop this process has loaded)
    text = _DIAGRAM.replace('"g.y -> i.u"]', '"g.y -> i.u", "i.y -> j.u"]')
    r = simulate(loads_diagram(text + '[blocks.j]\ntype = "Integrator"\n'), engine="auto")
    assert (r.metadata["engine"], r.metadata["engine_reason"]) == (
        "interpreted", "auto: too short to pay compiling its loop")  # fmt: skip
    line = summary(r, Path("d.npz")).splitlines()[2]
    assert line.endswith("interpreted engine (auto: too short to pay compiling its loop)")


def _result(**meta: float) -> Results:
    metadata = {"diagram": "d", "file": "d.toml", "t0": 0.0, "t_end": 8.0, "dt": 1e-3,
                "ticks": 8000, "scheme": "gauss-seidel", "engine": "compiled",
                "rates": {"a": 1}, "wall_time_s": 0.125, **meta}  # fmt: skip
    return Results(np.arange(2.0), np.zeros((2, 1)), {"a.y": (0, 1)}, metadata=metadata)


def test_the_summary_says_the_run_and_the_compile_apart() -> None:
    lines = summary(_result(setup_time_s=0.2, compile_time_s=2.5), Path("d.npz")).splitlines()
    assert lines[2] == "scheme    gauss-seidel, dt = 0.001 s, 8000 ticks, compiled engine"
    assert lines[3] == "run       0.125 s wall for 8 s simulated (real-time factor 64)"
    assert lines[4] == (
        "set-up    0.20 s (binding the blocks, loading their kernels), "
        "compiling (or loading) the loop 2.50 s (cached for the next run)"
    )
    quick = summary(_result(setup_time_s=0.2, compile_time_s=0.0), Path("d.npz"))
    assert not any(line.startswith("set-up") for line in quick.splitlines())


def test_time_left_is_the_rate_of_the_ticks_after_the_first_report(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    clock = iter([0.0, 40.0, 41.0, 42.0])  # built; 4000 ticks after a 40 s compile; ...
    monkeypatch.setattr(args_module, "time", SimpleNamespace(perf_counter=lambda: next(clock)))
    stream = io.StringIO()
    bar = ProgressBar(stream, delay=0.0)
    bar(4000, 10000)  # 40 s, mostly compiling: no rate yet
    bar(6000, 10000)  # 2000 ticks in 1 s
    bar(10000, 10000)
    lines = stream.getvalue().splitlines()
    assert lines[0].endswith("40.0 s elapsed, ?")
    assert lines[1].endswith("41.0 s elapsed, ~2 s left")  # 4000 ticks at 2000/s, not 27 s
    assert lines[2].endswith("42.0 s elapsed, ~0 s left")


@pytest.mark.parametrize("k", [0, 5])
def test_time_left_is_unknown_until_ticks_run(k: int) -> None:
    bar = ProgressBar(io.StringIO(), delay=0.0)
    bar.anchor = (k, 3.0)
    assert bar.eta(k, 10, 4.0) == float("inf")
    assert bar.eta(10, 10, 4.0) == 0.0


def test_the_bar_writes_to_the_stderr_of_when_it_is_made(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """Not to the one of when cosim was imported (closed since, in a test or a notebook)."""
    import sys

    now = io.StringIO()
    monkeypatch.setattr(sys, "stderr", now)
    bar = ProgressBar(delay=0.0)
    bar(10, 10)
    assert now.getvalue().startswith("[#########################] 100%  tick 10/10")
