"""The unit lifecycle (open once per build, reset per run, close on every exit path),
checkpoints that replay bit for bit, Python blocks inside the compiled engine, pacing,
and the run's refusals and warnings."""

from __future__ import annotations

import subprocess
import sys
import textwrap
import time
from typing import Any

import numpy as np
import pytest

from cosim.blocks import Constant, Gain, Integrator, Ramp, Step, Sum, TransferFunction
from cosim.core.block import Block
from cosim.core.diagram import Diagram, Settings
from cosim.core.master import Run, simulate
from cosim.errors import InputError, SimulationError

ENGINES = ["interpreted", "compiled"]


class Counting(Block):
    """Counts every lifecycle call; y = u + x, x += h u; can raise at a chosen tick."""

    def __init__(self, name: str, *, fail_at: int | None = None, exc: type = RuntimeError):
        super().__init__(name)
        self.counts: dict[str, int] = {}
        self.fail_at, self.exc = fail_at, exc
        self.u = self.declare_input("u", 1)
        self.y = self.declare_output("y", 1, feedthrough=True)
        self.x = 0.0

    def _count(self, what: str) -> None:
        self.counts[what] = self.counts.get(what, 0) + 1

    def open(self) -> None:
        self._count("open")

    def close(self) -> None:
        self._count("close")

    def reset(self) -> None:
        self._count("reset")

    def initialize(self, t0: float) -> None:
        self._count("initialize")
        self.x = 0.0

    def outputs(self, k: int, t: float) -> None:
        if k == self.fail_at:
            raise self.exc("boom")
        self.y.value[0] = self.u.value[0] + self.x

    def advance(self, k: int, t: float, h: float) -> None:
        self.x += h * self.u.value[0]

    def terminate(self) -> None:
        self._count("terminate")

    def get_state(self) -> Any:
        return self.x

    def set_state(self, state: Any) -> None:
        self.x = float(state)


def _diagram(block: Counting) -> Diagram:
    d = Diagram(settings=Settings(t_end=1.0, dt=0.125))
    d.add(Ramp("r"), block, Gain("g", k=2.0))
    d.connect("r.y -> c.u").connect("c.y -> g.u")
    return d


@pytest.mark.parametrize("engine", ENGINES)
def test_open_and_close_once_per_build_reset_per_run(engine: str) -> None:
    c = Counting("c")
    with _diagram(c) as d:
        for _ in range(3):
            simulate(d, engine=engine)  # type: ignore[arg-type]
        assert c.counts == {"open": 1, "initialize": 3, "terminate": 3, "reset": 2}
    assert c.counts["close"] == 1
    d.close()  # closing again does nothing
    assert c.counts["close"] == 1


@pytest.mark.parametrize("exc", [RuntimeError, KeyboardInterrupt])
@pytest.mark.parametrize("engine", ENGINES)
def test_close_on_every_exit_path(engine: str, exc: type) -> None:
    c = Counting("c", fail_at=3, exc=exc)
    with pytest.raises(SimulationError) as info, _diagram(c) as d:
        simulate(d, engine=engine)  # type: ignore[arg-type]
    assert c.counts == {"open": 1, "initialize": 1, "terminate": 1, "close": 1}
    assert len(info.value.result) == 3
    assert info.value.interrupted == (exc is KeyboardInterrupt)
    what = (
        "interrupted (Ctrl-C) in outputs"
        if exc is KeyboardInterrupt
        else "block 'c' raised RuntimeError in outputs: boom"
    )
    assert str(info.value) == f"{what} at tick 3 (t = 0.375 s); 3 samples kept"


def test_an_exception_inside_the_with_block_closes_the_diagram() -> None:
    c = Counting("c")

    def user_code() -> None:
        with _diagram(c) as d:
            simulate(d, engine="interpreted")
            raise ValueError("user code")

    with pytest.raises(ValueError, match="user code"):
        user_code()
    assert c.counts["close"] == 1


def test_a_diagram_left_open_is_closed_at_interpreter_exit(tmp_path) -> None:
    log = tmp_path / "log.txt"
    script = textwrap.dedent(f"""
        from cosim.blocks import Constant
        from cosim.core.block import Block
        from cosim.core.diagram import Diagram, Settings
        from cosim.core.master import simulate

        class Logged(Block):
            def __init__(self, name):
                super().__init__(name)
                self.declare_input("u", 1)
            def open(self):
                open({str(log)!r}, "a").write("open\\n")
            def close(self):
                open({str(log)!r}, "a").write("close\\n")

        d = Diagram(settings=Settings(t_end=0.1, dt=0.05)).add(Constant("c"), Logged("b"))
        d.connect("c.y -> b.u")
        simulate(d, engine="interpreted")
        keep = d  # never closed by the script
    """)
    subprocess.run([sys.executable, "-c", script], check=True)
    assert log.read_text() == "open\nclose\n"


# ---------------------------------------------------------------------------- checkpoints


def _loop(block: Counting | None, scheme: str = "gauss-seidel") -> Diagram:
    """A closed loop with continuous, discrete and (optionally) Python state."""
    d = Diagram(settings=Settings(t_end=2.0, dt=0.01, scheme=scheme))  # type: ignore[arg-type]
    d.add(
        Step("ref", time=0.1),
        Sum("err", signs="+-"),
        TransferFunction("ctl", num=[2.0, 10.0], den=[0.01, 1.0]),
        TransferFunction("plant", num=[1.0], den=[0.05, 1.0, 0.0]),
        Integrator("ie"),
    )
    d.connect("ref.y -> err.u1").connect("plant.y -> err.u2").connect("err.y -> ctl.u")
    if block is None:
        d.connect("ctl.y -> plant.u")
    else:
        d.add(block)
        d.connect("ctl.y -> c.u").connect("c.y -> plant.u")
    d.connect("err.y -> ie.u")
    return d


@pytest.mark.parametrize("scheme", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("engine", ENGINES)
def test_restore_replays_a_run_bit_exactly_from_the_middle(engine: str, scheme: str) -> None:
    run = Run(_loop(Counting("c"), scheme), engine=engine)  # type: ignore[arg-type]
    snap = run.step(77).save_state()
    first = run.step().results()
    run.restore(snap)
    assert run.k == 77
    again = run.step().results()
    assert first.complete
    assert again.complete
    assert np.array_equal(first.data, again.data)
    assert np.ptp(first["plant.y"]) > 0.5  # the loop moved: not a vacuous comparison
    run.close()


def test_a_block_without_get_state_cannot_be_checkpointed() -> None:
    class Opaque(Counting):
        get_state = Block.get_state  # type: ignore[assignment]

    run = Run(_loop(Opaque("c")), engine="interpreted")
    with pytest.raises(InputError) as info:
        run.save_state()
    assert str(info.value) == (
        "block 'c' (Opaque) has no get_state: a run with it cannot be checkpointed"
    )


def test_stepping_in_pieces_equals_one_run() -> None:
    whole = simulate(_loop(None), engine="interpreted")
    run = Run(_loop(None), engine="interpreted")
    for ticks in (1, 10, 50, 3):
        run.step(ticks)
    pieces = run.step().results()
    assert np.array_equal(whole.data, pieces.data)


# ---------------------------------------------------------------------------- mixed diagrams


class PythonPlant(Block):
    """The plant 1/(J s² + b s) in plain Python: the TransferFunction block's own
    discretised matrices and its kernel's order of operations, so the numbers agree."""

    def __init__(self, name: str, matrices: Any):
        super().__init__(name)
        self.Ad, self.Bd, self.C, self.D = (np.asarray(m) for m in matrices)
        self.u = self.declare_input("u", 1)
        self.y = self.declare_output("y", 1)
        self.x = [0.0, 0.0]

    def initialize(self, t0: float) -> None:
        self.x = [0.0, 0.0]

    def outputs(self, k: int, t: float) -> None:
        acc = float(self.D[0]) * self.u.value[0]  # D = 0: strictly proper
        for j in range(2):
            acc += float(self.C[j]) * self.x[j]
        self.y.value[0] = acc

    def advance(self, k: int, t: float, h: float) -> None:
        v = float(self.u.value[0])
        new = []
        for i in range(2):
            acc = float(self.Bd[i]) * v + 0.0 * 0.0  # the kernel adds B1 d, zero under hold
            for j in range(2):
                acc += float(self.Ad[i, j]) * self.x[j]
            new.append(acc)
        self.x = new

    def get_state(self) -> Any:
        return list(self.x)

    def set_state(self, state: Any) -> None:
        self.x = list(state)


@pytest.mark.parametrize("engine", ENGINES)
def test_a_python_plant_gives_the_numbers_of_the_kernel_plant(engine: str) -> None:
    kernel = _loop(None)
    reference = simulate(kernel, engine="compiled")
    tf = kernel["plant"]
    assert isinstance(tf, TransferFunction)
    P = tf.kernel_params(0.01)
    mixed = _loop(None)
    del mixed.blocks["plant"]
    mixed.connections = [c for c in mixed.connections if "plant" not in str(c)]
    mixed.add(PythonPlant("plant", (P.Ad, P.Bd, P.C, P.D)))
    mixed.connect("plant.y -> err.u2").connect("ctl.y -> plant.u")
    r = simulate(mixed, engine=engine)  # type: ignore[arg-type]
    assert r.metadata["engine"] == engine
    np.testing.assert_array_equal(r["plant.y"], reference["plant.y"])
    np.testing.assert_array_equal(r["ie.y"], reference["ie.y"])


# ---------------------------------------------------------------------------- pacing


class Slow(Block):
    """Sleeps ``pause`` seconds in outputs at tick ``at``."""

    def __init__(self, name: str, at: int, pause: float):
        super().__init__(name)
        self.at, self.pause = at, pause
        self.declare_output("y", 1)

    def outputs(self, k: int, t: float) -> None:
        if k == self.at:
            time.sleep(self.pause)


def test_realtime_paces_the_run_to_the_wall_clock_without_busy_waiting() -> None:
    d = Diagram(settings=Settings(t_end=1.0, dt=0.001)).add(Ramp("r"), Integrator("i"))
    d.connect("r.y -> i.u")
    wall, cpu = time.perf_counter(), time.process_time()
    r = simulate(d, engine="interpreted", realtime=4.0)  # 1 s simulated in 0.25 s
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    assert wall >= 0.25  # paced: never ahead of the clock
    assert cpu < 0.7 * wall  # sleeping, not spinning
    assert r.metadata["realtime"]["factor"] == 4.0


def test_overruns_are_counted_with_the_worst_lateness() -> None:
    d = Diagram(settings=Settings(t_end=0.2, dt=0.001)).add(Slow("s", at=50, pause=0.05))
    r = simulate(d, engine="interpreted", realtime=1.0)
    rt = r.metadata["realtime"]
    assert rt["late_ticks"] >= 1
    assert rt["worst_lateness_s"] >= 0.04  # the 50 ms pause, less a tick's margin


# ---------------------------------------------------------------------------- refusals, warnings


def test_a_recording_too_large_is_refused_before_the_run() -> None:
    d = Diagram(file="d.toml", settings=Settings(t_end=1e6, dt=1e-3, memory_limit=1e9))
    d.add(Ramp("r"), Integrator("i"))
    d.connect("r.y -> i.u")
    with pytest.raises(InputError) as info:
        simulate(d)
    assert str(info.value) == (
        "d.toml: the recording would take 16.0 GB (1,000,000,001 samples x 2 channels), "
        "more than 1.0 GB (memory_limit): record every N-th tick (--decimation N), fewer "
        "signals (simulation.record = [...]) or a shorter t_end"
    )


def test_a_signal_that_grows_without_bound_is_reported_once() -> None:
    d = Diagram(settings=Settings(t_end=1.0, dt=0.01))
    d.add(Step("r"), Sum("e", signs="++"), Integrator("i"), Gain("k", k=80.0))
    d.connect("r.y -> e.u1").connect("k.y -> e.u2").connect("e.y -> i.u").connect("i.y -> k.u")
    r = simulate(d, engine="interpreted")  # x' = 80 x + 1: e^{80 t}
    (warning,) = r.metadata["warnings"]
    # k.y = 80 x and e.y = 1 + 80 x are equal in floating point up there: the first in
    # execution order (k, fed by the state output of i) is named
    assert warning.startswith("k.y reached ")
    assert warning.endswith(" at t = 1 s: unstable?")
    peak = float(warning.split()[2])
    assert peak == pytest.approx(np.max(np.abs(r.data)), rel=0.05)
    assert simulate(d, t_end=0.2, engine="interpreted").metadata["warnings"] == []


def test_replace_moves_the_connections_and_keeps_the_other_blocks_open() -> None:
    keep = Counting("c")
    d = _diagram(keep)
    first = simulate(d, engine="interpreted")
    old = d.replace(Gain("g", k=5.0))
    assert isinstance(old, Gain)
    second = simulate(d, engine="interpreted")
    np.testing.assert_allclose(second["g.y"], 2.5 * first["g.y"], rtol=1e-15)
    assert keep.counts["open"] == 1  # the unchanged block was not opened again ...
    assert keep.counts["reset"] == 1  # ... but reset for its second run
    with pytest.raises(Exception, match=r"the replacement has no input 'u'"):
        d.replace(Ramp("g"))
    d.close()
    assert keep.counts["close"] == 1


def test_a_replaced_block_that_was_opened_is_closed_and_its_successor_opened() -> None:
    d = _diagram(Counting("c"))
    simulate(d, engine="interpreted")
    old = d["c"]
    new = Counting("c")
    d.replace(new)
    assert old.counts["close"] == 1
    simulate(d, engine="interpreted")
    assert new.counts == {"open": 1, "initialize": 1, "terminate": 1}
    d.close()
    assert new.counts["close"] == 1


class RaisesOnce(Block):
    """A stateful Python block whose advance raises ``exc`` once, at tick ``at``."""

    def __init__(self, name: str, *, at: int, exc: type[Exception]):
        super().__init__(name)
        self.at, self.exc, self.raised, self.terminated = at, exc, False, 0
        self.declare_output("y", 1)

    def advance(self, k: int, t: float, h: float) -> None:
        if k == self.at and not self.raised:
            self.raised = True
            raise self.exc("bad value")

    def terminate(self) -> None:
        self.terminated += 1


@pytest.mark.parametrize("engine", ENGINES)
def test_a_block_raising_a_typed_error_mid_run_is_a_failure_of_the_run(engine: str) -> None:
    """A block that raises InputError (a cosim error, not a SimulationError) in its advance
    stops the run like any other exception: named with its phase and tick, the blocks
    terminated, the results kept, and the run refuses to go on (re-running the tick
    would advance the integrator twice and write past the recording)."""
    once = RaisesOnce("o", at=2, exc=InputError)
    d = Diagram(settings=Settings(t_end=1.0, dt=0.25))
    d.add(Constant("c", value=1.0), Integrator("i"), once)
    d.connect("c.y -> i.u")
    run = Run(d, engine=engine)  # type: ignore[arg-type]
    with pytest.raises(SimulationError) as info:
        run.step()
    assert str(info.value) == (
        "block 'o' raised InputError in advance: bad value at tick 2 (t = 0.5 s); 3 samples kept"
    )
    assert once.terminated == 1
    np.testing.assert_array_equal(info.value.result["i.y"][:, 0], [0.0, 0.25, 0.5])
    with pytest.raises(InputError, match="the run stopped at a failure and cannot continue"):
        run.step()
    run.close()
    assert once.terminated == 1


@pytest.mark.parametrize("engine", ENGINES)
def test_the_results_of_a_run_stepped_part_way_are_what_was_recorded(engine: str) -> None:
    """step, look, go on: results() in the middle of a run is the records so far, marked
    incomplete with where the run is (it used to refuse: an incomplete result without a
    reason)."""
    d = Diagram(settings=Settings(t_end=1.0, dt=0.125)).add(Ramp("r", slope=2.0))
    run = Run(d, engine=engine)  # type: ignore[arg-type]
    part = run.step(3).results()
    np.testing.assert_array_equal(part.time, [0.0, 0.125, 0.25])
    np.testing.assert_array_equal(part["r.y"][:, 0], 2.0 * part.time)
    assert not part.complete
    assert part.error == "the run is at tick 3 of 8 (t = 0.375 s), not at its end; 3 samples kept"
    whole = run.step().results()
    assert whole.complete
    assert len(whole) == 9
    run.close()


class Scale(Block):
    """y = k u, with k an attribute a user may change between runs of a what-if."""

    def __init__(self, name: str, k: float):
        super().__init__(name)
        self.k = k
        self.u = self.declare_input("u", 1)
        self.y = self.declare_output("y", 1, feedthrough=True)

    def outputs(self, k: int, t: float) -> None:
        self.y.value[0] = self.k * self.u.value[0]


@pytest.mark.parametrize("engine", ENGINES)
def test_results_taken_before_a_restore_keep_their_values(engine: str) -> None:
    """A what-if: run to the end, roll back, change a gain, run again. The first results
    are the first run's (y = 2 t), not overwritten by the replay (y = 3 t after the
    snapshot), which they were when they shared the run's recording buffer."""
    scale = Scale("g", 2.0)
    d = Diagram(settings=Settings(t_end=1.0, dt=0.125)).add(Ramp("r"), scale)
    d.connect("r.y -> g.u")
    run = Run(d, engine=engine)  # type: ignore[arg-type]
    snap = run.step(4).save_state()
    first = run.step().results()
    run.restore(snap)
    scale.k = 3.0
    second = run.step().results()
    np.testing.assert_array_equal(first["g.y"][:, 0], 2.0 * first.time)
    t = second.time
    np.testing.assert_array_equal(second["g.y"][:, 0], np.where(t < 0.5, 2.0, 3.0) * t)
    run.close()


def test_ctrl_c_while_a_paced_run_waits_for_the_clock_stops_it_like_any_interrupt(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A run paced to the wall clock spends most of its time sleeping between ticks: a
    Ctrl-C there is the usual interrupted SimulationError with the results so far and
    every block terminated (it escaped as a bare KeyboardInterrupt)."""

    def interrupted_sleep(seconds: float) -> None:
        raise KeyboardInterrupt

    c = Counting("c")
    d = _diagram(c)
    monkeypatch.setattr("cosim.core.master.time.sleep", interrupted_sleep)
    with pytest.raises(SimulationError) as info:
        simulate(d, engine="interpreted", realtime=1.0)  # tick 1 is due 0.125 s after tick 0
    assert info.value.interrupted
    assert str(info.value) == (
        "interrupted (Ctrl-C) in realtime pacing at tick 1 (t = 0.125 s); 1 samples kept"
    )
    assert len(info.value.result) == 1
    assert c.counts["terminate"] == 1


def test_a_snapshot_restores_only_in_the_run_that_saved_it() -> None:
    """Another run's snapshot does not fit this run's records (here a tenth of the rows:
    restoring it and stepping wrote past the recording and corrupted the heap); it is
    refused before anything changes."""
    first = Run(_loop(None), engine="interpreted")
    snap = first.step(60).save_state()
    other = Run(_loop(None), engine="interpreted", decimation=10)
    with pytest.raises(InputError) as info:
        other.restore(snap)
    assert str(info.value) == (
        "the snapshot was saved by another run: restore it in the run that saved it"
    )
    assert other.k == 0
    assert len(other.step().results()) == 21  # ticks 0, 10, ..., 200
    first.restore(snap)  # ... while its own run takes it
    assert first.k == 60
