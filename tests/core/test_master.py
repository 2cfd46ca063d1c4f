"""The master with mock blocks: lifecycle order, failures, settings, recording."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numba import njit

from cosim.blocks.continuous import Integrator, TransferFunction
from cosim.blocks.math import Gain
from cosim.blocks.sources import Constant, Ramp, Step
from cosim.core.block import Block, KernelBlock
from cosim.core.diagram import Diagram, Settings
from cosim.core.loopgen import FIELDS
from cosim.core.master import Run, check, simulate
from cosim.errors import DiagramError, InputError, SimulationError


class Log(Block):
    """A Python block (no kernels) that logs its lifecycle and passes u to y."""

    def __init__(
        self,
        name: str,
        log: list[tuple[str, int]],
        *,
        fail_at: int | None = None,
        exc: type[BaseException] = RuntimeError,
        nan_at: int | None = None,
    ):
        super().__init__(name)
        self.log, self.fail_at, self.exc, self.nan_at = log, fail_at, exc, nan_at
        self.u = self.declare_input("u", 1)
        self.y = self.declare_output("y", 1, feedthrough=True)

    def initialize(self, t0: float) -> None:
        self.log.append(("initialize", 0))

    def outputs(self, k: int, t: float) -> None:
        self.log.append(("outputs", k))
        if k == self.fail_at:
            raise self.exc("boom")
        self.y.value[0] = math.nan if k == self.nan_at else self.u.value[0]

    def advance(self, k: int, t: float, h: float) -> None:
        self.log.append(("advance", k))

    def terminate(self) -> None:
        self.log.append(("terminate", 0))


def _diagram(log: list[tuple[str, int]], **kw: object) -> Diagram:
    d = Diagram("mock", settings=Settings(t_end=1.0, dt=0.125))
    d.add(Ramp("r"), Log("m", log, **kw), Gain("g", k=2.0))  # type: ignore[arg-type]
    d.connect("r.y -> m.u").connect("m.y -> g.u")
    return d


def test_lifecycle_order() -> None:
    log: list[tuple[str, int]] = []
    r = simulate(_diagram(log))
    assert log[0] == ("initialize", 0)
    assert log[-1] == ("terminate", 0)
    ticks = log[1:-1]
    # per tick: outputs then advance; the last tick (k = n = 8) has outputs only
    expected = [(p, k) for k in range(8) for p in ("outputs", "advance")] + [("outputs", 8)]
    assert ticks == expected
    np.testing.assert_allclose(r["g.y"][:, 0], 2 * r.time)
    assert r.complete
    assert r.metadata["engine"] == "interpreted"  # a Python block: never compiled


def test_a_python_block_runs_inside_the_compiled_engine() -> None:
    """The compiled loop calls the Python block by yielding to the master: the same
    lifecycle, the same numbers."""
    log_c: list[tuple[str, int]] = []
    log_i: list[tuple[str, int]] = []
    c = simulate(_diagram(log_c), engine="compiled")
    i = simulate(_diagram(log_i), engine="interpreted")
    assert c.metadata["engine"] == "compiled"
    assert log_c == log_i
    assert np.array_equal(c.data, i.data)
    np.testing.assert_allclose(c["g.y"][:, 0], 2 * c.time)


def test_a_yielding_loop_takes_each_kernel_blocks_pack_not_its_arrays() -> None:
    """A compiled loop that yields is a numba generator, which keeps its arguments in one
    aggregate (slow to compile when large): it takes one argument pack per kernel block
    and reads the arrays from it, with the interpreted engine's numbers."""
    log_c: list[tuple[str, int]] = []
    d = _diagram(log_c).add(Integrator("i"), TransferFunction("tf", num=[1.0], den=[0.1, 1.0]))
    d.connect("g.y -> i.u").connect("i.y -> tf.u")
    run = Run(d, engine="compiled")
    compiled = run.step().results()
    kernels = {b.name for b in run.code.kernel_blocks}
    assert kernels == {"r", "g", "i", "tf"}
    assert run.code.yields
    assert {run.code.kernel_blocks[b].name for b in run.code.packs} == kernels
    head = set(run.code.source.split("def run(")[1].split(")")[0].split(", "))
    assert {f"A_{name}" for name in kernels} <= head
    assert not head & {f"{f}_{name}" for f in FIELDS for name in kernels}  # no block arrays
    run.close()
    log_i: list[tuple[str, int]] = []
    d_i = _diagram(log_i).add(Integrator("i"), TransferFunction("tf", num=[1.0], den=[0.1, 1.0]))
    d_i.connect("g.y -> i.u").connect("i.y -> tf.u")
    interpreted = simulate(d_i, engine="interpreted")
    assert log_c == log_i
    assert np.array_equal(compiled.data, interpreted.data)
    assert np.ptp(compiled["tf.y"]) > 0.1  # the states moved


def test_block_that_raises_stops_the_run_and_keeps_results() -> None:
    log: list[tuple[str, int]] = []
    with pytest.raises(SimulationError) as info:
        simulate(_diagram(log, fail_at=5))
    assert str(info.value) == (
        "block 'm' raised RuntimeError in outputs: boom at tick 5 (t = 0.625 s); 5 samples kept"
    )
    r = info.value.result
    assert not r.complete
    assert r.error == str(info.value)
    np.testing.assert_array_equal(r.time, np.arange(5) * 0.125)
    assert log[-1] == ("terminate", 0)  # terminate runs after a failure too


def test_ctrl_c_stops_the_run_the_same_way() -> None:
    with pytest.raises(SimulationError) as info:
        simulate(_diagram([], fail_at=3, exc=KeyboardInterrupt))
    assert str(info.value) == (
        "interrupted (Ctrl-C) in outputs at tick 3 (t = 0.375 s); 3 samples kept"
    )
    assert len(info.value.result) == 3


def test_nan_names_the_block_where_it_started() -> None:
    with pytest.raises(SimulationError) as info:
        simulate(_diagram([], nan_at=2))
    # g receives the nan too, but m comes first in the plan: it is the origin
    assert str(info.value) == ("block 'm' output 'y' is nan at tick 2 (t = 0.25 s); 2 samples kept")
    assert len(info.value.result) == 2


@pytest.mark.parametrize("engine", ["interpreted", "compiled"])
def test_overflow_to_inf_is_caught_in_both_engines(engine: str) -> None:
    d = Diagram(settings=Settings(t_end=4.0, dt=1.0))
    d.add(Constant("c", value=[1.0, 1e308]), Integrator("i"))
    d.connect("c.y -> i.u")
    with pytest.raises(SimulationError) as info:
        simulate(d, engine=engine)  # type: ignore[arg-type]
    assert str(info.value) == ("block 'i' output 'y[1]' is inf at tick 2 (t = 2 s); 2 samples kept")
    r = info.value.result
    np.testing.assert_array_equal(r["i.y"], [[0.0, 0.0], [1.0, 1e308]])


def _simple() -> Diagram:
    d = Diagram(file="d.toml", settings=Settings(t_end=1.0, dt=0.25))
    d.add(Step("s"), Gain("g"))
    d.connect("s.y -> g.u")
    return d


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"dt": 0.0}, "d.toml: dt must be > 0, got 0.0"),
        ({"dt": -1.0}, "d.toml: dt must be > 0, got -1.0"),
        ({"t_end": -1.0}, "d.toml: t_end must be >= 0, got -1.0"),
        ({"dt": math.nan}, "d.toml: dt must be finite, got nan"),
        ({"t_end": 1.1}, "d.toml: t_end - t0 = 1.1 is not a whole number of steps dt = 0.25"),
        ({"scheme": "gs"}, "d.toml: scheme must be one of gauss-seidel, jacobi, got 'gs'"),
        ({"decimation": 0}, "d.toml: decimation must be an integer >= 1, got 0"),
        (
            {"decimation": 10**20},
            "d.toml: decimation must be at most the number of ticks 4, got 100000000000000000000",
        ),
    ],
)
def test_run_settings_are_validated(kwargs: dict[str, object], message: str) -> None:
    with pytest.raises(InputError) as info:
        simulate(_simple(), **kwargs)  # type: ignore[arg-type]
    assert str(info.value) == message


def test_missing_dt() -> None:
    d = Diagram().add(Step("s"))
    with pytest.raises(InputError, match=r"^dt is not set \(neither in the diagram nor"):
        simulate(d, t_end=1.0)


def test_time_is_integer_ticks_not_accumulated() -> None:
    d = Diagram(settings=Settings(t_end=100.0, dt=0.1)).add(Ramp("r"))
    r = simulate(d)
    np.testing.assert_array_equal(r.time, np.arange(1001) * 0.1)
    np.testing.assert_array_equal(r["r.y"][:, 0], r.time)


def test_recording_a_subset_with_decimation() -> None:
    d = Diagram(settings=Settings(t_end=1.0, dt=0.125))
    d.add(Ramp("r"), Gain("g", k=[1.0, 2.0]))
    d.connect("r.y -> g.u")
    r = simulate(d, record=["g.y[1]", "g.u"], decimation=2)
    assert list(r.names) == ["g.y", "g.u"]  # a channel selection records its whole port
    np.testing.assert_array_equal(r.time, [0.0, 0.25, 0.5, 0.75, 1.0])
    np.testing.assert_allclose(r["g.y"], np.c_[r.time, 2 * r.time])
    np.testing.assert_allclose(r["g.u"], np.c_[r.time, r.time])


def test_record_of_unknown_port() -> None:
    with pytest.raises(DiagramError) as info:
        simulate(_simple(), record=["g.z"])
    assert str(info.value) == ("d.toml: record: block 'g' has no port 'z'; ports: u, y")


def test_progress_is_reported_and_ends_at_n() -> None:
    calls: list[tuple[int, int]] = []
    d = Diagram(settings=Settings(t_end=10.0, dt=0.001)).add(Ramp("r"))
    simulate(d, engine="interpreted", progress=lambda k, n: calls.append((k, n)))
    assert calls[-1] == (10000, 10000)
    assert all(n == 10000 for _, n in calls)


def test_rerun_gives_identical_results() -> None:
    d = Diagram(settings=Settings(t_end=1.0, dt=0.01)).add(
        Constant("c", value=1.0), Integrator("i")
    )
    d.connect("c.y -> i.u")
    a, b = simulate(d), simulate(d)
    np.testing.assert_array_equal(a.data, b.data)


def test_metadata() -> None:
    r = simulate(_simple())
    m = r.metadata
    assert m["dt"] == 0.25
    assert m["ticks"] == 4
    assert m["scheme"] == "gauss-seidel"
    assert m["file"] == "d.toml"
    assert m["rates"] == {"s": 1, "g": 1}
    import cosim

    assert m["cosim_version"] == cosim.__version__


# ------------------------------------------------------------------ failures in the compiled engine


@njit(cache=True)
def _raising_out(t: float, P: tuple, x: np.ndarray, u: tuple, y: tuple, dy: tuple) -> None:
    if t >= 0.25:
        raise ValueError("kernel boom")
    y.y[0] = t


class Raising(KernelBlock):
    """A kernel block whose output kernel raises from t = 0.25 s on."""

    output_kernel = _raising_out

    def __init__(self, name: str):
        super().__init__(name)
        self.declare_output("y", 1)


@pytest.mark.parametrize("engine", ["interpreted", "compiled"])
def test_a_raising_kernel_is_named_and_results_are_kept(engine: str) -> None:
    d = Diagram(settings=Settings(t_end=1.0, dt=0.125)).add(Raising("r"), Gain("g"))
    d.connect("r.y -> g.u")
    with pytest.raises(SimulationError) as info:
        simulate(d, engine=engine)  # type: ignore[arg-type]
    assert str(info.value) == (
        "block 'r' raised ValueError in outputs: kernel boom at tick 2 (t = 0.25 s); 2 samples kept"
    )
    np.testing.assert_array_equal(info.value.result["g.y"][:, 0], [0.0, 0.125])


# ------------------------------------------------------------------ lifecycle around the loop


class Lifecycle(Block):
    """Counts resets; can fail in initialize or terminate."""

    def __init__(self, name: str, *, fail_in: str | None = None):
        super().__init__(name)
        self.fail_in, self.resets, self.terminated = fail_in, 0, 0
        self.declare_output("y", 1)

    def reset(self) -> None:
        self.resets += 1

    def initialize(self, t0: float) -> None:
        if self.fail_in == "initialize":
            raise OSError("no licence")

    def outputs(self, k: int, t: float) -> None:
        self.port("y").value[0] = t

    def terminate(self) -> None:
        self.terminated += 1
        if self.fail_in == "terminate":
            raise RuntimeError("cleanup failed")


def test_blocks_are_reset_before_every_rerun() -> None:
    b = Lifecycle("b")
    d = Diagram(settings=Settings(t_end=0.5, dt=0.25)).add(b)
    simulate(d)
    assert b.resets == 0  # a fresh block is initialised directly
    simulate(d)
    simulate(d)
    assert b.resets == 2
    assert b.terminated == 3


def test_initialize_failure_is_typed_and_every_started_block_terminates() -> None:
    ok, bad = Lifecycle("ok"), Lifecycle("bad", fail_in="initialize")
    d = Diagram(settings=Settings(t_end=0.5, dt=0.25)).add(ok, bad)
    with pytest.raises(SimulationError) as info:
        simulate(d)
    assert str(info.value) == (
        "block 'bad' raised OSError in initialize: no licence at tick 0 (t = 0 s); 0 samples kept"
    )
    assert ok.terminated == 1
    assert bad.terminated == 1


def test_terminate_failure_does_not_hide_the_results_or_skip_the_others() -> None:
    bad, ok = Lifecycle("bad", fail_in="terminate"), Lifecycle("ok")
    d = Diagram(settings=Settings(t_end=0.5, dt=0.25)).add(bad, ok)
    with pytest.raises(SimulationError) as info:
        simulate(d)
    assert str(info.value) == (
        "block 'bad' raised RuntimeError in terminate: cleanup failed; 3 samples kept"
    )
    assert ok.terminated == 1
    assert len(info.value.result) == 3


def test_a_failing_progress_callback_is_not_blamed_on_a_block() -> None:
    def progress(k: int, n: int) -> None:
        raise RuntimeError("display gone")

    d = Diagram(settings=Settings(t_end=1.0, dt=0.125)).add(Ramp("r"), Gain("g"))
    d.connect("r.y -> g.u")
    with pytest.raises(SimulationError) as info:
        simulate(d, engine="interpreted", progress=progress)
    assert str(info.value) == (
        "the progress callback raised RuntimeError in progress: display gone at tick 8 "
        "(t = 1 s); 9 samples kept"
    )


# ------------------------------------------------------------------ state, reruns, metadata


def test_state_round_trip_and_shape_check() -> None:
    d = Diagram(settings=Settings(t_end=1.0, dt=0.5)).add(
        Constant("c", value=[1.0, 2.0]), Integrator("i")
    )
    d.connect("c.y -> i.u")
    simulate(d)
    block = d["i"]
    np.testing.assert_array_equal(block.get_state(), [1.0, 2.0])  # x(1) = 1 s * u
    block.set_state([5.0, 6.0])
    np.testing.assert_array_equal(block.get_state(), [5.0, 6.0])
    with pytest.raises(InputError, match=r"state has shape \(2,\), got \(3,\)"):
        block.set_state([1.0, 2.0, 3.0])


def test_rerun_with_another_dt_rediscretises() -> None:
    def loop() -> Diagram:
        d = Diagram(settings=Settings(t_end=1.0, dt=0.01))
        d.add(Step("s"), TransferFunction("p", num=[1.0], den=[0.2, 1.0]))
        d.connect("s.y -> p.u")
        return d

    reused = loop()
    simulate(reused, dt=0.01)
    a = simulate(reused, dt=0.005)
    b = simulate(loop(), dt=0.005)
    np.testing.assert_array_equal(a.data, b.data)
    # and the answer is the exact step response of the first-order lag
    np.testing.assert_allclose(a["p.y"][:, 0], 1 - np.exp(-a.time / 0.2), atol=1e-12)


def test_check_validates_what_run_would_without_running() -> None:
    d = _simple()
    assert check(d).n == 4
    with pytest.raises(InputError, match="is not a whole number of steps"):
        check(d, t_end=1.1)
    with pytest.raises(DiagramError, match=r"^d\.toml: record: block 'g' has no port 'z'"):
        check(d, record=["g.z"])


def test_a_reset_failure_is_named_as_such() -> None:
    """The second run resets the block first (FMI: fmi2Reset); a reset that raises is
    reported in reset, not in initialize (which never ran)."""

    class ResetFails(Lifecycle):
        def reset(self) -> None:
            raise OSError("instance lost")

    b = ResetFails("b")
    d = Diagram(settings=Settings(t_end=0.5, dt=0.25)).add(b)
    simulate(d)
    with pytest.raises(SimulationError) as info:
        simulate(d)
    assert str(info.value) == (
        "block 'b' raised OSError in reset: instance lost at tick 0 (t = 0 s); 0 samples kept"
    )


@njit(cache=True)
def _untypable_advance(t, h, P, x, u, du):  # type: ignore[no-untyped-def]
    x[0] += h * u.u[0] + "a string"  # numba cannot type this: a TypingError


class Untypable(KernelBlock):
    """A kernel block whose advance kernel does not compile."""

    output_kernel = _raising_out
    advance_kernel = _untypable_advance

    def __init__(self, name: str):
        super().__init__(name)
        self.declare_input("u", 1)
        self.declare_output("y", 1)

    def initial_state(self) -> np.ndarray:
        return np.zeros(1)


@pytest.mark.parametrize("engine", ["interpreted", "compiled"])
def test_a_kernel_that_does_not_compile_is_blamed_on_its_block(engine: str) -> None:
    """The compiled engine compiles the whole loop at its first call; a kernel that numba
    cannot type was blamed on the first block of the plan (here the Ramp). Both engines
    name the block and the kernel's phase, at tick 0."""
    d = Diagram(settings=Settings(t_end=1.0, dt=0.125))
    d.add(Ramp("r"), Gain("g"), Untypable("b"))
    d.connect("r.y -> g.u").connect("g.y -> b.u")
    with pytest.raises(SimulationError) as info:
        simulate(d, engine=engine)  # type: ignore[arg-type]
    message = str(info.value)
    assert message.startswith("block 'b' raised TypingError in advance: "), message[:200]
    assert " at tick 0 (t = 0 s); " in message


@pytest.mark.parametrize(
    ("setting", "value", "message"),
    [
        ("loop_tolerance", math.nan, "d.toml: loop_tolerance must be a finite number > 0, got nan"),
        ("loop_tolerance", -1e-9, "d.toml: loop_tolerance must be a finite number > 0, got -1e-09"),
        (
            "loop_max_iterations",
            0,
            "d.toml: loop_max_iterations must be an integer in 1 .. 2147483647, got 0",
        ),
        (
            "loop_max_iterations",
            2**63,
            "d.toml: loop_max_iterations must be an integer in 1 .. 2147483647, "
            "got 9223372036854775808",
        ),
        ("growth_limit", math.nan, "d.toml: growth_limit must be a finite number > 0, got nan"),
        ("memory_limit", -1.0, "d.toml: memory_limit must be a finite number > 0, got -1.0"),
    ],
)
def test_the_loop_and_watch_settings_of_a_diagram_object_are_validated(
    setting: str, value: object, message: str
) -> None:
    """Settings given through the API are checked as the diagram file's are: a nan
    loop_tolerance made every trial 'converge' (|r| > nan is false), so a loop was
    silently left at the previous tick's solution."""
    d = _simple()
    setattr(d.settings, setting, value)
    with pytest.raises(InputError) as info:
        simulate(d)
    assert str(info.value) == message
