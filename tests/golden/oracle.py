"""The independent reference: a pinocchio model of an :class:`~cosim.robot.model.ArmModel`.

The model is built from a URDF string (``pinocchio.buildModelFromXML``), not from cosim's
kinematics code, so agreeing with it is evidence and not an echo. Only the arm *data*
(joint_pre, joint_post, theta_offset, inertial parameters, limits, motors, payload) is read
from the ArmModel.

URDF layout, for joint ``i = 1..n`` (``k = i - 1`` indexes the model's arrays)::

    link{i-1} --joint{i} (revolute, axis z, origin joint_pre[k] @ Rz(theta_offset[k]))-->
        link{i}_axis --link{i}_fixed (fixed, origin joint_post[k])--> link{i}
    link{n} --flange_fixed (identity)--> flange [--payload_fixed (identity)--> payload]

with ``link0`` the base. So the body frame ``link{i}`` IS the canonical D-H link frame
``T_link[k]`` of :mod:`cosim.robot.model` and carries link ``k``'s mass, centre of mass and
inertia about the centre of mass (axes of ``T_link[k]``), and ``flange`` is ``T_link[n-1]``.
pinocchio merges the fixed joints into the revolute joints' bodies, so the joint placement
of joint ``i`` becomes ``joint_post[k-1] @ joint_pre[k] @ Rz(theta_offset[k])`` and the
inertias are re-expressed in those joint frames; the frames ``link{i}`` and ``flange``
remain as pinocchio frames (``model.getFrameId("link3")``).

The payload (if its mass is > 0) is a fixed child link of the flange, merged by pinocchio
into the last body. Motor terms: ``model.armature = gear_ratio**2 * rotor_inertia``
(reflected rotor inertia, which pinocchio's crba/aba add on the diagonal of M);
``model.damping = viscous`` and ``model.friction = coulomb`` are set for completeness
(pinocchio's dynamics algorithms do not apply them).

pinocchio is imported inside the function: it is the optional ``oracle`` extra.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from cosim.robot.model import ArmModel

if TYPE_CHECKING:  # pragma: no cover
    import pinocchio

#: Name of the pinocchio frame of the flange (``T_link[n-1]``).
FLANGE = "flange"


def link_frame_name(k: int) -> str:
    """Name of the pinocchio frame of canonical link frame ``T_link[k]`` (0-based ``k``)."""
    return f"link{k + 1}"


def _num(x: float) -> str:
    return repr(float(x))


def _origin(T: np.ndarray) -> str:
    """``<origin>`` of a rigid 4x4 transform; rpy in URDF's fixed-axis X-Y-Z order."""
    R = T[:3, :3]
    # R = Rz(yaw) Ry(pitch) Rx(roll); every rotation here has |pitch| well away from pi/2
    pitch = math.atan2(-R[2, 0], math.hypot(R[0, 0], R[1, 0]))
    roll = math.atan2(R[2, 1], R[2, 2])
    yaw = math.atan2(R[1, 0], R[0, 0])
    if abs(abs(pitch) - math.pi / 2) < 1e-6:
        raise ValueError("oracle: joint rotation too close to the rpy singularity")
    xyz = " ".join(_num(v) for v in T[:3, 3])
    rpy = " ".join(_num(v) for v in (roll, pitch, yaw))
    return f'<origin xyz="{xyz}" rpy="{rpy}"/>'


def _inertial(mass: float, com: np.ndarray, inertia: np.ndarray) -> str:
    xyz = " ".join(_num(v) for v in com)
    J = inertia
    return (
        f'<inertial><origin xyz="{xyz}" rpy="0 0 0"/><mass value="{_num(mass)}"/>'
        f'<inertia ixx="{_num(J[0, 0])}" ixy="{_num(J[0, 1])}" ixz="{_num(J[0, 2])}" '
        f'iyy="{_num(J[1, 1])}" iyz="{_num(J[1, 2])}" izz="{_num(J[2, 2])}"/></inertial>'
    )


def _rz(theta: float) -> np.ndarray:
    c, s = math.cos(theta), math.sin(theta)
    T = np.eye(4)
    T[:2, :2] = [[c, -s], [s, c]]
    return T


def urdf(model: ArmModel) -> str:
    """The URDF text of ``model`` (layout in the module docstring)."""
    parts = [f'<robot name="{model.name.replace(chr(34), "")}">', '<link name="link0"/>']
    for k in range(model.n):
        i = k + 1
        origin = _origin(model.joint_pre[k] @ _rz(float(model.theta_offset[k])))
        limit = (
            f'<limit lower="{_num(model.q_min[k])}" upper="{_num(model.q_max[k])}" '
            f'effort="{_num(model.tau_max[k])}" velocity="{_num(model.qd_max[k])}"/>'
        )
        parts += [
            f'<link name="link{i}_axis"/>',
            f'<joint name="joint{i}" type="revolute"><parent link="link{i - 1}"/>'
            f'<child link="link{i}_axis"/>{origin}<axis xyz="0 0 1"/>{limit}</joint>',
            f'<link name="link{i}">{_inertial(model.mass[k], model.com[k], model.inertia[k])}'
            "</link>",
            f'<joint name="link{i}_fixed" type="fixed"><parent link="link{i}_axis"/>'
            f'<child link="link{i}"/>{_origin(model.joint_post[k])}</joint>',
        ]
    parts += [
        f'<link name="{FLANGE}"/>',
        f'<joint name="flange_fixed" type="fixed"><parent link="link{model.n}"/>'
        f'<child link="{FLANGE}"/><origin xyz="0 0 0" rpy="0 0 0"/></joint>',
    ]
    p = model.payload
    if p.mass > 0.0:
        parts += [
            f'<link name="payload">{_inertial(p.mass, p.com, p.inertia)}</link>',
            f'<joint name="payload_fixed" type="fixed"><parent link="{FLANGE}"/>'
            '<child link="payload"/><origin xyz="0 0 0" rpy="0 0 0"/></joint>',
        ]
    parts.append("</robot>")
    return "\n".join(parts)


def build_pinocchio_model(model: ArmModel) -> pinocchio.Model:
    """A pinocchio model of ``model`` whose frames ``link1..linkn`` and ``flange`` are the
    canonical D-H link frames, with link inertias, payload and armature.

    Parameters
    ----------
    model
        The arm (either D-H convention; both reduce to the canonical chain).

    Returns
    -------
    pinocchio.Model
        ``nq = nv = n``; joint ``i`` is cosim's joint ``i - 1`` with the same angle (the
        theta offsets are inside the joint placements). Gravity is pinocchio's default,
        ``[0, 0, -9.81]`` in the base frame.
    """
    import pinocchio

    pm = pinocchio.buildModelFromXML(urdf(model))
    if pm.nq != model.n or pm.nv != model.n:
        raise RuntimeError(f"oracle: pinocchio model has nq={pm.nq}, expected {model.n}")
    pm.armature = np.asarray(model.gear_ratio**2 * model.rotor_inertia, dtype=np.float64)
    pm.damping = np.asarray(model.viscous, dtype=np.float64)
    pm.friction = np.asarray(model.coulomb, dtype=np.float64)
    return pm


def frames(pm: Any, q: np.ndarray) -> np.ndarray:
    """``(n + 1, 4, 4)``: the base (identity) then every link frame, by pinocchio."""
    import pinocchio

    data = pm.createData()
    pinocchio.framesForwardKinematics(pm, data, np.asarray(q, dtype=np.float64))
    n = pm.nq
    out = np.empty((n + 1, 4, 4))
    out[0] = np.eye(4)
    for k in range(n):
        out[k + 1] = data.oMf[pm.getFrameId(link_frame_name(k))].homogeneous
    return out


def flange_jacobian(pm: Any, q: np.ndarray) -> np.ndarray:
    """``(6, n)`` geometric Jacobian of the flange origin, base-frame axes, rows [v; ω]."""
    import pinocchio

    data = pm.createData()
    return np.array(
        pinocchio.computeFrameJacobian(
            pm,
            data,
            np.asarray(q, dtype=np.float64),
            pm.getFrameId(FLANGE),
            pinocchio.ReferenceFrame.LOCAL_WORLD_ALIGNED,
        )
    )
