"""Cartesian straight lines: on the segment, on the slerp, on one branch, or a typed error.

References: the segment and the slerp are rebuilt here from the end poses (scipy Slerp
at the textbook quintic time law), poses of the joint path come from the arm's FK, errors
from the atan2 pose error, rates from finite differences of the joint samples.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation, Slerp

from cosim.errors import CosimError, InputError
from cosim.robot import Arm
from cosim.robot.kinematics import pose_error
from cosim.robot.trajectory import (
    BranchJumpError,
    CartesianPathError,
    TrajectoryError,
    cartesian_line,
)

Q_A = np.array([0.3, -1.2, 1.4, -1.6, 1.2, 0.4])
Q_SINGULAR = np.array([0.3, -1.2, 1.4, -1.6, 0.0, 0.4])  # q5 = 0: the wrist is singular


@pytest.fixture(scope="module")
def arm(ur5e_path) -> Arm:
    return Arm.load(ur5e_path)


def _end_pose(arm: Arm) -> np.ndarray:
    T0 = arm.fk(Q_A)
    T1 = T0.copy()
    T1[:3, 3] += [0.1, -0.15, 0.05]
    T1[:3, :3] = Rotation.from_euler("xyz", [0.2, -0.1, 0.3]).as_matrix() @ T0[:3, :3]
    return T1


def _through_singularity(arm: Arm) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A line whose midpoint is the wrist-singular pose fk(Q_SINGULAR)."""
    q_a = Q_SINGULAR + np.array([0.05, 0.04, -0.03, 0.05, 0.15, 0.02])
    Ta, Ts = arm.fk(q_a), arm.fk(Q_SINGULAR)
    Tb = np.eye(4)
    Tb[:3, 3] = 2 * Ts[:3, 3] - Ta[:3, 3]
    Tb[:3, :3] = Ts[:3, :3] @ Ta[:3, :3].T @ Ts[:3, :3]  # the geodesic continued past Ts
    return q_a, Ta, Tb


def test_tcp_stays_on_the_segment_and_on_the_slerp(arm):
    T0, T1 = arm.fk(Q_A), _end_pose(arm)
    line = cartesian_line(arm, T0, T1, Q_A, duration=2.0, samples=500)
    assert line.q.shape == (500, 6)
    assert line.poses.shape == (500, 4, 4)
    u = line.t / 2.0
    s = 10 * u**3 - 15 * u**4 + 6 * u**5
    np.testing.assert_allclose(line.t, np.linspace(0, 2.0, 500), rtol=0, atol=1e-15)
    T = arm.fk(line.q)
    p, p0, p1 = T[:, :3, 3], T0[:3, 3], T1[:3, 3]
    # distance to the straight segment and to the planned point on it
    d = p1 - p0
    lam = np.clip((p - p0) @ d / (d @ d), 0, 1)
    assert np.linalg.norm(p - (p0 + lam[:, None] * d), axis=1).max() <= 1e-9
    assert np.linalg.norm(p - (p0 + s[:, None] * d), axis=1).max() <= 1e-9
    # orientation against scipy's slerp at the same path parameter
    R_ref = Slerp([0, 1], Rotation.from_matrix([T0[:3, :3], T1[:3, :3]]))(s).as_matrix()
    T_ref = np.tile(np.eye(4), (500, 1, 1))
    T_ref[:, :3, :3] = R_ref
    T_ref[:, :3, 3] = p  # orientation only
    _, ang = pose_error(T, T_ref)
    assert ang.max() <= 1e-9
    # the reported errors are honest
    pe, _ = pose_error(T, line.poses)
    np.testing.assert_allclose(line.position_error, pe, rtol=0, atol=1e-12)
    assert line.orientation_error.max() <= 1e-9
    # the first sample is the start configuration's pose; it stays on its branch
    np.testing.assert_allclose(line.q[0], Q_A, rtol=0, atol=1e-9)
    assert tuple(line.branch) == tuple(arm.branch_signs(Q_A))
    assert np.all(arm.branch_signs(line.q) == line.branch)


def test_joint_path_is_continuous_and_rates_match_finite_differences(arm):
    line = cartesian_line(arm, arm.fk(Q_A), _end_pose(arm), Q_A, duration=2.0, samples=1000)
    dt = line.t[1] - line.t[0]
    assert np.abs(np.diff(line.q, axis=0)).max() < 0.01  # 1000 samples of a short line
    np.testing.assert_allclose(np.gradient(line.q, dt, axis=0)[2:-2], line.qd[2:-2], atol=1e-5)
    np.testing.assert_allclose(np.gradient(line.qd, dt, axis=0)[2:-2], line.qdd[2:-2], atol=1e-4)
    # rest at both ends (quintic time law)
    np.testing.assert_allclose(line.qd[[0, -1]], 0.0, atol=1e-12)
    np.testing.assert_allclose(line.qdd[[0, -1]], 0.0, atol=1e-12)
    # J qd is the straight-line twist: v parallel to the segment
    J = arm.jacobian(line.q)
    v = np.einsum("mij,mj->mi", J, line.qd)[:, :3]
    d = _end_pose(arm)[:3, 3] - arm.fk(Q_A)[:3, 3]
    cross = np.cross(v, d / np.linalg.norm(d))
    assert np.abs(cross).max() < 1e-9


def test_jdot_qd_matches_a_central_difference_of_the_jacobian(arm):
    from cosim.robot.trajectory._cartesian import jdot_qd

    rng = np.random.default_rng(4)
    h = 1e-6
    for _ in range(50):
        q, qd = rng.uniform(-3, 3, 6), rng.normal(size=6)
        ref = (arm.jacobian(q + h * qd) - arm.jacobian(q - h * qd)) @ qd / (2 * h)
        out = np.empty(6)
        jdot_qd(arm.jacobian(q), qd, out)
        np.testing.assert_allclose(out, ref, rtol=0, atol=1e-8)


def test_joint_trajectory_interpolates_the_samples(arm):
    line = cartesian_line(arm, arm.fk(Q_A), _end_pose(arm), Q_A, duration=2.0, samples=200)
    traj = line.joint_trajectory()
    q, qd, _ = traj.sample(line.t)
    np.testing.assert_allclose(q, line.q, rtol=0, atol=1e-12)
    np.testing.assert_allclose(qd, line.qd, rtol=0, atol=1e-10)
    mid = 0.5 * (line.t[1:] + line.t[:-1])
    p = arm.fk(traj.sample(mid)[0])[:, :3, 3]
    p0, p1 = line.poses[0, :3, 3], line.poses[-1, :3, 3]
    d = p1 - p0
    lam = (p - p0) @ d / (d @ d)
    assert np.linalg.norm(p - (p0 + lam[:, None] * d), axis=1).max() < 1e-8


def test_standard_and_modified_dh_give_the_same_joint_path(arm, ur5e_mdh_path):
    mdh = Arm.load(ur5e_mdh_path)
    T0, T1 = arm.fk(Q_A), _end_pose(arm)
    a = cartesian_line(arm, T0, T1, Q_A, samples=100)
    b = cartesian_line(mdh, T0, T1, Q_A, samples=100)
    np.testing.assert_allclose(a.q, b.q, rtol=0, atol=1e-8)


def test_a_line_through_the_wrist_singularity_is_caught(arm):
    q_a, Ta, Tb = _through_singularity(arm)
    assert arm.branch_signs(q_a)[2] == 1
    for samples in (101, 500):
        with pytest.raises(BranchJumpError) as info:
            cartesian_line(arm, Ta, Tb, q_a, duration=2.0, samples=samples)
        err = info.value
        assert isinstance(err, CartesianPathError)
        assert isinstance(err, TrajectoryError)
        assert isinstance(err, CosimError)
        # the jump is where the line meets the singular pose, half way
        assert abs(err.t - 1.0) < 0.05
        assert err.t == pytest.approx(2.0 * err.index / (samples - 1))
        assert f"sample {err.index}" in str(err)
        assert "branch" in str(err)


def test_approaching_the_singularity_is_flagged_with_manipulability(arm):
    q_a, Ta, _ = _through_singularity(arm)
    q_near = Q_SINGULAR + np.array([0.0, 0.0, 0.0, 0.0, 0.004, 0.0])
    line = cartesian_line(arm, Ta, arm.fk(q_near), q_a, samples=300, singular_tol=1e-3)
    np.testing.assert_allclose(line.manipulability, arm.manipulability(line.q), rtol=1e-9)
    np.testing.assert_array_equal(line.near_singular, line.manipulability < 1e-3)
    assert line.near_singular[-1]
    assert not line.near_singular[0]
    assert line.manipulability[-1] < 0.05 * line.manipulability[0]  # |det J| ~ |sin q5|
    strict = cartesian_line(arm, Ta, arm.fk(q_near), q_a, samples=300, singular_tol=1e-9)
    assert not strict.near_singular.any()


def test_joint_steps_beyond_the_threshold_are_jumps(arm):
    free = cartesian_line(arm, arm.fk(Q_A), _end_pose(arm), Q_A, samples=50)
    steps = np.abs(np.diff(np.vstack([Q_A, free.q]), axis=0)).max(axis=1)
    first = int(np.flatnonzero(steps > 1e-3)[0])
    with pytest.raises(BranchJumpError, match="stepped") as info:
        cartesian_line(arm, arm.fk(Q_A), _end_pose(arm), Q_A, samples=50, max_joint_step=1e-3)
    assert info.value.index == first
    assert info.value.t == pytest.approx(free.t[first])
    # joints are numbered from 1 in messages, as everywhere
    prev = Q_A if first == 0 else free.q[first - 1]
    j = int(np.flatnonzero(np.abs(free.q[first] - prev) > 1e-3)[0])
    assert f"joint {j + 1} stepped" in str(info.value)


def test_a_start_outside_the_limits_names_the_joint_from_1(arm):
    q = np.array([0.3, -1.2, 1.4, -1.6, 1.2, 7.0])
    with pytest.raises(InputError, match=r"^q_start: joint 6 = 7 rad is outside its limits$"):
        cartesian_line(arm, arm.fk(q), arm.fk(q), q)


def test_unreachable_line_is_a_path_error_naming_the_sample(arm):
    T0 = arm.fk(Q_A)
    T1 = T0.copy()
    T1[:3, 3] += [1.5, 0.0, 0.0]  # beyond the reach of a UR5e
    with pytest.raises(CartesianPathError) as info:
        cartesian_line(arm, T0, T1, Q_A, samples=100)
    assert not isinstance(info.value, BranchJumpError)
    assert 0 < info.value.index < 100
    assert "IK did not converge" in str(info.value)


@pytest.mark.parametrize(
    ("kwargs", "words"),
    [
        ({"q_start": Q_A + 0.1}, "q_start"),
        ({"q_start": Q_A[:5]}, "q_start"),
        ({"T_start": np.zeros((4, 4))}, "T_start"),
        ({"T_end": np.eye(3)}, "T_end"),
        ({"samples": 1}, "samples"),
        ({"samples": 10.5}, "samples"),
        ({"duration": 0.0}, "duration"),
        ({"max_joint_step": -1.0}, "max_joint_step"),
        ({"singular_tol": np.nan}, "singular_tol"),
        ({"arm": "ur5e"}, "arm"),
        ({"q_start": np.array([0.3, -1.2, 1.4, -1.6, 1.2, 7.0])}, "q_start"),
    ],
)
def test_bad_input_raises_a_typed_error(arm, kwargs, words):
    args = {"arm": arm, "T_start": arm.fk(Q_A), "T_end": _end_pose(arm), "q_start": Q_A}
    args.update(kwargs)
    with pytest.raises(InputError) as info:
        cartesian_line(**args)
    assert words in str(info.value)
    assert "\n" not in str(info.value)


def test_half_turn_orientation_is_ambiguous(arm):
    T0 = arm.fk(Q_A)
    T1 = T0.copy()
    T1[:3, :3] = T0[:3, :3] @ Rotation.from_rotvec([0, 0, np.pi]).as_matrix()
    with pytest.raises(InputError, match="180"):
        cartesian_line(arm, T0, T1, Q_A)


def test_repr_is_one_line_with_the_summary(arm):
    q = np.array([0.3, -1.2, 1.4, -1.6, 1.2, 0.4])
    T = arm.fk(q)
    T2 = T.copy()
    T2[:3, 3] += [0.05, 0.0, 0.02]
    text = repr(cartesian_line(arm, T, T2, q, duration=1.0, samples=50))
    assert "\n" not in text
    assert text.startswith("CartesianPath(samples=50, duration=1 s, branch=(")
