"""Arm-tracking figures of a run (``cosim run`` on the arm diagrams) and its summary.

A run of an arm diagram records the reference joints (``planner.q``, or ``line.q`` for a
Cartesian line), the arm's joints ``arm.q``, its flange pose ``arm.pose`` (16 values,
row-major 4x4: :mod:`cosim.blocks.arm`) and the drive torques (``servo.tau``; the names
of the shipped arm diagrams). From it:

* :func:`tracking_summary` -- per joint the largest, the final and the RMS tracking error
  ``e = q_ref − q`` and the torque peaks against the limits (what the CLI prints);
* :func:`joint_tracking` -- one axes per joint, ``q_ref`` (black dashed) against ``q``
  (the joint's colour);
* :func:`tracking_error` -- ``q_ref − q`` in mrad, one axes per joint on its own scale,
  the waypoint times (:func:`waypoint_times`) marked;
* :func:`joint_torques` -- one axes per joint on the torque's own scale, its limits
  ``±τ_max`` dashed (named "off scale" when the torque stays far below them);
* :func:`tcp_path` -- the flange path in 3D against the reference path (equal axes, start
  and end marked) and the distance between them against time: the reference is the
  planned pose when the run records one (``line.pose``), else the FK of the reference
  joints;
* :func:`save_tracking_figures` -- the four as files, for what a run recorded.

The arm (torque limits, FK) is the ArmDynamics block's arm file, read from the run's
metadata (the diagram's text and file), else the shipped UR5e. Colours and sizes are
:mod:`cosim.figures.style`'s (joint ``j`` in ``JOINT_COLORS[j]``, named ``joint j+1``);
every function returns a :class:`matplotlib.figure.Figure` on an Agg canvas, without
pyplot state, and imports matplotlib only when called.
"""

from __future__ import annotations

import os
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from cosim.core.results import Results
from cosim.errors import CosimError, InputError, OutputError
from cosim.figures import style
from cosim.figures._arm3d import set_equal_3d
from cosim.figures._process import can_fork
from cosim.figures.style import styled

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from cosim.robot.model import ArmModel

Array = NDArray[np.float64]

#: The reference joint signals looked for, in order, when none is named.
REFERENCES: tuple[str, ...] = ("planner.q", "line.q")
#: The reference pose signals looked for by :func:`tcp_path`.
REFERENCE_POSES: tuple[str, ...] = ("line.pose", "planner.pose")
#: The torque signals looked for by :func:`joint_torques`, in order.
TORQUES: tuple[str, ...] = ("servo.tau", "arm.tau", "pid.u")
#: A torque at this fraction of its limit or above counts as at the limit (saturated): a
#: drive's current limit gives N Kt i_max, e.g. 101 x 0.11 x 13.5 = 149.985 N m for 150.
AT_LIMIT = 0.995
#: The tracking colour of the actual TCP path (a series colour, not a joint's).
_ACTUAL = style.series_color(1)


# ------------------------------------------------------------------------- the data


def _signal(results: Results, name: str | None, candidates: Sequence[str], what: str) -> str:
    if name is not None:
        if name not in results:
            raise InputError(f"{what}: '{name}' is not recorded in this run")
        return name
    for c in candidates:
        if c in results:
            return c
    raise InputError(
        f"{what}: none of {', '.join(repr(c) for c in candidates)} is recorded; name the signal"
    )


def run_arm(results: Results) -> ArmModel:
    """The arm of the run's ArmDynamics block (its ``model``, relative to the diagram
    file), from the results' metadata; the shipped UR5e when the run does not say."""
    from cosim.robot.model import load_arm_model

    text = results.metadata.get("diagram_text")
    model: str = "ur5e"
    base = Path(".")
    if isinstance(text, str):
        try:
            blocks = tomllib.loads(text).get("blocks", {})
        except tomllib.TOMLDecodeError:
            blocks = {}
        for spec in blocks.values() if isinstance(blocks, dict) else ():
            if isinstance(spec, dict) and spec.get("type") == "ArmDynamics":
                model = str(spec.get("model", "ur5e"))
                break
        file = results.metadata.get("file")
        if isinstance(file, str):
            base = Path(file).parent
    path = Path(model).expanduser()
    if not path.is_absolute() and (base / path).exists():
        path = base / path
    return load_arm_model(path)


@dataclass(frozen=True)
class TrackingSummary:
    """Tracking errors ``e = q_ref − q`` and torque peaks of a run, per joint.

    Attributes
    ----------
    reference, actual
        The signals compared (``"planner.q"``, ``"arm.q"``).
    max_error, final_error, rms_error
        (n,) [rad]: ``max_t |e|``, ``e`` at the last sample, ``sqrt(mean_t e²)``.
    t_max_error
        (n,) [s]: when ``|e|`` is largest.
    rms
        [rad]: the RMS over every joint and sample, ``sqrt(mean e²)``.
    torque
        The torque signal (``"servo.tau"``), or None when the run records none.
    torque_peak, tau_max
        (n,) [N m]: ``max_t |τ|`` and the arm's limits (None without a torque signal).
    time_at_limit
        (n,) [s]: how long each joint's torque was at its limit (``|τ| >=``
        :data:`AT_LIMIT` ``τ_max``; each sample counts for the time to the next), None
        without a torque signal. A joint held there is saturated: the drive cannot give
        what the loop asks, and the arm lags the plan.
    joint_labels
        The rows' names, ``"joint 3 (elbow)"`` with the arm file's ``joints`` names
        (:func:`joint_labels`); empty: ``"joint 3"``.
    """

    reference: str
    actual: str
    max_error: Array
    final_error: Array
    rms_error: Array
    t_max_error: Array
    rms: float
    torque: str | None = None
    torque_peak: Array | None = None
    tau_max: Array | None = None
    time_at_limit: Array | None = None
    joint_labels: tuple[str, ...] = ()

    def joint_label(self, j: int) -> str:
        """The row name of 0-based joint ``j``: ``"joint 3 (elbow)"`` as the arm file
        names it (:attr:`joint_labels`), ``"joint 3"`` when it names none."""
        return self.joint_labels[j] if j < len(self.joint_labels) else style.joint_label(j)

    @property
    def saturated(self) -> list[int]:
        """The joints (0-based) whose torque reached its limit."""
        if self.time_at_limit is None:
            return []
        return [int(j) for j in np.flatnonzero(self.time_at_limit > 0.0)]

    @property
    def within_limits(self) -> bool | None:
        """Whether every torque peak is within its limit (None without torques)."""
        if self.torque_peak is None or self.tau_max is None:
            return None
        return bool(np.all(self.torque_peak <= self.tau_max))

    def __str__(self) -> str:
        names = [self.joint_label(j) for j in range(self.max_error.size)]
        w = max([8, *map(len, names)])
        rows = [
            f"tracking {self.reference} - {self.actual}: RMS {self.rms:.3g} rad over all joints",
            f"{'':{w}} {'max |e| [rad]':>14} {'at t [s]':>9} {'final e [rad]':>14} "
            f"{'RMS e [rad]':>12}"
            + (
                f" {'max |tau| [N m]':>16} {'limit':>7} {'at limit [s]':>12}"
                if self.torque_peak is not None
                else ""
            ),
        ]
        for j in range(self.max_error.size):
            row = (
                f"{names[j]:{w}} {self.max_error[j]:14.3e} {self.t_max_error[j]:9.3f} "
                f"{self.final_error[j]:14.3e} {self.rms_error[j]:12.3e}"
            )
            if self.torque_peak is not None and self.tau_max is not None:
                row += f" {self.torque_peak[j]:16.4g} {self.tau_max[j]:7.4g}"
                if self.time_at_limit is not None:
                    row += f" {self.time_at_limit[j]:12.3g}"
            rows.append(row)
        if self.saturated and self.time_at_limit is not None and self.tau_max is not None:
            at, limit = self.time_at_limit, self.tau_max
            joints = ", ".join(
                f"{names[j]} {at[j]:.3g} s at ±{limit[j]:.4g} N m" for j in self.saturated
            )
            rows.append(
                f"SATURATED {joints}: the drives could not give the torque the loop asked "
                "(a plan beyond the arm's limits?)"
            )
        return "\n".join(rows)


def tracking_summary(
    results: Results,
    reference: str | None = None,
    actual: str = "arm.q",
    *,
    torque: str | None = None,
    tau_max: ArrayLike | None = None,
) -> TrackingSummary:
    """Max, final and RMS tracking error per joint, and the torque peaks of a run.

    Parameters
    ----------
    results
        A run of an arm diagram.
    reference
        The reference joints; default the first of :data:`REFERENCES` recorded.
    actual
        The arm's joints (``"arm.q"``).
    torque
        The torque signal; default the first of :data:`TORQUES` recorded (none: no
        torque columns).
    tau_max
        (n,) torque limits [N m]; default the run's arm file's (:func:`run_arm`).

    Raises
    ------
    InputError
        A signal that is not recorded (or none of the defaults), widths that differ, an
        empty run.
    """
    ref, act, e = _errors(results, reference, actual)
    a = np.abs(e)
    k = np.argmax(a, axis=0)
    tau_name = None
    peak = limit = None
    try:
        tau_name = _signal(results, torque, TORQUES, "torque")
    except InputError:
        if torque is not None:
            raise
    at_limit = None
    if tau_name is not None:
        tau = np.abs(results[tau_name])
        peak = np.max(tau, axis=0)
        limit = _limits(results, tau_max, peak.size)
        held = np.diff(results.time, append=results.time[-1])  # each sample to the next
        if held.size > 1:
            held[-1] = held[-2]
        at_limit = np.sum((tau >= AT_LIMIT * limit) * held[:, None], axis=0)
    return TrackingSummary(
        reference=ref,
        actual=act,
        max_error=a[k, np.arange(a.shape[1])],
        final_error=e[-1].copy(),
        rms_error=np.sqrt(np.mean(e**2, axis=0)),
        t_max_error=results.time[k],
        rms=float(np.sqrt(np.mean(e**2))),
        torque=tau_name,
        torque_peak=peak,
        tau_max=limit,
        time_at_limit=at_limit,
        joint_labels=joint_labels(results, e.shape[1]),
    )


def joint_labels(results: Results, n: int) -> tuple[str, ...]:
    """``("joint 1 (shoulder_pan)", ...)``: the run's arm file's names for its ``n``
    joints (:func:`run_arm`, :meth:`~cosim.robot.model.ArmModel.joint_label`), so tables
    and panel titles name the joints as the arm file does; ``"joint 1"`` ... when the
    file names none, cannot be read, or has another number of joints than the signal."""
    try:
        model = run_arm(results)
    except (CosimError, OSError):
        model = None
    if model is None or model.n != n:
        return tuple(style.joint_label(j) for j in range(n))
    return tuple(model.joint_label(j) for j in range(n))


def _errors(results: Results, reference: str | None, actual: str) -> tuple[str, str, Array]:
    """The reference and actual signals' names and ``e = q_ref − q`` (N, n), checked."""
    ref = _signal(results, reference, REFERENCES, "reference")
    act = _signal(results, actual, (), "actual")
    r, q = results[ref], results[act]
    if r.shape != q.shape:
        raise InputError(f"'{ref}' has {r.shape[1]} channels but '{act}' has {q.shape[1]}")
    if len(results) == 0:
        raise InputError("the run recorded no samples")
    return ref, act, r - q


def _limits(results: Results, tau_max: ArrayLike | None, n: int) -> Array:
    limit = np.asarray(run_arm(results).tau_max if tau_max is None else tau_max, dtype=float)
    if limit.ndim == 0:
        limit = np.full(n, float(limit))
    if limit.shape != (n,):
        raise InputError(f"tau_max: expected {n} limits, got shape {np.shape(limit)}")
    return np.array(limit, dtype=np.float64)


# ---------------------------------------------------------------------- the figures


def _title(results: Results, what: str) -> str:
    name = results.metadata.get("diagram") or results.metadata.get("name") or "cosim run"
    suffix = "" if results.complete else " (INCOMPLETE)"
    return f"{name}: {what}{suffix}"


def _joint_grid(n: int, height_per_row: float = 1.45) -> tuple[Figure, list]:
    cols = 2 if n > 1 else 1
    rows = (n + cols - 1) // cols
    fig = style.figure(style.TEXT_WIDTH, max(2.4, height_per_row * rows + 0.9))
    grid = np.atleast_1d(fig.subplots(rows, cols, sharex=True, squeeze=False)).ravel()
    for ax in grid[n:]:
        ax.remove()
    for ax in grid[max(0, n - cols) : n]:
        ax.set_xlabel("t [s]")
    return fig, list(grid[:n])


@styled
def joint_tracking(results: Results, reference: str | None = None, actual: str = "arm.q") -> Figure:
    """Reference against actual joint angles, one axes per joint (each on its own scale),
    the waypoint times marked.

    Returns
    -------
    Figure
        ``n`` axes titled as the arm file names the joints (``joint 3 (elbow)``,
        :func:`joint_labels`), each with two lines: ``q_ref`` (the reference, black
        dashed, drawn on top so the dashes show where they agree) and ``q`` (the joint's
        colour), and dotted vertical lines at the waypoint times (:func:`waypoint_times`,
        one ``waypoint`` legend entry in the first axes); y label ``q [rad]``, x ``t [s]``.
    """
    ref = _signal(results, reference, REFERENCES, "reference")
    act = _signal(results, actual, (), "actual")
    t, r, q = results.time, results[ref], results[act]
    times = waypoint_times(results)
    names = joint_labels(results, q.shape[1])
    fig, axes = _joint_grid(q.shape[1])
    for j, ax in enumerate(axes):
        ax.plot(t, q[:, j], color=style.joint_color(j), label="q")
        ax.plot(
            t, r[:, j], color=style.REFERENCE_COLOR, linestyle=style.REFERENCE_STYLE, label="q_ref"
        )  # fmt: skip  (on top: the dashes show where they agree)
        _mark_times(ax, times, float(t[-1]), label=j == 0)
        ax.set_title(names[j])
        ax.set_ylabel("q [rad]")
        if j == 0:
            ax.legend(loc="best")
    fig.suptitle(_title(results, f"{ref} (q_ref) and {act} (q)"))
    return fig


def waypoint_times(results: Results) -> Array:
    """The times [s] the run's reference passes its waypoints, from the diagram's text:
    a QuinticPlanner's ``start`` plus the running sum of its ``durations`` (every row,
    the first and last included), a CartesianLine's ``start`` and ``start + duration``.
    Empty when the run does not say (no diagram text, ``limits = true`` timing)."""
    text = results.metadata.get("diagram_text")
    if not isinstance(text, str):
        return np.zeros(0)
    try:
        blocks = tomllib.loads(text).get("blocks", {})
    except tomllib.TOMLDecodeError:
        return np.zeros(0)
    for spec in blocks.values() if isinstance(blocks, dict) else ():
        if not isinstance(spec, dict):
            continue
        try:
            start = float(spec.get("start", 0.0))
            if spec.get("type") == "QuinticPlanner" and spec.get("durations") is not None:
                segments = len(spec["waypoints"]) - 1
                d = np.broadcast_to(np.asarray(spec["durations"], dtype=float), (segments,))
                return start + np.concatenate([[0.0], np.cumsum(d)])
            if spec.get("type") == "CartesianLine" and "duration" in spec:
                return np.array([start, start + float(spec["duration"])])
        except (TypeError, ValueError, KeyError):
            return np.zeros(0)
    return np.zeros(0)


def _mark_times(ax: object, times: Array, t_end: float, *, label: bool) -> None:
    """Dotted vertical lines at the waypoint times inside the run (one legend entry)."""
    shown = [t for t in times if t <= t_end]
    for i, t in enumerate(shown):
        ax.axvline(t, color="0.45", linestyle=":", linewidth=0.9,  # type: ignore[attr-defined]
                   label="waypoint" if label and i == 0 else "_nolegend_")  # fmt: skip


@styled
def tracking_error(results: Results, reference: str | None = None, actual: str = "arm.q") -> Figure:
    """The tracking error ``q_ref − q`` in mrad, one axes per joint (each on its own
    scale, so a wrist's small error is as readable as a shoulder's), the waypoint times
    marked.

    Returns
    -------
    Figure
        ``n`` axes titled ``joint 1 (RMS … mrad)`` ..., each with the error line
        ``q_ref - q`` [mrad] in the joint's colour and dotted vertical lines at the
        waypoint times (:func:`waypoint_times`); the title gives the RMS over all joints.
    """
    _, _, e = _errors(results, reference, actual)
    rms = float(np.sqrt(np.mean(e**2)))
    e_mrad = 1e3 * e
    times = waypoint_times(results)
    t_end = float(results.time[-1])
    fig, axes = _joint_grid(e.shape[1], height_per_row=1.3)
    for j, ax in enumerate(axes):
        ax.plot(results.time, e_mrad[:, j], color=style.joint_color(j), label="q_ref - q")
        _mark_times(ax, times, t_end, label=j == 0)
        rms_j = float(np.sqrt(np.mean(e_mrad[:, j] ** 2)))
        ax.set_title(f"{style.joint_label(j)} (RMS {rms_j:.3g} mrad)")
        ax.set_ylabel("e [mrad]")
    if times.size:
        axes[0].legend(loc="best")
    fig.suptitle(_title(results, f"tracking error q_ref - q, RMS {1e3 * rms:.3g} mrad"))
    return fig


@styled
def joint_torques(
    results: Results, torque: str | None = None, *, tau_max: ArrayLike | None = None
) -> Figure:
    """Joint torques against their limits, one axes per joint, each on its own scale.

    Parameters
    ----------
    torque
        The torque signal; default the first of :data:`TORQUES` recorded.
    tau_max
        (n,) limits [N m]; default the run's arm file's.

    Returns
    -------
    Figure
        ``n`` axes titled ``joint 1: peak … N·m (… % of limit)`` ..., each with the
        torque line ``tau`` (the joint's colour) and two dashed horizontal lines at
        ``+tau_max`` and ``−tau_max`` (one legend entry, ``limit ±τ_max``). The y range
        is the torque's own (so a wrist torque of 1 N·m under a 28 N·m limit is
        readable), widened to the limits when the peak comes within half of them; a
        limit outside the range is named in the legend entry (``off scale``).
    """
    name = _signal(results, torque, TORQUES, "torque")
    tau = results[name]
    limit = _limits(results, tau_max, tau.shape[1])
    fig, axes = _joint_grid(tau.shape[1])
    for j, ax in enumerate(axes):
        ax.plot(results.time, tau[:, j], color=style.joint_color(j), label="tau")
        lo, hi = float(np.min(tau[:, j])), float(np.max(tau[:, j]))
        peak = max(abs(lo), abs(hi))
        if peak >= 0.5 * limit[j]:
            lo, hi = -limit[j], limit[j]
        pad = 0.08 * max(hi - lo, 1e-9 + 0.02 * limit[j])
        lo, hi = lo - pad, hi + pad
        off = "" if lo <= -limit[j] and limit[j] <= hi else " (off scale)"
        name_j = f"limit ±{limit[j]:g} N m{off}"
        for k, sign in enumerate((1.0, -1.0)):
            ax.axhline(sign * limit[j], color="0.3", linestyle="--", linewidth=1.0,
                       label=name_j if k == 0 else "_nolegend_")  # fmt: skip
        ax.set_ylim(lo, hi)
        ax.set_title(
            f"{style.joint_label(j)}: peak {peak:.3g} N·m ({100 * peak / limit[j]:.0f} % of limit)"
        )
        ax.set_ylabel("tau [N m]")
        ax.legend(loc="best")
    peak = np.max(np.abs(tau) / limit)
    fig.suptitle(_title(results, f"{name} against the limits (peak {100 * peak:.0f} %)"))
    return fig


def pose_positions(pose: ArrayLike) -> Array:
    """Flange positions ``(N, 3)`` [m] of pose signals ``(N, 16)`` (row-major 4x4, the
    layout of :mod:`cosim.blocks.arm`: the position is entries 3, 7, 11)."""
    return np.asarray(pose, dtype=np.float64).reshape(-1, 4, 4)[:, :3, 3]


def tcp_reference(results: Results, reference: str | None = None) -> tuple[str, Array]:
    """The reference flange path of a run, its name and positions ``(N, 3)`` [m]: the
    recorded planned pose (:data:`REFERENCE_POSES`) when ``reference`` is None and the run
    records one, else the FK of the reference joints (``"fk(planner.q)"``; numba's FK
    kernel: a process that has numba started computes it for :func:`tcp_path`)."""
    for name in REFERENCE_POSES:
        if name in results and reference is None:
            return name, pose_positions(results[name])
    from cosim.robot.kinematics import fk

    ref = _signal(results, reference, REFERENCES, "reference")
    return f"fk({ref})", fk(run_arm(results), np.ascontiguousarray(results[ref]))[:, :3, 3]


@styled
def tcp_path(
    results: Results,
    reference: str | None = None,
    pose: str = "arm.pose",
    *,
    reference_path: tuple[str, ArrayLike] | None = None,
) -> Figure:
    """The flange (TCP) path in 3D against its reference, and the distance between the
    two against time (a path error of a few mm does not show at the scale of the path).

    Parameters
    ----------
    reference
        The reference joints whose FK is the reference path; default the recorded
        planned pose (:data:`REFERENCE_POSES`) or else the FK of :data:`REFERENCES`.
    pose
        The arm's pose signal (16 values, row-major 4x4).
    reference_path
        The reference's name and positions ``(N, 3)`` when computed beforehand
        (:func:`tcp_reference`); default: computed here.

    Returns
    -------
    Figure
        Two axes. A 3D axes with ``TCP`` (the actual path), ``reference`` (black dashed),
        ``start`` and ``end`` markers; x, y, z in metres on one common scale. Below, the
        deviation ``|p - p_ref|`` [mm] against time, the waypoint times marked; the title
        gives its largest value.
    """
    act = _signal(results, pose, (), "pose")
    p = pose_positions(results[act])
    if reference_path is None:
        reference_path = tcp_reference(results, reference)
    ref_name, pr = reference_path[0], np.asarray(reference_path[1], dtype=np.float64)
    if pr.shape != p.shape:
        raise InputError(f"reference_path: expected positions of shape {p.shape}, got {pr.shape}")
    fig = style.figure(style.TEXT_WIDTH, 6.4)
    grid = fig.add_gridspec(2, 1, height_ratios=[3.0, 1.0])
    ax = fig.add_subplot(grid[0], projection="3d")
    ax_d = fig.add_subplot(grid[1])
    ax.plot(p[:, 0], p[:, 1], p[:, 2], color=_ACTUAL, label="TCP")
    ax.plot(pr[:, 0], pr[:, 1], pr[:, 2], color=style.REFERENCE_COLOR,
            linestyle=style.REFERENCE_STYLE, label="reference")  # fmt: skip
    ax.scatter(*p[0], color=_ACTUAL, marker="o", s=30, label="start", depthshade=False)
    ax.scatter(*p[-1], color=_ACTUAL, marker="s", s=30, label="end", depthshade=False)
    ax.view_init(elev=25.0, azim=_broadside(pr))
    set_equal_3d(ax, np.vstack([p, pr]), margin=0.02)
    ax.legend(loc="upper left", bbox_to_anchor=(-0.25, 1.0))
    d_mm = 1e3 * np.linalg.norm(p - pr, axis=1)
    ax_d.plot(results.time, d_mm, color=_ACTUAL, label="|p - p_ref|")
    _mark_times(ax_d, waypoint_times(results), float(results.time[-1]), label=True)
    ax_d.set_xlabel("t [s]")
    ax_d.set_ylabel("deviation [mm]")
    ax_d.set_ylim(bottom=0.0)
    ax_d.legend(loc="upper right")
    dist = float(np.max(d_mm))
    fig.suptitle(_title(results, f"TCP path ({act}) against {ref_name}, max {dist:.3g} mm"))
    return fig


def _broadside(points: Array) -> float:
    """An azimuth [deg] that looks at the path's main direction from the side (a straight
    line seen end-on would shrink to a point)."""
    d = points - points.mean(axis=0)
    if not np.any(d):
        return -60.0
    axis = np.linalg.svd(d, full_matrices=False)[2][0]
    if np.hypot(axis[0], axis[1]) < 1e-6:  # vertical: any azimuth sees it
        return -60.0
    return float(np.degrees(np.arctan2(axis[1], axis[0])) + 90.0)


def save_tracking_figures(
    results: Results,
    out: str | os.PathLike[str],
    *,
    format: str = "png",
    jobs: int = 1,
    reference_path: tuple[str, ArrayLike] | None = None,
) -> list[Path]:
    """Draw and write the tracking figures the run's signals allow: ``joint_tracking``,
    ``tracking_error`` (with a reference and ``arm.q``), ``joint_torques`` (with a torque
    signal), ``tcp_path`` (with ``arm.pose``); returns the files written (in ``out``).

    ``jobs > 1`` draws them on that many forked processes (the same files; drawn one
    after the other when this process runs threads, which forking would not copy).
    ``reference_path``: :func:`tcp_reference` of the run, computed beforehand (by a
    process that has numba's FK kernel loaded; default: computed here).

    A figure that fails does not keep the others from being written: each is drawn, then
    the first failure is raised, naming its file (an :class:`~cosim.errors.OutputError`
    names it already).
    """
    style.check_int("jobs", jobs)
    directory = Path(out)
    directory.mkdir(parents=True, exist_ok=True)
    have_ref = any(r in results for r in REFERENCES) and "arm.q" in results
    wanted = {
        "joint_tracking": have_ref,
        "tracking_error": have_ref,
        "joint_torques": any(t in results for t in TORQUES),
        "tcp_path": "arm.pose" in results and (have_ref or any(
            r in results for r in REFERENCE_POSES)),
    }  # fmt: skip
    names = [name for name, ok in wanted.items() if ok]
    job = (results, directory, format, reference_path)
    outcomes: dict[str, Path | BaseException] = {}
    if jobs > 1 and len(names) > 1 and can_fork():
        import concurrent.futures as cf
        import multiprocessing as mp

        # the two slowest first, so that the workers finish together (the torques' and the
        # joints' panels; the TCP path is the quickest once its reference is given)
        order = sorted(names, key=("joint_torques", "joint_tracking").__contains__, reverse=True)
        fork = mp.get_context("fork")
        style.warm_matplotlib()  # imported once here, not once in every worker
        # the forked workers inherit what they draw from (nothing crosses a pipe)
        _FORKED[:] = [job]
        try:
            with cf.ProcessPoolExecutor(min(jobs, len(names)), mp_context=fork) as pool:
                done = {n: pool.submit(_save_forked, n) for n in order}
                for n in names:
                    error = done[n].exception()
                    outcomes[n] = done[n].result() if error is None else error
        finally:
            _FORKED.clear()
    else:
        for n in names:
            try:
                outcomes[n] = _save_one(n, *job)
            except Exception as exc:  # raised below, once the others are written
                outcomes[n] = exc
    for n in names:
        outcome = outcomes[n]
        if isinstance(outcome, OutputError):
            raise outcome
        if isinstance(outcome, InputError):
            raise InputError(f"{directory / f'{n}.{format}'}: {outcome}") from outcome
        if isinstance(outcome, BaseException):
            raise outcome
    return [p for p in outcomes.values() if isinstance(p, Path)]


#: What a forked worker of :func:`save_tracking_figures` draws from (set only while its
#: pool runs): the results, the directory, the format and the reference path.
_FORKED: list[tuple[Results, Path, str, tuple[str, ArrayLike] | None]] = []


def _save_forked(name: str) -> Path:
    return _save_one(name, *_FORKED[0])


def _save_one(
    name: str,
    results: Results,
    directory: Path,
    format: str,
    reference_path: tuple[str, ArrayLike] | None = None,
) -> Path:
    if name == "tcp_path":
        fig = tcp_path(results, reference_path=reference_path)
    else:
        make = {"joint_tracking": joint_tracking, "tracking_error": tracking_error,
                "joint_torques": joint_torques}[name]  # fmt: skip
        fig = make(results)
    return style.save(fig, directory / f"{name}.{format}")


@styled
def feedforward_comparison(pid: Results, feedforward: Results, *, labels: tuple[str, str] = (
        "PID", "PID + feed-forward")) -> Figure:  # fmt: skip
    """PID alone against PID with inverse-dynamics feed-forward on the same move: the RMS
    tracking error per joint (bars, log scale) and the error of the joint with the largest
    RMS error over time, both runs."""
    a, b = tracking_summary(pid), tracking_summary(feedforward)
    fig = style.figure(height=3.6)
    ax1, ax2 = fig.subplots(1, 2, width_ratios=[1.0, 1.4])
    n = a.rms_error.size
    x = np.arange(n)
    w = 0.38
    c0, c1 = style.series_color(0), style.series_color(2)
    ax1.bar(x - w / 2, a.rms_error, w, color=c0, label=f"{labels[0]} (RMS {a.rms:.2g} rad)")
    ax1.bar(x + w / 2, b.rms_error, w, color=c1, label=f"{labels[1]} (RMS {b.rms:.2g} rad)")
    ax1.set_yscale("log")
    ax1.set_xticks(x, [style.joint_label(j) for j in range(n)], rotation=45, ha="right")
    ax1.set_ylabel("RMS tracking error [rad]")
    ax1.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.3))
    ax1.set_title(f"RMS error cut {a.rms / b.rms:.0f}x")
    j = int(np.argmax(a.rms_error))
    for res, s, lab, c in ((pid, a, labels[0], c0), (feedforward, b, labels[1], c1)):
        e = np.asarray(res[s.reference])[:, j] - np.asarray(res[s.actual])[:, j]
        ax2.plot(res.time, e, color=c, linewidth=1.1, label=lab)
    ax2.set_xlabel("t [s]")
    ax2.set_ylabel(f"q_ref - q, {style.joint_label(j)} [rad]")
    ax2.legend(fontsize=7)
    ax2.set_title(f"{style.joint_label(j)}: tracking error")
    return fig
