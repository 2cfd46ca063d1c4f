"""Figure 8's comparison of PID and PID + feed-forward: its bars are the runs' RMS errors."""

from __future__ import annotations

import numpy as np

from cosim.config import load_diagram
from cosim.core.master import simulate
from cosim.figures._paths import shipped_diagram
from cosim.figures.tracking import feedforward_comparison


def _run(name: str):  # type: ignore[no-untyped-def]
    return simulate(load_diagram(shipped_diagram(f"{name}.toml"), overrides={
        "simulation.t_end": 2.0}), engine="interpreted")  # fmt: skip


def test_bars_are_the_rms_errors_of_each_run() -> None:
    pid, ff = _run("arm_quintic"), _run("arm_feedforward")
    fig = feedforward_comparison(pid, ff)
    bars, curves = fig.axes
    heights = np.array([p.get_height() for p in bars.patches])
    for k, res in enumerate((pid, ff)):
        e = np.asarray(res["planner.q"]) - np.asarray(res["arm.q"])
        np.testing.assert_allclose(heights[6 * k : 6 * k + 6], np.sqrt(np.mean(e**2, axis=0)))
    assert bars.get_yscale() == "log"
    ratio = np.sqrt(np.mean((np.asarray(pid["planner.q"]) - np.asarray(pid["arm.q"])) ** 2)) / (
        np.sqrt(np.mean((np.asarray(ff["planner.q"]) - np.asarray(ff["arm.q"])) ** 2))
    )
    assert bars.get_title() == f"RMS error cut {ratio:.0f}x"
    assert ratio >= 5  # feed-forward cuts the RMS tracking error by 5x at least
    assert [line.get_label() for line in curves.lines] == ["PID", "PID + feed-forward"]
    assert [t.get_text() for t in bars.get_xticklabels()] == [f"joint {j}" for j in range(1, 7)]
    assert curves.get_ylabel().endswith("[rad]")
