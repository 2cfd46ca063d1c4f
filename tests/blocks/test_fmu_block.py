"""The FMU block against independent references: fmpy's own master (simulate_fmu) and a
hand-written FMU2Slave loop on the same FMU, the equations of the small test FMUs, the
FMI 2.0 build against the FMI 3.0 build, both engines, checkpoints, and the errors of
bad FMUs and bad keys word for word."""

from __future__ import annotations

import gc
import os
import re
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import numpy as np
import pytest

from cosim.blocks import Constant, Gain, Sine, Step, Sum
from cosim.blocks.fmu import FMU, fmi_unit, port_name
from cosim.cli import main as cli
from cosim.config import loads_diagram
from cosim.core.diagram import Diagram
from cosim.core.master import Run, simulate
from cosim.errors import ConfigError, DiagramError, InputError, SimulationError
from tests.fmu._master import run as fmu2slave_run

DT = 2.0**-10  # exact binary step: t_k = k dt exactly, in our master and in fmpy's
ENGINES = ("interpreted", "compiled")


def _rezip(src: Path, dst: Path, *, drop: str = "", edit: tuple[str, str] | None = None) -> Path:
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            if drop and item.filename.startswith(drop):
                continue
            data = zin.read(item.filename)
            if edit is not None and item.filename == "modelDescription.xml":
                data = re.sub(edit[0].encode(), edit[1].encode(), data)
            zout.writestr(item.filename, data)
    return dst


# ---------------------------------------------------------------------------- references


def _fmpy_simulate(path: Path, params: dict, inputs: dict[str, np.ndarray], n: int) -> np.ndarray:
    from fmpy import simulate_fmu

    t = np.arange(n + 1) * DT
    signals = np.zeros(n + 1, dtype=[("time", np.float64)] + [(k, np.float64) for k in inputs])
    signals["time"] = t
    for k, v in inputs.items():
        signals[k] = v
    return simulate_fmu(  # type: ignore[no-any-return]
        str(path),
        start_time=0.0,
        stop_time=n * DT,
        output_interval=DT,
        input=signals,
        start_values=params,
        output=["tau", "theta", "omega", "current"],
        fmi_type="CoSimulation",
    )


def test_the_servo_under_the_block_equals_fmpys_simulate_fmu(fmus: dict[str, Path]) -> None:
    """Bench mode (state theta, omega; tau, current feed through from u) and flexible mode
    (tau from q, qd) under the same inputs. fmpy records the outputs right after doStep,
    before it sets the inputs of the new communication point: its feedthrough outputs at
    t_k use u_{k-1}, so they are compared where u did not change (u is a step)."""
    n = 512
    bench = {"mode": 2, "coulomb": 1.5, "motor_viscous": 1e-4, "current_limit": 4.0}
    d = Diagram("bench").add(
        Step("u", time=0.125, before=5.0, after=-50.0, unit="N m"),
        Sine("tl", amplitude=2.0, frequency=3.0, unit="N m"),
        FMU("servo", path=str(fmus["servo"]), inputs=["u", "tau_load"], parameters=bench),
    )
    d.connect("u.y -> servo.u").connect("tl.y -> servo.tau_load")
    r = simulate(d, n * DT, DT, engine="interpreted")
    ref = _fmpy_simulate(
        fmus["servo"], bench, {"u": r["u.y"][:, 0], "tau_load": r["tl.y"][:, 0]}, n
    )
    assert len(ref) == n + 1
    for name in ("theta", "omega"):
        np.testing.assert_array_equal(r[f"servo.{name}"][:, 0], ref[name])
    assert np.ptp(r["servo.omega"]) > 1.0
    step = 128  # t = 0.125 s: our outputs use u_128, fmpy's u_127
    for name in ("tau", "current"):
        ours = r[f"servo.{name}"][:, 0]
        keep = np.arange(n + 1) != step
        np.testing.assert_array_equal(ours[keep], ref[name][keep])
        assert ref[name][step] == ours[step - 1] != ours[step]
    assert r["servo.current"][-1, 0] == -4.0  # the saturation acted
    d.close()

    flexible = {"mode": 1, "gear_damping": 20.0, "coulomb": 2.0, "current_limit": 5.0}
    d = Diagram("flexible").add(
        Sine("u", amplitude=40.0, frequency=7.0 / (2 * np.pi), unit="N m"),
        Sine("q", amplitude=0.1, frequency=3.0 / (2 * np.pi), unit="rad"),
        Sine("qd", amplitude=0.3, frequency=3.0 / (2 * np.pi), phase=np.pi / 2, unit="rad/s"),
        FMU("servo", path=str(fmus["servo"]), inputs=["u", "q", "qd"], parameters=flexible),
    )
    for c in ("u.y -> servo.u", "q.y -> servo.q", "qd.y -> servo.qd"):
        d.connect(c)
    r = simulate(d, n * DT, DT, engine="interpreted")
    ref = _fmpy_simulate(
        fmus["servo"], flexible, {k: r[f"{k}.y"][:, 0] for k in ("u", "q", "qd")}, n
    )
    for name in ("theta", "omega"):
        np.testing.assert_array_equal(r[f"servo.{name}"][:, 0], ref[name])
    assert np.ptp(r["servo.theta"]) > 1e-3
    d.close()


def test_input_derivatives_equal_a_hand_fmu2slave_loop_that_sets_them(
    fmus: dict[str, Path],
) -> None:
    """extrapolation = "linear": before each doStep the master's slopes (here the secant
    (u_k - u_{k-1}) / dt, the inputs coming through a Gain that writes no derivative) go
    to fmi2SetRealInputDerivatives; the reference sets the same slopes in its own loop
    over fmpy's FMU2Slave (fmpy's simulate_fmu cannot: it keeps 9 derivatives)."""
    n = 300
    params = {"mode": 1, "gear_damping": 20.0, "coulomb": 2.0, "current_limit": 5.0}

    def diagram(extrapolation: str) -> Diagram:
        d = Diagram("slopes").add(
            Sine("su", amplitude=40.0, frequency=7.0, unit="N m"),
            Sine("sq", amplitude=0.1, frequency=3.0, unit="rad"),
            Sine("sqd", amplitude=0.3, frequency=3.0, phase=1.0, unit="rad/s"),
            Gain("gu", k=1.0),
            Gain("gq", k=1.0),
            Gain("gqd", k=1.0),
            FMU(
                "servo",
                path=str(fmus["servo"]),
                inputs=["u", "q", "qd"],
                parameters=params,
                extrapolation=extrapolation,
            ),
        )
        for s in ("u", "q", "qd"):
            d.connect(f"s{s}.y -> g{s}.u").connect(f"g{s}.y -> servo.{s}")
        return d

    with diagram("linear") as d:
        r = simulate(d, n * DT, DT, engine="interpreted")
    with diagram("hold") as d:
        held = simulate(d, n * DT, DT, engine="interpreted")
    v = {s: r[f"g{s}.y"][:, 0] for s in ("u", "q", "qd")}
    slope = {s: np.concatenate([[0.0], (x[1:] - x[:-1]) / DT]) for s, x in v.items()}

    def at(t: float) -> int:
        return round(t / DT)

    names = ["tau", "theta", "omega", "current"]
    ref = fmu2slave_run(
        fmus["servo"],
        params,
        lambda t: {s: x[at(t)] for s, x in v.items()},
        n,
        DT,
        names,
        slopes=lambda t: {s: x[at(t)] for s, x in slope.items()},
    )
    for j, name in enumerate(names):
        np.testing.assert_array_equal(r[f"servo.{name}"][:, 0], ref[:, j])
    assert not np.array_equal(r["servo.theta"], held["servo.theta"])  # the slopes acted


# ---------------------------------------------------------------------------- engines, FMI 3


def _servo_loop(fmu: Path, extrapolation: str | None = None) -> Diagram:
    """The servo (bench mode) under a P controller on theta: a closed loop through the
    FMU's state output, with a feedthrough output recorded."""
    d = Diagram("loop").add(
        Step("ref", time=0.01, after=0.2, unit="rad"),
        Sum("e", signs="+-"),
        Gain("kp", k=400.0, unit="N m"),
        Constant("load", value=0.5, unit="N m"),
        FMU(
            "servo",
            path=str(fmu),
            inputs=["u", "tau_load"],
            parameters={"mode": 2, "motor_viscous": 1e-3},
            extrapolation=extrapolation,
        ),
    )
    for c in ("ref.y -> e.u1", "servo.theta -> e.u2", "e.y -> kp.u", "kp.y -> servo.u"):
        d.connect(c)
    d.connect("load.y -> servo.tau_load")
    return d


@pytest.mark.parametrize("extrapolation", ["hold", "linear"])
def test_both_engines_are_bit_identical_on_an_fmu_loop(
    fmus: dict[str, Path], extrapolation: str
) -> None:
    with _servo_loop(fmus["servo"], extrapolation) as d:
        a, b = (simulate(d, 0.25, DT, engine=e) for e in ENGINES)  # type: ignore[arg-type]
    assert np.ptp(a["servo.theta"]) > 0.1
    assert np.ptp(a["servo.current"]) > 1.0
    np.testing.assert_array_equal(a.data, b.data)
    assert (a.metadata["engine"], b.metadata["engine"]) == ENGINES


def test_the_fmi3_build_equals_the_fmi2_build(fmus: dict[str, Path]) -> None:
    results = []
    for key in ("servo", "servo_fmi3"):
        with _servo_loop(fmus[key]) as d:
            results.append(simulate(d, 0.25, DT, engine="compiled"))
    assert results[0]["servo.theta"][-1, 0] > 0.1
    np.testing.assert_array_equal(results[0].data, results[1].data)


# ---------------------------------------------------------------------------- the small FMUs


def test_fmus_of_any_ports_share_one_compiled_version_of_the_kernels(
    fmus: dict[str, Path],
) -> None:
    """The FMU kernels reach the ports through addresses: their port tuples are empty,
    so FMUs of other ports (the servo's u, tau_load / theta, omega, ...; feedthrough's
    u1, u2 / y1, y2, y3) do not compile the kernels and their wrappers again."""
    from cosim.blocks import _fmu_kernels as fk

    d = Diagram("two").add(
        Constant("c", value=0.25),
        FMU("f", path=str(fmus["feedthrough"])),
        FMU("s", path=str(fmus["servo"]), inputs=["u"], parameters={"mode": 2}),
    )
    d.connect("c.y -> f.u1").connect("c.y -> f.u2").connect("f.y3 -> s.u")
    with d:
        for engine in ENGINES:
            r = simulate(d, 64 * DT, DT, engine=engine)  # type: ignore[arg-type]
            assert np.ptp(r["s.theta"]) > 0.0
            np.testing.assert_array_equal(r["f.y3"][:, 0], 0.5)  # u1 + u2
        kernels = {b.name: b.kernel_arguments() for b in (d.blocks["f"], d.blocks["s"])}
    (u_f, y_f), (u_s, y_s) = ((a[2], a[4]) for a in kernels.values())
    assert type(u_f) is type(u_s) is type(y_f) is type(y_s)
    assert type(u_f)._fields == ()
    for kernel in (fk.fmu_group_outputs, fk.fmu_advance):
        assert len(kernel.signatures) == 1, kernel.signatures


@pytest.mark.parametrize("engine", ENGINES)
def test_integer_and_boolean_ports_go_through_their_own_setters(
    fmus: dict[str, Path], engine: str
) -> None:
    """typed: y = (switch XOR invert) ? u2 : u1, positive = y > 0, count = steps ·
    increment + offset. Setting switch or offset with fmi2SetReal would fail (the FMU has
    no Real variable there), so these values prove the Integer and Boolean paths; offset
    2.6 is rounded to 3."""
    d = Diagram("typed").add(
        Constant("a", value=1.5),
        Constant("b", value=-2.0),
        Step("sw", time=0.5, before=0.0, after=1.0),
        Constant("off", value=2.6),
        FMU("t", path=str(fmus["typed"]), parameters={"increment": 2, "invert": True}),
    )
    for c in ("a.y -> t.u1", "b.y -> t.u2", "sw.y -> t.switch", "off.y -> t.offset"):
        d.connect(c)
    with d:
        r = simulate(d, 1.0, 0.25, engine=engine)  # type: ignore[arg-type]
    switch = np.array([False, False, True, True, True])
    y = np.where(np.logical_xor(switch, True), -2.0, 1.5)  # u2 where switch XOR invert
    np.testing.assert_array_equal(r["t.y"][:, 0], y)
    np.testing.assert_array_equal(r["t.positive"][:, 0], (y > 0).astype(float))
    np.testing.assert_array_equal(r["t.count"][:, 0], np.arange(5) * 2 + 3)


@pytest.mark.parametrize("engine", ENGINES)
def test_output_groups_follow_the_model_structure(fmus: dict[str, Path], engine: str) -> None:
    """feedthrough: y1 = 2 u2, y2 = x (x' = u1), y3 = u1 + u2 — three output groups. u1 =
    1 - y2 closes a loop through the state output y2, which is no algebraic loop; the
    held input makes the step exact Euler: x_k = 1 - (1 - h)^k."""
    h = 0.125
    d = Diagram("ft").add(
        Constant("one", value=1.0),
        Sum("e", signs="+-"),
        Constant("c", value=0.75),
        FMU("f", path=str(fmus["feedthrough"])),
    )
    for c in ("one.y -> e.u1", "f.y2 -> e.u2", "e.y -> f.u1", "c.y -> f.u2"):
        d.connect(c)
    nodes = [n for n in d.build().nodes if n.block.name == "f"]
    groups = [(n.group.kind, [p.name for p in n.group.ports]) for n in nodes]
    assert groups == [("state", ["y2"]), ("dependency", ["y1"]), ("dependency", ["y3"])]
    with d:
        r = simulate(d, 1.0, h, engine=engine)  # type: ignore[arg-type]
    x = 1.0 - (1.0 - h) ** np.arange(9)
    np.testing.assert_allclose(r["f.y2"][:, 0], x, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(r["f.y1"][:, 0], 1.5)
    np.testing.assert_allclose(r["f.y3"][:, 0], (1.0 - x) + 0.75, rtol=0, atol=1e-15)


@pytest.mark.parametrize("engine", ENGINES)
def test_an_unconnected_input_keeps_its_start_value_as_in_fmpy(
    fmus: dict[str, Path], engine: str
) -> None:
    """Only u1 connected: u2 keeps its start value (0.75 from parameters, as fmpy's
    start_values sets it), y1 = 2 u2 no longer depends on an input port, and the outputs
    equal fmpy's simulate_fmu with input u1 alone."""
    from fmpy import simulate_fmu

    h, n = 0.125, 8
    t = np.arange(n + 1) * h
    signals = np.zeros(n + 1, dtype=[("time", np.float64), ("u1", np.float64)])
    signals["time"], signals["u1"] = t, 1.0
    reference = simulate_fmu(
        str(fmus["feedthrough"]),
        stop_time=n * h,
        output_interval=h,
        input=signals,
        start_values={"u2": 0.75},
        output=["y1", "y2", "y3"],
        fmi_type="CoSimulation",
    )
    d = Diagram("open").add(
        Constant("c", value=1.0),
        FMU("f", path=str(fmus["feedthrough"]), parameters={"u2": 0.75}),
    )
    d.connect("c.y -> f.u1")
    d.build()
    assert list(d["f"].in_ports) == ["u1"]
    assert d["f"].unconnected_inputs == {"u2": "u2 = 0.75"}
    assert not d["f"].out_ports["y1"].feedthrough
    with d:
        r = simulate(d, n * h, h, engine=engine)  # type: ignore[arg-type]
    np.testing.assert_array_equal(r.time, reference["time"])
    for y in ("y1", "y2", "y3"):
        np.testing.assert_array_equal(r[f"f.{y}"][:, 0], reference[y], err_msg=y)
    # without a value in parameters: the model description's start value, 0
    d = Diagram("open").add(Constant("c", value=1.0), FMU("f", path=str(fmus["feedthrough"])))
    d.connect("c.y -> f.u1")
    with d:
        r = simulate(d, 0.5, h, engine=engine)  # type: ignore[arg-type]
    np.testing.assert_array_equal(r["f.y1"][:, 0], 0.0)
    np.testing.assert_array_equal(r["f.y3"][:, 0], 1.0)


def test_cosim_check_lists_the_unconnected_inputs(
    fmus: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    diagram = tmp_path / "d.toml"
    diagram.write_text(
        textwrap.dedent(
            f"""\
            connections = ["c.y -> f.u"]
            [simulation]
            t_end = 1.0
            dt = 0.125
            [blocks.c]
            type = "Constant"
            value = 1.0
            [blocks.f]
            type = "FMU"
            path = "{fmus["servo"]}"
            parameters = {{ mode = 2, tau_load = 0.5 }}
            """
        )
    )
    assert cli(["check", str(diagram)]) == 0
    out = capsys.readouterr().out
    assert "unconnected input f.tau_load keeps its start value: tau_load = 0.5\n" in out
    assert "unconnected input f.q keeps its start value: q = 0.0\n" in out
    assert "unconnected input f.qd keeps its start value: qd = 0.0\n" in out


def test_a_loop_through_a_feedthrough_output_is_an_algebraic_loop(fmus: dict[str, Path]) -> None:
    d = Diagram("ft").add(Constant("c", value=1.0), FMU("f", path=str(fmus["feedthrough"])))
    d.connect("f.y3 -> f.u1").connect("c.y -> f.u2")
    with pytest.raises(DiagramError) as err:
        d.build()
    assert str(err.value) == (
        "algebraic loop (a cycle of direct-feedthrough ports): f.y3 -> f.u1 -> f.y3"
    )


def test_inputs_left_out_keep_their_start_values(fmus: dict[str, Path]) -> None:
    """Bench mode with only u connected: tau_load keeps its start value 0, so with a
    constant command the motor accelerates freely, J theta'' = N Kt i (RK4 is exact on
    a constant acceleration)."""
    d = Diagram("free").add(
        Constant("u", value=2.0, unit="N m"),
        FMU("servo", path=str(fmus["servo"]), inputs=["u"], parameters={"mode": 2}),
    )
    d.connect("u.y -> servo.u")
    assert list(d["servo"].in_ports) == ["u"]
    with d:
        r = simulate(d, 0.25, DT, engine="interpreted")
    J = 101.0**2 * 1e-4
    t = r.time
    np.testing.assert_allclose(r["servo.theta"][:, 0], 0.5 * (2.0 / J) * t**2, rtol=1e-12)


def test_instances_equal_single_instances_with_their_own_parameters(
    fmus: dict[str, Path],
) -> None:
    bandwidth = [200.0, 350.0, 500.0]
    d = Diagram("three").add(
        Sine("s", amplitude=[30.0, 20.0, 10.0], frequency=[1.0, 2.0, 3.0], unit="N m"),
        FMU(
            "servo",
            path=str(fmus["servo"]),
            inputs=["u"],
            instances=3,
            parameters={"mode": 0, "torque_bandwidth": bandwidth},
        ),
    )
    d.connect("s.y -> servo.u")
    assert d["servo"].port("tau").width == 3
    with d:
        together = simulate(d, 0.25, DT, engine="compiled")
    for i, fc in enumerate(bandwidth):
        single = Diagram("one").add(
            Sine("s", amplitude=[30.0, 20.0, 10.0][i], frequency=i + 1.0, unit="N m"),
            FMU(
                "servo",
                path=str(fmus["servo"]),
                inputs=["u"],
                parameters={"mode": 0, "torque_bandwidth": fc},
            ),
        )
        single.connect("s.y -> servo.u")
        with single:
            r = simulate(single, 0.25, DT, engine="interpreted")
        np.testing.assert_array_equal(together["servo.tau"][:, i], r["servo.tau"][:, 0])
        assert np.ptp(r["servo.tau"]) > 5.0


def test_vector_ports_carry_the_listed_variables(fmus: dict[str, Path]) -> None:
    """ports = {cmd = ["u", "tau_load"]}: one 2-wide input port, two instances make it
    4 wide (instance i at [2i, 2i + 2)); ports = {angle = ["theta"]} renames a variable."""
    block = FMU(
        "servo",
        path=str(fmus["servo"]),
        ports={"cmd": ["u", "tau_load"], "angle": ["theta"]},
        outputs=["tau", "omega"],
        instances=2,
        parameters={"mode": 2},
    )
    assert [(p.name, p.width, p.unit) for p in block.in_ports.values()] == [
        ("cmd", 4, "N m"),
        ("q", 2, "rad"),
        ("qd", 2, "rad/s"),
    ]
    assert [(p.name, p.width, p.feedthrough) for p in block.out_ports.values()] == [
        ("tau", 2, True),
        ("angle", 2, False),
        ("omega", 2, False),
    ]
    d = Diagram("vec").add(
        Constant("c", value=[1.0, 0.0, -1.0, 0.5], unit="N m"),
        Constant("z", value=[0.0, 0.0], unit="rad"),
        Constant("zd", value=[0.0, 0.0], unit="rad/s"),
        block,
    )
    d.connect("c.y -> servo.cmd").connect("z.y -> servo.q").connect("zd.y -> servo.qd")
    with d:
        r = simulate(d, 0.125, DT, engine="interpreted")
    J = 101.0**2 * 1e-4
    t = r.time[-1]
    # J theta'' = u - tau_load: 1 and -1.5 N m
    np.testing.assert_allclose(r["servo.angle"][-1], [0.5 * t**2 / J, -0.75 * t**2 / J])
    np.testing.assert_allclose(r["servo.omega"][-1], [t / J, -1.5 * t / J])
    np.testing.assert_allclose(r["servo.tau"][-1], [1.0, -1.0], rtol=1e-15)  # tau = u


def test_units_come_from_the_model_description() -> None:
    assert fmi_unit("N.m") == "N m"
    assert fmi_unit("kg.m2") == "kg m^2"
    assert fmi_unit("N.m.s/rad") == "N m s/rad"
    assert fmi_unit("m/s2") == "m/s^2"
    assert fmi_unit("") is None
    assert port_name("tau[1]") == "tau_1"
    assert port_name("a.b") == "a_b"


def test_a_unit_mismatch_names_the_ports(fmus: dict[str, Path]) -> None:
    d = Diagram("units").add(
        Sine("s", unit="rad"), FMU("servo", path=str(fmus["servo"]), inputs=["u"])
    )
    d.connect("s.y -> servo.u")
    with pytest.raises(DiagramError) as err:
        d.build()
    assert str(err.value) == "unit mismatch: 's.y' is in 'rad' but 'servo.u' expects 'N m'"


# ---------------------------------------------------------------------------- checkpoints


@pytest.mark.parametrize(
    ("engine", "build"),
    [("interpreted", "servo"), ("compiled", "servo"), ("compiled", "servo_fmi3")],
)
def test_a_rollback_replays_bit_for_bit(fmus: dict[str, Path], engine: str, build: str) -> None:
    """Run.save_state in the middle (fmi2GetFMUstate + serialize; FMI 3.0 the same), run
    on, restore (deserialize + SetFMUstate), run again: the same samples bit for bit."""
    with _servo_loop(fmus[build], "linear") as d:
        whole = simulate(d, 0.25, DT, engine=engine)  # type: ignore[arg-type]
        with Run(d, 0.25, DT, engine=engine) as run:  # type: ignore[arg-type]
            run.step(100)
            snap = run.save_state()
            first = run.step().results()
            run.restore(snap)
            again = run.step().results()
    assert np.ptp(whole["servo.theta"][100:]) > 0.05
    np.testing.assert_array_equal(first.data, whole.data)
    np.testing.assert_array_equal(again.data, whole.data)


def test_a_batch_refuses_fmu_blocks(fmus: dict[str, Path]) -> None:
    """A batch stacks the members' P and x; an FMU's state is its instance's."""
    from cosim.core.batch import simulate_batch

    with _servo_loop(fmus["servo"]) as d, pytest.raises(InputError) as err:
        simulate_batch(d, [{}, {}], 16 * DT, DT)
    assert str(err.value) == (
        "a batch stacks the blocks' parameters and states; these blocks keep their state "
        "outside them (an FMU instance): servo"
    )


def test_an_fmu_that_cannot_save_its_state_refuses_a_checkpoint(fmus: dict[str, Path]) -> None:
    with _servo_loop(fmus["servo"]) as d:
        d["servo"].can_get_state = False  # as an FMU with canGetAndSetFMUstate="false"
        with Run(d, 0.25, DT, engine="interpreted") as run, pytest.raises(InputError) as err:
            run.step(10).save_state()
    assert str(err.value) == (
        f"block 'servo': {fmus['servo'].name} cannot get and set its state "
        "(canGetAndSetFMUstate is false): a run with it cannot be checkpointed"
    )


# ---------------------------------------------------------------------------- failures


@pytest.mark.parametrize("engine", ENGINES)
def test_an_error_stops_the_run_naming_function_time_and_message(
    fmus: dict[str, Path], engine: str
) -> None:
    d = Diagram("faulty").add(
        Constant("c", value=2.0),
        FMU("f", path=str(fmus["faulty"]), parameters={"fail_status": 3}),
    )
    d.connect("c.y -> f.u")
    with d:
        with pytest.raises(SimulationError) as err:
            simulate(d, 1.0, 0.125, engine=engine)  # type: ignore[arg-type]
        assert str(err.value) == (
            "block 'f' failed in advance: fmi2DoStep returned Error at t = 0.5 s: faulty: "
            "doStep at t = 0.5 s failed on purpose (t >= t_fail = 0.5 s) at tick 4 "
            "(t = 0.5 s); 5 samples kept"
        )
        r = err.value.result
        assert not r.complete
        np.testing.assert_array_equal(r["f.y"][:, 0], [0.0, 0.25, 0.5, 0.75, 1.0])
        # the instance is reset for the next run, which fails at the same point again
        with pytest.raises(SimulationError, match="at tick 4"):
            simulate(d, 1.0, 0.125, engine=engine)  # type: ignore[arg-type]


@pytest.mark.parametrize("engine", ENGINES)
def test_a_termination_request_ends_the_run_normally_where_fmpy_ends_it(
    fmus: dict[str, Path], engine: str
) -> None:
    """fmi2Discard with fmi2Terminated at t_fail: fmpy's simulate_fmu stops there (its
    last sample at fmi2LastSuccessfulTime, t_fail) without an error; so does the block: the
    results are complete up to that time, equal to fmpy's, and say which FMU ended the
    run. A rerun ends at the same point again."""
    from fmpy import simulate_fmu

    u, t_fail = 2.0, 0.375
    reference = simulate_fmu(
        str(fmus["faulty"]),
        stop_time=1.0,
        output_interval=DT * 128,
        start_values={"u": u, "t_fail": t_fail},
        output=["y"],
        fmi_type="CoSimulation",
    )
    d = Diagram("faulty").add(
        Constant("c", value=u),
        FMU("f", path=str(fmus["faulty"]), parameters={"t_fail": t_fail}),
    )
    d.connect("c.y -> f.u")
    with d:
        for _ in range(2):
            r = simulate(d, 1.0, DT * 128, engine=engine)  # type: ignore[arg-type]
            assert r.complete
            # fmpy samples the last communication point twice (again when it stops)
            times, first = np.unique(reference["time"], return_index=True)
            assert times[-1] == t_fail
            np.testing.assert_array_equal(r.time, times)
            np.testing.assert_array_equal(r["f.y"][:, 0], reference["y"][first])
            stopped = r.metadata["stopped"]
            assert (stopped["block"], stopped["t"]) == ("f", t_fail)
            assert stopped["reason"] == (
                "fmi2DoStep asked to terminate the simulation at t = 0.375 s: faulty: doStep "
                "at t = 0.375 s discarded on purpose (t >= t_fail = 0.375 s)"
            )


@pytest.mark.parametrize("engine", ENGINES)
def test_fmi3s_terminate_simulation_ends_the_run_as_fmi2s_terminated(
    fmus: dict[str, Path], engine: str
) -> None:
    """The FMI 3.0 build of faulty returns fmi3Discard with terminateSimulation at
    t_fail: the run ends there normally, with the FMI 2.0 build's samples (which equal
    fmpy's, above)."""
    runs = []
    for path in (fmus["faulty"], fmus["faulty_fmi3"]):
        d = Diagram("faulty").add(
            Constant("c", value=2.0), FMU("f", path=str(path), parameters={"t_fail": 0.375})
        )
        d.connect("c.y -> f.u")
        with d:
            runs.append(simulate(d, 1.0, 0.125, engine=engine))  # type: ignore[arg-type]
    fmi2, fmi3 = runs
    assert fmi3.complete
    assert fmi3.time[-1] == 0.375
    np.testing.assert_array_equal(fmi3.data, fmi2.data)
    assert fmi3.metadata["stopped"]["reason"].startswith(
        "fmi3DoStep asked to terminate the simulation at t = 0.375 s"
    )


def test_the_cli_run_ends_with_exit_0_and_says_which_fmu_ended_it(
    fmus: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    diagram = tmp_path / "d.toml"
    diagram.write_text(_fmu_diagram(fmus["faulty"], "parameters = { t_fail = 0.5 }\n"))
    out = tmp_path / "run"
    assert cli(["run", str(diagram), "--out", str(out), "--no-plot"]) == 0
    printed = capsys.readouterr().out
    assert (
        "stopped   block 'f' ended the run at t = 0.5 s: fmi2DoStep asked to terminate the "
        "simulation at t = 0.5 s: faulty: doStep at t = 0.5 s discarded on purpose"
    ) in printed
    from cosim.core.results import Results

    saved = Results.load(out / "d.npz")
    assert saved.complete
    assert saved.time[-1] == 0.5
    assert saved.metadata["stopped"]["block"] == "f"


def test_the_fmus_warnings_are_logged_and_its_messages_kept_per_instance(
    fmus: dict[str, Path], caplog: pytest.LogCaptureFixture
) -> None:
    """The logger callback the FMU calls (fmi2CallbackLogger, through the C function
    pointer of the callbacks structure) routes each instance's messages by its
    componentEnvironment: a Warning goes to the logger cosim.fmu, and the block keeps
    the last messages of every instance for its error messages."""
    import ctypes

    d = Diagram("two").add(
        Constant("c", value=[1.0, 2.0], unit="N m"),
        FMU("servo", path=str(fmus["servo"]), inputs=["u"], instances=2),
    )
    d.connect("c.y -> servo.u")
    with d:
        d.open()
        block = d["servo"]
        library = block._lib
        _, key = library._instances[block._inst[1]]
        logger = ctypes.cast(library._callbacks.logger, ctypes.c_void_p).value
        call = ctypes.CFUNCTYPE(
            None, ctypes.c_void_p, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_char_p
        )(logger)
        with caplog.at_level("WARNING", logger="cosim.fmu"):
            call(key, b"servo[1]", 1, b"logStatusWarning", b"servo: odd but fine")
        assert [r.getMessage() for r in caplog.records] == ["block 'servo[1]': servo: odd but fine"]
        assert block._last_message(1) == "servo: odd but fine"
        assert block._last_message(0) == ""
        assert library.messages == []  # nothing went to the library's shared list


def test_a_run_after_the_diagram_closed_stops_instead_of_calling_freed_instances(
    fmus: dict[str, Path],
) -> None:
    d = _servo_loop(fmus["servo"])
    run = Run(d, 0.25, DT, engine="interpreted")
    run.step(3)
    d.close()
    with pytest.raises(SimulationError) as err:
        run.step(1)
    assert str(err.value) == (
        "block 'servo' failed in outputs: the FMU instance was freed (the diagram was "
        f"closed) at t = {3 * DT:.9g} s at tick 3 (t = {3 * DT:.9g} s); 3 samples kept"
    )


def test_bad_parameters_are_one_line_naming_the_key(fmus: dict[str, Path]) -> None:
    servo = str(fmus["servo"])
    cases = [
        (
            {"parameters": {"gear_ration": 50}},
            "servo.parameters: servo.fmu has no variable 'gear_ration'; close: 'gear_ratio', "
            "'gear_damping', 'gear_stiffness'",
        ),
        (
            {"inputs": ["u", "tau_lod"]},
            "servo.inputs: servo.fmu has no variable 'tau_lod'; close: 'tau_load', 'tau'",
        ),
        ({"outputs": ["tau", "u"]}, "servo.outputs: variable 'u' is an input, not an output"),
        (
            {"inputs": ["mode"]},
            "servo.inputs: variable 'mode' is a parameter, not an input (set it in parameters)",
        ),
        (
            {"parameters": {"tau": 1.0}},
            "servo.parameters.tau: variable 'tau' is an output: only parameters and inputs "
            "take values",
        ),
        ({"parameters": {"mode": 1.5}}, "servo.parameters.mode: must be an integer, got 1.5"),
        (
            {"parameters": {"gear_ratio": [1.0, 2.0]}},
            "servo.parameters.gear_ratio: must be a value (one per instance), got 2 values",
        ),
        (
            {"ports": {"both": ["u", "tau"]}},
            "servo.ports.both: mixes inputs and outputs",
        ),
        (
            {"ports": {"x": ["u"], "y": ["u"]}},
            "servo.ports.y: variable 'u' is in ports.x already",
        ),
        ({"instances": 0}, "servo.instances: must be an integer >= 1, got 0"),
        (
            {"extrapolation": "cubic"},
            "servo.extrapolation: must be one of 'hold', 'linear', got 'cubic'",
        ),
    ]
    for kwargs, expected in cases:
        with pytest.raises(ConfigError) as err:
            FMU("servo", path=servo, **kwargs)  # type: ignore[arg-type]
        assert str(err.value) == expected
    with pytest.raises(ConfigError) as err:
        FMU("servo")
    assert str(err.value) == (
        "servo.fmu: give the FMU as path = '...fmu' or as fmu = 'name' (a shipped FMU "
        "source), exactly one of them"
    )


def _fmu_diagram(path: Path, extra: str = "") -> str:
    return (
        textwrap.dedent(
            f"""\
        connections = ["c.y -> f.u"]
        [simulation]
        t_end = 1.0
        dt = 0.125
        [blocks.c]
        type = "Constant"
        value = 1.0
        [blocks.f]
        type = "FMU"
        path = "{path}"
        """
        )
        + extra
    )


def test_bad_fmus_are_clear_errors_exit_2_and_a_failing_run_exit_1(
    fmus: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    faulty = fmus["faulty"]
    truncated = tmp_path / "truncated.fmu"
    truncated.write_bytes(faulty.read_bytes()[:1500])
    no_binary = _rezip(faulty, tmp_path / "no_binary.fmu", drop="binaries/")
    wrong_guid = _rezip(faulty, tmp_path / "wrong_guid.fmu", edit=(r'guid="[^"]*"', 'guid="{0}"'))
    me_only = fmus["me_only"]
    guid = re.search(rb'guid="([^"]*)"', zipfile.ZipFile(faulty).read("modelDescription.xml"))
    assert guid is not None
    missing = tmp_path / "missing.fmu"
    build_errors = [
        (missing, "", f"blocks.f.path: {missing}: no such file"),
        (truncated, "", f"blocks.f.path: {truncated}: corrupt zip archive (truncated: no "
         "central directory)"),
        (no_binary, "", f"blocks.f.path: {no_binary}: no binary for this platform (linux64: "
         "binaries/linux64/faulty.so is missing); the FMU has: c-code"),
        (me_only, 'interface = "cs"\n', "blocks.f.interface: me_only.fmu has no "
         "Co-Simulation interface"),
        (faulty, "parameters = { t_fial = 1.0 }\n", "blocks.f.parameters: faulty.fmu has no "
         "variable 't_fial'; close: 't_fail'"),
    ]  # fmt: skip
    for path, extra, expected in build_errors:
        diagram = tmp_path / "d.toml"
        diagram.write_text(_fmu_diagram(path, extra))
        assert cli(["run", str(diagram), "--out", str(tmp_path / "out"), "--no-plot"]) == 2
        assert capsys.readouterr().err == f"cosim: error: {diagram}: {expected}\n"
    # the GUID is checked by the binary, when it is instantiated (at the start of the run)
    diagram.write_text(_fmu_diagram(wrong_guid))
    assert cli(["run", str(diagram), "--out", str(tmp_path / "out"), "--no-plot"]) == 2
    assert capsys.readouterr().err == (
        "cosim: error: block 'f': wrong_guid.fmu: fmi2Instantiate failed: faulty expects the "
        f"GUID {guid[1].decode()}, got {{0}}\n"
    )
    # an FMU returning Error mid-run: exit 1, the results so far saved
    diagram.write_text(_fmu_diagram(faulty, "parameters = { fail_status = 3 }\n"))
    out = tmp_path / "run"
    assert cli(["run", str(diagram), "--out", str(out), "--no-plot"]) == 1
    err = capsys.readouterr().err
    assert err == (
        "cosim: error: block 'f' failed in advance: fmi2DoStep returned Error at t = 0.5 s: "
        "faulty: doStep at t = 0.5 s failed on purpose (t >= t_fail = 0.5 s) at tick 4 "
        "(t = 0.5 s); 5 samples kept\n"
    )
    from cosim.core.results import Results

    saved = Results.load(out / "d.npz")
    assert not saved.complete
    np.testing.assert_array_equal(saved["f.y"][:, 0], [0.0, 0.125, 0.25, 0.375, 0.5])


def test_a_file_diagram_names_shipped_fmus_by_their_source(fmus: dict[str, Path]) -> None:
    """fmu = "feedthrough" builds fmus/feedthrough on demand (cosim.fmu.build)."""
    d = loads_diagram(
        textwrap.dedent(
            """\
            connections = ["a.y -> f.u1", "b.y -> f.u2"]
            [blocks.a]
            type = "Constant"
            value = 1.0
            [blocks.b]
            type = "Constant"
            value = 2.0
            [blocks.f]
            type = "FMU"
            fmu = "feedthrough"
            """
        )
    )
    with d:
        r = simulate(d, 0.5, 0.125, engine="interpreted")
    np.testing.assert_array_equal(r["f.y3"][:, 0], 3.0)
    np.testing.assert_allclose(r["f.y2"][:, 0], np.arange(5) * 0.125)


# ---------------------------------------------------------------------------- memory, cache


@pytest.mark.slow
def test_a_thousand_open_run_close_cycles_stay_within_a_memory_bound(
    fmus: dict[str, Path],
) -> None:
    """1,000 cycles of a diagram (instantiate in open, a 20-tick run, free in close): the
    same result every cycle, every instance freed (the library's table of live instances
    is empty after each close), and the resident memory grows by less than 4 MB. Measured
    here: ~1 MB, as much as the same cycles of a diagram without an FMU (the master's
    own allocations); unpacking or loading the FMU again per cycle would take ~20 MB."""
    import psutil

    from cosim.blocks.fmu import _load

    d = _servo_loop(fmus["servo"])
    block = d["servo"]
    library = _load(block.file, block.desc)
    process = psutil.Process()
    live = []

    def cycle() -> float:
        with d:
            r = simulate(d, 20 * DT, DT, engine="interpreted", record=["servo.theta"])
        live.append(len(library._instances) + len(library._sinks))
        return float(r["servo.theta"][-1, 0])

    first = [cycle() for _ in range(50)]  # warm-up: caches, the allocator's pools
    gc.collect()
    before = process.memory_info().rss
    values = [cycle() for _ in range(1000)]
    gc.collect()
    growth = process.memory_info().rss - before
    assert first[0] > 0.0
    assert values == [first[0]] * 1000  # every cycle the same run
    assert set(live) == {0}
    assert growth < 4 * 2**20, f"RSS grew by {growth / 2**20:.2f} MB"


def test_a_cached_compiled_fmu_loop_runs_in_another_process(
    fmus: dict[str, Path], tmp_path: Path
) -> None:
    """The function addresses are runtime values, not constants of the machine code: a
    loop compiled and cached by one process runs in a second one (another load address)
    from numba's cache, with the same results."""
    script = textwrap.dedent(
        f"""\
        import hashlib, sys
        sys.path.insert(0, {str(Path(__file__).resolve().parents[2])!r})
        from tests.blocks.test_fmu_block import _servo_loop
        from pathlib import Path
        from cosim.core import compiled
        from cosim.core.master import simulate
        with _servo_loop(Path({str(fmus["servo"])!r})) as d:
            r = simulate(d, 0.25, 2.0**-10, engine="compiled")
        (loop,) = compiled._loaded.values()
        hits = sum(loop.fn.stats.cache_hits.values())
        print(hashlib.sha256(r.data.tobytes()).hexdigest(), hits)
        """
    )
    env = {**__import__("os").environ, "COSIM_CACHE_DIR": str(tmp_path / "cache")}
    runs = [
        subprocess.run(
            [sys.executable, "-c", script], capture_output=True, text=True, env=env, check=True
        ).stdout.split()
        for _ in range(2)
    ]
    assert runs[0][0] == runs[1][0]
    assert (runs[0][1], runs[1][1]) == ("0", "1")  # compiled, then loaded from the cache
    with _servo_loop(fmus["servo"]) as d:
        here = simulate(d, 0.25, DT, engine="interpreted")
    import hashlib

    assert hashlib.sha256(here.data.tobytes()).hexdigest() == runs[0][0]


def test_the_folders_of_dead_processes_are_removed(tmp_path: Path) -> None:
    from cosim.blocks.fmu import remove_stale_folders

    dead = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"],
        capture_output=True,
        text=True,
        check=True,
    )
    pid = int(dead.stdout)
    stale = tmp_path / f"cosim-fmu-pid{pid}-abc"
    (stale / "binaries").mkdir(parents=True)
    (stale / "binaries" / "x.so").write_bytes(b"x")
    mine = tmp_path / f"cosim-fmu-pid{os.getpid()}-def"
    mine.mkdir()
    other = tmp_path / "cosim-fmu-servo-ghi"  # fmu.build's folders: no pid, left alone
    other.mkdir()
    assert remove_stale_folders(str(tmp_path)) == [stale]
    assert not stale.exists()
    assert mine.is_dir()
    assert other.is_dir()
