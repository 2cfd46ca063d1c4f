"""pybullet (the optional extra ``bullet``) as an independent simulator of the UR5e.

The URDF is generated at test time from the arm file (cosim.verify.bullet.urdf: no meshes,
the file's inertias, ``URDF_USE_INERTIA_FROM_FILE``) for the arm without motors
(``ur5e.toml``: the reflected rotor inertia and the joint friction have no URDF form).
Skipped only when pybullet is not installed.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("pybullet")

from cosim.robot.dynamics import forward_dynamics, integrate_rk4, inverse_dynamics
from cosim.robot.model import load_arm_model
from cosim.verify.bullet import load, urdf

ROOT = Path(__file__).resolve().parents[2]
DT = 1e-4  # pybullet's step
HOLD = 10  # pybullet steps per torque sample (the main job's 1 ms)


@pytest.fixture(scope="module")
def arm() -> Any:
    return load_arm_model(str(ROOT / "models" / "arms" / "ur5e.toml"))


@pytest.fixture
def bullet(arm: Any, tmp_path: Path) -> Any:
    b = load(arm, tmp_path / "ur5e.urdf", dt=DT)
    yield b
    b.close()


def test_the_urdf_has_the_arm_files_links_and_continuous_joints(arm: Any) -> None:
    text = urdf(arm)
    assert text.count('type="continuous"') == arm.n
    assert text.count("<inertial>") == arm.n + 1  # the fixed base has one too (pybullet asks)
    assert "<mesh" not in text
    assert f'<mass value="{float(arm.mass[1])!r}"/>' in text


def test_inverse_dynamics_equals_cosims_over_1000_random_states(arm: Any, bullet: Any) -> None:
    rng = np.random.default_rng(2026)
    worst = 0.0
    for _ in range(1000):
        q = rng.uniform(-np.pi, np.pi, arm.n)
        qd = rng.uniform(-3.0, 3.0, arm.n)
        qdd = rng.uniform(-10.0, 10.0, arm.n)
        ours = inverse_dynamics(arm, q, qd, qdd)
        worst = max(worst, float(np.max(np.abs(bullet.inverse_dynamics(q, qd, qdd) - ours))))
    assert worst <= 1e-8


def test_a_replayed_torque_history_follows_cosims_trajectory_for_2_s(arm: Any, bullet: Any) -> None:
    """The rigid arm's own computed torques along the main job's quintic path (its
    planner's q, qd, qdd, 1 ms samples, held), replayed in pybullet's DIRECT mode at
    dt = 1e-4 with its motors off.

    pybullet integrates by semi-implicit Euler (qd += h qdd; q += h qd). Against cosim's
    forward dynamics integrated by the same scheme at the same step the two agree to
    1e-7 rad over the 2 s (measured: ~1e-8; what is left is rounding, grown by the
    replay's open-loop instability). Against cosim's fine-step solution (RK4 at 1e-5 s)
    the scheme's own first-order error, h/2 |qd| ~ 5e-5 rad, grows with that same
    instability: pybullet's deviation from the fine solution is that of semi-implicit
    Euler itself (to 1e-7), and below 1e-4 rad over the first 1.5 s.
    """
    from cosim.config import load_diagram
    from cosim.core.master import simulate

    with load_diagram(ROOT / "models" / "diagrams" / "arm_quintic.toml") as d:
        run = simulate(d, engine="compiled", t_end=2.0)
    k = 2000
    path = [run[f"planner.{s}"][:k] for s in ("q", "qd", "qdd")]
    tau = inverse_dynamics(arm, *path)
    q0 = path[0][0]
    bullet.reset(q0, np.zeros(arm.n))
    pb, euler, fine = [q0], [q0], [q0]
    qe, ve = q0.copy(), np.zeros(arm.n)
    qf, vf = q0.copy(), np.zeros(arm.n)
    for i in range(k):
        for _ in range(HOLD):
            bullet.step(tau[i])
            ve = ve + DT * forward_dynamics(arm, qe, ve, tau[i])
            qe = qe + DT * ve
        Q, V = integrate_rk4(arm, qf, vf, tau[i], DT / 10, HOLD * 10)
        qf, vf = Q[-1], V[-1]
        pb.append(bullet.state()[0])
        euler.append(qe)
        fine.append(qf)
    pb_q, euler_q, fine_q = np.array(pb), np.array(euler), np.array(fine)
    assert np.ptp(pb_q, axis=0).min() > 0.1  # every joint moved
    assert np.max(np.abs(pb_q - euler_q)) <= 1e-7
    assert np.max(np.abs(pb_q - fine_q)) <= np.max(np.abs(euler_q - fine_q)) + 1e-7
    assert np.max(np.abs(pb_q[:1501] - fine_q[:1501])) <= 1e-4
