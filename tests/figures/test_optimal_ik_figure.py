"""The optimal-IK figure: every analytic solution drawn (each reaches the target by an
independent FK), one bar per solution, the travel bars recomputed from the 2π-nearest
equivalents, and the optimal bars marked where the costs are least."""

from __future__ import annotations

import numpy as np
import pytest
from figure_checks import assert_equal_3d, legend_texts, line_xyz

from cosim.errors import InputError
from cosim.figures.optimal_ik import Q_NOW, Q_TARGET, optimal_ik
from cosim.robot.arm import Arm


def test_every_solution_is_drawn_reaching_the_target(arm: Arm) -> None:
    fig = optimal_ik(arm)
    ax3, ax_travel, ax_energy = fig.axes
    T = arm.fk(np.asarray(Q_TARGET))
    q_now = np.asarray(Q_NOW)
    solutions = arm.ik_all(T, q_now[5])
    k = len(solutions)
    assert k == 8
    lines = {ln.get_label(): ln for ln in ax3.get_lines()}
    candidates = [lines[name] for name in lines if name.startswith("#")]
    assert len(candidates) == k
    for ln in candidates:  # the flange of every drawn arm is at the target
        np.testing.assert_allclose(line_xyz(ln)[-1], T[:3, 3], atol=1e-9)
    np.testing.assert_allclose(line_xyz(lines["q_now (start)"]), arm.frames(q_now)[:, :3, 3])
    assert lines["q_now (start)"].get_linestyle() == "--"
    assert_equal_3d(ax3)

    # travel: each solution moved to its 2π-equivalent nearest q_now (the limits are ±2π)
    nearest = q_now + (solutions - q_now + np.pi) % (2 * np.pi) - np.pi
    travel = ((nearest - q_now) ** 2).sum(axis=1)
    bars = [p.get_height() for p in ax_travel.patches]
    assert len(bars) == k
    np.testing.assert_allclose(np.sort(bars), np.sort(travel), rtol=1e-9)
    energy = np.array([p.get_height() for p in ax_energy.patches])
    assert len(energy) == k
    assert np.all(energy > 0)

    # the optimal bars: outlined, annotated, at the least cost, and named in the legend
    for ax, values, criterion in ((ax_travel, np.array(bars), "travel"),
                                  (ax_energy, energy, "energy")):  # fmt: skip
        best = int(np.argmin(values))
        widths = [p.get_linewidth() for p in ax.patches]
        assert widths.index(max(widths)) == best
        (note,) = ax.texts
        assert note.get_text() == f"{criterion}-optimal"
        assert note.xy[0] == pytest.approx(best)
        names = [t for t in legend_texts(fig.legends[0]) if t.startswith(f"#{best} ")]
        assert len(names) == 1
        assert f"{criterion}-optimal" in names[0]
    # the case is chosen so that the two criteria disagree
    assert int(np.argmin(bars)) != int(np.argmin(energy))
    assert ax_travel.get_ylabel().startswith("travel")
    assert "[rad²]" in ax_travel.get_ylabel()
    assert "[N² m² s]" in ax_energy.get_ylabel()


def test_optimal_ik_accepts_a_pose_and_rejects_other_shapes(arm: Arm) -> None:
    T = arm.fk(np.asarray(Q_TARGET))
    fig = optimal_ik(arm, T)
    assert len(fig.axes[1].patches) == 8
    with pytest.raises(InputError, match=r"^target: expected a \(4, 4\) pose or \(6,\) joint"):
        optimal_ik(arm, np.zeros(3))


def test_every_title_is_on_the_page(arm: Arm) -> None:
    fig = optimal_ik(arm)
    fig.canvas.draw()
    page = fig.bbox
    titles = [ax.title for ax in fig.axes if ax.get_title()]
    assert titles
    for t in titles:
        box = t.get_window_extent()
        assert page.x0 <= box.x0
        assert box.x1 <= page.x1, t.get_text()
        assert box.y1 <= page.y1
