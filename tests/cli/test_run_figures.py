"""cosim run draws what a diagram's signals call for and prints what the loop did."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cosim.cli import main
from cosim.core.results import Results
from cosim.figures.tracking import tracking_summary

DIAGRAMS = Path(__file__).resolve().parents[2] / "models" / "diagrams"


def test_an_arm_run_draws_the_tracking_set_and_prints_the_errors(tmp_path, capsys) -> None:
    code = main(["run", str(DIAGRAMS / "arm_quintic.toml"), "--out", str(tmp_path)])
    out = capsys.readouterr().out
    assert code == 0
    names = sorted(p.name for p in (tmp_path / "arm_quintic").iterdir())
    assert names == ["joint_torques.png", "joint_tracking.png", "tcp_path.png",
                     "tracking_error.png"]  # fmt: skip
    result = Results.load(tmp_path / "arm_quintic.npz")
    summary = tracking_summary(result)
    assert str(summary) in out  # the per-joint table of the saved run
    assert summary.within_limits  # torques within the UR5e limits
    names = ["shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3"]
    for j, name in enumerate(names):  # rows named as the UR5e's arm file names the joints
        line = next(ln for ln in out.splitlines() if ln.startswith(f"joint {j + 1} ({name}) "))
        e = np.asarray(result["planner.q"])[:, j] - np.asarray(result["arm.q"])[:, j]
        assert float(line.split()[3]) == pytest.approx(np.max(np.abs(e)), rel=1e-3)


def test_a_servo_step_draws_its_response_and_prints_its_metrics(tmp_path, capsys) -> None:
    code = main(["run", str(DIAGRAMS / "servo_step.toml"), "--out", str(tmp_path)])
    cap = capsys.readouterr()
    out = cap.out
    assert code == 0, cap.err
    assert (tmp_path / "servo_step" / "step_response.png").exists()
    line = next(ln for ln in out.splitlines() if ln.startswith("step "))
    assert line.startswith("step      servo.theta following ref.y: rise ")
    from cosim.figures.response import step_metrics_of

    m = step_metrics_of(Results.load(tmp_path / "servo_step.npz"), "ref.y", "servo.theta")
    assert f"overshoot {m.overshoot:.3g} %" in line
