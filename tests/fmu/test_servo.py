"""The servo FMU (fmus/servo) against independent references: closed forms of the three
modes under fmpy's own master (simulate_fmu), the convergence orders of its RK4 and of
its input extrapolation, FMU-state rollback, and the FMI 3.0 build against the FMI 2.0
build. Parameters are docs/servo.md's defaults unless a test sets them."""

from __future__ import annotations

import math
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy.fmi1 import FMICallException

from tests.fmu._master import Slave, run

N, JM, KT = 101.0, 1e-4, 0.11  # gear_ratio, rotor_inertia, torque_constant defaults
J = N * N * JM  # link-side inertia, 1.0201 kg m²
BM = 1e-3  # a motor viscous friction for the bench tests: B = N² Bm = 10.201, J/B = 0.1 s
B = N * N * BM
BENCH = {"mode": 2, "motor_viscous": BM}


def bench_step(t: np.ndarray, tau: float) -> tuple[np.ndarray, np.ndarray]:
    """θ, ω of J θ'' + B θ' = τ from rest (no Coulomb, no saturation)."""
    e = np.exp(-B * t / J)
    return (tau / B) * (t - (J / B) * (1.0 - e)), (tau / B) * (1.0 - e)


def simulate(fmu: Path, stop: float, dt: float, start: dict, outputs: list[str]) -> np.ndarray:
    return fmpy.simulate_fmu(
        str(fmu), stop_time=stop, output_interval=dt, start_values=start, output=outputs
    )


def test_bench_step_response_is_the_closed_form(fmus: dict[str, Path]) -> None:
    r = simulate(fmus["servo"], 0.5, 1e-3, {**BENCH, "u": 2.0}, ["theta", "omega", "tau"])
    theta, omega = bench_step(r["time"], 2.0)
    assert theta[-1] > 0.07  # moved: 0.0786 rad after 0.5 s
    np.testing.assert_allclose(r["theta"], theta, rtol=0, atol=1e-12)
    np.testing.assert_allclose(r["omega"], omega, rtol=0, atol=1e-12)
    np.testing.assert_allclose(r["tau"], 2.0, rtol=1e-15)  # tau = N Kt i = u, feedthrough


def test_bench_load_torque_opposes_the_command(fmus: dict[str, Path]) -> None:
    r = simulate(fmus["servo"], 0.3, 1e-3, {**BENCH, "u": 3.0, "tau_load": 1.0}, ["omega"])
    _, omega = bench_step(r["time"], 2.0)  # the net torque 3 - 1
    np.testing.assert_allclose(r["omega"], omega, rtol=0, atol=1e-12)


def rigid_step(t: np.ndarray, tau: float, fc: float = 1000.0, zeta: float = 0.7) -> np.ndarray:
    """τ of τ'' = ωc² (τm − τ) − 2ζωc τ' from rest: the underdamped second-order step."""
    wc = 2 * math.pi * fc
    wd = wc * math.sqrt(1 - zeta**2)
    envelope = np.exp(-zeta * wc * t)
    return tau * (1 - envelope * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta**2) * np.sin(wd * t)))


def test_rigid_torque_lag_is_the_second_order_step_response(fmus: dict[str, Path]) -> None:
    errors = []
    for m in (10, 20):
        r = simulate(fmus["servo"], 0.005, 1e-4, {"u": 10.0, "substeps": m}, ["tau", "current"])
        reference = rigid_step(r["time"], 10.0)
        assert reference.max() > 10.4  # the overshoot of ζ = 0.7 (4.6 %) is in the window
        errors.append(np.abs(r["tau"] - reference).max())
        np.testing.assert_allclose(r["current"], 10.0 / (N * KT), rtol=1e-15)
    # ωc h/m = 0.063 at m = 10: RK4's error, and it shrinks as (h/m)^4
    assert errors[0] < 2e-6
    assert 12 < errors[0] / errors[1] < 20


def test_saturation_caps_the_current_and_the_torque(fmus: dict[str, Path]) -> None:
    i_max = 2.0
    for u in (1000.0, -1000.0):
        start = {**BENCH, "u": u, "current_limit": i_max}
        r = simulate(fmus["servo"], 0.2, 1e-3, start, ["current", "tau", "omega"])
        sign = math.copysign(1.0, u)
        assert np.all(r["current"] == sign * i_max)  # clamp returns the limit itself
        np.testing.assert_allclose(r["tau"], sign * N * KT * i_max, rtol=1e-15)
        _, omega = bench_step(r["time"], sign * N * KT * i_max)  # driven by τ_max, not u
        np.testing.assert_allclose(r["omega"], omega, rtol=0, atol=1e-12)
    # inside the limit the command passes: i = u / (N Kt)
    r = simulate(
        fmus["servo"], 0.01, 1e-3, {**BENCH, "u": 20.0, "current_limit": i_max}, ["current"]
    )
    np.testing.assert_allclose(r["current"], 20.0 / (N * KT), rtol=1e-15)


def test_flexible_joint_at_rest_carries_the_command_through_the_spring(
    fmus: dict[str, Path],
) -> None:
    """Static load: with damping the motor settles where the gear torque k (θ − q) equals
    the motor torque, so θ − q = τ/k (the link held at q = 0.3 rad)."""
    k, c, u, q = 3e4, 50.0, 20.0, 0.3
    start = {"mode": 1, "gear_stiffness": k, "gear_damping": c, "u": u, "q": q}
    r = simulate(fmus["servo"], 2.0, 1e-3, start, ["theta", "omega", "tau"])
    assert abs(r["theta"][50] - q - u / k) > 1e-5  # still moving after 50 ms
    assert r["theta"][-1] - q == pytest.approx(u / k, abs=1e-12)
    assert abs(r["omega"][-1]) < 1e-9
    assert r["tau"][-1] == pytest.approx(u, rel=1e-9)


def test_flexible_joint_without_damping_oscillates_at_sqrt_k_over_j_and_keeps_its_energy(
    fmus: dict[str, Path],
) -> None:
    """c = B = 0, u = 0, the link held: θ − q = δ cos(ω t), ω = sqrt(k/J), and the energy
    ½ J θ'² + ½ k (θ − q)² is constant."""
    k, q, delta = 3e4, 0.3, 1e-3
    start = {"mode": 1, "gear_stiffness": k, "q": q, "theta": q + delta}
    r = simulate(fmus["servo"], 1.0, 1e-3, start, ["theta", "omega", "tau"])
    w = math.sqrt(k / J)
    # RK4's phase error, ω⁵ (h/m)⁴ t / 120 ≈ 1.2e-7 rad after 1 s, bounds the difference
    np.testing.assert_allclose(r["theta"] - q, delta * np.cos(w * r["time"]), rtol=0, atol=5e-10)
    energy = 0.5 * J * r["omega"] ** 2 + 0.5 * k * (r["theta"] - q) ** 2
    assert np.ptp(energy) / energy[0] < 1e-8
    np.testing.assert_allclose(r["tau"], k * (r["theta"] - q), rtol=1e-12, atol=1e-15)


def test_rk4_error_falls_as_the_fourth_power_of_the_substep(fmus: dict[str, Path]) -> None:
    """One communication step of 0.1 s (= J/B), m sub-steps: the error against the closed
    form falls by 2⁴ per halving of h/m (and stays far above round-off)."""
    errors = []
    for m in (4, 8, 16):
        r = simulate(fmus["servo"], 0.4, 0.1, {**BENCH, "u": 2.0, "substeps": m}, ["theta"])
        theta, _ = bench_step(r["time"], 2.0)
        errors.append(abs(r["theta"][-1] - theta[-1]))
    assert errors[-1] > 1e-11
    ratios = [errors[i] / errors[i + 1] for i in range(2)]
    assert all(14 < x < 19 for x in ratios), ratios


def test_input_derivatives_extrapolate_a_ramp_with_rk4_accuracy(fmus: dict[str, Path]) -> None:
    """u = a t. Held, the command lags by up to one step: the error at t = 0.4 s is of
    order 1 in the step. Extrapolated with its exact slope (fmi2SetRealInputDerivatives),
    only RK4's error is left: order 4."""
    a, lam = 5.0, B / J

    def theta(t: float) -> float:
        return (a / B) * (t * t / 2 - t / lam + (1 - math.exp(-lam * t)) / lam**2)

    def measured(slopes: bool) -> list[float]:
        errors = []
        for dt in (0.02, 0.01, 0.005):
            n = round(0.4 / dt)
            out = run(
                fmus["servo"],
                {**BENCH, "substeps": 2},
                lambda t: {"u": a * t},
                n,
                dt,
                ["theta"],
                slopes=(lambda t: {"u": a}) if slopes else None,
            )
            errors.append(abs(out[-1, 0] - theta(n * dt)))
        return errors

    held, extrapolated = measured(False), measured(True)
    assert all(1.9 < held[i] / held[i + 1] < 2.1 for i in range(2)), held
    assert all(14 < extrapolated[i] / extrapolated[i + 1] < 19 for i in range(2)), extrapolated
    assert extrapolated[0] < 1e-5 * held[0]


def test_input_derivatives_of_q_and_qd_reach_the_flexible_gear(fmus: dict[str, Path]) -> None:
    """The link moves at a constant speed (q = v t, qd = v) and drags the motor through the
    gear. With q extrapolated, a run at 1 ms agrees with one at 1/8 ms (both extrapolated)
    a thousand times better than a run with q held: the slopes reach the gear equation."""
    k, c, v = 3e4, 300.0, 0.5
    params = {"mode": 1, "gear_stiffness": k, "gear_damping": c, "omega": v, "substeps": 4}

    def final(dt: float, slopes: bool) -> float:
        n = round(0.2 / dt)
        out = run(
            fmus["servo"],
            params,
            lambda t: {"q": v * t, "qd": v},
            n,
            dt,
            ["theta"],
            slopes=(lambda t: {"q": v, "qd": 0.0}) if slopes else None,
        )
        return float(out[-1, 0])

    fine = final(1e-3 / 8, True)
    assert abs(final(1e-3, True) - fine) < 1e-3 * abs(final(1e-3, False) - fine)


def test_rollback_through_fmu_state_and_its_serialization_is_bit_exact(
    fmus: dict[str, Path],
) -> None:
    """Run to t1, save, run to t2; restore, rerun to t2: the same outputs bit for bit, from
    the FMU state and from its serialized bytes (also in a fresh instance)."""
    params = {"mode": 1, "gear_damping": 20.0, "coulomb": 2.0, "current_limit": 5.0}
    dt, names = 1e-3, ["tau", "theta", "omega", "current"]

    def drive(s: Slave, k0: int, k1: int) -> np.ndarray:
        rows = []
        for k in range(k0, k1):
            t = k * dt
            s.set(
                {"u": 40 * math.sin(7 * t), "q": 0.1 * math.sin(3 * t), "qd": 0.3 * math.cos(3 * t)}
            )
            s.fmu.doStep(t, dt)
            rows.append(s.get(names))
        return np.array(rows)

    s = Slave(fmus["servo"], params)
    try:
        drive(s, 0, 100)
        state = s.fmu.getFMUstate()
        blob = s.fmu.serializeFMUstate(state)
        first = drive(s, 100, 200)
        assert np.ptp(first[:, 0]) > 1.0  # the gear torque moves
        s.fmu.setFMUstate(state)
        again = drive(s, 100, 200)
        restored = s.fmu.deSerializeFMUstate(blob)
        s.fmu.setFMUstate(restored)
        from_bytes = drive(s, 100, 200)
        s.fmu.freeFMUstate(state)
        s.fmu.freeFMUstate(restored)
    finally:
        s.close()
    assert np.array_equal(first, again)
    assert np.array_equal(first, from_bytes)
    fresh = Slave(fmus["servo"], params)  # a new instance, restored from the bytes
    try:
        fresh.fmu.setFMUstate(fresh.fmu.deSerializeFMUstate(blob))
        assert np.array_equal(first, drive(fresh, 100, 200))
    finally:
        fresh.close()


def test_a_serialized_state_of_another_model_is_refused(fmus: dict[str, Path]) -> None:
    other = Slave(fmus["feedthrough"])
    s = Slave(fmus["servo"])
    try:
        blob = other.fmu.serializeFMUstate(other.fmu.getFMUstate())
        with pytest.raises(FMICallException) as err:
            s.fmu.deSerializeFMUstate(blob)
        assert err.value.status == 3
    finally:
        other.close()
        s.close()


@pytest.mark.parametrize("mode", [0, 1, 2])
def test_the_fmi3_build_equals_the_fmi2_build_bit_for_bit(fmus: dict[str, Path], mode: int) -> None:
    t = np.linspace(0.0, 0.2, 21)
    signals = np.array(
        list(
            zip(
                t,
                30 * np.sin(20 * t),
                0.2 * np.sin(5 * t),
                np.cos(5 * t),
                np.full_like(t, 0.5),
                strict=True,
            )
        ),
        dtype=[("time", float), ("u", float), ("q", float), ("qd", float), ("tau_load", float)],
    )
    start = {"mode": mode, "gear_damping": 30.0, "motor_viscous": BM, "current_limit": 2.0}
    names = ["tau", "theta", "omega", "current"]
    results = [
        fmpy.simulate_fmu(
            str(fmus[key]),
            stop_time=0.2,
            output_interval=1e-3,
            input=signals,
            start_values=start,
            output=names,
        )
        for key in ("servo", "servo_fmi3")
    ]
    assert fmpy.read_model_description(str(fmus["servo_fmi3"])).fmiVersion == "3.0"
    for name in names:
        assert np.ptp(results[0][name]) > 0 or name in ("theta", "omega")  # not trivial
        assert np.array_equal(results[0][name], results[1][name]), name


def test_bad_parameters_are_refused_with_a_message(
    fmus: dict[str, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    for name, value, expected in [
        ("gear_ratio", -1.0, "servo: parameter gear_ratio must be > 0, got -1"),
        ("coulomb_velocity", 0.0, "servo: parameter coulomb_velocity must be > 0, got 0"),
        ("gear_damping", float("nan"), "servo: parameter gear_damping must be >= 0, got nan"),
        ("mode", 3, "servo: parameter mode must be 0 (rigid), 1 (flexible) or 2 (bench), got 3"),
        ("substeps", 0, "servo: parameter substeps must be >= 1, got 0"),
    ]:
        with pytest.raises(FMICallException) as err:
            Slave(fmus["servo"], {name: value})
        assert err.value.status == 3
        assert f"[ERROR] {expected}" in capsys.readouterr().out


def test_fixed_parameters_cannot_change_while_stepping(
    fmus: dict[str, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    s = Slave(fmus["servo"], {"mode": 2})
    try:
        s.fmu.doStep(0.0, 1e-3)
        s.set({"current_limit": 3.0})  # tunable: allowed
        with pytest.raises(FMICallException):
            s.set({"gear_ratio": 50.0})
        assert (
            "[ERROR] servo: cannot set gear_ratio in step mode (a fixed parameter or a start value)"
        ) in capsys.readouterr().out
    finally:
        s.fmu.freeInstance()


def test_a_communication_point_other_than_the_fmu_time_is_an_error(
    fmus: dict[str, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    s = Slave(fmus["servo"])
    try:
        s.fmu.doStep(0.0, 0.25)
        with pytest.raises(FMICallException):
            s.fmu.doStep(0.5, 0.25)
        assert (
            "[ERROR] servo: fmi2DoStep: currentCommunicationPoint 0.5 s is not the FMU's "
            "time 0.25 s"
        ) in capsys.readouterr().out
    finally:
        s.fmu.freeInstance()
