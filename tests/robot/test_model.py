"""Arm files: loading, validation errors word for word, and the two D-H files agreeing."""

from __future__ import annotations

import math
import tomllib
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from cosim.errors import ConfigError, InputError
from cosim.robot.arm import Arm
from cosim.robot.model import ARMS_DIR, ArmModel, Payload, load_arm_model, shipped_arms


def _raw(path: Path) -> dict[str, Any]:
    with path.open("rb") as fh:
        return tomllib.load(fh)


def _rz(theta: float) -> np.ndarray:
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def _link_frames(model: ArmModel, q: np.ndarray) -> list[np.ndarray]:
    """Link frames straight from the documented canonical chain (not the kinematics code)."""
    T, out = np.eye(4), []
    for i in range(model.n):
        T = T @ model.joint_pre[i] @ _rz(q[i] + model.theta_offset[i]) @ model.joint_post[i]
        out.append(T)
    return out


def test_shipped_arm_loads_with_defaults(ur5e_path: Path) -> None:
    m = load_arm_model(ur5e_path)
    assert m.n == 6
    assert m.convention == "standard"
    np.testing.assert_array_equal(m.gear_ratio, np.ones(6))
    np.testing.assert_array_equal(m.rotor_inertia, np.zeros(6))
    assert m.payload.mass == 0.0
    assert not m.a.flags.writeable


def test_bare_name_finds_shipped_file() -> None:
    assert load_arm_model("ur5e").name == "UR5e"


def test_zero_pose_flange_from_chain(ur5e_path: Path) -> None:
    T = _link_frames(load_arm_model(ur5e_path), np.zeros(6))[-1]
    np.testing.assert_allclose(T[:3, 3], [-0.8172, -0.2329, 0.0628], atol=1e-12)


def test_standard_and_modified_files_describe_the_same_bodies(
    ur5e_path: Path, ur5e_mdh_path: Path
) -> None:
    """Each link's COM and inertia, mapped to the base frame, agree at random poses."""
    std, mdh = load_arm_model(ur5e_path), load_arm_model(ur5e_mdh_path)
    rng = np.random.default_rng(7)
    for q in rng.uniform(-math.pi, math.pi, size=(20, 6)):
        for i, (Ts, Tm) in enumerate(zip(_link_frames(std, q), _link_frames(mdh, q), strict=True)):
            com_s = Ts[:3, :3] @ std.com[i] + Ts[:3, 3]
            com_m = Tm[:3, :3] @ mdh.com[i] + Tm[:3, 3]
            np.testing.assert_allclose(com_m, com_s, atol=1e-12)
            Is = Ts[:3, :3] @ std.inertia[i] @ Ts[:3, :3].T
            Im = Tm[:3, :3] @ mdh.inertia[i] @ Tm[:3, :3].T
            np.testing.assert_allclose(Im, Is, atol=1e-14)
        np.testing.assert_allclose(_link_frames(mdh, q)[-1], _link_frames(std, q)[-1], atol=1e-12)


# ------------------------------------------------------------------ validation, word for word


def _error(data: dict[str, Any]) -> str:
    with pytest.raises(ConfigError) as info:
        ArmModel.from_dict(data, file="arm.toml")
    return str(info.value)


@pytest.fixture
def data(ur5e_path: Path) -> dict[str, Any]:
    return _raw(ur5e_path)


def test_missing_table(data: dict[str, Any]) -> None:
    del data["links"]
    assert _error(data) == "arm.toml: links: missing table"


def test_missing_key(data: dict[str, Any]) -> None:
    del data["dh"]["d"]
    assert _error(data) == "arm.toml: dh.d: missing key"


def test_unknown_key_with_suggestion(data: dict[str, Any]) -> None:
    data["limits"]["qd_maxx"] = [1.0] * 6
    assert _error(data) == "arm.toml: limits.qd_maxx: unknown key (did you mean 'qd_max'?)"


def test_unknown_top_level_key(data: dict[str, Any]) -> None:
    data["gravity"] = [0, 0, -9.81]
    assert _error(data) == "arm.toml: gravity: unknown key"


def test_wrong_length(data: dict[str, Any]) -> None:
    data["links"]["mass"] = [1.0] * 5
    assert _error(data) == "arm.toml: links.mass: expected shape (6,), got shape (5,)"


def test_non_numeric(data: dict[str, Any]) -> None:
    data["dh"]["d"] = ["a"] * 6
    assert _error(data) == "arm.toml: dh.d: must be a number or an array of numbers"


def test_non_positive_mass(data: dict[str, Any]) -> None:
    data["links"]["mass"][2] = 0.0
    assert _error(data) == "arm.toml: links.mass: mass of link 3 must be > 0, got 0.0"


def test_inertia_not_positive_definite(data: dict[str, Any]) -> None:
    data["links"]["inertia"][1] = [1.0, 2.0, 0.0, 1.0, 0.0, 1.0]
    assert _error(data).startswith(
        "arm.toml: links.inertia[1]: inertia is not positive definite (eigenvalues"
    )


def test_inertia_breaks_triangle_inequality(data: dict[str, Any]) -> None:
    data["links"]["inertia"][0] = [1.0, 0.0, 0.0, 1.0, 0.0, 3.0]
    assert _error(data) == (
        "arm.toml: links.inertia[0]: inertia breaks the triangle inequality of principal "
        "moments (1 + 1 < 3)"
    )


def test_limits_order(data: dict[str, Any]) -> None:
    data["limits"]["q_min"][4] = 7.0
    assert _error(data) == "arm.toml: limits.q_min: joint 5: q_min must be < q_max"


def test_nan_rejected(data: dict[str, Any]) -> None:
    data["dh"]["a"][1] = float("nan")
    assert _error(data) == "arm.toml: dh.a: must be finite (no nan or inf)"


def test_bad_convention(data: dict[str, Any]) -> None:
    data["convention"] = "craig"
    assert _error(data) == "arm.toml: convention: must be 'standard' or 'modified', got 'craig'"


def test_negative_friction(data: dict[str, Any]) -> None:
    data["motors"] = {"viscous": [-1.0] * 6}
    assert _error(data) == "arm.toml: motors.viscous: must be >= 0 for every joint"


def test_malformed_toml_names_line_and_column(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\n[dh]\na = 0.0 0.0\n')
    with pytest.raises(ConfigError) as info:
        load_arm_model(bad)
    msg = str(info.value)
    assert msg.startswith(f"{bad}: malformed TOML: ")
    assert msg.endswith("(at line 3, column 9)")


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="no such arm file"):
        load_arm_model(tmp_path / "nope.toml")


UNKNOWN_UR6 = (
    "unknown arm 'ur6'; shipped arms: ur5e, ur5e_mdh, ur5e_motors (or give a path to an arm file)"
)


def test_shipped_arms_are_the_files_in_models_arms() -> None:
    files = sorted(
        p.stem for p in (Path(__file__).resolve().parents[2] / "models" / "arms").glob("*.toml")
    )
    assert shipped_arms() == files == ["ur5e", "ur5e_mdh", "ur5e_motors"]
    assert ARMS_DIR.is_dir()


def test_an_unknown_bare_name_lists_the_shipped_arms(tmp_path: Path, monkeypatch) -> None:
    for load in (load_arm_model, Arm.load):
        with pytest.raises(ConfigError) as info:
            load("ur6")
        assert str(info.value) == UNKNOWN_UR6
    # a bare name that is a file in the working directory is that file, not a shipped arm
    monkeypatch.chdir(tmp_path)
    (tmp_path / "ur6").write_text((ARMS_DIR / "ur5e.toml").read_text())
    assert load_arm_model("ur6").name == "UR5e"
    # a path (a suffix or a directory) is a path: no list of names
    for path in ("ur6.toml", "arms/ur6"):
        with pytest.raises(
            ConfigError,
            match=rf"^{path}: no such arm file; a shipped arm is named without a path "
            r"\(ur5e, ur5e_mdh, ur5e_motors\)$",
        ):
            load_arm_model(path)


def test_payload_from_file_and_at_run_time(data: dict[str, Any]) -> None:
    data["payload"] = {"mass": 2.0, "com": [0, 0, 0.05], "inertia": [1e-3, 0, 0, 1e-3, 0, 1e-3]}
    m = ArmModel.from_dict(data)
    assert m.payload.mass == 2.0
    bare = m.with_payload(None)
    assert bare.payload.mass == 0.0
    assert m.payload.mass == 2.0  # immutable: with_payload made a new model
    with pytest.raises(ConfigError, match="payload mass must be finite and >= 0"):
        m.with_payload(Payload(-1.0, np.zeros(3), np.zeros((3, 3))))


def test_payload_keeps_read_only_copies_of_its_arrays() -> None:
    """Before: Payload kept (and let anyone write) the caller's arrays."""
    com, inertia = np.array([0.0, 0.0, 0.05]), np.eye(3) * 1e-3
    p = Payload(2, com, inertia)
    com[2] = 9.0
    inertia[0, 0] = 9.0
    assert p.com[2] == 0.05
    assert p.inertia[0, 0] == 1e-3
    assert type(p.mass) is float
    assert com.flags.writeable  # the caller's arrays are not frozen either
    for a in (p.com, p.inertia):
        assert a.dtype == np.float64
        with pytest.raises(ValueError, match="read-only"):
            a[0] = 1.0
    assert Payload(1.0, [0, 0, 0.1], [[1e-3, 0, 0], [0, 1e-3, 0], [0, 0, 1e-3]]).com[2] == 0.1


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("2", np.zeros(3), np.zeros((3, 3))), r"^payload.mass: must be a real number, got '2'$"),
        ((1.0, "abc", np.zeros((3, 3))), r"^payload.com: must be an array of numbers"),
        ((1.0, np.zeros(2), np.zeros((3, 3))), r"^payload.com: expected shape \(3,\), got \(2,\)$"),
        (
            (1.0, np.zeros(3), np.zeros(6)),
            r"^payload.inertia: expected shape \(3, 3\), got \(6,\)$",
        ),
        ((1.0, np.zeros(3), np.zeros((3, 3)) + 1j), r"^payload.inertia: must be real"),
    ],
)
def test_payload_rejects_non_numeric_input_with_typed_errors(args: tuple, message: str) -> None:
    """Before: Payload("2", ...) was accepted and failed later inside math.isfinite."""
    with pytest.raises(InputError, match=message):
        Payload(*args)


def test_with_payload_rejects_what_is_not_a_payload(data: dict[str, Any]) -> None:
    with pytest.raises(InputError, match=r"^payload: expected a Payload or None, got dict$"):
        ArmModel.from_dict(data).with_payload({"mass": 1.0})  # type: ignore[arg-type]


def test_model_arrays_are_private_read_only_copies(data: dict[str, Any]) -> None:
    """dataclasses.replace(model, viscous=v): the model copies v, and v stays the caller's."""
    m = ArmModel.from_dict(data)
    v = np.full(m.n, 0.5)
    m2 = replace(m, viscous=v)
    v[0] = 99.0
    assert v.flags.writeable
    assert m2.viscous[0] == 0.5
    for name in ("viscous", "a", "com", "inertia", "joint_pre", "q_max"):
        assert not getattr(m2, name).flags.writeable, name
