"""Inverse kinematics: closed form (ik_all), numerical (ik), best solution (ik_best).

Every solution is judged by an independent forward kinematics: the textbook standard D-H
matrices multiplied with numpy (vectorised), and pose errors computed here with the atan2
angle formula, never by the solver's own flag.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from cosim.errors import ConfigError, InputError
from cosim.robot import ik as ikmod
from cosim.robot.arm import Arm
from cosim.robot.model import ArmModel

ARMS = Path(__file__).resolve().parents[2] / "models" / "arms"
UPRIGHT = np.array([0.0, -np.pi / 2, 0.0, -np.pi / 2, 0.0, 0.0])
SEED_Q0 = np.array([0.1, -1.2, 1.4, -1.5, 1.2, 0.3])  # fixed, non-singular


# --------------------------------------------------------------------- independent references


def _dh(a: np.ndarray, d: np.ndarray, alpha: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Batched textbook standard D-H matrices Rz(θ) Tz(d) Tx(a) Rx(α): (N, 4, 4)."""
    ct, st = np.cos(theta), np.sin(theta)
    ca, sa = np.cos(alpha), np.sin(alpha)
    T = np.zeros((*theta.shape, 4, 4))
    T[..., 0, 0], T[..., 0, 1], T[..., 0, 2], T[..., 0, 3] = ct, -st * ca, st * sa, a * ct
    T[..., 1, 0], T[..., 1, 1], T[..., 1, 2], T[..., 1, 3] = st, ct * ca, -ct * sa, a * st
    T[..., 2, 1], T[..., 2, 2], T[..., 2, 3] = sa, ca, d
    T[..., 3, 3] = 1.0
    return T


def _fk_ref(model: ArmModel, Q: np.ndarray) -> np.ndarray:
    """Flange poses of a standard-D-H model, (N, 6) -> (N, 4, 4), by plain numpy."""
    assert model.convention == "standard"
    Q = np.atleast_2d(Q)
    T = np.broadcast_to(np.eye(4), (Q.shape[0], 4, 4))
    for i in range(model.n):
        T = T @ _dh(model.a[i], model.d[i], model.alpha[i], Q[:, i] + model.theta_offset[i])
    return T


def _errors(Ta: np.ndarray, Tb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Position [m] and orientation [rad] errors (atan2 of the skew and trace parts)."""
    pos = np.linalg.norm(Ta[..., :3, 3] - Tb[..., :3, 3], axis=-1)
    R = np.swapaxes(Ta[..., :3, :3], -1, -2) @ Tb[..., :3, :3]
    v = np.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0],
                  R[..., 1, 0] - R[..., 0, 1]], axis=-1)  # fmt: skip
    ori = np.arctan2(0.5 * np.linalg.norm(v, axis=-1), 0.5 * (np.trace(R, axis1=-2, axis2=-1) - 1))
    return pos, ori


def _wrapdiff(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.abs(np.remainder(a - b + np.pi, 2 * np.pi) - np.pi)


def _raw(name: str) -> dict[str, Any]:
    with (ARMS / f"{name}.toml").open("rb") as fh:
        return tomllib.load(fh)


@pytest.fixture(scope="module")
def arm() -> Arm:
    return Arm.load("ur5e")


@pytest.fixture(scope="module")
def arm_mdh() -> Arm:
    return Arm.load("ur5e_mdh")


def _random_q(n: int, seed: int) -> np.ndarray:
    """Within the limits (±2π), the elbow within ±π (its physical range)."""
    rng = np.random.default_rng(seed)
    Q = rng.uniform(-2 * np.pi, 2 * np.pi, size=(n, 6))
    Q[:, 2] = rng.uniform(-np.pi, np.pi, size=n)
    return Q


# ------------------------------------------------------------------------------- ik_all


@pytest.fixture(scope="module")
def many(arm: Arm) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
    Q = _random_q(10_000, 21)
    T = _fk_ref(arm.model, Q)
    return Q, T, arm.ik_all(T)


def test_ik_all_solutions_reproduce_the_pose(arm: Arm, many: Any) -> None:
    """Every returned solution of 10,000 random poses reproduces it to 1e-10 m and rad."""
    _, T, sols = many
    counts = np.array([len(s) for s in sols])
    assert counts.min() >= 1
    assert counts.max() <= 8
    flat = np.concatenate(sols)
    Tref = np.repeat(T, counts, axis=0)
    pos, ori = _errors(_fk_ref(arm.model, flat), Tref)
    assert pos.max() <= 1e-10
    assert ori.max() <= 1e-10
    assert np.all(flat > -np.pi)
    assert np.all(flat <= np.pi)


def test_ik_all_finds_the_generating_configuration(many: Any) -> None:
    Q, _, sols = many
    pairs = zip(Q, sols, strict=True)
    found = np.array([np.any(np.all(_wrapdiff(s, q) < 1e-6, axis=1)) for q, s in pairs])
    assert found.mean() >= 0.999


def test_ik_all_solutions_are_distinct(many: Any) -> None:
    for s in many[2][:2000]:
        for i in range(len(s)):
            for j in range(i):
                assert _wrapdiff(s[i], s[j]).max() > 1e-7


def test_ik_all_batch_equals_single_calls(arm: Arm, many: Any) -> None:
    _, T, sols = many
    for k in range(0, 10_000, 997):
        np.testing.assert_array_equal(arm.ik_all(T[k]), sols[k])


def test_generic_pose_has_eight_solutions_with_all_branches(arm: Arm) -> None:
    q = np.array([0.3, -1.1, 1.3, -0.7, 0.9, 0.4])
    res = arm.ik_all(arm.fk(q), with_reason=True)
    assert len(res) == 8
    assert res.reason == ""
    assert {tuple(b) for b in res.branches} == {
        (s, e, w) for s in (1, -1) for e in (1, -1) for w in (1, -1)
    }
    # the labels ik_all gives are those branch_signs computes from the solutions
    np.testing.assert_array_equal(arm.branch_signs(res.q), res.branches)


def test_branch_signs_agree_with_ik_all_on_random_poses(arm: Arm, many: Any) -> None:
    _, T, _ = many
    for k in range(0, 10_000, 50):
        res = arm.ik_all(T[k], with_reason=True)
        np.testing.assert_array_equal(arm.branch_signs(res.q), res.branches)


def test_branch_signs_closed_form_meaning(arm: Arm) -> None:
    """Elbow = sign(sin q3), wrist = sign(sin q5) for the UR5e (θ = q: no offsets)."""
    q = np.array([0.3, -1.1, -1.3, -0.7, 2.0, 0.4])
    assert tuple(arm.branch_signs(q)[1:]) == (-1, 1)
    q[2], q[4] = 1.3, -2.0
    assert tuple(arm.branch_signs(q)[1:]) == (1, -1)


def test_standard_and_modified_files_give_the_same_solutions(
    arm: Arm, arm_mdh: Arm, many: Any
) -> None:
    _, T, sols = many
    for k in range(0, 10_000, 101):
        np.testing.assert_allclose(arm_mdh.ik_all(T[k]), sols[k], rtol=0, atol=1e-12)


@pytest.mark.parametrize(
    ("name", "q"),
    [
        ("elbow stretched q3 = 0", [0.3, -1.1, 0.0, -0.7, 1.2, 0.4]),
        ("wrist q5 = 0", [0.3, -1.1, 1.3, -0.7, 0.0, 0.4]),
        ("upright", UPRIGHT),
        ("zero", [0.0] * 6),
        ("wrist q5 = π", [0.3, -1.1, 1.3, -0.7, np.pi, 0.4]),
    ],
)
def test_singular_poses_have_valid_solutions(arm: Arm, name: str, q: list[float]) -> None:
    T = _fk_ref(arm.model, np.array(q))[0]
    sols = arm.ik_all(T)
    assert len(sols) >= 1, name
    pos, ori = _errors(_fk_ref(arm.model, sols), T)
    assert pos.max() <= 1e-10
    assert ori.max() <= 1e-10


def test_wrist_singular_uses_the_given_q6(arm: Arm) -> None:
    """At q5 = 0 only q4 + q6 is determined: on the singular branches q6 takes the
    caller's value and q4 absorbs the rest."""
    q = np.array([0.3, -1.1, 1.3, -0.7, 0.0, 0.4])
    T = _fk_ref(arm.model, q)[0]
    for q6 in (0.0, 1.0, -2.5):
        sols = arm.ik_all(T, q6=q6)
        singular = np.abs(np.sin(sols[:, 4])) < 1e-12  # (the other shoulder is not singular)
        assert singular.sum() >= 1
        np.testing.assert_allclose(sols[singular, 5], q6, atol=1e-15)
        pos, ori = _errors(_fk_ref(arm.model, sols), T)
        assert max(pos.max(), ori.max()) <= 1e-10
    # the configuration itself, up to the free split of q4 + q6 = -0.3
    sols = arm.ik_all(T, q6=0.4)
    assert np.any(np.all(_wrapdiff(sols, q) < 1e-9, axis=1))


def test_wrist_singular_family_on_random_configurations(arm: Arm) -> None:
    """At q5 = 0 or π axes 2, 3, 4, 6 are parallel and q6 moves the wrist point: when the
    caller's q6 puts it out of the elbow's reach another q6 is taken, so every such pose
    still has solutions (about 1 in 10 with q6 = 0 would otherwise have none), all exact;
    with the generating q6 the generating configuration is among them."""
    Q = _random_q(400, 25)
    Q[:200, 4] = 0.0
    Q[200:, 4] = np.pi
    T = _fk_ref(arm.model, Q)
    for q6 in (0.0, 2.0):
        sols = arm.ik_all(T, q6=q6)
        assert min(len(s) for s in sols) >= 1
        flat = np.concatenate(sols)
        pos, ori = _errors(_fk_ref(arm.model, flat), np.repeat(T, [len(s) for s in sols], axis=0))
        assert max(pos.max(), ori.max()) <= 1e-10
    for q, Tk in zip(Q[:50], T[:50], strict=True):
        assert np.any(np.all(_wrapdiff(arm.ik_all(Tk, q6=q[5]), q) < 1e-9, axis=1))


def test_ik_solutions_flag_a_replaced_q6(arm: Arm) -> None:
    """q6_adjusted is True exactly when some solution sits on a singular wrist with a q6
    other than the one asked for; never for a regular pose or the generating q6."""
    Q = _random_q(200, 29)
    Q[:, 4] = 0.0
    T = _fk_ref(arm.model, Q)
    res = arm.ik_all(T, q6=0.0, with_reason=True)
    flags = []
    for r in res:
        singular = np.abs(np.sin(r.q[:, 4])) < 1e-12
        other = singular & (_wrapdiff(r.q[:, 5], np.zeros(len(r))) > 0.0)
        assert r.q6_adjusted == bool(other.any())
        flags.append(r.q6_adjusted)
    assert 0 < sum(flags) < len(flags)  # about 1 in 10 poses needs another q6
    k = flags.index(True)
    assert not arm.ik_all(T[k], q6=Q[k, 5], with_reason=True).q6_adjusted
    generic = arm.ik_all(arm.fk([0.3, -1.1, 1.3, -0.7, 0.9, 0.4]), q6=2.0, with_reason=True)
    assert len(generic) == 8
    assert not generic.q6_adjusted


def test_unreachable_pose_gives_empty_result_with_reason(arm: Arm) -> None:
    far = np.eye(4)
    far[:3, 3] = [1.5, 0.0, 0.2]
    sols = arm.ik_all(far)
    assert sols.shape == (0, 6)
    res = arm.ik_all(far, with_reason=True)
    assert len(res) == 0
    assert (
        res.reason == "out of reach: the elbow cannot span the distance to the wrist on any branch"
    )
    # a wrist centre on the base axis cannot be reached past the shoulder offset d4
    near = np.eye(4)
    near[:3, 3] = [0.0, 0.0, 0.6 + 0.0996]  # z6 = z: wrist centre at (0, 0, 0.6)
    res = arm.ik_all(near, with_reason=True)
    assert len(res) == 0
    assert "closer to the base axis than the shoulder offset" in res.reason


def test_reachable_is_whether_the_closed_form_has_a_solution(arm: Arm) -> None:
    """Reachable poses are FK images; the rest are judged by numerical IK with restarts
    (an independent solver), and the flag agrees with ik_all's counts."""
    rng = np.random.default_rng(31)
    q = rng.uniform(-np.pi, np.pi, (40, 6))
    T = arm.fk(q)
    T[20:, :3, 3] *= rng.uniform(0.5, 2.0, (20, 1))  # stretched or shrunk: some leave
    flags = ikmod.reachable(arm.model, T)
    assert flags.dtype == np.bool_
    assert flags.shape == (40,)
    assert flags[:20].all()
    assert 0 < flags[20:].sum() < 20
    np.testing.assert_array_equal(flags, [len(s) > 0 for s in arm.ik_all(T)])
    for k in range(20, 40):
        assert arm.ik(T[k], q[k], restarts=10).success == flags[k], k
    with pytest.raises(InputError, match=r"^T: expected shape \(N, 4, 4\), got \(4, 4\)$"):
        ikmod.reachable(arm.model, np.eye(4))
    bad = np.stack([np.eye(4), np.zeros((4, 4))])
    with pytest.raises(InputError, match=r"^T\[1\]: is not a rigid transform"):
        ikmod.reachable(arm.model, bad)


def test_ik_all_with_reason_on_a_batch(arm: Arm) -> None:
    far = np.eye(4)
    far[:3, 3] = [1.5, 0.0, 0.2]
    q = np.array([0.3, -1.1, 1.3, -0.7, 0.9, 0.4])
    res = arm.ik_all(np.stack([arm.fk(q), far]), with_reason=True)
    assert isinstance(res, list)
    assert [len(r) for r in res] == [8, 0]
    assert res[0].reason == ""
    assert res[1].reason.startswith("out of reach")
    assert res[1].q.shape == (0, 6)
    assert res[1].branches.shape == (0, 3)
    np.testing.assert_array_equal(res[0].q, arm.ik_all(arm.fk(q)))


def test_ik_all_rejects_bad_input(arm: Arm) -> None:
    with pytest.raises(
        InputError, match=r"^T: expected shape \(4, 4\) or \(N, 4, 4\), got \(3, 3\)$"
    ):
        arm.ik_all(np.eye(3))
    bad = np.stack([np.eye(4), np.eye(4)])
    bad[1, 0, 1] = 0.1
    with pytest.raises(
        InputError, match=r"^T\[1\]: is not a rigid transform: rotation not orthonormal"
    ):
        arm.ik_all(bad)
    T = np.eye(4)
    T[2, 3] = np.nan
    with pytest.raises(InputError, match=r"^T: must be finite \(no nan or inf\)$"):
        arm.ik_all(T)
    with pytest.raises(InputError, match=r"^q6: must be finite"):
        arm.ik_all(np.eye(4), q6=np.inf)


def _model(raw: dict[str, Any]) -> ArmModel:
    return ArmModel.from_dict(raw, file="test.toml")


def test_ik_all_on_a_ur_chain_with_offsets_and_a_tilted_base() -> None:
    """Generality: theta offsets and a modified-D-H file whose first row tilts the base are
    still UR-type; the derived base/flange corrections and offsets give exact solutions."""
    raw = _raw("ur5e_mdh")
    raw["dh"]["alpha"][0] = 0.4  # base tilted about x
    raw["dh"]["a"][0] = 0.05  # and shifted
    raw["dh"]["theta_offset"] = [0.1, -0.2, 0.3, 0.5, -0.4, 0.25]
    model = _model(raw)
    a = Arm(model)
    Q = _random_q(500, 22)
    T = a.fk(Q)
    found = 0
    for q, Tq in zip(Q, T, strict=True):
        sols = a.ik_all(Tq)
        assert len(sols) >= 1
        pos, ori = _errors(a.fk(sols), Tq)
        assert max(pos.max(), ori.max()) <= 1e-10
        found += bool(np.any(np.all(_wrapdiff(sols, q) < 1e-6, axis=1)))
    assert found >= 499


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda r: r["dh"]["a"].__setitem__(0, 0.05), "joints 1 and 2: a1 = 0.05 m must be 0"),
        (lambda r: r["dh"]["alpha"].__setitem__(1, 0.3), "joints 2 and 3: axes are not parallel"),
        (
            lambda r: r["dh"]["alpha"].__setitem__(0, 1.0),
            "joints 1 and 2: axes are not perpendicular",
        ),
    ],
)
def test_non_ur_chain_raises_config_error(edit: Any, message: str) -> None:
    raw = _raw("ur5e")
    edit(raw)
    model = _model(raw)
    with pytest.raises(
        ConfigError, match=r"^test.toml: dh: closed-form IK needs a UR-type chain: "
    ):
        Arm(model).ik_all(np.eye(4))
    with pytest.raises(ConfigError, match=message):
        Arm(model).branch_signs(np.zeros(6))


def test_non_six_joint_arm_raises_config_error() -> None:
    raw = _raw("ur5e")
    tables = {
        "dh": ("a", "d", "alpha"),
        "links": ("mass", "com", "inertia"),
        "limits": ("q_min", "q_max", "qd_max", "tau_max", "qdd_max"),
    }
    for table, keys in tables.items():
        for key in keys:
            raw[table][key] = raw[table][key][:5]
    raw["joints"] = raw["joints"][:5]  # the joints' names, one per D-H row
    with pytest.raises(ConfigError, match="it has 5 joints, not 6"):
        Arm(_model(raw)).ik_all(np.eye(4))


# ----------------------------------------------------------------------------------- ik


def test_ik_succeeds_on_random_reachable_targets(arm: Arm) -> None:
    """>= 99.9% of 1,000 seeded random targets from one fixed non-singular q0, judged by
    an independent FK at 1e-10 m and 1e-9 rad."""
    Q = _random_q(1000, 23)
    T = _fk_ref(arm.model, Q)
    results = [arm.ik(Tk, SEED_Q0) for Tk in T]
    q = np.array([r.q for r in results])
    pos, ori = _errors(_fk_ref(arm.model, q), T)
    ok = (pos <= 1e-10) & (ori <= 1e-9)
    assert ok.mean() >= 0.999
    # the solver's own flag agrees with the independent check
    assert np.array_equal(ok, [r.success for r in results])
    assert np.all(q >= arm.model.q_min)
    assert np.all(q <= arm.model.q_max)


@pytest.mark.parametrize("q", [[0.3, -1.1, 0.0, -0.7, 1.2, 0.4], [0.3, -1.1, 1.3, -0.7, 0.0, 0.4],
                               UPRIGHT.tolist()])  # fmt: skip
def test_ik_converges_to_singular_targets(arm: Arm, q: list[float]) -> None:
    T = _fk_ref(arm.model, np.array(q))[0]
    r = arm.ik(T, SEED_Q0)
    pos, ori = _errors(_fk_ref(arm.model, r.q)[0], T)
    assert r.success
    assert pos <= 1e-10
    assert ori <= 1e-9


def test_ik_result_fields_and_history(arm: Arm) -> None:
    q = np.array([0.5, -1.4, 1.1, -0.9, 1.0, -0.3])
    T = arm.fk(q)
    r = arm.ik(T, SEED_Q0)
    assert r.success
    assert r.reason == "converged"
    assert r.restarts == 0
    assert r.history.shape == (r.iterations + 1, 2)
    p0, o0 = _errors(_fk_ref(arm.model, SEED_Q0)[0], T)
    np.testing.assert_allclose(r.history[0], [p0, o0], rtol=1e-9)
    np.testing.assert_allclose(r.history[-1], [r.position_error, r.orientation_error])
    # steps are accepted only when the weighted error decreases
    E = r.history[:, 0] ** 2 + (0.2 * r.history[:, 1]) ** 2
    assert np.all(np.diff(E) <= 0)
    assert E[-1] < 1e-18


def test_ik_is_deterministic_and_seeded(arm: Arm) -> None:
    T = arm.fk([3.173, -0.501, 0.374, -2.282, 6.066, -1.433])  # needs restarts from SEED_Q0
    a = arm.ik(T, SEED_Q0, seed=5)
    b = arm.ik(T, SEED_Q0, seed=5)
    assert a.restarts > 0
    np.testing.assert_array_equal(a.q, b.q)
    assert a.iterations == b.iterations
    assert a.success
    # another seed draws other restart configurations, so the restarts go differently;
    # the first attempt (from q0) is the same
    c = arm.ik(T, SEED_Q0, seed=6)
    draws = [ikmod.restart_configurations(arm.model, 40, s) for s in (5, 6)]
    assert not np.any(np.isclose(draws[0], draws[1]).all(axis=1))
    assert not np.array_equal(a.history, c.history)
    first = ikmod.ik(arm.model, T, SEED_Q0, restarts=0)
    k = first.history.shape[0]
    np.testing.assert_array_equal(a.history[:k], first.history)
    np.testing.assert_array_equal(c.history[:k], first.history)
    assert c.success


def _weighted_E(history: np.ndarray, w: float = 0.2) -> np.ndarray:
    """½ eᵀ W e from the recorded errors (|log R| is the rotation angle)."""
    return 0.5 * (history[:, 0] ** 2 + (w * history[:, 1]) ** 2)


def test_ik_step_limiting_caps_every_joint_step(arm: Arm) -> None:
    """max|Δq_i| <= max_step per iteration, so the solve needs at least
    max|q - q0| / max_step iterations; with a cap far below the distance to go it stops
    early (E is not halved over 10 iterations) having moved at most max_step per iteration."""
    q = np.array([0.5, -1.4, 1.1, -0.9, 1.0, -0.3])
    q0 = q + 0.3
    T = arm.fk(q)
    free = arm.ik(T, q0, restarts=0)
    assert free.success
    for max_step in (0.1, 0.05):
        r = arm.ik(T, q0, restarts=0, max_step=max_step)
        assert r.success
        assert r.iterations >= np.abs(r.q - q0).max() / max_step - 1e-9
        assert r.iterations > free.iterations
    tiny = arm.ik(T, q0, restarts=0, max_step=1e-3)
    assert not tiny.success
    assert "stalled" in tiny.reason
    moved = np.abs(tiny.q - q0).max()
    assert moved <= tiny.iterations * 1e-3 * (1 + 1e-12)
    assert moved >= 0.5 * tiny.iterations * 1e-3  # the capped steps were taken


def test_ik_damping_floor_sets_the_final_convergence_rate(arm: Arm) -> None:
    """Near the solution λ -> λ_floor, and each component of the error contracts by
    λ / (σ_i² + λ), σ_i² the eigenvalues of Jᵀ W J: so with a floor f every iteration keeps
    at least (f / (σ_max² + f))² of E (linear convergence), while with the default 1e-12
    floor the last iterations cut E by many orders of magnitude (quadratic)."""
    q = np.array([0.5, -1.4, 1.1, -0.9, 1.0, -0.3])
    q0 = q + 0.05
    T = arm.fk(q)
    J = arm.jacobian(q)
    s_max = float(np.linalg.eigvalsh(J.T @ np.diag([1, 1, 1, 0.04, 0.04, 0.04]) @ J).max())
    fast = arm.ik(T, q0, restarts=0)
    floor = 1e-2
    slow = arm.ik(T, q0, restarts=0, damping_floor=floor)
    assert fast.success
    assert slow.success
    assert slow.iterations > 2 * fast.iterations
    ratio = np.diff(np.log(_weighted_E(slow.history)))
    bound = 2 * np.log(floor / (s_max + floor))
    assert ratio.min() >= bound - np.log(2.0)  # a factor 2 of slack for the linearisation
    assert np.diff(np.log(_weighted_E(fast.history))).min() < bound - np.log(1e6)


def test_ik_stalls_after_twelve_rejected_steps(arm: Arm) -> None:
    """Unreachable tolerances: the error goes down to round-off, then no step lowers it;
    the attempt stops after 12 rejections in a row (the documented rule; it used to take
    a 13th), each one a repeated history row. (A target can also be met with an error of
    exactly 0, which meets any tolerance: those draws are checked and skipped.)"""
    assert ikmod.MAX_REJECTIONS == 12
    rng = np.random.default_rng(28)
    stalled = 0
    for q in rng.uniform(-2, 2, (20, 6)):
        r = arm.ik(arm.fk(q), q + 0.1, restarts=0, tol_position=1e-30, tol_orientation=1e-30)
        if r.success:
            assert r.position_error == 0.0
            assert r.orientation_error == 0.0
            continue
        stalled += 1
        assert "stalled" in r.reason
        assert r.iterations < 100
        h = r.history
        same = np.all(h[1:] == h[:-1], axis=1)
        trailing = len(same) - int(np.flatnonzero(~same)[-1]) - 1
        assert trailing == 12
        assert max(h[-1]) < 1e-15
    assert stalled >= 5


def test_ik_non_finite_guard_returns_a_finite_failed_result() -> None:
    """A chain so long (a2 = -1e200 m) that the squared error overflows: every attempt
    stops on the non-finite guard, and the result is a failure with finite joint angles
    and its reason, not NaN and not an exception."""
    raw = _raw("ur5e")
    raw["dh"]["a"][1] = -1e200
    a = Arm(_model(raw))
    r = a.ik(np.eye(4), SEED_Q0, restarts=2)
    assert not r.success
    assert "(non-finite step)" in r.reason
    assert np.all(np.isfinite(r.q))
    np.testing.assert_array_equal(r.q, SEED_Q0)  # no step was ever taken
    assert r.restarts == 2
    assert not np.isnan(r.position_error)
    assert not np.any(np.isnan(r.history))


def test_ik_respects_narrow_joint_limits() -> None:
    raw = _raw("ur5e")
    raw["limits"]["q_min"] = [-1.0, -2.5, 0.2, -2.5, 0.2, -1.0]
    raw["limits"]["q_max"] = [1.0, -0.2, 2.5, 0.5, 2.5, 1.0]
    a = Arm(_model(raw))
    q = np.array([0.4, -1.3, 1.5, -1.0, 1.3, 0.2])  # the only solution within these limits
    q0 = np.array([0.0, -1.0, 1.0, -1.0, 1.0, 0.0])
    r = a.ik(a.fk(q), q0)
    assert r.success
    assert np.all(r.q >= a.model.q_min)
    assert np.all(r.q <= a.model.q_max)
    np.testing.assert_allclose(r.q, q, atol=1e-8)


def test_ik_unreachable_target_fails_with_reason(arm: Arm) -> None:
    far = np.eye(4)
    far[:3, 3] = [1.5, 0.0, 0.2]
    r = arm.ik(far, SEED_Q0, restarts=3)
    assert not r.success
    assert np.all(np.isfinite(r.q))
    assert np.isfinite(r.position_error)
    assert r.position_error > 0.5
    assert r.reason.startswith("no convergence from q0 and 3 restarts")
    assert r.reason.endswith("closed form: out of reach: the elbow cannot span the distance to "
                             "the wrist on any branch")  # fmt: skip
    assert np.all(np.isfinite(r.history))


def test_ik_rejects_bad_input(arm: Arm) -> None:
    T = arm.fk(SEED_Q0)
    with pytest.raises(InputError, match=r"^T: expected a 4x4 transform, got shape \(3, 4\)$"):
        arm.ik(T[:3], SEED_Q0)
    bad = T.copy()
    bad[1, 1] = np.nan
    with pytest.raises(InputError, match=r"^T: must be finite \(no nan or inf\)$"):
        arm.ik(bad, SEED_Q0)
    bad = T.copy()
    bad[:3, :3] *= 1.01
    with pytest.raises(InputError, match=r"^T: is not a rigid transform: rotation not orthonormal \(max \|RᵀR - I\| = 0\.0201 > 1e-09\)$"):  # fmt: skip  # noqa: E501
        arm.ik(bad, SEED_Q0)
    bad = T.copy()
    bad[3] = [0, 0, 1, 1]
    with pytest.raises(InputError, match=r"^T: is not a rigid transform: bottom row"):
        arm.ik(bad, SEED_Q0)
    bad = T.copy()
    bad[:3, 0] *= -1
    with pytest.raises(InputError, match=r"^T: is not a rigid transform: rotation has det = -1"):
        arm.ik(bad, SEED_Q0)
    with pytest.raises(InputError, match=r"^q0: expected shape \(6,\), got \(5,\)$"):
        arm.ik(T, SEED_Q0[:5])
    with pytest.raises(InputError, match=r"^q0: must be finite \(no nan or inf\)$"):
        arm.ik(T, [0, 0, 0, np.nan, 0, 0])
    with pytest.raises(InputError, match=r"^q0: joint 2 = 7 rad is outside its limits"):
        arm.ik(T, [0, 7.0, 0, 0, 0, 0])
    with pytest.raises(InputError, match=r"^ik options:"):
        arm.ik(T, SEED_Q0, tol_position=0.0)
    with pytest.raises(TypeError):
        arm.ik(T, SEED_Q0, tolerance=1e-3)  # unknown options are not ignored


def _chain_arm(n: int) -> Arm:
    """A generic n-joint chain (not UR-type) with joint limits ±π."""
    alpha = [np.pi / 2 if i % 2 else -np.pi / 2 for i in range(n)]
    return Arm(ArmModel.from_dict({
        "dh": {"a": [0.1] * n, "d": [0.05] * n, "alpha": alpha},
        "links": {"mass": [1.0] * n, "com": [[0.0, 0.0, 0.0]] * n,
                  "inertia": [[0.01, 0, 0, 0.01, 0, 0.01]] * n},
        "limits": {"q_min": [-np.pi] * n, "q_max": [np.pi] * n, "qd_max": [1.0] * n,
                   "tau_max": [10.0] * n},
    }))  # fmt: skip


def test_ik_names_the_bad_seed_joint_on_long_chains() -> None:
    """Before: the seed's status was coded 10 + j (not finite) or 20 + j (outside the
    limits), so on an 11-joint chain a NaN in joint 11 read as 'joint 1 outside its
    limits', and joint 11 outside its limits as joint 1."""
    a = _chain_arm(11)
    q0 = np.full(11, 0.2)
    T = a.fk(q0 + 0.05)
    bad = q0.copy()
    bad[10] = np.nan
    with pytest.raises(InputError, match=r"^q0: must be finite \(no nan or inf\)$"):
        a.ik(T, bad)
    bad[10] = 4.0
    with pytest.raises(InputError, match=r"^q0: joint 11 = 4 rad is outside its limits"):
        a.ik(T, bad)
    bad[10], bad[9] = 0.2, -4.0
    with pytest.raises(InputError, match=r"^q0: joint 10 = -4 rad is outside its limits"):
        a.ik(T, bad)
    r = a.ik(T, q0)  # and the redundant chain solves
    assert r.success
    pos, ori = _errors(a.fk(r.q), T)
    assert max(pos, ori) <= 1e-9


# ------------------------------------------------------------------------------ ik_best


def _brute_best(model: ArmModel, sols: np.ndarray, q_now: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Independent travel optimum: all 2π shifts of every joint in range, within limits."""
    best, cost = None, math.inf
    for s in sols:
        cand = np.empty(6)
        for j in range(6):
            opts = [s[j] + 2 * np.pi * k for k in range(-3, 4)]
            opts = [x for x in opts if model.q_min[j] <= x <= model.q_max[j]]
            if not opts:
                break
            cand[j] = min(opts, key=lambda x, j=j: abs(x - q_now[j]))
        else:
            c = float(np.sum(w * (cand - q_now) ** 2))
            if c < cost:
                best, cost = cand, c
    assert best is not None
    return best


def test_ik_best_is_the_least_travel_candidate(arm: Arm) -> None:
    rng = np.random.default_rng(24)
    for _ in range(100):
        q = _random_q(1, int(rng.integers(1 << 30)))[0]
        q_now = q + rng.normal(scale=0.8, size=6)
        q_now = np.clip(q_now, arm.model.q_min, arm.model.q_max)
        T = _fk_ref(arm.model, q)[0]
        w = rng.uniform(0.5, 3.0, size=6)
        best = arm.ik_best(T, q_now, weights=w)
        np.testing.assert_allclose(best, _brute_best(arm.model, arm.ik_all(T, q6=q_now[5]),
                                                     q_now, w), atol=1e-12)  # fmt: skip
        pos, ori = _errors(_fk_ref(arm.model, best)[0], T)
        assert max(pos, ori) <= 1e-10


def test_ik_best_returns_the_current_configuration_when_it_solves_t(arm: Arm) -> None:
    q = np.array([5.0, -1.1, 1.3, -0.7, 0.9, -4.0])  # beyond ±π: the 2π-equivalent is kept
    np.testing.assert_allclose(arm.ik_best(arm.fk(q), q), q, atol=1e-9)


def test_ik_best_drops_candidates_outside_the_limits() -> None:
    raw = _raw("ur5e")
    raw["limits"]["q_min"] = [-1.0, -2.5, 0.2, -2.5, 0.2, -1.0]
    raw["limits"]["q_max"] = [1.0, -0.2, 2.5, 0.5, 2.5, 1.0]
    a = Arm(_model(raw))
    q = np.array([0.4, -1.3, 1.5, -1.0, 1.3, 0.2])
    best = a.ik_best(a.fk(q), np.array([0.9, -0.3, 0.3, 0.4, 2.4, -0.9]))
    np.testing.assert_allclose(best, q, atol=1e-9)
    T = a.fk(q)
    T[:3, 3] = [0.0, 0.5, 0.3]  # reachable by the arm, not within these limits
    with pytest.raises(InputError, match=r"^T: all \d IK solutions are outside the joint limits$"):
        a.ik_best(T, q)


def test_ik_best_criteria_and_bad_input(arm: Arm) -> None:
    T = arm.fk(SEED_Q0)
    # criterion="energy" (tests/robot/test_dynamics_selection.py): from the pose itself
    # the (numerically) no-move candidate costs almost nothing
    np.testing.assert_allclose(arm.ik_best(T, SEED_Q0, criterion="energy"), SEED_Q0, atol=1e-9)
    with pytest.raises(InputError, match=r"^criterion: must be 'travel' or 'energy', got 'fast'$"):
        arm.ik_best(T, SEED_Q0, criterion="fast")
    with pytest.raises(InputError, match=r"^weights: expected 6 finite numbers >= 0$"):
        arm.ik_best(T, SEED_Q0, weights=[1, 1, 1])
    far = np.eye(4)
    far[:3, 3] = [1.5, 0.0, 0.2]
    with pytest.raises(InputError, match=r"^T: no IK solution: out of reach"):
        arm.ik_best(far, SEED_Q0)


@pytest.mark.parametrize("criterion", ["travel", "energy"])
def test_ik_best_validates_its_arguments_alike_for_both_criteria(arm: Arm, criterion: str) -> None:
    """One candidate helper validates T first: a batch of poses used to die on a bare
    AssertionError, and the two criteria worded their q_now errors differently."""
    T = arm.fk(SEED_Q0)
    cases: list[tuple[Any, Any, Any, str]] = [
        (np.stack([T, T]), SEED_Q0, None, r"^T: expected a 4x4 transform, got shape \(2, 4, 4\)$"),
        (T[:3], SEED_Q0, None, r"^T: expected a 4x4 transform, got shape \(3, 4\)$"),
        (2 * T, SEED_Q0, None, r"^T: is not a rigid transform"),
        ("T", SEED_Q0, None, r"^T: must be an array of numbers, got 'T'$"),
        (T, SEED_Q0[:5], None, r"^q_now: expected shape \(6,\), got \(5,\)$"),
        (T, np.full(6, np.nan), None, r"^q_now: must be finite \(no nan or inf\)$"),
        (T, SEED_Q0, [1.0] * 5, r"^weights: expected 6 finite numbers >= 0$"),
        (T, SEED_Q0, [-1.0] * 6, r"^weights: expected 6 finite numbers >= 0$"),
        (T, SEED_Q0, ["a"] * 6, r"^weights: must be an array of numbers"),
    ]
    for target, q_now, weights, message in cases:
        with pytest.raises(InputError, match=message):
            arm.ik_best(target, q_now, criterion, weights)


def test_ik_best_travel_choice_is_the_cost_tables_choice(arm: Arm) -> None:
    """The travel path and the cost table (with_costs=True) share one candidate list:
    the same choice, and each candidate's travel is Δqᵀ W Δq."""
    rng = np.random.default_rng(26)
    for q in _random_q(4, 27):
        q_now = np.clip(q + rng.normal(scale=0.8, size=6), arm.model.q_min, arm.model.q_max)
        T = _fk_ref(arm.model, q)[0]
        w = rng.uniform(0.5, 3.0, size=6)
        best = arm.ik_best(T, q_now, weights=w)
        table = arm.ik_best(T, q_now, weights=w, with_costs=True)
        np.testing.assert_array_equal(table.q, best)
        for c in table.candidates:
            assert c.travel == pytest.approx(float(np.sum(w * (c.q - q_now) ** 2)), rel=1e-14)
        assert min(c.travel for c in table.candidates) == table.candidates[table.index].travel


def test_nearest_equivalents_moves_each_joint_by_whole_turns(arm: Arm) -> None:
    c = np.array([[3.0, -3.0, 0.5, 0.0, -1.0, -1.0]])
    q_now = np.array([-3.0, 3.0, 6.0, 0.1, 5.0, -6.0])  # limits ±2π
    q, ok = ikmod.nearest_equivalents(arm.model, c, q_now)
    assert ok.tolist() == [True]
    # joints 3 and 6: the nearest equivalent (6.78, -7.28) is beyond 2π: the next one is kept
    expected = [3.0 - 2 * np.pi, -3.0 + 2 * np.pi, 0.5, 0.0, -1.0 + 2 * np.pi, -1.0]
    np.testing.assert_allclose(q[0], expected, atol=1e-12)
