"""``style.save`` writes a laid-out figure in one draw with plain-text tick labels: the
file's pixels equal matplotlib's own two-pass ``savefig`` of the same figure with
``axes.formatter.use_mathtext`` off (the reference), the axis multiplier keeps its
mathtext, and the figure is left as it was."""

from __future__ import annotations

from pathlib import Path

import matplotlib as mpl
import numpy as np
from PIL import Image

from cosim.figures import style


@style.styled
def _two_panels(scale: float = 1.0):  # type: ignore[no-untyped-def]
    t = np.linspace(0.0, 2.0, 400)
    fig = style.figure(4.0, 3.0)
    top, bottom = fig.subplots(2, 1, sharex=True)
    top.plot(t, -1.57 + 0.3 * np.sin(3 * t), label="q")
    top.set_title("joint 1")
    top.set_ylabel("q [rad]")
    top.legend(loc="best")
    bottom.plot(t, scale * np.cos(t))
    bottom.set_xlabel("t [s]")
    fig.suptitle("made up: two panels")
    return fig


def _pixels(path: Path) -> np.ndarray:
    return np.asarray(Image.open(path).convert("RGBA"))


def test_one_draw_writes_the_pixels_of_matplotlibs_two_pass_savefig(tmp_path: Path) -> None:
    ours = style.save(_two_panels(), tmp_path / "ours.png", dpi=80)
    plain = {**style.rc(), "axes.formatter.use_mathtext": False}
    with mpl.rc_context(plain):  # the style, but plain tick labels
        ref = _two_panels.__wrapped__()
        ref.savefig(tmp_path / "ref.png", dpi=80)  # constrained layout: a draw, then another
    a, b = _pixels(ours), _pixels(tmp_path / "ref.png")
    assert a.shape == b.shape
    np.testing.assert_array_equal(a, b)


def test_tick_labels_are_plain_text_and_the_multiplier_keeps_its_mathtext(
    tmp_path: Path,
) -> None:
    fig = _two_panels(scale=3e-6)  # the bottom axes needs a multiplier, x 10^-6
    style.save(fig, tmp_path / "f.png", dpi=60)
    top, bottom = fig.axes
    labels = [t.get_text() for ax in (top, bottom) for t in ax.get_yticklabels()]
    assert labels
    assert all(text and "$" not in text for text in labels)
    assert "\N{MINUS SIGN}1.50" in labels  # matplotlib's minus sign, as before
    offset = bottom.yaxis.get_offset_text().get_text()
    assert offset.startswith("$\\times")
    assert "10^{\N{MINUS SIGN}6}" in offset


def test_the_figure_keeps_its_dpi_and_layout_engine(tmp_path: Path) -> None:
    fig = _two_panels()
    dpi, engine = fig.get_dpi(), fig.get_layout_engine()
    style.save(fig, tmp_path / "f.png", dpi=123)
    assert fig.get_dpi() == dpi
    assert fig.get_layout_engine() is engine
    with Image.open(tmp_path / "f.png") as im:
        assert im.size == (round(4.0 * 123), round(3.0 * 123))
    style.save(fig, tmp_path / "f.pdf")  # a vector format: matplotlib's own savefig
    assert (tmp_path / "f.pdf").read_bytes().startswith(b"%PDF-")
