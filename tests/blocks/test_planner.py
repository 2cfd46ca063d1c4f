"""QuinticPlanner and CartesianLine against independent references.

* a single segment against the closed-form quintic ``10u³ − 15u⁴ + 6u⁵`` and its
  derivatives up to the jerk;
* "through" waypoints against scipy's clamped quintic interpolating spline (the C⁴
  minimum-jerk spline is that spline: same knots, same end conditions);
* the derivative outputs (``dvalue``) against the next output's value (dq = qd, ...);
* the Cartesian line against the straight line and slerp, with the flange pose from a
  numpy D-H product.
"""

from __future__ import annotations

import re

import numpy as np
import pytest
from scipy.interpolate import make_interp_spline
from scipy.spatial.transform import Rotation, Slerp

from cosim.blocks import CartesianLine, QuinticPlanner
from cosim.blocks.arm import pose_matrices
from cosim.core.diagram import Diagram
from cosim.core.master import Run, simulate
from cosim.errors import ConfigError
from cosim.robot.model import load_arm_model

W3 = np.array([
    [0.0, -1.57, 1.57, -1.57, -1.57, 0.0],
    [0.5, -1.2, 1.2, -1.4, -1.57, 0.3],
    [1.0, -1.0, 0.8, -1.2, -1.2, 0.6],
    [0.4, -1.4, 1.3, -1.5, -1.4, 0.1],
])  # fmt: skip


def _run(block, t_end: float, dt: float):
    return simulate(Diagram("p").add(block), t_end, dt, engine="interpreted")


def _at(block, times: np.ndarray) -> dict[str, np.ndarray]:
    """Every output and its derivative view at arbitrary times (the block's own kernel,
    bound in a run): {"q", "qd", "qdd", "dq", "dqd", "dqdd"} of shape (len(times), n)."""
    run = Run(Diagram("p").add(block), 0.002, 0.001, engine="interpreted")
    out: dict[str, list[np.ndarray]] = {k: [] for k in ("q", "qd", "qdd", "dq", "dqd", "dqdd")}
    for t in times:
        block.outputs(0, float(t))
        for name in ("q", "qd", "qdd"):
            port = block.out_ports[name]
            out[name].append(port.value.copy())
            out["d" + name].append(port.dvalue.copy())
    run.close()
    return {k: np.array(v) for k, v in out.items()}


def test_one_segment_is_the_closed_form_quintic_up_to_the_jerk() -> None:
    q0, qf, T = W3[0], W3[1], 1.5
    block = QuinticPlanner("planner", waypoints=[q0, qf], durations=T)
    t = np.linspace(0.0, T, 37)
    got = _at(block, t)
    u = t[:, None] / T
    h = qf - q0
    np.testing.assert_allclose(got["q"], q0 + h * (10 * u**3 - 15 * u**4 + 6 * u**5), atol=1e-14)
    np.testing.assert_allclose(got["qd"], h * (30 * u**2 - 60 * u**3 + 30 * u**4) / T,
                               atol=1e-13)  # fmt: skip
    np.testing.assert_allclose(got["qdd"], h * (60 * u - 180 * u**2 + 120 * u**3) / T**2,
                               atol=1e-12)  # fmt: skip
    jerk = h * (60 - 360 * u + 360 * u**2) / T**3
    np.testing.assert_allclose(got["dqdd"], jerk, atol=1e-11)
    np.testing.assert_array_equal(got["dq"], got["qd"])
    np.testing.assert_array_equal(got["dqd"], got["qdd"])


def test_through_waypoints_is_the_clamped_quintic_spline() -> None:
    """mode "through": position, velocity, acceleration and jerk equal scipy's degree-5
    interpolating spline with qd = qdd = 0 at both ends (the C⁴ minimum-jerk spline)."""
    durations = [1.2, 0.8, 1.5]
    block = QuinticPlanner("planner", waypoints=W3, durations=durations)
    knots = np.concatenate([[0.0], np.cumsum(durations)])
    ends = [(1, np.zeros(6)), (2, np.zeros(6))]
    ref = make_interp_spline(knots, W3, k=5, bc_type=(ends, ends))
    t = np.linspace(0.0, knots[-1], 211)
    got = _at(block, t)
    np.testing.assert_allclose(got["q"], ref(t), atol=1e-12)
    np.testing.assert_allclose(got["qd"], ref(t, 1), atol=1e-11)
    np.testing.assert_allclose(got["qdd"], ref(t, 2), atol=1e-10)
    np.testing.assert_allclose(got["dqdd"], ref(t, 3), atol=1e-9)
    assert np.all(np.abs(ref(knots[1:-1], 1)).max(axis=1) > 0.1)  # it passes them moving


def test_stop_mode_rests_at_every_waypoint() -> None:
    durations = np.array([1.0, 0.7, 1.3])
    block = QuinticPlanner("planner", waypoints=W3, durations=durations, mode="stop")
    knots = np.concatenate([[0.0], np.cumsum(durations)])
    got = _at(block, knots)
    np.testing.assert_allclose(got["q"], W3, atol=1e-13)
    np.testing.assert_allclose(got["qd"], 0.0, atol=1e-13)
    np.testing.assert_allclose(got["qdd"], 0.0, atol=1e-12)


def test_the_planner_holds_before_its_start_and_after_its_end() -> None:
    block = QuinticPlanner("planner", waypoints=W3, durations=1.0, start=0.5)
    assert block.duration == 3.0
    got = _at(block, np.array([0.0, 0.49, 3.5001, 10.0]))
    np.testing.assert_array_equal(got["q"][:2], W3[[0, 0]])
    np.testing.assert_allclose(got["q"][2:], W3[[-1, -1]], atol=1e-14)
    for name in ("qd", "qdd", "dqdd"):
        np.testing.assert_array_equal(got[name], 0.0)
    r = _run(QuinticPlanner("planner", waypoints=W3, durations=1.0, start=0.5), 4.0, 0.01)
    np.testing.assert_array_equal(r["planner.q"][r.time < 0.5], np.broadcast_to(W3[0], (50, 6)))
    assert r.units["planner.qdd"] == "rad/s^2"


def test_minimum_time_meets_the_limiting_joint_exactly() -> None:
    """limits = true: max over joints and time of |qd|/qd_max or sqrt(|qdd|/qdd_max) is 1
    (sampled finely, the peak is reached to 1e-6 and never exceeded)."""
    arm = load_arm_model("ur5e")
    for mode in ("through", "stop"):
        block = QuinticPlanner("planner", waypoints=W3, limits=True, model="ur5e", mode=mode)
        t = np.linspace(0.0, block.duration, 20001)
        got = _at(block, t)
        ratio = np.maximum(np.abs(got["qd"]) / arm.qd_max, np.sqrt(np.abs(got["qdd"]) /
                                                                  arm.qdd_max))  # fmt: skip
        assert ratio.max() == pytest.approx(1.0, abs=1e-6)
        assert ratio.max() <= 1.0 + 1e-12


def test_derivative_outputs_reach_an_extrapolating_block_exactly() -> None:
    """An Integrator that extrapolates planner.qd gets the exact slope (the planner's
    qdd): its integral of qd is the planner's q to O(h³) per step, far closer than the
    held (Euler) integral."""
    from cosim.blocks import Integrator

    errors = {}
    for mode in ("hold", "linear"):
        d = Diagram("p").add(
            QuinticPlanner("planner", waypoints=W3, durations=[1.2, 0.8, 1.5]),
            Integrator("i", x0=W3[0], extrapolation=mode),
        )
        d.connect("planner.qd -> i.u")
        r = simulate(d, 3.5, 0.01, engine="interpreted")
        errors[mode] = np.max(np.abs(r["i.y"] - r["planner.q"]))
    assert errors["linear"] < 1e-4
    assert errors["hold"] > 50 * errors["linear"]


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"waypoints": [[0.0, 1.0]], "durations": 1.0},
         "planner.waypoints: needs at least 2 rows (one configuration per row), got 1"),
        ({"waypoints": [0.0, 1.0], "durations": 1.0},
         "planner.waypoints: must be a matrix (list of rows), got shape (2,)"),
        ({"waypoints": W3.tolist()},
         "planner.durations: needs 3 segment durations (or limits = true)"),
        ({"waypoints": W3.tolist(), "durations": [1.0, 2.0]},
         "planner.durations: has 2 values but the 4 waypoints make 3 segments (give one "
         "duration, or one per segment)"),
        ({"waypoints": [[0.0, 1.0], [1.0, 2.0]], "durations": [1.0, 2.0, 3.0]},
         "planner.durations: has 3 values but the 2 waypoints make 1 segment (give one "
         "duration, or one per segment)"),
        # issue 19: a row of another length was "must be a number or an array of numbers"
        ({"waypoints": [[0.0, 1.0], [1.0, 2.0, 3.0], [0.0, 0.0]], "durations": 1.0},
         "planner.waypoints: row 1 has 3 values, expected 2 (the other rows have 2: one angle "
         "per joint)"),
        ({"waypoints": [[0.0] * 6, [1.0] * 5], "durations": 1.0, "model": "ur5e"},
         "planner.waypoints: row 1 has 5 values, expected 6 (the arm has 6 joints: one angle "
         "per joint)"),
        ({"waypoints": W3.tolist(), "durations": [1.0, 0.0, 1.0]},
         "planner.durations: must be > 0, got durations[1] = 0.0"),
        ({"waypoints": W3.tolist(), "limits": True},
         "planner.limits: limits = true needs the arm file (model) for its qd_max and qdd_max"),
        ({"waypoints": W3.tolist(), "limits": True, "durations": 1.0, "model": "ur5e"},
         "planner.limits: give durations or limits = true, not both"),
        ({"waypoints": W3.tolist(), "durations": 1.0, "mode": "via"},
         "planner.mode: must be one of 'through', 'stop', got 'via'"),
        ({"waypoints": [[0.0, 1.0], [1.0, 2.0]], "durations": 1.0, "model": "ur5e"},
         "planner.waypoints: rows have 2 values but the arm has 6 joints"),
    ],
)  # fmt: skip
def test_bad_planner_parameters_name_the_key(kwargs, message: str) -> None:
    with pytest.raises(ConfigError) as info:
        QuinticPlanner("planner", **kwargs)
    assert str(info.value) == message


# ------------------------------------------------------------------- CartesianLine


def _dh_position(q: np.ndarray) -> np.ndarray:
    """The flange position of the UR5e by the standard D-H product (REFERENCE.md §2)."""
    a = [0.0, -0.425, -0.3922, 0.0, 0.0, 0.0]
    d = [0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996]
    alpha = [np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0]
    T = np.eye(4)
    for th, ai, di, al in zip(q, a, d, alpha, strict=True):
        ct, st, ca, sa = np.cos(th), np.sin(th), np.cos(al), np.sin(al)
        T = T @ np.array(
            [[ct, -st * ca, st * sa, ai * ct], [st, ct * ca, -ct * sa, ai * st],
             [0.0, sa, ca, di], [0.0, 0.0, 0.0, 1.0]]
        )  # fmt: skip
    return T


Q_START = np.array([0.0, -1.57, 1.57, -1.57, -1.57, 0.0])


def test_the_line_is_straight_with_the_quintic_time_law_and_slerp() -> None:
    """At every tick: the flange of q (numpy D-H) is p0 + s(t) (p1 − p0) to 1e-9 m, the
    pose output is that point with the slerp orientation, and fk(q) is the pose output."""
    rpy = [np.pi, 0.2, 0.3]
    line = CartesianLine("line", q_start=Q_START, offset=[0.15, 0.1, -0.12], rpy=rpy,
                         duration=1.5, start=0.2)  # fmt: skip
    r = _run(line, 2.0, 1e-3)
    T0 = _dh_position(Q_START)
    p0, p1 = T0[:3, 3], T0[:3, 3] + [0.15, 0.1, -0.12]
    u = np.clip((r.time - 0.2) / 1.5, 0.0, 1.0)
    s = 10 * u**3 - 15 * u**4 + 6 * u**5
    want_p = p0 + s[:, None] * (p1 - p0)
    R = Slerp([0.0, 1.0], Rotation.from_matrix([T0[:3, :3], Rotation.from_euler("xyz", rpy)
                                                .as_matrix()]))(s).as_matrix()  # fmt: skip
    poses = pose_matrices(r["line.pose"])
    np.testing.assert_allclose(poses[:, :3, 3], want_p, atol=1e-12)
    np.testing.assert_allclose(poses[:, :3, :3], R, atol=1e-12)
    np.testing.assert_array_equal(poses[:, 3], np.broadcast_to([0.0, 0.0, 0.0, 1.0], (2001, 4)))
    fk_q = np.array([_dh_position(q) for q in r["line.q"]])
    np.testing.assert_allclose(fk_q[:, :3, 3], want_p, atol=1e-9)
    np.testing.assert_allclose(fk_q[:, :3, :3], R, atol=1e-9)
    assert np.abs(np.diff(r["line.q"], axis=0)).max() < 0.01  # one branch, no jumps


def test_line_joint_rates_are_the_derivatives_of_its_joints() -> None:
    """qd and qdd at the ticks are the exact joint rates: central differences of q (and
    qd) agree to O(h²); the derivative views continue them."""
    line = CartesianLine("line", q_start=Q_START, position=[-0.3, -0.2, 0.35], duration=1.0)
    r = _run(line, 1.0, 1e-3)
    h = 1e-3
    q, qd, qdd = r["line.q"], r["line.qd"], r["line.qdd"]
    np.testing.assert_allclose((q[2:] - q[:-2]) / (2 * h), qd[1:-1], atol=2e-5)
    np.testing.assert_allclose((qd[2:] - qd[:-2]) / (2 * h), qdd[1:-1], atol=5e-4)
    np.testing.assert_allclose(qd[[0, -1]], 0.0, atol=1e-9)
    got = _at(CartesianLine("line", q_start=Q_START, position=[-0.3, -0.2, 0.35],
                            duration=1.0), np.array([0.25, 0.5]))  # fmt: skip
    np.testing.assert_array_equal(got["dq"], got["qd"])
    np.testing.assert_array_equal(got["dqd"], got["qdd"])
    assert np.abs(got["dqdd"]).max() > 0.01


def test_a_line_out_of_reach_is_an_error_naming_the_block() -> None:
    with pytest.raises(ConfigError) as info:
        CartesianLine("line", q_start=Q_START, position=[2.0, 0.0, 0.3], duration=1.0)
    assert str(info.value).startswith("line: the line cannot be followed: sample ")


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({}, "line: give the target as position or as offset (one of them)"),
        ({"position": [0.1, 0.2, 0.3], "offset": [0.0, 0.0, 0.1]},
         "line: give the target as position or as offset (one of them)"),
        ({"offset": [0.1, 0.2]}, "line.offset: must be 3 numbers (x, y, z, m), got 2"),
        ({"offset": [0.0, 0.0, 0.1], "rpy": [0.1]},
         "line.rpy: must be 3 angles (roll, pitch, yaw, rad), got 1"),
        ({"offset": [0.0, 0.0, 0.1], "duration": 0.0}, "line.duration: must be > 0, got 0.0"),
    ],
)  # fmt: skip
def test_bad_line_parameters_name_the_key(kwargs, message: str) -> None:
    with pytest.raises(ConfigError) as info:
        CartesianLine("line", q_start=Q_START, **kwargs)
    assert str(info.value) == message


def test_a_plan_beyond_the_arm_files_limits_is_a_run_warning() -> None:
    """A 3 rad move in 0.3 s ran without a word (issue 19). The rest-to-rest quintic of
    amplitude A over T peaks at |qd| = 15 A / (8 T) and |qdd| = 10 A / (sqrt(3) T^2)."""
    q0 = [0.0, -1.57, 1.57, -1.57, -1.57, 0.0]
    q1 = [3.0, *q0[1:]]
    fast = QuinticPlanner("planner", waypoints=[q0, q1], durations=0.3, model="ur5e")
    (warning,) = fast.check_run(0.001)
    qd, qdd = 15 * 3.0 / (8 * 0.3), 10 * 3.0 / (np.sqrt(3) * 0.3**2)
    found = re.fullmatch(
        r"planner: the plan exceeds the joint limits of the arm file: joint 1 "
        r"\|qd\| (\S+) > qd_max 3.14 rad/s, \|qdd\| (\S+) > qdd_max 3.14 rad/s\^2 "
        r"\(longer durations, or limits = true for the shortest plan within them\)",
        warning,
    )
    assert found, warning
    assert float(found.group(1)) == pytest.approx(qd, rel=5e-3)
    assert float(found.group(2)) == pytest.approx(qdd, rel=5e-3)
    # 3 rad in 3 s: |qd| 1.875, |qdd| 1.92 rad/s^2, within pi
    assert (
        QuinticPlanner("p", waypoints=[q0, q1], durations=3.0, model="ur5e").check_run(1e-3) == []
    )
    # without an arm file there are no limits to check against
    assert QuinticPlanner("p", waypoints=[q0, q1], durations=0.3).check_run(1e-3) == []
