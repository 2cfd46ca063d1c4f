"""Figures of a servo design (``cosim tune``): the step response with its metrics marked,
and the Bode plot of the loop with its margins marked.

Both take a :class:`~cosim.servo.analysis.ServoDesign` and draw its continuous loop and,
when it has one, its sampled loop (the discrete PID and the zero-order-hold plant at the
design's dt), each in its own colour (continuous ``C0``, sampled ``C1``).

Step response (:func:`plot_step`): the closed loop's response ``y`` to a unit step of the
reference against ``t [s]``; for each loop the 10 % and 90 % crossings (rise time), the
settling time (a vertical line) and the peak (a marker) are marked, the ±2 % settling
band around the steady state is shaded, and a box per loop states the values
(:func:`metrics_text`: ``rise 18.8 ms``, ``settling 0.174 s``, ``peak 1.186 at 51.2 ms``,
``overshoot 18.6 %``). The time axis ends at twice the later settling time. Every artist
carries a ``gid`` (``"step:sampled"``, ``"rise:continuous"``, ``"settling:sampled"``,
``"peak:continuous"``, ``"metrics:continuous"``, ``"band"``) so that tests and users can
find them.

Bode plot (:func:`plot_bode`): ``|L| [dB]`` and ``arg L [deg]`` against ``ω [rad/s]``
(log), the sampled loop up to its Nyquist frequency π/dt (a dotted vertical line). The
gain crossover (a vertical line on both axes) and the phase margin (a vertical segment
from −180° to the phase at crossover) are marked per loop, and the gain margins (a
segment from ``|L|`` to 0 dB at each phase crossover: the increase margin, and the
decrease margin of a conditionally stable loop). Their values (``PM 60.0° at 62.8
rad/s``, ``GM +29.1 dB at 570 rad/s`` / ``GM -32.4 dB at 5.14 rad/s``) are listed right of
each axes, clear of the curves, with a note of what a negative gain margin means
(:data:`NEGATIVE_GM`) when there is one. The phase is unwrapped and shifted by
whole turns so that it reads ``−180° + PM`` at crossover.

matplotlib is imported inside the functions; figures are plain
:class:`matplotlib.figure.Figure` objects on an Agg canvas (no pyplot state).
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from cosim.errors import InputError
from cosim.figures import style

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from cosim.servo.analysis import LoopReport, ServoDesign

__all__ = ["format_duration", "metrics_text", "plot_bode", "plot_step", "save_design_figures"]

_COLOURS = {"continuous": "C0", "sampled": "C1"}


def format_duration(t: float) -> str:
    """``0.0188`` -> ``"18.8 ms"``, ``1.5`` -> ``"1.5 s"`` (3 significant digits)."""
    if not math.isfinite(t):
        return "-"
    if abs(t) < 1.0 and t != 0.0:
        return f"{t * 1e3:.3g} ms"
    return f"{t:.3g} s"


def _check(design: object) -> ServoDesign:
    from cosim.servo.analysis import ServoDesign

    if not isinstance(design, ServoDesign):
        raise InputError(f"design: expected a ServoDesign, got {type(design).__name__}")
    return design


def _loops(d: ServoDesign) -> list[LoopReport]:
    return [d.continuous] + ([d.sampled] if d.sampled is not None else [])


def _label(lp: LoopReport) -> str:
    return "continuous" if not lp.dt else f"sampled (dt = {format_duration(lp.dt)})"


def _title(d: ServoDesign, what: str, title: str | None) -> str:
    if title is not None:
        return title
    g = d.gains
    return f"{what}: {g.form.upper()} kp = {g.kp:.4g}, ki = {g.ki:.4g}, kd = {g.kd:.4g}"


def metrics_text(lp: LoopReport) -> str:
    """The metrics box of one loop, one metric per line (what :func:`plot_step` prints)."""
    m = lp.step
    if not lp.stable:
        return f"{_label(lp)}: UNSTABLE"
    return "\n".join(
        [
            f"{_label(lp)}:",
            f"rise {format_duration(m.rise_time)}",
            f"settling {format_duration(m.settling_time)}",
            f"peak {m.peak:.4g} at {format_duration(m.peak_time)}",
            f"overshoot {m.overshoot:.3g} %",
        ]
    )


def plot_step(design: ServoDesign, *, title: str | None = None) -> Figure:
    """The closed-loop step responses with rise, settling band and peak marked.

    Returns
    -------
    matplotlib.figure.Figure
        One axes (``t [s]``, ``y [<output unit>]``).
    """
    d = _check(design)
    fig = style.figure(9.0, 5.0, layout=None)
    ax = fig.subplots()
    unit = d.units[1] if d.units else ""
    band_drawn = False
    t_show = 0.0
    for k, lp in enumerate(_loops(d)):
        kind = lp.kind
        colour = _COLOURS[kind]
        line_style = (
            {"linestyle": "-", "linewidth": 1.6}
            if not lp.dt
            else {
                "linestyle": "--",
                "linewidth": 1.2,
                "marker": "." if lp.t.size <= 300 else None,
                "markersize": 3,
            }
        )
        (line,) = ax.plot(lp.t, lp.y, color=colour, label=_label(lp), **line_style)
        line.set_gid(f"step:{kind}")
        ax.text(
            0.99,
            0.60 - 0.27 * k,
            metrics_text(lp),
            transform=ax.transAxes,
            ha="right",
            va="top",
            multialignment="left",
            fontsize=8,
            color=colour if lp.stable else "red",
            bbox={"facecolor": "white", "edgecolor": colour, "alpha": 0.85},
            gid=f"metrics:{kind}",
        )
        m = lp.step
        if not lp.stable:
            t_show = max(t_show, float(lp.t[-1]))
            continue
        y0, yf = m.y0, m.steady_state
        if not band_drawn:
            lo, hi = sorted((yf - m.band * (yf - y0), yf + m.band * (yf - y0)))
            ax.axhspan(
                lo, hi, color="0.85", zorder=0, label=f"±{100 * m.band:g} % band", gid="band"
            )
            band_drawn = True
        # rise: the 10 % and 90 % crossings, joined at their levels
        y10, y90 = y0 + 0.1 * (yf - y0), y0 + 0.9 * (yf - y0)
        if math.isfinite(m.rise_time):
            (rise,) = ax.plot(
                [m.rise_start, m.rise_end],
                [y10, y90],
                color=colour,
                marker="o",
                linestyle=":",
                markersize=4,
            )
            rise.set_gid(f"rise:{kind}")
        if math.isfinite(m.settling_time):
            ax.axvline(
                m.settling_time, color=colour, linestyle="-.", linewidth=0.9, gid=f"settling:{kind}"
            )
            t_show = max(t_show, 2.0 * m.settling_time)
        else:
            t_show = max(t_show, float(lp.t[-1]))
        (peak,) = ax.plot(
            [m.peak_time], [m.peak], color=colour, marker="v", markersize=7, linestyle="none"
        )
        peak.set_gid(f"peak:{kind}")
    if t_show > 0.0:
        ax.set_xlim(0.0, min(t_show, float(d.continuous.t[-1])))
    ax.set_xlabel("t [s]")
    ax.set_ylabel(f"y [{unit}]" if unit else "y")
    ax.set_title(_title(d, "step response", title))
    ax.grid(True, alpha=0.3)
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    return fig


def _phase_deg(resp: np.ndarray, w: np.ndarray, anchor: tuple[float, float] | None) -> np.ndarray:
    ph = np.degrees(np.unwrap(np.angle(resp)))
    if anchor is not None:  # shift by whole turns: -180 + PM at the crossover
        wc, pm = anchor
        at = float(np.interp(math.log(wc), np.log(w), ph))
        ph = ph + 360.0 * round(((-180.0 + pm) - at) / 360.0)
    else:  # otherwise: the low-frequency end in (-360, 0]
        ph = ph - 360.0 * math.ceil(ph[0] / 360.0)
    return ph


def plot_bode(design: ServoDesign, *, title: str | None = None) -> Figure:
    """Bode plot of the loop ``L = C·P`` (continuous and sampled) with its margins marked.

    Returns
    -------
    matplotlib.figure.Figure
        Two axes: ``|L| [dB]`` and ``arg L [deg]`` against ``ω [rad/s]``.
    """
    from cosim.servo.analysis import _Freq

    d = _check(design)
    fig = style.figure(9.0, 7.0)
    ax_m, ax_p = fig.subplots(2, 1, sharex=True)
    loops = _loops(d)
    # the margins' values, listed beside the axes (on the curves they would hide them)
    notes_m: list[tuple[str, str, str]] = []
    notes_p: list[tuple[str, str, str]] = []
    negative = False
    freqs = [_Freq(lp.factors) for lp in loops]
    lo = min(f.lo for f in freqs)
    hi = max(f.hi for f in freqs if not f.dt) if any(not f.dt for f in freqs) else freqs[0].hi
    wc_all = [lp.margins.crossover for lp in loops if math.isfinite(lp.margins.crossover)]
    if wc_all:  # four decades either side of the crossover, within the loop's own range
        lo = max(lo, min(wc_all) / 1e3)
        hi = min(hi, max(wc_all) * 1e3)
    for lp, fr in zip(loops, freqs, strict=True):
        kind, colour = lp.kind, _COLOURS[lp.kind]
        for notes in (notes_m, notes_p):
            notes.append((_label(lp) + ":", colour, f"heading:{kind}"))
        top = min(hi, fr.nyquist * (1.0 - 1e-3))  # the phase of a zero near z = -1 jumps
        w = np.logspace(math.log10(lo), math.log10(top), 1500)
        resp = fr(w)
        mg = lp.margins
        anchor = (mg.crossover, mg.phase_margin) if math.isfinite(mg.crossover) else None
        ph = _phase_deg(resp, w, anchor)
        line_style = "-" if not lp.dt else "--"
        (lm,) = ax_m.plot(
            w, 20 * np.log10(np.abs(resp)), color=colour, linestyle=line_style, label=_label(lp)
        )
        lm.set_gid(f"magnitude:{kind}")
        (lph,) = ax_p.plot(w, ph, color=colour, linestyle=line_style, label=_label(lp))
        lph.set_gid(f"phase:{kind}")
        if lp.dt:
            for ax in (ax_m, ax_p):
                ax.axvline(fr.nyquist, color=colour, linestyle=":", linewidth=0.9, gid="nyquist")
            ax_p.annotate(
                "Nyquist",
                (fr.nyquist, 0.98),
                xycoords=("data", "axes fraction"),
                rotation=90,
                fontsize=7,
                color=colour,
                ha="right",
                va="top",
            )
        if anchor is not None:
            wc, pm = anchor
            for ax in (ax_m, ax_p):
                ax.axvline(wc, color=colour, linestyle=":", linewidth=0.8, gid=f"crossover:{kind}")
            (seg,) = ax_p.plot([wc, wc], [-180.0, -180.0 + pm], color=colour, linewidth=2.5)
            seg.set_gid(f"pm:{kind}")
            notes_p.append((f"PM {pm:.1f}° at {wc:.3g} rad/s", colour, f"pm-text:{kind}"))
        for which, wp, gm in (
            ("increase", mg.gain_increase_frequency, mg.gain_increase_margin),
            ("decrease", mg.gain_decrease_frequency, mg.gain_decrease_margin),
        ):
            if not math.isfinite(wp):
                continue
            gm_db = 20.0 * math.log10(gm)
            (seg,) = ax_m.plot([wp, wp], [-gm_db, 0.0], color=colour, linewidth=2.5)
            seg.set_gid(f"gm-{which}:{kind}")
            notes_m.append((f"GM {gm_db:+.1f} dB at {wp:.3g} rad/s", colour,
                            f"gm-{which}-text:{kind}"))  # fmt: skip
            negative = negative or gm_db < 0.0
    ax_m.axhline(0.0, color="0.5", linewidth=0.8)
    ax_p.axhline(-180.0, color="0.5", linewidth=0.8)
    ax_m.set_xscale("log")
    ax_m.set_ylabel("|L| [dB]")
    ax_p.set_ylabel("arg L [deg]")
    ax_p.set_xlabel("ω [rad/s]")
    for ax in (ax_m, ax_p):
        ax.grid(True, which="both", alpha=0.3)
    ax_m.legend(loc="upper right", fontsize=8)
    ax_m.set_title(_title(d, "loop L = C·P", title))
    if negative:
        notes_m.append((NEGATIVE_GM, "0.2", "gm-negative-note"))
    for ax, notes in ((ax_m, notes_m), (ax_p, notes_p)):
        _side_notes(ax, notes)
    return fig


#: What a negative gain margin means, beside a Bode plot that has one.
NEGATIVE_GM = (
    "GM < 0 dB: a gain decrease margin.\n"
    "The phase crosses -180° below the\n"
    "crossover (conditionally stable):\n"
    "the loop turns unstable if its gain\n"
    "falls by that much. GM > 0 dB: if it\n"
    "rises by that much."
)


def _side_notes(ax: object, notes: list[tuple[str, str, str]]) -> None:
    """``(text, colour, gid)`` lines in a column right of the axes, clear of the curves
    (the layout engine makes room for them)."""
    y = 1.0
    for text, colour, gid in notes:
        heading = gid.startswith("heading:")
        ax.text(1.02, y, text, transform=ax.transAxes, ha="left", va="top",  # type: ignore[attr-defined]
                fontsize=8, color=colour, gid=gid,
                fontweight="bold" if heading else "normal")  # fmt: skip
        y -= 0.065 * (text.count("\n") + 1) + (0.0 if heading else 0.015)


def save_design_figures(
    design: ServoDesign, out_dir: str | os.PathLike[str], stem: str, dpi: int = 120
) -> list[Path]:
    """Write ``<stem>_step.png`` and ``<stem>_bode.png`` into ``out_dir`` (created if
    missing); returns the paths."""
    style.check_int("dpi", dpi)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, fn in (("step", plot_step), ("bode", plot_bode)):
        path = out / f"{stem}_{name}.png"
        fn(design).savefig(path, dpi=dpi)
        paths.append(path)
    return paths
