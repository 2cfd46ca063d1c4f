"""Servo parameters and plants: docs/servo.md's derived values, the arm file's motor table,
and the transfer functions against closed forms and state-space models built from the
equations of motion."""

from __future__ import annotations

import math
import subprocess
import sys
from dataclasses import replace

import control
import numpy as np
import pytest

from cosim.errors import ConfigError, InputError
from cosim.robot import dynamics as dyn
from cosim.robot.model import load_arm_model
from cosim.servo import (
    ServoParams,
    coupled_frequency,
    from_arm,
    joint_plant,
    link_inertia,
    servo_tf,
)

Q_NOMINAL = np.array([0.0, -1.2, 1.4, -1.6, -1.57, 0.0])


@pytest.fixture(scope="module")
def motors():
    return load_arm_model("ur5e_motors")


def _freq(sys_: control.TransferFunction, w: np.ndarray) -> np.ndarray:
    return np.asarray(sys_(1j * w), dtype=complex).reshape(-1)


def test_import_is_lazy() -> None:
    code = (
        "import sys, cosim.servo\n"
        "heavy = [m for m in ('control', 'scipy.optimize', 'scipy.signal', 'cosim.robot',"
        " 'matplotlib') if m in sys.modules]\n"
        "print(heavy)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_defaults_and_derived_values_are_the_spec_table() -> None:
    p = ServoParams()
    assert (p.gear_ratio, p.rotor_inertia, p.torque_constant) == (101.0, 1e-4, 0.11)
    assert p.current_limit == math.inf
    assert p.mode == "rigid"
    assert p.substeps == 10
    assert pytest.approx(101.0**2 * 1e-4, rel=1e-15) == p.J
    assert p.B == 0.0
    assert p.tau_max == math.inf
    assert p.omega_c == pytest.approx(2 * math.pi * 1000.0, rel=1e-15)
    q = ServoParams(current_limit=3.0, motor_viscous=2e-5)
    assert q.tau_max == pytest.approx(101.0 * 0.11 * 3.0, rel=1e-15)
    assert pytest.approx(101.0**2 * 2e-5, rel=1e-15) == q.B
    assert p.n is None
    assert ServoParams(mode=2).mode == "bench"  # the block's integer code


def test_per_joint_arrays_and_joint_selection() -> None:
    p = ServoParams(rotor_inertia=[1e-4, 1e-4, 1e-5], coulomb=2.0)
    assert p.n == 3
    assert not p.rotor_inertia.flags.writeable
    j2 = p.joint(2)
    assert j2.rotor_inertia == 1e-5
    assert j2.coulomb == 2.0
    assert j2.n is None
    np.testing.assert_allclose(p.J, 101.0**2 * np.array([1e-4, 1e-4, 1e-5]), rtol=1e-15)
    assert p.value("coulomb") == 2.0
    assert p.value("rotor_inertia", 0) == 1e-4


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"gear_ratio": -1}, "ServoParams.gear_ratio: must be finite and > 0, got -1.0"),
        (
            {"rotor_inertia": [1e-4, -1.0]},
            "ServoParams.rotor_inertia: must be finite and >= 0, got -1.0 at joint 2",
        ),
        ({"current_limit": 0.0}, "ServoParams.current_limit: must be > 0, got 0.0"),
        (
            {"coulomb_velocity": math.nan},
            "ServoParams.coulomb_velocity: must be finite and > 0, got nan",
        ),
        (
            {"torque_constant": "big"},
            "ServoParams.torque_constant: must be a number or one number per joint, got 'big'",
        ),
        (
            {"gear_ratio": [101, 101], "coulomb": [1, 2, 3]},
            "ServoParams.coulomb: has 3 values but gear_ratio has 2 (one value per joint, or a "
            "scalar)",
        ),
        ({"substeps": 0}, "ServoParams.substeps: must be an integer >= 1, got 0"),
        (
            {"mode": "rigd"},
            "ServoParams.mode: must be 'rigid', 'flexible' or 'bench' (0, 1, 2), got 'rigd' "
            "(did you mean 'rigid'?)",
        ),
        (
            {"mode": "bench", "rotor_inertia": 0.0},
            "ServoParams.rotor_inertia: must be > 0 in the bench mode (the servo integrates the "
            "rotor), got 0.0",
        ),
    ],
)
def test_invalid_parameters_are_named(kwargs, message) -> None:
    with pytest.raises(InputError) as info:
        ServoParams(**kwargs)
    assert str(info.value) == message


def test_from_dict_keys_the_block_and_file() -> None:
    with pytest.raises(ConfigError) as info:
        ServoParams.from_dict({"gear_ration": 100}, file="d.toml", key="servo")
    assert str(info.value) == (
        "d.toml: servo.gear_ration: unknown servo parameter (did you mean 'gear_ratio'?)"
    )
    with pytest.raises(ConfigError) as info:
        ServoParams.from_dict({"gear_stiffness": -3e4}, file="d.toml", key="servo")
    assert str(info.value) == "d.toml: servo.gear_stiffness: must be finite and > 0, got -30000.0"


def test_from_arm_reads_the_motor_table(motors) -> None:
    p = from_arm(motors)
    np.testing.assert_array_equal(p.gear_ratio, motors.gear_ratio)
    np.testing.assert_array_equal(p.rotor_inertia, motors.rotor_inertia)
    np.testing.assert_array_equal(p.coulomb, motors.coulomb)
    np.testing.assert_array_equal(p.coulomb_velocity, motors.coulomb_velocity)
    assert p.torque_constant == 0.11
    assert p.mode == "rigid"
    # the arm file's viscous friction is joint side: Bm = b / N^2, so B = N^2 Bm = b
    b = np.array([1.0, 2.0, 3.0, 0.1, 0.2, 0.3])
    pv = from_arm(replace(motors, viscous=b))
    np.testing.assert_allclose(pv.B, b, rtol=1e-15)
    # overrides, and an invalid one named with the arm file
    assert from_arm(motors, torque_constant=0.035).torque_constant == 0.035
    with pytest.raises(ConfigError) as info:
        from_arm(motors, gear_stiffness=0.0)
    assert str(info.value).endswith(
        "ur5e_motors.toml: motors.gear_stiffness: must be finite and > 0, got 0.0"
    )


def test_servo_tf_bench_rigid_flexible_against_closed_forms() -> None:
    p = ServoParams(motor_viscous=3e-5, gear_damping=4.0, torque_bandwidth=500.0)
    J, B, k, c = 101.0**2 * 1e-4, 101.0**2 * 3e-5, 3e4, 4.0
    w = np.logspace(-1, 4, 50)
    s = 1j * w
    np.testing.assert_allclose(
        _freq(servo_tf(p, mode="bench"), w), 1 / (J * s**2 + B * s), rtol=1e-12
    )
    wc, z = 2 * math.pi * 500.0, 0.7
    rigid = servo_tf(p)
    np.testing.assert_allclose(_freq(rigid, w), wc**2 / (s**2 + 2 * z * wc * s + wc**2), rtol=1e-12)
    poles = np.sort_complex(rigid.poles())
    expected = np.sort_complex(-z * wc + np.array([1, -1]) * 1j * wc * math.sqrt(1 - z * z))
    np.testing.assert_allclose(poles, expected, rtol=1e-12)
    flex = servo_tf(p, mode="flexible")  # link held: tau = (c s + k) theta
    np.testing.assert_allclose(
        _freq(flex, w), (c * s + k) / (J * s**2 + (B + c) * s + k), rtol=1e-12
    )
    arrays = ServoParams(rotor_inertia=[1e-4, 1e-5])
    with pytest.raises(InputError) as info:
        servo_tf(arrays)
    assert str(info.value) == "joint: the parameters describe 2 joints; pass the joint index"
    with pytest.raises(InputError) as info:
        servo_tf(arrays, 2)
    assert str(info.value) == "joint: index 2 out of range for 2 joints (0..1)"


def test_link_inertia_is_the_rnea_response_to_a_unit_acceleration(motors) -> None:
    """M_jj from CRBA (the plant's) equals e_j^T tau(q, 0, e_j) by RNEA with no gravity."""
    for j in range(6):
        qdd = np.zeros(6)
        qdd[j] = 1.0
        tau = dyn.inverse_dynamics(
            motors, Q_NOMINAL, np.zeros(6), qdd, gravity=[0, 0, 0], motors=False
        )
        assert link_inertia(motors, j, Q_NOMINAL) == pytest.approx(tau[j], rel=1e-12)


def test_joint_plant_is_the_rigid_linearisation(motors) -> None:
    w = np.logspace(-1, 4, 40)
    s = 1j * w
    b = np.array([0.0, 7.0, 0.0, 0.0, 0.5, 0.0])
    arm = replace(motors, viscous=b)
    for j in range(6):
        qdd = np.zeros(6)
        qdd[j] = 1.0
        M = dyn.inverse_dynamics(arm, Q_NOMINAL, np.zeros(6), qdd, gravity=[0, 0, 0], motors=False)[
            j
        ]
        J = arm.gear_ratio[j] ** 2 * arm.rotor_inertia[j]
        P = joint_plant(arm, j, Q_NOMINAL)
        np.testing.assert_allclose(_freq(P, w), 1 / ((J + M) * s**2 + b[j] * s), rtol=1e-10)
        lagged = joint_plant(arm, j, Q_NOMINAL, torque_loop=True)
        wc = 2 * math.pi * 1000.0
        np.testing.assert_allclose(
            _freq(lagged, w), _freq(P, w) * wc**2 / (s**2 + 1.4 * wc * s + wc**2), rtol=1e-10
        )
    # an explicit load inertia replaces M_jj; q is then not needed
    P = joint_plant(arm, 1, load_inertia=2.0)
    np.testing.assert_allclose(_freq(P, w), 1 / ((1.0201 + 2.0) * s**2 + 7.0 * s), rtol=1e-12)


def test_flexible_plant_matches_the_two_mass_state_space_and_resonates_at_the_coupled_frequency(
    motors,
) -> None:
    """State x = [theta, omega, q, qd] from J th'' + B th' + k(th - q) + c(th' - q') = u,
    M q'' = k(th - q) + c(th' - q')."""
    p = from_arm(motors, gear_damping=3.0, motor_viscous=np.full(6, 2e-4))
    for j in (0, 4):
        M = link_inertia(motors, j, Q_NOMINAL)
        J, B = float(p.J[j]), float(p.B[j])
        k, c = 3e4, 3.0
        A = np.array(
            [
                [0, 1, 0, 0],
                [-k / J, -(B + c) / J, k / J, c / J],
                [0, 0, 0, 1],
                [k / M, c / M, -k / M, -c / M],
            ]
        )
        ss = control.ss(A, [[0], [1 / J], [0], [0]], [[0, 0, 1, 0]], [[0]])
        w = np.logspace(0, 4, 60)
        P = joint_plant(motors, j, Q_NOMINAL, params=p, flexible=True)
        np.testing.assert_allclose(_freq(P, w), _freq(ss, w), rtol=1e-8)
    # undamped: poles 0, 0, +-j w with w = sqrt(k (1/J + 1/M))
    p0 = from_arm(motors)
    M = link_inertia(motors, 2, Q_NOMINAL)
    poles = joint_plant(motors, 2, Q_NOMINAL, flexible=True).poles()
    w = coupled_frequency(p0, M, 2)
    assert w == pytest.approx(math.sqrt(3e4 * (1 / (101.0**2 * 1e-4) + 1 / M)), rel=1e-15)
    np.testing.assert_allclose(np.sort(np.abs(poles.imag))[-2:], [w, w], rtol=1e-9)
    np.testing.assert_allclose(poles.real, 0.0, atol=1e-9 * w)
    # every joint at once
    Ms = np.array([link_inertia(motors, j, Q_NOMINAL) for j in range(6)])
    np.testing.assert_allclose(
        coupled_frequency(p0, Ms), [coupled_frequency(p0, Ms[j], j) for j in range(6)], rtol=1e-15
    )


def test_an_arm_without_motors_gives_the_bare_link_inertia() -> None:
    rigid = load_arm_model("ur5e")
    P = joint_plant(rigid, 3, Q_NOMINAL)
    M = link_inertia(rigid, 3, Q_NOMINAL)
    np.testing.assert_allclose(np.asarray(P.den[0][0]) / P.num[0][0][-1], [M, 0.0, 0.0], rtol=1e-12)
    with pytest.raises(ConfigError) as info:
        from_arm(rigid, mode="flexible")
    assert str(info.value).endswith(
        "ur5e.toml: motors.rotor_inertia: must be > 0 in the flexible mode (the servo "
        "integrates the rotor), got 0.0 at joint 1"
    )


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        (
            {"joint": 6, "q": Q_NOMINAL},
            "joint: index 6 out of range for 6 joints (0..5, "
            "0-based; 'joint 1'..'joint 6' counts from 1)",
        ),
        (
            {"joint": "elbo", "q": Q_NOMINAL},
            "joint: 'elbo' is no joint of UR5e (class-typical "
            "motors): give 'joint 1'..'joint 6', or a joint name (shoulder_pan, shoulder_lift, "
            "elbow, wrist_1, wrist_2, wrist_3), or a 0-based index 0..5",
        ),
        ({"joint": 1}, "q: a configuration is needed to evaluate M_jj (or pass load_inertia)"),
        ({"joint": 1, "q": [0, 1]}, "q: expected shape (6,), got (2,)"),
        ({"joint": 1, "load_inertia": -1.0}, "load_inertia: must be finite and > 0, got -1.0"),
        (
            {"joint": 1, "load_inertia": 1.0, "flexible": True, "torque_loop": True},
            "torque_loop: the flexible servo has no torque loop (docs/servo.md)",
        ),
    ],
)
def test_joint_plant_errors(motors, kwargs, message) -> None:
    with pytest.raises(InputError) as info:
        joint_plant(motors, **kwargs)
    assert str(info.value) == message


def test_one_joint_numbering_convention_names_the_same_joint_three_ways() -> None:
    """Issue 19: the CLI counted joints 1..6 while joint_plant(arm, 2, ...) was the third.
    A 0-based index (as into q), "joint 3" (as the CLI and the tables count) and the arm
    file's name all name the elbow; its plant is the elbow's by the mass matrix itself."""
    from cosim.robot.dynamics import mass_matrix

    arm = load_arm_model("ur5e_motors")
    assert arm.joint_names[2] == "elbow"
    plants = [joint_plant(arm, j, Q_NOMINAL) for j in (2, "joint 3", "elbow")]
    for P in plants[1:]:
        np.testing.assert_array_equal(P.den[0][0], plants[0].den[0][0])
    M = mass_matrix(arm, np.asarray(Q_NOMINAL), motors=False)
    N, Jm = arm.gear_ratio[2], arm.rotor_inertia[2]
    assert plants[0].den[0][0][0] / plants[0].num[0][0][-1] == pytest.approx(
        N**2 * Jm + M[2, 2], rel=1e-12
    )
    assert arm.joint_label(2) == "joint 3 (elbow)"
