"""The step response of a co-simulated loop, with its metrics marked (what ``cosim run``
draws for a servo step diagram).

The metrics are :func:`cosim.servo.analysis.response_metrics` of the recorded output
(rise 10-90 %, settling into the 2 % band, overshoot, peak), measured from the time the
reference steps; the figure writes them on the plot and marks them: the band, the rise
segment between the 10 % and 90 % crossings, the settling time, the peak.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from cosim.errors import InputError
from cosim.figures.style import figure, styled

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from cosim.core.results import Results
    from cosim.servo.analysis import StepMetrics

#: (reference, output) pairs ``cosim run`` looks for, in order
STEP_SIGNALS = (
    ("ref.y", "servo.theta"),
    ("ref.y", "joint.y"),
    ("ref.y", "plant.y"),
)


def find_step_signals(results: Results) -> tuple[str, str] | None:
    """The first (reference, output) pair of :data:`STEP_SIGNALS` the results hold."""
    for ref, out in STEP_SIGNALS:
        if ref in results.names and out in results.names:
            return ref, out
    return None


def _duration(t: float) -> str:
    if not math.isfinite(t):
        return "not reached"
    return f"{t * 1e3:.3g} ms" if t < 1.0 else f"{t:.3g} s"


def step_metrics_of(results: Results, reference: str, output: str) -> StepMetrics:
    """The metrics of channel 0 of ``output`` after the (last) step of ``reference``."""
    from cosim.servo.analysis import response_metrics

    t = np.asarray(results.time)
    r = np.asarray(results[reference])[:, 0]
    y = np.asarray(results[output])[:, 0]
    jumps = np.flatnonzero(np.diff(r) != 0.0)
    t_step = float(t[jumps[-1] + 1]) if jumps.size else float(t[0])
    return response_metrics(t, y, t_step=t_step, final=float(r[-1]) if jumps.size else None)


@styled
def step_response(
    results: Results, reference: str = "ref.y", output: str = "servo.theta"
) -> Figure:
    """Reference and output on one axes, the step metrics written on the plot and marked.

    Raises
    ------
    InputError
        A signal the results do not hold, or a response that does not move.
    """
    for name in (reference, output):
        if name not in results.names:
            raise InputError(f"no recorded signal '{name}'; recorded: {', '.join(results.names)}")
    m = step_metrics_of(results, reference, output)
    t = np.asarray(results.time)
    r = np.asarray(results[reference])[:, 0]
    y = np.asarray(results[output])[:, 0]
    unit = results.units.get(output, "") or results.units.get(reference, "")
    fig = figure(height=3.6, layout=None)
    ax = fig.subplots()
    ax.plot(t, r, color="0.35", linestyle="--", linewidth=1.2, label=f"reference ({reference})")
    ax.plot(t, y, color="C0", linewidth=1.5, label=f"output ({output})")
    y0, yf = m.y0, m.steady_state
    lo, hi = sorted((yf - m.band * (yf - y0), yf + m.band * (yf - y0)))
    ts = m.t_step
    ax.axhspan(lo, hi, color="0.88", zorder=0, label=f"±{100 * m.band:g} % band", gid="band")
    if math.isfinite(m.rise_time):
        y10, y90 = y0 + 0.1 * (yf - y0), y0 + 0.9 * (yf - y0)
        ax.plot([ts + m.rise_start, ts + m.rise_end], [y10, y90], color="C1", marker="o",
                linestyle=":", markersize=4, label="rise 10-90 %", gid="rise")  # fmt: skip
    if math.isfinite(m.settling_time):
        ax.axvline(ts + m.settling_time, color="C2", linestyle="-.", linewidth=1.0,
                   label="settling (2 %)", gid="settling")  # fmt: skip
    ax.plot([ts + m.peak_time], [m.peak], color="C3", marker="v", markersize=7,
            linestyle="none", label="peak", gid="peak")  # fmt: skip
    text = "\n".join(
        [
            f"rise {_duration(m.rise_time)}",
            f"settling {_duration(m.settling_time)}",
            f"overshoot {m.overshoot:.3g} %",
            f"peak {m.peak:.4g}{' ' + unit if unit else ''} at {_duration(m.peak_time)}",
        ]
    )
    ax.text(0.98, 0.05, text, transform=ax.transAxes, ha="right", va="bottom", fontsize=8,
            bbox={"facecolor": "white", "edgecolor": "0.6", "alpha": 0.9},
            gid="metrics")  # fmt: skip
    ax.set_xlabel("t [s]")
    ax.set_ylabel(f"{output} [{unit}]" if unit else output)
    name = results.metadata.get("diagram", "")
    ax.set_title(f"{name}: step response" if name else "step response")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="center right", fontsize=7)
    fig.tight_layout()
    return fig


@styled
def compare_responses(
    runs: dict[str, Results],
    output: str = "servo.theta",
    command: str | None = "pid.u",
    *,
    title: str = "",
    notes: dict[str, str] | None = None,
) -> Figure:
    """Several runs of one loop overlaid (e.g. anti-windup off / clamping / back-calculation):
    the output above, the command below, each run in its own colour.

    With a reference (``ref.y``) recorded, each run's legend entry gives its overshoot and
    its settling time into the 2 % band (:func:`step_metrics_of`), and a dash-dotted
    vertical line in the run's colour marks when it settles (``gid="settling"``).
    ``notes`` adds a run's parameters to its label, e.g. ``{"back-calculation":
    "kb = 42 1/s"}`` gives ``back-calculation (kb = 42 1/s): ...``.
    """
    from cosim.figures.style import series_color

    if not runs:
        raise InputError("compare_responses needs at least one run")
    notes = notes or {}
    rows = 2 if command is not None else 1
    fig = figure(height=2.2 * rows + 0.8, layout=None)
    axes = fig.subplots(rows, 1, sharex=True, squeeze=False)[:, 0]
    first = next(iter(runs.values()))
    ref = "ref.y" if "ref.y" in first.names else None
    if ref is not None:
        axes[0].plot(first.time, np.asarray(first[ref])[:, 0], color="0.35", linestyle="--",
                     linewidth=1.1, label=f"reference ({ref})")  # fmt: skip
    for i, (label, r) in enumerate(runs.items()):
        colour = series_color(i)
        y = np.asarray(r[output])[:, 0]
        name = f"{label} ({notes[label]})" if label in notes else label
        text = name
        if ref is not None:
            m = step_metrics_of(r, ref, output)
            text = f"{name}: overshoot {m.overshoot:.3g} %, settling {_duration(m.settling_time)}"
            if math.isfinite(m.settling_time):
                for ax in axes:
                    ax.axvline(m.t_step + m.settling_time, color=colour, linestyle="-.",
                               linewidth=0.9, label="_nolegend_", gid="settling")  # fmt: skip
        axes[0].plot(r.time, y, color=colour, linewidth=1.4, label=text)
        if command is not None:
            axes[1].plot(r.time, np.asarray(r[command])[:, 0], color=colour, linewidth=1.2,
                         label=name)  # fmt: skip
    unit = first.units.get(output, "")
    axes[0].set_ylabel(f"{output} [{unit}]" if unit else output)
    axes[0].legend(fontsize=7, loc="lower right")
    axes[0].grid(True, alpha=0.3)
    if command is not None:
        cu = first.units.get(command, "")
        axes[1].set_ylabel(f"{command} [{cu}]" if cu else command)
        axes[1].grid(True, alpha=0.3)
    axes[-1].set_xlabel("t [s]")
    axes[0].set_title(title or f"{first.metadata.get('diagram', '')}: {output}")
    fig.tight_layout()
    return fig
