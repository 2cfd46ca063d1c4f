"""Kinematics figures: structure and data (no image comparison)."""

from __future__ import annotations

import numpy as np
import pytest

from cosim.figures.kinematics import (
    TYPICAL_POSES,
    ZERO_FLOOR,
    arm_poses,
    error_histogram,
    ik_convergence,
)
from cosim.robot.arm import Arm


@pytest.fixture(scope="module")
def arm() -> Arm:
    return Arm.load("ur5e")


def test_arm_poses_are_drawn_from_the_frames(arm: Arm) -> None:
    poses = {"upright": TYPICAL_POSES["upright"], "zero": np.zeros(6)}
    fig = arm_poses(arm, poses)
    (ax,) = fig.axes
    lines = ax.get_lines()
    # per pose: the chain polyline + the flange triad (3); then the base triad (3)
    assert len(lines) == 2 * 4 + 3
    chains = [ln for ln in lines if ln.get_label() in poses]
    assert [ln.get_label() for ln in chains] == ["upright", "zero"]
    for ln, q in zip(chains, poses.values(), strict=True):
        x, y, z = ln.get_data_3d()
        np.testing.assert_allclose(np.column_stack([x, y, z]), arm.frames(q)[:, :3, 3])
    # equal scaling: equal ranges on the three axes and a cubic box
    spans = [np.ptp(lim) for lim in (ax.get_xlim(), ax.get_ylim(), ax.get_zlim())]
    np.testing.assert_allclose(spans, spans[0], rtol=1e-12)
    np.testing.assert_allclose(ax.get_box_aspect(), ax.get_box_aspect()[0], rtol=1e-12)
    assert ax.get_xlabel() == "x [m]"


def test_typical_poses_stay_above_the_base_plane(arm: Arm) -> None:
    fig = arm_poses(arm)
    chains = [ln for ln in fig.axes[0].get_lines() if ln.get_label() in TYPICAL_POSES]
    assert len(chains) == len(TYPICAL_POSES)
    for ln in chains:
        assert ln.get_data_3d()[2].min() >= -1e-12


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
    labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert labels == ["a (n=102, 2 exactly 0)", "b (n=50)", "threshold 1e-10"]
    assert fig.axes[1].get_xlabel() == "orientation error [rad]"
    # one step outline per series on each axes
    assert [len(ax.patches) for ax in fig.axes] == [2, 2]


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
