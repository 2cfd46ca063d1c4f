"""The figure style: one colour per joint everywhere, rc settings applied inside a figure
function and nowhere else, and ``save`` writing what the format says."""

from __future__ import annotations

from pathlib import Path

import matplotlib as mpl
import numpy as np
import pytest

from cosim.core.results import Results
from cosim.errors import InputError
from cosim.figures import style
from cosim.figures.signals import plot_signals
from cosim.figures.trajectories import joint_trajectories

MAGIC = {"png": b"\x89PNG\r\n\x1a\n", "pdf": b"%PDF-", "svg": b"<?xml"}


@style.styled
def small():  # type: ignore[no-untyped-def]
    fig = style.figure(2.0, 1.5)
    ax = fig.add_subplot()
    ax.plot([0, 1], [0, 1], label="joint 6")
    ax.legend()
    return fig


def test_a_joint_has_the_same_colour_in_every_figure() -> None:
    t = np.linspace(0.0, 1.0, 11)
    results = Results(t, np.sin(np.outer(t, np.arange(1, 7))), {"arm.q": (0, 6)})
    signal_lines = plot_signals(results).axes[0].get_lines()
    trajectory_lines = joint_trajectories(samples=11).axes[0].get_lines()
    for j in range(6):
        assert (
            signal_lines[j].get_color() == trajectory_lines[j].get_color() == style.joint_color(j)
        )
        assert trajectory_lines[j].get_label() == style.joint_label(j) == f"joint {j + 1}"
    assert len(set(style.JOINT_COLORS[:6])) == 6


def test_styled_applies_the_rc_inside_and_leaves_the_callers_rc_alone() -> None:
    seen = {}

    @style.styled
    def draw() -> None:
        seen["font"] = mpl.rcParams["font.size"]
        seen["cycle"] = mpl.rcParams["axes.prop_cycle"].by_key()["color"][:6]

    with mpl.rc_context({"font.size": 17.0}):
        draw()
        assert mpl.rcParams["font.size"] == 17.0
    assert seen == {"font": style.RC["font.size"], "cycle": list(style.JOINT_COLORS[:6])}


def test_figure_text_uses_the_thesis_sizes() -> None:
    fig = joint_trajectories(samples=11)
    ax = fig.axes[0]
    assert ax.yaxis.label.get_fontsize() == style.RC["axes.labelsize"]
    assert fig.get_figwidth() == style.TEXT_WIDTH
    assert fig.get_layout_engine().__class__.__name__ == "ConstrainedLayoutEngine"


@pytest.mark.parametrize("fmt", style.FORMATS)
def test_save_writes_the_format(tmp_path: Path, fmt: str) -> None:
    fig = small()
    by_suffix = style.save(fig, tmp_path / f"a.{fmt}")
    by_name = style.save(fig, tmp_path / "b", fmt)
    assert by_name == tmp_path / f"b.{fmt}"
    for path in (by_suffix, by_name):
        assert path.read_bytes().startswith(MAGIC[fmt])
    if fmt == "svg":  # text stays text (svg.fonttype none): the legend is searchable
        assert "joint 6" in by_suffix.read_text()


def test_save_rejects_unknown_and_contradicting_formats(tmp_path: Path) -> None:
    fig = small()
    with pytest.raises(InputError, match=r"^format 'jpg': expected one of png, pdf, svg$"):
        style.save(fig, tmp_path / "a", "jpg")
    with pytest.raises(InputError, match=r"'.*a\.txt': the suffix: expected one of png, pdf, svg$"):
        style.save(fig, tmp_path / "a.txt")
    with pytest.raises(InputError, match=r"the suffix \.png contradicts format 'pdf'$"):
        style.save(fig, tmp_path / "a.png", "pdf")
    with pytest.raises(InputError, match=r"^dpi: expected an integer >= 1, got 0$"):
        style.save(fig, tmp_path / "a.png", dpi=0)


def test_units_print_with_middle_dots_and_superscripts() -> None:
    from cosim.figures.style import unit_text

    assert unit_text("rad s^2") == "rad·s²"
    assert unit_text("N^2 m^2 s") == "N²·m²·s"
    assert unit_text("m s^-1") == "m·s⁻¹"
    assert unit_text("%") == "%"
    assert unit_text("rad/s") == "rad/s"
