"""Elementary transforms (cosim.robot._transforms), shared by the loader, FK and the UR IK."""

from __future__ import annotations

import math

import numpy as np

from cosim.robot import _ik_ur, kinematics, model
from cosim.robot._transforms import rigid_inverse, rot_x, rot_z, translation


def test_elementary_transforms_move_points_as_the_textbook_says() -> None:
    p = np.array([1.0, 2.0, 3.0, 1.0])
    np.testing.assert_allclose(rot_z(math.pi / 2) @ p, [-2.0, 1.0, 3.0, 1.0], atol=1e-15)
    np.testing.assert_allclose(rot_x(math.pi / 2) @ p, [1.0, -3.0, 2.0, 1.0], atol=1e-15)
    np.testing.assert_array_equal(translation(0.5, -1.0, 2.0) @ p, [1.5, 1.0, 5.0, 1.0])
    np.testing.assert_array_equal(translation(z=2.0), translation(0.0, 0.0, 2.0))
    rng = np.random.default_rng(0)
    for a, b, t in rng.normal(size=(20, 3)):
        T = rot_z(a) @ rot_x(b) @ translation(t, -t, 2 * t)
        np.testing.assert_allclose(rigid_inverse(T) @ T, np.eye(4), atol=1e-14)


def test_one_set_of_helpers() -> None:
    """The loader, the chain arrays and the UR geometry use these (no private copies)."""
    for module in (model, kinematics, _ik_ur):
        for name in ("_rx", "_rz", "_tx", "_tz", "_tr", "_inv"):
            assert not hasattr(module, name), (module.__name__, name)
