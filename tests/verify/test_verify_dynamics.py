"""``cosim verify dynamics``: the report passes on the shipped arms and fails, on the right
row, when an identity is broken."""

from __future__ import annotations

import numpy as np
import pytest

from cosim.cli import main
from cosim.errors import InputError
from cosim.robot import dynamics as dyn
from cosim.robot.arm import Arm
from cosim.verify import dynamics as vd

ROWS = [
    "M symmetric",
    "M positive definite",
    "FD(ID(qdd)) = qdd",
    "Mdot - 2C skew",
    "C qd = h - g - tau_f",
    "g = dV/dq",
    "T = qd'M qd / 2",
    "energy kept (RK4)",
]


@pytest.mark.parametrize("arm", ["ur5e", "ur5e_mdh", "ur5e_motors"])
def test_shipped_arms_pass(arm: str) -> None:
    report = vd.verify_dynamics(Arm.load(arm), samples=60, seed=3)
    assert [c.name for c in report.checks] == ROWS
    assert report.passed, report.table()
    table = report.table()
    assert table.splitlines()[-1] == "PASSED"
    assert "60 random states, seed 3" in table
    for c in report.checks:
        assert c.passed
        assert np.isfinite(c.error)


def test_same_seed_same_states_and_numbers() -> None:
    arm = Arm.load("ur5e")
    a, b = vd.random_states(arm, 20, 5), vd.random_states(arm, 20, 5)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    assert not np.array_equal(vd.random_states(arm, 20, 6)[0], a[0])
    assert np.all(np.abs(a[0][:, 2]) <= np.pi)
    r1, r2 = vd.verify_dynamics(arm, 10, 5), vd.verify_dynamics(arm, 10, 5)
    assert [c.error for c in r1.checks] == [c.error for c in r2.checks]


def _failing_rows(report: vd.DynamicsVerifyReport) -> list[str]:
    return [c.name for c in report.checks if not c.passed]


def test_a_wrong_coriolis_matrix_fails_the_skew_and_velocity_rows(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    real = dyn.coriolis
    arm = Arm.load("ur5e")
    monkeypatch.setattr(dyn, "coriolis", lambda m, q, qd: 0.9 * real(m, q, qd))
    report = vd.verify_dynamics(arm, samples=30, seed=1)
    assert not report.passed
    assert _failing_rows(report) == ["Mdot - 2C skew", "C qd = h - g - tau_f"]
    assert report.table().splitlines()[-1] == "FAILED"
    assert "FAIL" in next(line for line in report.table().splitlines() if "skew" in line)
    # Cᵀ keeps Ṁ − 2C skew (Ṁ = C + Cᵀ) but gives the wrong velocity torque: the two rows
    # check different things
    monkeypatch.setattr(dyn, "coriolis", lambda m, q, qd: np.swapaxes(real(m, q, qd), -1, -2))
    assert _failing_rows(vd.verify_dynamics(arm, samples=30, seed=1)) == ["C qd = h - g - tau_f"]


def test_a_wrong_gravity_torque_fails_the_gradient_row(monkeypatch: pytest.MonkeyPatch) -> None:
    real = dyn.gravity
    monkeypatch.setattr(dyn, "gravity", lambda m, q, **kw: 1.0001 * real(m, q, **kw))
    report = vd.verify_dynamics(Arm.load("ur5e"), samples=30, seed=1)
    assert "g = dV/dq" in _failing_rows(report)


def test_a_wrong_kinetic_energy_fails_two_rows(monkeypatch: pytest.MonkeyPatch) -> None:
    """½ q̇ᵀ M q̇ off by the rotor term: the mass matrix without armature (motor arm)."""
    real = dyn.mass_matrix
    monkeypatch.setattr(dyn, "mass_matrix", lambda m, q, motors=True: real(m, q, motors=False))
    report = vd.verify_dynamics(Arm.load("ur5e_motors"), samples=30, seed=1)
    assert "T = qd'M qd / 2" in _failing_rows(report)


def test_bad_samples() -> None:
    with pytest.raises(InputError, match=r"^samples: must be >= 1"):
        vd.verify_dynamics(Arm.load("ur5e"), samples=0)


def test_command_line(capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["verify", "dynamics", "--samples", "20", "--seed", "2"])
    out = capsys.readouterr().out
    assert rc == 0
    assert out.splitlines()[0].startswith("cosim verify dynamics: UR5e, 20 random states, seed 2")
    assert "energy kept (RK4)" in out
    assert out.strip().endswith("PASSED")


def test_both_verifications_draw_configurations_by_one_rule() -> None:
    """verify dynamics draws q exactly as verify ik does (uniform within the limits, the
    elbow within ±π), then the velocities and accelerations from the same generator."""
    from cosim.verify.ik import random_configurations

    arm = Arm.load("ur5e")
    q, qd, qdd = vd.random_states(arm, 500, 9)
    np.testing.assert_array_equal(q, random_configurations(arm, 500, 9))
    assert np.all(np.abs(q[:, 2]) <= np.pi)
    assert q[:, 2].max() > 0.9 * np.pi  # the elbow range is used, not just ±π/2
    assert np.all((q >= arm.model.q_min) & (q <= arm.model.q_max))
    assert np.abs(q[:, [0, 1, 3, 4, 5]]).max() > np.pi  # the other joints use ±2π
    assert qd.shape == qdd.shape == (500, 6)


def test_out_writes_the_table_as_csv(tmp_path, capsys: pytest.CaptureFixture[str]) -> None:
    """The README's synopsis lists --out for both checks (issue 19)."""
    import csv

    rc = main(["verify", "dynamics", "--samples", "20", "--seed", "2", "--out", str(tmp_path)])
    out = capsys.readouterr().out
    assert rc == 0
    rows = list(csv.DictReader((tmp_path / "dynamics.csv").open()))
    printed = [line.split()[0] for line in out.splitlines()[2:-2]]
    assert [r["check"].split()[0] for r in rows] == printed
    assert all(r["passed"] == "True" for r in rows)
    assert all(float(r["measured"]) <= float(r["tolerance"]) or r["check"].startswith("M ")
               for r in rows)  # fmt: skip
