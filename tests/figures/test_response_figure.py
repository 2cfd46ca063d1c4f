"""The step-response figure of a co-simulated servo loop: what it writes equals control."""

from __future__ import annotations

from pathlib import Path

import control
import numpy as np
import pytest

from cosim.config import load_diagram
from cosim.core.master import simulate
from cosim.core.results import Results
from cosim.figures.response import find_step_signals, step_metrics_of, step_response
from cosim.servo.analysis import response_metrics
from tests.integration.test_servo_diagrams import _discrete_loop

STEP = Path(__file__).resolve().parents[2] / "models" / "diagrams" / "servo_step.toml"


@pytest.fixture(scope="module")
def result():  # type: ignore[no-untyped-def]
    return simulate(load_diagram(STEP), engine="interpreted")


def test_the_metrics_are_controls_step_info_of_the_same_discrete_loop(result) -> None:  # type: ignore[no-untyped-def]
    """control.step_info on the ZOH loop the diagram is (1e-9, tests/integration), from
    the reference's step at 0.1 s; sampled metrics without interpolation, as step_info."""
    loop = _discrete_loop(1e-3, "forward", "backward")
    r = np.asarray(result["ref.y"])[:, 0]
    amplitude = float(r[-1])
    t = np.asarray(result.time)
    k0 = int(np.flatnonzero(r > 0)[0])
    T = t[k0:] - t[k0]
    info = control.step_info(loop, T=T, SettlingTimeThreshold=0.02, RiseTimeLimits=(0.1, 0.9))
    ours = response_metrics(
        t, np.asarray(result["servo.theta"])[:, 0], t_step=float(t[k0]), final=amplitude,
        interpolate=False,
    )  # fmt: skip
    assert ours.rise_time == pytest.approx(info["RiseTime"], abs=1e-9)
    assert ours.settling_time == pytest.approx(info["SettlingTime"], abs=1.01e-3)  # a sample
    assert ours.overshoot == pytest.approx(info["Overshoot"], rel=1e-6)
    assert ours.peak == pytest.approx(amplitude * info["Peak"], rel=1e-6)
    assert ours.peak_time == pytest.approx(info["PeakTime"], abs=1e-9)


def test_the_plot_writes_and_marks_its_metrics(result) -> None:  # type: ignore[no-untyped-def]
    assert find_step_signals(result) == ("ref.y", "servo.theta")
    m = step_metrics_of(result, "ref.y", "servo.theta")
    fig = step_response(result)
    (ax,) = fig.axes
    text = next(t for t in ax.texts if t.get_gid() == "metrics").get_text()
    assert f"overshoot {m.overshoot:.3g} %" in text
    assert f"rise {m.rise_time * 1e3:.3g} ms" in text
    assert f"settling {m.settling_time * 1e3:.3g} ms" in text
    labels = [line.get_label() for line in ax.lines]
    assert labels[:2] == ["reference (ref.y)", "output (servo.theta)"]
    peak = next(line for line in ax.lines if line.get_gid() == "peak")
    assert peak.get_ydata()[0] == pytest.approx(np.max(result["servo.theta"]))
    assert ax.get_xlabel() == "t [s]"
    assert ax.get_ylabel() == "servo.theta [rad]"
    np.testing.assert_array_equal(ax.lines[1].get_ydata(), np.asarray(result["servo.theta"])[:, 0])


def _first_order_run(tau: float) -> Results:
    """A unit step at 0.1 s and the first-order answer ``1 - exp(-(t - 0.1)/tau)``: it
    enters the 2 % band for good at ``tau·ln 50`` after the step (the closed form)."""
    t = np.linspace(0.0, 1.0, 10001)
    r = (t >= 0.1).astype(float)
    y = np.where(t >= 0.1, 1.0 - np.exp(-(t - 0.1) / tau), 0.0)
    u = np.where(t >= 0.1, np.exp(-(t - 0.1) / tau), 0.0)
    return Results(t, np.column_stack([r, y, u]), {"ref.y": (0, 1), "servo.theta": (1, 1),
                   "pid.u": (2, 1)}, units={"servo.theta": "rad", "pid.u": "N m"})  # fmt: skip


def test_compared_runs_show_each_settling_time_and_the_notes() -> None:
    from cosim.figures.response import compare_responses

    runs = {"slow": _first_order_run(0.1), "fast": _first_order_run(0.05)}
    fig = compare_responses(runs, notes={"fast": "kb = 10.4 1/s"})
    top, bottom = fig.axes
    settle = {"slow": 0.1 * np.log(50.0), "fast": 0.05 * np.log(50.0)}
    labels = [t.get_text() for t in top.get_legend().get_texts()]
    assert labels[0] == "reference (ref.y)"
    assert labels[1].startswith("slow: overshoot 0 %, settling ")
    assert labels[2].startswith("fast (kb = 10.4 1/s): overshoot 0 %, settling ")
    for text, name in zip(labels[1:], ("slow", "fast"), strict=True):
        ms = float(text.rsplit("settling ", 1)[1].removesuffix(" ms"))
        assert ms == pytest.approx(1e3 * settle[name], abs=0.51)  # 3 digits: 391, 196 ms
    # the settling instants marked in each run's colour on both axes
    for ax in (top, bottom):
        marks = [ln for ln in ax.get_lines() if ln.get_gid() == "settling"]
        at = [0.1 + settle["slow"], 0.1 + settle["fast"]]
        np.testing.assert_allclose([ln.get_xdata()[0] for ln in marks], at, atol=2e-4)
        curves = [ln for ln in ax.get_lines() if ln.get_linestyle() == "-"]
        assert [m.get_color() for m in marks] == [c.get_color() for c in curves[-2:]]


def test_the_anti_windup_figure_names_the_back_calculation_gain() -> None:
    """kb by Åström's rule, independently: 1/Tt with Tt = sqrt(Ti·Td) = sqrt(kd/ki) of
    servo_step's PID (kp 1691.24, ki 6248.50, kd 57.2196)."""
    from cosim.figures.registry import FIGURES, FigureContext
    from cosim.robot.arm import Arm

    fig = FIGURES["anti_windup"].make(FigureContext(Arm.load("ur5e"), quick=True))
    labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    kb = 1.0 / np.sqrt(57.2196 / 6248.50)
    assert labels[3].startswith(f"back-calculation (kb = {kb:.3g} 1/s): overshoot ")
    assert all(", settling " in text for text in labels[1:])
    assert len([ln for ln in fig.axes[0].get_lines() if ln.get_gid() == "settling"]) == 3
