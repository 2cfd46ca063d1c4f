"""ArmDynamics, InverseDynamics, ForwardKinematics: each against an independent reference.

* energy: T + V (from the link velocities, :func:`cosim.robot.dynamics.energy`) changes by
  exactly the work of the held torques, Σ τ_kᵀ (q_{k+1} − q_k), for a friction-free arm;
* trajectories: scipy's solve_ivp at tight tolerance on the public forward dynamics, and
  the robot package's own RK4 (:func:`~cosim.robot.dynamics.integrate_rk4`);
* accelerations and torques: recursive Newton–Euler against CRBA + Cholesky (two
  algorithms), the payload against the Jacobian transpose of its weight;
* poses: a numpy product of the standard D-H matrices written here from REFERENCE.md;
* no allocation per tick, measured with numba's allocation counters.
"""

from __future__ import annotations

import re

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from cosim.blocks import (
    ArmDynamics,
    Constant,
    ForwardKinematics,
    Gain,
    InverseDynamics,
    Ramp,
    Sine,
    Sum,
)
from cosim.blocks.arm import mass_diagonal, pose_matrices, pose_positions
from cosim.core.diagram import Diagram
from cosim.core.master import Run, simulate
from cosim.errors import ConfigError
from cosim.robot import dynamics as dyn
from cosim.robot.kinematics import jacobian
from cosim.robot.model import load_arm_model

Q0 = np.array([0.3, -1.2, 1.1, -1.4, -1.4, 0.5])
UR5E = load_arm_model("ur5e")
MOTORS = load_arm_model("ur5e_motors")


def _dh(q: np.ndarray) -> np.ndarray:
    """Base->flange of the UR5e by the standard D-H product (REFERENCE.md §2 table)."""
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


def _open_loop(tau_source, arm: ArmDynamics, t_end: float, dt: float, **kw: object):
    d = Diagram("arm").add(tau_source, arm)
    d.connect(f"{tau_source.name}.y -> {arm.name}.tau")
    return simulate(d, t_end, dt, engine="interpreted", **kw)  # type: ignore[arg-type]


def _sine_torques() -> Sine:
    return Sine("tau", amplitude=[8.0, 10.0, 6.0, 1.0, 0.8, 0.5],
                frequency=[0.7, 1.1, 1.3, 1.7, 2.3, 2.9], phase=0.4)  # fmt: skip


# ------------------------------------------------------------------- energy and motion


def test_energy_change_equals_the_work_of_the_held_torques() -> None:
    """Friction-free (the motor file with motors = false): E_k − E_0 = Σ_{j<k} τ_jᵀ Δq_j,
    exact in continuous time for a torque held over each step; RK4 at 0.25 ms meets it to
    1e-6 relative (measured 2e-10), and the error falls at fourth order in the sub-step."""
    errors = []
    for substeps in (2, 4):
        arm = ArmDynamics("arm", model="ur5e_motors", q0=Q0, motors=False, substeps=substeps)
        r = _open_loop(_sine_torques(), arm, 2.0, 1e-3)
        q, qd, tau = r["arm.q"], r["arm.qd"], r["tau.y"]
        E = dyn.energy(UR5E, q, qd, motors=False).total
        dq = np.diff(q, axis=0)
        work = np.concatenate([[0.0], np.cumsum(np.einsum("kj,kj->k", tau[:-1], dq))])
        assert np.ptp(E) > 5.0  # the torques do work: tens of joules in and out
        errors.append(np.max(np.abs((E - E[0]) - work)) / np.max(np.abs(work)))
    assert errors[1] < 1e-6
    assert 10.0 < errors[0] / errors[1] < 25.0  # 2⁴ = 16


def test_free_fall_matches_solve_ivp_and_the_robot_rk4() -> None:
    """From rest, zero torque: the block's RK4 (2 sub-steps of 0.5 ms) against
    integrate_rk4 at 0.5 ms and against DOP853 at rtol 1e-12 on forward_dynamics."""
    dt, n_ticks = 1e-3, 800
    arm = ArmDynamics("arm", q0=Q0, substeps=2)
    r = _open_loop(Constant("tau", value=[0.0] * 6), arm, n_ticks * dt, dt)
    Q, QD = dyn.integrate_rk4(UR5E, Q0, np.zeros(6), np.zeros(6), dt / 2, 2 * n_ticks)
    np.testing.assert_allclose(r["arm.q"], Q[::2], rtol=0, atol=1e-12)
    np.testing.assert_allclose(r["arm.qd"], QD[::2], rtol=0, atol=1e-11)

    def f(t: float, x: np.ndarray) -> np.ndarray:
        return np.concatenate([x[6:], dyn.forward_dynamics(UR5E, x[:6], x[6:], np.zeros(6))])

    sol = solve_ivp(f, (0.0, n_ticks * dt), np.concatenate([Q0, np.zeros(6)]), method="DOP853",
                    t_eval=r.time, rtol=1e-12, atol=1e-12)  # fmt: skip
    assert np.ptp(r["arm.q"], axis=0).max() > 0.5  # it really falls
    np.testing.assert_allclose(r["arm.q"], sol.y[:6].T, rtol=0, atol=1e-8)
    np.testing.assert_allclose(r["arm.qd"], sol.y[6:].T, rtol=0, atol=1e-7)


def test_motors_add_the_armature_and_the_friction_of_the_motor_file() -> None:
    """Under sine torques with motors = true the block follows DOP853 on forward_dynamics
    with the motor terms; without, it follows the rigid arm (the runs differ)."""
    dt = 1e-3
    runs = {}
    for motors in (True, False):
        arm = ArmDynamics("arm", model="ur5e_motors", q0=Q0, motors=motors, substeps=4)
        r = _open_loop(_sine_torques(), arm, 1.0, dt)
        x = np.concatenate([Q0, np.zeros(6)])
        ref = [x[:6]]
        for k in range(len(r.time) - 1):  # step by step: the torque is held over each tick
            tau = r["tau.y"][k]

            def f(t: float, x: np.ndarray, tau: np.ndarray = tau, m: bool = motors) -> np.ndarray:
                return np.concatenate(
                    [x[6:], dyn.forward_dynamics(MOTORS, x[:6], x[6:], tau, motors=m)]
                )

            x = solve_ivp(f, (0.0, dt), x, method="DOP853", rtol=1e-11, atol=1e-12).y[:, -1]
            ref.append(x[:6])
        np.testing.assert_allclose(r["arm.q"], np.array(ref), rtol=0, atol=5e-8)
        runs[motors] = r["arm.q"]
    assert np.max(np.abs(runs[True] - runs[False])) > 0.1


def test_linear_extrapolation_follows_a_torque_ramp() -> None:
    """A ramp torque (exact slope from the Ramp block): extrapolated, the block integrates
    the ramp itself (DOP853 on τ(t) to 1e-9); held, it lags by O(dt)."""
    slope = np.array([4.0, 6.0, 3.0, 0.4, 0.3, 0.2])
    dt = 1e-3

    def f(t: float, x: np.ndarray) -> np.ndarray:
        return np.concatenate([x[6:], dyn.forward_dynamics(UR5E, x[:6], x[6:], slope * t)])

    errors = {}
    for mode in ("linear", "hold"):
        arm = ArmDynamics("arm", q0=Q0, substeps=2)
        r = _open_loop(Ramp("tau", slope=slope), arm, 0.5, dt, extrapolation=mode)
        sol = solve_ivp(f, (0.0, 0.5), np.concatenate([Q0, np.zeros(6)]), method="DOP853",
                        t_eval=r.time, rtol=1e-12, atol=1e-12)  # fmt: skip
        errors[mode] = np.max(np.abs(r["arm.q"] - sol.y[:6].T))
    assert errors["linear"] < 1e-9
    assert errors["hold"] > 100 * errors["linear"]


def test_qdd_is_the_forward_dynamics_of_the_tick() -> None:
    """Every tick's qdd solves RNEA(q, qd, qdd) = tau (inverse dynamics, another algorithm
    than the block's CRBA + Cholesky), with the motor terms."""
    arm = ArmDynamics("arm", model="ur5e_motors", q0=Q0)
    r = _open_loop(_sine_torques(), arm, 0.5, 1e-3)
    tau = dyn.inverse_dynamics(MOTORS, r["arm.q"], r["arm.qd"], r["arm.qdd"])
    np.testing.assert_allclose(tau, r["tau.y"], rtol=0, atol=1e-10)
    assert np.ptp(r["arm.qdd"], axis=0).min() > 0.1


def test_pose_is_the_dh_product_of_q() -> None:
    arm = ArmDynamics("arm", q0=Q0)
    r = _open_loop(_sine_torques(), arm, 0.3, 1e-3)
    T = pose_matrices(r["arm.pose"])
    assert T.shape == (len(r.time), 4, 4)
    for k in (0, 100, 300):
        np.testing.assert_allclose(T[k], _dh(r["arm.q"][k]), rtol=0, atol=1e-14)
    np.testing.assert_array_equal(pose_positions(r["arm.pose"]), T[:, :3, 3])
    np.testing.assert_array_equal(r["arm.pose"][:, [3, 7, 11]], T[:, :3, 3])


def test_zero_pose_flange_is_the_reference_value() -> None:
    r = _open_loop(Constant("tau", value=[0.0] * 6), ArmDynamics("arm", gravity=[0, 0, 0]),
                   0.01, 1e-3)  # fmt: skip
    np.testing.assert_allclose(pose_positions(r["arm.pose"][0]), [-0.8172, -0.2329, 0.0628],
                               atol=5e-5)  # fmt: skip
    np.testing.assert_array_equal(r["arm.q"][-1], np.zeros(6))  # no gravity: at rest


def test_a_loop_through_the_state_outputs_is_no_algebraic_loop() -> None:
    """PD feedback arm.q, arm.qd -> gains -> arm.tau builds (q, qd, pose come before tau;
    qdd has feedthrough) and, with gravity compensated at Q0, brings the arm from
    Q0 + 0.05 rad to Q0 (each joint tuned to 20 rad/s on its own inertia, critically
    damped)."""
    g = dyn.inverse_dynamics(UR5E, Q0, np.zeros(6), np.zeros(6))
    m_jj = np.diag(dyn.mass_matrix(UR5E, Q0))
    kp, kd = m_jj * 20.0**2, m_jj * 2 * 20.0
    d = Diagram("pd").add(
        ArmDynamics("arm", q0=Q0 + 0.05, substeps=2),
        Gain("kp", k=-kp), Gain("kd", k=-kd),
        Constant("g", value=g), Constant("ref", value=kp * Q0),
        Sum("sum", signs="++++"),
    )  # fmt: skip
    for c in ("arm.q -> kp.u", "arm.qd -> kd.u", "kp.y -> sum.u1", "kd.y -> sum.u2",
              "g.y -> sum.u3", "ref.y -> sum.u4", "sum.y -> arm.tau"):  # fmt: skip
        d.connect(c)
    r = simulate(d, 2.0, 1e-3, engine="interpreted")
    assert np.max(np.abs(r["arm.q"][0] - Q0)) == pytest.approx(0.05)
    np.testing.assert_allclose(r["arm.q"][-1], Q0, atol=1e-6)  # gravity compensated
    assert np.all(np.isfinite(r["arm.qdd"]))


def test_a_tick_allocates_nothing() -> None:
    """numba's allocation counter: a compiled run allocates at its start, never per tick
    (the same count for 10 and for 1000 ticks)."""
    from numba.core.runtime import _nrt_python as nrt

    d = Diagram("alloc").add(_sine_torques(), ArmDynamics("arm", q0=Q0, substeps=2),
                             InverseDynamics("invdyn"), ForwardKinematics("fk"))  # fmt: skip
    for c in ("tau.y -> arm.tau", "arm.q -> invdyn.q", "arm.qd -> invdyn.qd",
              "arm.qdd -> invdyn.qdd", "arm.q -> fk.q"):  # fmt: skip
        d.connect(c)
    run = Run(d, 2.0, 1e-3, engine="compiled", extrapolation="linear")
    run.step(5)
    nrt.memsys_enable_stats()
    try:
        counts = []
        for ticks in (10, 1000):
            before = nrt.memsys_get_stats_alloc()
            run.step(ticks)
            counts.append(nrt.memsys_get_stats_alloc() - before)
    finally:
        nrt.memsys_disable_stats()
    assert counts[0] == counts[1]
    r = run.step().results()
    np.testing.assert_allclose(r["invdyn.tau"], r["tau.y"], rtol=0, atol=1e-9)


# ------------------------------------------------------------------- InverseDynamics


def test_inverse_dynamics_inverts_forward_dynamics() -> None:
    """tau of sine motions: forward_dynamics(q, qd, tau) gives back qdd (CRBA + Cholesky
    against the block's RNEA), with the motor terms."""
    q = Sine("q", amplitude=0.8, frequency=[0.3, 0.5, 0.7, 0.9, 1.1, 1.3], offset=Q0)
    qd = Sine("qd", amplitude=[0.5, 1.0, 0.2, 2.0, 1.0, 0.3], frequency=0.4)
    qdd = Sine("qdd", amplitude=[2.0, 1.0, 3.0, 0.5, 1.0, 4.0], frequency=0.6, phase=1.0)
    d = Diagram("id").add(q, qd, qdd, InverseDynamics("invdyn", model="ur5e_motors"))
    for c in ("q.y -> invdyn.q", "qd.y -> invdyn.qd", "qdd.y -> invdyn.qdd"):
        d.connect(c)
    r = simulate(d, 1.0, 0.01, engine="interpreted")
    back = dyn.forward_dynamics(MOTORS, r["q.y"], r["qd.y"], r["invdyn.tau"])
    np.testing.assert_allclose(back, r["qdd.y"], rtol=0, atol=1e-10)
    assert r.units["invdyn.tau"] == "N m"


def test_a_payload_adds_the_jacobian_transpose_of_its_weight() -> None:
    """At rest, tau(payload) − tau(no payload) = −J_cᵀ m g with J_c the linear Jacobian of
    the payload's centre (flange Jacobian shifted by the COM offset)."""
    m, com = 2.5, np.array([0.01, -0.02, 0.08])
    rest = (Constant("q", value=Q0), Constant("v", value=[0.0] * 6),
            Constant("a", value=[0.0] * 6))  # fmt: skip
    tool = InverseDynamics("tool", payload_mass=m, payload_com=com)
    d = Diagram("payload").add(*rest, InverseDynamics("plain"), tool)
    for b in ("plain", "tool"):
        for c in (f"q.y -> {b}.q", f"v.y -> {b}.qd", f"a.y -> {b}.qdd"):
            d.connect(c)
    r = simulate(d, 0.0, 0.01, engine="interpreted")
    T = _dh(Q0)
    r_c = T[:3, :3] @ com  # flange origin -> payload COM, base axes
    J = jacobian(UR5E, Q0)
    Jc = J[:3] - np.cross(r_c, J[3:].T).T  # v_c = v + ω × r_c = v − r_c × ω
    want = -Jc.T @ (m * np.array([0.0, 0.0, -9.81]))
    np.testing.assert_allclose(r["tool.tau"][0] - r["plain.tau"][0], want, rtol=0, atol=1e-12)


def test_computed_torque_drives_the_arm_along_a_motion() -> None:
    """Sine references -> InverseDynamics -> ArmDynamics (same rigid model, open loop, so
    short: an open-loop arm drifts away from any reference): the arm follows the motion;
    extrapolating the torque (slopes from its last two values) cuts the coupling error
    by far more than 10 (held: a lag of dt/2)."""
    amp = np.array([0.4, 0.3, 0.5, 0.6, 0.8, 1.0])
    freq = np.array([0.5, 0.4, 0.6, 0.7, 0.9, 1.1])
    w = 2 * np.pi * freq
    errors = {}
    for mode in ("hold", "linear"):
        d = Diagram("ct").add(
            Sine("q", amplitude=amp, frequency=freq, phase=np.pi / 2, offset=Q0 - amp),
            Sine("qd", amplitude=-amp * w, frequency=freq),
            Sine("qdd", amplitude=-amp * w**2, frequency=freq, phase=np.pi / 2),
            InverseDynamics("invdyn"),
            ArmDynamics("arm", q0=Q0, substeps=2),
        )  # q(t) = Q0 - amp + amp cos(wt): at rest at Q0 at t = 0
        for c in ("q.y -> invdyn.q", "qd.y -> invdyn.qd", "qdd.y -> invdyn.qdd",
                  "invdyn.tau -> arm.tau"):  # fmt: skip
            d.connect(c)
        r = simulate(d, 0.5, 1e-3, engine="interpreted", extrapolation=mode)
        errors[mode] = np.max(np.abs(r["arm.q"] - r["q.y"]))
    assert errors["hold"] < 0.05
    assert errors["linear"] < 2e-4
    assert errors["linear"] < errors["hold"] / 20


# ------------------------------------------------------------------- ForwardKinematics


def test_forward_kinematics_is_the_dh_product() -> None:
    q = Sine("q", amplitude=2.0, frequency=[0.3, 0.5, 0.7, 0.9, 1.1, 1.3], phase=0.2)
    d = Diagram("fk").add(q, ForwardKinematics("fk", model="ur5e_mdh"))
    d.connect("q.y -> fk.q")
    r = simulate(d, 1.0, 0.05, engine="interpreted")
    for k in range(len(r.time)):
        np.testing.assert_allclose(pose_matrices(r["fk.pose"][k]), _dh(r["q.y"][k]), rtol=0,
                                   atol=1e-12)  # fmt: skip


# ----------------------------------------------------------------- parameter errors


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda: ArmDynamics("arm", model="no_such_arm.toml"),
         "arm.model: no_such_arm.toml: no such arm file; a shipped arm is named without a "
         "path (ur5e, ur5e_mdh, ur5e_motors)"),
        (lambda: ArmDynamics("arm", model=3), "arm.model: must be the path of an arm file (or a "
         "shipped arm's name), got 3"),
        (lambda: ArmDynamics("arm", q0=[0.0, 1.0]),
         "arm.q0: has 2 values but the arm's number of joints is 6 (give one value, or one "
         "per joint)"),
        (lambda: ArmDynamics("arm", substeps=0), "arm.substeps: must be an integer >= 1, got 0"),
        (lambda: ArmDynamics("arm", motors="yes"), "arm.motors: must be true or false, got 'yes'"),
        (lambda: ArmDynamics("arm", gravity=9.81),
         "arm.gravity: must be 3 numbers (the gravity vector in the base frame, m/s^2), got 1"),
        (lambda: ArmDynamics("arm", payload_com=[0, 0, 0.1]),
         "arm.payload_com: needs payload_mass"),
        (lambda: ArmDynamics("arm", payload_mass=-1.0), "arm.payload_mass: must be >= 0, got -1.0"),
        (lambda: InverseDynamics("ff", payload_mass=1.0, payload_inertia=[1.0, 2.0]),
         "ff.payload_inertia: must be 6 numbers (Ixx, Ixy, Ixz, Iyy, Iyz, Izz about the COM, "
         "kg m^2), got 2"),
        (lambda: ArmDynamics("arm", extrapolation="cubic"),
         "arm.extrapolation: must be one of 'hold', 'linear', got 'cubic'"),
    ],
)  # fmt: skip
def test_bad_parameters_name_the_key(make, message: str) -> None:
    with pytest.raises(ConfigError) as info:
        make()
    assert str(info.value) == message


def test_check_run_warns_when_a_step_does_not_resolve_the_friction() -> None:
    """The motor file's wrist friction slope 1/0.01 N m s/rad over ~0.1 kg m² is ~1000 /s:
    RK4 needs h < 2.8 ms; at 5 ms one sub-step warns, five do not."""
    arm = ArmDynamics("arm", model="ur5e_motors", q0=Q0)
    (warning,) = arm.check_run(5e-3)
    assert re.fullmatch(r"block 'arm': the RK4 sub-step 0\.005 s does not resolve joint \d's "
                        r"friction .*; raise substeps", warning)  # fmt: skip
    assert ArmDynamics("arm", model="ur5e_motors", q0=Q0, substeps=5).check_run(5e-3) == []
    assert arm.check_run(1e-3) == []
    assert ArmDynamics("arm", model="ur5e_motors", motors=False).check_run(5e-3) == []


@pytest.mark.parametrize("arm", ["ur5e_motors", "ur5e_mdh"])
def test_the_checks_mass_diagonal_is_the_crba_diagonal(arm: str) -> None:
    """check_run's numpy joint inertias (a sum over the outboard links) equal the diagonal
    of the robot's compiled composite-rigid-body mass matrix, payload and armature
    included, at random poses."""
    model = load_arm_model(arm)
    for q in np.random.default_rng(7).uniform(-3.0, 3.0, (6, model.n)):
        expected = np.diag(dyn.mass_matrix(model, q, motors=True))
        np.testing.assert_allclose(mass_diagonal(model, q), expected, rtol=1e-11, atol=0.0)


def test_cached_arm_loops_are_keyed_by_the_robot_sources() -> None:
    """The arm's kernels call the robot's compiled code: a loop that runs them is keyed by
    the robot's sources they call (a changed dynamics kernel makes a new loop), not by
    the robot modules they do not call (tests/core/test_fingerprint.py)."""
    from cosim.blocks import _planner_kernels
    from cosim.core.fingerprint import fingerprint

    arm_loop = {p.module for p in fingerprint(ArmDynamics("arm", q0=Q0).kernels()).pieces}
    assert {"cosim.robot._dyn_kernels", "cosim.robot.kinematics", "cosim.robot._linalg"} <= (
        arm_loop
    )
    planner_loop = {p.module for p in fingerprint([_planner_kernels._planner_out]).pieces}
    assert "cosim.robot.trajectory._pp" in planner_loop
    assert "cosim.robot.ik" not in arm_loop | planner_loop
    from cosim.blocks import arm

    assert arm.GRAVITY == dyn.GRAVITY


def test_the_first_rk4_stage_reuses_the_ticks_qdd() -> None:
    """Under gauss-seidel the tick's qdd output is the forward dynamics the RK4 step starts
    with: after the outputs of a tick, the memo holds exactly (x_k, tau_k) (a hit), and
    it misses once the state moved; its qdd is the block's output."""
    from cosim.blocks import arm as arm_module

    arm = ArmDynamics("arm", q0=Q0)
    d = Diagram("memo").add(_sine_torques(), arm)
    d.connect("tau.y -> arm.tau")
    run = Run(d, 1.0, 1e-3, engine="interpreted")
    run.step(37)
    P, x, u, _, y, _ = arm.kernel_arguments()
    arm.state_outputs(37, 0.037)
    arm.outputs(37, 0.037)
    k = arm_module.kernels()
    n = 6
    assert k._memo_hit(P.memo, x[:n].copy(), x[n:].copy(), u.tau.copy())
    np.testing.assert_array_equal(P.memo[1 + 3 * n :], y.qdd)
    arm.advance(37, 0.037, 1e-3)
    assert not k._memo_hit(P.memo, x[:n].copy(), x[n:].copy(), u.tau.copy())
    run.close()
