"""pybullet as an independent simulator of the arm (the optional extra ``bullet``).

:func:`urdf` writes an arm file's rigid chain as a URDF (no meshes): the inertias of the
file, the payload merged into the last link as :mod:`cosim.robot` merges it. The arm's
``[motors]`` table (reflected rotor inertia, joint friction) has no URDF form, so the
comparison is of the rigid arm alone (``ur5e.toml``, or ``motors=False``).

From the canonical chain to URDF
--------------------------------
cosim's joint ``i`` has the local transform ``A_i = pre_i Rz(q_i + offset_i) post_i``
(standard and modified D-H alike, :mod:`cosim.robot.model`), link frame
``T_i = T_{i-1} A_i``. A URDF joint rotates its child link about an axis of the joint
frame, so the URDF link ``i`` is the frame ``F_i = T_{i-1} pre_i Rz(offset_i) Rz(q_i)``
(z: the joint axis) and ``T_i = F_i post_i``. Hence

* joint ``i``'s origin in URDF link ``i-1``: ``post_{i-1} pre_i Rz(offset_i)``
  (``pre_0 Rz(offset_0)`` in the base);
* link ``i``'s COM in ``F_i``: ``post_i c_i``; its inertia about the COM in ``F_i``
  axes: ``R_post I_i R_postᵀ``; the flange frame is ``post_{n-1}`` on the last link.

:func:`load` loads it in a pybullet client with ``URDF_USE_INERTIA_FROM_FILE``, joints of
type ``continuous`` (no limits), link and joint damping zero, the default velocity
motors switched off (``VELOCITY_CONTROL, force = 0``), so the arm moves under the applied
joint torques alone. pybullet is imported only here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from cosim.errors import InputError


def _rpy(R: np.ndarray) -> tuple[float, float, float]:
    """URDF's roll, pitch, yaw of ``R = Rz(yaw) Ry(pitch) Rx(roll)``."""
    pitch = math.atan2(-R[2, 0], math.hypot(R[0, 0], R[1, 0]))
    if math.hypot(R[0, 0], R[1, 0]) < 1e-12:  # gimbal lock: yaw absorbed by roll
        return math.atan2(-R[1, 2], R[1, 1]), pitch, 0.0
    return math.atan2(R[2, 1], R[2, 2]), pitch, math.atan2(R[1, 0], R[0, 0])


def _f(*x: Any) -> str:
    """Numbers as URDF writes them: shortest round-trip decimals, space-separated."""
    return " ".join(repr(float(v)) for v in x)


def _origin(T: np.ndarray) -> str:
    return f'<origin xyz="{_f(*T[:3, 3])}" rpy="{_f(*_rpy(T[:3, :3]))}"/>'


def _rz(theta: float) -> np.ndarray:
    c, s = math.cos(theta), math.sin(theta)
    T = np.eye(4)
    T[:2, :2] = [[c, -s], [s, c]]
    return T


def urdf(model: Any) -> str:
    """The URDF text of ``model`` (an :class:`~cosim.robot.model.ArmModel`), rigid arm only
    (module docstring); joints ``joint1`` ... and links ``link1`` ... ."""
    from cosim.robot.dynamics import merge_payload

    n = model.n
    pre, post = np.asarray(model.joint_pre), np.asarray(model.joint_post)
    offset = np.asarray(model.theta_offset, dtype=np.float64)
    mass, com, inertia = merge_payload(model)
    name = str(getattr(model, "name", "") or "arm")
    out = [
        f'<?xml version="1.0"?>\n<robot name="{name}">',
        '  <link name="base">\n    <inertial>\n      <mass value="1.0"/>\n'
        '      <inertia ixx="1.0" ixy="0" ixz="0" iyy="1.0" iyz="0" izz="1.0"/>\n'
        "    </inertial>\n  </link>",
    ]
    for i in range(n):
        parent = "base" if i == 0 else f"link{i}"
        origin = (np.eye(4) if i == 0 else post[i - 1]) @ pre[i] @ _rz(offset[i])
        out.append(
            f'  <joint name="joint{i + 1}" type="continuous">\n'
            f'    <parent link="{parent}"/>\n    <child link="link{i + 1}"/>\n'
            f"    {_origin(origin)}\n"
            '    <axis xyz="0 0 1"/>\n    <dynamics damping="0" friction="0"/>\n  </joint>'
        )
        R, t = post[i][:3, :3], post[i][:3, 3]
        c = R @ com[i] + t
        I_f = R @ inertia[i] @ R.T
        out.append(
            f'  <link name="link{i + 1}">\n    <inertial>\n'
            f'      <origin xyz="{_f(*c)}" rpy="0 0 0"/>\n'
            f'      <mass value="{_f(mass[i])}"/>\n'
            f'      <inertia ixx="{_f(I_f[0, 0])}" ixy="{_f(I_f[0, 1])}" ixz="{_f(I_f[0, 2])}" '
            f'iyy="{_f(I_f[1, 1])}" iyz="{_f(I_f[1, 2])}" izz="{_f(I_f[2, 2])}"/>\n'
            "    </inertial>\n  </link>"
        )
    out.append("</robot>\n")
    return "\n".join(out)


@dataclass
class BulletArm:
    """An arm loaded in a pybullet client (:func:`load`); ``joints`` are its joint indices."""

    p: Any  # the pybullet module
    client: int
    body: int
    joints: list[int]

    def inverse_dynamics(self, q: Any, qd: Any, qdd: Any) -> np.ndarray:
        """``τ`` by pybullet's ``calculateInverseDynamics`` (the client's gravity)."""
        tau = self.p.calculateInverseDynamics(
            self.body,
            list(map(float, q)),
            list(map(float, qd)),
            list(map(float, qdd)),
            physicsClientId=self.client,
        )
        return np.array(tau)

    def reset(self, q: Any, qd: Any) -> None:
        for j, a, v in zip(self.joints, q, qd, strict=True):
            self.p.resetJointState(self.body, j, float(a), float(v), physicsClientId=self.client)

    def step(self, tau: Any) -> None:
        """One ``stepSimulation`` under the joint torques ``tau``."""
        self.p.setJointMotorControlArray(
            self.body,
            self.joints,
            self.p.TORQUE_CONTROL,
            forces=list(map(float, tau)),
            physicsClientId=self.client,
        )
        self.p.stepSimulation(physicsClientId=self.client)

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        s = self.p.getJointStates(self.body, self.joints, physicsClientId=self.client)
        return np.array([x[0] for x in s]), np.array([x[1] for x in s])

    def close(self) -> None:
        self.p.disconnect(physicsClientId=self.client)


def load(model: Any, path: Any, *, dt: float = 1e-4, gravity: Any = (0.0, 0.0, -9.81)) -> BulletArm:
    """Write :func:`urdf` of ``model`` to ``path`` and load it in a new pybullet DIRECT
    client: fixed base, step ``dt``, the given gravity, no damping, motors off.

    Raises
    ------
    InputError
        pybullet is not installed (``pip install 'armcosim[bullet]'``).
    """
    try:
        import pybullet as p
    except ImportError:
        raise InputError("pybullet is not installed: pip install 'armcosim[bullet]'") from None
    from pathlib import Path

    Path(path).write_text(urdf(model), encoding="utf-8")
    client = p.connect(p.DIRECT)
    p.setGravity(*map(float, gravity), physicsClientId=client)
    p.setTimeStep(dt, physicsClientId=client)
    p.setPhysicsEngineParameter(fixedTimeStep=dt, numSubSteps=1, physicsClientId=client)
    body = p.loadURDF(
        str(path), useFixedBase=True, flags=p.URDF_USE_INERTIA_FROM_FILE, physicsClientId=client
    )
    joints = [
        j
        for j in range(p.getNumJoints(body, physicsClientId=client))
        if p.getJointInfo(body, j, physicsClientId=client)[2] == p.JOINT_REVOLUTE
    ]
    for link in [-1, *joints]:
        p.changeDynamics(
            body,
            link,
            linearDamping=0.0,
            angularDamping=0.0,
            jointDamping=0.0,
            maxJointVelocity=1e4,
            physicsClientId=client,
        )
    p.setJointMotorControlArray(
        body, joints, p.VELOCITY_CONTROL, forces=[0.0] * len(joints), physicsClientId=client
    )
    return BulletArm(p, client, body, joints)
