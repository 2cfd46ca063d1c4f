"""The discrete PID of docs/servo.md: its transfer function against a hand run of the spec's
state recursions and against python-control's discretisation of C(s)."""

from __future__ import annotations

import math
import warnings

import control
import numpy as np
import pytest

from cosim.errors import InputError
from cosim.servo import PIDGains, continuous_pid, discrete_pid, two_dof_pid

GAINS = PIDGains(kp=80.0, ki=300.0, kd=4.0, tf=0.004)
H = 0.001
METHODS = ("forward", "backward", "trapezoidal")


def _spec_pid(
    gains: PIDGains,
    h: float,
    r: np.ndarray,
    y: np.ndarray,
    integrator: str,
    derivative: str,
    b: float = 1.0,
    c: float = 1.0,
) -> np.ndarray:
    """docs/servo.md's recursions, literally, from rest (every past value 0)."""
    kp, ki, kd, tf = gains.kp, gains.ki, gains.kd, gains.tf
    nf = 1.0 / tf if tf > 0 else math.inf
    xi = 0.0  # forward: xi_k; backward / trapezoidal: xi_{k-1}
    f = 0.0  # forward: f_k; backward / trapezoidal: f_{k-1}
    ei_prev = ed_prev = d_prev = 0.0
    u = np.empty(r.size)
    for k in range(r.size):
        ep, ei, ed = b * r[k] - y[k], r[k] - y[k], c * r[k] - y[k]
        if integrator == "forward":
            i_k = xi
            xi = xi + ki * h * ei
        elif integrator == "backward":
            xi = xi + ki * h * ei
            i_k = xi
        else:
            xi = xi + ki * (h / 2) * (ei + ei_prev)
            i_k = xi
        if tf == 0.0:
            d_k = kd * (ed - ed_prev) / h
        elif derivative == "forward":
            d_k = nf * (kd * ed - f)
            f = f + h * d_k
        elif derivative == "backward":
            d_k = nf * (kd * ed - f) / (1 + nf * h)
            f = f + h * d_k
        else:
            d_k = nf * (kd * ed - f - (h / 2) * d_prev) / (1 + nf * h / 2)
            f = f + (h / 2) * (d_k + d_prev)
        u[k] = kp * ep + i_k + d_k
        ei_prev, ed_prev, d_prev = ei, ed, d_k
    return u


def _respond(sys_: control.TransferFunction, u: np.ndarray) -> np.ndarray:
    t = np.arange(u.shape[-1]) * sys_.dt
    return np.asarray(control.forced_response(sys_, t, u).outputs).reshape(-1)


@pytest.mark.parametrize("integrator", METHODS)
@pytest.mark.parametrize("derivative", METHODS)
def test_transfer_function_equals_the_spec_recursions(integrator, derivative) -> None:
    rng = np.random.default_rng(7)
    e = rng.normal(size=400)
    C = discrete_pid(GAINS, H, integrator=integrator, derivative=derivative)
    assert C.dt == H
    expected = _spec_pid(GAINS, H, e, np.zeros_like(e), integrator, derivative)
    np.testing.assert_allclose(_respond(C, e), expected, rtol=1e-9, atol=1e-9)


def test_no_filter_backward_difference_and_terms_left_out() -> None:
    rng = np.random.default_rng(8)
    e = rng.normal(size=300)
    g = PIDGains(kp=5.0, ki=2.0, kd=0.3, tf=0.0)
    C = discrete_pid(g, H, derivative="backward")
    np.testing.assert_allclose(
        _respond(C, e), _spec_pid(g, H, e, 0 * e, "forward", "backward"), rtol=1e-9, atol=1e-9
    )
    # ki = 0: no integrator pole at z = 1 (a cancelled pole would read as marginal)
    pd = discrete_pid(PIDGains(kp=5.0, kd=0.3, tf=0.01), H)
    assert not np.any(np.isclose(pd.poles(), 1.0))
    assert discrete_pid(PIDGains(kp=5.0), H).poles().size == 0


@pytest.mark.parametrize(
    ("method", "control_method"),
    [("forward", "forward_diff"), ("backward", "backward_diff"), ("trapezoidal", "tustin")],
)
def test_uniform_methods_equal_controls_discretisation_of_c_of_s(method, control_method) -> None:
    """Each discrete form is 1/s -> F(z) in C(s): control.sample_system with the same rule."""
    C = continuous_pid(GAINS)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ref = control.sample_system(C, H, control_method)
    mine = discrete_pid(GAINS, H, integrator=method, derivative=method)
    z = np.exp(1j * np.linspace(0.01, math.pi - 0.01, 50))
    np.testing.assert_allclose(
        np.asarray(mine(z)).reshape(-1), np.asarray(ref(z)).reshape(-1), rtol=1e-9
    )


def test_setpoint_weights_give_the_two_degree_of_freedom_pid() -> None:
    rng = np.random.default_rng(9)
    r, y = rng.normal(size=(2, 300))
    for integrator, derivative in (("forward", "backward"), ("trapezoidal", "trapezoidal")):
        Cr, Cy = two_dof_pid(GAINS, H, b=0.6, c=0.0, integrator=integrator, derivative=derivative)
        u = _respond(Cr, r) - _respond(Cy, y)
        expected = _spec_pid(GAINS, H, r, y, integrator, derivative, b=0.6, c=0.0)
        np.testing.assert_allclose(u, expected, rtol=1e-9, atol=1e-9)
    # continuous: C_r(jw) = b kp + ki/(jw) + c D(jw), C_y = C
    Cr, Cy = two_dof_pid(GAINS, b=0.6, c=0.0)
    s = 1j * 3.0
    D = GAINS.kd * s / (GAINS.tf * s + 1)
    assert complex(np.asarray(Cr(s)).reshape(-1)[0]) == pytest.approx(0.6 * 80 + 300 / s, rel=1e-12)
    assert complex(np.asarray(Cy(s)).reshape(-1)[0]) == pytest.approx(80 + 300 / s + D, rel=1e-12)


def test_continuous_pid_is_the_parallel_form() -> None:
    w = np.logspace(-1, 4, 30)
    s = 1j * w
    C = continuous_pid(GAINS)
    np.testing.assert_allclose(
        np.asarray(C(s)).reshape(-1), 80 + 300 / s + 4 * s / (0.004 * s + 1), rtol=1e-12
    )
    assert GAINS.Ti == pytest.approx(80 / 300)
    assert GAINS.Td == pytest.approx(0.05)
    assert pytest.approx(0.05 / 0.004) == GAINS.N


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (
            lambda: discrete_pid(PIDGains(kp=1, kd=1, tf=0.0004), 0.001, derivative="forward"),
            "derivative: the forward-Euler filter is unstable for h/tf > 2, got h/tf = 2.5 "
            "(h = 0.001 s, tf = 0.0004 s); use 'backward'",
        ),
        (
            lambda: discrete_pid(PIDGains(kp=1, kd=1), 0.001, derivative="trapezoidal"),
            "derivative: tf = 0 (no filter) is allowed with the backward derivative only, got "
            "'trapezoidal'",
        ),
        (
            lambda: discrete_pid(GAINS, 0.001, integrator="backwards"),
            "integrator: expected 'forward', 'backward' or 'trapezoidal', got 'backwards' (did "
            "you mean 'backward'?)",
        ),
        (lambda: discrete_pid(GAINS, 0.0), "h: must be finite and > 0, got 0.0"),
        (
            lambda: continuous_pid(PIDGains(kp=1, kd=1)),
            "gains.tf: kd != 0 with tf = 0 gives an improper C(s); continuous analysis needs a "
            "derivative filter (tf > 0)",
        ),
        (lambda: PIDGains(kp=math.inf), "PIDGains.kp: must be finite, got inf"),
        (lambda: PIDGains(kp=1, tf=-1), "PIDGains.tf: must be >= 0, got -1.0"),
        (
            lambda: PIDGains(kp=1, form="pidd"),
            "PIDGains.form: expected one of 'p', 'pi', 'pd', 'pid', 'pidf', got 'pidd' (did you "
            "mean 'pid'?)",
        ),
    ],
)
def test_errors_are_one_line(call, message) -> None:
    with pytest.raises(InputError) as info:
        call()
    assert str(info.value) == message


def test_forward_filter_at_the_stability_limit_is_accepted() -> None:
    C = discrete_pid(PIDGains(kp=1, kd=1, tf=0.0005), 0.001, derivative="forward")
    assert np.max(np.abs(C.poles())) == pytest.approx(1.0)  # N_f h = 2: the pole at z = -1
