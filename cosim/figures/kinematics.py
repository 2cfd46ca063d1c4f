"""Kinematics figures: IK error histograms, IK convergence, and the arm drawn in 3D.

* :func:`error_histogram` -- position and orientation errors on a log x axis (one panel
  each), several series overlaid, thresholds as vertical lines. Errors that are exactly 0
  cannot sit on a log axis: they are counted in the legend and drawn at the left edge.
* :func:`ik_convergence` -- error versus iteration (log y) of IK runs, position and
  orientation panels; restarts show as jumps back up.
* :func:`arm_poses` -- several configurations drawn from :meth:`cosim.Arm.frames` (the
  same transforms as FK, never a separate geometry), overlaid, with equal axis scaling:
  links as lines through the frame origins, joints as dots, the flange as an x/y/z triad.

matplotlib is imported inside the functions; each returns a
:class:`matplotlib.figure.Figure` on an Agg canvas (no pyplot state).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from cosim.errors import InputError

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from cosim.robot.arm import Arm

Array = NDArray[np.float64]

#: Typical poses of the article's "typical pose figure" (UR5e joint angles, rad).
TYPICAL_POSES: dict[str, tuple[float, ...]] = {
    "zero (stretched along -x)": (0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    "upright": (0.0, -np.pi / 2, 0.0, -np.pi / 2, 0.0, 0.0),
    "home (elbow up)": (0.0, -np.pi / 2, np.pi / 2, -np.pi / 2, -np.pi / 2, 0.0),
    "reach forward, low": (np.pi / 4, -1.0, 1.6, -2.2, -np.pi / 2, 0.0),
    "elbow down": (-np.pi / 3, -2.2, -1.2, 0.3, 1.2, 0.5),
}

#: Where exact zeros are drawn on the log axes of :func:`error_histogram`.
ZERO_FLOOR = 1e-18


def _figure(width: float, height: float) -> Figure:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def error_histogram(
    position: Mapping[str, ArrayLike],
    orientation: Mapping[str, ArrayLike],
    *,
    thresholds: tuple[float, float] | None = (1e-10, 1e-9),
    title: str = "IK pose errors",
) -> Figure:
    """Histograms of pose errors on a log x axis.

    Parameters
    ----------
    position, orientation
        Series name -> errors [m] / [rad] (any shape, flattened). Same names in both.
    thresholds
        (position [m], orientation [rad]) drawn as dashed lines, or None.
    title
        Figure title.

    Returns
    -------
    Figure
        Two axes (position, orientation), one step histogram per series, log-spaced bins
        from 1e-18 to the largest error (at least 1e-6).
    """
    fig = _figure(10.0, 4.0)
    axes = fig.subplots(1, 2)
    panels = (
        (axes[0], position, "position error [m]", None if thresholds is None else thresholds[0]),
        (axes[1], orientation, "orientation error [rad]",
         None if thresholds is None else thresholds[1]),
    )  # fmt: skip
    for ax, series, label, threshold in panels:
        arrays = {k: np.asarray(v, dtype=np.float64).ravel() for k, v in series.items()}
        finite = [a[np.isfinite(a)] for a in arrays.values()]
        top = max([1e-6, *(float(a.max()) for a in finite if a.size)])
        bins = np.logspace(np.log10(ZERO_FLOOR), np.log10(top) + 0.25, 60)
        for name, a in arrays.items():
            a = a[np.isfinite(a)]
            zeros = int(np.count_nonzero(a == 0.0))
            extra = f", {zeros} exactly 0" if zeros else ""
            ax.hist(np.maximum(a, ZERO_FLOOR), bins=bins, histtype="step", linewidth=1.5,
                    label=f"{name} (n={a.size}{extra})")  # fmt: skip
        if threshold is not None:
            ax.axvline(threshold, color="k", linestyle="--", linewidth=1,
                       label=f"threshold {threshold:g}")  # fmt: skip
        ax.set_xscale("log")
        ax.set_xlabel(label)
        ax.set_ylabel("count")
        ax.grid(True, which="major", alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(title)
    return fig


def ik_convergence(
    histories: Sequence[ArrayLike],
    labels: Sequence[str] | None = None,
    *,
    thresholds: tuple[float, float] | None = (1e-10, 1e-9),
    title: str = "Damped-least-squares IK convergence",
) -> Figure:
    """Error versus iteration of IK runs (log y), from :attr:`IKResult.history`.

    Parameters
    ----------
    histories
        Each ``(iterations + attempts, 2)``: position [m] and orientation [rad] errors.
    labels
        One per history (default ``run 1``, ``run 2``, ...).
    thresholds
        Success thresholds drawn as dashed lines, or None.
    title
        Figure title.

    Returns
    -------
    Figure
        Two axes sharing the iteration axis: position and orientation error. Exact zeros
        are drawn at 1e-18.

    Raises
    ------
    InputError
        A number of labels other than one per history, or a history not of shape (k, 2).
    """
    names = list(labels) if labels is not None else [f"run {i + 1}" for i in range(len(histories))]
    if len(names) != len(histories):
        raise InputError(f"labels: expected {len(histories)} (one per history), got {len(names)}")
    arrays = [np.asarray(h, dtype=np.float64) for h in histories]
    for i, h in enumerate(arrays):
        if h.ndim != 2 or h.shape[1] != 2:
            raise InputError(f"histories[{i}]: expected shape (k, 2), got {h.shape}")
    fig = _figure(10.0, 4.0)
    axes = fig.subplots(1, 2, sharex=True)
    from matplotlib import colormaps

    cmap = colormaps["tab10" if len(names) <= 10 else "tab20"]
    for i, (h, name) in enumerate(zip(arrays, names, strict=True)):
        it = np.arange(h.shape[0])
        for k in range(2):
            axes[k].plot(it, np.maximum(h[:, k], ZERO_FLOOR), linewidth=1.2, label=name,
                         color=cmap(i % cmap.N))  # fmt: skip
    for k, label in enumerate(("position error [m]", "orientation error [rad]")):
        if thresholds is not None:
            axes[k].axhline(thresholds[k], color="k", linestyle="--", linewidth=1,
                            label=f"threshold {thresholds[k]:g}")  # fmt: skip
        axes[k].set_yscale("log")
        axes[k].set_xlabel("iteration")
        axes[k].set_ylabel(label)
        axes[k].grid(True, which="major", alpha=0.3)
    if len(names) <= 12:
        axes[1].legend(fontsize=8)
    fig.suptitle(title)
    return fig


def arm_poses(
    arm: Arm,
    configurations: Mapping[str, ArrayLike] | None = None,
    *,
    title: str | None = None,
    triad: float = 0.08,
) -> Figure:
    """The arm drawn in 3D at several configurations, overlaid, equal axis scaling.

    Parameters
    ----------
    arm
        The arm; every point drawn comes from ``arm.frames(q)``.
    configurations
        Label -> joint angles (n,) [rad]; default :data:`TYPICAL_POSES`.
    title
        Figure title (default: the arm's name and "typical poses").
    triad
        Length [m] of the flange's x (red), y (green), z (blue) axes.

    Returns
    -------
    Figure
        One 3D axes: per pose a polyline through the base and the link-frame origins,
        the joints as dots and the flange triad; the base frame at the origin; axes in m
        with ``set_box_aspect((1, 1, 1))`` over equal ranges.
    """
    poses = dict(TYPICAL_POSES if configurations is None else configurations)
    fig = _figure(7.5, 7.0)
    ax = fig.add_subplot(projection="3d")
    points = [np.zeros(3)]
    for i, (label, q) in enumerate(poses.items()):
        F = arm.frames(np.asarray(q, dtype=np.float64))
        p = F[:, :3, 3]
        color = f"C{i % 10}"
        ax.plot(p[:, 0], p[:, 1], p[:, 2], "-o", color=color, linewidth=2.5, markersize=4,
                label=label)  # fmt: skip
        flange = F[-1]
        for k, c in enumerate(("r", "g", "b")):
            tip = flange[:3, 3] + triad * flange[:3, k]
            ax.plot(*zip(flange[:3, 3], tip, strict=True), color=c, linewidth=1.5)
        points.append(p)
    for k, c in enumerate(("r", "g", "b")):
        ax.plot(*zip(np.zeros(3), 1.5 * triad * np.eye(3)[k], strict=True), color=c, linewidth=1)
    allp = np.vstack(points)
    centre = 0.5 * (allp.max(axis=0) + allp.min(axis=0))
    half = 0.5 * float(np.max(allp.max(axis=0) - allp.min(axis=0))) + 0.05
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.legend(fontsize=8, loc="upper left")
    ax.set_title(title or f"{arm.model.name}: typical poses (drawn from arm.frames)")
    return fig
