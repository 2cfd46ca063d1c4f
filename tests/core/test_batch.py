"""Batched ensembles: every member of a batch equals its own single run, bit for bit."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pytest
from numba import njit
from numpy.typing import NDArray

from cosim.blocks import PID, Gain, Integrator, Ramp, Sine, Step, Sum, TransferFunction
from cosim.core.batch import simulate_batch
from cosim.core.block import KernelBlock
from cosim.core.diagram import Diagram, Settings
from cosim.core.master import simulate
from cosim.errors import ConfigError, InputError, SimulationError


def _servo(kp: float = 10.0, gain: float = 1.0, scheme: str = "gauss-seidel") -> Diagram:
    d = Diagram("servo", settings=Settings(t_end=1.0, dt=0.002, scheme=scheme))  # type: ignore[arg-type]
    d.add(
        Step("ref", time=0.1),
        Sum("err", signs="+-"),
        TransferFunction("ctl", num=[2.0, kp], den=[0.01, 1.0]),
        Gain("k", k=gain),
        TransferFunction("plant", num=[1.0], den=[0.05, 1.0, 0.0]),
        Integrator("ie", extrapolation="linear"),
    )
    for c in ("ref.y -> err.u1", "plant.y -> err.u2", "err.y -> ctl.u", "ctl.y -> k.u",
              "k.y -> plant.u", "err.y -> ie.u"):  # fmt: skip
        d.connect(c)
    return d


@pytest.mark.parametrize("scheme", ["gauss-seidel", "jacobi"])
def test_every_member_equals_its_single_run(scheme: str) -> None:
    kps = [4.0, 10.0, 25.0]
    gains = [1.0, 0.5, 2.0]
    variants = [
        {"ctl": TransferFunction("ctl", num=[2.0, kp], den=[0.01, 1.0]), "k": Gain("k", k=g)}
        for kp, g in zip(kps, gains, strict=True)
    ]
    # one scheme's members in parallel, the other's one after the other
    batch = simulate_batch(_servo(scheme=scheme), variants, parallel=scheme == "gauss-seidel")
    assert len(batch) == 3
    assert batch.complete == [True, True, True]
    for b, (kp, g) in enumerate(zip(kps, gains, strict=True)):
        single = simulate(_servo(kp, g, scheme), engine="compiled")
        member = batch[b]
        assert member.metadata["engine"] == "batch"
        assert np.array_equal(member.data, single.data)
    # the members differ (not a vacuous comparison) and the stacked view is the same data
    y = batch.signal("plant.y")
    assert y.shape == (3, len(batch.time), 1)
    assert np.all(y[:, -1, 0] > 0.85)  # all move towards the reference ...
    assert np.max(np.abs(y[0] - y[2])) > 0.05  # ... along different paths
    np.testing.assert_array_equal(y[1], batch[1]["plant.y"])


def test_an_empty_variant_is_the_template_and_serial_equals_parallel() -> None:
    variants = [{}, {"k": Gain("k", k=3.0)}]
    a = simulate_batch(_servo(), variants, parallel=True)
    b = simulate_batch(_servo(), variants, parallel=False)
    assert np.array_equal(a.signal("plant.y"), b.signal("plant.y"))
    assert np.array_equal(a[0].data, simulate(_servo(), engine="compiled").data)


def test_a_batch_compiles_nothing_its_single_run_has_not_compiled() -> None:
    """The members are computed by the single run's compiled loop: after a compiled run
    of the diagram, a batch of it, serial or parallel, starts no numba compilation (a
    batch function of its own would compile seconds of code)."""
    from numba.core import event

    simulate(_servo(), engine="compiled")  # compiles (or loads) the loop and its kernels
    variants = [{"k": Gain("k", k=g)} for g in (0.5, 2.0, 3.0)]
    with event.install_recorder("numba:compile") as recorder:
        a = simulate_batch(_servo(), variants, parallel=True)
        b = simulate_batch(_servo(), variants, parallel=False)
    compiled = [e.data["dispatcher"].py_func.__qualname__ for _, e in recorder.buffer]
    assert compiled == []
    assert np.array_equal(a.signal("plant.y"), b.signal("plant.y"))
    assert np.max(np.abs(a.signal("plant.y")[0] - a.signal("plant.y")[2])) > 0.05


def test_the_member_slices_cover_every_member_once_in_order() -> None:
    """A parallel batch computes contiguous slices of its members side by side: together
    they are every member once, in order, and their sizes differ by one at most."""
    from cosim.core.batch import _slices

    for members in range(1, 30):
        for parts in range(1, 6):
            slices = _slices(members, parts)
            assert [b for b0, b1 in slices for b in range(b0, b1)] == list(range(members))
            sizes = [b1 - b0 for b0, b1 in slices]
            assert len(slices) == min(parts, members)
            assert max(sizes) - min(sizes) <= 1


def test_a_parallel_batch_of_many_members_equals_its_serial_one_and_leaves_no_thread() -> None:
    """Seven members on every core: the same numbers as one after another, and the
    threads end with the step (so the process can still fork: the sweep pool, the drawing
    process of ``cosim run``)."""
    import threading

    from cosim.figures._process import can_fork

    variants = [{"k": Gain("k", k=0.5 + j)} for j in range(7)]
    before, forks = threading.active_count(), can_fork()
    a = simulate_batch(_servo(), variants, parallel=True)
    assert threading.active_count() == before
    assert can_fork() == forks  # numba's own thread pool (prange) would stay and forbid it
    b = simulate_batch(_servo(), variants, parallel=False)
    assert np.array_equal(a.signal("plant.y"), b.signal("plant.y"))
    assert not np.array_equal(a[0]["plant.y"], a[6]["plant.y"])  # the gains took effect


def test_a_failing_member_stops_alone() -> None:
    """Member 1's loop is unstable (a huge gain): it overflows to inf and stops with the
    message a single run gives; members 0 and 2 complete."""
    variants = [{"k": Gain("k", k=1.0)}, {"k": Gain("k", k=-1e300)}, {"k": Gain("k", k=2.0)}]
    batch = simulate_batch(_servo(), variants)
    assert batch.complete == [True, False, True]
    single = None
    try:
        simulate(_servo(gain=-1e300), engine="compiled")
    except Exception as exc:
        single = str(exc)
    assert batch.errors[1] == single
    assert not batch[1].complete
    assert batch[1].error == single
    np.testing.assert_array_equal(batch[1].data, simulate_prefix(single))


def simulate_prefix(message: str | None) -> np.ndarray:
    """The records a failed single run of member 1 keeps."""
    from cosim.errors import SimulationError

    with pytest.raises(SimulationError) as info:
        simulate(_servo(gain=-1e300), engine="compiled")
    assert str(info.value) == message
    return info.value.result.data


def test_a_member_that_changes_the_structure_is_refused() -> None:
    with pytest.raises(InputError) as info:
        simulate_batch(_servo(), [{"k": Gain("k", k=[1.0, 2.0])}])
    assert str(info.value) == ("block 'k': a member changes the width of port 'u' (1 -> 2)")
    # a strictly proper controller has no feedthrough: another schedule
    with pytest.raises(InputError) as info:
        simulate_batch(_servo(), [{"ctl": TransferFunction("ctl", num=[1.0], den=[1.0, 1.0])}])
    assert str(info.value) == "block 'ctl': a member changes port 'y'"
    # a second-order controller has another state size
    second = TransferFunction("ctl", num=[1.0, 2.0, 3.0], den=[1.0, 1.0, 1.0])
    with pytest.raises(InputError) as info:
        simulate_batch(_servo(), [{"ctl": second}])
    assert str(info.value) == "block 'ctl': a member changes the size of its state"
    with pytest.raises(InputError, match=r"^a batch member replaces unknown block 'nope'$"):
        simulate_batch(_servo(), [{"nope": Gain("nope")}])


def test_loops_and_slopes_batch_too() -> None:
    def loop(g: float) -> Diagram:
        d = Diagram(settings=Settings(t_end=0.5, dt=0.01, algebraic_loops="solve",
                                      extrapolation="linear"))  # fmt: skip
        d.add(Sine("r"), Sum("s", signs="+-"), Gain("g", k=g), Integrator("i"))
        d.connect("r.y -> s.u1").connect("s.y -> g.u").connect("g.y -> s.u2")
        d.connect("s.y -> i.u")
        return d

    gains = [0.5, 2.0]
    batch = simulate_batch(loop(0.5), [{"g": Gain("g", k=g)} for g in gains], parallel=False)
    for b, g in enumerate(gains):
        single = simulate(loop(g), engine="compiled")
        assert np.array_equal(batch[b].data, single.data)
        # y = r / (1 + g): the loop is solved in every member
        np.testing.assert_allclose(
            batch[b]["s.y"][:, 0], batch[b]["r.y"][:, 0] / (1 + g), rtol=1e-12, atol=1e-15
        )


def test_a_batch_needs_kernel_blocks() -> None:
    from cosim.core.block import Block

    class Py(Block):
        def __init__(self, name: str):
            super().__init__(name)
            self.declare_output("y", 1)

    d = Diagram(settings=Settings(t_end=0.1, dt=0.01)).add(Ramp("r"), Py("p"))
    with pytest.raises(InputError, match=r"^a batch runs kernel blocks only; .*: p$"):
        simulate_batch(d, [{}])


class _FailP(NamedTuple):
    t_fail: float
    code: int
    status: NDArray[np.int64]


@njit(cache=True)
def _fail_out(t, P, x, u, y, dy):  # type: ignore[no-untyped-def]
    y.y[0] = x[0]


@njit(cache=True)
def _fail_adv(t, h, P, x, u, du):  # type: ignore[no-untyped-def]
    if t >= P.t_fail:
        P.status[0] = P.code
        return
    x[0] += h


class Failing(KernelBlock):
    """y = x, x' = 1; from t >= t_fail its advance kernel reports failure ``code``."""

    output_kernel = _fail_out
    advance_kernel = _fail_adv
    reports_failures = True

    def __init__(self, name: str, *, t_fail: float, code: int):
        super().__init__(name)
        self.t_fail, self.code = t_fail, code
        self.declare_output("y", 1)

    def kernel_params(self, h: float) -> _FailP:
        return _FailP(self.t_fail, self.code, np.zeros(1, dtype=np.int64))

    def initial_state(self) -> NDArray[np.float64]:
        return np.zeros(1)

    def failure_message(self) -> str:
        return f"code {int(self._P.status[0])}"


def test_a_member_whose_kernel_reports_a_failure_is_named_as_a_single_run_names_it() -> None:
    """A batchable block that reports failures through P.status: each failed member's
    error is the single run's (block, phase, its own code, tick), not a signal value."""
    members = [(0.25, 7), (0.5, 9), (2.0, 3)]  # the last never fails within t_end = 1
    variants = [{"f": Failing("f", t_fail=t, code=c)} for t, c in members]
    batch = simulate_batch(Diagram().add(Failing("f", t_fail=9.0, code=1)), variants, 1.0, 0.125)
    assert batch.errors == [
        "block 'f' failed in advance: code 7 at tick 2 (t = 0.25 s); 3 samples kept",
        "block 'f' failed in advance: code 9 at tick 4 (t = 0.5 s); 5 samples kept",
        None,
    ]
    for b, (t, c) in enumerate(members[:2]):
        with pytest.raises(SimulationError) as info:
            simulate(Diagram().add(Failing("f", t_fail=t, code=c)), 1.0, 0.125, engine="compiled")
        assert batch.errors[b] == str(info.value)


def test_a_member_that_changes_a_blocks_extrapolation_is_refused() -> None:
    """The slopes a batch fills are the template's: a member whose integrator holds its
    input where the template's extrapolates it ran with the template's slopes, t²/2
    instead of its own left Riemann sum; it is refused (the sweep then runs it alone)."""

    def diagram(extrapolation: str) -> Diagram:
        d = Diagram(settings=Settings(t_end=1.0, dt=0.25))
        d.add(Ramp("r"), Integrator("i", extrapolation=extrapolation))
        d.connect("r.y -> i.u")
        return d

    with pytest.raises(InputError) as info:
        simulate_batch(diagram("linear"), [{}, {"i": Integrator("i", extrapolation="hold")}])
    assert str(info.value) == "block 'i': a member changes its extrapolation ('linear' -> 'hold')"
    # the same extrapolation, said differently (the run's default), is the same member
    same = simulate_batch(diagram("linear"), [{"i": Integrator("i")}], extrapolation="linear")
    t = same.time
    np.testing.assert_allclose(same[0]["i.y"][:, 0], t**2 / 2, rtol=0, atol=1e-15)


def _pid_loop(tf: float) -> Diagram:
    d = Diagram(settings=Settings(t_end=0.5, dt=0.01))
    d.add(
        Step("r"),
        PID("c", kp=2.0, kd=0.1, tf=tf, derivative="forward"),
        TransferFunction("p", num=[1.0], den=[1.0, 1.0]),
    )
    d.connect("r.y -> c.ref").connect("p.y -> c.meas").connect("c.u -> p.u")
    return d


def test_a_member_that_its_single_run_would_refuse_is_refused() -> None:
    """A member's blocks pass the run's checks (check_run) as a single run's do: a PID
    whose forward-Euler filter is unstable at dt is refused by its single run, and a
    batch ran it (its output reached 1e51, reported as a complete member)."""
    unstable = PID("c", kp=2.0, kd=0.1, tf=0.001, derivative="forward")
    with pytest.raises(ConfigError) as single:
        simulate(_pid_loop(0.001), engine="compiled")
    with pytest.raises(InputError) as info:
        simulate_batch(_pid_loop(0.1), [{}, {"c": unstable}])
    assert str(info.value) == f"block 'c': a member cannot run: {single.value}"


class _LevelP(NamedTuple):
    level: float


@njit(cache=True)
def _level_out(t, P, x, u, y, dy):  # type: ignore[no-untyped-def]
    y.y[0] = P.level


class Level(KernelBlock):
    """y = level; its run check warns when the level is above 1."""

    output_kernel = _level_out

    def __init__(self, name: str, *, level: float):
        super().__init__(name)
        self.level = level
        self.declare_output("y", 1)

    def kernel_params(self, h: float) -> _LevelP:
        return _LevelP(self.level)

    def check_run(self, dt: float) -> list[str]:
        return [f"block '{self.name}': level {self.level} is above 1"] if self.level > 1 else []


def test_each_member_carries_the_warnings_of_its_own_blocks() -> None:
    """A member's Results warn as its single run's do (they carried the template's)."""
    d = Diagram(settings=Settings(t_end=0.5, dt=0.25)).add(Level("a", level=0.5))
    batch = simulate_batch(d, [{}, {"a": Level("a", level=3.0)}])
    single = simulate(Diagram().add(Level("a", level=3.0)), 0.5, 0.25, engine="compiled")
    assert batch[0].metadata["warnings"] == []
    assert batch[1].metadata["warnings"] == ["block 'a': level 3.0 is above 1"]
    assert batch[1].metadata["warnings"] == single.metadata["warnings"]
