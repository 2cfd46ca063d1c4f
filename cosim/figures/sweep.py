"""Sensitivity figures of a sweep: a metric against one parameter, a heat map over two,
a histogram of a Monte Carlo study.

* :func:`plot_metric_vs_parameter` — ``metric`` against the values of one key (a 1-D
  grid), the ok runs as a line with markers (``gid="metric"``), the best run marked
  (``gid="best"``), failed runs as crosses on the bottom axis (``gid="failed"``); a log
  axis when the values span more than two decades and are positive.
* :func:`plot_metric_heatmap` — ``metric`` over a 2-D grid (``pcolormesh``, one cell per
  grid point, ``gid="heatmap"``; failed runs are masked, shown as the axes' grey), a
  colour bar, the best cell marked (``gid="best"``).
* :func:`plot_metric_histogram` — the distribution of ``metric`` over random runs
  (``gid="histogram"``), its median and 5 % / 95 % quantiles as vertical lines
  (``gid="median"``, ``"q05"``, ``"q95"``), the failed count in the title.
* :func:`sweep_figure` picks one for a :class:`~cosim.sweep.driver.SweepResult`: one grid
  axis without random keys → metric vs parameter; two grid axes without random keys →
  heat map; otherwise (random keys, or more axes) → histogram. :func:`save_sweep_figure`
  writes it as ``sweep_<metric>.png``.

Functions return :class:`matplotlib.figure.Figure` objects (no pyplot state);
matplotlib is imported inside them.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from cosim.errors import InputError
from cosim.figures import style

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from cosim.sweep.driver import SweepResult

__all__ = [
    "gain_sweep",
    "plot_metric_heatmap",
    "plot_metric_histogram",
    "plot_metric_vs_parameter",
    "save_sweep_figure",
    "sweep_figure",
]


def _label(metric: str) -> str:
    from cosim.sweep.metrics import UNITS

    unit = UNITS.get(metric)
    return f"{metric} [{style.unit_text(unit)}]" if unit else metric


def _numbers(values: Sequence[Any], key: str) -> np.ndarray:
    try:
        return np.array([float(v) for v in values], dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(f"{key}: the values are not numbers (a figure needs numbers)") from None


def _log_axis(x: np.ndarray) -> bool:
    """Log scale for positive values spaced by a constant ratio (a logspace grid) or
    spanning more than two decades."""
    ok = np.unique(x[np.isfinite(x)])
    if ok.size < 2 or not bool(np.all(ok > 0)):
        return False
    if float(ok.max() / ok.min()) > 100.0:
        return True
    if ok.size < 3:
        return False
    ratios, steps = ok[1:] / ok[:-1], np.diff(ok)
    return bool(np.ptp(ratios) < 1e-6 * ratios.mean() and np.ptp(steps) > 1e-6 * steps.mean())


@style.styled
def plot_metric_vs_parameter(
    x: ArrayLike, metric_values: ArrayLike, *, key: str, metric: str, title: str | None = None
) -> Figure:
    """``metric`` against the values ``x`` of ``key`` (nan: a failed run)."""
    xs = np.asarray(x, dtype=np.float64)
    m = np.asarray(metric_values, dtype=np.float64)
    if xs.ndim != 1 or m.shape != xs.shape or xs.size == 0:
        raise InputError(f"x, metric: expected two (n,) arrays, got {xs.shape} and {m.shape}")
    fig = style.figure()
    ax = fig.add_subplot()
    ok = np.isfinite(m)
    order = np.argsort(xs[ok], kind="stable")
    ax.plot(xs[ok][order], m[ok][order], marker="o", color=style.series_color(0), gid="metric",
            label=metric)  # fmt: skip
    if ok.any():
        i = int(np.flatnonzero(ok)[np.argmin(m[ok])])
        ax.plot([xs[i]], [m[i]], marker="*", markersize=12, linestyle="none", color="#d62728",
                gid="best", label=f"least {metric}: {key} = {xs[i]:.4g}, "
                f"{metric} = {m[i]:.4g}")  # fmt: skip
    if (~ok).any():
        ax.plot(xs[~ok], np.zeros(int((~ok).sum())), marker="x", linestyle="none",
                color="#7f7f7f", gid="failed", transform=ax.get_xaxis_transform(),
                label=f"failed ({int((~ok).sum())})", clip_on=False)  # fmt: skip
    _scales(ax, xs, None)
    ax.set_xlabel(key)
    ax.set_ylabel(_label(metric))
    ax.set_title(title or f"{metric} against {key}")
    ax.legend(loc="best")
    return fig


@style.styled
def plot_metric_heatmap(
    x: ArrayLike,
    y: ArrayLike,
    grid: ArrayLike,
    *,
    key_x: str,
    key_y: str,
    metric: str,
    title: str | None = None,
) -> Figure:
    """``metric`` over the grid ``x`` (n,) by ``y`` (p,): ``grid`` is (p, n) (row: a y)."""
    xs = np.asarray(x, dtype=np.float64)
    ys = np.asarray(y, dtype=np.float64)
    g = np.asarray(grid, dtype=np.float64)
    if xs.ndim != 1 or ys.ndim != 1 or g.shape != (ys.size, xs.size):
        raise InputError(f"grid: expected shape ({ys.size}, {xs.size}), got {g.shape}")
    fig = style.figure()
    ax = fig.add_subplot()
    ax.set_facecolor("#d9d9d9")
    from matplotlib.colors import LogNorm

    fin = g[np.isfinite(g)]
    norm = None
    if fin.size and fin.min() > 0 and fin.max() / fin.min() > 100.0:
        norm = LogNorm(fin.min(), fin.max())  # a metric over decades: a log colour scale
    mesh = ax.pcolormesh(_edges(xs), _edges(ys), np.ma.masked_invalid(g), shading="flat",
                         cmap="viridis", norm=norm, gid="heatmap")  # fmt: skip
    fig.colorbar(mesh, ax=ax, label=_label(metric))
    if np.isfinite(g).any():
        r, c = np.unravel_index(int(np.nanargmin(g)), g.shape)
        label = f"least {metric}: {key_x} = {xs[c]:.4g}, {key_y} = {ys[r]:.4g}"
        ax.plot([xs[c]], [ys[r]], marker="*", markersize=12, color="#d62728", linestyle="none",
                gid="best", label=label)  # fmt: skip
        ax.legend(loc="upper right")
    _scales(ax, xs, ys)
    ax.set_xlabel(key_x)
    ax.set_ylabel(key_y)
    ax.grid(False)
    ax.set_title(title or f"{metric} over {key_x} and {key_y}")
    return fig


def _scales(ax: Any, x: np.ndarray, y: np.ndarray | None) -> None:
    """Log axes where :func:`_log_axis` says so, labelled with plain numbers."""
    from matplotlib.ticker import (
        FixedLocator,
        FuncFormatter,
        LogLocator,
        NullFormatter,
        ScalarFormatter,
    )

    for values, axis, set_scale in ((x, ax.xaxis, ax.set_xscale), (y, ax.yaxis, ax.set_yscale)):
        if values is None or not _log_axis(values):
            continue
        set_scale("log")
        ticks = _log_ticks(values)
        if ticks is not None:  # under two decades: 1-2-5 ticks and the grid's two ends
            axis.set_major_locator(FixedLocator(ticks))
            axis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
        else:
            axis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
            axis.set_major_formatter(ScalarFormatter())
        axis.set_minor_formatter(NullFormatter())


def _log_ticks(values: np.ndarray) -> list[float] | None:
    """Ticks of a log axis over less than two decades: the 1-2-5 values inside the
    range and both ends of the grid (an end closer than x1.25 to such a value replaces
    it); None over more (matplotlib's decades read well)."""
    ok = values[np.isfinite(values) & (values > 0)]
    lo, hi = float(ok.min()), float(ok.max())
    if hi / lo > 100.0:
        return None
    decades = range(int(np.floor(np.log10(lo))) - 1, int(np.ceil(np.log10(hi))) + 1)
    nice = [m * 10.0**k for k in decades for m in (1.0, 2.0, 5.0)]
    ticks = [lo, hi]
    for v in nice:
        if lo < v < hi and all(max(v, t) / min(v, t) > 1.25 for t in ticks):
            ticks.append(v)
    return sorted(ticks)


def _edges(v: np.ndarray) -> np.ndarray:
    """Cell edges around sorted centres ``v`` (geometric midpoints on a log grid)."""
    if v.size == 1:
        return np.array([v[0] - 0.5, v[0] + 0.5]) if v[0] == 0 else v[0] * np.array([0.9, 1.1])
    if _log_axis(v):
        lv = np.log(v)
        mid = (lv[1:] + lv[:-1]) / 2
        return np.exp(np.concatenate([[2 * lv[0] - mid[0]], mid, [2 * lv[-1] - mid[-1]]]))
    mid = (v[1:] + v[:-1]) / 2
    return np.concatenate([[2 * v[0] - mid[0]], mid, [2 * v[-1] - mid[-1]]])


@style.styled
def plot_metric_histogram(
    metric_values: ArrayLike, *, metric: str, bins: int | str = "auto", title: str | None = None
) -> Figure:
    """The distribution of ``metric`` over runs (nan: a failed run, counted in the title)."""
    m = np.asarray(metric_values, dtype=np.float64)
    if m.ndim != 1 or m.size == 0:
        raise InputError(f"metric: expected a non-empty (n,) array, got shape {m.shape}")
    ok = m[np.isfinite(m)]
    failed = int(np.isnan(m).sum())
    fig = style.figure()
    ax = fig.add_subplot()
    if ok.size:
        ax.hist(ok, bins=bins, histtype="stepfilled", alpha=0.6, color=style.series_color(0),
                edgecolor=style.series_color(0), gid="histogram")  # fmt: skip
        # three distinct lines: the quantiles must not be told apart by position alone
        for q, gid, ls, colour in ((0.5, "median", "-", "#000000"),
                                   (0.05, "q05", "--", "#1f5fa8"),
                                   (0.95, "q95", "-.", "#b2182b")):  # fmt: skip
            v = float(np.quantile(ok, q))
            name = "median" if q == 0.5 else f"{q:.0%} quantile"
            ax.axvline(v, color=colour, linestyle=ls, linewidth=1.2, gid=gid,
                       label=f"{name} {v:.4g}")  # fmt: skip
        ax.legend(loc="best")
    ax.set_xlabel(_label(metric))
    ax.set_ylabel("runs")
    extra = f", {failed} failed" if failed else ""
    ax.set_title(title or f"{metric} over {ok.size} runs{extra}")
    return fig


def sweep_figure(result: SweepResult, metric: str) -> Figure:
    """The figure that fits the sweep (module docstring)."""
    p = result.prepared
    sweep = p.sweep
    m = result.metric(metric)
    name = p.spec.name
    if not sweep.draws and len(sweep.axes) == 1:
        a = sweep.axes[0]
        x = _numbers([r.values[0] for r in result.rows], a.key.text)
        return plot_metric_vs_parameter(x, m, key=a.key.text, metric=metric,
                                        title=f"{name}: {metric} against {a.key.text}")  # fmt: skip
    if not sweep.draws and len(sweep.axes) == 2:
        ax_, ay = sweep.axes
        x = _numbers(ax_.values, ax_.key.text)
        y = _numbers(ay.values, ay.key.text)
        grid = m.reshape(x.size, y.size).T  # runs: x outer, y inner (the last varies fastest)
        ox, oy = np.argsort(x, kind="stable"), np.argsort(y, kind="stable")
        return plot_metric_heatmap(x[ox], y[oy], grid[np.ix_(oy, ox)], key_x=ax_.key.text,
                                   key_y=ay.key.text, metric=metric,
                                   title=f"{name}: {metric} over the grid")  # fmt: skip
    what = ", ".join(f"{d.key.text}={d.spec}" for d in sweep.draws) or "the grid"
    return plot_metric_histogram(m, metric=metric, title=f"{name}: {metric} over {len(m)} runs "
                                 f"({what})" if len(what) < 60 else None)  # fmt: skip


@style.styled
def gain_sweep(*, points: tuple[int, int] = (16, 10)) -> Figure:
    """The thesis figure (the set's number 10): ``itae`` of servo_step over a log grid of
    ``pid.kp`` x ``pid.kd`` around the file's design (factors 1/4 .. 4; ``points``
    values each), one batched ensemble; the contour ``overshoot = 5 %`` (``gid =
    "constraint"``) bounds the designs a search under that constraint may pick."""
    from cosim.figures._paths import shipped_diagram
    from cosim.sweep.driver import prepare, run_sweep
    from cosim.sweep.spec import make_sweep

    path = shipped_diagram("servo_step.toml")
    nx, ny = points
    sweep = make_sweep([f"pid.kp*=logspace(0.25, 4, {nx})", f"pid.kd*=logspace(0.25, 4, {ny})"],
                       [], None, None)  # fmt: skip
    result = run_sweep(prepare(path, sweep))
    fig = sweep_figure(result, "itae")
    ax = fig.axes[0]
    x = np.array(sweep.axes[0].values)
    y = np.array(sweep.axes[1].values)
    os_ = result.metric("overshoot").reshape(nx, ny).T
    itae = result.metric("itae").reshape(nx, ny).T
    if np.isfinite(os_).any() and np.nanmin(os_) < 5.0 < np.nanmax(os_):
        cs = ax.contour(x, y, os_, levels=[5.0], colors="#ff7f0e", linewidths=1.4)
        cs.set_gid("constraint")
        ax.plot([], [], color="#ff7f0e", label="overshoot = 5 %")
    ok = np.isfinite(itae) & (os_ <= 5.0)
    if ok.any():
        r, c = np.unravel_index(int(np.argmin(np.where(ok, itae, np.inf))), itae.shape)
        ax.plot([x[c]], [y[r]], marker="P", markersize=10, color="#ff7f0e", linestyle="none",
                gid="best_feasible", label=f"best with overshoot <= 5 %: kp x {x[c]:.3g}, "
                f"kd x {y[r]:.3g}")  # fmt: skip
    ax.legend(loc="lower right")
    ax.set_xlabel("pid.kp / file's kp")
    ax.set_ylabel("pid.kd / file's kd")
    ax.set_title("servo_step: ITAE over kp x kd (factors of the file's gains)")
    return fig


def save_sweep_figure(result: SweepResult, metric: str, directory: str | Path) -> Path:
    """Draw :func:`sweep_figure` into ``directory/sweep_<metric>.png``."""
    fig = sweep_figure(result, metric)
    return style.save(fig, Path(directory) / f"sweep_{metric}.png")
