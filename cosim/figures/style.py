"""One style for every cosim figure: colours, sizes, the rc settings and :func:`save`.

* Joint ``j`` (0-based) is drawn in :data:`JOINT_COLORS` ``[j]`` in every figure (the
  first six colours of matplotlib's ``tab10``, so ``C0 .. C5`` are the joints too) and
  is named ``joint j+1`` in legends (:func:`joint_label`).
* Frame axes are x red, y green, z blue (:data:`AXIS_COLORS`), as in every robotics tool.
* Sizes are for a thesis page: :data:`TEXT_WIDTH` (6.3 in, an A4 page with 2.5 cm
  margins) wide, 9 pt text, 8 pt legends and ticks; a figure saved at 100-300 dpi stays
  legible when printed at its own size.
* :func:`figure` makes a :class:`matplotlib.figure.Figure` on an Agg canvas (no pyplot,
  no global state); :func:`styled` runs a figure function inside
  ``matplotlib.rc_context(RC)`` so that every artist it creates takes the style, and the
  caller's rcParams are untouched afterwards.

matplotlib is imported inside the functions (``import cosim`` never loads it).
"""

from __future__ import annotations

import functools
import os
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any, ParamSpec, TypeVar

from cosim.errors import InputError, writing

if TYPE_CHECKING:
    from matplotlib.figure import Figure

#: Joint colours (index = 0-based joint): matplotlib's tab10, first six.
JOINT_COLORS: tuple[str, ...] = (
    "#1f77b4",  # joint 1, blue
    "#ff7f0e",  # joint 2, orange
    "#2ca02c",  # joint 3, green
    "#d62728",  # joint 4, red
    "#9467bd",  # joint 5, purple
    "#8c564b",  # joint 6, brown
    "#e377c2",  # 7th and later joints (arms beyond six)
    "#7f7f7f",
    "#bcbd22",
    "#17becf",
)
#: Colours of other series (poses, IK candidates, damping values): ``Dark2``, distinct
#: from the joint colours' order so that a pose is never mistaken for a joint.
SERIES_COLORS: tuple[str, ...] = (
    "#1b9e77",
    "#d95f02",
    "#7570b3",
    "#e7298a",
    "#e6ab02",
    "#a6761d",
    "#666666",
    "#66a61e",
)
#: Frame axes x, y, z.
AXIS_COLORS: tuple[str, str, str] = ("#d62728", "#2ca02c", "#1f77b4")
#: A reference (target, planned) signal: black, dashed.
REFERENCE_COLOR = "#000000"
REFERENCE_STYLE = "--"

#: Page text width [in] and the usual heights [in].
TEXT_WIDTH = 6.3
HEIGHT = 3.6
TALL = 6.0

#: Formats :func:`save` writes.
FORMATS: tuple[str, ...] = ("png", "pdf", "svg")
#: Default raster resolution of :func:`save` [dpi].
DPI = 150
#: zlib level of the PNGs :func:`save` writes: the same pixels as matplotlib's default 6
#: in two thirds of the time (30 against 45 ms a page), the file 6 % larger
PNG_COMPRESSION = 3

#: The rc settings every figure is drawn under.
RC: dict[str, Any] = {
    "font.size": 9.0,
    "axes.titlesize": 9.5,
    "axes.labelsize": 9.0,
    "figure.titlesize": 10.5,
    "figure.titleweight": "bold",
    "legend.fontsize": 7.5,
    "legend.framealpha": 0.85,
    "xtick.labelsize": 8.0,
    "ytick.labelsize": 8.0,
    "lines.linewidth": 1.3,
    "lines.markersize": 4.0,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "grid.linewidth": 0.6,
    "axes.axisbelow": True,
    "axes.formatter.use_mathtext": True,
    "mathtext.default": "regular",
    "savefig.pad_inches": 0.03,
    "svg.fonttype": "none",
    "pdf.fonttype": 42,
}

P = ParamSpec("P")
R = TypeVar("R")


def check_int(name: str, value: object, minimum: int = 1) -> None:
    """Refuse anything but an integer >= ``minimum`` (a bool, a float, a smaller number).

    Raises
    ------
    InputError
        ``<name>: expected an integer >= <minimum>, got <value>``.
    """
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise InputError(f"{name}: expected an integer >= {minimum}, got {value!r}")


_SUPERSCRIPTS = str.maketrans("0123456789-", "⁰¹²³⁴⁵⁶⁷⁸⁹⁻")


def unit_text(unit: str) -> str:
    """A unit as a page prints it: ``"rad s^2"`` -> ``"rad·s²"``, ``"N^2 m^2 s"`` ->
    ``"N²·m²·s"``, ``"m s^-1"`` -> ``"m·s⁻¹"`` (products with a middle dot, powers as
    superscripts); ``"%"`` and ``"rad/s"`` stay as they are."""
    words = []
    for word in unit.split():
        base, _, power = word.partition("^")
        words.append(base + power.translate(_SUPERSCRIPTS))
    return "·".join(words)


def joint_color(j: int) -> str:
    """The colour of 0-based joint ``j`` (cycles after ten)."""
    return JOINT_COLORS[j % len(JOINT_COLORS)]


def joint_label(j: int) -> str:
    """``"joint 1"`` for 0-based ``j = 0``."""
    return f"joint {j + 1}"


def series_color(i: int) -> str:
    """The colour of the ``i``-th series that is not a joint (cycles after eight)."""
    return SERIES_COLORS[i % len(SERIES_COLORS)]


def rc() -> dict[str, Any]:
    """:data:`RC` with the joint colours as the property cycle (``C0 .. C5`` = joints)."""
    from cycler import cycler

    return {**RC, "axes.prop_cycle": cycler(color=list(JOINT_COLORS))}


def styled(fn: Callable[P, R]) -> Callable[P, R]:
    """Decorator: run a figure function inside ``rc_context(rc())``."""

    @functools.wraps(fn)
    def wrapper(*args: P.args, **kwargs: P.kwargs) -> R:
        import matplotlib as mpl

        with mpl.rc_context(rc()):
            return fn(*args, **kwargs)

    return wrapper


def figure(
    width: float = TEXT_WIDTH, height: float = HEIGHT, *, layout: str | None = "constrained"
) -> Figure:
    """A Figure of ``width`` x ``height`` inches on an Agg canvas (no pyplot state).

    Call it inside a :func:`styled` function so the figure takes the style.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), layout=layout)
    FigureCanvasAgg(fig)
    return fig


def save(
    fig: Figure,
    path: str | os.PathLike[str],
    format: str | None = None,
    *,
    dpi: int = DPI,
) -> Path:
    """Write ``fig`` to ``path`` under the style's save settings; returns the path written.

    Parameters
    ----------
    fig
        The figure.
    path
        The file; when ``format`` is given and ``path`` has no suffix, ``.<format>`` is
        appended.
    format
        ``"png"``, ``"pdf"`` or ``"svg"``; default: from the suffix of ``path``.
    dpi
        Raster resolution (png; the images inside pdf/svg).

    Raises
    ------
    InputError
        An unknown format, a suffix that names none, or a format that contradicts the
        suffix.
    OutputError
        The file could not be written (a full disk, ...), naming it.
    """
    p = Path(path)
    suffix = p.suffix.lower().lstrip(".")
    fmt = format.lower() if format is not None else suffix
    if fmt not in FORMATS:
        what = f"format {format!r}" if format is not None else f"'{p}': the suffix"
        raise InputError(f"{what}: expected one of {', '.join(FORMATS)}")
    if not suffix:
        p = p.with_suffix(f".{fmt}")
    elif suffix != fmt:
        raise InputError(f"'{p}': the suffix .{suffix} contradicts format {fmt!r}")
    check_int("dpi", dpi)
    import matplotlib as mpl

    plain_tick_labels(fig)
    engine = fig.get_layout_engine()
    with mpl.rc_context(rc()), writing(p):  # a full disk names the file
        if engine is None:  # placed by hand: cropped to what it draws
            fig.savefig(p, format=fmt, dpi=dpi, bbox_inches="tight")
        elif fmt != "png":  # a vector format: its own text metrics place the axes
            fig.savefig(p, format=fmt, dpi=dpi, bbox_inches=None)
        else:
            _save_png_laid_out(fig, p, dpi)
    return p


def _save_png_laid_out(fig: Figure, path: Path, dpi: int) -> None:
    """Write a figure that has a layout engine (constrained) as PNG in one draw.

    ``savefig`` runs the engine inside a whole draw with the output switched off, then
    draws again to write. The engine alone, on the figure's Agg canvas at the file's dpi,
    places every axes as that first draw does (the same pixels), then one draw writes the
    file; the figure's dpi and engine are as they were afterwards."""
    engine, figure_dpi = fig.get_layout_engine(), fig.get_dpi()
    try:
        fig.set_dpi(dpi)
        engine.execute(fig)
        fig.set_layout_engine(None)
        fig.savefig(path, format="png", dpi=dpi, bbox_inches=None,
                    pil_kwargs={"compress_level": PNG_COMPRESSION})  # fmt: skip
    finally:
        fig.set_layout_engine(engine)
        fig.set_dpi(figure_dpi)


def plain_tick_labels(fig: Figure) -> None:
    """Draw the figure's numeric tick labels as plain text, not mathtext.

    With ``axes.formatter.use_mathtext`` (:data:`RC`) matplotlib wraps every tick label
    in ``$\\mathdefault{...}$`` and parses it with its mathtext parser, a fifth of the
    time a figure takes to draw; the glyphs are the same font either way. Only the
    axis's multiplier (``×10⁻³``, its offset text) needs mathtext, and keeps it. Applies
    to the default :class:`~matplotlib.ticker.ScalarFormatter` of every axis, its
    settings kept (a formatter of another class is left alone).
    """
    from matplotlib.ticker import ScalarFormatter

    for ax in fig.axes:
        for axis in (ax.xaxis, ax.yaxis, getattr(ax, "zaxis", None)):
            formatter = None if axis is None else axis.get_major_formatter()
            if type(formatter) is ScalarFormatter and formatter.get_useMathText():
                # the same object, every setting kept: only its tick labels change
                formatter.__class__ = _plain_tick_formatter()


@functools.cache
def _plain_tick_formatter() -> type:
    from matplotlib.ticker import ScalarFormatter

    class PlainTickFormatter(ScalarFormatter):
        """A mathtext ScalarFormatter whose tick labels are plain text."""

        def __call__(self, x: float, pos: int | None = None) -> str:
            text = super().__call__(x, pos)
            if text.startswith("$\\mathdefault{") and text.endswith("}$"):
                return text[len("$\\mathdefault{") : -2]
            return text

    return PlainTickFormatter


def warm_matplotlib() -> None:
    """Import what every tracking figure uses and load the style's font (a drawing
    process does it before it is asked for a figure)."""
    import matplotlib as mpl
    import matplotlib.backends.backend_agg
    import matplotlib.figure
    import matplotlib.ticker
    import mpl_toolkits.mplot3d  # noqa: F401
    from matplotlib.font_manager import FontProperties, findfont, get_font

    with mpl.rc_context(rc()):
        get_font(findfont(FontProperties()))
