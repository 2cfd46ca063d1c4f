"""Kinematics figures: the arm in typical poses, its workspace, IK convergence and the
random-configuration verification.

* :func:`arm_poses` -- several configurations drawn from :meth:`cosim.Arm.frames` (the
  transforms of FK, never a separate geometry), overlaid in one 3D view with equal axis
  scaling: links as lines through the frame origins, joints as dots, the flange (or every
  joint frame) as an x/y/z triad with a legend saying which colour is which axis.
* :func:`workspace` -- reachable flange positions of seeded random configurations within
  the joint limits: a 3D scatter and the x-z slice ``|y| <= slab``, coloured by
  manipulability.
* :func:`error_histogram` -- position and orientation errors on a log x axis, several
  series overlaid (counts, or fractions so that series of different sizes are visible),
  thresholds as vertical lines. Errors that are exactly 0 cannot sit on a log axis: they
  are counted in the legend and drawn at :data:`ZERO_FLOOR`.
* :func:`ik_convergence` -- error versus iteration (log y) of given IK runs, position and
  orientation panels; restarts show as jumps back up.
* :func:`ik_damping` -- the damping experiment: one target solved with two damping floors
  (error versus iteration, log y) and the histogram of iterations over many seeded
  targets.
* :func:`ik_verification` -- FK -> IK -> FK on seeded random configurations (the
  procedure of :mod:`cosim.verify.ik`): error histograms of the closed form and of the
  numerical IK, and the errors against the manipulability of the configuration.

Each function returns a :class:`matplotlib.figure.Figure` on an Agg canvas (no pyplot
state), drawn under :mod:`cosim.figures.style`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from cosim.errors import ConfigError, InputError
from cosim.figures import style
from cosim.figures._arm3d import (
    axis_legend_handles,
    chain_points,
    draw_arm,
    draw_triad,
    set_equal_3d,
)
from cosim.figures.style import styled

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from cosim.robot.arm import Arm
    from cosim.verify.ik import IKVerifyReport

Array = NDArray[np.float64]

_PI = math.pi

#: Typical poses (UR5e joint angles [rad]) of the "typical pose figure".
TYPICAL_POSES: dict[str, tuple[float, ...]] = {
    "zero (q = 0, stretched along -x)": (0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    "home (elbow up)": (0.0, -_PI / 2, _PI / 2, -_PI / 2, -_PI / 2, 0.0),
    "stretched upright": (0.0, -_PI / 2, 0.0, -_PI / 2, 0.0, 0.0),
    "folded (elbow closed)": (0.0, -_PI / 2 + 0.3, 2.7, -1.4, -_PI / 2, 0.0),
    "workspace edge (reach at 45°)": (_PI / 2, -_PI / 4, 0.0, -_PI / 4, _PI / 2, 0.0),
}

#: Where exact zeros are drawn on the log axes of the error figures.
ZERO_FLOOR = 1e-18

#: The seed configuration and target of :func:`ik_damping` (UR5e, rad): a target about
#: 1.4 rad of joint travel away from the seed of ``cosim verify ik``.
DAMPING_Q0 = (0.1, -1.2, 1.4, -1.5, 1.2, 0.3)
DAMPING_TARGET = (0.9, -0.6, 0.5, -0.4, 0.3, 1.2)
#: The two damping floors compared: the default and a heavy one.
DAMPING_FLOORS = (1e-12, 1e-3)
#: Iteration counts above this are drawn in the last bin of the :func:`ik_damping`
#: histogram (solves that needed random restarts).
HISTOGRAM_CAP = 150


# --------------------------------------------------------------------------- poses


@styled
def arm_poses(
    arm: Arm,
    configurations: Mapping[str, ArrayLike] | None = None,
    *,
    title: str | None = None,
    triad: float = 0.08,
    frame_axes: bool = False,
) -> Figure:
    """The arm drawn in 3D at several configurations, overlaid, equal axis scaling.

    Parameters
    ----------
    arm
        The arm; every point drawn comes from ``arm.frames(q)``.
    configurations
        Label -> joint angles (n,) [rad]; default :data:`TYPICAL_POSES`.
    title
        Axes title (default: the arm's name and "typical poses").
    triad
        Length [m] of the frame axes drawn (x red, y green, z blue).
    frame_axes
        Draw the axes of every link frame (True) or of the flange only (False).

    Returns
    -------
    Figure
        One 3D axes per pose, titled with its name: a polyline through the base and the
        link-frame origins (labelled with the pose's name), the joints as dots, the
        triads and the base frame at the origin. Every panel has the same equal x, y, z
        ranges (one cube around every pose, so the panels compare) and a cubic box. The
        legend (below the panels) says which colour is which axis.
    """
    import textwrap

    poses = dict(TYPICAL_POSES if configurations is None else configurations)
    n = max(len(poses), 1)
    cols = min(3, n)
    rows = -(-n // cols)
    # placed by hand: a layout engine does not see the z labels, drawn outside the 3D
    # axes' boxes (style.save crops a figure without an engine to what it draws)
    fig = style.figure(style.TEXT_WIDTH, 0.6 + 2.75 * rows, layout=None)
    fig.subplots_adjust(left=0.0, right=0.94, bottom=0.1, top=0.9, wspace=0.3, hspace=0.25)
    points = [np.zeros((1, 3))]
    frames = {label: arm.frames(np.asarray(q, dtype=np.float64)) for label, q in poses.items()}
    for F in frames.values():
        points.append(F[:, :3, 3])
    every = np.vstack(points)
    for i, (label, F) in enumerate(frames.items()):
        ax = fig.add_subplot(rows, cols, i + 1, projection="3d")
        draw_arm(ax, arm, np.asarray(poses[label], dtype=np.float64), color=style.series_color(i),
                 label=label)  # fmt: skip
        for T in F[1:] if frame_axes else F[-1:]:
            draw_triad(ax, T, triad)
        draw_triad(ax, np.eye(4), 1.5 * triad, linewidth=1.0)
        set_equal_3d(ax, every, ticks=4)
        ax.view_init(elev=22, azim=-62)
        ax.set_facecolor("none")  # a neighbour's background would hide this z label
        ax.set_title(textwrap.fill(label, 24), fontsize=8.5)
    fig.legend(handles=axis_legend_handles(), loc="lower center", ncols=3)
    fig.suptitle(title or f"{arm.model.name}: typical poses (drawn from arm.frames)")
    return fig


# --------------------------------------------------------------------------- workspace


def workspace_points(arm: Arm, samples: int, seed: int) -> tuple[Array, Array, Array]:
    """``(Q (samples, n), p (samples, 3) flange positions [m], manipulability (samples,))``
    of configurations drawn uniformly within the joint limits (the elbow within ±π) by
    ``np.random.default_rng(seed)`` (:func:`cosim.verify.ik.random_configurations`)."""
    from cosim.verify.ik import random_configurations

    Q = random_configurations(arm, samples, seed)
    p = arm.fk(Q)[:, :3, 3]
    w = np.atleast_1d(np.asarray(arm.manipulability(Q), dtype=np.float64))
    return Q, p, w


@styled
def workspace(
    arm: Arm,
    samples: int = 20000,
    seed: int = 0,
    *,
    shown_3d: int = 3000,
    slab: float = 0.05,
) -> Figure:
    """Reachable flange positions: a 3D scatter and the x-z slice ``|y| <= slab``.

    Parameters
    ----------
    arm
        The arm.
    samples
        Random configurations (:func:`workspace_points`).
    seed
        Seed of the draw.
    shown_3d
        How many of them the 3D scatter shows (the first ones; all are in the slice).
    slab
        Half thickness [m] of the slice about the x-z plane.

    Returns
    -------
    Figure
        Left a 3D axes (equal scaling) with ``min(shown_3d, samples)`` points, right the
        x-z axes (equal aspect) with every point of the slab, both coloured by the
        manipulability ``|det J|`` of the configuration (one colour bar).
    """
    style.check_int("samples", samples)
    if not (isinstance(slab, int | float) and slab > 0):
        raise InputError(f"slab: expected a number > 0, got {slab!r}")
    _, p, w = workspace_points(arm, samples, seed)
    from matplotlib.colors import PowerNorm

    # square-root colour scale: most configurations have a small |det J|
    norm = PowerNorm(0.5, 0.0, float(w.max()) if w.max() > 0 else 1.0)
    fig = style.figure(style.TEXT_WIDTH, 3.5)
    fig.get_layout_engine().set(wspace=0.12)
    grid = fig.add_gridspec(1, 2, width_ratios=(1.1, 1.0))
    ax3 = fig.add_subplot(grid[0, 0], projection="3d")
    k = min(shown_3d, samples)
    ax3.scatter(p[:k, 0], p[:k, 1], p[:k, 2], c=w[:k], cmap="viridis", norm=norm, s=1.5,
                depthshade=False, linewidths=0, label=f"flange, {k} configurations")  # fmt: skip
    set_equal_3d(ax3, np.vstack([p[:k], np.zeros((1, 3))]), margin=0.02, ticks=4)
    ax3.set_title(f"3D, {k} of {samples} configurations")
    fig.suptitle(f"{arm.model.name}: reachable flange (TCP) positions")
    ax3.view_init(elev=20, azim=-60)

    ax = fig.add_subplot(grid[0, 1])
    inside = np.abs(p[:, 1]) <= slab
    sc = ax.scatter(p[inside, 0], p[inside, 2], c=w[inside], cmap="viridis", norm=norm, s=2.0,
                    linewidths=0, label=f"|y| <= {slab:g} m ({int(inside.sum())} of "
                    f"{samples})")  # fmt: skip
    ax.plot([0.0], [0.0], marker="s", color="k", linestyle="none", label="base origin")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("z [m]")
    ax.set_title(f"x-z slice, |y| <= {slab:g} m")
    # below the axes, not over the points it describes
    fig.legend(*ax.get_legend_handles_labels(), loc="outside lower center", ncols=2,
               markerscale=3)  # fmt: skip
    fig.colorbar(sc, ax=ax, label="manipulability |det J| [m³]", shrink=0.85)
    return fig


# --------------------------------------------------------------------------- histograms


def _histogram_axes(
    ax: Axes,
    series: Mapping[str, ArrayLike],
    xlabel: str,
    threshold: float | None,
    *,
    normalise: bool,
    colors: Sequence[str] | None = None,
    legend: bool = True,
) -> dict[str, int]:
    """Step histograms of ``series`` on log-spaced bins; returns the exact zeros per series."""
    arrays = {k: np.asarray(v, dtype=np.float64).ravel() for k, v in series.items()}
    finite = [a[np.isfinite(a)] for a in arrays.values()]
    top = max([1e-6, *(float(a.max()) for a in finite if a.size)])
    bins = np.logspace(np.log10(ZERO_FLOOR), np.log10(top) + 0.25, 60)
    zeros: dict[str, int] = {}
    for i, (name, a) in enumerate(arrays.items()):
        a = a[np.isfinite(a)]
        zeros[name] = int(np.count_nonzero(a == 0.0))
        extra = f", {zeros[name]} exactly 0" if zeros[name] else ""
        weights = np.full(a.size, 1.0 / a.size) if normalise and a.size else None
        color = colors[i] if colors is not None else style.series_color(i)
        ax.hist(np.maximum(a, ZERO_FLOOR), bins=bins, weights=weights, histtype="step",
                linewidth=1.4, color=color, label=f"{name} (n={a.size}{extra})")  # fmt: skip
    if threshold is not None:
        ax.axvline(threshold, color="k", linestyle="--", linewidth=1,
                   label=f"threshold {threshold:g}")  # fmt: skip
    ax.set_xscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel("fraction of solutions" if normalise else "count")
    if legend:
        ax.legend()
    return zeros


@styled
def error_histogram(
    position: Mapping[str, ArrayLike],
    orientation: Mapping[str, ArrayLike],
    *,
    thresholds: tuple[float, float] | None = (1e-10, 1e-9),
    title: str = "IK pose errors",
    normalise: bool = False,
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
    normalise
        Draw each series as fractions of its size (so a series of 8 solutions per pose
        and one of 1 per pose are equally visible) instead of counts.

    Returns
    -------
    Figure
        Two axes (position, orientation), one step histogram per series, log-spaced bins
        from 1e-18 to the largest error (at least 1e-6).
    """
    fig = style.figure(style.TEXT_WIDTH, 3.0)
    axes = fig.subplots(1, 2)
    for k, (ax, series, label) in enumerate((
        (axes[0], position, "position error [m]"),
        (axes[1], orientation, "orientation error [rad]"),
    )):  # fmt: skip
        _histogram_axes(ax, series, label, None if thresholds is None else thresholds[k],
                        normalise=normalise)  # fmt: skip
    fig.suptitle(title)
    return fig


# --------------------------------------------------------------------------- convergence


def _check_histories(histories: Sequence[ArrayLike], labels: Sequence[str] | None) -> tuple[
    list[Array], list[str]
]:  # fmt: skip
    names = list(labels) if labels is not None else [f"run {i + 1}" for i in range(len(histories))]
    if len(names) != len(histories):
        raise InputError(f"labels: expected {len(histories)} (one per history), got {len(names)}")
    arrays = [np.asarray(h, dtype=np.float64) for h in histories]
    for i, h in enumerate(arrays):
        if h.ndim != 2 or h.shape[1] != 2:
            raise InputError(f"histories[{i}]: expected shape (k, 2), got {h.shape}")
    return arrays, names


def _convergence_axes(
    axes: Sequence[Axes],
    arrays: Sequence[Array],
    names: Sequence[str],
    colors: Sequence[str],
    thresholds: tuple[float, float] | None,
) -> None:
    for h, name, color in zip(arrays, names, colors, strict=True):
        it = np.arange(h.shape[0])
        for k in range(2):
            axes[k].plot(it, np.maximum(h[:, k], ZERO_FLOOR), linewidth=1.3, marker=".",
                         markersize=3, label=name, color=color)  # fmt: skip
    for k, label in enumerate(("position error [m]", "orientation error [rad]")):
        if thresholds is not None:
            axes[k].axhline(thresholds[k], color="k", linestyle="--", linewidth=1,
                            label=f"threshold {thresholds[k]:g}")  # fmt: skip
        axes[k].set_yscale("log")
        axes[k].set_xlabel("iteration")
        axes[k].set_ylabel(label)


@styled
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
    arrays, names = _check_histories(histories, labels)
    fig = style.figure(style.TEXT_WIDTH, 3.0)
    axes = fig.subplots(1, 2, sharex=True)
    from matplotlib import colormaps

    cmap = colormaps["tab10" if len(names) <= 10 else "tab20"]
    colors = [cmap(i % cmap.N) for i in range(len(names))]
    _convergence_axes(axes, arrays, names, colors, thresholds)
    if len(names) <= 12:
        axes[1].legend()
    fig.suptitle(title)
    return fig


@styled
def ik_damping(
    arm: Arm,
    target: ArrayLike = DAMPING_TARGET,
    q0: ArrayLike = DAMPING_Q0,
    *,
    floors: Sequence[float] = DAMPING_FLOORS,
    targets: int = 500,
    seed: int = 0,
) -> Figure:
    """The damping experiment: DLS convergence for two damping floors.

    Parameters
    ----------
    arm
        The arm.
    target
        The configuration whose flange pose is the target of the convergence panels [rad].
    q0
        The seed of every solve [rad].
    floors
        Damping floors ``λ_floor`` compared (option ``damping_floor`` of
        :func:`cosim.robot.ik.ik`).
    targets
        Random targets of the histogram: FK of configurations drawn by
        :func:`cosim.verify.ik.random_configurations` with ``seed``.
    seed
        Seed of the draw (also the restart seed of every solve).

    Returns
    -------
    Figure
        Three axes: position and orientation error versus iteration (log y), one line per
        floor, and the histogram of iterations (all attempts) over the random targets,
        one step outline per floor. Legends give the floors and iteration counts.
    """
    from cosim.verify.ik import NUMERICAL_TOL, random_configurations

    floors = [float(f) for f in floors]
    if not floors:
        raise InputError("floors: expected at least one damping floor")
    style.check_int("targets", targets)
    q_seed = np.asarray(q0, dtype=np.float64)
    T = arm.fk(np.asarray(target, dtype=np.float64))
    runs = [arm.ik(T, q_seed, damping_floor=f, seed=seed) for f in floors]
    colors = [style.series_color(i) for i in range(len(floors))]
    names = [_floor_label(f) + f": {r.iterations} it" for f, r in zip(floors, runs, strict=True)]

    fig = style.figure(style.TEXT_WIDTH, 4.6)
    grid = fig.add_gridspec(2, 2)
    ax_p = fig.add_subplot(grid[0, 0])
    ax_o = fig.add_subplot(grid[0, 1], sharex=ax_p)
    ax_h = fig.add_subplot(grid[1, :])
    _convergence_axes((ax_p, ax_o), [r.history for r in runs], names, colors, NUMERICAL_TOL)
    ax_p.set_title("one target")
    ax_o.set_title("one target")
    ax_o.legend()

    Ts = arm.fk(random_configurations(arm, targets, seed))
    counts = [[arm.ik(Tk, q_seed, damping_floor=f, seed=seed).iterations for Tk in Ts]
              for f in floors]  # fmt: skip
    cap = HISTOGRAM_CAP
    edges = np.arange(0.0, cap + 3.0, 2.0) - 0.5
    for f, c, color in zip(floors, counts, colors, strict=True):
        a = np.asarray(c)
        over = int(np.count_nonzero(a > cap))
        extra = f", {over} above {cap} drawn at {cap}" if over else ""
        ax_h.hist(np.minimum(a, cap), bins=edges, histtype="step", linewidth=1.4, color=color,
                  label=f"{_floor_label(f)}: median {np.median(a):g} it{extra}")  # fmt: skip
    ax_h.set_xlabel("iterations (all attempts)")
    ax_h.set_ylabel("targets")
    ax_h.set_title(f"{targets} random targets from one seed (seed {seed})")
    ax_h.legend()
    fig.suptitle(f"{arm.model.name}: damped-least-squares IK, damping floor λ_floor")
    return fig


def _floor_label(f: float) -> str:
    return f"λ_floor = {f:g} m²"


# --------------------------------------------------------------------------- verification


def verification_errors(arm: Arm, samples: int, seed: int) -> dict[str, Any]:
    """FK -> IK -> FK pose errors of :mod:`cosim.verify.ik` on ``samples`` seeded random
    configurations.

    Returns
    -------
    dict
        ``manipulability`` (samples,) of the generating configurations; ``numerical``:
        ``(position, orientation)`` errors (samples,) of ``ik`` from
        :data:`cosim.verify.ik.Q0`; ``closed_form``: ``(position, orientation, sample)``
        per solution of ``ik_all`` (``sample`` the index of its configuration), or None
        for an arm that is not UR-type.
    """
    from cosim.robot.kinematics import pose_error
    from cosim.verify.ik import Q0, random_configurations

    m = arm.model
    Q = random_configurations(arm, samples, seed)
    T = arm.fk(Q)
    out: dict[str, Any] = {
        "manipulability": np.atleast_1d(np.asarray(arm.manipulability(Q), dtype=np.float64))
    }
    try:
        sols = arm.ik_all(T)
    except ConfigError:
        out["closed_form"] = None
    else:
        counts = np.array([len(s) for s in sols])
        flat = np.concatenate(sols) if counts.sum() else np.empty((0, m.n))
        owner = np.repeat(np.arange(samples), counts)
        pos, ori = pose_error(arm.fk(flat), T[owner]) if owner.size else (np.empty(0),) * 2
        out["closed_form"] = (np.atleast_1d(pos), np.atleast_1d(ori), owner)
    q0 = np.clip(np.resize(np.asarray(Q0), m.n), m.q_min, m.q_max)
    q_ik = np.array([arm.ik(Tk, q0, seed=seed).q for Tk in T])
    pos, ori = pose_error(arm.fk(q_ik), T)
    out["numerical"] = (np.atleast_1d(pos), np.atleast_1d(ori))
    return out


def _zeros_note(series: list[tuple[str, Array, Array, Array]], zeros: dict[str, int]) -> str:
    """The histogram's note in words: how many errors of each series are exactly zero
    (drawn at :data:`ZERO_FLOOR` on the log axis), e.g. ``"96 of 14104 closed-form
    solutions"``."""
    what = {"closed form": "closed-form solutions", "numerical": "numerical solves"}
    rows = []
    for name, pos, _, _ in series:
        kind = next((v for key, v in what.items() if name.startswith(key)), name)
        rows.append(f"{zeros[name]} of {pos.size} {kind}")
    return f"exactly 0 (drawn at {ZERO_FLOOR:g}):\n" + "\n".join(rows)


@styled
def ik_verification(arm: Arm, samples: int = 2000, seed: int = 0) -> Figure:
    """Random-configuration verification: FK -> IK -> FK pose errors.

    Parameters
    ----------
    arm
        The arm.
    samples
        Random configurations (:func:`verification_errors`).
    seed
        Seed of the draw.

    Returns
    -------
    Figure
        Top: position and orientation error histograms on log x axes, closed form
        (every solution) and numerical, each normalised to fractions of its size. Bottom:
        the errors against the manipulability ``|det J|`` of the generating configuration
        (log-log); exact zeros drawn at :data:`ZERO_FLOOR`.
    """
    from cosim.verify.ik import CLOSED_FORM_TOL, NUMERICAL_TOL

    style.check_int("samples", samples)
    data = verification_errors(arm, samples, seed)
    w = data["manipulability"]
    series: list[tuple[str, Array, Array, Array]] = []  # name, position, orientation, w
    if data["closed_form"] is not None:
        pos, ori, owner = data["closed_form"]
        series.append(("closed form ik_all (every solution)", pos, ori, w[owner]))
    pos, ori = data["numerical"]
    series.append(("numerical ik from one seed", pos, ori, w))
    colors = [style.series_color(i) for i in range(len(series))]

    fig = style.figure(style.TEXT_WIDTH, 5.8)
    axes = fig.subplots(2, 2)
    tols = (max(CLOSED_FORM_TOL[0], NUMERICAL_TOL[0]), max(CLOSED_FORM_TOL[1], NUMERICAL_TOL[1]))
    for k, label in enumerate(("position error [m]", "orientation error [rad]")):
        zeros = _histogram_axes(axes[0, k], {s[0]: s[1 + k] for s in series}, label, tols[k],
                                normalise=True, colors=colors, legend=False)  # fmt: skip
        axes[0, k].text(0.98, 0.97, _zeros_note(series, zeros), transform=axes[0, k].transAxes,
                        ha="right", va="top", fontsize=7,
                        bbox={"facecolor": "white", "edgecolor": "0.8", "alpha": 0.9,
                              "boxstyle": "round,pad=0.3"})  # fmt: skip
        # headroom above the tallest bar: the note sits over empty space
        tallest = max((float(np.max(p.get_xy()[:, 1])) for p in axes[0, k].patches), default=1.0)
        axes[0, k].set_ylim(0.0, 1.45 * tallest)
        ax = axes[1, k]
        for (name, *errs, ws), color in zip(series, colors, strict=True):
            ax.scatter(np.maximum(ws, 1e-12), np.maximum(errs[k], ZERO_FLOOR), s=3, alpha=0.5,
                       color=color, linewidths=0, label=name)  # fmt: skip
        ax.axhline(tols[k], color="k", linestyle="--", linewidth=1, label="threshold")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("manipulability |det J| [m³]")
        ax.set_ylabel(label)
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], color=c, linewidth=1.6, label=f"{name} (n={pos.size})")
               for (name, pos, _, _), c in zip(series, colors, strict=True)]  # fmt: skip
    handles.append(Line2D([], [], color="k", linestyle="--", linewidth=1,
                          label=f"threshold {tols[0]:g} m, {tols[1]:g} rad"))  # fmt: skip
    fig.legend(handles=handles, loc="outside lower center", ncols=2)
    fig.suptitle(f"{arm.model.name}: FK -> IK -> FK on {samples} random configurations "
                 f"(seed {seed})")  # fmt: skip
    return fig


# --------------------------------------------------------------------------- cosim verify ik


def ik_report_figures(arm: Arm, report: IKVerifyReport, out: str | Path) -> IKVerifyReport:
    """Draw the :data:`cosim.verify.ik.FIGURES` of ``report`` (of
    :func:`cosim.verify.ik.verify_ik` on ``arm``) into the directory ``out`` (created):
    the pose error histograms, the convergence of the first ten numerical solves and of
    the slowest, and the arm's typical poses. Returns the report with their paths."""
    import dataclasses

    from cosim.verify.ik import FIGURES

    if report.solves is None:
        raise InputError("the report carries no solves to draw (made by verify_ik?)")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (cf_pos, cf_ori), (ik_pos, ik_ori) = (
        report.solves.closed_form_errors,
        report.solves.numerical_errors,
    )
    results = report.solves.numerical
    pos = {"numerical ik": ik_pos}
    ori = {"numerical ik": ik_ori}
    if cf_pos.size:
        pos = {"closed form ik_all": cf_pos, **pos}
        ori = {"closed form ik_all": cf_ori, **ori}
    n = len(results)
    histogram, convergence, poses = FIGURES
    figs = {
        histogram: error_histogram(
            pos, ori, title=f"FK -> IK -> FK pose errors, {n} random configurations"
        ),
    }
    # convergence: the first ten solves, and the slowest one
    picks = list(range(min(10, n)))
    slowest = int(np.argmax([r.iterations for r in results]))
    if slowest not in picks:
        picks.append(slowest)
    labels = [f"sample {k} ({results[k].iterations} it, {results[k].restarts} restarts)"
              for k in picks]  # fmt: skip
    figs[convergence] = ik_convergence([results[k].history for k in picks], labels)
    figs[poses] = arm_poses(arm) if arm.model.n == 6 else arm_poses(arm, {
        "zero": np.zeros(arm.model.n)})  # fmt: skip
    paths = []
    for name, fig in figs.items():
        path = out / name
        fig.savefig(path, dpi=120)
        paths.append(path)
    return dataclasses.replace(report, figures=paths)


__all__ = [
    "TYPICAL_POSES",
    "ZERO_FLOOR",
    "arm_poses",
    "chain_points",
    "error_histogram",
    "ik_convergence",
    "ik_damping",
    "ik_report_figures",
    "ik_verification",
    "verification_errors",
    "workspace",
    "workspace_points",
]
