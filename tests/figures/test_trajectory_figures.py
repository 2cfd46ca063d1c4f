"""Trajectory figures against closed forms: the quintic blend, the LSPB profile, the
straight line's end poses and slerp midpoint, and an independent FK of the joint path."""

from __future__ import annotations

import numpy as np
import pytest
from figure_checks import (
    assert_equal_3d,
    assert_labels_clear,
    label_extents,
    legend_texts,
    line_xyz,
)
from scipy.spatial.transform import Rotation

from cosim.errors import InputError
from cosim.figures.kinematics import ZERO_FLOOR
from cosim.figures.style import joint_color
from cosim.figures.trajectories import (
    MOVE_Q0,
    MOVE_QF,
    cartesian_tracking,
    joint_trajectories,
    line_endpoints,
    line_targets,
)
from cosim.robot.arm import Arm

D = 2.0


def test_joint_trajectories_quintic_column_is_the_closed_form() -> None:
    fig = joint_trajectories(duration=D, samples=201)
    axes = np.array(fig.axes).reshape(3, 2)
    q0, qf = np.asarray(MOVE_Q0), np.asarray(MOVE_QF)
    h = qf - q0
    t = np.linspace(0.0, D, 201)
    u = t / D
    s = 10 * u**3 - 15 * u**4 + 6 * u**5
    sd = (30 * u**2 - 60 * u**3 + 30 * u**4) / D
    sdd = (60 * u - 180 * u**2 + 120 * u**3) / D**2
    for r, profile in enumerate((s, sd, sdd)):
        lines = axes[r, 0].get_lines()
        assert len(lines) == 6
        for j, ln in enumerate(lines):
            np.testing.assert_allclose(ln.get_xdata(), t)
            np.testing.assert_allclose(ln.get_ydata(), (q0[j] if r == 0 else 0) + h[j] * profile,
                                       atol=1e-12)  # fmt: skip
            assert ln.get_label() == f"joint {j + 1}"
            assert ln.get_color() == joint_color(j)
    assert [ax.get_ylabel() for ax in axes[:, 0]] == [
        "q [rad]", r"$\dot{q}$ [rad/s]", r"$\ddot{q}$ [rad/s²]"
    ]  # fmt: skip
    assert [axes[0, c].get_title() for c in range(2)] == ["quintic", "trapezoid (LSPB)"]
    assert axes[2, 0].get_xlabel() == axes[2, 1].get_xlabel() == "t [s]"
    assert axes[2, 1].get_xlim() == (0.0, D)


def test_joint_trajectories_trapezoid_kinks_and_steps() -> None:
    fig = joint_trajectories(duration=D, samples=601)
    axes = np.array(fig.axes).reshape(3, 2)
    h = np.asarray(MOVE_QF) - np.asarray(MOVE_Q0)
    tb = D / 3  # the default blend, t_b = T / 3
    V = h / (D - tb)  # cruise speed
    A = V / tb  # blend acceleration
    for r in range(3):
        joints = [ln for ln in axes[r, 1].get_lines() if ln.get_label().startswith("joint")]
        assert len(joints) == 6
        boundaries = [ln for ln in axes[r, 1].get_lines() if ln not in joints]
        # the phase boundaries at t_b and T - t_b, where the velocity kinks
        assert sorted(ln.get_xdata()[0] for ln in boundaries) == pytest.approx([tb, D - tb])
        for j, ln in enumerate(joints):
            y = ln.get_ydata()
            t = ln.get_xdata()
            if r == 1:
                peak = y.max() if h[j] > 0 else -y.min()
                assert peak == pytest.approx(abs(V[j]), rel=1e-9)
                cruise = (t > tb + 1e-9) & (t < D - tb - 1e-9)
                np.testing.assert_allclose(y[cruise], V[j], rtol=1e-9)
            if r == 2:  # the acceleration steps between ±A and 0
                levels = np.unique(np.round(y / A[j], 9))
                assert set(levels) <= {-1.0, 0.0, 1.0}
                assert {-1.0, 1.0} <= set(levels)
    (legend,) = fig.legends
    assert legend_texts(legend) == [f"joint {j}" for j in range(1, 7)] + ["phase boundary"]


def test_joint_trajectories_rejects_too_few_samples() -> None:
    with pytest.raises(InputError, match=r"^samples: expected an integer >= 2, got 1$"):
        joint_trajectories(samples=1)


def test_line_targets_are_the_line_formulas(arm: Arm) -> None:
    T0, T1, q0 = line_endpoints(arm)
    np.testing.assert_allclose(T0, arm.fk(q0))
    T = line_targets(T0, T1, D, np.array([0.0, D / 2, D]))
    np.testing.assert_allclose(T[0], T0, atol=1e-15)
    np.testing.assert_allclose(T[2], T1, atol=1e-15)
    # midpoint: s(1/2) = 1/2 -> halfway in position, half the rotation angle from each end
    np.testing.assert_allclose(T[1, :3, 3], 0.5 * (T0[:3, 3] + T1[:3, 3]), atol=1e-15)
    r0, r1, rm = (Rotation.from_matrix(x[:3, :3]) for x in (T0, T1, T[1]))
    half = (r0.inv() * r1).magnitude() / 2
    assert (r0.inv() * rm).magnitude() == pytest.approx(half, rel=1e-12)
    assert (rm.inv() * r1).magnitude() == pytest.approx(half, rel=1e-12)


def test_cartesian_tracking_target_line_fk_path_and_log_errors(arm: Arm) -> None:
    samples, between = 21, 8
    fig = cartesian_tracking(arm, samples=samples, between=between)
    ax3, ax_p, ax_o = fig.axes
    T0, T1, q0 = line_endpoints(arm)
    lines = {ln.get_label(): ln for ln in ax3.get_lines()}
    target = line_xyz(lines["target line"])
    np.testing.assert_allclose(target, [T0[:3, 3], T1[:3, 3]], atol=1e-15)
    assert lines["target line"].get_linestyle() == "--"
    path = line_xyz(lines["flange path, FK of the joint path"])
    assert len(path) == (samples - 1) * between + 1
    # the FK path is on the target line: 21 samples over 2 s interpolate the joint path
    # within a few nm (O(dt⁶)), the IK samples themselves within 1e-10 m
    d = T1[:3, 3] - T0[:3, 3]
    s = (path - T0[:3, 3]) @ d / (d @ d)
    assert s.min() == pytest.approx(0.0, abs=1e-12)
    assert s.max() == pytest.approx(1.0, abs=1e-12)
    off = np.linalg.norm(path - (T0[:3, 3] + s[:, None] * d), axis=1)
    assert off.max() < 1e-8
    assert off[::between].max() < 1e-10
    np.testing.assert_allclose(line_xyz(lines["arm at start"]), arm.frames(q0)[:, :3, 3],
                               atol=1e-9)  # fmt: skip
    assert_equal_3d(ax3)
    for ax, label in ((ax_p, "position error [m]"), (ax_o, "orientation error [rad]")):
        assert ax.get_yscale() == "log"
        assert ax.get_ylabel() == label
        between_line, at_samples = ax.get_lines()
        assert len(between_line.get_xdata()) == len(path)
        assert len(at_samples.get_xdata()) == samples
        assert np.all(between_line.get_ydata() >= ZERO_FLOOR)
        assert np.all(between_line.get_ydata() < 1e-8)
        assert np.all(at_samples.get_ydata() <= 1e-10)
        # the position errors drawn are the distances to the target line found above
        if ax is ax_p:
            assert between_line.get_ydata().max() >= off.max() * (1 - 1e-6)
    assert ax_o.get_xlim() == (0.0, 2.0)
    # one legend, below the axes (on the error axes it hid the curve), every word clear
    assert ax_p.get_legend() is None
    (legend,) = fig.legends
    assert legend_texts(legend) == [
        "target line", "flange path, FK of the joint path", f"IK samples ({samples})",
        "arm at start", "arm at end", "between samples (interpolated)",
        "at the IK samples"]  # fmt: skip
    assert not any(t.get_visible() and t.get_text() for t in ax_p.get_xticklabels())
    assert_labels_clear(fig)
    (fig_legend,) = [b for k, b in label_extents(fig).items() if k == "legend0"]
    for ax in (ax_p, ax_o):  # below the error axes, not over them
        assert fig_legend.y1 < ax.get_window_extent().y0


def test_cartesian_tracking_needs_all_three_end_arguments(arm: Arm) -> None:
    T0, _, _ = line_endpoints(arm)
    with pytest.raises(InputError, match=r"^T_start, T_end, q_start: give all three or none$"):
        cartesian_tracking(arm, T_start=T0)
