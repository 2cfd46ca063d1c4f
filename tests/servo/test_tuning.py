"""PID design: MATLAB's documented pidtune result, closed-form crossovers of the fallback
designs, every UR5e joint, the rules (SIMC's published margins, Ziegler-Nichols' closed
form); every margin is measured by control.stability_margins on the resulting loop."""

from __future__ import annotations

import math
import re

import control
import numpy as np
import pytest

from cosim.errors import InputError
from cosim.robot.model import load_arm_model
from cosim.servo import (
    PIDGains,
    continuous_pid,
    joint_plant,
    simc_double_integrating,
    simc_integrating,
    simc_servo,
    tune,
    ultimate_gain,
    ziegler_nichols,
)

THIRD = control.tf([1], [1, 3, 3, 1])  # 1/(s+1)^3
J_SERVO, B_SERVO = 1.5, 5.0
SERVO = control.tf([1], [J_SERVO, B_SERVO, 0])  # K/(s(Js+b)), the servo_tf.toml joint
Q_NOMINAL = np.array([0.0, -1.2, 1.4, -1.6, -1.57, 0.0])


def _margins(g: PIDGains, plant: control.TransferFunction) -> tuple[float, float, float, bool]:
    """(crossover, phase margin, gain margin, closed-loop stable) by control alone."""
    L = continuous_pid(g) * plant
    gm, pm, _, _, wgc, _ = control.stability_margins(L)
    poles = control.feedback(L, 1).poles()
    return float(wgc), float(pm), float(gm), bool(np.all(poles.real < 0))


def _check_reported(g: PIDGains, plant: control.TransferFunction) -> None:
    wgc, pm, gm, stable = _margins(g, plant)
    assert g.crossover == pytest.approx(wgc, rel=1e-9)
    assert g.phase_margin == pytest.approx(pm, abs=1e-6)
    assert g.gain_margin == pytest.approx(gm, rel=1e-6)
    assert g.stable is stable


def test_pi_on_a_third_order_lag_is_matlabs_pidtune_result() -> None:
    """MATLAB's documentation: pidtune(1/(s+1)^3, 'PI', 0.52) gives Kp = 1.14, Ki = 0.454
    (phase margin 60 deg by default). Those 3-digit gains measure 0.5214 rad/s and 60.01 deg
    with control; the exact solution of the two conditions is within 1 % of them."""
    g = tune(THIRD, 0.52, 60, "pi")
    assert g.kp == pytest.approx(1.14, rel=0.01)
    assert g.ki == pytest.approx(0.454, rel=0.005)
    matlab = _margins(PIDGains(kp=1.14, ki=0.454), THIRD)
    assert abs(matlab[1] - 60.0) < 1.0
    assert abs(matlab[0] / 0.52 - 1.0) < 0.02
    assert g.kd == 0.0
    assert g.form == "pi"
    assert g.met is True
    wgc, pm, _, stable = _margins(g, THIRD)
    assert stable
    assert abs(pm - 60.0) < 1.0
    assert abs(wgc / 0.52 - 1.0) < 0.02
    _check_reported(g, THIRD)
    assert g.message == "met: crossover 0.52 rad/s, phase margin 60.0 deg"


@pytest.mark.parametrize("form", ["pd", "pid", "pidf"])
def test_integrating_servo_plant(form) -> None:
    g = tune(SERVO, 10.0, 60, form)
    assert g.met is True, g.message
    wgc, pm, _, stable = _margins(g, SERVO)
    assert stable
    assert abs(pm - 60.0) < 1.0
    assert abs(wgc / 10.0 - 1.0) < 0.02
    _check_reported(g, SERVO)
    if form == "pid":  # the fixed structure: Ti = 4 Td, tf = Td / 10
        assert g.Ti == pytest.approx(4 * g.Td, rel=1e-12)
        assert g.tf == pytest.approx(g.Td / 10, rel=1e-12)


def test_pid_without_integral_action_is_the_pd_design() -> None:
    """Ti/Td = inf removes the integral term: the pid form becomes the pd form."""
    pid = tune(SERVO, 10.0, 60, "pid", ti_td_ratio=math.inf)
    pd = tune(SERVO, 10.0, 60, "pd")
    assert pid.ki == 0.0
    assert (pid.kp, pid.kd, pid.tf) == pytest.approx((pd.kp, pd.kd, pd.tf), rel=1e-9)


def test_pidf_reaches_what_the_fixed_filter_cannot() -> None:
    """At 62.8 rad/s the plant has -177 deg: 57 deg of lead is needed, more than the pid form
    with N = 10 gives (55.7 deg); pidf raises N and meets the margin at the crossover."""
    fixed = tune(SERVO, 62.8, 60, "pid")
    assert fixed.met is False
    assert fixed.message.startswith("target not reachable: a PID controller gives at most ")
    _check_reported(fixed, SERVO)
    assert fixed.phase_margin == pytest.approx(60.0, abs=1e-6)  # at the lower crossover
    assert fixed.crossover < 62.8
    free = tune(SERVO, 62.8, 60, "pidf")
    assert free.met is True
    assert free.N > 10
    wgc, pm, _, stable = _margins(free, SERVO)
    assert stable
    assert abs(pm - 60) < 1
    assert abs(wgc / 62.8 - 1) < 0.02


def test_p_lowers_the_crossover_to_where_the_margin_is_met() -> None:
    """P on K/(s(Js+b)): PM(w) = 90 - atan(w J/b) = 60 deg at w = tan(30 deg) b/J."""
    g = tune(SERVO, 10.0, 60, "p")
    assert g.met is False
    assert g.message.startswith(
        "target not reachable: a P controller gives at most 18.4 deg of phase margin at 10 "
        "rad/s (the plant's phase there is -161.6 deg); 60 deg is met at the lower crossover "
        "1.925 rad/s, which this design uses"
    )
    expected = math.tan(math.radians(30)) * B_SERVO / J_SERVO
    wgc, pm, _, _ = _margins(g, SERVO)
    assert wgc == pytest.approx(expected, rel=1e-9)
    assert pm == pytest.approx(60.0, abs=1e-6)


def test_pi_fallback_keeps_its_zero_a_decade_below_the_new_crossover() -> None:
    """1/(s+1)^3 at 2 rad/s has -189.7 deg. A PI with w Ti = 10 costs atan(0.1): the margin
    is 60 deg where 3 atan(w) = 120 - atan(0.1)."""
    g = tune(THIRD, 2.0, 60, "pi")
    assert g.met is False
    expected = math.tan((math.radians(120) - math.atan(0.1)) / 3)
    wgc, pm, _, stable = _margins(g, THIRD)
    assert stable
    assert wgc == pytest.approx(expected, rel=1e-9)
    assert pm == pytest.approx(60.0, abs=1e-6)
    assert g.Ti * wgc == pytest.approx(10.0, rel=1e-9)


def test_excess_phase_is_met_with_a_larger_margin() -> None:
    """P on 1/(s+1)^3 at 0.52 rad/s: PM = 180 - 3 atan(0.52) > 60, crossover exact."""
    g = tune(THIRD, 0.52, 60, "p")
    assert g.met is True
    wgc, pm, _, _ = _margins(g, THIRD)
    assert wgc == pytest.approx(0.52, rel=1e-9)
    assert pm == pytest.approx(180 - 3 * math.degrees(math.atan(0.52)), abs=1e-6)
    assert "the phase margin is larger than asked" in g.message


def test_nowhere_reachable_returns_the_best_margin_at_the_crossover() -> None:
    """A double integrator has -180 deg everywhere: PD with N = 10 gives at most
    asin(10/12) = 56.4 deg of margin, at any crossover."""
    plant = control.tf([1], [2.0, 0, 0])
    g = tune(plant, 5.0, 60, "pd")
    assert g.met is False
    assert "no crossover down to 0.0005 rad/s gives 60 deg" in g.message
    wgc, pm, _, stable = _margins(g, plant)
    assert stable
    assert wgc == pytest.approx(5.0, rel=1e-9)
    assert pm == pytest.approx(math.degrees(math.asin(10 / 12)), abs=1e-6)
    _check_reported(g, plant)


def test_negative_plant_gain_gives_negative_gains() -> None:
    g = tune(-THIRD, 0.52, 60, "pi")
    ref = tune(THIRD, 0.52, 60, "pi")
    assert g.kp == pytest.approx(-ref.kp, rel=1e-12)
    assert g.ki == pytest.approx(-ref.ki, rel=1e-12)
    assert g.met is True
    _check_reported(g, -THIRD)


@pytest.fixture(scope="module")
def ur5e():
    return load_arm_model("ur5e_motors")


@pytest.mark.parametrize("joint", range(6))
def test_every_ur5e_joint_at_10_hz(ur5e, joint) -> None:
    """Rigid linearisation at a nominal configuration, with the drive's 1 kHz torque loop:
    pidf meets 60 deg at 2 pi 10 rad/s; pid (N = 10) cannot and says so, and its achieved
    margins are what control measures."""
    plant = joint_plant(ur5e, joint, Q_NOMINAL, torque_loop=True)
    wc = 2 * math.pi * 10
    g = tune(plant, wc, 60, "pidf")
    assert g.met is True, g.message
    wgc, pm, _, stable = _margins(g, plant)
    assert stable
    assert abs(pm - 60) < 1
    assert abs(wgc / wc - 1) < 0.02
    _check_reported(g, plant)
    fixed = tune(plant, wc, 60, "pid")
    assert fixed.met is False
    assert "no crossover down to" in fixed.message
    _check_reported(fixed, plant)
    wgc, pm, _, stable = _margins(fixed, plant)
    assert stable
    assert pm < 60
    assert wgc == pytest.approx(wc, rel=1e-6)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        (
            {"form": "pdi"},
            "form: expected one of 'p', 'pi', 'pd', 'pid', 'pidf', got 'pdi' (did you mean 'pi'?)",
        ),
        ({"crossover": -1.0}, "crossover: must be finite and > 0, got -1.0"),
        ({"crossover": math.nan}, "crossover: must be finite and > 0, got nan"),
        ({"crossover": math.inf}, "crossover: must be finite and > 0, got inf"),
        ({"phase_margin": 180.0}, "phase_margin: must be finite and > 0 and < 180, got 180.0"),
        ({"filter_ratio": math.inf}, "filter_ratio: must be finite and > 0, got inf"),
        ({"ti_td_ratio": 0}, "ti_td_ratio: must be > 0 (or inf), got 0"),
    ],
)
def test_argument_errors(kwargs, message) -> None:
    args = {"crossover": 1.0, "phase_margin": 60.0, "form": "pid", **kwargs}
    with pytest.raises(InputError) as info:
        tune(THIRD, **args)
    assert str(info.value) == message


@pytest.mark.parametrize(
    ("plant", "message"),
    [
        (
            control.tf([1], [1, 1], 0.01),
            "plant: expected a continuous-time system, got a discrete one (dt = 0.01); the "
            "sampled loop is analysed by cosim.servo.evaluate",
        ),
        (
            control.tf([1, 0, 0], [1, 1]),
            "plant: improper (numerator degree 2 > denominator degree 1)",
        ),
        (
            "1/(s+1)",
            "plant: expected a control.TransferFunction, StateSpace or (num, den), got str",
        ),
    ],
)
def test_plant_errors(plant, message) -> None:
    with pytest.raises(InputError) as info:
        tune(plant, 1.0)
    assert str(info.value) == message


# --------------------------------------------------------------------------- rules


def test_ziegler_nichols_on_a_third_order_lag() -> None:
    """1/(s+1)^3: the phase is -180 deg at w = tan(60 deg) = sqrt(3), where |P| = 1/8."""
    u = ultimate_gain(THIRD)
    assert u.ku == pytest.approx(8.0, rel=1e-12)
    assert u.wu == pytest.approx(math.sqrt(3), rel=1e-12)
    assert u.tu == pytest.approx(2 * math.pi / math.sqrt(3), rel=1e-12)
    g = ziegler_nichols(THIRD, "pid")
    assert (g.kp, g.Ti, g.Td) == pytest.approx((0.6 * 8, u.tu / 2, u.tu / 8), rel=1e-12)
    assert g.tf == pytest.approx(g.Td / 10, rel=1e-12)
    pi = ziegler_nichols(THIRD, "pi")
    assert (pi.kp, pi.Ti) == pytest.approx((0.45 * 8, u.tu / 1.2), rel=1e-12)
    assert ziegler_nichols(THIRD, "p").kp == pytest.approx(4.0, rel=1e-12)
    for design in (g, pi):
        _check_reported(design, THIRD)
        assert design.stable


@pytest.mark.parametrize(
    ("plant", "message"),
    [
        (
            SERVO,
            "Ziegler-Nichols does not apply: the phase of 1 / (1.5 s^2 + 5 s) never "
            "reaches -180°, so there is no ultimate gain",
        ),
        (
            control.tf([1], [2, 0, 0]),
            "Ziegler-Nichols does not apply: the phase of 1 / (2 s^2) "
            "is constant (0° or -180°) at every frequency, so there is no ultimate gain",
        ),
        (
            control.tf([1], [1, -1]),
            "Ziegler-Nichols does not apply: the phase of 1 / (s - 1) "
            "never reaches -180°, so there is no ultimate gain",
        ),
    ],
)
def test_ziegler_nichols_refuses_without_an_ultimate_gain(plant, message) -> None:
    with pytest.raises(InputError) as info:
        ziegler_nichols(plant)
    assert str(info.value) == message


def test_simc_pi_on_an_integrating_process_has_skogestads_published_margins() -> None:
    """Skogestad (2003), integrating process k e^{-theta s}/s with tau_c = theta: Kc =
    0.5/(k theta), tau_I = 8 theta; GM = 2.96, PM = 46.9 deg, Ms = 1.70."""
    g = simc_integrating(1.0, 1.0, form="pi")
    assert (g.kp, g.Ti) == pytest.approx((0.5, 8.0), rel=1e-12)
    assert g.gain_margin == pytest.approx(2.96, abs=0.005)
    assert g.phase_margin == pytest.approx(46.9, abs=0.05)
    # Ms with the exact delay, by a dense sweep
    w = np.logspace(-3, 2, 200_001)
    L = (g.kp + g.ki / (1j * w)) / (1j * w) * np.exp(-1j * w)
    assert np.max(np.abs(1 / (1 + L))) == pytest.approx(1.70, abs=0.005)


def test_simc_servo_cancels_the_lag_and_gives_the_closed_form_loop() -> None:
    """K/(s(Js+b)), theta = 0: the series PID's tau_D = J/b cancels the lag, so
    L = (1/(tau_c s))(1 + 1/(4 tau_c s)): |L| = 1 at u = w tau_c with 16u^4 - 16u^2 - 1 = 0,
    PM = 90 - atan(1/(4u))."""
    tau_c = 0.1
    g = simc_servo(J_SERVO, B_SERVO, tau_c=tau_c, filter_ratio=1e5)
    u = math.sqrt((16 + math.sqrt(320)) / 32)
    assert g.crossover == pytest.approx(u / tau_c, rel=1e-4)
    assert g.phase_margin == pytest.approx(90 - math.degrees(math.atan(1 / (4 * u))), abs=0.01)
    _check_reported(g, SERVO)


def test_simc_series_to_parallel_is_exact() -> None:
    """kp + ki/s + kd s equals SIMC's Kc (1 + 1/(tau_I s))(1 + tau_D s) at every frequency."""
    s = 1j * np.logspace(-2, 3, 20)
    # integrating with lag, k' = 1/b, tau2 = J/b, theta = 0.01, tau_c = 0.05
    g = simc_servo(J_SERVO, B_SERVO, tau_c=0.05, theta=0.01)
    kc, ti, td = B_SERVO / 0.06, 4 * 0.06, J_SERVO / B_SERVO
    np.testing.assert_allclose(
        g.kp + g.ki / s + g.kd * s, kc * (1 + 1 / (ti * s)) * (1 + td * s), rtol=1e-12
    )
    # double integrating k'' = 3, theta = tau_c = 0.02: Kc = 1/(4 k'' (0.04)^2), tau_I = tau_D
    g = simc_double_integrating(3.0, 0.02)
    kc, t = 1 / (4 * 3.0 * 0.04**2), 4 * 0.04
    np.testing.assert_allclose(
        g.kp + g.ki / s + g.kd * s, kc * (1 + 1 / (t * s)) * (1 + t * s), rtol=1e-12
    )
    assert g.tf == pytest.approx(g.Td / 10, rel=1e-12)


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (
            lambda: simc_integrating(1.0, form="pi"),
            "tau_c: SIMC's default tau_c = theta needs a delay; "
            "without one give the desired closed-loop time constant tau_c [s]",
        ),
        (
            lambda: simc_integrating(1.0, 0.1, form="pid"),
            "tau2: SIMC's PID for an integrating process needs the lag tau2 > 0",
        ),
        (
            lambda: simc_integrating(1.0, 0.1, form="p"),
            "form: SIMC for integrating processes is 'pi', 'pid' or 'pd', got 'p'",
        ),
        (
            lambda: ziegler_nichols(THIRD, "pd"),
            "form: Ziegler-Nichols has rules for 'p', 'pi' and 'pid', got 'pd'",
        ),
    ],
)
def test_rule_errors(call, message) -> None:
    with pytest.raises(InputError) as info:
        call()
    assert str(info.value) == message


def test_an_unreachable_crossover_gets_the_best_reachable_design_not_a_sagging_one() -> None:
    """1/(s+1)^3 at 10 Hz is out of reach. The highest crossover that meets 60 deg needed
    the form's largest lead: ki = 0.0136, |L| crossing 0 dB three times and a step that
    peaked at 0.90, sagged to 0.47 and was 0.77 after 120 s, reported as "overshoot 0 %,
    steady state 1" (issue 19). Judged by python-control on a 600 s horizon."""
    import control

    from cosim.servo import continuous_pid

    g = tune(THIRD, 2 * math.pi * 10, 60, "pidf")
    assert g.met is False
    assert "with one gain crossover" in g.message
    L = continuous_pid(g) * THIRD
    _, pms, _, _, wcs, _ = control.stability_margins(L, returnall=True)
    assert len(wcs) == 1
    assert pms[0] >= 59.5
    closed = control.feedback(L, 1)
    assert np.all(closed.poles().real < 0)
    t = np.linspace(0.0, 600.0, 6001)
    y = control.step_response(closed, t).outputs.reshape(-1)
    info = control.step_info(closed, T=t)
    assert info["SettlingTime"] < 20.0
    assert abs(y[-1] - 1.0) < 1e-6
    assert y[np.argmax(y) :].min() > 0.95  # no sag after the peak
    # the design the fallback used to return, for contrast: three crossings, a slow sag
    old = PIDGains(kp=0.6675, ki=0.0136, kd=8.191, tf=0.01227, form="pidf")
    _, _, _, _, wcs_old, _ = control.stability_margins(continuous_pid(old) * THIRD, returnall=True)
    assert len(wcs_old) == 3


def test_the_design_table_flags_several_crossovers_and_measures_the_slow_tail() -> None:
    """The old fallback's loop: the table says it crosses 0 dB three times, and its settling
    time is measured on a horizon long enough to see the tail (python-control's step_info
    over 3000 s agrees), not "overshoot 0 %, settling -"."""
    import control

    from cosim.servo import continuous_pid, evaluate

    old = PIDGains(kp=0.6675, ki=0.0136, kd=8.191, tf=0.01227, form="pidf")
    d = evaluate(THIRD, old, dt=None)
    table = d.table()
    assert re.search(r"^gain crossovers\s+3 \(SEVERAL\)$", table, re.M), table
    closed = control.feedback(continuous_pid(old) * THIRD, 1)
    t = np.linspace(0.0, 3000.0, 30001)
    reference = control.step_info(closed, T=t)["SettlingTime"]
    assert d.continuous.step.horizon > reference
    assert d.continuous.step.settling_time == pytest.approx(reference, rel=0.01)
