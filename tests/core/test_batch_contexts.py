"""Batches as B contexts (issue 17): every member of a :class:`Batch` is a context of its
own -- stepped in chunks, taken out as a Run and continued alone, saved and restored with
the batch, or forked from a run's present -- and each equals, bit for bit, the same run
made on its own (the reference: the single-run engines, through another code path)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import pytest
from numba import njit

from cosim.blocks import Gain, Integrator, Ramp, Sine, Sum
from cosim.config import load_diagram
from cosim.core.batch import Batch, simulate_batch
from cosim.core.block import Block, KernelBlock
from cosim.core.context import Context
from cosim.core.diagram import Diagram, Settings
from cosim.core.master import Run, simulate
from cosim.errors import InputError, SimulationError
from tests.core.test_batch import _servo
from tests.core.test_context import Accumulate

ROOT = Path(__file__).resolve().parents[2]
SERVO = ROOT / "models" / "diagrams" / "servo_step.toml"
ARM = ROOT / "models" / "diagrams" / "arm_quintic.toml"
SERVO_FMU = ROOT / "models" / "diagrams" / "servo_step_fmu.toml"
KP = 1691.24  # servo_step's designed gain
#: ten PID gains around the design, 0.55 .. 1.45 of it
GAINS = [KP * (0.55 + 0.1 * i) for i in range(10)]


def _pid(kp: float) -> Block:
    """servo_step's PID with another gain (built by the loader, as --set pid.kp=...)."""
    return load_diagram(SERVO, {"pid.kp": kp})["pid"]


def _alone(path: Path, overrides: dict, ticks: int | None = None, **kw: object) -> np.ndarray:
    """The reference: the run made on its own, in a diagram of its own."""
    with load_diagram(path, overrides) as d:
        run = Run(d, engine="compiled", **kw)  # type: ignore[arg-type]
        data = run.step(ticks).results().data.copy()
        run.close()
    return data


@pytest.fixture(scope="module")
def servo_alone() -> dict[float, np.ndarray]:
    """Every gain's servo_step run made alone, start to end."""
    return {kp: _alone(SERVO, {"pid.kp": kp}) for kp in GAINS}


def test_ten_gains_each_member_equals_its_run_alone_stepped_in_uneven_chunks(
    servo_alone: dict[float, np.ndarray],
) -> None:
    """servo_step with ten PID gains, stepped 137, 1, 400, 63 ticks, to t = 0.8 s, then to
    the end: each member equals its run alone bit for bit, and the batch equals the same
    batch run in one go."""
    with Batch(load_diagram(SERVO), [{"pid": _pid(kp)} for kp in GAINS]) as batch:
        assert len(batch) == 10
        for ticks in (137, 1, 400, 63):
            batch.step(ticks)
        assert batch.k == 601
        assert all(c.k == 601 for c in batch.contexts)
        partial = batch.results()
        assert partial.complete == [False] * 10
        assert partial.errors == [None] * 10
        assert partial[4].error.startswith("the run is at tick 601 of 1000")
        np.testing.assert_array_equal(partial[4].data, servo_alone[GAINS[4]][:601])
        batch.run_until(0.8)
        assert batch.k == 800
        assert batch.t == pytest.approx(0.8, abs=1e-12)
        batch.step()
        assert batch.done
        chunked = batch.results()
    one_go = simulate_batch(load_diagram(SERVO), [{"pid": _pid(kp)} for kp in GAINS])
    assert chunked.complete == [True] * 10
    for b, kp in enumerate(GAINS):
        assert np.array_equal(chunked[b].data, servo_alone[kp]), f"member {b}"
        assert np.array_equal(one_go[b].data, servo_alone[kp]), f"member {b} in one go"
    # the results taken part of the way are a view of that moment
    assert partial[4].data.shape[0] == 601
    # the gains differ, so do the members: not a vacuous comparison
    theta = chunked.signal("servo.theta")
    assert np.all(np.abs(theta[:, -1, 0] - 0.1) < 2e-3)  # every member reaches the step
    assert np.max(np.abs(theta[0] - theta[-1])) > 1e-3  # along its own path


def test_every_member_is_a_context_of_views_of_the_stacked_arrays() -> None:
    with Batch(load_diagram(SERVO), [{"pid": _pid(kp)} for kp in GAINS[:3]]) as batch:
        batch.step(50)
        pid = batch.template.diagram["pid"]
        for b, ctx in enumerate(batch.contexts):
            assert isinstance(ctx, Context)
            assert np.shares_memory(ctx.sig, batch.stack.sig[b : b + 1])
            assert np.shares_memory(ctx.rec, batch.stack.rec[b : b + 1])
            assert np.shares_memory(ctx.kernel[pid].x, batch.X[batch.blocks.index(pid)][b])
            assert (ctx.k, ctx.m) == (50, 50)
        # each member's P is its own gain's (a different number in each context)
        kps = [float(np.ravel(c.kernel[pid].P.kp)[0]) for c in batch.contexts]
        assert kps == pytest.approx(GAINS[:3], rel=1e-12)


def test_a_member_taken_out_as_a_run_continues_as_its_run_alone(
    servo_alone: dict[float, np.ndarray],
) -> None:
    """member(b) at t = 0.4 s is a Run of its own: continued alone it equals the single
    run continued; it saves, restores and forks like any run; the batch is not changed."""
    with Batch(load_diagram(SERVO), [{"pid": _pid(kp)} for kp in GAINS[:4]]) as batch:
        batch.run_until(0.4)
        run = batch.member(2, engine="compiled")
        assert run.k == 400
        assert run.replaced == ["pid"]
        snap = run.save_state()
        fork = run.fork()
        run.step()
        first = run.results().data.copy()
        run.restore(snap)
        run.step()
        fork.step()
        batch.step()
        res = batch.results()
        interpreted = batch.member(1, engine="interpreted")
    assert run.results().complete
    np.testing.assert_array_equal(first, servo_alone[GAINS[2]])
    np.testing.assert_array_equal(run.results().data, servo_alone[GAINS[2]])
    np.testing.assert_array_equal(fork.results().data, servo_alone[GAINS[2]])
    for b in range(4):
        np.testing.assert_array_equal(res[b].data, servo_alone[GAINS[b]])
    # a member at its end is a done run: its results are the whole run
    assert interpreted.done
    np.testing.assert_array_equal(interpreted.results().data, servo_alone[GAINS[1]])
    for r in (run, fork, interpreted):
        r.close()


def test_a_batch_from_a_run_at_a_checkpoint_equals_single_forks_of_the_run() -> None:
    """From a run at t = 0.3 s, a batch of four gains: each member equals the run forked
    alone with that gain and stepped to the end, bit for bit (the records before the fork
    are the run's); the run itself is not changed and continues as its run alone."""
    gains = GAINS[::3]
    parent = Run(load_diagram(SERVO), engine="compiled").step(300)
    assert parent.t == pytest.approx(0.3, abs=1e-12)
    batch = Batch.from_run(parent, [{"pid": _pid(kp)} for kp in gains] + [{}])
    assert batch.k == 300
    assert batch.start == 300
    batch.step()
    res = batch.results()
    batch.close()
    forks = []
    for kp in gains:
        fork = parent.fork(replace={"pid": _pid(kp)}).step()
        forks.append(fork.results().data.copy())
        fork.close()
    parent.step()
    whole = parent.results().data.copy()
    parent.close()
    for b, data in enumerate(forks):
        assert res[b].complete
        assert np.array_equal(res[b].data, data), f"member {b}"
        np.testing.assert_array_equal(res[b].data[:300], whole[:300])
        assert res[b].metadata["batch"]["forked_at_tick"] == 300
    # the member without a variant is the run continued; the run equals its run alone
    np.testing.assert_array_equal(res[len(gains)].data, whole)
    np.testing.assert_array_equal(whole, _alone(SERVO, {}))
    # the gains took effect after the fork: the members part there
    theta = res.signal("servo.theta")
    assert np.max(np.abs(theta[0, 300:] - theta[-1, 300:])) > 1e-4


def _loop(g: float) -> Diagram:
    """An algebraic loop solved every tick (y = r / (1 + g)) and an extrapolating
    integrator: a fork must carry the solver's last solution and the slopes' memory."""
    d = Diagram(
        settings=Settings(t_end=0.5, dt=0.01, algebraic_loops="solve", extrapolation="linear")
    )
    d.add(Sine("r"), Sum("s", signs="+-"), Gain("g", k=g), Integrator("i"))
    d.connect("r.y -> s.u1").connect("s.y -> g.u").connect("g.y -> s.u2").connect("s.y -> i.u")
    return d


def _jacobi(gain: float) -> Diagram:
    """A servo loop under the Jacobi scheme (the inputs have a buffer of their own)."""
    return _servo(gain=gain, scheme="jacobi")


@pytest.mark.parametrize(
    ("make", "block", "values", "at"),
    [(_loop, "g", [0.5, 2.0, 4.0], 20), (_jacobi, "k", [0.5, 1.0, 2.0], 90)],
    ids=["loop-and-slopes", "jacobi"],
)
def test_a_batch_from_a_run_carries_the_solver_slopes_and_jacobi_inputs(
    make: Callable[[float], Diagram], block: str, values: list[float], at: int
) -> None:
    """From a run part of the way, each member equals the run forked alone with the
    member's block: the loop solver's warm start, the slopes' previous inputs and the
    Jacobi inputs' own buffer came along."""
    parent = Run(make(values[0]), engine="interpreted").step(at)
    variants = [{block: make(v)[block]} for v in values]
    with Batch.from_run(parent, variants, parallel=False) as batch:
        res = batch.step().results()
    for b, v in enumerate(values):
        fork = parent.fork(replace={block: make(v)[block]}).step()
        assert np.array_equal(res[b].data, fork.results().data), f"member {b}"
        fork.close()
    parent.close()
    assert res.complete == [True] * len(values)
    if make is _loop:  # the loop is solved in every member after the fork: y = r / (1 + g)
        for b, g in enumerate(values):
            np.testing.assert_allclose(
                res[b]["s.y"][at:, 0], res[b]["r.y"][at:, 0] / (1 + g), rtol=1e-12, atol=1e-15
            )
    # the members share the run's records up to the fork, and part after it
    np.testing.assert_array_equal(res[0].data[:at], res[len(values) - 1].data[:at])
    assert not np.array_equal(res[0].data[at:], res[len(values) - 1].data[at:])


def test_save_and_restore_of_a_batch_replays_bit_for_bit_a_failed_member_included(
    servo_alone: dict[float, np.ndarray],
) -> None:
    """A batch saved at tick 250, stepped to its end, restored and stepped again replays
    every member bit for bit; a member that failed after the checkpoint (a huge gain and
    its reference step at 0.3 s: its output overflows) runs again from it and fails again
    at the same tick, alone."""
    late = load_diagram(SERVO, {"ref.time": 0.3})["ref"]
    variants = [{"pid": _pid(GAINS[0])}, {"pid": _pid(1e300), "ref": late}, {"pid": _pid(GAINS[9])}]
    with Batch(load_diagram(SERVO), variants) as batch:
        batch.step(250)
        assert batch.results().errors == [None, None, None]
        snap = batch.save_state()
        batch.step()
        first = batch.results()
        assert first.complete == [True, False, True]
        data = [first[b].data.copy() for b in range(3)]
        with pytest.raises(InputError, match=r"^member 1 stopped at a failure"):
            batch.member(1)
        batch.restore(snap)
        assert batch.k == 250
        assert [c.k for c in batch.contexts] == [250, 250, 250]
        assert batch.results().errors == [None, None, None]
        batch.step()
        again = batch.results()
    assert again.errors == first.errors
    assert "at tick 30" in str(first.errors[1])  # it failed after the checkpoint
    with pytest.raises(SimulationError) as single:  # ... with its single run's words
        simulate(load_diagram(SERVO, {"pid.kp": 1e300, "ref.time": 0.3}), engine="compiled")
    assert first.errors[1] == str(single.value)
    np.testing.assert_array_equal(data[1], single.value.result.data)
    for b in range(3):
        assert np.array_equal(again[b].data, data[b]), f"member {b}"
        # the results taken before the restore still show their own records
        np.testing.assert_array_equal(first[b].data, data[b])
    np.testing.assert_array_equal(data[0], servo_alone[GAINS[0]])
    np.testing.assert_array_equal(data[2], servo_alone[GAINS[9]])
    with Batch(load_diagram(SERVO), [{}]) as other, pytest.raises(InputError, match="another"):
        other.restore(snap)


def test_a_member_whose_loop_does_not_converge_says_what_its_single_run_says() -> None:
    """y = r - g y has no solution for g = -1 (r != 0): that member stops at tick 1 with
    the words of its single run's SimulationError (the residual and the iterations), the
    other runs on to its end."""
    with pytest.raises(SimulationError) as single:
        simulate(_loop(-1.0), engine="compiled")
    res = simulate_batch(_loop(0.5), [{}, {"g": Gain("g", k=-1.0)}], parallel=False)
    assert res.errors == [None, str(single.value)]
    assert "did not converge: residual" in str(single.value)
    assert res.complete == [True, False]
    np.testing.assert_array_equal(res[1].data, single.value.result.data)


def test_arm_quintic_members_with_payloads_equal_their_runs_alone() -> None:
    """arm_quintic with three payloads (0, 3, 5 kg), 0.25 s: each member equals its run
    alone bit for bit, also taken out at 0.125 s and continued alone; the payload moves
    the joint torques."""
    payloads = [0.0, 3.0, 5.0]
    arms = [load_diagram(ARM, {"arm.payload_mass": m})["arm"] for m in payloads]
    alone = [_alone(ARM, {"arm.payload_mass": m}, t_end=0.25) for m in payloads]
    batch = Batch(load_diagram(ARM), [{"arm": a} for a in arms], t_end=0.25, parallel=False)
    with batch:
        batch.run_until(0.125)
        run = batch.member(2)
        batch.step()
        res = batch.results()
        run.step()
    for b in range(3):
        assert np.array_equal(res[b].data, alone[b]), f"payload {payloads[b]}"
    np.testing.assert_array_equal(run.results().data, alone[2])
    run.close()
    tau = res.signal("servo.tau")
    assert np.max(np.abs(tau[0, :, 1] - tau[2, :, 1])) > 1.0  # N m: the payload is carried


def test_a_bad_variant_is_refused_naming_the_block() -> None:
    """Batch.from_run takes the variants of simulate_batch: same types and widths."""
    parent = Run(load_diagram(SERVO), engine="interpreted").step(10)
    with pytest.raises(InputError) as info:
        Batch.from_run(parent, [{}, {"pid": Gain("pid", k=2.0)}])
    assert str(info.value) == (
        "block 'pid': a member replaces PID by Gain; a batch varies parameters, not types"
    )
    with pytest.raises(InputError, match=r"^a batch member replaces unknown block 'nope'$"):
        Batch.from_run(parent, [{"nope": Gain("nope")}])
    with pytest.raises(InputError, match=r"^block 'pid': a member changes the width of port"):
        Batch.from_run(parent, [{"pid": load_diagram(SERVO, {"pid.kp": [1.0, 2.0]})["pid"]}])
    with pytest.raises(InputError, match=r"^a batch needs at least one member$"):
        Batch.from_run(parent, [])
    # the run is not changed by the refusals
    parent.step()
    np.testing.assert_array_equal(parent.results().data, _alone(SERVO, {}))
    parent.close()
    with pytest.raises(InputError, match="cannot be forked"):
        Batch.from_run(parent, [{}])


def test_a_run_with_a_python_block_refuses_a_batch_and_says_the_way_out() -> None:
    d = Diagram(settings=Settings(t_end=1.0, dt=1.0 / 64)).add(Ramp("r"), Accumulate("acc"))
    d.connect("r.y -> acc.u")
    run = Run(d, engine="interpreted").step(8)
    with pytest.raises(InputError) as info:
        Batch.from_run(run, [{}, {}])
    assert str(info.value) == (
        "a batch runs kernel blocks only; these blocks are Python: acc; fork the run once "
        "per member instead (run.fork(replace=...))"
    )
    run.close()


def test_a_run_with_an_fmu_refuses_a_batch_and_says_the_way_out() -> None:
    """An FMU's state is its instance's, not P and x: the batch refuses it (the sweep runs
    such diagrams run by run); one fork per member is the way."""
    with load_diagram(SERVO_FMU) as d:
        run = Run(d, engine="interpreted").step(8)
        with pytest.raises(InputError) as info:
            Batch.from_run(run, [{}, {}])
        assert str(info.value) == (
            "a batch stacks the blocks' parameters and states; these blocks keep their "
            "state outside them (an FMU instance): servo; fork the run once per member "
            "instead (run.fork(replace=...))"
        )
        fork = run.fork(replace={"pid": load_diagram(SERVO_FMU, {"pid.kp": 900.0})["pid"]})
        assert fork.k == 8
        fork.close()
        run.close()


class _LabelP(NamedTuple):
    label: str
    k: float


@njit(cache=True)
def _label_out(t, P, x, u, y, dy):  # type: ignore[no-untyped-def]
    y.y[0] = P.k * u.u[0]


class _Labelled(KernelBlock):
    """``y = k u``, its parameters carrying a text (numba takes it; a batch cannot stack
    it)."""

    output_kernel = _label_out

    def __init__(self, name: str):
        super().__init__(name)
        self.declare_input("u", 1)
        self.declare_output("y", 1, feedthrough=True)

    def kernel_params(self, h: float) -> Any:
        return _LabelP("gain", 2.0)


def test_a_parameter_a_batch_cannot_stack_is_refused_naming_the_block() -> None:
    d = Diagram(settings=Settings(t_end=0.1, dt=0.01)).add(Ramp("r"), _Labelled("lab"))
    d.connect("r.y -> lab.u")
    with pytest.raises(InputError) as info:
        Batch(d, [{}, {}])
    assert str(info.value) == "block 'lab': cannot batch a parameter of type str"
