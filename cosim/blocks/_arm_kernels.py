"""The numba kernels of the arm blocks (:mod:`cosim.blocks.arm`), apart from the blocks.

They call the robot package's compiled code (:mod:`cosim.robot._dyn_kernels`,
:func:`cosim.robot.kinematics.fk_kernel`'s fused product), so the compiled engine keys a
cached loop that runs them by the robot's sources; the block classes import this module
by name (:func:`cosim.blocks.arm.kernels`), so that the block package, which every loop's
fingerprint reaches, does not make every cached loop depend on the robot.

Forward dynamics is the algorithm of :mod:`cosim.robot.dynamics` (one RNEA pass at
``q̈ = 0`` for the bias torque ``h``, CRBA for ``M``, a Cholesky solve), written here over
the same compiled building blocks with the workspace taken from ``P`` (the exported
``forward_dynamics_kernel`` / ``rk4_step_kernel`` allocate their workspace per call:
about 27 heap allocations per RK4 step). The flange pose is the fused product of
:func:`cosim.robot.kinematics.fk_kernel` with its 4x4 work buffer in ``P``.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
from numba import njit

from cosim.core.block import Array, Params, Ports
from cosim.robot import _dyn_kernels as _dk
from cosim.robot._linalg import cholesky_solve
from cosim.robot.dynamics import kernel_params
from cosim.robot.kinematics import _fk_into

# ----------------------------------------------------------------------- the kernels


class DynamicsWork(NamedTuple):
    """The arm's kernel arrays (:class:`cosim.robot.dynamics.KernelParams`, payload merged)
    and the forward-dynamics workspace; built once per run."""

    pre: Array  # (n, 4, 4)
    post: Array  # (n, 4, 4)
    offset: Array  # (n,)
    mass: Array  # (n,)
    com: Array  # (n, 3)
    inertia: Array  # (n, 3, 3)
    armature: Array  # (n,)
    viscous: Array  # (n,)
    coulomb: Array  # (n,)
    coulomb_velocity: Array  # (n,)
    gravity: Array  # (3,)
    A: Array  # (n, 4, 4) joint-local transforms
    T: Array  # (n, 4, 4) link frames
    z: Array  # (n, 3) world joint axes
    p: Array  # (n, 3) axis points
    c: Array  # (n, 3) COMs
    Iw: Array  # (n, 3, 3) COM inertias in world axes
    F: Array  # (n, 3) RNEA forces
    N: Array  # (n, 3) RNEA moments
    M: Array  # (n, n) mass matrix, factored in place
    h: Array  # (n,) bias torque, then the right-hand side
    zero: Array  # (n,) zeros (q̈ = 0 for the bias pass)


def dynamics_work(model: Any, motors: bool, gravity: Array) -> DynamicsWork:
    """The arrays of :class:`DynamicsWork` for ``model`` (fresh, C-contiguous)."""
    kp = kernel_params(model, motors=motors)
    n = model.n
    return DynamicsWork(
        *(np.ascontiguousarray(a) for a in kp[:10]),
        np.array(gravity, dtype=np.float64),
        np.zeros((n, 4, 4)),
        np.zeros((n, 4, 4)),
        np.zeros((n, 3)),
        np.zeros((n, 3)),
        np.zeros((n, 3)),
        np.zeros((n, 3, 3)),
        np.zeros((n, 3)),
        np.zeros((n, 3)),
        np.zeros((n, n)),
        np.zeros(n),
        np.zeros(n),
    )


@njit(cache=True)
def accel_into(W: DynamicsWork, q: Array, qd: Array, tau: Array, out: Array) -> bool:
    """``out = q̈ = M(q)⁻¹ (τ − C(q, q̇) q̇ − g(q) − τ_f(q̇))`` with the workspace ``W``;
    ``False`` when ``M`` is not positive definite (``out`` unspecified)."""
    n = q.shape[0]
    _dk._local_call(W.pre, W.post, W.offset, q, W.A)
    _dk._world_call(W.pre, W.com, W.inertia, W.A, W.T, W.z, W.p, W.c, W.Iw)
    _dk._rnea_core(W.pre, W.post, W.mass, W.com, W.inertia, W.armature, W.viscous, W.coulomb,
                   W.coulomb_velocity, W.A, qd, W.zero, W.gravity, W.F, W.N, W.h)  # fmt: skip
    for i in range(n):
        W.h[i] = tau[i] - W.h[i]
    _dk._crba_core(W.mass, W.armature, W.z, W.p, W.c, W.Iw, W.M)
    return cholesky_solve(W.M, W.h, out)


# accel_into inlined at its one call site, in _arm_eval (the ArmDynamics kernels call
# nothing else that evaluates the forward dynamics, so it is compiled once).
_accel_inline = njit(cache=True, inline="always")(accel_into.py_func)


@njit(cache=True)
def torque_into(W: DynamicsWork, q: Array, qd: Array, qdd: Array, out: Array) -> None:
    """``out = τ = M(q) q̈ + C(q, q̇) q̇ + g(q) + τ_f(q̇)`` (RNEA) with the workspace ``W``."""
    _dk._local_call(W.pre, W.post, W.offset, q, W.A)
    _dk._rnea_core(W.pre, W.post, W.mass, W.com, W.inertia, W.armature, W.viscous, W.coulomb,
                   W.coulomb_velocity, W.A, qd, qdd, W.gravity, W.F, W.N, out)  # fmt: skip


@njit(cache=True)
def pose_into(chain: Array, q: Array, T: Array, tmp: Array, pose: Array) -> None:
    """``pose`` (16,) = the base->flange transform at ``q``, row-major (NaN if ``q`` is
    not finite); ``T``, ``tmp`` are (4, 4) work buffers."""
    ok = _fk_into(chain, q, T, tmp)
    for r in range(4):
        for c in range(4):
            pose[4 * r + c] = T[r, c] if ok else math.nan


@njit(cache=True)
def _nan_fill(x: Array) -> None:
    for i in range(x.shape[0]):
        x[i] = math.nan


# ------------------------------------------------------------------------ ArmDynamics


class ArmParams(NamedTuple):
    """What the ArmDynamics kernels read; everything but ``substeps`` is arrays."""

    W: DynamicsWork
    chain: Array  # (n, 3, 4, 4) of chain_arrays
    substeps: int
    q: Array  # (n,) stage position
    qd: Array  # (n,) stage velocity
    tau: Array  # (n,) stage torque (held, or extrapolated with its slope)
    kq: Array  # (4, n) the stages' q̇
    kv: Array  # (4, n) the stages' q̈
    T: Array  # (4, 4) flange pose
    tmp: Array  # (4, 4) FK work buffer
    memo: Array  # (4n + 1,) the last qdd output: [valid, q, qd, tau, qdd] (see _arm_advance)


@njit(cache=True)
def _arm_state_out(t: float, P: Params, x: Array, u: Ports, y: Ports, dy: Ports) -> None:
    n = P.q.shape[0]
    for i in range(n):
        y.q[i] = x[i]
        y.qd[i] = x[n + i]
        P.q[i] = x[i]
    pose_into(P.chain, P.q, P.T, P.tmp, y.pose)


@njit(cache=True)
def _memo_hit(m: Array, q: Array, qd: Array, tau: Array) -> bool:
    """Whether the memo holds the forward dynamics of exactly these arguments."""
    n = q.shape[0]
    if m[0] != 1.0:
        return False
    for i in range(n):
        if m[1 + i] != q[i] or m[1 + n + i] != qd[i] or m[1 + 2 * n + i] != tau[i]:
            return False
    return True


@njit(cache=True)
def _arm_eval(h: float, P: Params, x: Array, tau: Array, dtau: Array, qdd: Array) -> None:
    """The one body of both ArmDynamics kernels, so that the forward dynamics is compiled
    once, inlined at its one call site (a call passes the workspace's 22 arrays and counts
    their references, about 0.2 µs of a 1.5 µs evaluation, made three times a step).

    ``h = 0`` (the ``qdd`` output): ``qdd`` = the forward dynamics at ``(x, tau)``, NaN
    where ``M`` is not positive definite; the memo keeps it (``x`` is left as it is, the
    step of zero length). ``h > 0`` (the advance): classical RK4 of ``x`` in ``substeps``
    steps of ``h / substeps``, the torque at stage time ``s`` (from ``t``) ``tau + s dtau``
    (``dtau`` is zero when the run holds inputs); ``x`` is NaN where ``M`` is not positive
    definite.

    The first stage of a step is the forward dynamics at ``(x_k, u_k)``, which the ``qdd``
    output of the tick has usually just computed: it is taken from the memo when its
    arguments are bit for bit the same (a pure function of them, so the result is
    identical), which saves one of five forward-dynamics evaluations per tick. Under
    "jacobi" the output saw the previous input and the memo misses.

    (The mode is the value of ``h``, not a flag argument: numba would compile the function
    once for each literal value of a constant flag.)"""
    n = P.q.shape[0]
    step = h != 0.0
    dt = h / P.substeps
    for j in range(P.substeps if step else 1):
        s0 = j * dt
        for stage in range(4 if step else 1):
            if stage == 0:
                w, s = 0.0, s0
            elif stage == 3:
                w, s = dt, s0 + dt
            else:
                w, s = 0.5 * dt, s0 + 0.5 * dt
            for i in range(n):
                if stage == 0:
                    P.q[i] = x[i]
                    P.qd[i] = x[n + i]
                else:
                    P.q[i] = x[i] + w * P.kq[stage - 1, i]
                    P.qd[i] = x[n + i] + w * P.kv[stage - 1, i]
                P.kq[stage, i] = P.qd[i]
                P.tau[i] = tau[i] + s * dtau[i] if step else tau[i]
            m = P.memo
            if step and j == 0 and stage == 0 and _memo_hit(m, P.q, P.qd, P.tau):
                for i in range(n):
                    P.kv[0, i] = m[1 + 3 * n + i]
                continue
            ok = _accel_inline(P.W, P.q, P.qd, P.tau, P.kv[stage])
            if not step:
                m[0] = 1.0 if ok else 0.0
                for i in range(n):
                    qdd[i] = P.kv[0, i] if ok else math.nan
                    m[1 + i] = P.q[i]
                    m[1 + n + i] = P.qd[i]
                    m[1 + 2 * n + i] = P.tau[i]
                    m[1 + 3 * n + i] = qdd[i]
                return
            if not ok:
                _nan_fill(x)  # M not positive definite: the master reports the block
                return
        c = dt / 6.0
        for i in range(n):
            x[i] += c * (P.kq[0, i] + 2.0 * P.kq[1, i] + 2.0 * P.kq[2, i] + P.kq[3, i])
            x[n + i] += c * (P.kv[0, i] + 2.0 * P.kv[1, i] + 2.0 * P.kv[2, i] + P.kv[3, i])


@njit(cache=True)
def _arm_accel_out(t: float, P: Params, x: Array, u: Ports, y: Ports, dy: Ports) -> None:
    _arm_eval(0.0, P, x, u.tau, u.tau, y.qdd)


@njit(cache=True)
def _arm_advance(t: float, h: float, P: Params, x: Array, u: Ports, du: Ports) -> None:
    """Classical RK4 in ``substeps`` steps of ``h / substeps`` (see :func:`_arm_eval`)."""
    _arm_eval(h, P, x, u.tau, du.tau, P.kv[3])  # (qdd is not written when h > 0)


# --------------------------------------------------------------------- InverseDynamics


class InverseDynamicsParams(NamedTuple):
    W: DynamicsWork
    q: Array  # (n,) contiguous copies of the inputs
    qd: Array
    qdd: Array


@njit(cache=True)
def _invdyn_out(t: float, P: Params, x: Array, u: Ports, y: Ports, dy: Ports) -> None:
    n = P.q.shape[0]
    for i in range(n):
        P.q[i] = u.q[i]
        P.qd[i] = u.qd[i]
        P.qdd[i] = u.qdd[i]
    torque_into(P.W, P.q, P.qd, P.qdd, y.tau)


# -------------------------------------------------------------------- ForwardKinematics


class KinematicsParams(NamedTuple):
    chain: Array  # (n, 3, 4, 4)
    q: Array  # (n,)
    T: Array  # (4, 4)
    tmp: Array  # (4, 4)


@njit(cache=True)
def _fk_out(t: float, P: Params, x: Array, u: Ports, y: Ports, dy: Ports) -> None:
    for i in range(P.q.shape[0]):
        P.q[i] = u.q[i]
    pose_into(P.chain, P.q, P.T, P.tmp, y.pose)
