"""SSP 1.0 import: a small .ssp (SystemStructure.ssd, an .ssv file, two of our FMUs) runs
as a diagram equal to the TOML diagram that says the same, equals fmpy's own SSP master
(fmpy.ssp.simulation.simulate_ssp, a Jacobi master) bit for bit under the Jacobi scheme,
and what the importer cannot express is one error naming the element."""

from __future__ import annotations

import shutil
import textwrap
import zipfile
from pathlib import Path

import numpy as np
import pytest

from cosim.cli import main as cli
from cosim.config import load_diagram, loads_diagram
from cosim.core.master import simulate
from cosim.errors import ConfigError

DT = 2.0**-10
HEAD = """<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription version="1.0" name="spring_bench"
  xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"
  xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"
  xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues">
"""
# the servo on a bench (mode 2) under a constant command u = 1 N m (a start value), its
# load a torsion spring computed by a second FMU: tau_load = y3 = u1 + u2 = theta
SERVO = """\
      <ssd:Component name="servo" source="{servo}" type="application/x-fmu-sharedlibrary">
        <ssd:Connectors>
          <ssd:Connector name="tau_load" kind="input"><ssc:Real unit="N.m"/></ssd:Connector>
          <ssd:Connector name="theta" kind="output"><ssc:Real unit="rad"/></ssd:Connector>
          <ssd:Connector name="omega" kind="output"/>
          <ssd:Connector name="u" kind="parameter"/>
        </ssd:Connectors>
        <ssd:ParameterBindings>
          <ssd:ParameterBinding>
            <ssd:ParameterValues>
              <ssv:ParameterSet version="1.0" name="servo">
                <ssv:Parameters>
                  <ssv:Parameter name="mode"><ssv:Integer value="2"/></ssv:Parameter>
                  <ssv:Parameter name="u"><ssv:Real value="1.0"/></ssv:Parameter>
{extra}                </ssv:Parameters>
              </ssv:ParameterSet>
            </ssd:ParameterValues>
          </ssd:ParameterBinding>
          <ssd:ParameterBinding source="{ssv}"/>
        </ssd:ParameterBindings>
      </ssd:Component>
"""
SPRING = """\
      <ssd:Component name="spring" source="{spring}">
        <ssd:Connectors>
          <ssd:Connector name="u1" kind="input"/>
          <ssd:Connector name="y3" kind="output"/>
        </ssd:Connectors>
      </ssd:Component>
"""
CONNECTIONS = """\
    <ssd:Connections>
      <ssd:Connection startElement="servo" startConnector="theta"
        endElement="spring" endConnector="u1"/>
      <ssd:Connection startElement="spring" startConnector="y3"
        endElement="servo" endConnector="tau_load"/>
{extra}    </ssd:Connections>
"""
SSV = """<?xml version="1.0" encoding="UTF-8"?>
<ssv:ParameterSet version="1.0" name="motor"
  xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues">
  <ssv:Parameters>
    <ssv:Parameter name="motor_viscous"><ssv:Real value="0.001"/></ssv:Parameter>
  </ssv:Parameters>
</ssv:ParameterSet>
"""
SYSTEM_BINDING = """\
    <ssd:ParameterBindings>
      <ssd:ParameterBinding>
        <ssd:ParameterValues>
          <ssv:ParameterSet version="1.0" name="system">
            <ssv:Parameters>
              <ssv:Parameter name="servo.rotor_inertia"><ssv:Real value="2e-4"/></ssv:Parameter>
            </ssv:Parameters>
          </ssv:ParameterSet>
        </ssd:ParameterValues>
      </ssd:ParameterBinding>
    </ssd:ParameterBindings>
"""


def ssd(
    servo: str = "resources/servo.fmu",
    spring: str = "resources/feedthrough.fmu",
    *,
    system_connectors: str = "",
    elements: str = "",
    connections: str = "",
    parameters: str = "",
    component: str = SERVO,
    version: str = "1.0",
) -> str:
    """The spring bench's SystemStructure.ssd, with pieces added where the tests want."""
    return (
        HEAD.replace('Description version="1.0"', f'Description version="{version}"')
        + '  <ssd:System name="bench">\n'
        + system_connectors
        + SYSTEM_BINDING
        + "    <ssd:Elements>\n"
        + component.format(servo=servo, ssv="resources/motor.ssv", extra=parameters)
        + SPRING.format(spring=spring)
        + elements
        + "    </ssd:Elements>\n"
        + CONNECTIONS.format(extra=connections)
        + "  </ssd:System>\n"
        + '  <ssd:DefaultExperiment startTime="0" stopTime="0.5"/>\n'
        + "</ssd:SystemStructureDescription>\n"
    )


@pytest.fixture(scope="module")
def fmus(fmus: dict[str, Path]) -> dict[str, Path]:
    """The two FMUs the SSP packs, of the session's (tests/conftest.py)."""
    return {name: fmus[name] for name in ("servo", "feedthrough")}


@pytest.fixture(scope="module")
def ssp(fmus: dict[str, Path], tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("ssp") / "spring_bench.ssp"
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("SystemStructure.ssd", ssd())
        zf.writestr("resources/motor.ssv", SSV)
        zf.write(fmus["servo"], "resources/servo.fmu")
        zf.write(fmus["feedthrough"], "resources/feedthrough.fmu")
    return path


def _toml(fmus: dict[str, Path]) -> str:
    return textwrap.dedent(
        f"""\
        connections = ["servo.theta -> spring.u1", "spring.y3 -> servo.tau_load"]
        [simulation]
        t_end = 0.5
        dt = 0.001
        [blocks.servo]
        type = "FMU"
        path = "{fmus["servo"]}"
        inputs = ["tau_load"]
        outputs = ["theta", "omega"]
        parameters = {{ mode = 2, u = 1.0, motor_viscous = 0.001, rotor_inertia = 2e-4 }}
        [blocks.spring]
        type = "FMU"
        path = "{fmus["feedthrough"]}"
        inputs = ["u1"]
        outputs = ["y3"]
        """
    )


def test_an_ssp_runs_as_the_toml_diagram_that_says_the_same(
    ssp: Path, fmus: dict[str, Path]
) -> None:
    with load_diagram(ssp) as d:
        assert d.settings.t_end == 0.5
        assert d.settings.dt == 0.001  # the FMUs' default step (SSP 1.0 has none)
        assert d["servo"].parameters["parameters"] == {
            "mode": 2,
            "u": 1.0,
            "motor_viscous": 0.001,
            "rotor_inertia": 2e-4,
        }
        r = simulate(d, engine="interpreted")
    with loads_diagram(_toml(fmus)) as t:
        ref = simulate(t, engine="interpreted")
    assert r.names == ref.names
    np.testing.assert_array_equal(r.data, ref.data)
    # the physics: J theta'' + B theta' + theta = u = 1 (J = N^2 Jm, B = N^2 Bm), the exact
    # solution from the matrix exponential; the spring's torque lags by the coupling step
    import scipy.linalg

    J, B = 101.0**2 * 2e-4, 101.0**2 * 1e-3
    A = np.array([[0.0, 1.0, 0.0], [-1.0 / J, -B / J, 1.0 / J], [0.0, 0.0, 0.0]])
    exact = scipy.linalg.expm(A * 0.5) @ np.array([0.0, 0.0, 1.0])
    assert r["servo.theta"][-1, 0] == pytest.approx(exact[0], rel=1e-3)
    assert exact[0] > 0.01


def test_under_jacobi_it_equals_fmpys_own_ssp_master(ssp: Path) -> None:
    """fmpy's simulate_ssp: every step sets the inputs from the connectors, steps every
    FMU, reads the outputs, then copies them along the connections (the Jacobi scheme;
    its row j holds the values after step j). It ignores the SSD's parameter bindings
    and takes a parameter set instead: the same values, given that way."""
    from fmpy.ssp.simulation import simulate_ssp
    from fmpy.ssp.ssd import Parameter, ParameterSet

    n = 256
    values = {
        "servo.mode": ("Integer", 2),
        "servo.u": ("Real", 1.0),
        "servo.motor_viscous": ("Real", 0.001),
        "servo.rotor_inertia": ("Real", 2e-4),
    }
    pset = ParameterSet(name="all")
    pset.parameters = [Parameter(name=k, type=t, value=v) for k, (t, v) in values.items()]
    ref = simulate_ssp(str(ssp), stop_time=n * DT, step_size=DT, parameter_set=pset)
    assert len(ref) == n
    with load_diagram(ssp) as d:
        r = simulate(d, n * DT, DT, scheme="jacobi", engine="compiled")
    theta = r["servo.theta"][:, 0]
    assert np.ptp(theta) > 1e-3
    np.testing.assert_array_equal(theta[1:], ref["servo.theta"])
    np.testing.assert_array_equal(r["servo.omega"][1:, 0], ref["servo.omega"])
    np.testing.assert_array_equal(r["spring.y3"][1:, 0], ref["spring.y3"])


def test_cosim_run_takes_an_ssp(ssp: Path, tmp_path: Path) -> None:
    assert cli(["run", str(ssp), "--out", str(tmp_path), "--no-plot", "--t-end", "0.1"]) == 0
    from cosim.core.results import Results

    saved = Results.load(tmp_path / "spring_bench.npz")
    assert saved.complete
    assert saved["servo.theta"][-1, 0] > 0.0


def _write(tmp_path: Path, fmus: dict[str, Path], text: str) -> Path:
    """``text`` as system.ssd with its FMUs copied beside it (a source must stay in the
    .ssd file's folder): the FMUs' absolute paths in ``text`` become relative ones."""
    (tmp_path / "resources").mkdir(parents=True, exist_ok=True)
    (tmp_path / "resources" / "motor.ssv").write_text(SSV)
    for name, fmu in fmus.items():
        shutil.copyfile(fmu, tmp_path / "resources" / f"{name}.fmu")
        text = text.replace(str(fmu), f"resources/{name}.fmu")
    path = tmp_path / "system.ssd"
    path.write_text(text)
    return path


def test_what_cannot_be_expressed_is_one_error_naming_the_element(
    fmus: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    s, f = str(fmus["servo"]), str(fmus["feedthrough"])
    linear = (
        '      <ssd:Connection startElement="servo" startConnector="omega" endElement="spring" '
        'endConnector="u2"><ssc:LinearTransformation factor="2.0"/></ssd:Connection>\n'
    )
    units = SPRING.replace(
        '"u1" kind="input"/>', '"u1" kind="input"><ssc:Real unit="deg"/></ssd:Connector>'
    )
    me = SERVO.replace('type="application', 'implementation="ModelExchange" type="application')
    cases = [
        (
            ssd(s, f, elements='      <ssd:System name="inner"/>\n'),
            "system 'bench': system 'inner': has no components",
        ),
        (
            ssd(
                s, f, elements='      <ssd:SignalDictionaryReference name="bus" dictionary="d"/>\n'
            ),
            "system 'bench': signal dictionary reference 'bus': signal dictionaries are not "
            "supported",
        ),
        (
            ssd(s, f, connections=linear),
            "system 'bench': connection servo.omega -> spring.u2: LinearTransformation: "
            "transformations (unit conversions) are not supported",
        ),
        (
            ssd(s, f, component=SERVO).replace(SPRING.format(spring=f), units.format(spring=f)),
            "system 'bench': connection servo.theta -> spring.u1: connects 'rad' to 'deg': "
            "unit conversions are not supported",
        ),
        (
            ssd(
                s,
                f,
                parameters='<ssv:Parameter name="tag"><ssv:String value="x"/></ssv:Parameter>\n',
            ),
            "component 'servo': parameter binding: parameter 'tag': String values are not "
            "supported (Real, Integer and Boolean are)",
        ),
        (
            ssd(
                s,
                f,
                system_connectors='    <ssd:Connectors><ssd:Connector name="cmd" kind="input"/>'
                "</ssd:Connectors>\n",
                connections='      <ssd:Connection startConnector="cmd" endElement="spring" '
                'endConnector="u2"/>\n',
            ),
            "system 'bench': connection bench.cmd -> spring.u2: the system's input connector "
            "'cmd' has no source in cosim: connect the components directly",
        ),
        (
            ssd(s, f, component=me),
            "component 'servo': implementation 'ModelExchange': cosim co-simulates "
            "Co-Simulation FMUs",
        ),
        (ssd(s, f, version="2.0"), "SystemStructureDescription version '2.0': cosim reads SSP 1.0"),
        (ssd("missing.fmu", f), "component 'servo': no FMU 'missing.fmu'"),
    ]
    for text, expected in cases:
        path = _write(tmp_path, fmus, text)
        with pytest.raises(ConfigError) as err:
            load_diagram(path)
        assert str(err.value) == f"{path}: {expected}"
    # a binding naming no variable of the FMU: the FMU block's error, with close names
    path = _write(
        tmp_path,
        fmus,
        ssd(
            s,
            f,
            parameters='<ssv:Parameter name="gear_ration"><ssv:Real value="50"/></ssv:Parameter>\n',
        ),
    )
    assert cli(["check", str(path)]) == 2
    assert capsys.readouterr().err == (
        f"cosim: error: {path}: blocks.servo.parameters: servo.fmu has no variable "
        "'gear_ration'; close: 'gear_ratio', 'gear_damping', 'gear_stiffness'\n"
    )


# the spring inside a nested system "load", reached through its connectors angle, torque
NESTED_LOAD = """\
      <ssd:System name="load">
        <ssd:Connectors>
          <ssd:Connector name="angle" kind="input"/>
          <ssd:Connector name="torque" kind="output"/>
        </ssd:Connectors>
        <ssd:Elements>
{spring}        </ssd:Elements>
        <ssd:Connections>
          <ssd:Connection startConnector="angle" endElement="spring" endConnector="u1"/>
          <ssd:Connection startElement="spring" startConnector="y3" endConnector="torque"/>
        </ssd:Connections>
      </ssd:System>
"""
NESTED_CONNECTIONS = """\
    <ssd:Connections>
      <ssd:Connection startElement="servo" startConnector="theta"
        endElement="load" endConnector="angle"/>
      <ssd:Connection startElement="load" startConnector="torque"
        endElement="servo" endConnector="tau_load"/>
    </ssd:Connections>
"""


def nested_ssd(tmp_path: Path, fmus: dict[str, Path]) -> Path:
    """The spring bench with its spring in a nested system (the same FMUs and values)."""
    flat = ssd(str(fmus["servo"]), str(fmus["feedthrough"]))
    spring = SPRING.format(spring=str(fmus["feedthrough"]))
    text = flat.replace(spring, NESTED_LOAD.format(spring=textwrap.indent(spring, "    ")))
    text = text.replace(CONNECTIONS.format(extra=""), NESTED_CONNECTIONS)
    assert "load" in text
    return _write(tmp_path, fmus, text)


@pytest.mark.parametrize("engine", ["interpreted", "compiled"])
def test_a_nested_system_is_a_subsystem_equal_to_the_flat_system_bit_for_bit(
    fmus: dict[str, Path], tmp_path: Path, engine: str
) -> None:
    with load_diagram(nested_ssd(tmp_path, fmus)) as d:
        assert list(d.blocks) == ["servo", "load__spring"]
        assert set(d.subsystems) == {"load"}
        r = simulate(d, engine=engine)
    (tmp_path / "flat").mkdir()
    flat = _write(tmp_path / "flat", fmus, ssd(str(fmus["servo"]), str(fmus["feedthrough"])))
    with load_diagram(flat) as f:
        ref = simulate(f, engine=engine)
    assert r.names == tuple(n.replace("spring.", "load__spring.") for n in ref.names)
    np.testing.assert_array_equal(r.data, ref.data)
    assert r["servo.theta"][-1, 0] > 0.01
    assert np.ptp(r["load__spring.y3"][:, 0]) > 0.01


def test_a_nested_systems_missing_fmu_is_one_error_naming_the_nested_element(
    fmus: dict[str, Path], tmp_path: Path
) -> None:
    path = nested_ssd(tmp_path, fmus)
    path.write_text(path.read_text().replace("resources/feedthrough.fmu", "resources/none.fmu"))
    with pytest.raises(ConfigError) as info:
        load_diagram(path)
    assert str(info.value) == (
        f"{path}: system 'bench': system 'load': component 'spring': no FMU 'resources/none.fmu'"
    )


@pytest.mark.parametrize("where", ["ssd", "ssp"])
def test_a_source_outside_the_archive_or_folder_is_refused_naming_the_component(
    fmus: dict[str, Path], tmp_path: Path, where: str
) -> None:
    outside = tmp_path / "outside"
    outside.mkdir()
    shutil.copyfile(fmus["servo"], outside / "x.fmu")
    (outside / "secret.ssv").write_text(SSV)
    inside = tmp_path / "a" / "b"
    inside.mkdir(parents=True)
    ssv_binding = '<ssd:ParameterBinding source="../../outside/secret.ssv"/>'
    cases = [
        (ssd("../../outside/x.fmu"), "component 'servo': FMU source '../../outside/x.fmu'"),
        (ssd(str(outside / "x.fmu")), f"component 'servo': FMU source '{outside / 'x.fmu'}'"),
        (
            ssd().replace('<ssd:ParameterBinding source="resources/motor.ssv"/>', ssv_binding),
            "component 'servo': parameter binding '../../outside/secret.ssv': "
            "parameter file source '../../outside/secret.ssv'",
        ),
    ]
    for text, expected in cases:
        assert "outside" in text
        if where == "ssd":
            path = _write(inside, fmus, text)
        else:
            path = inside / "bench.ssp"
            with zipfile.ZipFile(path, "w") as zf:
                zf.writestr("SystemStructure.ssd", text)
                zf.writestr("resources/motor.ssv", SSV)
                zf.write(fmus["servo"], "resources/servo.fmu")
                zf.write(fmus["feedthrough"], "resources/feedthrough.fmu")
        with pytest.raises(ConfigError) as err:
            load_diagram(path)
        assert str(err.value) == f"{path}: {expected} is outside the archive"
        assert cli(["check", str(path)]) == 2
