"""Synchronised moves: detected when built, and sampled by the profile kernel with the
same result as the general piecewise-polynomial kernel."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from cosim.robot.trajectory import cubic, multi_segment, quintic, scurve, trapezoid
from cosim.robot.trajectory._pp import JointTrajectory, pp_eval, synchronised_profile

Q0 = np.array([0.1, -1.2, 0.4, 0.0, 2.0, -0.3])
QF = np.array([0.9, -0.2, -1.0, 0.0, 1.1, 0.6])  # joint 4 does not move


def _general(traj: JointTrajectory, t: np.ndarray) -> tuple[np.ndarray, ...]:
    out = tuple(np.empty((t.size, traj.n)) for _ in range(3))
    pp_eval(traj.breaks, traj.coefs, t, *out)
    return out


@pytest.mark.parametrize("make", [quintic, cubic, trapezoid, scurve])
def test_single_moves_are_synchronised_and_sample_like_the_general_kernel(
    make: Callable[..., JointTrajectory],
) -> None:
    traj = make(Q0, QF, duration=1.7)
    assert traj.synchronised
    t = np.linspace(-0.2, 1.9, 997)  # inside, both ends, and held outside
    for fast, ref in zip(traj.sample(t), _general(traj, t), strict=True):
        np.testing.assert_allclose(fast, ref, rtol=0, atol=1e-13 * (1 + np.abs(ref).max()))
    q, qd, _ = traj.sample(np.array([0.0, 1.7]))
    np.testing.assert_allclose(q, [Q0, QF], rtol=0, atol=1e-12)
    np.testing.assert_allclose(qd, 0.0, atol=1e-12)


def test_moves_that_are_not_one_scaled_profile_use_the_general_kernel() -> None:
    with_velocity = quintic(Q0, QF, duration=1.0, qd0=np.array([0.3, 0, 0, 0, 0, 0]))
    through = multi_segment([Q0, QF, Q0 + 0.5], durations=[1.0, 1.0], mode="through")
    for traj in (with_velocity, through):
        assert not traj.synchronised
        t = np.linspace(0, traj.duration, 50)
        for a, b in zip(traj.sample(t), _general(traj, t), strict=True):
            np.testing.assert_array_equal(a, b)


def test_detection_rejects_a_perturbed_coefficient() -> None:
    coefs = np.array(quintic(Q0, QF, duration=1.0).coefs)
    assert synchronised_profile(coefs) is not None
    coefs[0, 3, 2] *= 1 + 1e-9
    assert synchronised_profile(coefs) is None


def test_a_standing_trajectory_is_not_synchronised() -> None:
    traj = quintic(Q0, Q0, duration=1.0)
    assert not traj.synchronised
    q, qd, _ = traj.sample(np.linspace(0, 1, 5))
    np.testing.assert_array_equal(q, np.tile(Q0, (5, 1)))
    np.testing.assert_array_equal(qd, 0.0)
