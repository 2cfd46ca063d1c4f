"""Checks shared by the figure tests: structure and data of the artists, never pixels.

(Imported by the test modules as ``figure_checks``: pytest puts this folder on sys.path.)
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray


def step_heights(patch: object) -> NDArray[np.float64]:
    """Bar heights of a ``histtype="step"`` outline: its vertices are (e0, 0), (e0, h0),
    (e1, h0), (e1, h1), ..., (en, h_{n-1}), (en, 0)."""
    xy = patch.get_xy()  # type: ignore[attr-defined]
    return np.asarray(xy[1:-1:2, 1], dtype=np.float64)


def legend_texts(legend: object) -> list[str]:
    return [t.get_text() for t in legend.get_texts()]  # type: ignore[attr-defined]


def assert_equal_3d(ax: object) -> None:
    """The 3D axes has the same range on x, y, z and a cubic box."""
    spans = [np.ptp(lim) for lim in (ax.get_xlim(), ax.get_ylim(), ax.get_zlim())]  # type: ignore[attr-defined]
    np.testing.assert_allclose(spans, spans[0], rtol=1e-12)
    box = ax.get_box_aspect()  # type: ignore[attr-defined]
    np.testing.assert_allclose(box, box[0], rtol=1e-12)
    assert (ax.get_xlabel(), ax.get_ylabel(), ax.get_zlabel()) == ("x [m]", "y [m]", "z [m]")  # type: ignore[attr-defined]
    # upright, read bottom to top from every view ("z [m]", never "[m] z")
    assert ax.zaxis.get_rotate_label("z [m]") is False  # type: ignore[attr-defined]
    assert ax.zaxis.label.get_rotation() == 90.0  # type: ignore[attr-defined]


def line_xyz(line: object) -> NDArray[np.float64]:
    """(k, 3) vertices of a 3D line."""
    x, y, z = line.get_data_3d()  # type: ignore[attr-defined]
    return np.column_stack([x, y, z])
