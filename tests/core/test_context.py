"""A context per run: live runs of one diagram, stepped interleaved, each equal bit for bit
to the same run made alone; save/restore/fork replaying bit for bit in both engines, with
the servo FMU; refusals where a block's state cannot move between runs."""

from __future__ import annotations

import itertools
import zipfile
from pathlib import Path

import numpy as np
import pytest

from cosim.blocks import Gain, Integrator, Ramp, Sum
from cosim.config import load_diagram
from cosim.core.block import Block
from cosim.core.diagram import Diagram, Settings
from cosim.core.master import Run, simulate
from cosim.errors import DiagramError, InputError

ROOT = Path(__file__).resolve().parents[2]
SERVO = ROOT / "models" / "diagrams" / "servo_step.toml"
SERVO_FMU = ROOT / "models" / "diagrams" / "servo_step_fmu.toml"
ENGINES = ["interpreted", "compiled"]
NO_STATE = b'canGetAndSetFMUstate="false"'


def _alone(path: Path, engine: str, ticks: int, overrides: dict | None = None) -> np.ndarray:
    """The reference: the run made on its own, in a diagram of its own."""
    with load_diagram(path, overrides) as d:
        run = Run(d, engine=engine)  # type: ignore[arg-type]
        data = run.step(ticks).results().data.copy()
        run.close()
    return data


def _pid(kp: float) -> Block:
    """A PID block with another gain (built by the loader, as --set pid.kp=... would)."""
    return load_diagram(SERVO, {"pid.kp": kp})["pid"]


@pytest.mark.parametrize("engine", ENGINES)
def test_the_issue_replay_after_another_run_equals_a_fresh_run(engine: str) -> None:
    """issue 17: a = Run(d); a.step(300); b = Run(d); b.step(450); snap = a.save_state();
    a.step(300); a.restore(snap); a.step(300) gave a replay 0.23 off a fresh run (the
    snapshot took b's block states)."""
    d = load_diagram(SERVO)
    a = Run(d, engine=engine)  # type: ignore[arg-type]
    a.step(300)
    b = Run(d, engine=engine)  # type: ignore[arg-type]
    b.step(450)
    snap = a.save_state()
    a.step(300)
    first = a.results().data[:600].copy()
    a.restore(snap)
    a.step(300)
    fresh = _alone(SERVO, engine, 600)
    assert np.array_equal(first, fresh)
    assert np.array_equal(a.results().data[:600], fresh)
    assert np.array_equal(b.results().data, fresh[:450])
    assert np.ptp(fresh[:, 0]) > 0  # the servo moved: not a vacuous comparison


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("count", [2, 10])
def test_live_runs_with_their_own_gains_interleaved_equal_their_runs_alone(
    engine: str, count: int
) -> None:
    """count runs of one diagram, each with its own PID gain (a replaced block), stepped
    round robin in uneven pieces: each equals its own run made alone, bit for bit."""
    gains = [800.0 + 150.0 * i for i in range(count)]
    d = load_diagram(SERVO)
    runs = [Run(d, engine=engine, replace=[_pid(kp)]) for kp in gains]  # type: ignore[arg-type]
    pieces = itertools.cycle([37, 101, 5, 260, 1])
    while not all(r.done for r in runs):
        for r in runs:
            if not r.done:
                r.step(next(pieces))
    results = [r.results() for r in runs]
    for r in runs:
        r.close()
    for kp, res in zip(gains, results, strict=True):
        assert res.complete
        assert np.array_equal(res.data, _alone(SERVO, engine, 1001, {"pid.kp": kp}))
    # the gains differ: so do the runs (each run really is its own)
    assert not np.array_equal(results[0]["servo.theta"], results[-1]["servo.theta"])
    assert d["pid"].parameters["kp"] == 1691.24  # the diagram itself is unchanged


class Accumulate(Block):
    """A Python block with its state in an attribute: y = s, s += h u."""

    def __init__(self, name: str):
        super().__init__(name)
        self.u = self.declare_input("u", 1)
        self.y = self.declare_output("y", 1)
        self.s = 0.0

    def initialize(self, t0: float) -> None:
        self.s = 0.0

    def outputs(self, k: int, t: float) -> None:
        self.y.value[0] = self.s

    def advance(self, k: int, t: float, h: float) -> None:
        self.s += h * self.u.value[0]

    def get_state(self) -> float:
        return self.s

    def set_state(self, state: float) -> None:
        self.s = float(state)


def _ramp_into(block: Block, gain: float = 1.0) -> Diagram:
    d = Diagram(settings=Settings(t_end=1.0, dt=1.0 / 64)).add(Ramp("r"), Gain("g", k=gain), block)
    d.connect("r.y -> g.u").connect(f"g.y -> {block.name}.u")
    return d


@pytest.mark.parametrize("engine", ENGINES)
def test_a_python_blocks_attribute_state_moves_between_live_runs(engine: str) -> None:
    """Two runs of a diagram whose Python block keeps its state in an attribute, the
    second with another gain: each integrates its own ramp, s(t) = g t^2 / 2 on the grid
    (the left Riemann sum of g t: g h^2 k (k - 1) / 2, exact in binary)."""
    d = _ramp_into(Accumulate("acc"))
    one = Run(d, engine=engine)  # type: ignore[arg-type]
    three = Run(d, engine=engine, replace=[Gain("g", k=3.0)])  # type: ignore[arg-type]
    for _ in range(13):
        one.step(5)
        three.step(5)
    one.step()
    three.step()
    h = 1.0 / 64
    k = np.arange(65)
    for run, g in ((one, 1.0), (three, 3.0)):
        np.testing.assert_array_equal(run.results()["acc.y"][:, 0], g * h * h * k * (k - 1) / 2)
        run.close()


def test_a_block_without_get_state_refuses_to_return_to_a_run_that_lost_it() -> None:
    class Opaque(Accumulate):
        get_state = Block.get_state  # type: ignore[assignment]

    d = _ramp_into(Opaque("acc"))
    first = Run(d, engine="interpreted").step(10)
    second = Run(d, engine="interpreted")  # takes the block: the first loses its state
    second.step()
    assert second.results().complete
    with pytest.raises(InputError) as info:
        first.step(1)
    assert str(info.value) == (
        "block 'acc' cannot come back to this run: another run of its diagram computed "
        "with it since, and its state cannot be kept (block 'acc' (Opaque) has no "
        "get_state: a run with it cannot be checkpointed)"
    )
    first.close()
    second.close()


def test_runs_one_after_another_need_no_get_state() -> None:
    """The common case stays as it was: a run that ended gives its blocks up."""

    class Opaque(Accumulate):
        get_state = Block.get_state  # type: ignore[assignment]

    d = _ramp_into(Opaque("acc"))
    a = simulate(d, engine="interpreted")
    b = simulate(d, engine="interpreted")
    assert np.array_equal(a.data, b.data)


@pytest.mark.parametrize("engine", ENGINES)
def test_fork_branches_a_run_and_both_branches_equal_their_runs_alone(engine: str) -> None:
    """fork at tick 400 with another kp: the parent goes on as the original run; the fork
    equals a run whose PID changes gain at tick 400 -- checked against restore: the parent
    rolled back to the fork point with its PID's gain changed gives the same rows."""
    d = load_diagram(SERVO)
    parent = Run(d, engine=engine).step(400)  # type: ignore[arg-type]
    same = parent.fork()
    other = parent.fork(replace=[_pid(900.0)])
    parent.step()
    same.step(333).step()
    other.step()
    alone = _alone(SERVO, engine, 1001)
    assert np.array_equal(parent.results().data, alone)
    assert np.array_equal(same.results().data, alone)
    o = other.results()
    assert np.array_equal(o.data[:400], alone[:400])
    assert not np.array_equal(o.data[400:], alone[400:])  # the new gain acts from tick 400
    # the reference of the switched gain: a run whose kp changes at tick 400, made by
    # stepping a run of kp = 900 from the state of the kp = 1691 run at tick 400
    with load_diagram(SERVO) as d1, load_diagram(SERVO, {"pid.kp": 900.0}) as d2:
        first = Run(d1, engine=engine).step(400)  # type: ignore[arg-type]
        state = {n: d1[n].get_state() for n in ("pid", "servo")}
        x_pid = state["pid"]
        assert x_pid.size > 0
        second = Run(d2, engine=engine)  # type: ignore[arg-type]
        second.ctx.set_buffers(first.ctx.buffers())
        for n, s in state.items():
            d2[n].set_state(s)
        second.k, second.m = first.k, first.m
        second.rec[:400] = first.rec[:400]
        second.step()
        assert np.array_equal(o.data, second.results().data)
    for r in (parent, same, other, first, second):
        r.close()


def test_a_replacement_of_another_structure_is_refused_and_leaves_the_run_intact() -> None:
    """A 2-wide gain cannot feed the 1-wide block: the variant does not build, and the
    blocks it shares with the running diagram keep their widths (the variant's build had
    re-inferred them); the run goes on and equals its run alone."""
    d = _ramp_into(Accumulate("acc"))
    run = Run(d, engine="interpreted").step(3)
    with pytest.raises(DiagramError) as info:
        run.fork(replace=[Gain("g", k=[1.0, 2.0])])
    assert str(info.value) == "width mismatch: 'g.y' has width 2 but 'acc.u' has width 1"
    assert d["acc"].u.width == 1
    run.step()
    assert np.array_equal(run.results().data, simulate(_ramp_into(Accumulate("acc"))).data)
    run.close()


def test_a_snapshot_of_one_run_does_not_restore_into_its_fork() -> None:
    d = _ramp_into(Accumulate("acc"))
    run = Run(d, engine="interpreted").step(3)
    snap = run.save_state()
    child = run.fork()
    with pytest.raises(InputError, match="saved by another run"):
        child.restore(snap)
    run.close()
    child.close()


# ---------------------------------------------------------------------------- FMUs


@pytest.fixture(scope="module")
def fmu_diagram() -> Path:
    return SERVO_FMU


@pytest.mark.parametrize("engine", ENGINES)
def test_fmu_runs_interleave_restore_and_fork_bit_for_bit(engine: str, fmu_diagram: Path) -> None:
    """The servo FMU's one instance serves two live runs, a restore and a fork: its state
    moves through fmi2GetFMUstate / SetFMUstate (serialized), and every run equals the
    run made alone -- which equals the Python servo's diagram within its RK4 tolerance
    elsewhere (tests/integration/test_fmu_diagrams.py); here the identity is bitwise."""
    alone = _alone(fmu_diagram, engine, 1001)
    d = load_diagram(fmu_diagram)
    a = Run(d, engine=engine).step(300)  # type: ignore[arg-type]
    b = Run(d, engine=engine).step(450)  # type: ignore[arg-type]
    snap = a.save_state()
    a.step(300)
    fork = b.fork()
    a.restore(snap)
    while not (a.done and b.done and fork.done):
        for r in (a, b, fork):
            if not r.done:
                r.step(97)
    for r in (a, b, fork):
        assert np.array_equal(r.results().data, alone)
        r.close()
    assert np.ptp(alone[:, 0]) > 0


def test_an_fmu_that_cannot_get_its_state_refuses_with_a_clear_error(
    tmp_path: Path, fmu_diagram: Path
) -> None:
    """canGetAndSetFMUstate = false: no snapshot, no fork, and a second live run takes the
    instance from the first, which then refuses to go on (it never silently continues
    from the other run's state)."""
    d0 = load_diagram(fmu_diagram)
    built = Path(d0["servo"].file)
    d0.close()
    no_state = tmp_path / "servo_nostate.fmu"
    with zipfile.ZipFile(built) as zin, zipfile.ZipFile(no_state, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "modelDescription.xml":
                data = data.replace(b'canGetAndSetFMUstate="true"', NO_STATE)
            zout.writestr(item.filename, data)
    text = fmu_diagram.read_text().replace('fmu = "servo"', f'path = "{no_state}"')
    toml = tmp_path / "nostate.toml"
    toml.write_text(text)
    d = load_diagram(toml)
    a = Run(d, engine="interpreted").step(10)
    with pytest.raises(InputError, match="canGetAndSetFMUstate is false"):
        a.save_state()
    with pytest.raises(InputError, match="canGetAndSetFMUstate is false"):
        a.fork()
    b = Run(d, engine="interpreted").step()
    assert b.results().complete
    with pytest.raises(InputError, match="block 'servo' cannot come back to this run"):
        a.step(1)
    a.close()
    b.close()
    d.close()


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("scheme", ["gauss-seidel", "jacobi"])
def test_loops_slopes_and_jacobi_buffers_are_per_run(engine: str, scheme: str) -> None:
    """The loop solvers' guesses, the slope history and the Jacobi input buffer are the
    run's: two interleaved runs (another loop gain in the second) of a diagram with an
    algebraic loop (gauss-seidel, solved) and a linearly extrapolating integrator each
    equal their runs alone; the loop really converges to y = r / (1 + g)."""

    def diagram(g: float) -> Diagram:
        d = Diagram(settings=Settings(t_end=0.5, dt=1.0 / 256))
        d.add(Ramp("r"), Sum("e", signs="+-"), Gain("g", k=g))
        d.add(Integrator("i", extrapolation="linear"))
        for c in ("r.y -> e.u1", "g.y -> e.u2", "e.y -> g.u", "e.y -> i.u"):
            d.connect(c)
        return d

    loops = "solve" if scheme == "gauss-seidel" else "error"
    options = {"engine": engine, "scheme": scheme, "algebraic_loops": loops}
    d = diagram(0.5)
    a = Run(d, **options)  # type: ignore[arg-type]
    b = Run(d, **options, replace=[Gain("g", k=0.25)])  # type: ignore[arg-type]
    while not (a.done and b.done):
        a.step(7)
        b.step(11)
    for run, g in ((a, 0.5), (b, 0.25)):
        alone = simulate(diagram(g), **options)  # type: ignore[arg-type]
        assert np.array_equal(run.results().data, alone.data)
        if scheme == "gauss-seidel":
            r, e = alone["r.y"][:, 0], alone["e.y"][:, 0]
            # to the loop tolerance: |residual| <= 1e-12 (1 + |v|)
            np.testing.assert_allclose(e, r / (1 + g), rtol=0, atol=1e-11)
        run.close()
