"""``type = "Subsystem"`` in diagram files: servo_step.toml used as a block equals its
blocks written inline (bit for bit, both engines), ``--set sub.inner.param`` reaches an
inner block, and a bad subsystem table is one error naming the file and the key."""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np
import pytest

from cosim.cli import main as cli
from cosim.config import load_diagram, loads_diagram
from cosim.core.master import simulate
from cosim.errors import ConfigError

SERVO_STEP = Path(__file__).parents[2] / "models" / "diagrams" / "servo_step.toml"

PARENT = """\
connections = ["axis.theta -> g.u"]
[simulation]
t_end = 0.25
dt = 0.0009765625
[blocks.axis]
type = "Subsystem"
diagram = "{diagram}"
outputs = {{ theta = "servo.theta" }}
{extra}
[blocks.g]
type = "Gain"
k = 2.0
"""


def parent(tmp_path: Path, extra: str = "", diagram: str = str(SERVO_STEP)) -> Path:
    path = tmp_path / "bench.toml"
    path.write_text(PARENT.format(diagram=diagram, extra=extra))
    return path


def inline(kp: float = 1691.24) -> str:
    """servo_step.toml's blocks under the flat names, then the parent's gain."""
    return textwrap.dedent(
        f"""\
        connections = [
          "axis__ref.y -> axis__pid.ref",
          "axis__servo.theta -> axis__pid.meas",
          "axis__pid.u -> axis__servo.u",
          "axis__load.y -> axis__servo.tau_load",
          "axis__servo.theta -> g.u",
        ]
        [simulation]
        t_end = 0.25
        dt = 0.0009765625
        [blocks.axis__ref]
        type = "Step"
        time = 0.1
        after = 0.1
        unit = "rad"
        [blocks.axis__pid]
        type = "PID"
        kp = {kp}
        ki = 6248.50
        kd = 57.2196
        tf = 0.00169165
        unit = "N m"
        [blocks.axis__servo]
        type = "ServoPlant"
        mode = "bench"
        gear_ratio = 101.0
        rotor_inertia = 1.0e-4
        motor_viscous = 1.0e-4
        torque_constant = 0.11
        [blocks.axis__load]
        type = "Constant"
        value = 0.0
        unit = "N m"
        [blocks.g]
        type = "Gain"
        k = 2.0
        """
    )


@pytest.mark.parametrize("engine", ["interpreted", "compiled"])
def test_a_subsystem_file_equals_its_blocks_inline_bit_for_bit(tmp_path: Path, engine: str) -> None:
    sub = simulate(load_diagram(parent(tmp_path)), engine=engine)
    ref = simulate(loads_diagram(inline()), engine=engine)
    assert sub.names == ref.names
    np.testing.assert_array_equal(sub.data, ref.data)
    theta = sub["axis__servo.theta"][:, 0]
    assert theta[-1] == pytest.approx(0.1, abs=0.02)  # the step response settles near 0.1 rad
    assert sub.metadata["engine"] == engine


def test_an_inner_parameter_is_overridden_by_set_or_by_the_table(tmp_path: Path) -> None:
    ref = simulate(loads_diagram(inline(kp=900.0)), engine="interpreted")
    by_cli = simulate(load_diagram(parent(tmp_path), {"axis.pid.kp": 900.0}), engine="interpreted")
    table = parent(tmp_path, extra='set = { "pid.kp" = 900.0 }')
    by_table = simulate(load_diagram(table), engine="interpreted")
    default = simulate(load_diagram(parent(tmp_path)), engine="interpreted")
    np.testing.assert_array_equal(by_cli.data, ref.data)
    np.testing.assert_array_equal(by_table.data, ref.data)
    assert not np.array_equal(default.data, ref.data)


def test_a_relative_diagram_path_is_relative_to_the_parent_file(tmp_path: Path) -> None:
    (tmp_path / "inner").mkdir()
    (tmp_path / "inner" / "servo.toml").write_text(SERVO_STEP.read_text())
    d = load_diagram(parent(tmp_path / "inner", diagram="servo.toml"))
    assert "axis__servo" in d.blocks


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        ("rate = 2", "blocks.axis.rate: unknown key"),
        ("inputs = { ref = 3 }", "blocks.axis.inputs.ref: must be an inner input"),
        ("set = { kp = 1.0 }", "blocks.axis.set.kp: must be an inner 'block.parameter'"),
        (
            'inputs = { ref = "pid.reff" }',
            "blocks.axis: subsystem 'axis': input 'ref' -> 'pid.reff': block 'pid' has no "
            "port 'reff' (did you mean 'ref'?)",
        ),
        (
            'inputs = { ref = "pid.ref" }',
            "blocks.axis: subsystem 'axis': input 'ref' -> 'pid.ref': that input is already "
            "connected inside the subsystem",
        ),
    ],
)
def test_a_bad_subsystem_table_is_one_error_naming_the_file_and_key(
    tmp_path: Path, extra: str, message: str
) -> None:
    path = parent(tmp_path, extra=extra)
    with pytest.raises(ConfigError) as info:
        load_diagram(path)
    text = str(info.value)
    assert text.startswith(f"{path}: {message}")
    assert "\n" not in text


def test_a_missing_or_self_containing_diagram_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    missing = parent(tmp_path, diagram="nowhere.toml")
    with pytest.raises(ConfigError, match=r"blocks\.axis\.diagram: no such diagram file"):
        load_diagram(missing)
    me = tmp_path / "me.toml"
    me.write_text(PARENT.format(diagram="me.toml", extra=""))
    with pytest.raises(
        ConfigError, match=r"blocks\.axis\.diagram: subsystem .axis. contains itself"
    ):
        load_diagram(me)
    assert cli(["run", str(me), "--no-plot", "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "contains itself" in err
    assert "Traceback" not in err


def test_a_misspelt_subsystem_type_is_suggested(tmp_path: Path) -> None:
    path = tmp_path / "d.toml"
    path.write_text('[blocks.a]\ntype = "SubSystem"\ndiagram = "x.toml"\n')
    with pytest.raises(ConfigError) as info:
        load_diagram(path)
    assert str(info.value) == (
        f"{path}: blocks.a: unknown block type 'SubSystem' (did you mean 'Subsystem'?)"
    )
    path.write_text('[blocks.a]\ntype = "Xyzzy"\n')
    with pytest.raises(
        ConfigError, match=r", or Subsystem \(another diagram file as a block\); a type"
    ):
        load_diagram(path)
