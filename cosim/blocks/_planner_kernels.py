"""The numba kernels of the planner blocks (:mod:`cosim.blocks.planner`), apart from the
blocks: they call the trajectory kernel :func:`cosim.robot.trajectory.pp_eval_one`, so
the compiled engine keys a loop that runs them by the robot's sources; the blocks import
this module by name (as :mod:`cosim.blocks.arm` does its kernels).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
from numba import njit

from cosim.core.block import Array, Params, Ports
from cosim.robot.trajectory import pp_eval_one


def derivative_coefs(coefs: Array) -> Array:
    """The ``(S, 6, n)`` coefficients of the time derivative of a piecewise polynomial
    stored as ``(S, 6, n)`` ascending powers (zero-padded: the degree drops by one)."""
    d = np.zeros_like(coefs)
    k = np.arange(1, coefs.shape[1], dtype=np.float64)[None, :, None]
    d[:, :-1, :] = coefs[:, 1:, :] * k
    return np.ascontiguousarray(d)


class PlannerParams(NamedTuple):
    breaks: Array  # (S + 1,)
    coefs: Array  # (S, 6, n) position
    dcoefs: Array  # (S, 6, n) velocity (its second derivative is the jerk)
    start: float  # s, the time the trajectory's t = 0 is at
    v: Array  # (n,) scratch: velocity again
    a: Array  # (n,) scratch: acceleration again
    jerk: Array  # (n,)


@njit(cache=True)
def _eval_joints(t: float, P: Params, y: Ports, dy: Ports) -> None:
    tl = t - P.start
    pp_eval_one(P.breaks, P.coefs, tl, y.q, y.qd, y.qdd)
    pp_eval_one(P.breaks, P.dcoefs, tl, P.v, P.a, P.jerk)  # P.jerk is 0 where held
    for j in range(y.q.shape[0]):
        dy.q[j] = y.qd[j]
        dy.qd[j] = y.qdd[j]
        dy.qdd[j] = P.jerk[j]


@njit(cache=True)
def _planner_out(t: float, P: Params, x: Array, u: Ports, y: Ports, dy: Ports) -> None:
    _eval_joints(t, P, y, dy)


def planner_params(traj: Any, start: float) -> PlannerParams:
    """The kernel parameters of ``traj`` (a :class:`~cosim.robot.trajectory.JointTrajectory`)
    started at ``start``."""
    n = traj.n
    return PlannerParams(
        # writable C-contiguous copies: one numba type for every planner (np.array keeps
        # the layout of a transposed view, and pp_eval_one would compile for both)
        np.array(traj.breaks, order="C"),
        np.array(traj.coefs, order="C"),
        derivative_coefs(np.array(traj.coefs, order="C")),
        float(start),
        np.zeros(n),
        np.zeros(n),
        np.zeros(n),
    )


class LineParams(NamedTuple):
    joints: PlannerParams
    p0: Array  # (3,) start position
    dp: Array  # (3,) p1 - p0
    R0: Array  # (3, 3) start orientation
    axis: Array  # (3,) unit axis of φ = log(R0ᵀ R1) (zeros when φ = 0)
    angle: float  # |φ| [rad]
    duration: float
    E: Array  # (3, 3) scratch: Exp(s φ)


@njit(cache=True)
def _line_out(t: float, P: Params, x: Array, u: Ports, y: Ports, dy: Ports) -> None:
    _eval_joints(t, P.joints, y, dy)
    # the planned pose: p0 + s dp, R0 Exp(s φ), with the quintic time law s(t)
    tau = t - P.joints.start
    uu = min(max(tau / P.duration, 0.0), 1.0)
    s = uu * uu * uu * (10.0 + uu * (-15.0 + 6.0 * uu))
    th = s * P.angle
    c, sn = math.cos(th), math.sin(th)
    kx, ky, kz = P.axis[0], P.axis[1], P.axis[2]
    v = 1.0 - c
    E = P.E  # Rodrigues: I + sin θ [k]x + (1 − cos θ) [k]x²
    E[0, 0] = c + kx * kx * v
    E[0, 1] = kx * ky * v - kz * sn
    E[0, 2] = kx * kz * v + ky * sn
    E[1, 0] = ky * kx * v + kz * sn
    E[1, 1] = c + ky * ky * v
    E[1, 2] = ky * kz * v - kx * sn
    E[2, 0] = kz * kx * v - ky * sn
    E[2, 1] = kz * ky * v + kx * sn
    E[2, 2] = c + kz * kz * v
    for r in range(3):
        for col in range(3):
            y.pose[4 * r + col] = (
                P.R0[r, 0] * E[0, col] + P.R0[r, 1] * E[1, col] + P.R0[r, 2] * E[2, col]
            )
        y.pose[4 * r + 3] = P.p0[r] + s * P.dp[r]
    for col in range(3):
        y.pose[12 + col] = 0.0
    y.pose[15] = 1.0
