"""Model Exchange FMUs under the FMU block (cosim.blocks._fmu_me), FMI 2.0 and 3.0, in both
engines, against independent references: the closed forms of RK4 and forward Euler on
Dahlquist's equation and on the lag, a tight-tolerance scipy solve_ivp of Van der Pol,
the closed-form bounce times of the bouncing ball, the stair's time events; the two
engines bit for bit equal. The FMUs are ours (fmus/dahlquist, vanderpol, bouncing_ball,
stair, me_only), models equivalent to the Modelica Reference FMUs, built at test time."""

from __future__ import annotations

import math
import zipfile
from pathlib import Path

import numpy as np
import pytest

from cosim.blocks import Constant
from cosim.blocks.fmu import FMU
from cosim.cli import main as cli
from cosim.core.diagram import Diagram
from cosim.core.master import simulate
from cosim.errors import ConfigError

ENGINES = ("interpreted", "compiled")
BUILDS = ("", "_fmi3")  # the FMI 2.0 and the FMI 3.0 build of each model


def _run(path: Path, t_end: float, dt: float, engine: str, **keys: object) -> object:
    d = Diagram("me").add(FMU("f", path=str(path), **keys))  # type: ignore[arg-type]
    with d:
        return simulate(d, t_end, dt, engine=engine)  # type: ignore[arg-type]


def _both_engines(path: Path, t_end: float, dt: float, **keys: object) -> object:
    """The interpreted run, after checking that the compiled one equals it bit for bit."""
    a = _run(path, t_end, dt, "interpreted", **keys)
    b = _run(path, t_end, dt, "compiled", **keys)
    assert b.metadata["engine"] == "compiled"  # type: ignore[attr-defined]
    np.testing.assert_array_equal(a.data, b.data)  # type: ignore[attr-defined]
    return a


def _rk4_factor(z: float) -> float:
    """RK4's step on x' = lambda x: x_{k+1} = R(lambda h) x_k."""
    return 1.0 + z + z * z / 2.0 + z**3 / 6.0 + z**4 / 24.0


# ---------------------------------------------------------------------------- Dahlquist


@pytest.mark.parametrize("build", BUILDS)
def test_dahlquist_follows_the_closed_forms_of_rk4_and_euler(
    fmus: dict[str, Path], build: str
) -> None:
    """x' = -x: n RK4 sub-steps of hs give x = R(-hs)^n exactly (to round-off), within
    RK4's global error bound n hs^5 / 120 of exp(-t) (|R| <= 1, local error <= hs^5/120);
    Euler gives (1 - hs)^n."""
    path = fmus[f"dahlquist{build}"]
    dt, substeps = 2.0**-4, 4
    hs = dt / substeps
    r = _both_engines(path, 2.0, dt, interface="me", substeps=substeps)
    t, x = r.time, r["f.x"][:, 0]  # type: ignore[attr-defined]
    n = np.arange(len(t)) * substeps
    np.testing.assert_allclose(x, _rk4_factor(-hs) ** n, rtol=1e-13, atol=0)
    error = np.abs(x - np.exp(-t))
    assert np.all(error <= n * hs**5 / 120 + 1e-16)
    assert error.max() > 1e-12  # RK4, not the closed form of the Co-Simulation step
    euler = _both_engines(path, 2.0, dt, interface="me", substeps=substeps, solver="euler")
    np.testing.assert_allclose(euler["f.x"][:, 0], (1.0 - hs) ** n, rtol=1e-13, atol=0)  # type: ignore[index]


@pytest.mark.parametrize("build", BUILDS)
def test_a_cs_and_me_fmu_runs_co_simulation_unless_told_me(
    fmus: dict[str, Path], build: str
) -> None:
    """dahlquist has both interfaces: by default its Co-Simulation step (the exact
    exponential over each step), with interface = "me" the block's RK4."""
    path = fmus[f"dahlquist{build}"]
    cs = _run(path, 1.0, 0.125, "interpreted")
    me = _run(path, 1.0, 0.125, "interpreted", interface="me", substeps=1)
    t = cs.time  # type: ignore[attr-defined]
    np.testing.assert_allclose(cs["f.x"][:, 0], np.exp(-t), rtol=1e-14)  # type: ignore[index]
    k = np.arange(len(t))
    np.testing.assert_allclose(me["f.x"][:, 0], _rk4_factor(-0.125) ** k, rtol=1e-14)  # type: ignore[index]


@pytest.mark.parametrize("engine", ENGINES)
def test_the_inputs_are_held_over_the_step(fmus: dict[str, Path], engine: str) -> None:
    """me_only: x' = (u - x) / T with u = 1 from a Constant, x(0) = 0: RK4 gives
    x = 1 - R(-hs / T)^n."""
    d = Diagram("lag").add(Constant("c", value=1.0), FMU("f", path=str(fmus["me_only"])))
    d.connect("c.y -> f.u")
    with d:
        r = simulate(d, 2.0, 0.0625, engine=engine)  # type: ignore[arg-type]
    n = np.arange(len(r.time)) * 10  # default: 10 RK4 sub-steps
    expected = 1.0 - _rk4_factor(-0.00625 / 0.5) ** n
    np.testing.assert_allclose(r["f.x"][:, 0], expected, rtol=1e-13, atol=1e-15)


# ---------------------------------------------------------------------------- Van der Pol


@pytest.mark.parametrize("build", BUILDS)
def test_van_der_pol_converges_to_scipy_at_fourth_order(fmus: dict[str, Path], build: str) -> None:
    """Against DOP853 at rtol = atol = 1e-13 over 10 s: halving the RK4 sub-step divides
    the error by about 2^4 = 16 (between 12 and 20), and at 8 sub-steps of 2^-9 s the
    error is below 2e-10."""
    from scipy.integrate import solve_ivp

    path = fmus[f"vanderpol{build}"]
    dt, t_end = 2.0**-6, 10.0
    t = np.arange(round(t_end / dt) + 1) * dt

    def vdp(_t: float, x: np.ndarray) -> list[float]:
        return [x[1], (1.0 - x[0] ** 2) * x[1] - x[0]]

    ref = solve_ivp(vdp, (0.0, t_end), [2.0, 0.0], "DOP853", t_eval=t, rtol=1e-13, atol=1e-13)
    errors = []
    for substeps in (2, 4, 8):
        r = (
            _both_engines(path, t_end, dt, substeps=substeps)
            if substeps == 8
            else _run(path, t_end, dt, "interpreted", substeps=substeps)
        )
        x = np.column_stack([r["f.x0"][:, 0], r["f.x1"][:, 0]])  # type: ignore[index]
        errors.append(np.abs(x - ref.y.T).max())
    assert 12.0 < errors[0] / errors[1] < 20.0
    assert 12.0 < errors[1] / errors[2] < 20.0
    assert errors[2] < 2e-10


# ---------------------------------------------------------------------------- bouncing ball


@pytest.mark.parametrize("build", BUILDS)
def test_the_bounce_times_equal_the_closed_form(fmus: dict[str, Path], build: str) -> None:
    """h0 = 1, g = 9.81, e = 0.7: bounce n + 1 comes 2 e^n v1 / g after bounce n (v1 =
    g t1, t1 = sqrt(2 h0 / g)). Between bounces the flight is a parabola (which RK4
    integrates exactly), so every sample (t_k, h_k, v_k) of a flight gives the time of
    the bounce that started it: t_k + s with h_k + v_k s - g s^2 / 2 = 0, s < 0. Those
    times equal the closed form to 1e-9 s, and the ball never goes below the floor."""
    g, e = 9.81, 0.7
    t1 = math.sqrt(2.0 / g)
    bounces = [t1]
    for n in range(1, 7):
        bounces.append(bounces[-1] + 2.0 * e**n * g * t1 / g)
    dt = 2.0**-8
    r = _both_engines(fmus[f"bouncing_ball{build}"], math.floor(bounces[-1] / dt) * dt, dt)
    t, h, v = r.time, r["f.h"][:, 0], r["f.v"][:, 0]  # type: ignore[attr-defined]
    assert h.min() >= -1e-12
    for n in range(len(bounces) - 1):
        inside = (t > bounces[n] + 1e-6) & (t < bounces[n + 1] - 1e-6)
        assert inside.sum() >= 2
        s = (v[inside] - np.sqrt(v[inside] ** 2 + 2.0 * g * h[inside])) / g
        np.testing.assert_allclose(t[inside] + s, bounces[n], rtol=0, atol=1e-9)


# ---------------------------------------------------------------------------- stair


@pytest.mark.parametrize("build", BUILDS)
@pytest.mark.parametrize("dt", [0.1, 0.3, 2.0**-3])
def test_the_stairs_time_events_are_exact(fmus: dict[str, Path], build: str, dt: float) -> None:
    """counter = floor(t) + 1 at every tick, also at the ticks t = 1, 2, ... themselves
    (the event handled at its own time, at the end of the step that reaches it) and on
    grids (0.1, 0.3) whose ticks are not the events' binary values."""
    r = _both_engines(fmus[f"stair{build}"], 6.0, dt)
    t, counter = r.time, r["f.counter"][:, 0]  # type: ignore[attr-defined]
    np.testing.assert_array_equal(counter, np.floor(np.round(t, 9)) + 1)


@pytest.mark.parametrize("engine", ENGINES)
def test_a_termination_request_in_an_event_ends_the_run_normally(
    fmus: dict[str, Path], engine: str
) -> None:
    """stop = 4: the event update at t = 3 asks to terminate; the run ends there with
    the samples before it, complete, naming the FMU."""
    r = _run(fmus["stair_fmi3"], 6.0, 0.25, engine, parameters={"stop": 4})
    assert r.complete  # type: ignore[attr-defined]
    assert r.time[-1] == 2.75  # type: ignore[attr-defined]
    np.testing.assert_array_equal(r["f.counter"][-4:, 0], [3, 3, 3, 3])  # type: ignore[index]
    assert r.metadata["stopped"]["reason"] == (  # type: ignore[attr-defined]
        "fmi3UpdateDiscreteStates asked to terminate the simulation at t = 3 s"
    )


# ---------------------------------------------------------------------------- keys, refusals


def test_the_integrator_keys_are_checked(fmus: dict[str, Path]) -> None:
    cases = [
        ({"path": fmus["servo"], "interface": "me"}, "f.interface", "servo.fmu has no Model "
         "Exchange interface"),
        ({"path": fmus["me_only"], "interface": "cs"}, "f.interface", "me_only.fmu has no "
         "Co-Simulation interface"),
        ({"path": fmus["dahlquist"], "interface": "ME"}, "f.interface", "must be 'cs' "
         "(Co-Simulation) or 'me' (Model Exchange), got 'ME'"),
        ({"path": fmus["dahlquist"], "substeps": 4}, "f.substeps", "applies to Model Exchange "
         "(interface = 'me'); this block runs the FMU's Co-Simulation interface"),
        ({"path": fmus["me_only"], "solver": "rk45"}, "f.solver", "must be one of 'rk4', "
         "'euler', got 'rk45'"),
        ({"path": fmus["me_only"], "substeps": 0}, "f.substeps", "must be an integer >= 1, "
         "got 0"),
        ({"path": fmus["me_only"], "event_tolerance": -1.0}, "f.event_tolerance", "must be a "
         "number > 0 [s], got -1.0"),
    ]  # fmt: skip
    for keys, key, reason in cases:
        keys = {k: str(v) if isinstance(v, Path) else v for k, v in keys.items()}
        with pytest.raises(ConfigError) as err:
            FMU("f", **keys)  # type: ignore[arg-type]
        assert (err.value.key, err.value.reason) == (key, reason)


_CLOCKS = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="clocks" instantiationToken="{clocks-se}"
  description="Clocked partitions (Scheduled Execution only)" generationTool="cosim tests">
  <ScheduledExecution modelIdentifier="clocks"/>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>
    <Clock name="in_clock1" valueReference="1001" causality="input" intervalVariability="constant"
      intervalDecimal="1"/>
    <Clock name="in_clock2" valueReference="1002" causality="input"
      intervalVariability="triggered"/>
    <Int32 name="total_in_clock1_ticks" valueReference="2001" causality="output"
      variability="discrete" initial="exact" start="0" clocks="1001"/>
    <Int32 name="total_in_clock2_ticks" valueReference="2002" causality="output"
      variability="discrete" initial="exact" start="0" clocks="1002"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="2001"/>
    <Output valueReference="2002"/>
  </ModelStructure>
</fmiModelDescription>
"""


def _clocks_fmu(tmp_path: Path) -> Path:
    """An FMI 3.0 Scheduled Execution FMU like the Reference FMUs' Clocks (its model
    description; a binary is not needed to describe or refuse it)."""
    path = tmp_path / "clocks.fmu"
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("modelDescription.xml", _CLOCKS)
        zf.writestr("binaries/x86_64-linux/clocks.so", b"")
    return path


def test_scheduled_execution_is_described_as_such_and_refused_as_such(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _clocks_fmu(tmp_path)
    assert cli(["fmu", "info", str(path)]) == 0
    out = capsys.readouterr().out
    assert out.startswith("clocks.fmu: FMI 3.0 Scheduled Execution, model 'clocks'")
    assert "Model Exchange" not in out.replace("Co-Simulation and Model Exchange FMUs", "")
    assert "Scheduled Execution is not supported" in out
    with pytest.raises(ConfigError) as err:
        FMU("f", path=str(path))
    assert err.value.reason == (
        f"{path}: an FMI 3.0 Scheduled Execution FMU: Scheduled Execution is not supported "
        "(cosim runs Co-Simulation and Model Exchange FMUs)"
    )


@pytest.mark.parametrize("name", ["stair", "bouncing_ball_fmi3"])
def test_a_rollback_replays_model_exchange_bit_for_bit(fmus: dict[str, Path], name: str) -> None:
    """Run.save_state mid-run (the FMU state and the integrator's next time event),
    run on, restore, run again: the same samples as one run, across time events and
    bounces."""
    from cosim.core.master import Run

    d = Diagram("me").add(FMU("f", path=str(fmus[name])))
    with d:
        whole = simulate(d, 3.0, 2.0**-5)
        with Run(d, 3.0, 2.0**-5) as run:
            run.step(20)
            snap = run.save_state()
            first = run.step().results()
            run.restore(snap)
            again = run.step().results()
    np.testing.assert_array_equal(first.data, whole.data)
    np.testing.assert_array_equal(again.data, whole.data)


def test_fmu_info_describes_a_model_exchange_fmu(
    fmus: dict[str, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    assert cli(["fmu", "info", str(fmus["vanderpol_fmi3"])]) == 0
    out = capsys.readouterr().out
    assert out.startswith("vanderpol_fmi3.fmu: FMI 3.0 Model Exchange, model 'vanderpol'")
    assert (
        "  model exch.   2 continuous states, 0 event indicators, needsCompletedIntegratorStep\n"
    ) in out
    # FMI 2.0: needed unless completedIntegratorStepNotNeeded; FMI 3.0: when declared
    assert cli(["fmu", "info", str(fmus["bouncing_ball"])]) == 0
    assert (
        "  model exch.   2 continuous states, 1 event indicators, needsCompletedIntegratorStep\n"
    ) in capsys.readouterr().out
    assert cli(["fmu", "info", str(fmus["bouncing_ball_fmi3"])]) == 0
    assert "  model exch.   2 continuous states, 1 event indicators\n" in capsys.readouterr().out
