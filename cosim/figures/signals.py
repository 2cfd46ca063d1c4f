"""Figures of recorded signals: one axes per block, every channel a line (used by ``cosim run``).

Layout
------
* One axes per block, stacked, sharing the time axis (labelled ``t [s]`` on the bottom
  axes). The blocks appear in data order (or in the order ``names`` selects them).
* Every recorded port of the block is drawn on its axes, one line per channel, labelled
  ``port[i]`` in the legend (right of the axes). Channel ``i`` has colour ``C{i}`` and
  each port of the block its own line style, so joint 2 has the same colour on every port.
* The y label is the block name followed by the distinct units of its ports
  (``servo [N m, rad/s]``); ports without a unit add none.
* The title is the run's name: ``metadata["name"]``, else ``metadata["diagram"]`` (the
  diagram's name, as the master records it), else the stem of ``metadata["file"]`` (or
  ``metadata["diagram_file"]``), else ``"cosim results"``. An incomplete run gets a red
  ``INCOMPLETE: <error>`` line under the title.

:func:`save_signal_figures` writes one PNG per page of at most ``per_figure`` (6) blocks:
``signals.png`` when one page suffices, else ``signals_1.png``, ``signals_2.png``, ...

matplotlib is imported inside the functions; figures are plain
:class:`matplotlib.figure.Figure` objects on an Agg canvas (no pyplot state).
"""

from __future__ import annotations

import os
import textwrap
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from cosim.core.results import Results
from cosim.errors import InputError

if TYPE_CHECKING:
    from matplotlib.figure import Figure

#: The most blocks :func:`save_signal_figures` puts on one figure.
BLOCKS_PER_FIGURE = 6

_LINESTYLES = ("-", "--", ":", "-.")
_AXES_HEIGHT = 2.2  # inches per block
_WIDTH = 10.0  # inches
_LEGEND_ROWS = 7  # legend entries per column that fit beside one axes

# One axes: (block, [(port, signal name, [channels])]).
_Group = tuple[str, list[tuple[str, str, list[int]]]]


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
        (``"arm"``: all its recorded ports), a signal (``"arm.q"``: all its channels) or
        one channel (``"arm.q[2]"``).
    title
        Overrides the title taken from the metadata (see the module docstring).

    Returns
    -------
    matplotlib.figure.Figure
        ``len(blocks)`` axes (one, holding a note, when nothing is selected).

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

    Pages hold at most ``per_figure`` blocks each; see the module docstring for the file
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
        fig.savefig(path, dpi=dpi)
        paths.append(path)
    return paths


# --------------------------------------------------------------------------- helpers


def _select(results: Results, names: Sequence[str] | str | None) -> list[_Group]:
    """Resolve ``names`` into axes groups, blocks and ports in first-seen order."""
    if not isinstance(results, Results):
        raise InputError(f"results: expected a Results, got {type(results).__name__}")
    if names is None:
        wanted: list[tuple[str, list[int] | None]] = [(s, None) for s in results.names]
    else:
        if isinstance(names, str):
            names = [names]
        blocks = {s.split(".", 1)[0]: None for s in results.names}
        wanted = []
        for entry in names:
            if not isinstance(entry, str):
                raise InputError(f"names: expected str entries, got {type(entry).__name__}")
            if entry in blocks:
                wanted += [(s, None) for s in results.names if s.split(".", 1)[0] == entry]
            elif entry in results.signals:
                wanted.append((entry, None))
            else:
                results[entry]  # raises UnknownSignalError unless it is "block.port[i]"
                base, _, idx = entry.rpartition("[")
                wanted.append((base, [int(idx[:-1])]))
    groups: dict[str, dict[str, list[int]]] = {}
    for name, channels in wanted:
        block, port = name.split(".", 1)
        ports = groups.setdefault(block, {})
        have = ports.setdefault(port, [])
        for i in range(results.width(name)) if channels is None else channels:
            if i not in have:
                have.append(i)
    return [
        (block, [(port, f"{block}.{port}", chans) for port, chans in ports.items()])
        for block, ports in groups.items()
    ]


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


def _ylabel(results: Results, block: str, ports: list[tuple[str, str, list[int]]]) -> str:
    units: list[str] = []
    for _, name, _ in ports:
        unit = results.units.get(name, "")
        if unit and unit not in units:
            units.append(unit)
    return f"{block} [{', '.join(units)}]" if units else block


def _draw(results: Results, groups: list[_Group], title: str) -> Figure:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    n = max(len(groups), 1)
    fig = Figure(figsize=(_WIDTH, 1.4 + _AXES_HEIGHT * n))
    FigureCanvasAgg(fig)
    axes = fig.subplots(n, 1, sharex=True, squeeze=False)[:, 0]
    t = results.time
    for ax, (block, ports) in zip(axes, groups, strict=False):
        count = 0
        for j, (port, name, channels) in enumerate(ports):
            values = results[name]
            for i in channels:
                ax.plot(
                    t,
                    values[:, i],
                    color=f"C{i % 10}",
                    linestyle=_LINESTYLES[j % len(_LINESTYLES)],
                    linewidth=1.2,
                    label=f"{port}[{i}]",
                )
                count += 1
        ax.set_ylabel(_ylabel(results, block, ports))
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
