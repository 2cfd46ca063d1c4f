"""The shipped diagram arm_all_fmu: arm_quintic with its drives and its arm replaced by the
FMUs `cosim fmu export` makes of those blocks (the planner and the PID stay cosim blocks).

The FMUs integrate as the blocks do (the same equations in C, the same RK4 sub-steps, the
inputs held), so the closed loop equals arm_quintic's to rounding, in both engines."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cosim.config import load_diagram
from cosim.core.master import simulate
from cosim.fmu.export import export_diagram

ROOT = Path(__file__).resolve().parents[2]
DIAGRAMS = ROOT / "models" / "diagrams"
ENGINES = ("interpreted", "compiled")


@pytest.fixture(scope="module")
def built() -> None:
    """The two FMUs where the diagram names them (fmus/build, as its comment says)."""
    for block in ("servo", "arm"):
        export_diagram(
            DIAGRAMS / "arm_quintic.toml",
            block,
            ROOT / "fmus" / "build" / f"arm_quintic_{block}.fmu",
        )


def test_arm_all_fmu_equals_arm_quintic_in_both_engines(built: None) -> None:
    runs = {}
    for name in ("arm_all_fmu", "arm_quintic"):
        with load_diagram(DIAGRAMS / f"{name}.toml") as d:
            if name == "arm_all_fmu":
                assert {type(d[b]).__name__ for b in ("servo", "arm")} == {"FMU"}
                assert [(p.name, p.width) for p in d["arm"].out_ports.values()] == [
                    ("q", 6),
                    ("qd", 6),
                    ("qdd", 6),
                ]
            runs[name] = {e: simulate(d, engine=e) for e in ENGINES}  # type: ignore[arg-type]
    for engine in ENGINES:
        a, b = runs["arm_all_fmu"][engine], runs["arm_quintic"][engine]
        q = b["arm.q"]
        assert np.ptp(q, axis=0).min() > 0.2  # every joint moved
        assert np.max(np.abs(a["arm.q"] - q)) <= 1e-9
        assert np.max(np.abs(a["arm.qd"] - b["arm.qd"])) <= 1e-9
        assert np.max(np.abs(a["servo.tau"] - b["servo.tau"])) <= 1e-9 * 150.0
        assert np.max(np.abs(a["pid.u"] - b["pid.u"])) <= 1e-9 * 150.0
    compiled, interpreted = runs["arm_all_fmu"]["compiled"], runs["arm_all_fmu"]["interpreted"]
    np.testing.assert_array_equal(compiled.data, interpreted.data)
