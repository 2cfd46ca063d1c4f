"""The PID block against the spec's discrete transfer functions (python-control), the
closed forms of its first samples, and its parameter errors word for word.

The closed-loop tests (the servo_step loop against python-control, anti-windup, the
convergence orders) are in tests/integration/test_servo_diagrams.py.
"""

from __future__ import annotations

import itertools
import math

import control
import numpy as np
import pytest

from cosim.blocks import PID, Constant, Sine, Step
from cosim.config import loads_diagram
from cosim.core.diagram import Diagram
from cosim.core.master import simulate
from cosim.errors import ConfigError, DiagramError
from tests.blocks.conftest import Run

FORMS = ("forward", "backward", "trapezoidal")
DT = 1.0 / 1024  # binary-exact: rate-r runs sample the same instants exactly


def _F(form: str, h: float) -> control.TransferFunction:
    """Simulink's discrete integration forms F(z) (docs/servo.md)."""
    return {
        "forward": control.tf([h], [1.0, -1.0], h),
        "backward": control.tf([h, 0.0], [1.0, -1.0], h),
        "trapezoidal": control.tf([h / 2, h / 2], [1.0, -1.0], h),
    }[form]


def pid_tf(
    kp: float, ki: float, kd: float, tf: float, h: float, integrator: str, derivative: str,
    weights: tuple[float, float] = (1.0, 1.0),
) -> control.StateSpace:  # fmt: skip
    """``kp·b + ki·F_I(z) + c·kd·N/(1 + N·F_D(z))`` from the spec's formulas (``weights``
    = (b, c): the reference path; (1, 1) is the controller C(z)); ``tf = 0`` is the
    backward difference ``kd (z − 1)/(h z)``."""
    b, c = weights
    P = control.ss(control.tf([kp * b], [1.0], h))
    integral = control.ss(ki * _F(integrator, h))
    if kd == 0.0:
        return P + integral
    if tf == 0.0:
        D = control.tf([kd * c, -kd * c], [h, 0.0], h)
    else:
        n_f = 1.0 / tf
        D = kd * c * n_f / (1 + n_f * _F(derivative, h))
    return P + integral + control.ss(D)


def _open_loop(pid: PID, t_end: float = 0.5) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The PID driven by two sines (ref and meas): (time, r, y, u) ."""
    d = Diagram("pid").add(
        Sine("r", amplitude=1.0, frequency=3.0, phase=0.4),
        Sine("y", amplitude=0.7, frequency=5.0, offset=0.2),
        pid,
    )
    d.connect("r.y -> pid.ref").connect("y.y -> pid.meas")
    res = simulate(d, t_end, DT, engine="interpreted")
    return res.time, res["r.y"][:, 0], res["y.y"][:, 0], res["pid.u"][:, 0]


@pytest.mark.parametrize(("integrator", "derivative"), list(itertools.product(FORMS, FORMS)))
def test_pid_is_the_spec_transfer_function_from_rest(integrator: str, derivative: str) -> None:
    """u = C_r(z) r − C(z) y for every form, with setpoint weights b, c != 1:
    C(z) = kp + ki F_I + kd N/(1 + N F_D), C_r the same with kp·b and kd·c."""
    kp, ki, kd, tf, b, c = 3.0, 20.0, 0.2, 0.02, 0.6, 0.3
    pid = PID("pid", kp=kp, ki=ki, kd=kd, tf=tf, b=b, c=c, integrator=integrator,
              derivative=derivative)  # fmt: skip
    t, r, y, u = _open_loop(pid)
    Cr = pid_tf(kp, ki, kd, tf, DT, integrator, derivative, weights=(b, c))
    Cy = pid_tf(kp, ki, kd, tf, DT, integrator, derivative)
    expected = (
        control.forced_response(Cr, T=t, U=r).outputs
        - control.forced_response(Cy, T=t, U=y).outputs
    )
    assert np.max(np.abs(u)) > 1.0  # not vacuous
    np.testing.assert_allclose(u, expected, rtol=0, atol=1e-10 * np.max(np.abs(u)))


@pytest.mark.parametrize(("integrator", "derivative"), list(itertools.product(FORMS, FORMS)))
def test_pid_is_the_design_codes_discrete_pid(integrator: str, derivative: str) -> None:
    """The same spec implemented by the servo design code: cosim.servo.two_dof_pid's
    (C_r, C_y), u = C_r r − C_y y."""
    from cosim.servo import PIDGains, two_dof_pid

    kp, ki, kd, tf, b, c = 3.0, 20.0, 0.2, 0.02, 0.6, 0.3
    pid = PID("pid", kp=kp, ki=ki, kd=kd, tf=tf, b=b, c=c, integrator=integrator,
              derivative=derivative)  # fmt: skip
    t, r, y, u = _open_loop(pid)
    Cr, Cy = two_dof_pid(PIDGains(kp=kp, ki=ki, kd=kd, tf=tf), DT, b=b, c=c,
                         integrator=integrator, derivative=derivative)  # fmt: skip
    expected = (
        control.forced_response(Cr, T=t, U=r).outputs
        - control.forced_response(Cy, T=t, U=y).outputs
    )
    np.testing.assert_allclose(u, expected, rtol=0, atol=1e-9 * np.max(np.abs(u)))


def test_unfiltered_derivative_is_the_backward_difference() -> None:
    """tf = 0 with the backward form: D_k = kd (e_k − e_{k−1}) / h."""
    t, r, y, u = _open_loop(PID("pid", kp=2.0, ki=5.0, kd=0.1, integrator="backward"))
    C = pid_tf(2.0, 5.0, 0.1, 0.0, DT, "backward", "backward")
    expected = control.forced_response(C, T=t, U=r - y).outputs
    np.testing.assert_allclose(u, expected, rtol=0, atol=1e-10 * np.max(np.abs(u)))


def test_filter_coefficient_N_is_one_over_tf() -> None:
    a = _open_loop(PID("pid", kp=1.0, kd=0.5, tf=0.01))[3]
    b = _open_loop(PID("pid", kp=1.0, kd=0.5, N=100.0))[3]
    np.testing.assert_allclose(a, b, rtol=1e-13, atol=1e-13)


def test_setpoint_weights_remove_the_kick_at_the_step_tick(run: Run) -> None:
    """A reference step with y = 0: with b = 1, c = 1 the step tick's output is the
    closed form kp·r + kd·N·r/(1 + N·h) (backward filter); with b = 0, c = 0 it is 0,
    as on the tick before (no proportional or derivative kick), and the next tick is the
    integrator's first increment ki·h·r."""
    kp, ki, kd, tf, r0, h = 4.0, 30.0, 0.05, 0.01, 0.5, DT
    n_f = 1.0 / tf
    out = {}
    for b in (0.0, 1.0):
        res = run(
            [Step("r", time=64 * h, after=r0), Constant("y", value=0.0),
             PID("pid", kp=kp, ki=ki, kd=kd, tf=tf, b=b, c=b)],
            ("r.y -> pid.ref", "y.y -> pid.meas"), 128 * h, h,
        )  # fmt: skip
        out[b] = res["pid.u"][:, 0]
    k = 64
    assert out[1.0][k] == pytest.approx(kp * r0 + kd * n_f * r0 / (1 + n_f * h), rel=1e-14)
    assert out[0.0][k - 1] == 0.0
    assert out[0.0][k] == 0.0  # continuous across the step tick
    assert out[0.0][k + 1] == pytest.approx(ki * h * r0, rel=1e-14)


def test_feedforward_adds_to_v_and_is_absent_by_default(run: Run) -> None:
    res = run(
        [Constant("r", value=[1.0, 2.0]), Constant("y", value=[0.5, 0.0]),
         Constant("f", value=[10.0, -3.0]), PID("pid", kp=[2.0, 3.0], feedforward=True)],
        ("r.y -> pid.ref", "y.y -> pid.meas", "f.y -> pid.ff"), 0.01, 0.001,
    )  # fmt: skip
    np.testing.assert_array_equal(res["pid.u"][0], [2.0 * 0.5 + 10.0, 3.0 * 2.0 - 3.0])
    plain = PID("pid")
    assert list(plain.in_ports) == ["ref", "meas"]
    d = Diagram().add(Constant("f", value=1.0), plain)
    with pytest.raises(DiagramError, match="block 'pid' has no port 'ff'"):
        d.connect("f.y -> pid.ff")


def test_rate_holds_the_output_and_equals_a_pid_with_h_rate_dt(run: Run) -> None:
    """rate = 4 at dt: due every 4th tick, held in between, and at its ticks the values
    of a rate-1 PID at 4·dt (same gains, same input samples) — bit for bit."""

    def make(rate: int) -> PID:
        return PID("pid", kp=2.0, ki=15.0, kd=0.05, tf=0.02, integrator="trapezoidal",
                   derivative="trapezoidal", u_max=1.5, rate=rate)  # fmt: skip

    sources = [Sine("r", amplitude=1.0, frequency=2.0), Constant("y", value=0.1)]
    wiring = ("r.y -> pid.ref", "y.y -> pid.meas")
    slow = run([*sources, make(4)], wiring, 0.5, DT)["pid.u"][:, 0]
    sources = [Sine("r", amplitude=1.0, frequency=2.0), Constant("y", value=0.1)]
    coarse = run([*sources, make(1)], wiring, 0.5, 4 * DT)["pid.u"][:, 0]
    np.testing.assert_array_equal(slow[::4], coarse)
    np.testing.assert_array_equal(slow, np.repeat(coarse, 4)[: slow.size])
    assert np.ptp(coarse) > 0.5  # it varies ...
    assert np.max(coarse) == 1.5  # ... and saturates


@pytest.mark.parametrize(("integrator", "derivative"), list(itertools.product(FORMS, FORMS)))
def test_bumpless_start_holds_a_load_at_rest(integrator: str, derivative: str) -> None:
    """u0 = the load torque and a non-zero first error: the first output is u0 exactly,
    and a servo on a bench under that load does not move on the first step. A second run
    of the same diagram (reset + initialize) starts from the same state: bit-identical."""
    from cosim.blocks import ServoPlant

    text = f"""
connections = ["ref.y -> pid.ref", "meas.y -> pid.meas", "pid.u -> servo.u",
               "load.y -> servo.tau_load"]
[simulation]
t_end = 0.05
dt = 0.001
[blocks.ref]
type = "Constant"
value = 0.02
[blocks.meas]
type = "Constant"
value = 0.0
[blocks.pid]
type = "PID"
kp = 800.0
ki = 3000.0
kd = 20.0
tf = 0.002
integrator = "{integrator}"
derivative = "{derivative}"
u0 = 50.0
[blocks.servo]
type = "ServoPlant"
mode = "bench"
[blocks.load]
type = "Constant"
value = 50.0
"""
    d = loads_diagram(text)
    assert isinstance(d.blocks["servo"], ServoPlant)
    first = simulate(d, engine="interpreted")
    again = simulate(d, engine="interpreted")
    u = first["pid.u"][:, 0]
    assert u[0] == 50.0
    assert first["servo.theta"][1, 0] == 0.0
    assert first["servo.omega"][1, 0] == 0.0
    assert u[1] != u[0]  # the integrator takes over from there (the error is constant)
    np.testing.assert_array_equal(first.data, again.data)
    # without u0 the first output is kp e + the derivative kick, and the servo moves
    d = loads_diagram(text.replace("u0 = 50.0", ""))
    cold = simulate(d, engine="interpreted")
    n_f = 500.0
    kick = {"forward": n_f, "backward": n_f / (1 + n_f * 0.001),
            "trapezoidal": n_f / (1 + n_f * 0.0005)}[derivative] * 20.0 * 0.02  # fmt: skip
    i0 = {"forward": 0.0, "backward": 3000.0 * 0.001 * 0.02,
          "trapezoidal": 3000.0 * 0.0005 * 0.02}[integrator]  # fmt: skip
    assert cold["pid.u"][0, 0] == pytest.approx(800.0 * 0.02 + kick + i0, rel=1e-14)


# ------------------------------------------------------------------ bad parameters


@pytest.mark.parametrize(
    ("params", "message"),
    [
        ({"kp": -1.0}, "pid.kp: must be >= 0, got -1.0"),
        ({"ki": [1.0, -2.0]}, "pid.ki: must be >= 0, got -2.0"),
        ({"kd": math.nan}, "pid.kd: must be finite (no nan or inf)"),
        ({"tf": -0.1}, "pid.tf: must be >= 0, got -0.1"),
        ({"tf": 0.01, "N": 100.0}, "pid.N: give tf or N, not both (N = 1/tf)"),
        ({"N": 0.0}, "pid.N: must be > 0, got 0.0"),
        ({"kb": -1.0}, "pid.kb: must be >= 0, got -1.0"),
        ({"kb": 2.0}, "pid.kb: applies to anti_windup = 'back-calculation' only"),
        ({"integrator": "euler"},
         "pid.integrator: must be one of 'forward', 'backward', 'trapezoidal', got 'euler'"),
        ({"derivative": "central"},
         "pid.derivative: must be one of 'forward', 'backward', 'trapezoidal', got 'central'"),
        ({"anti_windup": "reset"},
         "pid.anti_windup: must be one of 'none', 'clamping', 'back-calculation', got 'reset'"),
        ({"feedforward": 1}, "pid.feedforward: must be true or false, got 1"),
        ({"kp": [1.0, 2.0], "ki": [1.0, 2.0, 3.0]},
         "pid: vector parameters differ in length (kp has 2, ki has 3)"),
    ],
)  # fmt: skip
def test_bad_parameters_name_the_key(params: dict[str, object], message: str) -> None:
    with pytest.raises(ConfigError) as info:
        PID("pid", **params)  # type: ignore[arg-type]
    assert str(info.value) == message


_FILE = """
connections = ["r.y -> pid.ref", "y.y -> pid.meas"]
[simulation]
t_end = 0.01
dt = 0.001
[blocks.r]
type = "Constant"
value = [1.0, 2.0]
[blocks.y]
type = "Constant"
value = 0.0
[blocks.pid]
type = "PID"
"""


def _load_and_run(text: str) -> None:
    simulate(loads_diagram(text, file="pid.toml"), engine="interpreted")


@pytest.mark.parametrize(
    ("params", "message"),
    [
        ("kd = 0.1\nderivative = 'forward'",
         "pid.toml: blocks.pid.tf: no derivative filter (tf = 0 on channel 0) needs "
         "derivative = 'backward', got 'forward'"),
        ("kd = [0.0, 0.1]\nN = [10.0, inf]\nderivative = 'trapezoidal'",
         "pid.toml: blocks.pid.N: no derivative filter (tf = 0 on channel 1) needs derivative "
         "= 'backward', got 'trapezoidal'"),
        ("kd = 0.1\ntf = 0.0002\nderivative = 'forward'",
         "pid.toml: blocks.pid.tf: the forward-Euler derivative filter is unstable at "
         "h = 0.001 s: N·h = 5 > 2 on channel 0 (give tf >= h/2 = 0.0005 s, or derivative "
         "= 'backward')"),
        ("u_min = 1.0\nu_max = [2.0, 0.5]",
         "pid.toml: blocks.pid.u_min: must be <= u_max on channel 1: u_min = 1.0 > u_max = 0.5"),
        ("u_max = 10.0\nu0 = 20.0",
         "pid.toml: blocks.pid.u0: must be within [u_min, u_max] on channel 0, got 20.0"),
        ("kp = 0.0\nki = 1.0\nanti_windup = 'back-calculation'",
         "pid.toml: blocks.pid.kb: must be given when kp = kd = 0 on channel 0 (Tt = Ti = 0)"),
        ("kp = -2.0", "pid.toml: blocks.pid.kp: must be >= 0, got -2.0"),
    ],
)  # fmt: skip
def test_bad_parameters_in_a_file_name_file_block_and_key(params: str, message: str) -> None:
    """Errors found when the widths and the step are known (setup, check_run) name the
    file too, as the constructor's do."""
    with pytest.raises(ConfigError) as info:
        _load_and_run(_FILE + params)
    assert str(info.value) == message


def test_default_anti_windup_and_back_calculation_gain() -> None:
    """clamping when a limit is finite, none otherwise; kb = 1/sqrt(Ti·Td) = sqrt(ki/kd),
    or 1/Ti = ki/kp without a derivative (Åström)."""

    def built(**kw: object) -> PID:
        pid = PID("pid", **kw)  # type: ignore[arg-type]
        d = Diagram().add(Constant("r", value=[1.0, 1.0]), Constant("y", value=0.0), pid)
        d.connect("r.y -> pid.ref").connect("y.y -> pid.meas").build()
        return pid

    assert built().anti_windup == "none"
    assert built(u_max=5.0).anti_windup == "clamping"
    pid = built(kp=[2.0, 4.0], ki=[8.0, 2.0], kd=[0.5, 0.0], anti_windup="back-calculation")
    np.testing.assert_allclose(pid.values["kb"], [math.sqrt(8.0 / 0.5), 2.0 / 4.0], rtol=1e-15)
