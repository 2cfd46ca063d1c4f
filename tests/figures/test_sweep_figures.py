"""Sweep figures: the artists hold the sweep's numbers (checked against numpy), the best
run is marked where the minimum is, failed runs are shown, and the chooser picks the
figure that fits the sweep."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cosim.errors import InputError
from cosim.figures.sweep import (
    plot_metric_heatmap,
    plot_metric_histogram,
    plot_metric_vs_parameter,
    save_sweep_figure,
    sweep_figure,
)
from cosim.sweep.driver import prepare, run_sweep
from cosim.sweep.spec import make_sweep

ROOT = Path(__file__).resolve().parents[2]
SERVO_TF = ROOT / "models" / "diagrams" / "servo_tf.toml"


def _by_gid(ax, gid):
    found = [a for a in ax.get_children() if a.get_gid() == gid]
    assert len(found) == 1, (gid, found)
    return found[0]


def test_metric_vs_parameter() -> None:
    x = np.array([30.0, 10.0, 20.0, 40.0, 50.0])
    m = np.array([3.0, 5.0, np.nan, 1.5, 2.0])
    fig = plot_metric_vs_parameter(x, m, key="pid.kp", metric="ise")
    ax = fig.axes[0]
    line = _by_gid(ax, "metric")
    np.testing.assert_array_equal(line.get_xdata(), [10.0, 30.0, 40.0, 50.0])  # sorted, ok runs
    np.testing.assert_array_equal(line.get_ydata(), [5.0, 3.0, 1.5, 2.0])
    best = _by_gid(ax, "best")
    assert (best.get_xdata()[0], best.get_ydata()[0]) == (40.0, 1.5)
    assert best.get_label() == "least ise: pid.kp = 40, ise = 1.5"  # by the metric drawn
    failed = _by_gid(ax, "failed")
    np.testing.assert_array_equal(failed.get_xdata(), [20.0])
    assert failed.get_label() == "failed (1)"
    assert ax.get_xlabel() == "pid.kp"
    assert ax.get_ylabel() == "ise [rad²·s]"
    assert ax.get_xscale() == "linear"
    wide = plot_metric_vs_parameter(
        np.geomspace(1e-3, 10, 9), np.arange(9.0), key="k", metric="iae"
    )
    assert wide.axes[0].get_xscale() == "log"
    # a log grid under two decades (factors 1/4 .. 4): ticks at both ends and at 1-2-5
    # values between, as plain numbers
    narrow = plot_metric_vs_parameter(np.geomspace(0.25, 4, 9), np.arange(9.0), key="k",
                                      metric="iae")  # fmt: skip
    ax = narrow.axes[0]
    assert ax.get_xscale() == "log"
    np.testing.assert_allclose(ax.get_xticks(), [0.25, 0.5, 1.0, 2.0, 4.0])
    narrow.canvas.draw()
    assert [t.get_text() for t in ax.get_xticklabels()] == ["0.25", "0.5", "1", "2", "4"]


def test_heatmap() -> None:
    x = np.array([1.0, 2.0, 3.0])
    y = np.array([10.0, 20.0])
    grid = np.array([[4.0, 3.0, np.nan], [2.0, 0.5, 1.0]])
    fig = plot_metric_heatmap(x, y, grid, key_x="pid.kp", key_y="pid.kd", metric="itae")
    ax = fig.axes[0]
    mesh = _by_gid(ax, "heatmap")
    arr = mesh.get_array()
    np.testing.assert_array_equal(np.ma.getmaskarray(arr).reshape(2, 3), np.isnan(grid))
    np.testing.assert_array_equal(arr.filled(np.nan).reshape(2, 3), grid)
    best = _by_gid(ax, "best")
    assert (best.get_xdata()[0], best.get_ydata()[0]) == (2.0, 20.0)
    np.testing.assert_allclose(mesh.get_coordinates()[0, :, 0], [0.5, 1.5, 2.5, 3.5])  # cell edges
    assert fig.axes[1].get_ylabel() == "itae [rad·s²]"  # the colour bar
    assert best.get_label() == "least itae: pid.kp = 2, pid.kd = 20"
    with pytest.raises(InputError, match=r"^grid: expected shape \(2, 3\), got \(3, 2\)$"):
        plot_metric_heatmap(x, y, grid.T, key_x="a", key_y="b", metric="ise")


def test_histogram() -> None:
    rng = np.random.default_rng(0)
    m = np.concatenate([rng.lognormal(size=500), [np.nan, np.nan]])
    fig = plot_metric_histogram(m, metric="ise", bins=20)
    ax = fig.axes[0]
    counts, edges = np.histogram(m[:-2], bins=20)
    patch = _by_gid(ax, "histogram")
    xy = patch.get_xy()
    # a stepfilled outline: the tops of the bars are the counts
    tops = xy[1 : 2 * len(counts) + 1 : 2, 1]
    np.testing.assert_array_equal(tops, counts)
    np.testing.assert_allclose(xy[1 : 2 * len(counts) + 1 : 2, 0], edges[:-1], rtol=1e-12)
    styles = {(_by_gid(ax, g).get_color(), _by_gid(ax, g).get_linestyle())
              for g in ("median", "q05", "q95")}  # fmt: skip
    assert len(styles) == 3  # the median and the two quantiles each look different
    for gid, q in (("median", 0.5), ("q05", 0.05), ("q95", 0.95)):
        assert _by_gid(ax, gid).get_xdata()[0] == pytest.approx(np.quantile(m[:-2], q), rel=1e-12)
    assert ax.get_title() == "ise over 500 runs, 2 failed"


def test_the_chooser_and_the_file(tmp_path: Path) -> None:
    short = {"simulation.t_end": 0.3}
    one = run_sweep(
        prepare(
            SERVO_TF,
            make_sweep(["ctl.num[1]=[1000.0, 1500.0, 2000.0]"], [], None, None),
            fixed=short,
        )
    )
    fig = sweep_figure(one, "ise")
    line = _by_gid(fig.axes[0], "metric")
    np.testing.assert_array_equal(line.get_ydata(), one.metric("ise"))
    two = run_sweep(
        prepare(
            SERVO_TF,
            make_sweep(
                ["ctl.num[1]=[1000.0, 2000.0]", "ctl.num[0]=[60.0, 80.0, 100.0]"], [], None, None
            ),
            fixed=short,
        )
    )
    mesh = _by_gid(sweep_figure(two, "ise").axes[0], "heatmap")
    # rows: ctl.num[0], columns: ctl.num[1]; runs: the last key varies fastest
    np.testing.assert_array_equal(mesh.get_array().reshape(3, 2), two.metric("ise").reshape(2, 3).T)
    mc = run_sweep(
        prepare(SERVO_TF, make_sweep([], ["joint.den[0]=±10%"], 12, seed=4), fixed=short)
    )
    hist = sweep_figure(mc, "overshoot")
    assert _by_gid(hist.axes[0], "median").get_xdata()[0] == pytest.approx(
        np.median(mc.metric("overshoot"))
    )
    path = save_sweep_figure(mc, "overshoot", tmp_path)
    assert path == tmp_path / "sweep_overshoot.png"
    assert path.stat().st_size > 1000


def test_the_gain_sweep_figure_of_the_set() -> None:
    """Figure 10: a log grid of factors, the heat map of every run's ITAE, the best mark
    on its minimum (found here with numpy)."""
    from cosim.figures.sweep import gain_sweep

    fig = gain_sweep(points=(5, 4))
    ax = fig.axes[0]
    mesh = _by_gid(ax, "heatmap")
    itae = mesh.get_array().filled(np.nan).reshape(4, 5)
    assert np.all(np.isfinite(itae))
    assert ax.get_xscale() == "log"
    best = _by_gid(ax, "best")
    r, c = np.unravel_index(np.argmin(itae), itae.shape)
    x = np.geomspace(0.25, 4, 5)
    y = np.geomspace(0.25, 4, 4)
    assert (best.get_xdata()[0], best.get_ydata()[0]) == pytest.approx((x[c], y[r]), rel=1e-12)
