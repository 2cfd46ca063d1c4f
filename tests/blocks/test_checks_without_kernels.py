"""The checks a block makes when it is built (``cosim check``) run on numpy, not on numba
kernels, and give what the kernels give.

Loading the first numba kernel of a process costs about half a second (numba's typing and
lowering registries, scipy.linalg for BLAS): the planner's joint-limit check and the arm's
friction check used to pay it in ``cosim check``. Their numpy forms are compared here with
the kernels they replace (the CRBA mass matrix, the piecewise-polynomial sampler).
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cosim.blocks.arm import ArmDynamics, mass_diagonal
from cosim.blocks.planner import QuinticPlanner, _positions
from cosim.robot.dynamics import mass_matrix
from cosim.robot.model import Payload, load_arm_model

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("arm", ["ur5e", "ur5e_mdh", "ur5e_motors"])
@pytest.mark.parametrize("payload", [False, True])
def test_the_mass_diagonal_equals_the_crba_kernels(arm: str, payload: bool) -> None:
    model = load_arm_model(arm)
    if payload:  # a tool off the flange axis, with its own inertia
        model = model.with_payload(
            Payload(
                mass=2.5,
                com=(0.02, -0.01, 0.08),
                inertia=((0.01, 0.001, 0.0), (0.001, 0.02, 0.0), (0.0, 0.0, 0.015)),
            )
        )
    rng = np.random.default_rng(7)
    for _ in range(20):
        q = rng.uniform(-np.pi, np.pi, model.n)
        expected = np.diag(mass_matrix(model, q, motors=True))
        assert np.allclose(mass_diagonal(model, q), expected, rtol=1e-12, atol=1e-14)


def test_the_friction_warning_still_fires() -> None:
    """A step too long for the wrist's friction slope: the same warning as before."""
    arm = ArmDynamics("arm", model="ur5e_motors", q0=[0.0, -1.57, 1.57, -1.57, -1.57, 0.0])
    assert arm.check_run(1e-3) == []
    (warning,) = arm.check_run(0.05)
    assert warning.startswith("block 'arm': the RK4 sub-step 0.05 s does not resolve joint ")
    assert warning.endswith("raise substeps")


@pytest.mark.parametrize(
    "waypoints",
    [
        [[0.0, 0.0], [1.0, -2.0]],  # one synchronised move
        [[0.0, 0.0], [1.0, -2.0], [0.5, 0.3], [2.0, 0.3]],  # through via points
    ],
)
def test_the_sampled_positions_equal_the_kernels(waypoints: list[list[float]]) -> None:
    planner = QuinticPlanner(
        "p", waypoints=waypoints, durations=[0.7, 0.0001, 1.3][: len(waypoints) - 1]
    )
    traj = planner.trajectory
    t = np.concatenate([np.linspace(0.0, traj.duration, 801), traj.breaks])
    assert np.allclose(_positions(traj, t), traj.sample(t)[0], rtol=0.0, atol=1e-13)


def test_the_plan_beyond_the_limits_is_named() -> None:
    """A 3 rad move of joint 1 in 0.3 s: its peak speed is the quintic's 15/8 of the mean
    (18.75 rad/s); a slow move of joint 2 past its range: the sampled positions name it."""
    planner = QuinticPlanner(
        "p", waypoints=[[0.0] * 6, [3.0, 0, 0, 0, 0, 0]], durations=[0.3], model="ur5e"
    )
    (warning,) = planner.check_run(1e-3)
    peak = float(re.search(r"joint 1 \|qd\| ([0-9.]+) > qd_max", warning).group(1))
    assert peak == pytest.approx(1.875 * 3.0 / 0.3, abs=0.06)
    assert "joint 2" not in warning
    arm = load_arm_model("ur5e")
    beyond = float(arm.q_max[1]) + 0.5
    slow = QuinticPlanner(
        "p", waypoints=[[0.0] * 6, [0, beyond, 0, 0, 0, 0]], durations=[60.0], model="ur5e"
    )
    (warning,) = slow.check_run(1e-3)
    assert f"joint 2 q in [0, {beyond:.3g}] outside [" in warning
    assert "|qd|" not in warning


def test_checking_the_main_job_calls_no_numba_kernel() -> None:
    """cosim check arm_quintic, in a fresh interpreter: numba's lowering registries (which
    the first kernel call loads, with scipy.linalg) are never loaded."""
    main = ROOT / "models" / "diagrams" / "arm_quintic.toml"
    probes = ("numba.np.arraymath", "scipy.linalg", "cosim.blocks.fmu", "cosim.blocks.arm")
    code = (
        "import contextlib, io, json, sys\nimport cosim.cli\n"
        "with contextlib.redirect_stdout(io.StringIO()):\n"
        f"    code = cosim.cli.main(['check', {str(main)!r}])\n"
        f"print(json.dumps([code, *(m in sys.modules for m in {probes!r})]))"
    )
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True
    )
    code_, kernels, scipy_linalg, fmu_block, arm_block = json.loads(out.stdout.splitlines()[-1])
    assert code_ == 0
    assert arm_block  # the check did build the arm
    assert not kernels
    assert not scipy_linalg
    assert not fmu_block  # a block type the diagram does not name is not imported
