"""The shipped FMU diagrams against their Python twins: the servo FMU (C) and the
ServoPlant block (numba) implement the same equations with the same integrator
(docs/servo.md), so a diagram that swaps one for the other must give the same closed
loop — the step response on the bench, and the UR5e's joint trajectories under six FMU
instances — in both engines."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cosim.config import load_diagram
from cosim.core.master import simulate
from cosim.core.results import Results

DIAGRAMS = Path(__file__).resolve().parents[2] / "models" / "diagrams"
ENGINES = ("interpreted", "compiled")


def _runs(name: str) -> dict[str, Results]:
    with load_diagram(DIAGRAMS / f"{name}.toml") as d:
        return {e: simulate(d, engine=e) for e in ENGINES}  # type: ignore[arg-type]


def _close(a: np.ndarray, b: np.ndarray, scale: float) -> None:
    assert np.max(np.abs(a - b)) <= 1e-9 * scale


def test_servo_step_fmu_equals_servo_step() -> None:
    fmu, py = _runs("servo_step_fmu"), _runs("servo_step")
    for engine in ENGINES:
        a, b = fmu[engine], py[engine]
        theta = b["servo.theta"][:, 0]
        assert abs(theta[-1] - 0.1) < 1e-3  # the step settled on its reference
        for name in ("servo.theta", "servo.omega", "servo.tau", "servo.current", "pid.u"):
            _close(a[name], b[name], np.max(np.abs(b[name])))
    np.testing.assert_array_equal(fmu["interpreted"].data, fmu["compiled"].data)


def test_arm_fmu_servo_follows_the_same_trajectories_as_arm_quintic() -> None:
    """Six servo FMU instances (rigid torque loops starting at the gravity torque) as the
    drives of the UR5e: joint angles and velocities equal arm_quintic's to 1e-9."""
    with load_diagram(DIAGRAMS / "arm_fmu_servo.toml") as d:
        block = d["servo"]
        assert block.instances == 6
        assert [(p.name, p.width) for p in block.out_ports.values()] == [("tau", 6), ("current", 6)]
    fmu, py = _runs("arm_fmu_servo"), _runs("arm_quintic")
    for engine in ENGINES:
        a, b = fmu[engine], py[engine]
        q = b["arm.q"]
        assert np.ptp(q, axis=0).min() > 0.2  # every joint moved
        _close(a["arm.q"], q, 1.0)
        _close(a["arm.qd"], b["arm.qd"], 1.0)
        _close(a["servo.tau"], b["servo.tau"], 150.0)
    np.testing.assert_array_equal(fmu["interpreted"].data, fmu["compiled"].data)


@pytest.mark.parametrize("name", ["servo_step_fmu", "arm_fmu_servo"])
def test_the_fmu_diagrams_name_a_shipped_fmu_source(name: str) -> None:
    """They say fmu = "servo": the block builds fmus/servo on demand, wherever cosim is."""
    with load_diagram(DIAGRAMS / f"{name}.toml") as d:
        block = d["servo"]
        assert block.parameters["fmu"] == "servo"
        assert block.file.name == "servo.fmu"
        assert block.file.is_file()
