"""Argument handling shared by the whole robot package (cosim.robot._validate).

The free functions take an ArmModel or an Arm; bad arguments of any kind (wrong type,
non-numeric, complex, non-finite, empty, mismatched batches) give one-line InputErrors
naming the argument, with one wording for "not finite".
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from cosim.errors import CosimError, InputError
from cosim.robot import dynamics as dyn
from cosim.robot import ik as ikmod
from cosim.robot import kinematics as kin
from cosim.robot import selection
from cosim.robot.arm import Arm
from cosim.robot.trajectory import Limits, cartesian_line

Q = np.array([0.3, -1.1, 1.3, -0.7, 0.9, 0.4])
Q0 = np.array([0.1, -1.2, 1.4, -1.5, 1.2, 0.3])


@pytest.fixture(scope="module")
def arm() -> Arm:
    return Arm.load("ur5e")


# ------------------------------------------------------------------- Arm or ArmModel


def test_free_functions_accept_an_arm_as_well_as_its_model(arm: Arm) -> None:
    """Before: kinematics.fk(arm, q) died on "cannot create weak reference to 'Arm'"."""
    m = arm.model
    T = kin.fk(m, Q)
    np.testing.assert_array_equal(kin.fk(arm, Q), T)
    np.testing.assert_array_equal(kin.fk(arm, np.stack([Q, Q0]))[0], T)
    np.testing.assert_array_equal(kin.frames(arm, Q), kin.frames(m, Q))
    np.testing.assert_array_equal(kin.jacobian(arm, Q), kin.jacobian(m, Q))
    assert kin.manipulability(arm, Q) == kin.manipulability(m, Q)
    np.testing.assert_array_equal(kin.branch_signs(arm, Q), kin.branch_signs(m, Q))
    np.testing.assert_array_equal(kin.chain_arrays(arm), kin.chain_arrays(m))
    r_arm, r_model = ikmod.ik(arm, T, Q0), ikmod.ik(m, T, Q0)
    np.testing.assert_array_equal(r_arm.q, r_model.q)
    np.testing.assert_array_equal(ikmod.ik_all(arm, T), ikmod.ik_all(m, T))
    np.testing.assert_array_equal(ikmod.ik_best(arm, T, Q0), ikmod.ik_best(m, T, Q0))
    np.testing.assert_array_equal(
        ikmod.restart_configurations(arm, 3, 1), ikmod.restart_configurations(m, 3, 1)
    )
    z = np.zeros(6)
    np.testing.assert_array_equal(dyn.inverse_dynamics(arm, Q, z, z), dyn.gravity_torque(m, Q))
    np.testing.assert_array_equal(dyn.mass_matrix(arm, Q), dyn.mass_matrix(m, Q))
    np.testing.assert_array_equal(dyn.kernel_params(arm).pack, dyn.kernel_params(m).pack)
    assert dyn.check_torque_limits(arm, z).ok
    assert selection.move_duration(arm, Q0, Q) == selection.move_duration(m, Q0, Q)
    np.testing.assert_array_equal(Limits.from_arm(arm).qd_max, m.qd_max)
    line = cartesian_line(arm, T, kin.fk(m, Q + 0.01), Q, samples=5)
    np.testing.assert_array_equal(line.q, cartesian_line(m, T, kin.fk(m, Q + 0.01), Q, samples=5).q)


@pytest.mark.parametrize(
    "call",
    [
        lambda x: kin.fk(x, Q),
        lambda x: kin.jacobian(x, Q),
        lambda x: ikmod.ik(x, np.eye(4), Q0),
        lambda x: ikmod.ik_all(x, np.eye(4)),
        lambda x: ikmod.ik_best(x, np.eye(4), Q0),
        lambda x: dyn.inverse_dynamics(x, Q, Q, Q),
        lambda x: dyn.check_torque_limits(x, Q),
        lambda x: selection.select(x, np.eye(4), Q0),
    ],
)
def test_anything_else_is_an_input_error_naming_the_model(call: Callable[[Any], Any]) -> None:
    with pytest.raises(InputError, match=r"^model: expected an ArmModel or an Arm, got str$"):
        call("ur5e")


def test_cartesian_line_names_its_arm_argument(arm: Arm) -> None:
    with pytest.raises(InputError, match=r"^arm: expected an ArmModel or an Arm, got NoneType$"):
        cartesian_line(None, np.eye(4), np.eye(4), Q)  # type: ignore[arg-type]
    assert issubclass(InputError, CosimError)
