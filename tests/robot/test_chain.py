"""The chain primitives against plain numpy products of the textbook matrices."""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial.transform import Rotation

from cosim.robot._chain import joint_local, rigid_mul


def _random_rigid(rng: np.random.Generator) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.random(random_state=rng).as_matrix()
    T[:3, 3] = rng.normal(size=3)
    return T


def _rz(theta: float) -> np.ndarray:
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def test_joint_local_is_pre_rz_post() -> None:
    rng = np.random.default_rng(3)
    out = np.empty((4, 4))
    for _ in range(50):
        pre, post, theta = _random_rigid(rng), _random_rigid(rng), rng.uniform(-7, 7)
        joint_local(pre, theta, post, out)
        np.testing.assert_allclose(out, pre @ _rz(theta) @ post, rtol=0, atol=1e-14)


def test_rigid_mul_is_matrix_product() -> None:
    rng = np.random.default_rng(4)
    out = np.empty((4, 4))
    for _ in range(50):
        A, B = _random_rigid(rng), _random_rigid(rng)
        rigid_mul(A, B, out)
        np.testing.assert_allclose(out, A @ B, rtol=0, atol=1e-14)
