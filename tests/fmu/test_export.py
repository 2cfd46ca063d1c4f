"""`cosim fmu export`: the ServoPlant and ArmDynamics blocks as native FMUs.

The FMUs are checked by fmpy (its validation, and its own master ``simulate_fmu`` in
Co-Simulation and Model Exchange) against the blocks they were exported from, run in
cosim on the same inputs, and against :mod:`cosim.robot` (forward dynamics, payload).
"""

from __future__ import annotations

import zipfile
from pathlib import Path
from typing import Any
from xml.etree import ElementTree

import numpy as np
import pytest

from cosim.cli import main
from cosim.config import load_diagram
from cosim.core.master import simulate
from cosim.fmu.export import ExportError, export, export_diagram

fmpy = pytest.importorskip("fmpy")
from fmpy.validation import validate_fmu  # noqa: E402

DIAGRAMS = Path(__file__).resolve().parents[2] / "models" / "diagrams"
QUINTIC = DIAGRAMS / "arm_quintic.toml"
N = 6


def _names(prefix: str, n: int = N) -> list[str]:
    return [f"{prefix}[{i + 1}]" for i in range(n)]


@pytest.fixture(scope="module")
def quintic() -> Any:
    """arm_quintic run by cosim: the main job's torques and trajectories."""
    with load_diagram(QUINTIC) as d:
        return simulate(d, engine="compiled")


@pytest.fixture(scope="module")
def exported(tmp_path_factory: pytest.TempPathFactory) -> dict[tuple[str, int], Path]:
    """(block, FMI version) -> FMU of arm_quintic's arm and servo blocks."""
    out = tmp_path_factory.mktemp("export")
    return {
        (b, v): export_diagram(QUINTIC, b, out / f"{b}{v}.fmu", fmi_version=v)
        for b in ("arm", "servo")
        for v in (2, 3)
    }


def _signal(t: np.ndarray, values: dict[str, np.ndarray], hold: bool = False) -> np.ndarray:
    """A structured input table for fmpy; ``hold``: zero-order hold (each value to the next
    sample, written as a jump at the sample time)."""
    if hold:
        t = np.repeat(t, 2)[1:]
        values = {k: np.repeat(v, 2)[:-1] for k, v in values.items()}
    sig = np.zeros(len(t), dtype=[("time", float)] + [(k, float) for k in values])
    sig["time"] = t
    for k, v in values.items():
        sig[k] = v
    return sig


def _columns(res: np.ndarray, names: list[str]) -> np.ndarray:
    return np.column_stack([res[n] for n in names])


# ----------------------------------------------------------------------- the archive


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("block", ["arm", "servo"])
def test_fmpy_validation_reports_nothing(
    exported: dict[tuple[str, int], Path], block: str, version: int
) -> None:
    assert validate_fmu(str(exported[block, version])) == []


@pytest.mark.parametrize("diagram", ["servo_step", "servo_flexible"])
@pytest.mark.parametrize("version", [2, 3])
def test_the_bench_and_flexible_servos_validate(tmp_path: Path, diagram: str, version: int) -> None:
    fmu = export_diagram(
        DIAGRAMS / f"{diagram}.toml", "servo", tmp_path / "s.fmu", fmi_version=version
    )
    assert validate_fmu(str(fmu)) == []


@pytest.mark.parametrize("version", [2, 3])
def test_the_archive_holds_both_interfaces_units_structure_and_sources(
    exported: dict[tuple[str, int], Path], version: int
) -> None:
    path = exported["arm", version]
    with zipfile.ZipFile(path) as z:
        names = z.namelist()
        modes = {i.filename: (i.external_attr >> 16) & 0o777 for i in z.infolist()}
        xml = ElementTree.fromstring(z.read("modelDescription.xml"))
        sources = {n for n in names if n.startswith("sources/")}
        build_description = (
            z.read("sources/buildDescription.xml").decode() if version == 3 else None
        )
    assert set(modes.values()) == {0o644}
    assert {
        "sources/arm2.c" if version == 2 else "sources/arm3.c",
        "sources/arm_params.h",
        "sources/fmu.h",
        "sources/fmu_instance.c",
        f"sources/fmi{version}_api.c",
        "sources/model_guid.h",
    } <= sources
    assert xml.find("CoSimulation") is not None
    assert xml.find("ModelExchange") is not None
    units = {u.get("name") for u in xml.iter("Unit")}
    assert {"rad", "rad/s", "rad/s2", "N.m", "kg", "m"} <= units
    desc = fmpy.read_model_description(str(path))
    by_name = {v.name: v for v in desc.modelVariables}
    deps = {u.variable.name: [d.name for d in (u.dependencies or [])] for u in desc.outputs}
    for i in range(1, N + 1):
        assert deps[f"q[{i}]"] == []
        assert deps[f"qd[{i}]"] == []
        assert set(_names("tau")) <= set(deps[f"qdd[{i}]"])
        assert by_name[f"q[{i}]"].unit == "rad"
        assert by_name[f"qdd[{i}]"].unit == "rad/s2"
    assert {v.name for v in desc.modelVariables if v.variability == "tunable"} >= {
        "payload_mass",
        *_names("payload_com", 3),
        *_names("viscous"),
        *_names("coulomb"),
    }
    assert [d.variable.name for d in desc.derivatives] == _names("qd") + _names("qdd")
    if version == 3:
        assert '<SourceFile name="arm3.c"/>' in build_description
    else:
        files = [f.get("name") for f in xml.find("CoSimulation").iter("File")]
        assert files == ["arm2.c", "fmu_instance.c", "fmi2_api.c"]


def test_the_sources_in_the_archive_rebuild_the_fmu(
    exported: dict[tuple[str, int], Path], tmp_path: Path
) -> None:
    """Another platform compiles sources/ alone (plus the FMI headers): here, gcc again."""
    import subprocess

    from cosim.fmu.build import _compiler, _fmi_headers

    with zipfile.ZipFile(exported["arm", 2]) as z:
        z.extractall(tmp_path)
    src = tmp_path / "sources"
    c_files = sorted(str(p) for p in src.glob("*.c"))
    done = subprocess.run(
        [
            _compiler(),
            "-std=c11",
            "-shared",
            "-fPIC",
            f"-I{src}",
            f"-I{_fmi_headers()}",
            *c_files,
            "-o",
            str(tmp_path / "again.so"),
            "-lm",
        ],
        capture_output=True,
        text=True,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "again.so").stat().st_size > 0


# ----------------------------------------------------------- fmpy's master, Co-Simulation


@pytest.mark.parametrize("version", [2, 3])
def test_fmpy_cs_replays_the_recorded_torques_onto_the_blocks_trajectory(
    exported: dict[tuple[str, int], Path], quintic: Any, version: int
) -> None:
    """fmpy's own master, torques of the main job as inputs (held over each step, as the
    block holds them): q matches the ArmDynamics block's to 1e-9 rad over the 8 s."""
    t, tau, q = quintic.time, quintic["servo.tau"], quintic["arm.q"]
    res = fmpy.simulate_fmu(
        str(exported["arm", version]),
        fmi_type="CoSimulation",
        stop_time=8.0,
        step_size=1e-3,
        output_interval=1e-3,
        input=_signal(t, {f"tau[{i + 1}]": tau[:, i] for i in range(N)}),
        output=_names("q") + _names("qd"),
    )
    assert len(res) == len(t)
    assert np.ptp(q, axis=0).min() > 0.2  # every joint moved
    assert np.max(np.abs(_columns(res, _names("q")) - q)) <= 1e-9
    assert np.max(np.abs(_columns(res, _names("qd")) - quintic["arm.qd"])) <= 1e-7


@pytest.mark.parametrize("version", [2, 3])
def test_fmpy_cs_runs_the_servo_fmu_like_the_servo_plant(
    exported: dict[tuple[str, int], Path], quintic: Any, version: int
) -> None:
    t, u = quintic.time, quintic["pid.u"]
    res = fmpy.simulate_fmu(
        str(exported["servo", version]),
        fmi_type="CoSimulation",
        stop_time=8.0,
        step_size=1e-3,
        output_interval=1e-3,
        input=_signal(t, {f"u[{i + 1}]": u[:, i] for i in range(N)}),
        output=_names("tau") + _names("current"),
    )
    tau = quintic["servo.tau"]
    assert np.max(np.abs(_columns(res, _names("tau")) - tau)) <= 1e-9 * np.max(np.abs(tau))
    # fmpy records after each step, before it sets the next input: a feedthrough output
    # (current, from u) at t_k+1 shows the input of t_k
    current = quintic["servo.current"]
    fmu_current = _columns(res, _names("current"))
    assert np.max(np.abs(fmu_current[1:] - current[:-1])) <= 1e-9 * 13.5


@pytest.mark.parametrize(
    ("diagram", "inputs", "outputs"),
    [
        ("servo_step", {"u": "pid.u", "tau_load": "load.y"}, ("theta", "omega", "tau", "current")),
        # (its tau = k (theta - q) + c (omega - qd) mixes the state of t_k+1 with the
        # input of t_k in fmpy's record: theta and omega carry it)
        (
            "servo_flexible",
            {"u": "pid.u", "q": "link_q.y", "qd": "link_qd.y"},
            ("theta", "omega", "current"),
        ),
    ],
)
def test_the_bench_and_flexible_servo_fmus_match_their_blocks(
    tmp_path: Path, diagram: str, inputs: dict[str, str], outputs: tuple[str, ...]
) -> None:
    with load_diagram(DIAGRAMS / f"{diagram}.toml") as d:
        r = simulate(d, engine="compiled")
        t_end, dt = d.settings.t_end, d.settings.dt
    fmu = export_diagram(DIAGRAMS / f"{diagram}.toml", "servo", tmp_path / "s.fmu")
    sig = _signal(r.time, {f"{k}[1]": r[v][:, 0] for k, v in inputs.items()})
    res = fmpy.simulate_fmu(
        str(fmu),
        fmi_type="CoSimulation",
        stop_time=t_end,
        step_size=dt,
        output_interval=dt,
        input=sig,
        output=[f"{o}[1]" for o in outputs],
    )
    for o in outputs:
        ref, got = r[f"servo.{o}"][:, 0], np.asarray(res[f"{o}[1]"])
        if o in ("tau", "current"):  # feedthrough: fmpy records before the next input
            ref, got = ref[:-1], got[1:]
        assert np.ptp(ref) > 0.0
        assert np.max(np.abs(got - ref)) <= 1e-9 * max(np.max(np.abs(ref)), 1.0), o


# ----------------------------------------------------------- fmpy's master, Model Exchange


def _me_instance(path: Path, start: dict[str, float] | None = None) -> Any:
    """An FMI 2.0 ME instance in continuous-time mode, with fmpy's wrappers."""
    from fmpy.fmi2 import FMU2Model

    desc = fmpy.read_model_description(str(path))
    fmu = FMU2Model(
        guid=desc.guid,
        unzipDirectory=fmpy.extract(str(path)),
        modelIdentifier=desc.modelExchange.modelIdentifier,
        instanceName="arm",
    )
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    vr = {v.name: v.valueReference for v in desc.modelVariables}
    for name, value in (start or {}).items():
        fmu.setReal([vr[name]], [value])
    fmu.exitInitializationMode()
    fmu.newDiscreteStates()
    fmu.enterContinuousTimeMode()
    return fmu, vr


def test_me_derivatives_are_cosims_forward_dynamics_at_random_states(
    exported: dict[tuple[str, int], Path],
) -> None:
    """fmi2GetDerivatives = (qd, FD(q, qd, tau)) of cosim.robot at 1,000 random states."""
    from ctypes import c_double

    from cosim.robot.dynamics import forward_dynamics
    from cosim.robot.model import load_arm_model

    arm = load_arm_model(str(DIAGRAMS.parent / "arms" / "ur5e_motors.toml"))
    fmu, vr = _me_instance(exported["arm", 2])
    rng = np.random.default_rng(20)
    x, dx = (c_double * (2 * N))(), (c_double * (2 * N))()
    worst = 0.0
    for _ in range(1000):
        q, qd = rng.uniform(-np.pi, np.pi, N), rng.uniform(-2.0, 2.0, N)
        tau = rng.uniform(-50.0, 50.0, N)
        x[:] = [*q, *qd]
        fmu.setContinuousStates(x, 2 * N)
        fmu.setReal([vr[n] for n in _names("tau")], list(tau))
        fmu.getDerivatives(dx, 2 * N)
        ref = forward_dynamics(arm, q, qd, tau)
        assert list(dx[:N]) == list(qd)
        worst = max(worst, float(np.max(np.abs(np.array(dx[N:]) - ref) / (1 + np.abs(ref)))))
    fmu.terminate()
    fmu.freeInstance()
    assert worst <= 1e-12


def test_the_tunable_payload_and_friction_change_the_dynamics_as_cosim_robot_does(
    exported: dict[tuple[str, int], Path],
) -> None:
    from ctypes import c_double

    from cosim.robot.dynamics import forward_dynamics
    from cosim.robot.model import Payload, load_arm_model

    arm = load_arm_model(str(DIAGRAMS.parent / "arms" / "ur5e_motors.toml"))
    payload = {"payload_mass": 2.5, "payload_com[1]": 0.01, "payload_com[3]": 0.05}
    fmu, vr = _me_instance(exported["arm", 2], payload)
    q, qd = np.array([0.3, -1.2, 1.4, -1.1, -1.5, 0.4]), np.array([0.5, -0.2, 0.3, 1.0, -0.7, 2])
    x, dx = (c_double * (2 * N))(*q, *qd), (c_double * (2 * N))()
    fmu.setContinuousStates(x, 2 * N)
    fmu.getDerivatives(dx, 2 * N)
    heavy = arm.with_payload(Payload(2.5, np.array([0.01, 0.0, 0.05]), np.zeros((3, 3))))
    ref = forward_dynamics(heavy, q, qd, np.zeros(N))
    np.testing.assert_allclose(dx[N:], ref, rtol=1e-12, atol=1e-12)
    assert np.max(np.abs(ref - forward_dynamics(arm, q, qd, np.zeros(N)))) > 0.1
    fmu.setReal([vr["coulomb[6]"]], [0.0])  # tunable while running: no Coulomb term
    fmu.getDerivatives(dx, 2 * N)
    # no Coulomb term at joint 6 = the same arm with that term added to its torque
    tau_c = float(arm.coulomb[5]) * np.tanh(qd[5] / float(arm.coulomb_velocity[5]))
    assert abs(tau_c) > 0.1
    ref_c = forward_dynamics(heavy, q, qd, np.r_[np.zeros(5), tau_c])
    np.testing.assert_allclose(dx[N:], ref_c, rtol=1e-10, atol=1e-10)
    fmu.terminate()
    fmu.freeInstance()


@pytest.mark.parametrize("version", [2, 3])
def test_fmpy_me_follows_the_fine_step_solution_of_the_replayed_torques(
    exported: dict[tuple[str, int], Path], quintic: Any, version: int
) -> None:
    """fmpy's ME master (CVODE, rtol 1e-10) on the main job's torques, held per step.

    Tolerance: the open-loop replay is ill-conditioned (gravity makes the arm without its
    PID unstable: a perturbation grows ~10^6-fold by 4 s; the block's own RK4 at 1 ms and
    at 0.1 ms differ by 8e-5 rad at 8 s), so no integrator other than the block's own RK4
    can reproduce the block to 1e-9 over the 8 s. Over the first 0.25 s the growth is
    small: there the ME solution equals cosim's RK4 at a fine step (0.1 ms, the
    torques held per ms: its own error below 1e-12) to 1e-9 rad.
    """
    from cosim.robot.dynamics import integrate_rk4
    from cosim.robot.model import load_arm_model

    arm = load_arm_model(str(DIAGRAMS.parent / "arms" / "ur5e_motors.toml"))
    steps = 250
    t, tau = quintic.time[: steps + 1], quintic["servo.tau"][: steps + 1]
    q, qd, ref = quintic["arm.q"][0].copy(), np.zeros(N), [quintic["arm.q"][0]]
    for k in range(steps):
        Q, V = integrate_rk4(arm, q, qd, tau[k], 1e-4, 10)
        q, qd = Q[-1], V[-1]
        ref.append(q)
    res = fmpy.simulate_fmu(
        str(exported["arm", version]),
        fmi_type="ModelExchange",
        stop_time=t[-1],
        output_interval=1e-3,
        relative_tolerance=1e-10,
        output=_names("q"),
        input=_signal(t, {f"tau[{i + 1}]": tau[:, i] for i in range(N)}, hold=True),
    )
    _, first = np.unique(res["time"], return_index=True)  # an input event records twice
    me = _columns(res, _names("q"))[first]
    assert me.shape == (steps + 1, N)
    assert np.max(np.abs(me - np.array(ref))) <= 1e-9
    assert np.max(np.abs(me[-1] - me[0])) > 1e-3  # it moved


# ---------------------------------------------------------------------- FMU states


def test_fmu_state_get_set_and_serialize_replay_the_same_steps(
    exported: dict[tuple[str, int], Path],
) -> None:
    from fmpy.fmi2 import FMU2Slave

    path = exported["arm", 2]
    desc = fmpy.read_model_description(str(path))
    fmu = FMU2Slave(
        guid=desc.guid,
        unzipDirectory=fmpy.extract(str(path)),
        modelIdentifier=desc.coSimulation.modelIdentifier,
        instanceName="arm",
    )
    vr = {v.name: v.valueReference for v in desc.modelVariables}
    q_vr, tau_vr = [vr[n] for n in _names("q")], [vr[n] for n in _names("tau")]
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    fmu.setReal(tau_vr, [1.0, -30.0, -15.0, -2.0, 0.5, 0.1])
    for k in range(5):
        fmu.doStep(k * 1e-3, 1e-3)
    state = fmu.getFMUstate()
    blob = fmu.serializeFMUstate(state)
    for k in range(5, 10):
        fmu.doStep(k * 1e-3, 1e-3)
    after = fmu.getReal(q_vr)
    fmu.setFMUstate(state)
    for k in range(5, 10):
        fmu.doStep(k * 1e-3, 1e-3)
    assert fmu.getReal(q_vr) == after
    restored = fmu.deSerializeFMUstate(blob)
    fmu.setFMUstate(restored)
    for k in range(5, 10):
        fmu.doStep(k * 1e-3, 1e-3)
    assert fmu.getReal(q_vr) == after
    fmu.freeFMUstate(state)
    fmu.freeFMUstate(restored)
    fmu.terminate()
    fmu.freeInstance()


# ----------------------------------------------------------------- errors and the CLI


def test_a_block_without_a_c_form_is_refused_by_name(tmp_path: Path) -> None:
    with load_diagram(QUINTIC) as d:
        d.build()
        with pytest.raises(ExportError, match=r"block 'pid' \(PID\) has no C form"):
            export(d["pid"], tmp_path / "pid.fmu")
    assert not (tmp_path / "pid.fmu").exists()


def test_cli_exports_and_refuses_with_one_line_and_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "ur5e_arm.fmu"
    assert (
        main(["fmu", "export", "arm", "--diagram", str(QUINTIC), "-o", str(out), "--fmi", "3"]) == 0
    )
    assert capsys.readouterr().out.startswith(f"exported  {out}  (FMI 3.0, ")
    assert fmpy.read_model_description(str(out)).fmiVersion == "3.0"
    assert main(["fmu", "export", "--diagram", str(QUINTIC), "-o", str(tmp_path / "all.fmu")]) == 2
    assert capsys.readouterr().err == (
        f"cosim: error: {QUINTIC}: block 'planner' (QuinticPlanner) has no C form; "
        "the blocks that export: ArmDynamics, ServoPlant\n"
    )
    assert main(["fmu", "export", "arm", "--diagram", str(QUINTIC), "-o", "x.zip"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert "must be a .fmu file, got 'x.zip'" in err
    assert main(["fmu", "export", "amr", "--diagram", str(QUINTIC), "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert "unknown block 'amr'" in err


def test_the_help_example_exports_in_a_fresh_process(tmp_path: Path) -> None:
    """`cosim fmu export` as a user types it: a new interpreter that has not imported
    cosim.config (the in-process tests above always have), so the exporter must find its
    diagram reader itself."""
    import os
    import subprocess
    import sys

    out = tmp_path / "drives.fmu"
    root = Path(__file__).resolve().parents[2]
    command = ["fmu", "export", "servo", "--diagram", str(QUINTIC), "-o", str(out)]
    done = subprocess.run(
        [sys.executable, "-m", "cosim", *command],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env={**os.environ, "PYTHONPATH": str(root)},
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith(f"exported  {out}  (FMI 2.0, ")
    assert fmpy.read_model_description(str(out)).modelName == "drives"
