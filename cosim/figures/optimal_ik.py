"""The "optimal inverse solution" figure: every analytic IK solution of one target, drawn
as arms, with the travel and energy cost of moving to each.

The candidates and their costs are those of ``Arm.ik_best(..., with_costs=True)``
(:mod:`cosim.robot.selection`): every closed-form solution moved to its 2π-equivalent
nearest the current configuration, the travel ``Δqᵀ W Δq`` and the energy ``∫ τᵀτ dt``
of the rest-to-rest quintic move to it (inverse dynamics with gravity). The travel- and
the energy-optimal candidates are the ones ``ik_best`` returns for each criterion.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from cosim.errors import InputError
from cosim.figures import style
from cosim.figures._arm3d import draw_arm, draw_triad, set_equal_3d
from cosim.figures.style import styled

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from cosim.robot.arm import Arm

Array = NDArray[np.float64]

#: The current configuration of the default case (UR5e home, elbow up) [rad].
Q_NOW = (0.0, -math.pi / 2, math.pi / 2, -math.pi / 2, -math.pi / 2, 0.0)
#: The configuration whose flange pose is the default target [rad]: a seeded draw near
#: home with eight solutions, for which the travel- and the energy-optimal ones differ.
Q_TARGET = (0.71, -2.5, 2.03, -2.22, -0.84, 0.08)


def _branch_text(signs: NDArray[np.int64]) -> str:
    s, e, w = (int(x) for x in signs)
    return f"{'R' if s > 0 else 'L'}/{'up' if e > 0 else 'dn'}/{'+' if w > 0 else '-'}"


@styled
def optimal_ik(
    arm: Arm,
    target: ArrayLike | None = None,
    q_now: ArrayLike = Q_NOW,
    *,
    weights: ArrayLike | None = None,
) -> Figure:
    """All analytic IK solutions of one target as arms, with their travel and energy.

    Parameters
    ----------
    arm
        A UR-type arm (closed-form IK; another raises ConfigError).
    target
        (4, 4) flange pose, or (n,) joint angles whose flange pose is the target; default
        the pose of :data:`Q_TARGET`.
    q_now
        The current configuration [rad] the moves start from.
    weights
        Travel weights ``W`` (n,), default all ones.

    Returns
    -------
    Figure
        Left a 3D axes (equal scaling): the arm at ``q_now`` (black dashed) and one arm
        per candidate (``#k`` and its shoulder/elbow/wrist branch), the optimal ones
        drawn thicker, the target frame as a triad. Right two bar charts, one bar per
        candidate in the candidate's colour: travel [rad²] and ``∫ τᵀτ dt`` [N² m² s],
        the optimal bar of each outlined and annotated.
    """
    qn = np.asarray(q_now, dtype=np.float64)
    if target is None:
        target = Q_TARGET
    tgt = np.asarray(target, dtype=np.float64)
    if tgt.shape == (arm.n,):
        T = arm.fk(tgt)
    elif tgt.shape == (4, 4):
        T = tgt
    else:
        raise InputError(f"target: expected a (4, 4) pose or ({arm.n},) joint angles, got "
                         f"shape {tgt.shape}")  # fmt: skip
    by_travel = arm.ik_best(T, qn, "travel", weights, with_costs=True)
    by_energy = arm.ik_best(T, qn, "energy", weights, with_costs=True)
    cands = by_travel.candidates  # type: ignore[union-attr]
    best = {"travel": by_travel.index, "energy": by_energy.index}  # type: ignore[union-attr]
    Q = np.array([c.q for c in cands])
    branches = [_branch_text(b) for b in np.atleast_2d(arm.branch_signs(Q))]
    names = []
    for k in range(len(cands)):
        tags = [c for c in ("travel", "energy") if best[c] == k]
        tag = f", {' + '.join(tags)}-optimal" if tags else ""
        names.append(f"#{k} {branches[k]}{tag}")
    colors = [style.series_color(k) for k in range(len(cands))]

    fig = style.figure(style.TEXT_WIDTH, 4.6)
    fig.get_layout_engine().set(wspace=0.08)
    grid = fig.add_gridspec(2, 2, width_ratios=(1.25, 1.0))
    ax3 = fig.add_subplot(grid[:, 0], projection="3d")
    draw_arm(ax3, arm, qn, color=style.REFERENCE_COLOR, linestyle=style.REFERENCE_STYLE,
             linewidth=1.4, label="q_now (start)")  # fmt: skip
    pts = [arm.frames(qn)[:, :3, 3]]
    for k, q in enumerate(Q):
        optimal = k in best.values()
        draw_arm(ax3, arm, q, color=colors[k], linewidth=2.8 if optimal else 1.2,
                 alpha=1.0 if optimal else 0.7, label=names[k])  # fmt: skip
        pts.append(arm.frames(q)[:, :3, 3])
    draw_triad(ax3, T, 0.1)
    set_equal_3d(ax3, np.vstack(pts), ticks=4)
    ax3.set_title(f"{arm.model.name}: {len(cands)} analytic solutions of one target")
    ax3.view_init(elev=20, azim=-70)

    values = {
        "travel": ([c.travel for c in cands], r"travel $\Delta q^T W \Delta q$ [rad²]"),
        "energy": ([c.torque_squared for c in cands], r"energy $\int \tau^T \tau\, dt$ [N² m² s]"),
    }
    x = np.arange(len(cands))
    bar_axes = []
    for r, (criterion, (v, label)) in enumerate(values.items()):
        ax = fig.add_subplot(grid[r, 1])
        bars = ax.bar(x, v, color=colors, edgecolor=colors, linewidth=0.8)
        b = best[criterion]
        bars[b].set_edgecolor("k")
        bars[b].set_linewidth(2.0)
        # kept inside the axes at the first and the last bar
        ha = "left" if b == 0 else ("right" if b == len(cands) - 1 else "center")
        ax.annotate(f"{criterion}-optimal", (x[b], v[b]), xytext=(0, 3),
                    textcoords="offset points", ha=ha, va="bottom", fontsize=7)  # fmt: skip
        ax.set_ylim(0.0, 1.18 * max(v))
        ax.set_xticks(x, [f"#{k}" for k in x])
        ax.set_ylabel(label)
        ax.grid(False, axis="x")
        bar_axes.append(ax)
    bar_axes[0].set_title("cost of the quintic move\nfrom q_now")  # two lines: on the page
    bar_axes[1].set_xlabel("candidate")
    handles, _ = ax3.get_legend_handles_labels()
    fig.legend(handles=handles, loc="outside lower center", ncols=3)
    return fig


__all__ = ["Q_NOW", "Q_TARGET", "optimal_ik"]
