"""Trajectory figures: joint profiles (quintic against trapezoid) and a Cartesian line.

* :func:`joint_trajectories` -- position, velocity and acceleration of every joint for a
  quintic move (left column) and a trapezoidal (LSPB) move over the same duration (right
  column): three stacked axes each, the trapezoid's phase boundaries marked, where its
  velocity has kinks and its acceleration steps.
* :func:`cartesian_tracking` -- a straight flange line planned by
  :func:`cosim.robot.trajectory.cartesian_line`: the target line against the flange path
  of an independent FK of the joint path in 3D, and the position and orientation errors
  against time on log axes, at the IK samples and between them (the joint path
  interpolated by :meth:`CartesianPath.joint_trajectory`, what a planner block plays).
  The target pose at any time is recomputed here from the formulas of the line (linear
  position, slerp orientation, quintic time law), not taken from the planner.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from cosim.errors import InputError
from cosim.figures import style
from cosim.figures._arm3d import chain_points, draw_arm, set_equal_3d
from cosim.figures.kinematics import ZERO_FLOOR
from cosim.figures.style import styled

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from cosim.robot.arm import Arm

Array = NDArray[np.float64]

#: The joint move of :func:`joint_trajectories` (UR5e, rad): every joint moves.
MOVE_Q0 = (0.0, -math.pi / 2, math.pi / 2, -math.pi / 2, -math.pi / 2, 0.0)
MOVE_QF = (1.2, -0.9, 0.6, -2.2, -0.8, 1.0)

#: The Cartesian line of :func:`cartesian_tracking`: from the flange pose at
#: :data:`LINE_Q_START` [rad], :data:`LINE_SHIFT` [m] in the base frame and a rotation of
#: :data:`LINE_ROTATION` (rotation vector, rad, base frame).
LINE_Q_START = (0.3, -1.2, 1.4, -1.6, 1.2, 0.4)
LINE_SHIFT = (0.25, 0.15, -0.2)
LINE_ROTATION = (0.0, 0.0, 0.6)

_Y_LABELS = ("q [rad]", r"$\dot{q}$ [rad/s]", r"$\ddot{q}$ [rad/s²]")


@styled
def joint_trajectories(
    q0: ArrayLike = MOVE_Q0,
    qf: ArrayLike = MOVE_QF,
    duration: float = 2.0,
    *,
    samples: int = 801,
    blend: float | None = None,
) -> Figure:
    """Quintic and trapezoidal joint moves side by side: q, q̇, q̈ of every joint.

    Parameters
    ----------
    q0, qf
        Start and end configuration (n,) [rad].
    duration
        Move time [s], the same for both profiles.
    samples
        Sample times over ``[0, duration]`` (both ends included).
    blend
        The trapezoid's blend fraction ``t_b / T`` (default that of
        :func:`cosim.robot.trajectory.trapezoid`, 1/3).

    Returns
    -------
    Figure
        Six axes (3 rows: position, velocity, acceleration; 2 columns: quintic,
        trapezoid), one line per joint (``joint 1`` ...), in the joint colours; rows
        share y, columns share t. The trapezoid's axes carry dotted vertical lines at its
        phase boundaries (``breaks``).
    """
    from cosim.robot.trajectory import quintic, trapezoid

    style.check_int("samples", samples, 2)
    profiles = {
        "quintic": quintic(q0, qf, duration),
        "trapezoid (LSPB)": trapezoid(q0, qf, duration, blend=blend),
    }
    t = np.linspace(0.0, float(duration), samples)
    fig = style.figure(style.TEXT_WIDTH, 5.6)
    axes = fig.subplots(3, 2, sharex=True, sharey="row")
    for c, (name, traj) in enumerate(profiles.items()):
        values = traj.sample(t)
        for r in range(3):
            ax = axes[r, c]
            for j in range(traj.n):
                ax.plot(t, values[r][:, j], color=style.joint_color(j), label=style.joint_label(j))
            if c == 0:
                ax.set_ylabel(_Y_LABELS[r])
        axes[0, c].set_title(name)
        axes[2, c].set_xlabel("t [s]")
        axes[2, c].set_xlim(0.0, float(duration))
    # where the trapezoid's velocity kinks and its acceleration steps
    inner = profiles["trapezoid (LSPB)"].breaks[1:-1]
    for r in range(3):
        for k, tb in enumerate(inner):
            axes[r, 1].axvline(tb, color="0.35", linestyle=":", linewidth=1.0,
                               label="phase boundary" if k == 0 else "_nolegend_")  # fmt: skip
    handles, labels = axes[0, 1].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=min(len(labels), 7))
    fig.suptitle(f"Joint trajectories over {float(duration):g} s: quintic vs trapezoidal velocity")
    return fig


def line_endpoints(arm: Arm) -> tuple[Array, Array, Array]:
    """``(T_start, T_end, q_start)`` of the default line of :func:`cartesian_tracking`."""
    from scipy.spatial.transform import Rotation

    q_start = np.asarray(LINE_Q_START, dtype=np.float64)
    T0 = arm.fk(q_start)
    T1 = T0.copy()
    T1[:3, 3] += np.asarray(LINE_SHIFT)
    T1[:3, :3] = Rotation.from_rotvec(LINE_ROTATION).as_matrix() @ T0[:3, :3]
    return T0, T1, q_start


def line_targets(T_start: Array, T_end: Array, duration: float, t: Array) -> Array:
    """The target poses ``(len(t), 4, 4)`` of a straight line at times ``t`` [s]:
    ``p = p0 + s (p1 - p0)``, ``R = R0 Exp(s log(R0ᵀ R1))`` and the quintic time law
    ``s = 10u³ - 15u⁴ + 6u⁵``, ``u = t / duration`` (recomputed from the formulas)."""
    from scipy.spatial.transform import Rotation

    u = np.clip(np.asarray(t, dtype=np.float64) / duration, 0.0, 1.0)
    s = u**3 * (10.0 - 15.0 * u + 6.0 * u**2)
    R0 = Rotation.from_matrix(T_start[:3, :3])
    phi = (R0.inv() * Rotation.from_matrix(T_end[:3, :3])).as_rotvec()
    T = np.zeros((len(u), 4, 4))
    T[:, 3, 3] = 1.0
    T[:, :3, :3] = (R0 * Rotation.from_rotvec(s[:, None] * phi)).as_matrix()
    T[:, :3, 3] = T_start[:3, 3] + s[:, None] * (T_end[:3, 3] - T_start[:3, 3])
    return T


@styled
def cartesian_tracking(
    arm: Arm,
    T_start: ArrayLike | None = None,
    T_end: ArrayLike | None = None,
    q_start: ArrayLike | None = None,
    *,
    duration: float = 2.0,
    samples: int = 41,
    between: int = 16,
) -> Figure:
    """A Cartesian straight line: target against the FK of the planned joint path.

    Parameters
    ----------
    arm
        The arm.
    T_start, T_end, q_start
        The line's end poses (4, 4) and the configuration at ``T_start`` (fixes the IK
        branch); default :func:`line_endpoints` (all three or none).
    duration
        Time of the line [s].
    samples
        IK samples of :func:`cosim.robot.trajectory.cartesian_line`.
    between
        Evaluation points per sample interval of the interpolated joint path.

    Returns
    -------
    Figure
        Left a 3D axes (equal scaling): the target line (black dashed), the flange path
        from FK of the interpolated joint path, the IK samples, the arm at both ends.
        Right, sharing t: position error [m] and orientation error [rad] on log axes,
        between samples (line) and at the samples (dots). Exact zeros are drawn at
        :data:`~cosim.figures.kinematics.ZERO_FLOOR`.
    """
    from cosim.robot.kinematics import pose_error
    from cosim.robot.trajectory import cartesian_line

    given = [x is not None for x in (T_start, T_end, q_start)]
    if any(given) and not all(given):
        raise InputError("T_start, T_end, q_start: give all three or none")
    if T_start is None:
        T0, T1, qs = line_endpoints(arm)
    else:
        T0, T1 = np.asarray(T_start, float), np.asarray(T_end, float)
        qs = np.asarray(q_start, float)
    style.check_int("between", between)
    path = cartesian_line(arm, T0, T1, qs, duration=duration, samples=samples)
    t_fine = np.linspace(0.0, path.duration, (samples - 1) * between + 1)
    q_fine = path.joint_trajectory().sample(t_fine)[0]
    F_fine = arm.fk(q_fine)
    F_samples = arm.fk(path.q)
    e_fine = pose_error(F_fine, line_targets(T0, T1, path.duration, t_fine))
    e_samples = pose_error(F_samples, line_targets(T0, T1, path.duration, path.t))

    fig = style.figure(style.TEXT_WIDTH, 4.4)
    fig.get_layout_engine().set(wspace=0.1)
    grid = fig.add_gridspec(2, 2, width_ratios=(1.05, 1.0))
    ax3 = fig.add_subplot(grid[:, 0], projection="3d")
    target = line_targets(T0, T1, path.duration, np.array([0.0, path.duration]))[:, :3, 3]
    ax3.plot(*target.T, color=style.REFERENCE_COLOR, linestyle=style.REFERENCE_STYLE,
             linewidth=1.6, label="target line")  # fmt: skip
    ax3.plot(*F_fine[:, :3, 3].T, color=style.series_color(1), linewidth=1.2,
             label="flange path, FK of the joint path")  # fmt: skip
    ax3.plot(*F_samples[:, :3, 3].T, color=style.series_color(1), linestyle="none",
             marker=".", markersize=3, label=f"IK samples ({samples})")  # fmt: skip
    draw_arm(ax3, arm, path.q[0], color="0.55", linewidth=1.6, alpha=0.8, label="arm at start")
    draw_arm(ax3, arm, path.q[-1], color="0.2", linewidth=1.6, alpha=0.8, label="arm at end")
    pts = np.vstack([*chain_points(arm, path.q[[0, -1]]), F_fine[:, :3, 3]])
    set_equal_3d(ax3, pts, ticks=4)
    ax3.set_title(f"{arm.model.name}: straight line, {path.duration:g} s")
    ax3.view_init(elev=25, azim=-50)

    ax_p = fig.add_subplot(grid[0, 1])
    ax_o = fig.add_subplot(grid[1, 1], sharex=ax_p)
    for ax, k, label in ((ax_p, 0, "position error [m]"), (ax_o, 1, "orientation error [rad]")):
        ax.plot(t_fine, np.maximum(e_fine[k], ZERO_FLOOR), color=style.series_color(1),
                label="between samples (interpolated)")  # fmt: skip
        ax.plot(path.t, np.maximum(e_samples[k], ZERO_FLOOR), color=style.series_color(0),
                linestyle="none", marker="o", markersize=2.5,
                label="at the IK samples")  # fmt: skip
        ax.set_yscale("log")
        ax.set_ylabel(label)
    ax_p.set_title("FK(q) against the target pose")
    ax_o.set_xlabel("t [s]")
    ax_o.set_xlim(0.0, path.duration)
    ax_p.tick_params(labelbottom=False)  # t ticks once, under the lower panel
    # one legend below everything: on the error axes it hid the curve it names
    handles = ax3.get_legend_handles_labels()[0] + ax_p.get_legend_handles_labels()[0]
    fig.legend(handles=handles, loc="outside lower center", ncols=3)
    return fig


__all__ = [
    "cartesian_tracking",
    "joint_trajectories",
    "line_endpoints",
    "line_targets",
]
