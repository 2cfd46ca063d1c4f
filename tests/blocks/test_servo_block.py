"""The ServoPlant block against closed forms (bench step and ramp, the rigid torque lag,
static deflection, RK4's exact energy factor on the free gear), its saturation, RK4's
order, the arm-file parameters, the staggered-coupling analysis of the flexible joint
(a servo co-simulated against a mass: measured growth and stability limit against the
derived formulas) and its parameter errors word for word."""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
import pytest

from cosim.blocks import Constant, Gain, Ramp, ServoPlant, Sine, Step, TransferFunction
from cosim.blocks.servo import MODES
from cosim.config import loads_diagram
from cosim.core.diagram import Diagram
from cosim.core.master import simulate
from cosim.core.results import Results
from cosim.errors import ConfigError
from tests.blocks.conftest import Run

ROOT = Path(__file__).resolve().parents[2]
ARMS = ROOT / "models" / "arms"
N, JM, KT = 101.0, 1e-4, 0.11
J = N * N * JM  # 1.0201 kg m², link side


def _bench(run: Run, u: object, *, t_end: float = 1.0, dt: float = 1e-3, load: float = 0.0,
           **kw: object) -> Results:  # fmt: skip
    servo = ServoPlant("servo", mode="bench", **kw)  # type: ignore[arg-type]
    src = u if not isinstance(u, float) else Constant("u", value=u)
    return run(
        [src, Constant("load", value=load), servo],  # type: ignore[list-item]
        ("u.y -> servo.u", "load.y -> servo.tau_load"), t_end, dt,
    )  # fmt: skip


def test_bench_step_is_the_closed_form(run: Run) -> None:
    """J θ̈ + B θ̇ = τ_m − τ_load from rest: θ = (τ/B)(t − (J/B)(1 − e^{−Bt/J}))."""
    bm = 2e-4
    r = _bench(run, 30.0, load=10.0, motor_viscous=bm)
    B, tau = N * N * bm, 20.0
    t = r.time
    theta = tau / B * (t - J / B * (1 - np.exp(-B * t / J)))
    omega = tau / B * (1 - np.exp(-B * t / J))
    np.testing.assert_allclose(r["servo.theta"][:, 0], theta, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(r["servo.omega"][:, 0], omega, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(r["servo.current"][:, 0], 30.0 / (N * KT), rtol=1e-15)
    np.testing.assert_allclose(r["servo.tau"][:, 0], 30.0, rtol=1e-15)  # τ_m = N Kt i = u


@pytest.mark.parametrize("extrapolation", ["hold", "linear"])
def test_bench_ramp_needs_linear_extrapolation(run: Run, extrapolation: str) -> None:
    """A torque ramp u = a t: the closed form θ = (a/B)(t²/2 − τ t + τ²(1 − e^{−t/τ})),
    τ = J/B, to RK4 accuracy with the ramp's exact slope, and off by the held input's
    first-order error without it."""
    a, bm = 40.0, 1e-4
    B = N * N * bm
    tj = J / B
    r = _bench(run, Ramp("u", slope=a), motor_viscous=bm, extrapolation=extrapolation)
    t = r.time
    theta = a / B * (t**2 / 2 - tj * t + tj**2 * (1 - np.exp(-t / tj)))
    error = np.max(np.abs(r["servo.theta"][:, 0] - theta))
    if extrapolation == "linear":
        assert error < 1e-12
    else:
        assert error > 1e-4  # half a step late: ~ a/(2J) h t²/2 ~ 1e-2 · 1e-3 ...


def test_saturation_caps_the_current_at_every_rk4_stage(run: Run) -> None:
    """A command ramp far above N·Kt·i_max, extrapolated with its exact slope: the current
    is i_max and the torque N·Kt·i_max at every stage — θ is the constant-torque closed
    form (clamping only the step's start, then adding the slope, would ramp it)."""
    i_max = 5.0
    r = _bench(run, Ramp("u", slope=2000.0, offset=200.0), current_limit=i_max,
               extrapolation="linear")  # fmt: skip
    tau = N * KT * i_max
    np.testing.assert_array_equal(r["servo.current"][:, 0], i_max)
    np.testing.assert_allclose(r["servo.tau"][:, 0], tau, rtol=1e-15)
    np.testing.assert_allclose(r["servo.theta"][:, 0], tau / (2 * J) * r.time**2, rtol=1e-12)
    r = _bench(run, -1000.0, current_limit=i_max)
    np.testing.assert_array_equal(r["servo.current"][:, 0], -i_max)


def _lag(t: np.ndarray, tau_m: float, fc: float, zeta: float) -> np.ndarray:
    w = 2 * math.pi * fc
    wd = w * math.sqrt(1 - zeta**2)
    return tau_m * (1 - np.exp(-zeta * w * t) * (np.cos(wd * t) + zeta * w / wd * np.sin(wd * t)))


def test_rigid_torque_lag_is_the_second_order_closed_form(run: Run) -> None:
    """τ̈ = ω_c²(τ_m − τ) − 2ζω_c τ̇ from rest under a step: the underdamped step response;
    current = u/(N Kt) (feedthrough)."""
    r = run([Step("u", time=0.0, after=80.0), ServoPlant("servo", torque_bandwidth=500.0,
                                                          torque_damping=0.5)],
            ("u.y -> servo.u",), 0.01, 1e-4)  # fmt: skip
    expected = _lag(r.time, 80.0, 500.0, 0.5)
    assert np.max(expected) > 80.0 * 1.1  # it overshoots: not a first-order shortcut
    np.testing.assert_allclose(r["servo.tau"][:, 0], expected, rtol=0, atol=80.0 * 1e-8)
    np.testing.assert_allclose(r["servo.current"][:, 0], 80.0 / (N * KT), rtol=1e-15)


def test_rk4_is_fourth_order_in_substeps(run: Run) -> None:
    """The rigid lag at a coarse dt (ω_c·dt = 6.3): doubling the substeps divides the
    error by 16."""
    errors = []
    for m in (8, 16, 32):
        r = run([Constant("u", value=80.0), ServoPlant("servo", substeps=m)],
                ("u.y -> servo.u",), 0.02, 1e-3)  # fmt: skip
        errors.append(np.max(np.abs(r["servo.tau"][:, 0] - _lag(r.time, 80.0, 1000.0, 0.7))))
    assert errors[-1] > 1e-9  # above round-off
    for coarse, fine in itertools.pairwise(errors):
        assert 14.0 < coarse / fine < 18.0


def _fixed_link(run: Run, u: float, *, t_end: float, **kw: object) -> Results:
    return run(
        [Constant("u", value=u), Constant("q", value=0.3, unit="rad"),
         Constant("qd", value=0.0, unit="rad/s"),
         ServoPlant("servo", mode="flexible", **kw)],  # type: ignore[arg-type]
        ("u.y -> servo.u", "q.y -> servo.q", "qd.y -> servo.qd"), t_end, 1e-3,
    )  # fmt: skip


def test_flexible_static_deflection(run: Run) -> None:
    """At rest against a fixed link, τ_g = τ_m: θ − q = τ/k. Settling with gear damping,
    and staying put when it starts there (q0, tau0)."""
    k = 3e4
    r = _fixed_link(run, 50.0, t_end=2.0, gear_damping=50.0)
    assert r["servo.theta"][-1, 0] - 0.3 == pytest.approx(50.0 / k, rel=1e-9)
    assert r["servo.tau"][-1, 0] == pytest.approx(50.0, rel=1e-9)
    assert np.ptp(r["servo.theta"][:, 0]) > 1e-3  # it moved there
    r = _fixed_link(run, 50.0, t_end=0.5, q0=0.3, tau0=50.0)
    np.testing.assert_allclose(r["servo.theta"][:, 0], 0.3 + 50.0 / k, rtol=1e-15)
    np.testing.assert_allclose(r["servo.tau"][:, 0], 50.0, rtol=1e-10)


def test_free_flexible_joint_energy_is_rk4s_exact_factor(run: Run) -> None:
    """No damping, no command, the link fixed: E = ½Jω² + ½k(θ − q)² changes only by
    RK4's amplitude factor, E_n = E_0 |R(iω₁s)|^{2n} with R(z) = 1 + z + z²/2 + z³/6 +
    z⁴/24, s = dt/substeps, ω₁ = sqrt(k/J): conserved to RK4 accuracy, (ω₁s)⁶/72 per
    sub-step."""
    k, m = 3e4, 10
    r = _fixed_link(run, 0.0, t_end=1.0, q0=0.3, tau0=40.0, substeps=m)
    e = r["servo.theta"][:, 0] - 0.3
    w = r["servo.omega"][:, 0]
    E = 0.5 * J * w**2 + 0.5 * k * e**2
    z = 1j * math.sqrt(k / J) * 1e-3 / m
    R = abs(1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24)
    steps = np.arange(E.size) * m
    # round-off over 10,000 sub-steps: a few 1e-12, against a drift of 1.3e-9
    np.testing.assert_allclose(E / E[0], R ** (2 * steps), rtol=1e-11)
    drift = 1.0 - E[-1] / E[0]
    assert drift == pytest.approx(steps[-1] * abs(z) ** 6 / 72, rel=1e-3)  # the leading term
    assert 0 < drift < 1e-7
    assert np.max(np.abs(e)) > 1e-3  # it oscillates


# ------------------------------------------------------------------ coupling to a mass


def _two_masses(wh: float, mu: float, zeta: float, extrapolation: str, periods: float = 20.0
                ) -> tuple[float, list[str]]:  # fmt: skip
    """A free flexible servo (J, spring k, damper c) co-simulated against a link of
    inertia M = J/μ (two exact transfer functions q = τ/(M s²), q̇ = τ/(M s)), preloaded
    and let go at the step dt = ωh/ω; returns the measured amplitude growth per step
    (from a fit of log E over ``periods`` periods) and the servo's warnings."""
    k = 3e4
    M = J / mu
    omega = math.sqrt(k * (1 / J + 1 / M))
    dt = wh / omega
    c = zeta * 2 * math.sqrt(k * J * M / (J + M))
    d = Diagram("two_masses").add(
        Constant("u", value=0.0),
        ServoPlant(
            "servo", mode="flexible", gear_damping=c, tau0=10.0, substeps=20, link_inertia=M
        ),
        TransferFunction("q", num=[1.0], den=[M, 0.0, 0.0], unit="rad"),
        TransferFunction("qd", num=[1.0], den=[M, 0.0], unit="rad/s"),
    )
    for c_ in ("u.y -> servo.u", "servo.tau -> q.u", "servo.tau -> qd.u", "q.y -> servo.q",
               "qd.y -> servo.qd"):  # fmt: skip
        d.connect(c_)
    n = round(periods * 2 * math.pi / wh)
    r = simulate(d, n * dt, dt, engine="interpreted", extrapolation=extrapolation)
    th, om = r["servo.theta"][:, 0], r["servo.omega"][:, 0]
    q, v = r["q.y"][:, 0], r["qd.y"][:, 0]
    E = 0.5 * J * om**2 + 0.5 * M * v**2 + 0.5 * k * (th - q) ** 2
    slope = np.polyfit(np.arange(E.size), np.log(E), 1)[0]
    return math.exp(slope / 2), r.metadata["warnings"]


def _phi(mu: float) -> float:
    return mu * (2 + mu) / (1 + mu) ** 2


@pytest.mark.parametrize("mu", [0.25, 1.0, 4.0])
def test_held_coupling_grows_the_gear_mode_at_the_derived_rate(mu: float) -> None:
    """Undamped, inputs held: the co-simulated two-mass system gains energy at every
    step size; its amplitude grows by 1 + φ(ωh)²/4 per step, φ = μ(2+μ)/(1+μ)²."""
    for wh in (0.05, 0.1, 0.2):
        growth, warnings = _two_masses(wh, mu, 0.0, "hold")
        predicted = _phi(mu) * wh**2 / 4
        assert growth - 1 == pytest.approx(predicted, rel=0.02), (mu, wh)
        assert len(warnings) == 1  # unstable at every step: the servo says so


def test_linear_extrapolation_grows_it_at_fourth_order() -> None:
    """With the inputs extrapolated from their last two values: 1 + φ(ωh)⁴/6 per step."""
    for wh in (0.1, 0.15):
        growth, _ = _two_masses(wh, 1.0, 0.0, "linear")
        assert growth - 1 == pytest.approx(0.75 * wh**4 / 6, rel=0.03), wh


def test_damped_coupling_is_stable_below_the_derived_limit() -> None:
    """Gear damping ζ = 0.05, μ = 1: the measured stability limit (bisection on the
    growth) is ω·h = 0.265, the formula 4ζ/φ = 0.267; the servo warns above it only."""
    zeta, lo, hi = 0.05, 0.15, 0.4
    assert _two_masses(lo, 1.0, zeta, "hold")[0] < 1.0
    assert _two_masses(hi, 1.0, zeta, "hold")[0] > 1.0
    while hi - lo > 0.002:
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if _two_masses(mid, 1.0, zeta, "hold")[0] < 1.0 else (lo, mid)
    predicted = 4 * zeta / _phi(1.0)
    print(f"measured stability limit w*h = {lo:.4f} .. {hi:.4f}, predicted {predicted:.4f}")
    assert abs((lo + hi) / 2 - predicted) < 0.01
    assert _two_masses(0.9 * predicted, 1.0, zeta, "hold", periods=1)[1] == []
    assert len(_two_masses(1.1 * predicted, 1.0, zeta, "hold", periods=1)[1]) == 1


def test_coupling_warning_word_for_word() -> None:
    servo = ServoPlant("servo", mode="flexible", link_inertia=0.881455, motor_viscous=1e-4)
    d = Diagram().add(Constant("u", value=0.0), Constant("q", value=0.0, unit="rad"),
                      Constant("qd", value=0.0, unit="rad/s"), servo)  # fmt: skip
    for c in ("u.y -> servo.u", "q.y -> servo.q", "qd.y -> servo.qd"):
        d.connect(c)
    r = simulate(d, 0.002, 0.001, engine="interpreted")
    assert r.metadata["warnings"] == [
        "block 'servo', joint 1: the gear mode (joint and link alone) is unstable in the "
        "co-simulation at dt = 0.001 s: ω = sqrt(k (1/J + 1/M)) = 251.9 rad/s, ω·dt = 0.252; "
        "held inputs add the damping ratio -0.0494 against the gear's 0.00092 (stable for "
        "ω·dt < 0.00469): give gear_damping >= 11.6 N m s/rad, a smaller dt, or "
        "extrapolation = 'linear'"
    ]


def test_rk4_substep_warning() -> None:
    d = Diagram().add(Constant("u", value=1.0), ServoPlant("servo", substeps=1))
    d.connect("u.y -> servo.u")
    r = simulate(d, 0.002, 0.001, engine="interpreted")
    assert r.metadata["warnings"] == [
        "block 'servo', joint 1: RK4 with substeps = 1 is unstable at h = 0.001 s (the "
        "fastest mode, |λ| = 6283 rad/s, is outside RK4's stability region, |λ|·h/substeps "
        "< 2.8): give substeps >= 3"
    ]


# ------------------------------------------------------------------ parameters from an arm


def test_model_fills_the_motor_parameters_it_carries() -> None:
    from cosim.robot.model import load_arm_model

    arm = load_arm_model(ARMS / "ur5e_motors.toml")
    servo = ServoPlant("servo", mode="flexible", model=str(ARMS / "ur5e_motors.toml"),
                       coulomb=2.0)  # fmt: skip
    d = Diagram().add(Constant("u", value=0.0), Constant("q", value=0.0, unit="rad"),
                      Constant("qd", value=0.0, unit="rad/s"), servo)  # fmt: skip
    for c in ("u.y -> servo.u", "q.y -> servo.q", "qd.y -> servo.qd"):
        d.connect(c)
    d.build()
    v = servo.values
    assert servo.in_ports["u"].width == 6
    np.testing.assert_array_equal(v["gear_ratio"], arm.gear_ratio)
    np.testing.assert_array_equal(v["rotor_inertia"], arm.rotor_inertia)
    np.testing.assert_array_equal(v["motor_viscous"], arm.viscous / arm.gear_ratio**2)
    np.testing.assert_array_equal(v["coulomb_velocity"], arm.coulomb_velocity)
    np.testing.assert_array_equal(v["coulomb"], 2.0)  # the diagram's value wins
    np.testing.assert_array_equal(v["torque_constant"], 0.11)  # not in an arm file


def test_rigid_mode_takes_only_the_gear_ratio_from_the_model(run: Run) -> None:
    """The arm carries N²Jm and the friction in rigid mode: a rigid servo with the arm
    file is the rigid servo with its gear ratio (bit for bit), and a diagram that gives
    it a rotor inertia or friction is told why not."""
    u = [10.0, -20.0, 30.0, 5.0, -5.0, 1.0]
    a = run([Constant("u", value=u), ServoPlant("servo", model=str(ARMS / "ur5e_motors.toml"))],
            ("u.y -> servo.u",), 0.01, 1e-3)  # fmt: skip
    b = run([Constant("u", value=u), ServoPlant("servo", gear_ratio=101.0)],
            ("u.y -> servo.u",), 0.01, 1e-3)  # fmt: skip
    assert np.ptp(a["servo.tau"]) > 1.0
    np.testing.assert_array_equal(a.data, b.data)
    with pytest.raises(ConfigError) as info:
        ServoPlant("servo", model=str(ARMS / "ur5e_motors.toml"), coulomb=5.0)
    assert str(info.value) == (
        "servo.coulomb: applies to mode = 'flexible' or 'bench' only (in rigid mode the arm "
        "carries the reflected rotor inertia and the friction: its file's [motors] table)"
    )


def test_flexible_coupling_check_reads_the_link_inertia_at_q0() -> None:
    """ω_j = sqrt(k (1/J_j + 1/M_jj)) with M from the mass matrix without motors at q0."""
    from cosim.robot.dynamics import mass_matrix
    from cosim.robot.model import load_arm_model

    q0 = [0.0, -math.pi / 2, math.pi / 2, -math.pi / 2, -math.pi / 2, 0.0]
    servo = ServoPlant("servo", mode="flexible", model=str(ARMS / "ur5e_motors.toml"), q0=q0,
                       gear_damping=[200.0, 200.0, 200.0, 0.0, 0.0, 0.0])  # fmt: skip
    d = Diagram().add(Constant("u", value=0.0), Constant("q", value=q0, unit="rad"),
                      Constant("qd", value=0.0, unit="rad/s"), servo)  # fmt: skip
    for c in ("u.y -> servo.u", "q.y -> servo.q", "qd.y -> servo.qd"):
        d.connect(c)
    r = simulate(d, 0.002, 0.001, engine="interpreted")
    arm = load_arm_model(ARMS / "ur5e_motors.toml")
    M = np.diag(mass_matrix(arm, np.array(q0), motors=False))
    Jj = arm.gear_ratio**2 * arm.rotor_inertia
    omega = np.sqrt(3e4 * (1 / Jj + 1 / M))
    assert [w.split(":")[0] for w in r.metadata["warnings"]] == [
        f"block 'servo', joint {j}"
        for j in (4, 5, 6)  # the undamped wrist joints
    ]
    for w, j in zip(r.metadata["warnings"], (3, 4, 5), strict=True):
        assert f"ω = sqrt(k (1/J + 1/M)) = {omega[j]:.4g} rad/s" in w
    np.testing.assert_array_equal(r["servo.theta"][0], q0)  # starts at the link


# ------------------------------------------------------------------ bad parameters


@pytest.mark.parametrize(
    ("params", "message"),
    [
        ({"mode": "soft"}, "servo.mode: must be one of 'rigid', 'flexible', 'bench', got 'soft'"),
        ({"substeps": 0}, "servo.substeps: must be an integer >= 1, got 0"),
        ({"gear_ratio": -1.0}, "servo.gear_ratio: must be > 0, got -1.0"),
        ({"gear_ratio": [101.0, 0.0]}, "servo.gear_ratio: must be > 0 for joint 2, got 0.0"),
        ({"current_limit": 0.0}, "servo.current_limit: must be > 0, got 0.0"),
        ({"current_limit": math.nan}, "servo.current_limit: must not be nan"),
        ({"torque_constant": math.inf},
         "servo.torque_constant: must be finite (no nan or inf)"),
        ({"torque_damping": 0.0}, "servo.torque_damping: must be > 0, got 0.0"),
        ({"mode": "bench", "coulomb": -1.0}, "servo.coulomb: must be >= 0, got -1.0"),
        ({"mode": "bench", "coulomb_velocity": 0.0},
         "servo.coulomb_velocity: must be > 0, got 0.0"),
        ({"mode": "flexible", "gear_damping": -2.0}, "servo.gear_damping: must be >= 0, got -2.0"),
        ({"gear_stiffness": 1e4}, "servo.gear_stiffness: applies to mode = 'flexible' only"),
        ({"mode": "bench", "q0": 0.1}, "servo.q0: applies to mode = 'flexible' only"),
        ({"mode": "flexible", "torque_bandwidth": 500.0},
         "servo.torque_bandwidth: applies to mode = 'rigid' only"),
        ({"mode": "flexible", "theta0": 0.0}, "servo.theta0: applies to mode = 'bench' only"),
        ({"tau0": 1.0, "mode": "bench"},
         "servo.tau0: applies to mode = 'rigid' or 'flexible' only"),
        ({"extrapolation": "cubic"},
         "servo.extrapolation: must be one of 'hold', 'linear', got 'cubic'"),
        ({"gear_ratio": [1.0, 2.0], "torque_constant": [1.0, 2.0, 3.0]},
         "servo: vector parameters differ in length (gear_ratio has 2, torque_constant has 3)"),
        ({"model": 3}, "servo.model: must be the path of an arm file, got 3"),
        ({"model": str(ARMS / "ur5e_motors.toml"), "gear_ratio": [1.0, 2.0]},
         "servo: the parameters have 2 values but the model has 6 joints"),
        ({"mode": "flexible", "model": str(ARMS / "ur5e.toml")},
         "servo.rotor_inertia: must be > 0 for joint 1, got 0.0 (from the [motors] "
         "rotor_inertia of ur5e.toml)"),
    ],
)  # fmt: skip
def test_bad_parameters_name_the_key(params: dict[str, object], message: str) -> None:
    with pytest.raises(ConfigError) as info:
        ServoPlant("servo", **params)  # type: ignore[arg-type]
    assert str(info.value) == message


def test_errors_in_a_file_name_the_file_and_a_missing_model() -> None:
    text = """
connections = ["u.y -> servo.u"]
[blocks.u]
type = "Constant"
value = 1.0
[blocks.servo]
type = "ServoPlant"
model = "../arms/nothing.toml"
"""
    with pytest.raises(ConfigError) as info:
        loads_diagram(text, file="d/servo.toml", base_dir="d")
    assert str(info.value) == (
        "d/servo.toml: blocks.servo.model: d/../arms/nothing.toml: no such arm file; a "
        "shipped arm is named without a path (ur5e, ur5e_mdh, ur5e_motors); a path is "
        "relative to the diagram file"
    )


# ------------------------------------------------------------------ against the C FMU


@pytest.fixture(scope="module")
def servo_fmu(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from cosim.fmu.build import build

    return build("servo", tmp_path_factory.mktemp("fmu"), 2)


_FMU_CASES = {
    "rigid": ({"torque_bandwidth": 300.0, "current_limit": 4.0}, ("u",), ("tau", "current")),
    "flexible": ({"motor_viscous": 2e-4, "coulomb": 3.0, "gear_stiffness": 2e3,
                  "gear_damping": 4.0, "current_limit": 4.0},
                 ("u", "q", "qd"), ("tau", "theta", "omega", "current")),
    "bench": ({"motor_viscous": 1e-4, "coulomb": 2.0, "coulomb_velocity": 0.05,
               "current_limit": 3.0}, ("u", "tau_load"), ("theta", "omega", "tau", "current")),
}  # fmt: skip


@pytest.mark.parametrize("extrapolation", ["hold", "linear"])
@pytest.mark.parametrize("mode", sorted(_FMU_CASES))
def test_the_block_is_the_c_fmu_bit_for_bit(servo_fmu: Path, mode: str, extrapolation: str
                                           ) -> None:  # fmt: skip
    """docs/servo.md has two implementations, this block and fmus/servo/servo.c: driven by
    the same inputs (sines through a Gain, so that the master passes the slopes
    (u_k − u_{k−1})/h, which the FMU gets by fmi2SetRealInputDerivatives), with
    saturation and Coulomb friction active, they agree bit for bit."""
    from tests.fmu._master import run as run_fmu

    params, inputs, outputs = _FMU_CASES[mode]
    units = {"u": "N m", "q": "rad", "qd": "rad/s", "tau_load": "N m"}
    d = Diagram("vs_fmu").add(ServoPlant("servo", mode=mode, extrapolation=extrapolation,
                                         **params))  # type: ignore[arg-type]  # fmt: skip
    for j, name in enumerate(inputs):
        d.add(Sine(f"s{j}", amplitude=[60.0, 0.4, 3.0, 20.0][j], frequency=1.0 + 2.3 * j,
                   phase=0.3 * j), Gain(f"g{j}", k=1.0, unit=units[name]))  # fmt: skip
        d.connect(f"s{j}.y -> g{j}.u").connect(f"g{j}.y -> servo.{name}")
    dt, n = 1e-3, 400
    r = simulate(d, n * dt, dt, engine="interpreted")
    u = {name: r[f"g{j}.y"][:, 0] for j, name in enumerate(inputs)}
    fmu_params = {"mode": MODES.index(mode), **params}

    def slopes(t: float) -> dict[str, float]:
        k = round(t / dt)
        return {name: (v[k] - v[k - 1]) / dt if k > 0 else 0.0 for name, v in u.items()}

    out = run_fmu(
        servo_fmu, fmu_params, lambda t: {name: v[round(t / dt)] for name, v in u.items()},
        n, dt, outputs, slopes=slopes if extrapolation == "linear" else None,
    )  # fmt: skip
    block = np.column_stack([r[f"servo.{name}"][:, 0] for name in outputs])
    assert np.ptp(block, axis=0).min() > 0.0  # every output moves
    assert np.max(np.abs(r["servo.current"])) == params["current_limit"]  # it saturates
    np.testing.assert_array_equal(block, out)
