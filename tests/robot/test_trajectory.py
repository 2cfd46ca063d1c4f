"""Joint-space trajectories: boundary conditions, closed forms, the kernel, timing, errors.

References are independent of the planner's code: closed-form normalised profiles,
linear solves of the boundary conditions, scipy's PPoly and make_interp_spline,
finite differences and dense sampling (never the planner's own peak computation).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.interpolate import PPoly, make_interp_spline

from cosim.errors import CosimError, InputError
from cosim.robot import Arm
from cosim.robot.trajectory import (
    JointTrajectory,
    Limits,
    cubic,
    multi_segment,
    pp_eval,
    pp_eval_one,
    quintic,
    scurve,
    trapezoid,
)
from cosim.robot.trajectory._profiles import scurve_times

Q0 = np.array([0.0, -1.57, 0.0, -1.57, 0.0, 0.0])
QF = np.array([0.5, -1.2, 0.8, -1.2, 0.3, 0.0])
EXACT = 1e-12


@pytest.fixture(scope="module")
def arm(ur5e_path) -> Arm:
    return Arm.load(ur5e_path)


def _moves(seed: int, count: int, n: int = 6) -> list[tuple[np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(seed)
    return [(rng.uniform(-2, 2, n), rng.uniform(-2, 2, n)) for _ in range(count)]


def _random_limits(seed: int, n: int = 6) -> Limits:
    rng = np.random.default_rng(seed)
    return Limits.of(rng.uniform(0.5, 3.0, n), rng.uniform(0.5, 6.0, n))


def _dense(traj: JointTrajectory, m: int = 200_001):
    t = np.linspace(0.0, traj.duration, m)
    return (t, *traj.sample(t))


# ---------------------------------------------------------------------- the kernel


def test_kernel_matches_scipy_ppoly_with_derivatives():
    rng = np.random.default_rng(0)
    S, n = 7, 4
    breaks = np.concatenate(([0.0], np.cumsum(rng.uniform(0.1, 1.0, S))))
    coefs = rng.normal(size=(S, 6, n))
    traj = JointTrajectory(breaks, coefs)
    # scipy: descending powers, shape (K, S, n); converted here, not by the planner
    ref = PPoly(coefs[:, ::-1, :].transpose(1, 0, 2), breaks)
    t = np.concatenate((rng.uniform(0.0, breaks[-1], 500), breaks))  # unsorted, on breaks
    q, qd, qdd = traj.sample(t)
    np.testing.assert_allclose(q, ref(t), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(qd, ref(t, 1), rtol=1e-12, atol=1e-11)
    np.testing.assert_allclose(qdd, ref(t, 2), rtol=1e-12, atol=1e-10)
    # the raw kernels agree with sample() and with each other
    out = np.empty((3, t.size, n))
    pp_eval(traj.breaks, traj.coefs, t, out[0], out[1], out[2])
    np.testing.assert_array_equal(out[0], q)
    one = np.empty((3, n))
    pp_eval_one(traj.breaks, traj.coefs, float(t[3]), one[0], one[1], one[2])
    np.testing.assert_array_equal(one, out[:, 3])


def test_sample_into_preallocated_outputs():
    traj = quintic(Q0, QF, 1.5)
    t = np.linspace(-0.5, 2.0, 77)
    out = np.full((3, 77, 6), np.nan)
    got = traj.sample(t, out=(out[0], out[1], out[2]))
    assert got[0] is out[0] or np.shares_memory(got[0], out)
    for a, b in zip(out, traj.sample(t), strict=True):
        np.testing.assert_array_equal(a, b)
    with pytest.raises(InputError, match="out"):
        traj.sample(t, out=(out[0], out[0], out[1]))
    with pytest.raises(InputError, match="out"):
        traj.sample(t, out=(out[0], out[1], np.empty((77, 5))))


def test_lower_degree_coefficients_are_padded_and_scalar_t_gives_vectors():
    traj = JointTrajectory([0.0, 2.0], [[[1.0, 2.0], [3.0, 4.0]]])  # K = 2: linear pieces
    assert traj.coefs.shape == (1, 6, 2)
    assert traj.degree == 1
    q, qd, qdd = traj.sample(0.5)
    assert q.shape == qd.shape == qdd.shape == (2,)
    np.testing.assert_allclose(q, [1.0 + 3.0 * 0.5, 2.0 + 4.0 * 0.5], rtol=0, atol=EXACT)
    np.testing.assert_allclose(qd, [3.0, 4.0], rtol=0, atol=EXACT)
    np.testing.assert_array_equal(qdd, [0.0, 0.0])


def test_holds_the_end_state_outside_the_duration():
    traj = quintic(Q0, QF, 1.5, qdf=np.full(6, 0.1))
    q, qd, qdd = traj.sample(np.array([-3.0, -1e-9, 1.5 + 1e-9, 10.0]))
    np.testing.assert_allclose(q[:2], np.tile(Q0, (2, 1)), rtol=0, atol=EXACT)
    np.testing.assert_allclose(q[2:], np.tile(QF, (2, 1)), rtol=0, atol=1e-9)
    assert not qd.any()
    assert not qdd.any()
    # inside, the end velocity is the prescribed one: the hold is a deliberate step
    np.testing.assert_allclose(traj.sample(1.5)[1], 0.1, rtol=0, atol=EXACT)


def test_derivatives_match_finite_differences():
    traj = multi_segment([Q0, QF, Q0 + 0.4, QF], [1.0, 0.7, 1.3], mode="through")
    t = np.linspace(0.05, traj.duration - 0.05, 301)
    h = 1e-5
    q_p, qd_p, _ = traj.sample(t + h)
    q_m, qd_m, _ = traj.sample(t - h)
    _, qd, qdd = traj.sample(t)
    np.testing.assert_allclose((q_p - q_m) / (2 * h), qd, rtol=0, atol=1e-8)
    np.testing.assert_allclose((qd_p - qd_m) / (2 * h), qdd, rtol=0, atol=1e-7)


def test_peaks_and_to_ppoly_agree_with_dense_sampling():
    traj = multi_segment([Q0, QF, Q0 + 0.4, QF], [1.0, 0.7, 1.3], mode="through")
    _, _, qd, qdd = _dense(traj, 400_001)
    v, a = traj.peaks()
    np.testing.assert_allclose(v, np.abs(qd).max(axis=0), rtol=1e-9)
    np.testing.assert_allclose(a, np.abs(qdd).max(axis=0), rtol=1e-6)
    assert np.all(v >= np.abs(qd).max(axis=0))
    pp = traj.to_ppoly()
    t = np.linspace(0, traj.duration, 333)
    np.testing.assert_allclose(pp(t), traj.sample(t)[0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(pp(t, 2), traj.sample(t)[2], rtol=0, atol=1e-9)


# ---------------------------------------------------------------------- closed forms


def test_quintic_rest_to_rest_is_the_textbook_polynomial():
    T = 1.7
    traj = quintic(Q0, QF, T)
    t = np.random.default_rng(1).uniform(0, T, 200)
    u = (t / T)[:, None]
    h = QF - Q0
    np.testing.assert_allclose(
        traj.sample(t)[0], Q0 + h * (10 * u**3 - 15 * u**4 + 6 * u**5), rtol=0, atol=EXACT
    )
    np.testing.assert_allclose(
        traj.sample(t)[1], h * (30 * u**2 - 60 * u**3 + 30 * u**4) / T, rtol=0, atol=EXACT
    )
    np.testing.assert_allclose(
        traj.sample(t)[2], h * (60 * u - 180 * u**2 + 120 * u**3) / T**2, rtol=0, atol=EXACT
    )


def test_quintic_with_boundary_states_solves_the_six_conditions():
    rng = np.random.default_rng(2)
    T = 1.3
    v0, vf, a0, af = rng.normal(size=(4, 6))
    traj = quintic(Q0, QF, T, qd0=v0, qdf=vf, qdd0=a0, qddf=af)
    # independent: solve the 6x6 boundary-condition system for every joint
    rows = []
    for tt in (0.0, T):
        rows.append([tt**k for k in range(6)])
        rows.append([k * tt ** (k - 1) if k >= 1 else 0.0 for k in range(6)])
        rows.append([k * (k - 1) * tt ** (k - 2) if k >= 2 else 0.0 for k in range(6)])
    M = np.array(rows)
    rhs = np.stack([Q0, v0, a0, QF, vf, af])
    c = np.linalg.solve(M, rhs)
    np.testing.assert_allclose(traj.coefs[0], c, rtol=1e-12, atol=1e-12)
    for tt, want in ((0.0, (Q0, v0, a0)), (T, (QF, vf, af))):
        for got, w in zip(traj.sample(tt), want, strict=True):
            np.testing.assert_allclose(got, w, rtol=0, atol=EXACT)


def test_cubic_is_3u2_minus_2u3_with_given_velocities_met():
    T = 2.0
    traj = cubic(Q0, QF, T)
    t = np.linspace(0, T, 101)
    u = (t / T)[:, None]
    np.testing.assert_allclose(
        traj.sample(t)[0], Q0 + (QF - Q0) * (3 * u**2 - 2 * u**3), rtol=0, atol=EXACT
    )
    v0, vf = np.full(6, 0.2), np.full(6, -0.1)
    tv = cubic(Q0, QF, T, qd0=v0, qdf=vf)
    for tt, qw, vw in ((0.0, Q0, v0), (T, QF, vf)):
        q, qd, _ = tv.sample(tt)
        np.testing.assert_allclose(q, qw, rtol=0, atol=EXACT)
        np.testing.assert_allclose(qd, vw, rtol=0, atol=EXACT)


def test_trapezoid_closed_form_and_breaks():
    T, beta = 2.0, 0.25
    traj = trapezoid(Q0, QF, T, blend=beta)
    tb = beta * T
    np.testing.assert_allclose(traj.breaks, [0.0, tb, T - tb, T], rtol=0, atol=EXACT)
    h = QF - Q0
    V = h / (T - tb)
    a = V / tb
    t = np.array([0.3 * tb, 0.5 * T, T - 0.3 * tb])
    q, qd, qdd = traj.sample(t)
    np.testing.assert_allclose(q[0], Q0 + 0.5 * a * t[0] ** 2, rtol=0, atol=EXACT)
    np.testing.assert_allclose(q[1], Q0 + h / 2, rtol=0, atol=EXACT)  # symmetric
    np.testing.assert_allclose(qd[1], V, rtol=0, atol=EXACT)
    np.testing.assert_allclose(q[2], QF - 0.5 * a * (T - t[2]) ** 2, rtol=0, atol=EXACT)
    np.testing.assert_allclose(qdd, [a, 0 * a, -a], rtol=0, atol=EXACT)


@pytest.mark.parametrize(
    ("make", "q_end", "check_qdd"),
    [
        (lambda: quintic(Q0, QF, 1.2), QF, True),
        (lambda: cubic(Q0, QF, 1.2), QF, False),
        (lambda: trapezoid(Q0, QF, 1.2), QF, False),
        (lambda: scurve(Q0, QF, 1.2), QF, True),
        (lambda: multi_segment([Q0, QF, Q0], [1.0, 1.5], mode="stop"), Q0, True),
        (lambda: multi_segment([Q0, QF, Q0 + 0.2], [1.0, 1.5], mode="through"), Q0 + 0.2, True),
        (lambda: multi_segment([Q0, QF, Q0], None, limits=(1, 2), profile="scurve"), Q0, True),
    ],
)
def test_rest_to_rest_boundary_conditions_are_exact(make, q_end, check_qdd):
    traj = make()
    for tt, qw in ((0.0, Q0), (traj.duration, q_end)):
        q, qd, qdd = traj.sample(tt)
        np.testing.assert_allclose(q, qw, rtol=0, atol=EXACT)
        np.testing.assert_allclose(qd, 0.0, rtol=0, atol=EXACT)
        if check_qdd:
            np.testing.assert_allclose(qdd, 0.0, rtol=0, atol=EXACT)


def test_single_moves_are_synchronised_straight_lines_in_joint_space():
    for make in (quintic, cubic, trapezoid, scurve):
        traj = make(Q0, QF, None, limits=(1.0, 2.0))
        t = np.linspace(0, traj.duration, 57)
        q = traj.sample(t)[0]
        h = QF - Q0
        moving = np.abs(h) > 0
        ratio = (q[:, moving] - Q0[moving]) / h[moving]  # s(t), the same for every joint
        np.testing.assert_allclose(ratio, np.tile(ratio[:, :1], (1, moving.sum())), atol=1e-12)
        np.testing.assert_allclose(q[:, ~moving], np.tile(Q0[~moving], (57, 1)), atol=0)


# ---------------------------------------------------------------------- kinks and steps


def _one_sided(traj: JointTrajectory, tk: float, d: float = 1e-6):
    """Left/right difference quotients of qd at tk and qdd just left/right of tk."""
    (qd_l, qd_0, qd_r) = traj.sample(np.array([tk - d, tk, tk + d]))[1]
    slope_left = (qd_0 - qd_l) / d
    slope_right = (qd_r - qd_0) / d
    qdd_l, qdd_r = traj.sample(np.array([tk - d, tk + d]))[2]
    return slope_left, slope_right, qdd_l, qdd_r


def test_trapezoid_has_velocity_kinks_and_acceleration_steps_the_quintic_has_not():
    T = 2.0
    trap = trapezoid(Q0, QF, T)
    quin = quintic(Q0, QF, T)
    h = QF - Q0
    a = h / ((T - T / 3) * T / 3)  # the blend acceleration for β = 1/3
    j = int(np.argmax(np.abs(h)))
    for tk in trap.breaks:  # 0, t_b, T - t_b, T
        sl, sr, al, ar = _one_sided(trap, tk)
        # the velocity's slope jumps by the full blend acceleration ...
        assert abs(sr[j] - sl[j]) == pytest.approx(abs(a[j]), rel=1e-4)
        # ... and so does the acceleration itself
        assert abs(ar[j] - al[j]) == pytest.approx(abs(a[j]), rel=1e-9)
        sl, sr, al, ar = _one_sided(quin, tk)
        assert abs(sr[j] - sl[j]) < 1e-4 * abs(a[j])
        assert abs(ar[j] - al[j]) < 1e-4 * abs(a[j])
    # the cubic steps its acceleration at both ends, the S-curve does not
    cub, s = cubic(Q0, QF, T), scurve(Q0, QF, T)
    for tk in (0.0, T):
        _, _, al, ar = _one_sided(cub, tk)
        assert abs(ar[j] - al[j]) == pytest.approx(6 * abs(h[j]) / T**2, rel=1e-5)
    for tk in s.breaks:
        _, _, al, ar = _one_sided(s, tk)
        assert abs(ar[j] - al[j]) < 1e-4 * abs(a[j])


# ---------------------------------------------------------------------- automatic timing


def _assert_within_and_tight(traj: JointTrajectory, lim: Limits, tight: bool = True) -> None:
    _, _, qd, qdd = _dense(traj)
    vmax = np.abs(qd).max(axis=0)
    amax = np.abs(qdd).max(axis=0)
    assert np.all(vmax <= lim.qd_max * (1 + 1e-9))
    assert np.all(amax <= lim.qdd_max * (1 + 1e-9))
    if tight:
        ratio = max(np.max(vmax / lim.qd_max), np.max(amax / lim.qdd_max))
        assert ratio >= 0.99


@pytest.mark.parametrize("make", [quintic, cubic, trapezoid, scurve])
def test_minimum_time_respects_limits_and_is_tight(make, arm):
    for k, (q0, qf) in enumerate(_moves(10, 6)):
        lim = Limits.from_arm(arm) if k % 2 == 0 else _random_limits(k)
        traj = make(q0, qf, None, limits=lim)
        _assert_within_and_tight(traj, lim)
        np.testing.assert_allclose(traj.sample(traj.duration)[0], qf, rtol=0, atol=EXACT)


@pytest.mark.parametrize("make", [quintic, cubic])
def test_minimum_time_is_minimal_for_the_shape(make):
    lim = _random_limits(3)
    for q0, qf in _moves(11, 4):
        traj = make(q0, qf, None, limits=lim)
        faster = make(q0, qf, 0.99 * traj.duration)
        _, _, qd, qdd = _dense(faster, 20_001)
        over = np.any(np.abs(qd).max(0) > lim.qd_max) or np.any(np.abs(qdd).max(0) > lim.qdd_max)
        assert over


def test_trapezoid_minimum_time_reaches_both_limits_when_it_cruises():
    q0, qf = np.zeros(3), np.array([3.0, 1.0, -0.5])
    lim = Limits.of([1.0, 1.0, 1.0], [4.0, 4.0, 4.0])
    traj = trapezoid(q0, qf, None, limits=lim)
    # closed form for a single joint: T = h/v + v/a when it cruises (h >= v²/a)
    assert traj.duration == pytest.approx(3.0 / 1.0 + 1.0 / 4.0, rel=1e-12)
    _, _, qd, qdd = _dense(traj)
    assert np.abs(qd[:, 0]).max() == pytest.approx(1.0, rel=1e-9)
    assert np.abs(qdd[:, 0]).max() == pytest.approx(4.0, rel=1e-9)
    # short move: triangular, T = 2 sqrt(h/a)
    tri = trapezoid(q0, qf * 0.05, None, limits=lim)
    assert tri.duration == pytest.approx(2 * math.sqrt(0.15 / 4.0), rel=1e-12)


def test_scurve_with_jerk_limit_respects_and_reaches_a_limit():
    rng = np.random.default_rng(5)
    for k in range(6):
        q0, qf = rng.uniform(-2, 2, (2, 6))
        j_max = rng.uniform(2.0, 40.0, 6)
        lim = Limits.of(rng.uniform(0.5, 3.0, 6), rng.uniform(0.5, 6.0, 6), j_max)
        traj = scurve(q0, qf, None, limits=lim)
        t, _, qd, qdd = _dense(traj)
        dt = t[1] - t[0]
        jerk = np.abs(np.diff(qdd, axis=0)).max(axis=0) / dt  # piecewise-constant jerk
        vr = np.abs(qd).max(0) / lim.qd_max
        ar = np.abs(qdd).max(0) / lim.qdd_max
        jr = jerk / j_max
        assert np.all(vr <= 1 + 1e-9), k
        assert np.all(ar <= 1 + 1e-9), k
        assert np.all(jr <= 1 + 1e-6), k
        assert max(vr.max(), ar.max(), jr.max()) >= 0.99, k
        np.testing.assert_allclose(traj.sample(traj.duration)[0], qf, rtol=0, atol=EXACT)


def _scurve_optimum(A: float, B: float, C: float) -> float:
    """min c + d + e  s.t.  c >= A, c d >= B, c d e >= C, e <= d, d + e <= c  (SLSQP,
    several starts): the shortest double-S with cruise c = T - t_a, d = t_a - t_j, e = t_j."""
    from scipy.optimize import minimize

    cons = [
        {"type": "ineq", "fun": lambda x: x[0] - A},
        {"type": "ineq", "fun": lambda x: x[0] * x[1] - B},
        {"type": "ineq", "fun": lambda x: x[0] * x[1] * x[2] - C},
        {"type": "ineq", "fun": lambda x: x[1] - x[2]},
        {"type": "ineq", "fun": lambda x: x[0] - x[1] - x[2]},
    ]
    rng = np.random.default_rng(0)
    best = np.inf
    for _ in range(6):
        x0 = rng.uniform(0.1, 3, 3) * max(A, math.sqrt(B), C ** (1 / 3))
        r = minimize(np.sum, x0, constraints=cons, method="SLSQP", options={"ftol": 1e-13})
        if r.success and all(c["fun"](r.x) > -1e-9 for c in cons):
            best = min(best, r.fun)
    return best


def test_scurve_timing_is_the_constrained_optimum_in_every_regime():
    rng = np.random.default_rng(1)
    regimes = set()
    for _ in range(12):
        A, B, C = 10 ** rng.uniform(-1, 1), 10 ** rng.uniform(-2, 1), 10 ** rng.uniform(-3, 1)
        total, ta, tj = scurve_times(A, B, C, 0.25)
        assert total == pytest.approx(_scurve_optimum(A, B, C), rel=1e-7)
        regimes.add((total - 2 * ta > 1e-12, ta - 2 * tj > 1e-12))  # (cruises, holds accel)
    assert len(regimes) == 4


def test_quintic_with_boundary_velocity_minimum_time_is_tight():
    lim = Limits.of(np.full(6, 2.0), np.full(6, 4.0))
    v0 = np.array([0.5, -0.3, 0.0, 1.0, 0.0, 0.2])
    traj = quintic(Q0, QF, None, limits=lim, qd0=v0)
    _assert_within_and_tight(traj, lim)
    np.testing.assert_allclose(traj.sample(0.0)[1], v0, rtol=0, atol=EXACT)
    np.testing.assert_allclose(traj.sample(traj.duration)[0], QF, rtol=0, atol=EXACT)


def test_limits_from_arm_model_tuple_and_limits_agree(arm):
    a = quintic(Q0, QF, None, limits=arm).duration
    b = quintic(Q0, QF, None, limits=arm.model).duration
    c = quintic(Q0, QF, None, limits=(arm.model.qd_max, arm.model.qdd_max)).duration
    d = quintic(Q0, QF, None, limits=Limits.of(math.pi, math.pi, n=6)).duration
    assert a == b == c == d
    # the UR5e file gives pi rad/s and pi rad/s²: closed form of the limiting joint
    h = np.abs(QF - Q0).max()
    assert a == pytest.approx(max(15 / 8 * h / math.pi, math.sqrt(10 / math.sqrt(3) * h / math.pi)))


def test_zero_move_with_minimum_time_is_a_hold():
    traj = quintic(Q0, Q0, None, limits=(1.0, 1.0))
    assert traj.duration == 0.0
    q, qd, _ = traj.sample(np.array([-1.0, 0.0, 1.0]))
    np.testing.assert_array_equal(q, np.tile(Q0, (3, 1)))
    assert not qd.any()


# ---------------------------------------------------------------------- multi-segment


def test_stop_mode_stops_at_each_via_point_and_each_segment_is_tight():
    W = np.array([Q0, QF, Q0 + 0.3, QF - 0.2])
    lim = _random_limits(7)
    traj = multi_segment(W, None, limits=lim, mode="stop")
    assert traj.waypoint_times.shape == (4,)
    for k, tk in enumerate(traj.waypoint_times):
        q, qd, qdd = traj.sample(tk)
        np.testing.assert_allclose(q, W[k], rtol=0, atol=EXACT)
        np.testing.assert_allclose(qd, 0.0, rtol=0, atol=EXACT)
        np.testing.assert_allclose(qdd, 0.0, rtol=0, atol=EXACT)
    for k in range(3):  # every segment is a minimum-time move of its own
        t = np.linspace(traj.waypoint_times[k], traj.waypoint_times[k + 1], 50_001)
        _, qd, qdd = traj.sample(t)
        r = max(np.max(np.abs(qd).max(0) / lim.qd_max), np.max(np.abs(qdd).max(0) / lim.qdd_max))
        assert 0.99 <= r <= 1 + 1e-9


def test_through_mode_is_the_c4_quintic_spline_of_scipy():
    W = np.array([Q0, QF, Q0 + 0.3, QF - 0.2, Q0])
    T = np.array([1.0, 0.6, 1.4, 0.9])
    traj = multi_segment(W, T, mode="through")
    x = np.concatenate(([0.0], np.cumsum(T)))
    zero = np.zeros(6)
    ref = make_interp_spline(x, W, k=5, bc_type=([(1, zero), (2, zero)], [(1, zero), (2, zero)]))
    t = np.linspace(0, x[-1], 2001)
    q, qd, qdd = traj.sample(t)
    np.testing.assert_allclose(q, ref(t), rtol=0, atol=1e-10)
    np.testing.assert_allclose(qd, ref(t, 1), rtol=0, atol=1e-9)
    np.testing.assert_allclose(qdd, ref(t, 2), rtol=0, atol=1e-8)
    np.testing.assert_allclose(traj.waypoint_times, x, rtol=0, atol=EXACT)


def test_through_mode_passes_via_points_with_continuous_velocity_and_acceleration():
    W = np.array([Q0, QF, Q0 + 0.3, QF - 0.2])
    lim = _random_limits(8)
    traj = multi_segment(W, None, limits=lim, mode="through")
    _assert_within_and_tight(traj, lim)
    d = 1e-7
    for k, tk in enumerate(traj.waypoint_times):
        q, qd, qdd = traj.sample(np.array([tk - d, tk, tk + d]))
        np.testing.assert_allclose(q[1], W[k], rtol=0, atol=EXACT)
        if 0 < k < 3:
            assert np.abs(qd[1]).max() > 1e-3  # it does not stop there
            np.testing.assert_allclose(qd[0], qd[2], rtol=0, atol=1e-5)
            np.testing.assert_allclose(qdd[0], qdd[2], rtol=0, atol=1e-5)


# ---------------------------------------------------------------------- bad input


def test_concatenate_checks_that_each_part_starts_where_the_previous_ends():
    """The docstring said so and nothing checked it: a gap would have been a jump."""
    from cosim.robot.trajectory._pp import concatenate

    a = quintic([0.0, 0.0], [1.0, 2.0], 1.0)
    b = quintic([1.0, 2.0], [0.5, 0.0], 2.0)
    joined = concatenate([a, b], "two")
    assert joined.duration == 3.0
    np.testing.assert_array_equal(joined.waypoint_times, [0.0, 1.0, 3.0])
    np.testing.assert_allclose(joined.sample(1.5)[0], b.sample(0.5)[0], rtol=0, atol=1e-15)
    gap = quintic([1.0, 2.5], [0.5, 0.0], 2.0)
    with pytest.raises(
        InputError,
        match=r"^parts\[1\]: starts 0.5 rad from where parts\[0\] ends \(joint 2\); each part",
    ):
        concatenate([a, gap], "gap")
    with pytest.raises(InputError, match=r"^parts\[1\]: has 1 joints, parts\[0\] has 2$"):
        concatenate([a, quintic([1.0], [0.0], 1.0)], "n")
    with pytest.raises(InputError, match=r"^parts: needs at least one trajectory$"):
        concatenate([], "none")


def test_joints_are_numbered_from_1_in_messages():
    with pytest.raises(InputError, match=r"^limits: joint 2 moves but has no finite qdd_max"):
        trapezoid([0, 0], [0, 1], None, limits=([1.0, 1.0], [1.0, np.inf]))
    with pytest.raises(InputError, match=r"^qd0: joint 2 value 2 exceeds qd_max 1$"):
        quintic([0, 1], [3, 2], None, limits=(1.0, 1.0), qd0=[0.5, 2.0])


@pytest.mark.parametrize(
    ("call", "words"),
    [
        (lambda: quintic([0, 1], [0, 1, 2]), "qf"),
        (lambda: quintic([0, np.nan], [0, 1]), "q0"),
        (lambda: quintic([0, 1], [1, 2], duration=-1.0), "duration"),
        (lambda: quintic([0, 1], [1, 2], duration=None), "duration"),
        (lambda: quintic([0, 1], [1, 2], None, limits=(np.ones(3), np.ones(3))), "limits"),
        (lambda: quintic([0, 1], [1, 2], None, limits="fast"), "limits"),
        (lambda: quintic([0, 1], [1, 2], None, limits=(1.0, -1.0)), "qdd_max"),
        (lambda: quintic([0, 1], [1, 2], None, limits=(np.inf, np.inf)), "limits"),
        (lambda: quintic([0, 1], [3, 2], 0.1, limits=(1.0, 1.0)), "duration"),
        (lambda: quintic([0, 1], [3, 2], None, limits=(1.0, 1.0), qd0=[2.0, 0]), "qd0"),
        (lambda: cubic([0], [1], 0.5, limits=(1.0, 1.0)), "duration"),
        (lambda: trapezoid([0], [1], 1.0, blend=0.7), "blend"),
        (lambda: trapezoid([0], [1], None, limits=(1.0, np.inf)), "qdd_max"),
        (lambda: scurve([0], [1], 1.0, smoothing=0.0), "smoothing"),
        (lambda: multi_segment([[0, 1]], [1.0]), "waypoints"),
        (lambda: multi_segment([[0, 1], [1, 1]], [1.0, 2.0]), "durations"),
        (lambda: multi_segment([[0, 1], [1, 1]], None), "durations"),
        (lambda: multi_segment([[0, 1], [1, 1]], 1.0, mode="fly"), "mode"),
        (lambda: multi_segment([[0, 1], [1, 1]], 1.0, profile="sine"), "profile"),
        (lambda: multi_segment([[0], [1]], 1.0, mode="through", profile="cubic"), "profile"),
        (lambda: multi_segment([[0], [1], [1]], None, limits=(1, 1), mode="through"), "equal"),
        (lambda: quintic([0], [1], 1.0).sample([0.0, np.nan]), "t"),
        (lambda: quintic([0], [1], 1.0).sample(np.zeros((2, 2))), "t"),
        (lambda: JointTrajectory([0.0, 1.0], np.zeros((1, 7, 2))), "coefs"),
        (lambda: JointTrajectory([0.0, -1.0], np.zeros((1, 6, 2))), "breaks"),
    ],
)
def test_bad_input_raises_a_typed_one_line_error(call, words):
    with pytest.raises(InputError) as info:
        call()
    assert isinstance(info.value, CosimError)
    msg = str(info.value)
    assert words in msg
    assert "\n" not in msg
