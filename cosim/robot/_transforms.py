"""Elementary 4x4 rigid transforms (numpy, for building and checking chains once).

The hot kernels never build these (they write the products out, :mod:`cosim.robot._chain`);
the arm loader (:mod:`cosim.robot.model`), the chain arrays of
:mod:`cosim.robot.kinematics` and the UR geometry of :mod:`cosim.robot._ik_ur` do.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


def rot_x(angle: float) -> Array:
    """``Rx(angle)``: rotation about x [rad]."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[1.0, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1]])


def rot_z(angle: float) -> Array:
    """``Rz(angle)``: rotation about z [rad]."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def translation(x: float = 0.0, y: float = 0.0, z: float = 0.0) -> Array:
    """``T(x, y, z)``: pure translation [m]."""
    T = np.eye(4)
    T[0, 3], T[1, 3], T[2, 3] = x, y, z
    return T


def rigid_inverse(T: Array) -> Array:
    """``T⁻¹ = [Rᵀ, -Rᵀ p]`` of a rigid transform ``T = [R, p]``."""
    out = np.eye(4)
    out[:3, :3] = T[:3, :3].T
    out[:3, 3] = -T[:3, :3].T @ T[:3, 3]
    return out
