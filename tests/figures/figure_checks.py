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


def label_extents(fig: object) -> dict[str, object]:
    """The rendered bboxes (display units) of a figure's words: its suptitle and legends,
    each axes' title, axis labels (z too) and legend, keyed ``"<axes index>:<what>"``.
    Draws the figure first (the layout engine places them)."""
    fig.canvas.draw()  # type: ignore[attr-defined]
    renderer = fig.canvas.get_renderer()  # type: ignore[attr-defined]
    out: dict[str, object] = {}

    def put(key: str, artist: object) -> None:
        if (
            artist is not None
            and artist.get_visible()
            and (  # type: ignore[attr-defined]
                not hasattr(artist, "get_text") or artist.get_text()  # type: ignore[attr-defined]
            )
        ):
            out[key] = artist.get_window_extent(renderer)  # type: ignore[attr-defined]

    put("suptitle", getattr(fig, "_suptitle", None))
    for i, legend in enumerate(fig.legends):  # type: ignore[attr-defined]
        put(f"legend{i}", legend)
    for i, ax in enumerate(fig.axes):  # type: ignore[attr-defined]
        put(f"{i}:title", ax.title)
        put(f"{i}:xlabel", ax.xaxis.label)
        put(f"{i}:ylabel", ax.yaxis.label)
        if hasattr(ax, "zaxis"):
            put(f"{i}:zlabel", ax.zaxis.label)
        put(f"{i}:legend", ax.get_legend())
    return out


def assert_labels_clear(fig: object) -> None:
    """Every word of :func:`label_extents` lies inside the figure and overlaps no other."""
    boxes = label_extents(fig)
    page = fig.bbox.padded(0.5)  # type: ignore[attr-defined]
    for key, b in boxes.items():
        corners = ((b.x0, b.y0), (b.x1, b.y1))  # type: ignore[attr-defined]
        assert all(page.contains(x, y) for x, y in corners), f"{key} off the page"
    keys = list(boxes)
    for i, a in enumerate(keys):
        for b in keys[i + 1 :]:
            assert not boxes[a].overlaps(boxes[b]), f"{a} overlaps {b}"  # type: ignore[attr-defined]
