"""Forward kinematics, frames, Jacobian and pose error against independent references.

References: the pinocchio oracle (tests/golden/oracle.py, a URDF whose frames are the D-H
link frames) through the committed golden data, and live when pinocchio is installed;
textbook D-H matrices multiplied with numpy; closed-form special cases; central
differences.
"""

from __future__ import annotations

import importlib.util
import math
import sys
import tomllib
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import pytest

from cosim.robot.model import ArmModel, Payload, load_arm_model

GOLDEN = Path(__file__).resolve().parents[1] / "golden"


def _oracle() -> ModuleType:
    """tests/golden/oracle.py (skips the test when pinocchio is not installed)."""
    pytest.importorskip("pinocchio")
    name = "cosim_tests_golden_oracle"
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, GOLDEN / "oracle.py")
        assert spec is not None
        assert spec.loader is not None
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        spec.loader.exec_module(module)
    return sys.modules[name]


def _golden(name: str) -> dict[str, Any]:
    with np.load(GOLDEN / f"kinematics_{name}.npz") as f:
        return {k: f[k] for k in f.files}


def _dh_std(a: float, d: float, alpha: float, theta: float) -> np.ndarray:
    """The textbook standard D-H matrix Rz(θ) Tz(d) Tx(a) Rx(α), written out entry by entry
    (entry (1, 2) is -cos θ sin α: the article's typo is -sin θ sin α)."""
    ct, st, ca, sa = math.cos(theta), math.sin(theta), math.cos(alpha), math.sin(alpha)
    return np.array(
        [
            [ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0.0, sa, ca, d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def _fk_textbook(model: ArmModel, q: np.ndarray) -> list[np.ndarray]:
    """Link frames of a standard-D-H file from the textbook matrices (not cosim code)."""
    assert model.convention == "standard"
    T, out = np.eye(4), []
    for i in range(model.n):
        T = T @ _dh_std(model.a[i], model.d[i], model.alpha[i], q[i] + model.theta_offset[i])
        out.append(T)
    return out


def _steiner(mass: float, x: np.ndarray) -> np.ndarray:
    """Parallel-axis term m (|x|² I - x xᵀ)."""
    return mass * ((x @ x) * np.eye(3) - np.outer(x, x))


# ----------------------------------------------------------------------------- oracle


@pytest.mark.oracle
@pytest.mark.parametrize("name", ["ur5e", "ur5e_mdh"])
def test_oracle_reproduces_golden_data(name: str) -> None:
    """The committed golden data is what the committed oracle gives (live pinocchio)."""
    oracle = _oracle()
    g = _golden(name)
    pm = oracle.build_pinocchio_model(load_arm_model(name))
    for q, frames, J in zip(g["q"][:40], g["frames"][:40], g["jacobian"][:40], strict=True):
        np.testing.assert_allclose(oracle.frames(pm, q), frames, rtol=0, atol=1e-14)
        np.testing.assert_allclose(oracle.flange_jacobian(pm, q), J, rtol=0, atol=1e-14)


def test_golden_frames_are_the_textbook_dh_frames() -> None:
    """The oracle's link frames are the standard D-H frames of the Universal Robots table."""
    g = _golden("ur5e")
    model = load_arm_model("ur5e")
    for q, frames in zip(g["q"], g["frames"], strict=True):
        np.testing.assert_allclose(frames[0], np.eye(4), rtol=0, atol=0)
        np.testing.assert_allclose(frames[1:], _fk_textbook(model, q), rtol=0, atol=1e-12)


def test_golden_flange_agrees_between_conventions() -> None:
    std, mdh = _golden("ur5e"), _golden("ur5e_mdh")
    np.testing.assert_array_equal(std["q"], mdh["q"])
    np.testing.assert_allclose(std["frames"][:, -1], mdh["frames"][:, -1], rtol=0, atol=1e-12)
    np.testing.assert_allclose(std["com"], mdh["com"], rtol=0, atol=1e-12)


def test_golden_com_is_the_mass_weighted_link_com() -> None:
    """The oracle places each link's mass at com_i of D-H frame i (checks its inertials)."""
    g = _golden("ur5e")
    model = load_arm_model("ur5e")
    for q, com in zip(g["q"], g["com"], strict=True):
        frames = _fk_textbook(model, q)
        pts = [T[:3, :3] @ c + T[:3, 3] for T, c in zip(frames, model.com, strict=True)]
        expected = np.average(pts, axis=0, weights=model.mass)
        np.testing.assert_allclose(com, expected, rtol=0, atol=1e-12)


@pytest.mark.oracle
def test_oracle_inertias_payload_and_armature() -> None:
    """Each pinocchio body's spatial inertia, mapped to the base frame, is the link's
    (plus the payload on the last body); armature is gear_ratio² · rotor_inertia."""
    oracle = _oracle()
    import pinocchio

    base = load_arm_model("ur5e")
    payload = Payload(1.2, np.array([0.01, -0.02, 0.05]), np.diag([2e-3, 3e-3, 4e-3]))
    model = base.with_payload(payload)
    pm = oracle.build_pinocchio_model(model)
    assert np.all(pm.armature == 0.0)
    data = pm.createData()
    q = np.array([0.4, -1.2, 1.9, -0.3, 0.8, 2.2])
    pinocchio.forwardKinematics(pm, data, q)
    frames = _fk_textbook(model, q)
    for k in range(model.n):
        world = data.oMi[k + 1].act(pm.inertias[k + 1])
        R, p = frames[k][:3, :3], frames[k][:3, 3]
        m, c, inertia = model.mass[k], R @ model.com[k] + p, R @ model.inertia[k] @ R.T
        if k == model.n - 1:  # parallel-axis sum of link and payload about their joint com
            mp, cp, Ip = payload.mass, R @ payload.com + p, R @ payload.inertia @ R.T
            ctot = (m * c + mp * cp) / (m + mp)
            inertia = inertia + _steiner(m, c - ctot) + Ip + _steiner(mp, cp - ctot)
            m, c = m + mp, ctot
        assert world.mass == pytest.approx(m, abs=1e-12)
        np.testing.assert_allclose(world.lever, c, rtol=0, atol=1e-12)
        np.testing.assert_allclose(world.inertia, inertia, rtol=0, atol=1e-12)

    with (Path(__file__).resolve().parents[2] / "models/arms/ur5e.toml").open("rb") as fh:
        raw = tomllib.load(fh)
    raw["motors"] = {"gear_ratio": [101.0] * 6, "rotor_inertia": [1e-4] * 3 + [1e-5] * 3}
    motors = ArmModel.from_dict(raw)
    pm = oracle.build_pinocchio_model(motors)
    np.testing.assert_allclose(pm.armature, 101.0**2 * np.array([1e-4] * 3 + [1e-5] * 3))


# ------------------------------------------------------------------------ forward kinematics

from cosim.errors import InputError  # noqa: E402
from cosim.robot import kinematics as kin  # noqa: E402
from cosim.robot.arm import Arm  # noqa: E402


@pytest.fixture(scope="module")
def arm() -> Arm:
    return Arm.load("ur5e")


@pytest.fixture(scope="module")
def arm_mdh() -> Arm:
    return Arm.load("ur5e_mdh")


def _random_q(n: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-2 * np.pi, 2 * np.pi, size=(n, 6))


def test_zero_pose_flange_position(arm: Arm) -> None:
    """REFERENCE §1: (-0.8172, -0.2329, 0.0628) m, i.e. (a2 + a3, -(d4 + d6), d1 - d5)."""
    T = arm.fk(np.zeros(6))
    np.testing.assert_allclose(T[:3, 3], [-0.8172, -0.2329, 0.0628], rtol=0, atol=1e-12)
    np.testing.assert_allclose(T[:3, :3], [[1, 0, 0], [0, 0, -1], [0, 1, 0]], rtol=0, atol=1e-15)


def test_upright_pose_closed_form(arm: Arm) -> None:
    """Upright [0, -π/2, 0, -π/2, 0, 0]: links 2-3 vertical, flange at
    (0, -(d4 + d6), d1 - a2 - a3 + d5) looking along -y."""
    T = arm.fk([0.0, -np.pi / 2, 0.0, -np.pi / 2, 0.0, 0.0])
    np.testing.assert_allclose(T[:3, 3], [0.0, -0.2329, 1.0794], rtol=0, atol=1e-12)
    expected = [[-1, 0, 0], [0, 0, -1], [0, -1, 0]]
    np.testing.assert_allclose(T[:3, :3], expected, rtol=0, atol=1e-15)


def test_base_rotation_rotates_the_flange_about_z(arm: Arm) -> None:
    """Joint 1 turns the whole arm about the base z axis: T(q1 + φ) = Rz(φ) T(q1)."""
    q = np.array([0.4, -1.0, 1.2, -0.3, 0.9, 2.0])
    phi = 0.77
    Rz = np.eye(4)
    Rz[:2, :2] = [[np.cos(phi), -np.sin(phi)], [np.sin(phi), np.cos(phi)]]
    dq = np.array([phi, 0, 0, 0, 0, 0])
    np.testing.assert_allclose(arm.fk(q + dq), Rz @ arm.fk(q), atol=1e-14)


@pytest.mark.parametrize("name", ["ur5e", "ur5e_mdh"])
def test_fk_and_frames_match_pinocchio_golden(name: str) -> None:
    g = _golden(name)
    a = Arm.load(name)
    np.testing.assert_allclose(a.fk(g["q"]), g["frames"][:, -1], rtol=0, atol=1e-12)
    np.testing.assert_allclose(a.frames(g["q"]), g["frames"], rtol=0, atol=1e-12)
    for q, frames in zip(g["q"][:20], g["frames"][:20], strict=True):  # the single-call path
        np.testing.assert_allclose(a.fk(q), frames[-1], rtol=0, atol=1e-12)
        np.testing.assert_allclose(a.frames(q), frames, rtol=0, atol=1e-12)


def test_fk_matches_textbook_dh_on_random_configurations(arm: Arm) -> None:
    Q = _random_q(300, 11)
    T = arm.fk(Q)
    for q, Tq in zip(Q, T, strict=True):
        np.testing.assert_allclose(Tq, _fk_textbook(arm.model, q)[-1], rtol=0, atol=1e-12)


def test_standard_and_modified_files_give_the_same_flange(arm: Arm, arm_mdh: Arm) -> None:
    Q = _random_q(10_000, 12)
    np.testing.assert_allclose(arm.fk(Q), arm_mdh.fk(Q), rtol=0, atol=1e-12)


def test_fk_accepts_lists_and_returns_rigid_transforms(arm: Arm) -> None:
    T = arm.fk([0.1, 0.2, 0.3, 0.4, 0.5, 0.6])
    assert T.shape == (4, 4)
    np.testing.assert_array_equal(T[3], [0, 0, 0, 1])
    np.testing.assert_allclose(T[:3, :3].T @ T[:3, :3], np.eye(3), atol=1e-15)
    assert arm.fk(np.zeros((0, 6))).shape == (0, 4, 4)


@pytest.mark.oracle
def test_fk_and_jacobian_match_pinocchio_live(arm: Arm, arm_mdh: Arm) -> None:
    oracle = _oracle()
    for a in (arm, arm_mdh):
        pm = oracle.build_pinocchio_model(a.model)
        for q in _random_q(100, 13):
            np.testing.assert_allclose(a.frames(q), oracle.frames(pm, q), rtol=0, atol=1e-12)
            J = oracle.flange_jacobian(pm, q)
            np.testing.assert_allclose(a.jacobian(q), J, rtol=0, atol=1e-12)


# ------------------------------------------------------------------------------- Jacobian


@pytest.mark.parametrize("name", ["ur5e", "ur5e_mdh"])
def test_jacobian_matches_pinocchio_golden(name: str) -> None:
    g = _golden(name)
    a = Arm.load(name)
    np.testing.assert_allclose(a.jacobian(g["q"]), g["jacobian"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(a.jacobian(g["q"][7]), g["jacobian"][7], rtol=0, atol=1e-12)


def _skew_vee(S: np.ndarray) -> np.ndarray:
    return 0.5 * np.array([S[2, 1] - S[1, 2], S[0, 2] - S[2, 0], S[1, 0] - S[0, 1]])


def test_jacobian_matches_central_differences(arm: Arm) -> None:
    """v from dp/dq; ω from the skew part of (dR/dq) Rᵀ (not dR/dq alone: the article's
    error)."""
    h = 1e-6
    for q in _random_q(50, 14):
        J = arm.jacobian(q)
        R = arm.fk(q)[:3, :3]
        for i in range(6):
            dq = np.zeros(6)
            dq[i] = h
            Tp, Tm = arm.fk(q + dq), arm.fk(q - dq)
            v = (Tp[:3, 3] - Tm[:3, 3]) / (2 * h)
            w = _skew_vee((Tp[:3, :3] - Tm[:3, :3]) / (2 * h) @ R.T)
            np.testing.assert_allclose(J[:3, i], v, rtol=0, atol=1e-7)
            np.testing.assert_allclose(J[3:, i], w, rtol=0, atol=1e-7)


def test_jacobian_closed_form_columns_at_zero_pose(arm: Arm) -> None:
    """At q = 0, column 1 is [e_z × p; e_z] (p the flange position, the axis through the
    origin) and joint 2's axis is the z axis of Rx(π/2), i.e. -y."""
    J = arm.jacobian(np.zeros(6))
    p = np.array([-0.8172, -0.2329, 0.0628])
    np.testing.assert_allclose(J[:, 0], [-p[1], p[0], 0, 0, 0, 1], atol=1e-15)
    np.testing.assert_allclose(J[3:, 1], [0, -1, 0], atol=1e-15)  # z1 = Rx(π/2) z


# --------------------------------------------------------------------- pose error, singularity


def test_pose_error_resolves_tiny_rotations() -> None:
    """An error of 1e-12 rad is measured as such (arccos of the trace would say 0)."""
    for angle in (1e-12, 3e-9, 0.5, 3.0, np.pi):
        axis = np.array([1.0, -2.0, 0.5]) / np.linalg.norm([1.0, -2.0, 0.5])
        K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
        R = np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K  # Rodrigues
        Ta, Tb = np.eye(4), np.eye(4)
        Tb[:3, :3] = R
        Tb[:3, 3] = [3e-11, 0, -4e-11]
        pos, ori = kin.pose_error(Ta, Tb)
        assert pos == pytest.approx(5e-11, rel=1e-9)
        assert ori == pytest.approx(angle, rel=1e-6, abs=1e-15)


def test_pose_error_batch_and_broadcast(arm: Arm) -> None:
    Q = _random_q(5, 15)
    T = arm.fk(Q)
    pos, ori = kin.pose_error(T, T[0])
    assert pos.shape == ori.shape == (5,)
    assert pos[0] == 0.0
    assert ori[0] == pytest.approx(0.0, abs=1e-15)
    for k in range(1, 5):
        p, o = kin.pose_error(T[k], T[0])
        assert (pos[k], ori[k]) == (p, o)
        assert p == pytest.approx(np.linalg.norm(T[k][:3, 3] - T[0][:3, 3]), rel=1e-14)


def test_rotation_error_is_symmetric_and_batched(arm: Arm) -> None:
    T = arm.fk(_random_q(4, 16))
    a = kin.rotation_error(T[:, :3, :3], T[::-1, :3, :3])
    b = kin.rotation_error(T[::-1, :3, :3], T[:, :3, :3])
    np.testing.assert_allclose(a, b, rtol=1e-12)
    assert kin.rotation_error(T[0][:3, :3], T[0][:3, :3]) == pytest.approx(0.0, abs=1e-15)


def test_rotation_parts_are_sine_axis_and_cosine() -> None:
    """The one rotation-angle formula (used by rotation_angle and the DLS error): against
    scipy's rotation vectors, angles from 1e-12 rad to just below π."""
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(17)
    axes = rng.normal(size=(200, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = np.concatenate([10 ** rng.uniform(-12, 0, 100), rng.uniform(1, np.pi - 1e-6, 100)])
    for a, th in zip(axes, angles, strict=True):
        R = Rotation.from_rotvec(th * a).as_matrix()
        vx, vy, vz, s, c = kin.rotation_parts(R)
        np.testing.assert_allclose([vx, vy, vz], np.sin(th) * a, rtol=0, atol=1e-15)
        assert s == pytest.approx(np.sin(th), rel=1e-9, abs=1e-16)
        assert c == pytest.approx(np.cos(th), rel=0, abs=1e-15)
        assert kin.rotation_angle(np.eye(3), R) == pytest.approx(th, rel=1e-9, abs=1e-16)


def test_manipulability_is_sqrt_det_jjt_and_vanishes_at_singularities(arm: Arm) -> None:
    """Against sqrt(det(J Jᵀ)) of pinocchio's Jacobians away from the singular special
    poses (there sqrt of a rounded ~1e-18 determinant is ~1e-9: |det J| is exact to 1e-16)."""
    g = _golden("ur5e")
    J = g["jacobian"][5:]
    expected = np.sqrt(np.linalg.det(J @ np.swapaxes(J, 1, 2)))
    np.testing.assert_allclose(arm.manipulability(g["q"][5:]), expected, rtol=1e-8)
    assert isinstance(arm.manipulability(g["q"][5]), float)
    for q in ([0, 0, 0, 0, 0, 0], [0.3, -1.1, 0.0, -0.7, 1.2, 0.4], [0.3, -1.1, 1.3, -0.7, 0, 0.4]):
        assert arm.manipulability(q) < 1e-15
    assert arm.manipulability([0.3, -1.1, 1.3, -0.7, 1.2, 0.4]) > 1e-2


def _planar(a: list[float]) -> Arm:
    """A planar arm: standard D-H, every axis along z, link lengths ``a``."""
    n = len(a)
    return Arm(ArmModel.from_dict({
        "dh": {"a": a, "d": [0.0] * n, "alpha": [0.0] * n},
        "links": {"mass": [1.0] * n, "com": [[0.0, 0.0, 0.0]] * n,
                  "inertia": [[0.01, 0, 0, 0.01, 0, 0.01]] * n},
        "limits": {"q_min": [-np.pi] * n, "q_max": [np.pi] * n, "qd_max": [1.0] * n,
                   "tau_max": [10.0] * n},
    }))  # fmt: skip


def test_manipulability_of_arms_with_fewer_than_six_joints() -> None:
    """Before: sqrt(det(J Jᵀ)) of the 6 x n Jacobian, identically 0 for n < 6. Now
    sqrt(det(Jᵀ J)); for the planar two-link arm (J_v columns z × (p - p_i), J_ω = z)
    that is sqrt(a1² a2² sin² q2 + a1²) in closed form."""
    a1, a2 = 0.4, 0.3
    arm2 = _planar([a1, a2])
    rng = np.random.default_rng(5)
    Q = rng.uniform(-np.pi, np.pi, (50, 2))
    expected = np.sqrt(a1**2 * a2**2 * np.sin(Q[:, 1]) ** 2 + a1**2)
    np.testing.assert_allclose(arm2.manipulability(Q), expected, rtol=1e-12)
    assert isinstance(arm2.manipulability([0.3, 0.5]), float)
    # two joints on one axis (a1 = 0): the columns coincide, J has rank 1, w = 0
    assert _planar([0.0, 0.3]).manipulability([0.3, -0.7]) < 1e-15


# ----------------------------------------------------------------------------- bad input


@pytest.mark.parametrize("method", ["fk", "frames", "jacobian", "manipulability", "branch_signs"])
def test_bad_q_raises_input_error(arm: Arm, method: str) -> None:
    f = getattr(arm, method)
    with pytest.raises(InputError, match=r"^q: expected shape \(6,\) or \(N, 6\), got \(5,\)$"):
        f(np.zeros(5))
    with pytest.raises(InputError, match=r"^q: expected shape"):
        f(np.zeros((2, 3, 6)))
    with pytest.raises(InputError, match=r"^q: must be finite \(no nan or inf\)$"):
        f([0, 0, np.nan, 0, 0, 0])
    Q = np.zeros((4, 6))
    Q[2, 1] = np.inf
    with pytest.raises(InputError, match=r"^q: must be finite \(no nan or inf\) \(row 2\)$"):
        f(Q)


def test_pose_error_bad_input() -> None:
    with pytest.raises(InputError, match=r"^T_a: expected shape \(4, 4\) or \(N, 4, 4\)"):
        kin.pose_error(np.eye(3), np.eye(4))
    T = np.eye(4)
    T[0, 3] = np.nan
    with pytest.raises(InputError, match="must be finite"):
        kin.pose_error(T, np.eye(4))
