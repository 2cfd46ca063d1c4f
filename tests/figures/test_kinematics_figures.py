"""Kinematics figures: structure and data (no image comparison).

References: the arm's own frames and FK for the drawn geometry (the figure must draw
exactly those transforms), the seeded uniform draw re-done here for the workspace, the
pose error of an independent FK for the IK figures, and conservation (every sample is
counted once in every histogram).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from figure_checks import (
    assert_equal_3d,
    assert_labels_clear,
    label_extents,
    legend_texts,
    line_xyz,
    step_heights,
)

from cosim.errors import InputError
from cosim.figures.kinematics import (
    DAMPING_FLOORS,
    DAMPING_Q0,
    DAMPING_TARGET,
    HISTOGRAM_CAP,
    TYPICAL_POSES,
    ZERO_FLOOR,
    arm_poses,
    error_histogram,
    ik_convergence,
    ik_damping,
    ik_verification,
    workspace,
)
from cosim.figures.style import AXIS_COLORS
from cosim.robot.arm import Arm
from cosim.robot.kinematics import pose_error

# ------------------------------------------------------------------------------ poses


def test_arm_poses_are_drawn_one_pose_per_panel_from_the_frames(arm: Arm) -> None:
    poses = {"upright": TYPICAL_POSES["stretched upright"], "zero": np.zeros(6)}
    fig = arm_poses(arm, poses)
    assert len(fig.axes) == 2  # one panel per pose
    limits = set()
    for ax, (label, q) in zip(fig.axes, poses.items(), strict=True):
        assert ax.get_title() == label
        lines = ax.get_lines()
        # the chain polyline + the flange triad (3) + the base triad (3)
        assert len(lines) == 1 + 3 + 3
        (chain,) = [ln for ln in lines if ln.get_label() == label]
        np.testing.assert_allclose(line_xyz(chain), arm.frames(q)[:, :3, 3])
        assert chain.get_marker() == "o"  # the joints
        assert_equal_3d(ax)
        limits.add((ax.get_xlim(), ax.get_ylim(), ax.get_zlim()))
    assert len(limits) == 1  # every panel on the same scale: the poses compare
    # the flange triad of "zero" points along the flange frame's axes
    F = arm.fk(np.zeros(6))
    triad = fig.axes[1].get_lines()[1:4]
    for k, ln in enumerate(triad):
        p = line_xyz(ln)
        np.testing.assert_allclose(p[0], F[:3, 3])
        np.testing.assert_allclose((p[1] - p[0]) / 0.08, F[:3, k], atol=1e-12)
        assert ln.get_color() == AXIS_COLORS[k]
    # the legend says which colour is which axis
    (legend,) = fig.legends
    assert legend_texts(legend) == ["x axis", "y axis", "z axis"]
    assert [h.get_color() for h in legend.legend_handles] == list(AXIS_COLORS)


def test_arm_poses_every_frame_axes_and_the_named_typical_poses(arm: Arm) -> None:
    fig = arm_poses(arm, frame_axes=True)
    assert len(fig.axes) == len(TYPICAL_POSES)
    chains = []
    for ax, label in zip(fig.axes, TYPICAL_POSES, strict=True):
        assert ax.get_title().replace("\n", " ") == label  # long names wrapped
        (chain,) = [ln for ln in ax.get_lines() if ln.get_label() == label]
        chains.append(chain)
        # a triad per link frame, plus the base triad
        assert len(ax.get_lines()) == 1 + 6 * 3 + 3
        assert_equal_3d(ax)
    names = " ".join(TYPICAL_POSES)
    for word in ("zero", "home", "stretched", "folded", "workspace edge"):
        assert word in names
    for ln in chains:  # the typical poses stay above the base plane
        assert line_xyz(ln)[:, 2].min() >= -1e-12
    # the data fit in the (equal, common) axis ranges
    ax = fig.axes[0]
    allp = np.vstack([line_xyz(ln) for ln in chains])
    for k, lim in enumerate((ax.get_xlim(), ax.get_ylim(), ax.get_zlim())):
        assert lim[0] < allp[:, k].min()
        assert allp[:, k].max() < lim[1]


def test_workspace_points_are_fk_of_the_seeded_draw(arm: Arm) -> None:
    n, seed, slab = 3000, 4, 0.05
    fig = workspace(arm, samples=n, seed=seed, shown_3d=500, slab=slab)
    ax3, ax, cbar = fig.axes
    # the draw, re-done: uniform within the limits, the elbow within ±π
    lo, hi = arm.model.q_min.copy(), arm.model.q_max.copy()
    lo[2], hi[2] = -math.pi, math.pi
    Q = np.random.default_rng(seed).uniform(lo, hi, size=(n, 6))
    p = arm.fk(Q)[:, :3, 3]
    (scatter3,) = ax3.collections
    x, y, z = scatter3._offsets3d
    np.testing.assert_allclose(np.column_stack([x, y, z]), p[:500])
    assert_equal_3d(ax3)
    (scatter,) = ax.collections
    inside = np.abs(p[:, 1]) <= slab
    np.testing.assert_allclose(scatter.get_offsets(), p[inside][:, [0, 2]])
    np.testing.assert_allclose(scatter.get_array(), arm.manipulability(Q[inside]))
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("x [m]", "z [m]")
    assert cbar.get_ylabel() == "manipulability |det J| [m³]"
    # the legend below the slice (not over its points), the title over the figure (a 3D
    # axes' title was clipped at the page's left), every word clear of the others
    assert ax.get_legend() is None
    (legend,) = fig.legends
    assert legend_texts(legend) == [f"|y| <= 0.05 m ({int(inside.sum())} of {n})",
                                    "base origin"]  # fmt: skip
    assert fig._suptitle.get_text() == "UR5e: reachable flange (TCP) positions"
    assert ax3.get_title() == f"3D, 500 of {n} configurations"
    assert_labels_clear(fig)
    assert label_extents(fig)["legend0"].y1 < ax.get_window_extent().y0
    # the reach of the UR5e: no flange point beyond a2 + a3 + d5 + d6 of the shoulder
    reach = 0.425 + 0.3922 + math.hypot(0.1333, 0.0997 + 0.0996)
    assert np.linalg.norm(p - [0, 0, 0.1625], axis=1).max() < reach


def test_workspace_rejects_bad_arguments(arm: Arm) -> None:
    with pytest.raises(InputError, match=r"^samples: expected an integer >= 1, got 0$"):
        workspace(arm, samples=0)
    with pytest.raises(InputError, match=r"^slab: expected a number > 0, got -1$"):
        workspace(arm, samples=10, slab=-1)


# ------------------------------------------------------------------------------ histograms


def test_error_histogram_log_axes_and_zero_count() -> None:
    rng = np.random.default_rng(0)
    pos = {
        "a": np.r_[10 ** rng.uniform(-16, -12, 100), 0.0, 0.0],
        "b": 10 ** rng.uniform(-12, -9, 50),
    }
    ori = {"a": 10 ** rng.uniform(-16, -12, 102), "b": 10 ** rng.uniform(-12, -9, 50)}
    fig = error_histogram(pos, ori)
    assert len(fig.axes) == 2
    for ax in fig.axes:
        assert ax.get_xscale() == "log"
        assert ax.get_xlim()[0] <= ZERO_FLOOR
    labels = legend_texts(fig.axes[0].get_legend())
    assert labels == ["a (n=102, 2 exactly 0)", "b (n=50)", "threshold 1e-10"]
    assert fig.axes[1].get_xlabel() == "orientation error [rad]"
    # one step outline per series on each axes, every sample counted once
    assert [len(ax.patches) for ax in fig.axes] == [2, 2]
    assert [step_heights(p).sum() for p in fig.axes[0].patches] == [102, 50]
    assert fig.axes[0].get_ylabel() == "count"


def test_error_histogram_normalised_sums_to_one() -> None:
    rng = np.random.default_rng(1)
    pos = {"many": 10 ** rng.uniform(-16, -12, 800), "few": 10 ** rng.uniform(-12, -9, 100)}
    fig = error_histogram(pos, pos, normalise=True)
    for ax in fig.axes:
        np.testing.assert_allclose([step_heights(p).sum() for p in ax.patches], [1.0, 1.0])
        assert ax.get_ylabel() == "fraction of solutions"


# ------------------------------------------------------------------------------ convergence


def test_ik_convergence_log_y_one_line_per_run(arm: Arm) -> None:
    T = arm.fk([0.3, -1.1, 1.3, -0.7, 0.9, 0.4])
    runs = [arm.ik(T, q0) for q0 in ([0.1, -1.2, 1.4, -1.5, 1.2, 0.3], [1.0, -2.0, 2.0, 0, 1, 0])]
    # a solve with restarts draws them too
    restarted = arm.ik(arm.fk([3.173, -0.501, 0.374, -2.282, 6.066, -1.433]),
                       [0.1, -1.2, 1.4, -1.5, 1.2, 0.3], seed=5)  # fmt: skip
    assert restarted.restarts > 0
    assert restarted.history.shape[0] == restarted.iterations + restarted.restarts + 1
    runs.append(restarted)
    fig = ik_convergence([r.history for r in runs], ["a", "b", "c"])
    assert len(fig.axes) == 2
    for k, ax in enumerate(fig.axes):
        assert ax.get_yscale() == "log"
        runs_drawn = [ln for ln in ax.get_lines() if ln.get_label() in ("a", "b", "c")]
        assert len(runs_drawn) == 3
        for ln, r in zip(runs_drawn, runs, strict=True):
            # one point per history row (iterations + attempts: restarts add rows)
            np.testing.assert_array_equal(ln.get_xdata(), np.arange(r.history.shape[0]))
            np.testing.assert_allclose(ln.get_ydata(), np.maximum(r.history[:, k], ZERO_FLOOR))
    assert fig.axes[0].get_ylabel() == "position error [m]"


def test_ik_convergence_rejects_mismatched_labels() -> None:
    with pytest.raises(InputError, match=r"^labels: expected 2 \(one per history\), got 1$"):
        ik_convergence([np.zeros((3, 2)), np.zeros((2, 2))], ["a"])
    with pytest.raises(InputError, match=r"^histories\[0\]: expected shape \(k, 2\), got \(3,\)$"):
        ik_convergence([np.zeros(3)])


def test_ik_damping_two_floors_and_the_iteration_histogram(arm: Arm) -> None:
    targets = 60
    fig = ik_damping(arm, targets=targets, seed=2)
    ax_p, ax_o, ax_h = fig.axes
    T = arm.fk(np.asarray(DAMPING_TARGET))
    for k, ax in enumerate((ax_p, ax_o)):
        assert ax.get_yscale() == "log"
        assert ax.get_xlabel() == "iteration"
        runs = [ln for ln in ax.get_lines() if ln.get_label().startswith("λ_floor")]
        assert len(runs) == len(DAMPING_FLOORS) == 2
        for ln, floor in zip(runs, DAMPING_FLOORS, strict=True):
            r = arm.ik(T, np.asarray(DAMPING_Q0), damping_floor=floor, seed=2)
            assert ln.get_label() == f"λ_floor = {floor:g} m²: {r.iterations} it"
            # the last point drawn is the error an independent FK finds at the solution
            final = pose_error(arm.fk(r.q), T)[k]
            assert ln.get_ydata()[-1] == pytest.approx(max(final, ZERO_FLOOR), rel=1e-6, abs=1e-15)
            assert ln.get_ydata()[-1] <= (1e-10, 1e-9)[k]
    assert ax_p.get_ylabel() == "position error [m]"
    assert ax_o.get_ylabel() == "orientation error [rad]"
    # the heavier floor converges more slowly (linearly instead of quadratically)
    default, heavy = (len(ln.get_xdata()) for ln in ax_p.get_lines()[:2])
    assert heavy > 2 * default
    # one outline per floor, every target counted once (those above the cap in the last bin)
    assert len(ax_h.patches) == 2
    for patch in ax_h.patches:
        assert step_heights(patch).sum() == targets
        assert patch.get_xy()[:, 0].max() <= HISTOGRAM_CAP + 2
    assert (ax_h.get_xlabel(), ax_h.get_ylabel()) == ("iterations (all attempts)", "targets")
    assert all(t.startswith("λ_floor = ") for t in legend_texts(ax_h.get_legend()))


def test_ik_damping_rejects_bad_arguments(arm: Arm) -> None:
    with pytest.raises(InputError, match=r"^floors: expected at least one damping floor$"):
        ik_damping(arm, floors=())
    with pytest.raises(InputError, match=r"^targets: expected an integer >= 1, got 0$"):
        ik_damping(arm, targets=0)


# ------------------------------------------------------------------------------ verification


def test_ik_verification_histograms_and_error_vs_manipulability(arm: Arm) -> None:
    n = 150
    fig = ik_verification(arm, samples=n, seed=3)
    axes = fig.axes
    assert len(axes) == 4
    hist_p, hist_o, sc_p, sc_o = axes
    # the closed-form count, independently: every solution of every pose
    lo, hi = arm.model.q_min.copy(), arm.model.q_max.copy()
    lo[2], hi[2] = -math.pi, math.pi
    Q = np.random.default_rng(3).uniform(lo, hi, size=(n, 6))
    solutions = sum(len(s) for s in arm.ik_all(arm.fk(Q)))
    assert n <= solutions <= 8 * n
    for ax in (hist_p, hist_o):
        assert ax.get_xscale() == "log"
        assert ax.get_ylabel() == "fraction of solutions"
        # normalised: each series sums to 1, so a series 8 times larger is not 8 times taller
        np.testing.assert_allclose([step_heights(p).sum() for p in ax.patches], [1.0, 1.0])
    for ax, label, tol in ((sc_p, "position error [m]", 1e-10),
                           (sc_o, "orientation error [rad]", 1e-9)):  # fmt: skip
        assert (ax.get_xscale(), ax.get_yscale()) == ("log", "log")
        assert ax.get_xlabel() == "manipulability |det J| [m³]"
        assert ax.get_ylabel() == label
        closed, numerical = ax.collections
        assert len(closed.get_offsets()) == solutions
        assert len(numerical.get_offsets()) == n
        # x: the manipulability of the generating configuration
        np.testing.assert_allclose(np.sort(numerical.get_offsets()[:, 0]),
                                   np.sort(np.maximum(arm.manipulability(Q), 1e-12)))  # fmt: skip
        # every plotted error is below the verification thresholds (issue 2)
        assert np.all(numerical.get_offsets()[:, 1] <= tol)
        assert np.all(closed.get_offsets()[:, 1] <= 1e-10)
    # the note of exact zeros in words, each count out of its series' size, and clear of
    # the histogram outlines (its box holds no outline vertex)
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    for ax in (hist_p, hist_o):
        (note,) = ax.texts
        head, closed_row, numerical_row = note.get_text().splitlines()
        assert head == "exactly 0 (drawn at 1e-18):"
        assert closed_row.endswith(f" of {solutions} closed-form solutions")
        assert numerical_row.endswith(f" of {n} numerical solves")
        box = note.get_bbox_patch().get_window_extent(renderer)
        assert ax.get_window_extent(renderer).contains(box.x0, box.y0)
        for patch in ax.patches:
            xy = patch.get_transform().transform(patch.get_xy())
            inside = (box.x0 < xy[:, 0]) & (xy[:, 0] < box.x1) & (box.y0 < xy[:, 1])
            assert not np.any(inside & (xy[:, 1] < box.y1))
    (legend,) = fig.legends
    assert legend_texts(legend) == [
        f"closed form ik_all (every solution) (n={solutions})",
        f"numerical ik from one seed (n={n})",
        "threshold 1e-10 m, 1e-09 rad",
    ]
