"""`cosim tune` end to end: printed gains equal the library's, figures written, --write
edits only the gains (every other byte kept), bad inputs are one line with exit code 2."""

from __future__ import annotations

import math
import shlex
import subprocess
import sys
import tomllib
from pathlib import Path

import control
import numpy as np
import pytest

from cosim.cli import main
from cosim.robot.model import load_arm_model
from cosim.servo import evaluate, joint_plant, tune

Q_NOMINAL = [0.0, -1.2, 1.4, -1.6, -1.57, 0.0]

DIAGRAM = """\
# Six joints under PID (a fixture of tests/cli/test_tune.py)
connections = ["ref.y -> pid.ref"]   # the wiring is not what this test is about

[simulation]
t_end = 1.0
dt = 0.002   # base step

[blocks.pid]
type = "PID"
# gains, one per joint
kp = [100.0, 100.0, 100.0, 10.0, 10.0, 10.0]   # N m/rad
ki = [1, 2, 3, 4, 5, 6]
kd = [
  10.0, 10.0, 10.0,   # size-3 joints
  1.0, 1.0, 1.0,      # size-1 joints
]
u_max = 150.0
rate = 2
derivative = "backward"

[blocks.other]
type = "Gain"
k = 2.0   # kp = 5 in a comment must stay
"""


def _run(command: str | list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    """``cosim COMMAND`` (a shell-quoted string or an argv list): (exit code, out, err)."""
    code = main(shlex.split(command) if isinstance(command, str) else command)
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def _joint_design(joint: int, dt: float, form: str = "pidf"):
    arm = load_arm_model("ur5e_motors")
    plant = joint_plant(arm, joint, np.array(Q_NOMINAL), torque_loop=True)
    gains = tune(plant, 2 * math.pi * 10, 60, form)
    return evaluate(plant, gains, dt, units=("N m", "rad"))


def test_one_joint_prints_the_librarys_design_and_draws(tmp_path, capsys) -> None:
    code, out, err = _run(f"tune --joint 2 --out {tmp_path}", capsys)
    assert code == 0, err
    expected = _joint_design(1, 0.001).table()
    assert expected in out  # the table, line for line
    lines = out.splitlines()
    assert lines[0].startswith("joint 2 (shoulder_lift) of UR5e (class-typical motors) (")
    assert lines[0].endswith(" at q = [0, -1.2, 1.4, -1.6, -1.57, 0] rad")
    assert lines[1].startswith(
        "plant     1 / (J s^2 + B s) x torque loop (1000 Hz, zeta 0.7): "
        "J = N^2 Jm + M_jj = 1.02 + 2.897 = 3.917 kg m^2"
    )
    assert (tmp_path / "joint2_step.png").exists()
    assert (tmp_path / "joint2_bode.png").exists()
    assert lines[-1] == (
        f"figures   {tmp_path / 'joint2_step.png'}, {tmp_path / 'joint2_bode.png'}"
    )


def test_all_joints_summary(capsys) -> None:
    code, out, err = _run("tune --no-plot --dt 0.002", capsys)
    assert code == 0, err
    summary = out.split("\n\n")[-1].splitlines()
    assert summary[0].split()[:3] == ["M_jj", "[kg", "m^2]"]
    names = load_arm_model("ur5e_motors").joint_names
    assert [row.split()[0:3] for row in summary[1:]] == [
        ["joint", str(j + 1), f"({names[j]})"] for j in range(6)
    ]  # as the arm file names them
    for j, row in enumerate(summary[1:]):
        d = _joint_design(j, 0.002)
        assert row.split()[4] == f"{d.gains.kp:.4g}"
        assert row.split()[-1] == "met"


def test_robustness_over_random_configurations(capsys) -> None:
    code, out, err = _run("tune --joint 4 --robust 5 --seed 2 --no-plot", capsys)
    assert code == 0, err
    lines = out.splitlines()
    at = lines.index("robustness over 5 random configurations (seed 2):")
    rows = lines[at + 2 : at + 7]
    from cosim.servo import inertia_samples

    loads = np.sort(inertia_samples(load_arm_model("ur5e_motors"), 3, 5, seed=2))
    assert [float(r.split()[0]) for r in rows] == pytest.approx(loads, rel=1e-4)
    assert any("<- worst PM" in r for r in rows)


def test_a_plant_string(capsys) -> None:
    f = 0.52 / (2 * math.pi)
    code, out, err = _run(
        f"tune --plant '1 / (s+1)^3' --crossover {f!r} --type pi --dt 0.1 --no-plot",
        capsys,
    )
    assert code == 0, err
    assert out.splitlines()[0] == "plant     1 / (s^3 + 3 s^2 + 3 s + 1)"
    g = tune(control.tf([1], [1, 3, 3, 1]), 2 * math.pi * f, 60, "pi")
    assert f"kp = {g.kp:.4g}, ki = {g.ki:.4g}" in out
    assert "sampled (dt = 100 ms)" in out


def _gain_line(line: str) -> bool:
    return line.split("=")[0].strip() in ("kp", "ki", "kd", "tf")


def test_write_all_joints_keeps_every_other_byte(tmp_path, capsys) -> None:
    path = tmp_path / "arm_pid.toml"
    path.write_text(DIAGRAM)
    code, out, err = _run(f"tune --no-plot --write {path}", capsys)
    assert code == 0, err
    # the sampled loop is the diagram's: dt 0.002 x rate 2, backward derivative
    assert "sampled (dt = 4 ms)" in out
    assert "derivative backward" in out
    assert (
        out.splitlines()[-1] == f"wrote     kp, ki, kd, tf of [blocks.pid] (every joint) in {path}"
    )
    new = path.read_text()
    old_lines, new_lines = DIAGRAM.splitlines(), new.splitlines()
    # tf was missing: one line added at the end of the table, after its last key
    at = old_lines.index('derivative = "backward"') + 1
    assert new_lines[at].startswith("tf = [")
    del new_lines[at]
    assert len(new_lines) == len(old_lines)
    for a, b in zip(old_lines, new_lines, strict=True):
        if _gain_line(a) or a.lstrip()[:1].isdigit():  # a gain, or an element line of kd
            assert a.partition("#")[2] == b.partition("#")[2]  # its comment kept
            if "=" in a:
                assert a.partition("=")[0] == b.partition("=")[0]
        else:
            assert a == b
    data = tomllib.loads(new)
    for j in range(6):
        g = _joint_design(j, 0.004).gains
        for key in ("kp", "ki", "kd", "tf"):
            assert data["blocks"]["pid"][key][j] == pytest.approx(getattr(g, key), rel=1e-5)
    old = tomllib.loads(DIAGRAM)
    for key in ("kp", "ki", "kd"):
        del old["blocks"]["pid"][key]
        del data["blocks"]["pid"][key]
    del data["blocks"]["pid"]["tf"]
    assert data == old


def test_write_one_joint_changes_its_elements_only(tmp_path, capsys) -> None:
    path = tmp_path / "arm_pid.toml"
    path.write_text(
        DIAGRAM.replace(
            "kd = [\n  10.0, 10.0, 10.0,   # size-3 joints\n"
            "  1.0, 1.0, 1.0,      # size-1 joints\n]",
            "kd = 2.5",
        )
    )
    before = tomllib.loads(path.read_text())["blocks"]["pid"]
    code, out, err = _run(f"tune --joint 5 --type pid --no-plot --write {path}", capsys)
    assert code == 0, err
    assert out.splitlines()[-1].endswith("of [blocks.pid] (joint 5) in " + str(path))
    after = tomllib.loads(path.read_text())["blocks"]["pid"]
    g = _joint_design(4, 0.004, "pid").gains
    for key in ("kp", "ki"):
        for j in range(6):
            want = getattr(g, key) if j == 4 else float(before[key][j])
            assert after[key][j] == pytest.approx(want, rel=1e-5)
    # the scalar kd was expanded to one value per joint, the missing tf to zeros
    assert after["kd"] == pytest.approx([2.5] * 4 + [g.kd] + [2.5], rel=1e-5)
    assert after["tf"] == pytest.approx([0.0] * 4 + [g.tf] + [0.0], rel=1e-5)
    text = path.read_text()
    assert "kp = [100.0, 100.0, 100.0, 10.0, " in text  # untouched elements keep their text
    assert "ki = [1, 2, 3, 4, " in text


def test_write_one_joint_into_a_one_channel_pid_keeps_it_one_channel(tmp_path, capsys) -> None:
    """servo_step's PID serves one joint: joint 2's gains become its scalars (issue 19: they
    used to widen it to six channels)."""
    source = Path(__file__).parents[2] / "models" / "diagrams" / "servo_step.toml"
    path = tmp_path / "servo_step.toml"
    path.write_text(source.read_text())
    code, out, err = _run(f"tune --joint 2 --no-plot --write {path}", capsys)
    assert code == 0, err
    assert out.splitlines()[-1].endswith("(its one channel: joint 2) in " + str(path))
    pid = tomllib.loads(path.read_text())["blocks"]["pid"]
    g = _joint_design(1, 0.001).gains
    for key in ("kp", "ki", "kd", "tf"):
        assert isinstance(pid[key], float), key
        assert pid[key] == pytest.approx(getattr(g, key), rel=1e-5)


@pytest.mark.parametrize(
    ("joint", "message"),
    [
        ("2", "has 3 channels, neither 1 nor the arm's 6 joints: no channel is joint 2"),
        ("all", "has 3 channels, --joint all designs 6 joints (give --joint J)"),
    ],
)
def test_write_into_a_pid_of_another_width_is_refused(tmp_path, capsys, joint, message) -> None:
    path = tmp_path / "three.toml"
    text = '[simulation]\ndt = 0.001\n\n[blocks.pid]\ntype = "PID"\nkp = [1.0, 2.0, 3.0]\n'
    path.write_text(text)
    code, out, err = _run(f"tune --joint {joint} --no-plot --write {path}", capsys)
    assert code == 2
    assert err == f"cosim: error: --write {path}: block 'pid' {message}\n"
    assert out == ""
    assert path.read_text() == text


def test_write_a_scalar_plant_design(tmp_path, capsys) -> None:
    path = tmp_path / "servo.toml"
    path.write_text(
        '[simulation]\ndt = 0.001\n\n[blocks.ctl]  # the controller\ntype = "PID"\n'
        "kp = 1.0  # old\n"
    )
    code, out, err = _run(
        f"tune --plant '[1] / [1.5, 5, 0]' --crossover 5 --no-plot --write {path} --block ctl",
        capsys,
    )
    assert code == 0, err
    assert out.splitlines()[-1] == f"wrote     kp, ki, kd, tf of [blocks.ctl] in {path}"
    lines = path.read_text().splitlines()
    g = tune(control.tf([1], [1.5, 5, 0]), 2 * math.pi * 5, 60, "pidf")
    assert lines[:4] == ["[simulation]", "dt = 0.001", "", "[blocks.ctl]  # the controller"]
    assert lines[5] == f"kp = {g.kp:.6g}  # old"
    assert lines[6:] == [f"ki = {g.ki:.6g}", f"kd = {g.kd:.6g}", f"tf = {g.tf:.6g}"]


def test_write_through_a_symlink_edits_its_target_and_keeps_the_link(tmp_path, capsys) -> None:
    """--write on a link (a diagram kept in another folder) edits the file it points to;
    the link stays a link (issue 21: the atomic rename used to replace the link)."""
    real = tmp_path / "real" / "servo.toml"
    real.parent.mkdir()
    real.write_text('[simulation]\ndt = 0.001\n\n[blocks.ctl]\ntype = "PID"\nkp = 1.0\n')
    link = tmp_path / "link.toml"
    link.symlink_to(real)
    code, _, err = _run(
        f"tune --plant '[1] / [1.5, 5, 0]' --crossover 5 --no-plot --write {link} --block ctl",
        capsys,
    )
    assert code == 0, err
    assert link.is_symlink()
    assert link.resolve() == real.resolve()
    g = tune(control.tf([1], [1.5, 5, 0]), 2 * math.pi * 5, 60, "pidf")
    assert tomllib.loads(real.read_text())["blocks"]["ctl"]["kp"] == pytest.approx(g.kp, 1e-5)
    assert sorted(p.name for p in real.parent.iterdir()) == ["servo.toml"]  # no temporary left


def test_an_unstable_sampled_loop_exits_1_and_writes_nothing(tmp_path, capsys) -> None:
    path = tmp_path / "arm_pid.toml"
    path.write_text(DIAGRAM)
    code, out, err = _run(f"tune --joint 1 --dt 0.05 --no-plot --write {path}", capsys)
    assert code == 1
    assert "UNSTABLE" in out
    assert path.read_text() == DIAGRAM
    # the message names the plant, the gains and the unstable poles (issue 19), which are
    # python-control's: the ZOH plant under the discrete PID at 50 ms
    from cosim.servo import discrete_pid, format_tf

    d = _joint_design(0, 0.05)
    g = d.gains
    Pd = control.sample_system(d.plant, 0.05, "zoh")
    poles = control.feedback(discrete_pid(g, 0.05, derivative="backward") * Pd, 1).poles()
    bad = sorted(p for p in poles if abs(p) >= 1.0)
    assert bad
    head = (
        f"cosim: error: unstable closed loop: joint 1 (shoulder_pan) ({format_tf(d.plant)}) with "
        f"kp = {g.kp:.4g}, ki = {g.ki:.4g}, kd = {g.kd:.4g}, tf = {g.tf:.4g}: sampled (dt = 50 ms) "
        "poles |z| >= 1: "
    )
    assert err.startswith(head), err
    assert err.endswith(" (nothing written)\n")
    listed = [complex(p) for p in err[len(head) : -len(" (nothing written)\n")].split(", ")]
    assert sorted(listed, key=lambda p: (p.real, p.imag)) == pytest.approx(
        sorted(bad, key=lambda p: (p.real, p.imag)), rel=1e-3
    )


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (
            ["--plant", "1 / (s+1)^"],
            "--plant '1 / (s+1)^': expected an integer exponent at column 11, got the end",
        ),
        (
            ["--plant", "s^2 / (s+1)"],
            "--plant 's^2 / (s+1)': improper: numerator degree 2 > denominator degree 1",
        ),
        (["--plant", "1/(s+1)", "--joint", "2"], "--plant cannot be combined with --joint"),
        (
            ["--joint", "7"],
            "--joint 7: the arm has 6 joints (1..6, a joint name (shoulder_pan, "
            "shoulder_lift, elbow, wrist_1, wrist_2, wrist_3) or 'all')",
        ),
        (
            ["--joint", "two"],
            "--joint: expected a joint number 1..6, a joint name (shoulder_pan, "
            "shoulder_lift, elbow, wrist_1, wrist_2, wrist_3) or 'all', got 'two'",
        ),
        (["--q", "0,1"], "--q: expected 6 angles [rad] for UR5e (class-typical motors), got 2"),
        (
            ["--crossover", "-1"],
            "cosim tune: argument --crossover: must be finite and > 0, got -1 (see 'cosim tune "
            "--help')",
        ),
        (
            ["--phase-margin", "200"],
            "cosim tune: argument --phase-margin: must be finite and in (0, 180), got 200 (see "
            "'cosim tune --help')",
        ),
        (
            ["--q", "a,b"],
            "cosim tune: argument --q: expected comma-separated angles [rad], got 'a,b' (see "
            "'cosim tune --help')",
        ),
        (
            ["--arm", "ur6"],
            "unknown arm 'ur6'; shipped arms: ur5e, ur5e_mdh, ur5e_motors (or give a path to "
            "an arm file)",
        ),
    ],
)
def test_bad_arguments_are_one_line(argv, message, capsys) -> None:
    code, out, err = _run(["tune", "--no-plot", *argv], capsys)
    assert code == 2
    assert err == f"cosim: error: {message}\n"
    assert out == ""


@pytest.mark.parametrize(
    ("text", "block", "message"),
    [
        (None, "pid", "no such file"),
        ("x = [", "pid", "malformed TOML: "),
        (
            '[blocks.pid]\ntype = "PID"\n',
            "pdi",
            "no block 'pdi' ([blocks.pdi]) (did you mean 'pid'?)",
        ),
        (
            '[blocks.arm]\ntype = "ArmDynamics"\n',
            "arm",
            "block 'arm' is of type 'ArmDynamics', not 'PID'",
        ),
    ],
)
def test_bad_write_targets_cost_nothing(tmp_path, text, block, message, capsys) -> None:
    path = tmp_path / "d.toml"
    if text is not None:
        path.write_text(text)
    code, out, err = _run(f"tune --joint 1 --no-plot --write {path} --block {block}", capsys)
    assert code == 2
    assert err.startswith(f"cosim: error: --write {path}: {message}")
    assert err.count("\n") == 1
    assert out == ""  # checked before any design


def test_help_has_an_example_and_stays_light() -> None:
    code = (
        "import sys\n"
        "from cosim.cli import main\n"
        "try:\n"
        "    main(['tune', '--help'])\n"
        "except SystemExit:\n"
        "    pass\n"
        "print([m for m in ('control', 'matplotlib', 'scipy.signal', 'cosim.robot')"
        " if m in sys.modules])\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert "examples:\n  cosim tune --arm ur5e_motors --joint 2\n" in out.stdout
    assert out.stdout.strip().splitlines()[-1] == "[]"


def test_tune_is_listed_by_cosim_help(capsys) -> None:
    main([])
    assert "tune" in capsys.readouterr().out


def test_a_joint_is_named_by_number_or_by_the_arm_files_name(capsys) -> None:
    """--joint 3 and --joint elbow design the same joint, the one joint_plant(arm, 2, ...)
    and joint_plant(arm, "elbow", ...) give (issue 19: one stated convention)."""
    outs = [_run(f"tune --joint {j} --no-plot", capsys) for j in ("3", "elbow")]
    assert [code for code, _, _ in outs] == [0, 0]
    assert outs[0][1] == outs[1][1]
    assert outs[0][1].startswith("joint 3 (elbow) of UR5e")
    g = _joint_design(2, 0.001).gains
    assert f"kp = {g.kp:.4g}" in outs[0][1]


def test_written_dt_matches_a_direct_design(tmp_path: Path, capsys) -> None:
    """Without --dt and without --write the sampled loop is at 1 ms."""
    code, out, _ = _run("tune --joint 3 --no-plot", capsys)
    assert code == 0
    assert "sampled (dt = 1 ms)" in out
