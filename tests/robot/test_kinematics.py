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
