"""Drawing an arm in a 3D axes from its joint frames (shared by the pose, IK and animation
figures).

Every point drawn comes from :meth:`cosim.Arm.frames` (the transforms of FK, never a
separate geometry): the links are straight lines through the origins of the base and of
every link frame, the joints dots at those origins.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from cosim.figures.style import AXIS_COLORS

if TYPE_CHECKING:
    from matplotlib.lines import Line2D
    from mpl_toolkits.mplot3d.axes3d import Axes3D

    from cosim.robot.arm import Arm

Array = NDArray[np.float64]

#: Legend texts of the frame axes, in the order of :data:`AXIS_COLORS`.
AXIS_NAMES = ("x axis", "y axis", "z axis")


def chain_points(arm: Arm, q: ArrayLike) -> Array:
    """``(n + 1, 3)`` origins of the base and of every link frame at ``q`` (n,) [m];
    ``(k, n + 1, 3)`` for configurations ``q`` (k, n)."""
    return arm.frames(np.asarray(q, dtype=np.float64))[..., :3, 3]


def draw_arm(
    ax: Axes3D,
    arm: Arm,
    q: ArrayLike,
    *,
    color: str,
    label: str | None = None,
    linewidth: float = 2.4,
    alpha: float = 1.0,
    linestyle: str = "-",
    marker: str = "o",
) -> Line2D:
    """Draw the arm at ``q`` as one polyline through the frame origins, joints as dots.

    Returns the line (its 3D data are :func:`chain_points`).
    """
    p = chain_points(arm, q)
    (line,) = ax.plot(p[:, 0], p[:, 1], p[:, 2], linestyle=linestyle, marker=marker,
                      color=color, linewidth=linewidth, markersize=3.5, alpha=alpha,
                      label=label if label is not None else "_nolegend_")  # fmt: skip
    return line


def draw_triad(ax: Axes3D, T: Array, length: float, *, linewidth: float = 1.2) -> list[Line2D]:
    """The x, y, z axes of the frame ``T`` (4, 4) as three red, green, blue segments."""
    lines = []
    o = T[:3, 3]
    for k in range(3):
        tip = o + length * T[:3, k]
        (ln,) = ax.plot([o[0], tip[0]], [o[1], tip[1]], [o[2], tip[2]], color=AXIS_COLORS[k],
                        linewidth=linewidth, label="_nolegend_")  # fmt: skip
        lines.append(ln)
    return lines


def axis_legend_handles() -> list[Any]:
    """Proxy lines for a legend that says which colour is which frame axis."""
    from matplotlib.lines import Line2D

    return [Line2D([], [], color=c, linewidth=1.5, label=name)
            for c, name in zip(AXIS_COLORS, AXIS_NAMES, strict=True)]  # fmt: skip


def set_equal_3d(ax: Axes3D, points: ArrayLike, margin: float = 0.05, *, ticks: int = 5) -> None:
    """Equal axis scaling: the same range on x, y and z (a cube around ``points`` (k, 3)
    plus ``margin`` [m]) and a cubic box, labels in metres, at most ``ticks`` ticks per
    axis."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    lo, hi = p.min(axis=0), p.max(axis=0)
    centre = 0.5 * (lo + hi)
    half = 0.5 * float(np.max(hi - lo)) + margin
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)
    # a little smaller than the axes' box, so that the axis labels stay on the page (a
    # layout engine places the 3D axes' box, not the labels drawn around its cube)
    ax.set_box_aspect((1.0, 1.0, 1.0), zoom=0.9)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    # upright and read bottom to top ("z [m]"): matplotlib would turn it with the view,
    # which reads "[m] z" from most angles
    ax.zaxis.set_rotate_label(False)
    ax.set_zlabel("z [m]", rotation=90)
    from matplotlib.ticker import MaxNLocator

    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.set_major_locator(MaxNLocator(nbins=ticks))
    ax.tick_params(labelsize=7, pad=0)
