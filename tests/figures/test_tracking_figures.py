"""The arm-tracking figures and summary: what each axes holds (lines, labels, units,
legends, the limit lines at the UR5e's torques), checked on hand-built results whose
numbers are known, and the summary against a direct numpy computation."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cosim.core.results import Results
from cosim.errors import InputError
from cosim.figures import style
from cosim.figures.tracking import (
    joint_torques,
    joint_tracking,
    pose_positions,
    run_arm,
    save_tracking_figures,
    tcp_path,
    tracking_error,
    tracking_summary,
)
from cosim.robot.kinematics import fk
from cosim.robot.model import ARMS_DIR, load_arm_model

UR5E = load_arm_model("ur5e")
N = 201


def _results(*, line: bool = False, metadata: dict | None = None, torque: str = "servo.tau"):
    """A made-up run: q_ref a smooth move, q lagging it, torques, the pose from FK."""
    t = np.linspace(0.0, 2.0, N)
    base = np.array([0.0, -1.57, 1.57, -1.57, -1.57, 0.0])
    ref = base + 0.3 * np.sin(np.outer(t, np.arange(1, 7) * 0.7))
    q = ref - 0.01 * np.outer(np.sin(3 * t), np.arange(1, 7))  # a known error
    tau = np.outer(np.cos(t), [100.0, -120.0, 60.0, 20.0, -10.0, 5.0])
    pose = fk(UR5E, q).reshape(N, 16)
    columns = {"planner.q" if not line else "line.q": ref, "arm.q": q, "arm.pose": pose,
               torque: tau}  # fmt: skip
    if line:
        columns["line.pose"] = fk(UR5E, ref).reshape(N, 16)
    signals, offset = {}, 0
    for key, block in columns.items():
        signals[key] = (offset, block.shape[1])
        offset += block.shape[1]
    return Results(t, np.column_stack(list(columns.values())), signals,
                   units={"arm.q": "rad", torque: "N m"},
                   metadata={"diagram": "made_up", **(metadata or {})})  # fmt: skip


def test_summary_matches_a_direct_computation() -> None:
    r = _results()
    s = tracking_summary(r)
    e = r["planner.q"] - r["arm.q"]
    np.testing.assert_array_equal(s.max_error, np.abs(e).max(axis=0))
    np.testing.assert_array_equal(s.final_error, e[-1])
    np.testing.assert_allclose(s.rms_error, np.sqrt((e**2).mean(axis=0)), rtol=1e-15)
    assert s.rms == pytest.approx(float(np.sqrt((e**2).mean())), rel=1e-15)
    np.testing.assert_array_equal(s.t_max_error, r.time[np.abs(e).argmax(axis=0)])
    np.testing.assert_array_equal(s.torque_peak, np.abs(r["servo.tau"]).max(axis=0))
    np.testing.assert_array_equal(s.tau_max, [150.0, 150.0, 150.0, 28.0, 28.0, 28.0])
    assert s.within_limits is True
    assert (s.reference, s.actual, s.torque) == ("planner.q", "arm.q", "servo.tau")
    text = str(s).splitlines()
    assert text[0] == f"tracking planner.q - arm.q: RMS {s.rms:.3g} rad over all joints"
    # rows named as the arm file names the joints (the shipped UR5e's `joints`)
    names = ["shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3"]
    assert [row.split()[:3] for row in text[2:]] == [
        ["joint", str(j), f"({name})"] for j, name in enumerate(names, start=1)]  # fmt: skip
    # the numbers' columns stay under their headings: every row as wide as the header's
    assert {len(row) for row in text[1:]} == {len(text[1])}


def test_joint_labels_fall_back_to_numbers_when_the_arm_does_not_fit() -> None:
    from cosim.figures.tracking import joint_labels

    r = _results()
    assert joint_labels(r, 6)[2] == "joint 3 (elbow)"
    assert joint_labels(r, 3) == ("joint 1", "joint 2", "joint 3")  # not the arm's joints
    missing = '[blocks.arm]\ntype = "ArmDynamics"\nmodel = "no_such_arm.toml"\n'
    assert joint_labels(_results(metadata={"diagram_text": missing}), 6)[0] == "joint 1"


def test_summary_picks_the_line_reference_and_reports_torques_over_the_limit() -> None:
    r = _results(line=True)
    s = tracking_summary(r, tau_max=[150.0, 100.0, 150.0, 28.0, 28.0, 28.0])
    assert s.reference == "line.q"
    assert s.within_limits is False  # joint 2 peaks at 120 N m
    assert tracking_summary(r, torque=None).torque == "servo.tau"  # the default lookup


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda r: tracking_summary(r, reference="pid.ref"),
         "reference: 'pid.ref' is not recorded in this run"),
        (lambda r: tracking_summary(r, torque="drive.tau"),
         "torque: 'drive.tau' is not recorded in this run"),
        (lambda r: tracking_summary(r, tau_max=[1.0, 2.0]),
         "tau_max: expected 6 limits, got shape (2,)"),
        (lambda r: tracking_summary(r, reference="arm.pose"),
         "'arm.pose' has 16 channels but 'arm.q' has 6"),
    ],
)  # fmt: skip
def test_summary_errors_name_the_signal(call, message: str) -> None:
    with pytest.raises(InputError) as info:
        call(_results())
    assert str(info.value) == message


def test_summary_without_a_reference_lists_what_it_looked_for() -> None:
    t = np.arange(3.0)
    r = Results(t, np.zeros((3, 6)), {"arm.q": (0, 6)})
    with pytest.raises(InputError) as info:
        tracking_summary(r)
    assert str(info.value) == (
        "reference: none of 'planner.q', 'line.q' is recorded; name the signal"
    )


def test_joint_tracking_has_reference_and_actual_per_joint_and_the_waypoints() -> None:
    text = (
        '[blocks.planner]\ntype = "QuinticPlanner"\nstart = 0.2\n'
        "waypoints = [[0, 0, 0, 0, 0, 0], [1, 1, 1, 1, 1, 1], [0, 0, 0, 0, 0, 0]]\n"
        "durations = 0.7\n"
    )
    r = _results(metadata={"diagram_text": text})
    fig = joint_tracking(r)
    axes = fig.axes
    assert len(axes) == 6
    for j, ax in enumerate(axes):
        assert ax.get_title() == UR5E.joint_label(j)  # "joint 3 (elbow)"
        assert ax.get_ylabel() == "q [rad]"
        by = {line.get_label(): line for line in ax.get_lines() if line.get_linestyle() != ":"}
        assert sorted(by) == ["q", "q_ref"]
        np.testing.assert_array_equal(by["q"].get_ydata(), r["arm.q"][:, j])
        np.testing.assert_array_equal(by["q_ref"].get_ydata(), r["planner.q"][:, j])
        assert by["q"].get_color() == style.JOINT_COLORS[j]
        assert by["q_ref"].get_linestyle() == "--"
        # each joint on its own scale: its reference fills the axes
        lo, hi = ax.get_ylim()
        assert hi - lo < 1.3 * np.ptp(np.r_[r["arm.q"][:, j], r["planner.q"][:, j]])
        marks = [ln.get_xdata()[0] for ln in ax.get_lines() if ln.get_linestyle() == ":"]
        np.testing.assert_allclose(marks, [0.2, 0.9, 1.6], rtol=1e-15)
    assert [t.get_text() for t in axes[0].get_legend().get_texts()] == ["q", "q_ref", "waypoint"]
    assert all(ax.get_legend() is None for ax in axes[1:])  # one legend, not six
    assert axes[2].get_title() == "joint 3 (elbow)"
    assert [ax.get_xlabel() for ax in axes[-2:]] == ["t [s]", "t [s]"]
    assert fig._suptitle.get_text() == "made_up: planner.q (q_ref) and arm.q (q)"


def test_tracking_error_is_one_axes_per_joint_in_mrad_with_the_waypoints() -> None:
    text = (
        '[blocks.planner]\ntype = "QuinticPlanner"\nstart = 0.2\n'
        "waypoints = [[0, 0, 0, 0, 0, 0], [1, 1, 1, 1, 1, 1], [0, 0, 0, 0, 0, 0]]\n"
        "durations = 0.7\n"
    )
    r = _results(metadata={"diagram_text": text})
    fig = tracking_error(r)
    assert len(fig.axes) == 6
    e = r["planner.q"] - r["arm.q"]
    for j, ax in enumerate(fig.axes):
        (line,) = [ln for ln in ax.get_lines() if ln.get_label() == "q_ref - q"]
        np.testing.assert_allclose(line.get_ydata(), 1e3 * e[:, j], rtol=1e-15)
        assert line.get_color() == style.JOINT_COLORS[j]
        # each joint on its own scale: the error fills its axes (a shared scale would
        # flatten joint 1, whose error is 1/6 of joint 6's)
        lo, hi = ax.get_ylim()
        assert hi - lo < 1.5 * np.ptp(1e3 * e[:, j])
        # waypoints at start + cumsum(durations), the first and the last row included
        marks = [ln.get_xdata()[0] for ln in ax.get_lines() if ln.get_linestyle() == ":"]
        np.testing.assert_allclose(marks, [0.2, 0.9, 1.6], rtol=1e-15)
        rms = np.sqrt(np.mean((1e3 * e[:, j]) ** 2))
        assert ax.get_title() == f"joint {j + 1} (RMS {rms:.3g} mrad)"
        assert ax.get_ylabel() == "e [mrad]"
    assert [t.get_text() for t in fig.axes[0].get_legend().get_texts()] == [
        "q_ref - q", "waypoint"]  # fmt: skip


def test_waypoint_times_of_a_cartesian_line_and_of_a_run_that_does_not_say() -> None:
    from cosim.figures.tracking import waypoint_times

    line = '[blocks.line]\ntype = "CartesianLine"\nstart = 0.5\nduration = 2.5\n'
    np.testing.assert_array_equal(waypoint_times(_results(metadata={"diagram_text": line})),
                                  [0.5, 3.0])  # fmt: skip
    assert waypoint_times(_results()).size == 0
    timed = '[blocks.p]\ntype = "QuinticPlanner"\nwaypoints = [[0], [1]]\nlimits = true\n'
    assert waypoint_times(_results(metadata={"diagram_text": timed})).size == 0


def test_torques_are_drawn_against_the_ur5e_limits_each_on_its_own_scale() -> None:
    r = _results()
    fig = joint_torques(r)
    assert len(fig.axes) == 6
    for j, (ax, limit) in enumerate(zip(fig.axes, UR5E.tau_max, strict=True)):
        solid = [ln for ln in ax.get_lines() if ln.get_linestyle() == "-"]
        dashed = [ln for ln in ax.get_lines() if ln.get_linestyle() == "--"]
        assert len(solid) == 1
        tau = r["servo.tau"][:, j]
        np.testing.assert_array_equal(solid[0].get_ydata(), tau)
        assert sorted(float(ln.get_ydata()[0]) for ln in dashed) == [-limit, limit]
        assert all(np.ptp(ln.get_ydata()) == 0 for ln in dashed)  # horizontal
        peak = np.max(np.abs(tau))
        lo, hi = ax.get_ylim()
        assert lo <= tau.min()  # the whole torque is on the axes
        assert tau.max() <= hi
        if peak < 0.5 * limit:  # a small torque: its own scale, the limit off it, said so
            assert hi - lo < 1.3 * np.ptp(tau)
            shown = f"limit ±{limit:g} N m (off scale)"
        else:  # near the limit: the limits are on the axes
            assert lo < -limit
            assert limit < hi
            shown = f"limit ±{limit:g} N m"
        assert [t.get_text() for t in ax.get_legend().get_texts()] == ["tau", shown]
        assert ax.get_ylabel() == "tau [N m]"
        assert ax.get_title() == (
            f"joint {j + 1}: peak {peak:.3g} N·m ({100 * peak / limit:.0f} % of limit)"
        )
    # joint 6: a 5 N m torque under the 28 N m limit fills its axes
    lo, hi = fig.axes[5].get_ylim()
    assert hi - lo < 12.0
    assert [float(v) for v in UR5E.tau_max] == [150.0, 150.0, 150.0, 28.0, 28.0, 28.0]


def test_torque_limits_come_from_the_runs_arm_file(tmp_path: Path) -> None:
    """The diagram's ArmDynamics model (relative to the diagram file) gives the limits."""
    arms = tmp_path / "arms"
    arms.mkdir()
    text = (ARMS_DIR / "ur5e.toml").read_text()
    text = text.replace("tau_max = [150.0, 150.0, 150.0, 28.0, 28.0, 28.0]",
                        "tau_max = [300.0, 200.0, 100.0, 50.0, 40.0, 30.0]")  # fmt: skip
    (arms / "strong.toml").write_text(text)
    (tmp_path / "diagrams").mkdir()
    diagram = tmp_path / "diagrams" / "d.toml"
    text = '[blocks.arm]\ntype = "ArmDynamics"\nmodel = "../arms/strong.toml"\n'
    meta = {"file": str(diagram), "diagram_text": text}
    r = _results(metadata=meta)
    np.testing.assert_array_equal(run_arm(r).tau_max, [300.0, 200.0, 100.0, 50.0, 40.0, 30.0])
    fig = joint_torques(r)
    dashed = [ln for ln in fig.axes[1].get_lines() if ln.get_linestyle() == "--"]
    assert sorted(float(ln.get_ydata()[0]) for ln in dashed) == [-200.0, 200.0]


def test_tcp_path_in_3d_with_equal_axes_and_its_deviation_against_time() -> None:
    for line in (False, True):
        r = _results(line=line)
        fig = tcp_path(r)
        ax, ax_d = fig.axes
        assert ax.name == "3d"
        by = {ln.get_label(): ln for ln in ax.get_lines()}
        assert set(by) == {"TCP", "reference"}
        x, y, z = by["TCP"].get_data_3d()
        p = pose_positions(r["arm.pose"])
        np.testing.assert_allclose(np.column_stack([x, y, z]), p, atol=0)
        ref = fk(UR5E, r["line.q" if line else "planner.q"])[:, :3, 3]
        np.testing.assert_allclose(np.column_stack(by["reference"].get_data_3d()), ref,
                                   atol=1e-12)  # fmt: skip
        spans = [np.ptp(lim) for lim in (ax.get_xlim(), ax.get_ylim(), ax.get_zlim())]
        assert spans[0] == pytest.approx(spans[1]) == pytest.approx(spans[2])
        assert (ax.get_xlabel(), ax.get_ylabel(), ax.get_zlabel()) == ("x [m]", "y [m]",
                                                                       "z [m]")  # fmt: skip
        # the z label reads bottom to top, whatever the view ("z [m]", not "[m] z")
        assert ax.zaxis.get_rotate_label("z [m]") is False
        assert ax.zaxis.label.get_rotation() == 90.0
        texts = [t.get_text() for t in ax.get_legend().get_texts()]
        assert texts == ["TCP", "reference", "start", "end"]
        start, end = ax.collections[:2]
        np.testing.assert_allclose(np.ravel(start._offsets3d), p[0], atol=0)
        np.testing.assert_allclose(np.ravel(end._offsets3d), p[-1], atol=0)
        (dev,) = [ln for ln in ax_d.get_lines() if ln.get_label() == "|p - p_ref|"]
        np.testing.assert_allclose(dev.get_ydata(), 1e3 * np.linalg.norm(p - ref, axis=1),
                                   rtol=1e-9, atol=1e-9)  # fmt: skip
        np.testing.assert_array_equal(dev.get_xdata(), r.time)
        assert (ax_d.get_xlabel(), ax_d.get_ylabel()) == ("t [s]", "deviation [mm]")
        assert ax_d.get_ylim()[0] == 0.0


def test_save_writes_the_figures_the_run_allows(tmp_path: Path) -> None:
    paths = save_tracking_figures(_results(), tmp_path)
    assert [p.name for p in paths] == ["joint_tracking.png", "tracking_error.png",
                                       "joint_torques.png", "tcp_path.png"]  # fmt: skip
    assert all(p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for p in paths)
    only_q = Results(np.arange(3.0), np.zeros((3, 12)), {"planner.q": (0, 6), "arm.q": (6, 6)})
    names = [p.name for p in save_tracking_figures(only_q, tmp_path / "q")]
    assert names == ["joint_tracking.png", "tracking_error.png"]


def test_two_processes_write_the_files_one_writes(tmp_path: Path) -> None:
    r = _results()
    one = save_tracking_figures(r, tmp_path / "one")
    two = save_tracking_figures(r, tmp_path / "two", jobs=2)
    assert [p.name for p in two] == [p.name for p in one]
    assert all(p.parent == tmp_path / "two" for p in two)
    for a, b in zip(one, two, strict=True):
        assert a.read_bytes() == b.read_bytes()


def test_no_pyplot_and_lazy_matplotlib() -> None:
    code = (
        "import sys, numpy as np\n"
        "import cosim.figures.tracking as tr\n"
        "assert 'matplotlib' not in sys.modules, 'imported eagerly'\n"
        "from cosim.core.results import Results\n"
        "r = Results(np.arange(3.0), np.zeros((3, 12)), {'planner.q': (0, 6), 'arm.q': (6, 6)})\n"
        "fig = tr.joint_tracking(r)\n"
        "assert 'matplotlib.pyplot' not in sys.modules, 'pyplot used'\n"
        "print(type(fig.canvas).__name__)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "FigureCanvasAgg"


def test_summary_flags_the_time_each_joint_is_at_its_torque_limit() -> None:
    """A drive pinned at its limit was not mentioned (issue 19): joint 2's torque
    ``120 cos t`` clipped at 100 N m is at the limit while ``|120 cos t| >= 0.995 * 100``,
    i.e. for ``t <= arccos(99.5 / 120)`` on [0, 2] s."""
    r = _results()
    tau = r["servo.tau"].copy()
    tau[:, 1] = np.clip(tau[:, 1], -100.0, 100.0)
    columns = {key: r[key] for key in r.signals}
    columns["servo.tau"] = tau
    signals, offset = {}, 0
    for key, block in columns.items():
        signals[key] = (offset, block.shape[1])
        offset += block.shape[1]
    clipped = Results(r.time, np.column_stack(list(columns.values())), signals)
    s = tracking_summary(clipped, tau_max=[150.0, 100.0, 150.0, 28.0, 28.0, 28.0])
    dt = float(r.time[1] - r.time[0])
    assert s.time_at_limit is not None
    assert s.time_at_limit[1] == pytest.approx(np.arccos(99.5 / 120.0), abs=dt)
    assert list(s.time_at_limit[[0, 2, 3, 4, 5]]) == [0.0] * 5
    assert s.saturated == [1]
    assert (
        str(s)
        .splitlines()[-1]
        .startswith(f"SATURATED joint 2 (shoulder_lift) {s.time_at_limit[1]:.3g} s at ±100 N m: ")
    )
    assert "SATURATED" not in str(tracking_summary(r))  # 120 N m peak, 150 N m limit
