"""Trajectory costs against closed-form integrals, scipy quadrature and the work-energy
theorem of the arm dynamics."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad

from cosim.errors import InputError
from cosim.robot import costs
from cosim.robot import dynamics as dyn
from cosim.robot.model import load_arm_model
from cosim.robot.trajectory import quintic


def test_constant_and_linear_integrands_are_exact() -> None:
    t = np.array([0.0, 0.1, 0.35, 0.4, 1.0])  # non-uniform
    tau = np.tile([2.0, -3.0], (5, 1))
    assert costs.torque_squared(t, tau) == pytest.approx(13.0, rel=1e-15)
    # linear power in one joint crossing zero inside an interval: p = t - 0.2 on [0, 1]
    qd = np.stack([t - 0.2, np.zeros(5)], axis=1)
    tau1 = np.stack([np.ones(5), np.zeros(5)], axis=1)
    assert costs.positive_work(t, tau1, qd) == pytest.approx(0.5 * 0.8**2, rel=1e-14)
    assert costs.mechanical_work(t, tau1, qd) == pytest.approx(
        0.5 * 0.8**2 + 0.5 * 0.2**2, rel=1e-14
    )


def test_sinusoids_match_closed_forms_with_second_order_convergence() -> None:
    """τ = (sin t, 2 cos 3t), q̇ = (cos t, sin 3t) on [0, 2π]:
    ∫τᵀτ = π + 4π, ∫|τ q̇| = 2 + 4 (|½ sin 2t| and |sin 6t| integrate to 2 and 4),
    ∫max(τ q̇, 0) = 1 + 2."""
    errs = []
    for N in (201, 401, 801):
        t = np.linspace(0.0, 2 * math.pi, N)
        tau = np.stack([np.sin(t), 2 * np.cos(3 * t)], axis=1)
        qd = np.stack([np.cos(t), np.sin(3 * t)], axis=1)
        c = costs.trajectory_costs(t, tau, qd)
        errs.append([c.torque_squared - 5 * math.pi, c.work - 6.0, c.positive_work - 3.0])
        assert c.net_work == pytest.approx(0.0, abs=1e-12)
    errs = np.abs(np.array(errs))
    assert np.all(errs[-1, 1:] < 1e-3)
    # the work rules are second order (x4 per halving); the trapezoid on the periodic
    # τᵀτ is spectrally accurate (already at round-off)
    np.testing.assert_array_less(errs[:, 0], 1e-12)
    ratios = errs[:-1, 1:] / errs[1:, 1:]
    assert np.all((ratios > 3.5) & (ratios < 4.5))


def test_against_scipy_quad_on_a_non_periodic_trajectory() -> None:
    def tau_f(t: float) -> np.ndarray:
        return np.array([math.exp(-t) * math.sin(4 * t), 1.0 + t**2 - 2 * t])

    def qd_f(t: float) -> np.ndarray:
        return np.array([math.cos(2 * t), t - 0.7])

    T = 2.0
    want_tt = quad(lambda s: float(tau_f(s) @ tau_f(s)), 0, T, limit=200)[0]
    want_w = quad(lambda s: float(np.abs(tau_f(s) * qd_f(s)).sum()), 0, T, limit=400)[0]
    want_p = quad(lambda s: float(np.maximum(tau_f(s) * qd_f(s), 0).sum()), 0, T, limit=400)[0]
    t = np.linspace(0, T, 4001)
    tau = np.array([tau_f(s) for s in t])
    qd = np.array([qd_f(s) for s in t])
    c = costs.trajectory_costs(t, tau, qd)
    assert c.torque_squared == pytest.approx(want_tt, rel=1e-6)
    assert c.work == pytest.approx(want_w, rel=1e-6)
    assert c.positive_work == pytest.approx(want_p, rel=1e-6)
    assert costs.torque_squared(t, tau) == c.torque_squared
    assert costs.mechanical_work(t, tau, qd) == c.work
    assert costs.positive_work(t, tau, qd) == c.positive_work


def test_net_work_of_a_rest_to_rest_move_is_the_change_of_potential_energy() -> None:
    """Work-energy theorem with the rigid-arm dynamics: ∫ τᵀq̇ dt = ΔT + ΔV = ΔV."""
    model = load_arm_model("ur5e")
    q0 = np.array([0.0, -1.9, 1.2, -0.6, 1.1, 0.0])
    qf = np.array([1.0, -0.8, 0.4, -1.5, 0.2, 0.9])
    traj = quintic(q0, qf, duration=2.0)
    t = np.linspace(0.0, 2.0, 4001)
    q, qd, qdd = traj.sample(t)
    tau = dyn.inverse_dynamics(model, q, qd, qdd)
    c = costs.trajectory_costs(t, tau, qd)
    dV = dyn.energy(model, qf, np.zeros(6)).potential - dyn.energy(model, q0, np.zeros(6)).potential
    assert c.net_work == pytest.approx(dV, abs=1e-5)
    assert c.work >= abs(c.net_work)
    assert c.positive_work >= c.net_work


def test_batches_of_trajectories() -> None:
    rng = np.random.default_rng(1)
    tau = rng.normal(size=(3, 50, 6))
    qd = rng.normal(size=(3, 50, 6))
    t = np.sort(rng.uniform(0, 1, (3, 50)), axis=1)
    c = costs.trajectory_costs(t, tau, qd)
    assert c.work.shape == (3,)
    for b in range(3):
        one = costs.trajectory_costs(t[b], tau[b], qd[b])
        assert c.torque_squared[b] == pytest.approx(one.torque_squared, rel=1e-15)
        assert c.work[b] == pytest.approx(one.work, rel=1e-15)
        assert c.positive_work[b] == pytest.approx(one.positive_work, rel=1e-15)
    shared = costs.torque_squared(t[0], tau)
    assert shared[1] == pytest.approx(costs.torque_squared(t[0], tau[1]))


@pytest.mark.parametrize(
    ("args", "message"),
    [
        ((np.array([0.0, 1.0]), np.zeros((3, 2))), "t: expected 3 sample times"),
        (
            (np.array([0.0, 1.0, 1.0]), np.zeros((3, 2))),
            "t: sample times must be strictly increasing",
        ),
        ((np.array([0.0, 1.0, 2.0]), np.zeros(3)), "tau: expected shape (N, n)"),
        ((np.array([0.0]), np.zeros((1, 2))), "tau: needs at least 2 samples"),
        ((np.array([0.0, 1.0, np.nan]), np.zeros((3, 2))), "t: must be finite"),
        ((np.array([0.0, 1.0, 2.0]), np.full((3, 2), np.inf)), "tau: must be finite"),
    ],
)
def test_bad_input_is_named(args: tuple, message: str) -> None:
    with pytest.raises(InputError) as err:
        costs.torque_squared(*args)
    assert message in str(err.value)
    with pytest.raises(InputError, match=r"^qd: shape \(3, 3\) does not match tau \(3, 2\)"):
        costs.mechanical_work(np.arange(3.0), np.zeros((3, 2)), np.zeros((3, 3)))
