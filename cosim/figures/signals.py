"""Figures of recorded signals: one axes per kind of signal, every channel a line (``cosim run``).

Layout
------
* One axes per kind of signal -- its unit: angles, speeds, torques, currents, ... (a
  signal without a unit: one axes per block) -- stacked, sharing the time axis (labelled
  ``t [s]`` on the bottom axes), in data order (or in the order ``names`` selects them).
* Every selected signal of that kind is drawn on its axes, one line per channel, named in
  the legend (right of the axes) by the signal, ``servo.theta``, with the channel when
  the port has several, ``arm.q[2]``. One-channel signals take a colour each; in ports of
  several channels channel ``i`` has the colour of joint ``i``
  (:func:`cosim.figures.style.joint_color`, the same in every cosim figure) and each
  port its own line style, so joint 2 has the same colour on every port.
* The y label is the kind and its unit (``torque [N m]``, :data:`KINDS`; the unit alone
  for a unit it does not know), or the block's name for signals without a unit.
* The title is the run's name: ``metadata["name"]``, else ``metadata["diagram"]`` (the
  diagram's name, as the master records it), else the stem of ``metadata["file"]`` (or
  ``metadata["diagram_file"]``), else ``"cosim results"``. An incomplete run gets a red
  ``INCOMPLETE: <error>`` line under the title.

:func:`save_signal_figures` writes one PNG per page of at most ``per_figure`` (6) axes:
``signals.png`` when one page suffices, else ``signals_1.png``, ``signals_2.png``, ...

matplotlib is imported inside the functions; figures are plain
:class:`matplotlib.figure.Figure` objects on an Agg canvas (no pyplot state).
"""

from __future__ import annotations

import os
import textwrap
from collections import Counter
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from cosim.core.results import Results
from cosim.errors import InputError, writing
from cosim.figures.style import joint_color

if TYPE_CHECKING:
    from matplotlib.figure import Figure

#: The most axes (kinds of signal) :func:`save_signal_figures` puts on one figure.
BLOCKS_PER_FIGURE = 6

_LINESTYLES = ("-", "--", ":", "-.")
_AXES_HEIGHT = 2.2  # inches per block
_WIDTH = 10.0  # inches
_LEGEND_ROWS = 7  # legend entries per column that fit beside one axes

# One axes: (block, [(port, [(channel, data column), ...]), ...], y label).
_Group = tuple[str, list[tuple[str, list[tuple[int, int]]]], str]


def plot_signals(
    results: Results, names: Sequence[str] | str | None = None, *, title: str | None = None
) -> Figure:
    """Draw recorded signals, one axes per block.

    Parameters
    ----------
    results
        The run's :class:`~cosim.core.results.Results`.
    names
        What to draw (default: every recorded signal). Each entry is a block name
        (``"arm"``: all its recorded ports), a signal (``"arm.q"``: all its channels), one
        channel (``"arm.q[2]"``) or a channel range (``"arm.q[0:3]"``). A channel chosen
        twice is drawn once. Legends use the port's channel numbers, also for a recorded
        selection such as ``arm.q[1:4]``.
    title
        Overrides the title taken from the metadata (see the module docstring).

    Returns
    -------
    matplotlib.figure.Figure
        One axes per kind of signal (one, holding a note, when nothing is selected).

    Raises
    ------
    cosim.core.results.UnknownSignalError
        An entry of ``names`` names no recorded block, signal or channel.
    """
    groups = _select(results, names)
    return _draw(results, groups, _title(results) if title is None else title)


def save_signal_figures(
    results: Results,
    out_dir: str | os.PathLike[str],
    names: Sequence[str] | str | None = None,
    dpi: int = 150,
    *,
    per_figure: int = BLOCKS_PER_FIGURE,
) -> list[Path]:
    """Write PNG figures of the recorded signals to ``out_dir`` (created if missing).

    Pages hold at most ``per_figure`` axes each; see the module docstring for the file
    names. ``names`` selects as in :func:`plot_signals`.

    Returns
    -------
    list[Path]
        The files written, in page order.
    """
    if isinstance(dpi, bool) or not isinstance(dpi, int) or dpi < 1:
        raise InputError(f"dpi: expected an integer >= 1, got {dpi!r}")
    if isinstance(per_figure, bool) or not isinstance(per_figure, int) or per_figure < 1:
        raise InputError(f"per_figure: expected an integer >= 1, got {per_figure!r}")
    groups = _select(results, names)
    pages = [groups[i : i + per_figure] for i in range(0, len(groups), per_figure)] or [[]]
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    base = _title(results)
    paths: list[Path] = []
    for k, page in enumerate(pages, start=1):
        single = len(pages) == 1
        fig = _draw(results, page, base if single else f"{base} ({k}/{len(pages)})")
        path = out / ("signals.png" if single else f"signals_{k}.png")
        with writing(path):  # a full disk names the file
            fig.savefig(path, dpi=dpi)
        paths.append(path)
    return paths


# --------------------------------------------------------------------------- helpers


def _select(results: Results, names: Sequence[str] | str | None) -> list[_Group]:
    """Resolve ``names`` into one group per block: its ports, their (channel, column)s."""
    if not isinstance(results, Results):
        raise InputError(f"results: expected a Results, got {type(results).__name__}")
    labels = results.columns()  # "block.port[channel]" of every data column
    if names is None:
        wanted = list(range(len(labels)))
    else:
        if isinstance(names, str):
            names = [names]
        blocks = {label.split(".", 1)[0] for label in labels}
        wanted = []
        for entry in names:
            if not isinstance(entry, str):
                raise InputError(f"names: expected str entries, got {type(entry).__name__}")
            if entry in blocks:
                wanted += [j for j, label in enumerate(labels) if label.split(".", 1)[0] == entry]
            else:
                wanted += results.column_range(entry)  # raises UnknownSignalError
    owner = {j: name for name in results.names for j in results.column_range(name)}
    # one axes per kind of signal (its unit: angle, speed, torque, current, ...); signals
    # without a unit, one axes per block
    groups: dict[str, dict[str, list[tuple[int, int]]]] = {}
    ylabels: dict[str, str] = {}
    seen: set[str] = set()
    for j in wanted:
        if labels[j] in seen:  # a channel recorded twice, or selected twice, is drawn once
            continue
        seen.add(labels[j])
        signal, _, channel = labels[j].rpartition("[")
        unit = results.units.get(owner[j], "")
        key = f"unit:{unit}" if unit else f"block:{signal.split('.', 1)[0]}"
        if key not in ylabels:
            kind = KINDS.get(unit, "")
            ylabels[key] = (
                (f"{kind} [{unit}]" if kind else f"[{unit}]") if unit else signal.split(".", 1)[0]
            )
        groups.setdefault(key, {}).setdefault(signal, []).append((int(channel[:-1]), j))
    return [(key, list(signals.items()), ylabels[key]) for key, signals in groups.items()]


#: The kind of signal a unit names, for the y labels (``angle [rad]``).
KINDS: dict[str, str] = {
    "rad": "angle",
    "deg": "angle",
    "rad/s": "speed",
    "rad/s^2": "acceleration",
    "m": "position",
    "m/s": "velocity",
    "m/s^2": "acceleration",
    "N m": "torque",
    "N": "force",
    "A": "current",
    "V": "voltage",
    "W": "power",
    "K": "temperature",
}


def _title(results: Results) -> str:
    meta = results.metadata
    for key in ("name", "diagram"):
        value = meta.get(key)
        if isinstance(value, str) and value.strip() and "\n" not in value:
            return value.strip()
    for key in ("file", "diagram_file"):
        value = meta.get(key)
        if isinstance(value, str) and value.strip():
            return Path(value).stem
    return "cosim results"


def _draw(results: Results, groups: list[_Group], title: str) -> Figure:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    n = max(len(groups), 1)
    fig = Figure(figsize=(_WIDTH, 1.4 + _AXES_HEIGHT * n))
    FigureCanvasAgg(fig)
    axes = fig.subplots(n, 1, sharex=True, squeeze=False)[:, 0]
    t = results.time
    data = results.data
    recorded = Counter(label.rpartition("[")[0] for label in results.columns())
    for ax, (_, signals, ylabel) in zip(axes, groups, strict=False):
        count = 0
        # one-channel signals: a colour each; ports of several channels: channel i in
        # joint i's colour, each port its own line style
        single = all(len(channels) == 1 for _, channels in signals)
        for p, (signal, channels) in enumerate(signals):
            wide = recorded[signal] > 1 or channels[0][0] > 0
            for channel, column in channels:
                ax.plot(
                    t,
                    data[:, column],
                    color=joint_color(p if single else channel),
                    linestyle="-" if single else _LINESTYLES[p % len(_LINESTYLES)],
                    linewidth=1.2,
                    label=f"{signal}[{channel}]" if wide else signal,
                )
                count += 1
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.4)
        ax.legend(
            loc="upper left",
            bbox_to_anchor=(1.01, 1.0),
            fontsize="small",
            ncols=max(1, -(-count // _LEGEND_ROWS)),
            frameon=False,
        )
    if not groups:
        axes[0].text(
            0.5, 0.5, "no recorded signals", ha="center", va="center", transform=axes[0].transAxes
        )
        axes[0].grid(True, alpha=0.4)
    if len(t) > 1:
        axes[-1].set_xlim(float(t[0]), float(t[-1]))
    axes[-1].set_xlabel("t [s]")
    fig.suptitle(title, fontsize="large", fontweight="bold")
    if not results.complete:
        # As the top axes' title, so tight_layout makes room for it under the figure title.
        text = textwrap.fill(f"INCOMPLETE: {results.error}", width=90)
        axes[0].set_title(text, color="red", fontsize="medium", loc="left")
    fig.tight_layout()
    return fig
