"""The joint servo plant block: motor, gearbox and drive, in three modes.

The equations are those of the project's servo specification (docs/servo.md), shared by
the C FMU (``fmus/servo``), the design code (:mod:`cosim.servo`) and the tests; the class
docstring repeats them. Everything is link side (at the gearbox output).

Coupling a flexible joint to the arm
------------------------------------
In ``mode = "flexible"`` the servo and the arm exchange ``q, q̇`` and ``τ`` once per
communication step, each integrating its own side with the other's values held (or
extrapolated). For the joint's gear mode — motor inertia ``J = N²·Jm`` against the link
inertia ``M = M_jj`` through the spring ``k``, ``ω = sqrt(k·(1/J + 1/M))`` — this
staggered exchange is not energy-neutral. With held inputs each side sees the other
half a step late, which acts as a *negative* damping ratio of the mode::

    ζ_cpl = φ·(ω·h)/4,       φ = μ(2 + μ)/(1 + μ)² = 1 − (M/(J + M))²,   μ = J/M

(the mode's amplitude grows by ``1 + φ(ω·h)²/4`` per step when nothing damps it); with
linear extrapolation of the inputs from their last two values the leading term is
``ζ_cpl = φ·(ω·h)³/6`` (growth ``1 + φ(ω·h)⁴/6``). The coupled step is stable when the
gear's own damping ratio ``ζ = (c + B/(1 + μ)²) / (2·sqrt(k·J·M/(J + M)))`` exceeds
it: ``ω·h < 4ζ/φ`` (hold), ``ω·h < (6ζ/φ)^(1/3)`` (linear). An undamped gear
(``c = B = 0``) is unstable at every step: held-input coupling has no stable ``ω·h``,
only a slow growth when ``ω·h`` is small. The formulas are the leading terms of the
eigenvalues of the exact one-step map of the two-mass system (both sides integrated
exactly, the spring between them); tests/blocks/test_servo_block.py co-simulates a servo
against a mass and finds the same growth and the same limit. :meth:`ServoPlant.check_run`
reports every joint whose coupled step is unstable, with ``ω``, ``ω·dt`` and the
damping that would make it stable (the arm's friction and the controller, which the
servo cannot see, damp the mode too).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, ClassVar, NamedTuple

import numpy as np
from numba import njit

from cosim.blocks import _params as prm
from cosim.core.block import Array, KernelBlock, Params, Ports
from cosim.errors import ConfigError
from cosim.servo.plant import USES

MODES = ("rigid", "flexible", "bench")
#: the spec's default number of RK4 sub-steps
SUBSTEPS = 10

#: the spec's defaults (docs/servo.md, "Parameters")
DEFAULTS: dict[str, float] = {
    "gear_ratio": 101.0,
    "rotor_inertia": 1e-4,
    "motor_viscous": 0.0,
    "torque_constant": 0.11,
    "current_limit": math.inf,
    "coulomb": 0.0,
    "coulomb_velocity": 0.01,
    "gear_stiffness": 3e4,
    "gear_damping": 0.0,
    "torque_bandwidth": 1000.0,
    "torque_damping": 0.7,
}


#: what an arm file's [motors] table fills in (spec parameter -> motors field); viscous is
#: joint side in the arm file and motor side here, so motor_viscous = viscous / N²
FROM_MODEL: dict[str, str] = {
    "gear_ratio": "gear_ratio",
    "rotor_inertia": "rotor_inertia",
    "motor_viscous": "viscous",
    "coulomb": "coulomb",
    "coulomb_velocity": "coulomb_velocity",
}


class ServoPlantParams(NamedTuple):
    """What the servo kernels read (one value per joint unless noted)."""

    NKt: Array  # N·Kt: the output torque per ampere
    i_max: Array  # inf: no saturation
    J: Array  # N²·Jm
    B: Array  # N²·Bm
    tc: Array  # Coulomb friction τc
    w: Array  # its smoothing velocity
    k: Array  # gear stiffness
    c: Array  # gear damping
    wc: Array  # 2π·f_c
    zeta: Array  # torque-loop damping
    substeps: int
    mode: int  # index in MODES
    zeros: Array  # stands for the inputs a mode does not have


@njit(cache=True)
def _clamp_current(u: float, NKt: float, i_max: float) -> float:
    """``i = clamp(u/(N·Kt), −i_max, i_max)``."""
    cur = u / NKt
    if cur > i_max:
        return i_max
    if cur < -i_max:
        return -i_max
    return cur


@njit(cache=True, inline="always")
def _current(P: Params, u: float, i: int) -> float:
    return _clamp_current(u, P.NKt[i], P.i_max[i])


@njit(cache=True)
def _accel(mode: int, a: float, b: float, tau_m: float, load: float, q: float, qd: float,
           J: float, B: float, tc: float, w: float, k: float, c: float, wc: float,
           zeta: float) -> float:  # fmt: skip
    """The second derivative of the state ``(a, ȧ = b)``: rigid τ̈, else θ̈ against the
    gear torque ``k(θ − q) + c(θ̇ − q̇)`` (flexible) or the load (bench). The operations
    and their order are those of the C FMU (fmus/servo/servo.c), so the two agree bit for
    bit under the same inputs."""
    if mode == 0:
        return wc * wc * (tau_m - a) - 2.0 * zeta * wc * b
    tau_out = k * (a - q) + c * (b - qd) if mode == 1 else load
    rest = tau_m - tau_out - B * b
    if tc != 0.0:  # (without Coulomb friction the C FMU subtracts a zero)
        rest -= tc * math.tanh(b / w)
    return rest / J


@njit(cache=True, inline="always")
def _rk4(P: Params, h: float, x: Array, uc: Array, duc: Array, q: Array, dq: Array,
         qd: Array, dqd: Array, load: Array, dload: Array) -> None:  # fmt: skip
    """Classical RK4 in ``substeps`` steps of ``h/substeps`` over ``[t, t + h]``, joint by
    joint (they are independent), every input ``v`` at stage time ``s`` as ``v + dv·s``
    (the slopes are zero under hold; the inputs a mode does not have are zero arrays),
    the saturation applied to the command at every stage."""
    n = P.J.shape[0]
    m = P.substeps
    mode = P.mode
    hs = h / m
    for i in range(n):
        NKt, i_max, J, B = P.NKt[i], P.i_max[i], P.J[i], P.B[i]
        tc, w, k, c, wc, zeta = P.tc[i], P.w[i], P.k[i], P.c[i], P.wc[i], P.zeta[i]
        u0, du0, q0, dq0, qd0, dqd0 = uc[i], duc[i], q[i], dq[i], qd[i], dqd[i]
        l0, dl0 = load[i], dload[i]
        a = x[i]  # rigid: τ; flexible, bench: θ
        b = x[n + i]  # rigid: τ̇; flexible, bench: ω
        for j in range(m):
            a1 = b
            b1 = _stage(mode, a, b, j * hs, u0, du0, q0, dq0, qd0, dqd0, l0, dl0, NKt, i_max,
                        J, B, tc, w, k, c, wc, zeta)  # fmt: skip
            mid = (j + 0.5) * hs
            a2 = b + 0.5 * hs * b1
            b2 = _stage(mode, a + 0.5 * hs * a1, a2, mid, u0, du0, q0, dq0, qd0, dqd0, l0,
                        dl0, NKt, i_max, J, B, tc, w, k, c, wc, zeta)  # fmt: skip
            a3 = b + 0.5 * hs * b2
            b3 = _stage(mode, a + 0.5 * hs * a2, a3, mid, u0, du0, q0, dq0, qd0, dqd0, l0,
                        dl0, NKt, i_max, J, B, tc, w, k, c, wc, zeta)  # fmt: skip
            a4 = b + hs * b3
            b4 = _stage(mode, a + hs * a3, a4, (j + 1) * hs, u0, du0, q0, dq0, qd0, dqd0, l0,
                        dl0, NKt, i_max, J, B, tc, w, k, c, wc, zeta)  # fmt: skip
            a += hs / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
            b += hs / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
        x[i] = a
        x[n + i] = b


@njit(cache=True)
def _stage(mode: int, a: float, b: float, s: float, u: float, du: float, q: float, dq: float,
           qd: float, dqd: float, load: float, dload: float, NKt: float, i_max: float,
           J: float, B: float, tc: float, w: float, k: float, c: float, wc: float,
           zeta: float) -> float:  # fmt: skip
    """``_accel`` with every input at stage time ``s``, the command saturated there."""
    tau_m = NKt * _clamp_current(u + du * s, NKt, i_max)
    return _accel(mode, a, b, tau_m, load + dload * s, q + dq * s, qd + dqd * s, J, B, tc, w,
                  k, c, wc, zeta)  # fmt: skip


# ---------------------------------------------------------------- kernels, one set per mode


@njit(cache=True, inline="always")
def _current_out(P: Params, u: Array, current: Array) -> None:
    for i in range(current.shape[0]):
        current[i] = _current(P, u[i], i)


@njit(cache=True)
def _rigid_state_out(t: float, P: Params, x: Array, u: Ports, y: Ports, dy: Ports) -> None:
    for i in range(y.tau.shape[0]):
        y.tau[i] = x[i]


@njit(cache=True)
def _rigid_out(t: float, P: Params, x: Array, u: Ports, y: Ports, dy: Ports) -> None:
    _current_out(P, u.u, y.current)


@njit(cache=True)
def _rigid_advance(t: float, h: float, P: Params, x: Array, u: Ports, du: Ports) -> None:
    z = P.zeros
    _rk4(P, h, x, u.u, du.u, z, z, z, z, z, z)


@njit(cache=True)
def _motor_state_out(t: float, P: Params, x: Array, u: Ports, y: Ports, dy: Ports) -> None:
    n = y.theta.shape[0]
    for i in range(n):
        y.theta[i] = x[i]
        y.omega[i] = x[n + i]


@njit(cache=True)
def _flexible_out(t: float, P: Params, x: Array, u: Ports, y: Ports, dy: Ports) -> None:
    n = y.tau.shape[0]
    for i in range(n):
        y.tau[i] = P.k[i] * (x[i] - u.q[i]) + P.c[i] * (x[n + i] - u.qd[i])
    _current_out(P, u.u, y.current)


@njit(cache=True)
def _flexible_advance(t: float, h: float, P: Params, x: Array, u: Ports, du: Ports) -> None:
    z = P.zeros
    _rk4(P, h, x, u.u, du.u, u.q, du.q, u.qd, du.qd, z, z)


@njit(cache=True)
def _bench_out(t: float, P: Params, x: Array, u: Ports, y: Ports, dy: Ports) -> None:
    for i in range(y.tau.shape[0]):
        cur = _current(P, u.u[i], i)
        y.current[i] = cur
        y.tau[i] = P.NKt[i] * cur


@njit(cache=True)
def _bench_advance(t: float, h: float, P: Params, x: Array, u: Ports, du: Ports) -> None:
    z = P.zeros
    _rk4(P, h, x, u.u, du.u, z, z, z, z, u.tau_load, du.tau_load)


_KERNELS = {
    "rigid": (_rigid_out, _rigid_state_out, _rigid_advance),
    "flexible": (_flexible_out, _motor_state_out, _flexible_advance),
    "bench": (_bench_out, _motor_state_out, _bench_advance),
}


class ServoPlant(KernelBlock):
    """A joint servo per channel: motor, harmonic drive and drive (docs/servo.md).

    ========  =========  =====  ======
    port      direction  width  unit
    ========  =========  =====  ======
    u         in         n      N m
    q         in         n      rad
    qd        in         n      rad/s
    tau_load  in         n      N m
    tau       out        n      N m
    theta     out        n      rad
    omega     out        n      rad/s
    current   out        n      A
    ========  =========  =====  ======

    Ports per ``mode`` (u: the torque command at the joint; "state": computed from the
    state alone, before the block's inputs are known; "feedthrough from": of the same
    tick):

    * ``"rigid"`` (default; the drive's torque loop): in ``u``; out ``tau`` (state),
      ``current`` (feedthrough from u);
    * ``"flexible"`` (the co-simulation case): in ``u``, ``q``, ``qd`` (the link, from the
      arm); out ``tau`` (feedthrough from q and qd only), ``theta``, ``omega`` (state),
      ``current`` (feedthrough from u);
    * ``"bench"`` (a servo on a test bench): in ``u``, ``tau_load``; out ``theta``,
      ``omega`` (state), ``tau``, ``current`` (feedthrough from u).

    A loop ``arm.q -> servo.q -> servo.tau -> arm.tau`` is no algebraic loop (the arm's
    ``q`` is a state output, the servo's ``tau`` needs no ``u``).

    Equation (link side; ``J = N²·Jm``, ``B = N²·Bm``, ``ω_c = 2π·f_c``)::

        i   = clamp(u / (N·Kt), −i_max, i_max),   τ_m = N·Kt·i,   current = i
        rigid:     τ̈ = ω_c²·(τ_m − τ) − 2ζ·ω_c·τ̇                  tau = τ
        flexible:  J·θ̈ + B·θ̇ + τc·tanh(θ̇/w) = τ_m − τ_g,
                   τ_g = k·(θ − q) + c·(θ̇ − q̇)                     tau = τ_g
        bench:     J·θ̈ + B·θ̇ + τc·tanh(θ̇/w) = τ_m − τ_load         tau = τ_m

    (``θ`` is the motor angle referred to the link side, ``θ_m/N``.) Over each step
    ``[t_k, t_k + h]`` the state takes ``substeps`` classical RK4 steps of
    ``h/substeps`` with the inputs held, or, when the block extrapolates, evaluated at
    each stage time ``s`` as ``u_k + s·du`` (the same for q, qd, tau_load), the
    saturation applied to the command at every stage. Outputs at ``t_k`` come from the
    state and the inputs at ``t_k``.

    Parameters
    ----------
    mode
        ``"rigid"``, ``"flexible"`` or ``"bench"``.
    model
        An arm file (relative to the diagram file): its ``[motors]`` table fills what
        the diagram does not give — ``gear_ratio`` ← ``gear_ratio``, ``rotor_inertia``
        ← ``rotor_inertia`` (Jm), ``coulomb`` ← ``coulomb`` (τc, at the output),
        ``coulomb_velocity`` ← ``coulomb_velocity`` (w), ``motor_viscous`` ←
        ``viscous / N²`` (the file's viscous friction is joint side, ``B = N²·Bm``),
        and the width is its number of joints. In rigid mode only ``gear_ratio`` is read:
        the arm carries the reflected rotor inertia ``N²·Jm`` and the friction (its file's
        ``[motors]``), so the servo must not add them again — giving ``rotor_inertia``,
        ``motor_viscous``, ``coulomb`` or ``coulomb_velocity`` in rigid mode is an error.
        In flexible and bench mode the servo carries them: pair a flexible servo with an
        arm without motors (``ur5e.toml``). The flexible coupling check takes the link
        inertia ``M_jj`` from the model's mass matrix (without motors) at ``q0``.
    gear_ratio, rotor_inertia, motor_viscous, torque_constant, current_limit, coulomb, \
coulomb_velocity, gear_stiffness, gear_damping, torque_bandwidth, torque_damping
        N, Jm [kg m²], Bm [N m s/rad], Kt [N m/A], i_max [A] (inf: none), τc [N m],
        w [rad/s], k [N m/rad], c [N m s/rad], f_c [Hz], ζ: a scalar or one per joint
        (defaults: docs/servo.md). A parameter the mode does not use is an error.
    substeps
        RK4 sub-steps per communication step. Default: the spec's 10, or, where 10 would
        be unstable at the run's step (a 1 kHz torque loop at dt = 0.1 s), the fewest
        that are stable for the linearised servo.
    q0, tau0
        Flexible: the link's starting angle [rad] and the gear's preload [N m]; the motor
        starts at rest at ``θ = q0 + tau0/k``. Rigid: ``tau0`` is the starting torque.
    theta0
        Bench: the starting angle [rad].
    link_inertia
        Flexible: ``M_jj`` [kg m²] for the coupling check (instead of the model's).
    extrapolation
        ``"hold"`` | ``"linear"``: overrides the run's input extrapolation.
    rate
        The servo steps every ``rate`` base ticks.

    :meth:`check_run` warns when RK4's sub-step is unstable for the linearised servo, and
    in flexible mode when the co-simulated coupling of a joint's gear mode with its link
    is unstable at the run's step (the module docstring derives the limit).
    """

    output_kernel = _rigid_out
    state_output_kernel = _rigid_state_out
    advance_kernel = _rigid_advance
    uses_input_derivatives = True
    PATH_PARAMETERS: ClassVar[tuple[str, ...]] = ("model",)

    def __init__(
        self,
        name: str,
        *,
        mode: str = "rigid",
        model: str | None = None,
        gear_ratio: Any = None,
        rotor_inertia: Any = None,
        motor_viscous: Any = None,
        torque_constant: Any = None,
        current_limit: Any = None,
        coulomb: Any = None,
        coulomb_velocity: Any = None,
        gear_stiffness: Any = None,
        gear_damping: Any = None,
        torque_bandwidth: Any = None,
        torque_damping: Any = None,
        substeps: int | None = None,
        q0: Any = None,
        tau0: Any = None,
        theta0: Any = None,
        link_inertia: Any = None,
        extrapolation: str | None = None,
        rate: int = 1,
    ):
        super().__init__(name, rate=rate)
        self.mode = prm.choice(name, "mode", mode, MODES)
        given = {
            "gear_ratio": gear_ratio, "rotor_inertia": rotor_inertia,
            "motor_viscous": motor_viscous, "torque_constant": torque_constant,
            "current_limit": current_limit, "coulomb": coulomb,
            "coulomb_velocity": coulomb_velocity, "gear_stiffness": gear_stiffness,
            "gear_damping": gear_damping, "torque_bandwidth": torque_bandwidth,
            "torque_damping": torque_damping, "q0": q0, "tau0": tau0, "theta0": theta0,
            "link_inertia": link_inertia,
        }  # fmt: skip
        given = {k: v for k, v in given.items() if v is not None}
        self.declare_parameter("mode", mode)
        if model is not None:
            self.declare_parameter("model", model)
        for key, value in given.items():
            self.declare_parameter(key, value)
        if substeps is not None:
            self.declare_parameter("substeps", substeps)
        for key in given:
            if key not in USES[self.mode]:
                raise ConfigError(_unused(key, self.mode), key=f"{name}.{key}")
        self.substeps = None if substeps is None else prm.integer(name, "substeps", substeps)
        if extrapolation is not None:
            from cosim.core.block import EXTRAPOLATIONS

            extrapolation = prm.choice(name, "extrapolation", extrapolation, EXTRAPOLATIONS)
            self.declare_parameter("extrapolation", extrapolation)
            self.extrapolation = extrapolation
            if extrapolation == "hold":
                self.uses_input_derivatives = False  # type: ignore[misc]  # this instance
        raw = {key: prm.vector(name, key, value, allow_inf=key == "current_limit")
               for key, value in given.items()}  # fmt: skip
        self.arm: Any = None
        origin: dict[str, str] = {}
        if model is not None:
            self.arm = _load_model(name, model)
            n = self.arm.n
            for key, field in FROM_MODEL.items():
                if key in USES[self.mode] and key not in raw:
                    value = np.array(getattr(self.arm, field), dtype=np.float64)
                    if key == "motor_viscous":
                        value = value / _final(raw, "gear_ratio", self.arm) ** 2
                    raw[key] = value
                    origin[key] = f" (from the [motors] {field} of {Path(model).name})"
            if "q0" in raw and raw["q0"].size not in (1, n):
                raise ConfigError(
                    f"has {raw['q0'].size} values but the model has {n} joints", key=f"{name}.q0"
                )
        for key in USES[self.mode]:
            if key in DEFAULTS and key not in raw:
                raw[key] = np.array([DEFAULTS[key]])
        _check_signs(name, raw, origin)
        self._raw = raw
        width = prm.common_width(name, raw)
        if self.arm is not None:
            if width not in (None, self.arm.n):
                raise ConfigError(
                    f"the parameters have {width} values but the model has {self.arm.n} joints",
                    key=name,
                )
            width = self.arm.n
        ports = {"rigid": ("u",), "flexible": ("u", "q", "qd"), "bench": ("u", "tau_load")}
        units = {"u": "N m", "q": "rad", "qd": "rad/s", "tau_load": "N m"}
        for p in ports[self.mode]:
            self.declare_input(p, width, units[p], inherit_width=True, inherit_unit=False)

        def out(port: str, unit: str, depends: list[str] | None = None) -> None:
            self.declare_output(port, width, unit, feedthrough=depends is not None,
                                depends=depends, inherit_width=True,
                                inherit_unit=False)  # fmt: skip

        if self.mode == "rigid":
            out("tau", "N m")
        elif self.mode == "flexible":
            out("tau", "N m", ["q", "qd"])
        if self.mode != "rigid":
            out("theta", "rad")
            out("omega", "rad/s")
        if self.mode == "bench":
            out("tau", "N m", ["u"])
        out("current", "A", ["u"])
        kernels = _KERNELS[self.mode]
        self.output_kernel, self.state_output_kernel, self.advance_kernel = kernels  # type: ignore[misc]
        self.values: dict[str, Array] = {}

    # ------------------------------------------------------------------ build and run

    def setup(self) -> None:
        width = self.in_ports["u"].width
        assert width is not None
        self.values = prm.broadcast_all(self.name, self._raw, width)

    def _value(self, key: str, default: float = 0.0) -> Array:
        v = self.values.get(key)
        return np.full(self.in_ports["u"].width or 1, default) if v is None else v

    def kernel_params(self, h: float) -> ServoPlantParams:
        v, n = self.values, self.in_ports["u"].width
        assert n is not None
        N = v["gear_ratio"]
        P = ServoPlantParams(
            N * v["torque_constant"], v["current_limit"],
            N * N * self._value("rotor_inertia", 1.0), N * N * self._value("motor_viscous"),
            self._value("coulomb"), self._value("coulomb_velocity", 1.0),
            self._value("gear_stiffness"), self._value("gear_damping"),
            2.0 * math.pi * self._value("torque_bandwidth"), self._value("torque_damping"),
            self.substeps or SUBSTEPS, MODES.index(self.mode), np.zeros(n),
        )  # fmt: skip
        if self.substeps is None:  # the default: 10, or the least that RK4 is stable with
            least = max(_least_stable(lam, h) for lam in self._modes(P))
            P = P._replace(substeps=max(SUBSTEPS, least))
        return P

    def _modes(self, P: ServoPlantParams) -> list[Array]:
        """The eigenvalues of every joint's linearised servo (Coulomb friction by its
        slope at rest, the stiffest point; flexible: against a fixed link)."""
        out = []
        for j in range(P.J.size):
            if self.mode == "rigid":
                poly = [1.0, 2.0 * P.zeta[j] * P.wc[j], P.wc[j] ** 2]
            else:
                damping = P.B[j] + P.tc[j] / P.w[j]
                stiff = P.k[j] if self.mode == "flexible" else 0.0
                poly = [P.J[j], damping, stiff]
            out.append(np.roots(poly))
        return out

    def initial_state(self) -> Array:
        n = self.in_ports["u"].width
        assert n is not None
        x = np.zeros(2 * n)
        if self.mode == "rigid":
            x[:n] = self._value("tau0")
        elif self.mode == "flexible":
            x[:n] = self._value("q0") + self._value("tau0") / self.values["gear_stiffness"]
        else:
            x[:n] = self._value("theta0")
        return x

    def link_inertia(self) -> Array | None:
        """``M_jj`` of every joint for the flexible coupling check: ``link_inertia``, else
        the model's mass matrix without motors at ``q0`` (zeros if not given), else
        ``None``."""
        if "link_inertia" in self.values:
            return self.values["link_inertia"]
        if self.arm is None:
            return None
        mass_matrix = _robot("dynamics").mass_matrix
        q0 = np.broadcast_to(self._value("q0"), (self.arm.n,)).astype(np.float64)
        return np.ascontiguousarray(np.diag(mass_matrix(self.arm, q0, motors=False)))

    def check_run(self, dt: float) -> list[str]:
        h = self.rate * dt
        warnings = self._check_substeps(h)
        if self.mode == "flexible":
            M = self.link_inertia()
            if M is not None:
                linear = self.extrapolation == "linear"
                for j, row in enumerate(coupling(self.kernel_params(h), M, h, linear)):
                    if row["unstable"]:
                        warnings.append(self._coupling_warning(j, row, h, linear))
        return warnings

    def _check_substeps(self, h: float) -> list[str]:
        """RK4 at the sub-step ``h/substeps`` against the linearised servo's modes (only
        when ``substeps`` is given: the default takes as many as stability needs)."""
        if self.substeps is None:
            return []
        out = []
        for j, lam in enumerate(self._modes(self.kernel_params(h))):
            if not _rk4_stable(lam, h / self.substeps):
                out.append(
                    f"block '{self.name}', joint {j + 1}: RK4 with substeps = {self.substeps} is "
                    f"unstable at h = {h:g} s (the fastest mode, |λ| = "
                    f"{float(np.max(np.abs(lam))):.4g} rad/s, is outside RK4's stability region, "
                    f"|λ|·h/substeps < 2.8): give substeps >= {_least_stable(lam, h)}"
                )
        return out

    def _coupling_warning(self, j: int, row: dict[str, float], h: float, linear: bool) -> str:
        how = "linearly extrapolated" if linear else "held"
        limit = row["limit"]
        stable = f"stable for ω·dt < {limit:.3g}" if limit > 0 else "stable at no dt"
        other = "" if linear else ", or extrapolation = 'linear'"
        return (
            f"block '{self.name}', joint {j + 1}: the gear mode (joint and link alone) is "
            f"unstable in the co-simulation at dt = {h:g} s: ω = sqrt(k (1/J + 1/M)) = "
            f"{row['omega']:.4g} rad/s, ω·dt = {row['omega'] * h:.3g}; {how} inputs add "
            f"the damping ratio -{row['zeta_coupling']:.3g} against the gear's "
            f"{row['zeta']:.3g} ({stable}): give gear_damping >= {row['c_stable']:.3g} "
            f"N m s/rad, a smaller dt{other}"
        )


def coupling(
    P: ServoPlantParams, M: Array, h: float, linear: bool = False
) -> list[dict[str, float]]:
    """The staggered-coupling analysis of every joint's gear mode (module docstring).

    Returns, per joint: ``omega`` [rad/s], ``mu = J/M``, ``phi``, ``zeta`` (the gear's own
    damping ratio), ``zeta_coupling`` (the negative damping ratio the coupling adds at
    step ``h``), ``limit`` (the largest stable ``ω·h``), ``c_stable`` (the gear damping
    [N m s/rad] that makes step ``h`` stable) and ``unstable`` (1.0 or 0.0).
    """
    rows = []
    for j in range(P.J.size):
        J, k = float(P.J[j]), float(P.k[j])
        Mj = float(M[j])
        mu = J / Mj
        omega = math.sqrt(k * (1.0 / J + 1.0 / Mj))
        phi = mu * (2.0 + mu) / (1.0 + mu) ** 2
        crit = 2.0 * math.sqrt(k * J * Mj / (J + Mj))  # critical damping of the mode
        zeta = (float(P.c[j]) + float(P.B[j]) / (1.0 + mu) ** 2) / crit
        wh = omega * h
        if linear:
            zc, limit = phi * wh**3 / 6.0, (6.0 * zeta / phi) ** (1.0 / 3.0)
        else:
            zc, limit = phi * wh / 4.0, 4.0 * zeta / phi
        c_stable = max(zc * crit - float(P.B[j]) / (1.0 + mu) ** 2, 0.0)
        rows.append({"omega": omega, "mu": mu, "phi": phi, "zeta": zeta, "zeta_coupling": zc,
                     "limit": limit, "c_stable": c_stable,
                     "unstable": float(zc > zeta)})  # fmt: skip
    return rows


def _rk4_stable(lam: Array, s: float) -> bool:
    z = lam * s
    R = 1.0 + z + z**2 / 2.0 + z**3 / 6.0 + z**4 / 24.0
    return bool(np.all(np.abs(R) <= 1.0 + 1e-12))


def _least_stable(lam: Array, h: float) -> int:
    """The fewest RK4 sub-steps of ``h`` that are stable for the modes ``lam``."""
    m = max(1, math.ceil(float(np.max(np.abs(lam))) * h / 2.9))
    while not _rk4_stable(lam, h / m):
        m += 1
    return m


def _unused(key: str, mode: str) -> str:
    modes = [m for m in MODES if key in USES[m]]
    which = " or ".join(f"'{m}'" for m in modes)
    msg = f"applies to mode = {which} only"
    if mode == "rigid" and key in FROM_MODEL:
        msg += (
            " (in rigid mode the arm carries the reflected rotor inertia and the friction: "
            "its file's [motors] table)"
        )
    return msg


def _robot(module: str) -> Any:
    """``cosim.robot.<module>``, imported when first needed (numba compiles the robot
    package on import: seconds) and by name: the compiled engine keys a cached loop by the
    sources its kernels' modules import, and the servo's kernels call no robot code."""
    import importlib

    return importlib.import_module(f"cosim.robot.{module}")


def _load_model(name: str, model: Any) -> Any:
    if not isinstance(model, str | Path):
        raise ConfigError(f"must be the path of an arm file, got {model!r}", key=f"{name}.model")
    try:
        return _robot("model").load_arm_model(model)
    except ConfigError as exc:
        raise ConfigError(str(exc), key=f"{name}.model") from None


def _final(raw: dict[str, Array], key: str, arm: Any) -> Array:
    return raw[key] if key in raw else np.array(getattr(arm, key), dtype=np.float64)


_POSITIVE = ("gear_ratio", "rotor_inertia", "torque_constant", "current_limit",
             "coulomb_velocity", "gear_stiffness", "torque_bandwidth", "torque_damping",
             "link_inertia")  # fmt: skip
_NONNEGATIVE = ("motor_viscous", "coulomb", "gear_damping")


def _check_signs(name: str, raw: dict[str, Array], origin: dict[str, str]) -> None:
    for key, arr in raw.items():
        if key in _POSITIVE:
            bad, what = arr <= 0.0, "> 0"
        elif key in _NONNEGATIVE:
            bad, what = arr < 0.0, ">= 0"
        else:
            continue
        if np.any(bad):
            j = int(np.flatnonzero(bad)[0])
            where = f" for joint {j + 1}" if arr.size > 1 else ""
            raise ConfigError(
                f"must be {what}{where}, got {float(arr[j])!r}{origin.get(key, '')}",
                key=f"{name}.{key}",
            )
