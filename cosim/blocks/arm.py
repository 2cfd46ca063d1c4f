"""The arm blocks: ArmDynamics (the rigid arm, integrated), InverseDynamics (computed-torque
feed-forward) and ForwardKinematics (the flange pose).

All three read an arm file (``model``: a path, relative to the diagram file in a diagram,
or the name of a shipped arm such as ``"ur5e"``) and are kernel blocks: their arithmetic
is the robot package's numba dynamics and kinematics, called with scratch arrays that
:meth:`kernel_params` allocates once per run, so a tick allocates nothing.

The pose layout
---------------
A ``pose`` port carries the base->flange transform ``T`` as **16 values, row-major**:
``pose[4 r + c] = T[r, c]``, so ``result["arm.pose"].reshape(-1, 4, 4)`` is the time
series of 4x4 transforms (what :func:`cosim.robot.kinematics.fk` returns for the recorded
``q``) and the flange position is ``pose[[3, 7, 11]]`` (:func:`pose_matrices`,
:func:`pose_positions`). Chosen over position + quaternion because it is exact, has no
sign convention (``q`` and ``-q`` are one rotation) and no discontinuity to manage.

The kernels
-----------
The numba kernels live in :mod:`cosim.blocks._arm_kernels`: forward dynamics on the
robot package's compiled building blocks (RNEA for the bias, CRBA, Cholesky) and the
fused FK product, every scratch array in ``P``, so a tick allocates nothing
(``tests/blocks/test_arm.py`` counts numba's allocations). This module imports them, and
the robot package, by name when a block is built (:func:`kernels`): the compiled engine
keys a cached loop by the sources its kernels' modules import, and the block package is
imported by every block module, so a plain import here would tie every cached loop to
the robot's sources.
"""

from __future__ import annotations

import importlib
import math
from types import ModuleType
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from cosim.blocks import _params as prm
from cosim.core.block import EXTRAPOLATIONS, Array, KernelBlock
from cosim.errors import ConfigError, CosimError

#: width of a ``pose`` port: the 4x4 transform, row-major
POSE_WIDTH = 16
#: default RK4 sub-steps of ArmDynamics per block step (see ArmDynamics)
SUBSTEPS = 1
#: RK4's stability limit on the negative real axis, |λ h| < 2.785
RK4_LIMIT = 2.785
#: default gravity [m/s²] in the base frame (cosim.robot.dynamics.GRAVITY)
GRAVITY = (0.0, 0.0, -9.81)


def kernels() -> ModuleType:
    """:mod:`cosim.blocks._arm_kernels`, imported by name (see the module docstring)."""
    return importlib.import_module("cosim.blocks._arm_kernels")


def robot(module: str) -> ModuleType:
    """``cosim.robot.<module>``, imported by name (see the module docstring)."""
    return importlib.import_module(f"cosim.robot.{module}")


def pose_matrices(pose: NDArray[np.float64]) -> NDArray[np.float64]:
    """``(..., 16)`` pose signals (row-major, see the module docstring) as ``(..., 4, 4)``."""
    pose = np.asarray(pose, dtype=np.float64)
    return pose.reshape(*pose.shape[:-1], 4, 4)


def pose_positions(pose: NDArray[np.float64]) -> NDArray[np.float64]:
    """The flange positions ``(..., 3)`` [m] of ``(..., 16)`` pose signals."""
    return pose_matrices(pose)[..., :3, 3]


# ------------------------------------------------------------------------- the model


def load_model(
    block: str,
    model: Any,
    payload_mass: Any = None,
    payload_com: Any = None,
    payload_inertia: Any = None,
) -> Any:
    """The :class:`~cosim.robot.model.ArmModel` of ``model`` (an ArmModel, a path or a
    shipped arm's name), with the payload replaced when ``payload_mass`` is given. Errors
    are ConfigError keyed ``block.model`` (or ``block.payload_*``)."""
    models = robot("model")
    if isinstance(model, models.ArmModel):
        arm = model
    elif isinstance(model, str) and model:
        try:
            arm = models.load_arm_model(model)
        except CosimError as exc:
            raise ConfigError(str(exc), key=f"{block}.model") from None
    else:
        raise ConfigError(
            f"must be the path of an arm file (or a shipped arm's name), got {model!r}",
            key=f"{block}.model",
        )
    if payload_mass is None:
        for key, value in (("payload_com", payload_com), ("payload_inertia", payload_inertia)):
            if value is not None:
                raise ConfigError("needs payload_mass", key=f"{block}.{key}")
        return arm
    mass = prm.scalar(block, "payload_mass", payload_mass)
    if mass < 0.0:
        raise ConfigError(f"must be >= 0, got {mass!r}", key=f"{block}.payload_mass")
    com = np.zeros(3) if payload_com is None else prm.vector(block, "payload_com", payload_com)
    if com.shape != (3,):
        raise ConfigError(
            f"must be 3 numbers (x, y, z in the flange frame, m), got {com.size}",
            key=f"{block}.payload_com",
        )
    six = (
        np.zeros(6)
        if payload_inertia is None
        else prm.vector(block, "payload_inertia", payload_inertia)
    )
    if six.shape != (6,):
        raise ConfigError(
            f"must be 6 numbers (Ixx, Ixy, Ixz, Iyy, Iyz, Izz about the COM, kg m^2), got "
            f"{six.size}",
            key=f"{block}.payload_inertia",
        )
    inertia = np.array(
        [[six[0], six[1], six[2]], [six[1], six[3], six[4]], [six[2], six[4], six[5]]]
    )
    try:
        return arm.with_payload(models.Payload(mass, com, inertia))
    except CosimError as exc:
        raise ConfigError(str(exc), key=f"{block}.payload_inertia") from None


def _gravity(block: str, gravity: Any) -> Array:
    g = prm.vector(block, "gravity", gravity)
    if g.shape != (3,):
        raise ConfigError(
            f"must be 3 numbers (the gravity vector in the base frame, m/s^2), got {g.size}",
            key=f"{block}.gravity",
        )
    return np.ascontiguousarray(g)


def _joint_vector(block: str, key: str, value: Any, n: int) -> Array:
    v = prm.vector(block, key, value)
    return prm.broadcast(block, key, v, n, what=("the arm's number of joints", "joint"))


class ArmDynamics(KernelBlock):
    """The rigid arm under joint torques, integrated by RK4: ``q``, ``q̇`` and the flange pose.

    ====  =========  =====  =========================================================
    port  direction  width  unit
    ====  =========  =====  =========================================================
    tau   in         n      N m   joint torques
    q     out        n      rad   joint positions (state)
    qd    out        n      rad/s joint velocities (state)
    pose  out        16     base->flange transform, row-major 4x4 (state; from ``q``)
    qdd   out        n      rad/s^2 joint accelerations (feedthrough from ``tau``)
    ====  =========  =====  =========================================================

    Equation (:mod:`cosim.robot.dynamics`)::

        M(q) q̈ + C(q, q̇) q̇ + g(q) + τ_f(q̇) = τ
        M = M_rigid + diag(N² Jm),   τ_f = b q̇ + τc tanh(q̇ / w)     (with motors)

    ``q``, ``q̇`` and ``pose`` are state outputs, computed before ``tau`` is known (a loop
    ``arm.q -> pid -> servo -> arm.tau`` is no algebraic loop); ``qdd`` is the forward
    dynamics at the tick's torque. Over a block step ``h`` the state advances by
    ``substeps`` classical RK4 steps of ``h / substeps`` with the torque held, or
    continued with its slope ``τ_k + s τ̇`` when the run extrapolates
    (``uses_input_derivatives``).

    Parameters
    ----------
    model
        Arm file (path; in a diagram relative to the diagram file) or a shipped arm's name.
    q0, qd0
        Initial joint positions [rad] and velocities [rad/s] (one value or n).
    substeps
        RK4 sub-steps per block step (default 1). A rigid arm has no stiffness of its own
        but the friction slope ``b + τc / w`` over the joint inertia, ``λ_j`` (with the
        UR5e motor table, at most ~1000 /s at the wrist): RK4 is stable for
        ``λ_j h / substeps < 2.785``, so 1 ms needs one sub-step, and :meth:`check_run`
        warns when a step does not resolve it. Feedback gains add their own bandwidth;
        the shipped diagrams run stable at 1 sub-step (1 ms rigid, 0.1 ms flexible).
    motors
        Include the arm file's ``[motors]`` table — the reflected rotor inertia ``N² Jm``
        and the joint friction — the rigid-joint coupling. ``false`` for a flexible-joint
        coupling (the servo integrates the rotor) or a friction-free arm. No effect when
        the file has no ``[motors]`` table.
    payload_mass, payload_com, payload_inertia
        A tool at the flange replacing the file's payload: mass [kg], COM (3) [m] and
        inertia about the COM (6: Ixx, Ixy, Ixz, Iyy, Iyz, Izz) [kg m²], flange frame.
    gravity
        Gravity in the base frame [m/s²], default ``[0, 0, -9.81]``.
    """

    PATH_PARAMETERS: ClassVar[tuple[str, ...]] = ("model",)
    uses_input_derivatives = True

    def __init__(
        self,
        name: str,
        *,
        model: Any = "ur5e",
        q0: Any = 0.0,
        qd0: Any = 0.0,
        substeps: int = SUBSTEPS,
        motors: bool = True,
        payload_mass: Any = None,
        payload_com: Any = None,
        payload_inertia: Any = None,
        gravity: Any = GRAVITY,
        extrapolation: str | None = None,
        rate: int = 1,
    ):
        super().__init__(name, rate=rate)
        for key, value in (
            ("model", model), ("q0", q0), ("qd0", qd0), ("substeps", substeps),
            ("motors", motors), ("payload_mass", payload_mass), ("payload_com", payload_com),
            ("payload_inertia", payload_inertia), ("gravity", gravity),
            ("extrapolation", extrapolation),
        ):  # fmt: skip
            self.declare_parameter(key, value)
        k = kernels()
        self.output_kernel = k._arm_accel_out
        self.state_output_kernel = k._arm_state_out
        self.advance_kernel = k._arm_advance
        self.model = load_model(name, model, payload_mass, payload_com, payload_inertia)
        n = self.model.n
        self.q0 = _joint_vector(name, "q0", q0, n)
        self.qd0 = _joint_vector(name, "qd0", qd0, n)
        self.substeps = prm.integer(name, "substeps", substeps)
        self.motors = _flag(name, "motors", motors)
        self.gravity = _gravity(name, gravity)
        if extrapolation is not None:
            self.extrapolation = prm.choice(name, "extrapolation", extrapolation, EXTRAPOLATIONS)
        self.declare_input("tau", n, "N m")
        self.declare_output("q", n, "rad")
        self.declare_output("qd", n, "rad/s")
        self.declare_output("pose", POSE_WIDTH, None, inherit_unit=False)
        self.declare_output("qdd", n, "rad/s^2", feedthrough=True)

    def check_run(self, dt: float) -> list[str]:
        """Warn when the RK4 sub-step does not resolve the friction slope (see substeps)."""
        h = self.rate * dt / self.substeps
        if not self.motors:
            return []
        slope = self.model.viscous + self.model.coulomb / self.model.coulomb_velocity
        m_jj = mass_diagonal(self.model, self.q0)
        lam = slope / m_jj
        j = int(np.argmax(lam))
        if lam[j] * h < RK4_LIMIT:
            return []
        return [
            f"block '{self.name}': the RK4 sub-step {h:g} s does not resolve joint {j + 1}'s "
            f"friction (slope {slope[j]:.3g} N m s/rad over inertia {m_jj[j]:.3g} kg m^2, "
            f"{lam[j]:.3g} /s: unstable above {RK4_LIMIT / lam[j]:.3g} s); raise substeps"
        ]

    def kernel_params(self, h: float) -> Any:
        n, k = self.model.n, kernels()
        return k.ArmParams(
            k.dynamics_work(self.model, self.motors, self.gravity),
            np.array(robot("kinematics").chain_arrays(self.model)),  # writable: one numba type
            self.substeps,
            np.zeros(n),
            np.zeros(n),
            np.zeros(n),
            np.zeros((4, n)),
            np.zeros((4, n)),
            np.zeros((4, 4)),
            np.zeros((4, 4)),
            np.zeros(4 * n + 1),
        )

    def initial_state(self) -> Array:
        return np.concatenate([self.q0, self.qd0])


def mass_diagonal(model: Any, q: Array) -> Array:
    """The diagonal of the mass matrix ``M(q)`` with the armature ``N² Jm`` [kg m²], in
    numpy: the joint inertias that :meth:`ArmDynamics.check_run` compares the friction
    slope with before a run. (The robot's compiled ``mass_matrix`` gives the same to
    rounding; numpy spares its compile, seconds of a first run's set-up, for one q.)

    ``M_jj = Σ_{i >= j} m_i |z_j × (c_i − p_j)|² + z_jᵀ Iw_i z_j``, plus the armature:
    joint ``j``'s unit rate moves every link outboard of it about the joint's world axis
    ``z_j`` through ``p_j``; link ``i`` has mass ``m_i``, its centre of mass at ``c_i``
    and inertia ``Iw_i`` about it (world axes), the frames from the forward kinematics
    ``T_i = T_{i-1} pre_i Rz(q_i + offset_i) post_i``."""
    kp = robot("dynamics").kernel_params(model, motors=True)
    n = model.n
    T = np.eye(4)
    z, p, c, Iw = np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3, 3))
    for i in range(n):
        joint = T @ kp.pre[i]
        z[i], p[i] = joint[:3, 2], joint[:3, 3]
        theta = q[i] + kp.offset[i]
        cos, sin = math.cos(theta), math.sin(theta)
        rz = np.array([[cos, -sin, 0, 0], [sin, cos, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]])
        T = joint @ rz @ kp.post[i]
        R = T[:3, :3]
        c[i] = R @ kp.com[i] + T[:3, 3]
        Iw[i] = R @ kp.inertia[i] @ R.T
    out = np.array(kp.armature, dtype=np.float64)
    for j in range(n):
        lever = np.cross(z[j], c[j:] - p[j])
        out[j] += np.sum(kp.mass[j:] * np.sum(lever * lever, axis=1))
        out[j] += np.einsum("r,irs,s->", z[j], Iw[j:], z[j])
    return out


def _flag(block: str, key: str, value: Any) -> bool:
    if not isinstance(value, (bool, np.bool_)):
        raise ConfigError(f"must be true or false, got {value!r}", key=f"{block}.{key}")
    return bool(value)


class InverseDynamics(KernelBlock):
    """Computed-torque feed-forward: the joint torques that realise a motion.

    ====  =========  =====  =======
    port  direction  width  unit
    ====  =========  =====  =======
    q     in         n      rad
    qd    in         n      rad/s
    qdd   in         n      rad/s^2
    tau   out        n      N m     (feedthrough from q, qd, qdd)
    ====  =========  =====  =======

    Equation: ``τ = M(q) q̈ + C(q, q̇) q̇ + g(q) + τ_f(q̇)`` by recursive Newton–Euler
    (:func:`cosim.robot.dynamics.inverse_dynamics`), with the armature and friction of
    the arm file's ``[motors]`` table when ``motors`` (so that it inverts an
    ArmDynamics block of the same parameters exactly). Parameters as for ArmDynamics.
    """

    PATH_PARAMETERS: ClassVar[tuple[str, ...]] = ("model",)

    def __init__(
        self,
        name: str,
        *,
        model: Any = "ur5e",
        motors: bool = True,
        payload_mass: Any = None,
        payload_com: Any = None,
        payload_inertia: Any = None,
        gravity: Any = GRAVITY,
        rate: int = 1,
    ):
        super().__init__(name, rate=rate)
        for key, value in (
            ("model", model), ("motors", motors), ("payload_mass", payload_mass),
            ("payload_com", payload_com), ("payload_inertia", payload_inertia),
            ("gravity", gravity),
        ):  # fmt: skip
            self.declare_parameter(key, value)
        self.output_kernel = kernels()._invdyn_out
        self.model = load_model(name, model, payload_mass, payload_com, payload_inertia)
        self.motors = _flag(name, "motors", motors)
        self.gravity = _gravity(name, gravity)
        n = self.model.n
        self.declare_input("q", n, "rad")
        self.declare_input("qd", n, "rad/s")
        self.declare_input("qdd", n, "rad/s^2")
        self.declare_output("tau", n, "N m", feedthrough=True)

    def kernel_params(self, h: float) -> Any:
        n, k = self.model.n, kernels()
        return k.InverseDynamicsParams(
            k.dynamics_work(self.model, self.motors, self.gravity),
            np.zeros(n),
            np.zeros(n),
            np.zeros(n),
        )


class ForwardKinematics(KernelBlock):
    """The flange pose of a joint configuration.

    ====  =========  =====  =====================================================
    port  direction  width  unit
    ====  =========  =====  =====================================================
    q     in         n      rad
    pose  out        16     base->flange transform, row-major 4x4 (feedthrough)
    ====  =========  =====  =====================================================

    Equation: ``T = Π_i pre_i Rz(q_i + offset_i) post_i``
    (:func:`cosim.robot.kinematics.fk`), written row-major as ArmDynamics's ``pose``.
    """

    PATH_PARAMETERS: ClassVar[tuple[str, ...]] = ("model",)

    def __init__(self, name: str, *, model: Any = "ur5e", rate: int = 1):
        super().__init__(name, rate=rate)
        self.declare_parameter("model", model)
        self.output_kernel = kernels()._fk_out
        self.model = load_model(name, model)
        self.declare_input("q", self.model.n, "rad")
        self.declare_output("pose", POSE_WIDTH, None, feedthrough=True, inherit_unit=False)

    def kernel_params(self, h: float) -> Any:
        return kernels().KinematicsParams(
            np.array(robot("kinematics").chain_arrays(self.model)),  # writable: one numba type
            np.zeros(self.model.n),
            np.zeros((4, 4)),
            np.zeros((4, 4)),
        )
