"""An unstable run's summary says when it diverged (issue 19: it printed "settling nan ms,
overshoot 5.21e+303 %")."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from cosim.cli import main
from cosim.core.results import Results

SERVO_STEP = Path(__file__).resolve().parents[2] / "models" / "diagrams" / "servo_step.toml"


def test_an_unstable_servo_step_says_diverged_at(tmp_path: Path, capsys) -> None:
    code = main(["run", str(SERVO_STEP), "--set", "pid.kp=1e5", "--no-plot", "--out",
                 str(tmp_path), "--engine", "interpreted"])  # fmt: skip
    captured = capsys.readouterr()
    out = captured.out
    assert code == 0, captured.err
    (line,) = [row for row in out.splitlines() if row.startswith("step ")]
    found = re.fullmatch(
        r"step      servo\.theta following ref\.y: diverged at t = (\S+) s \(beyond 100 step "
        r"sizes\): unstable",
        line,
    )
    assert found, line
    assert "settling" not in out
    assert "overshoot" not in out
    r = Results.load(tmp_path / "servo_step.npz")
    t, theta = r.time, r["servo.theta"][:, 0]
    # the 0.1 rad step at t = 0.1 s: the first sample more than 100 steps from it
    first = t[np.flatnonzero(np.abs(theta - 0.1) > 100 * 0.1)[0]]
    assert float(found.group(1)) == float(f"{first:.4g}")


def test_a_stable_servo_step_keeps_its_metrics(tmp_path: Path, capsys) -> None:
    code = main(["run", str(SERVO_STEP), "--no-plot", "--out", str(tmp_path), "--engine",
                 "interpreted"])  # fmt: skip
    out = capsys.readouterr().out
    assert code == 0
    assert "diverged" not in out
    assert re.search(r"step      servo\.theta following ref\.y: rise \S+ ms, settling", out)
