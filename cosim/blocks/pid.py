"""The discrete PID controller block (one block for every joint: a vector of channels).

The equations are those of the project's servo specification (docs/servo.md, "The
discrete PID"), shared by the servo design code (:mod:`cosim.servo`) and the tests; the
class docstring repeats them.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
from numba import njit

from cosim.blocks import _params as prm
from cosim.core.block import Array, KernelBlock, Params, Ports
from cosim.errors import ConfigError

#: the discrete integration forms of F(z), in the order of their codes in the kernels
FORMS = ("forward", "backward", "trapezoidal")
#: the anti-windup schemes, in the order of their codes in the kernels
ANTI_WINDUP = ("none", "clamping", "back-calculation")

# state layout, n channels: [xi (n), f (n), e_i,k-1 (n), D_k-1 or e_d,k-1 (n), started (1)]
_XI, _F, _EI, _PREV = 0, 1, 2, 3


class PIDParams(NamedTuple):
    """What the PID kernels read (one value per channel unless noted)."""

    kp: Array
    ki: Array
    kd: Array
    b: Array
    c: Array
    tf: Array  # 0: no derivative filter (backward difference)
    nf: Array  # N_f = 1/tf where tf > 0, else 0
    u_min: Array
    u_max: Array
    kb: Array
    u0: Array
    h: float  # the controller's sample period rate*dt
    integrator: int  # index in FORMS
    derivative: int  # index in FORMS
    anti_windup: int  # index in ANTI_WINDUP
    bumpless: int  # 1: the first output is u0 (integrator and filter initialised)
    zeros: Array  # stands for the feed-forward input when there is none


@njit(cache=True, inline="always")
def _terms(
    P: Params, x: Array, r: float, y: float, ff: float, i: int
) -> tuple[float, float, float, float, float, float]:
    """``(e_i, e_d, I, D, v, u)`` of channel ``i`` at this tick, from the state and the
    inputs ``r``, ``y``, ``ff``. (Every array is read before the branches: numba then
    prunes the reference counting of the reads, which made the output kernel 30 times
    slower when the reads sat in the branches.)"""
    n = P.kp.shape[0]
    kp, ki, kd, b, c = P.kp[i], P.ki[i], P.kd[i], P.b[i], P.c[i]
    tf, nf, u_min, u_max, u0 = P.tf[i], P.nf[i], P.u_min[i], P.u_max[i], P.u0[i]
    xi, f, ei_prev, prev, started = x[i], x[n + i], x[2 * n + i], x[3 * n + i], x[4 * n]
    h = P.h
    ep = b * r - y
    ei = r - y
    ed = c * r - y
    if started == 0.0 and P.bumpless == 1:
        # the first tick of a bumpless start: the filter at rest, the integrator chosen
        # so that v = u0
        D = 0.0
        integ = u0 - kp * ep - ff
    else:
        if P.integrator == 0:
            integ = xi
        elif P.integrator == 1:
            integ = xi + ki * h * ei
        else:
            integ = xi + ki * (h / 2.0) * (ei + ei_prev)
        if tf == 0.0 and P.derivative == 1:
            D = kd * (ed - prev) / h
        elif P.derivative == 0:
            D = nf * (kd * ed - f)
        elif P.derivative == 1:
            D = nf * (kd * ed - f) / (1.0 + nf * h)
        else:
            D = nf * (kd * ed - f - (h / 2.0) * prev) / (1.0 + nf * h / 2.0)
    v = kp * ep + integ + D + ff
    u = v
    if u > u_max:
        u = u_max
    elif u < u_min:
        u = u_min
    return ei, ed, integ, D, v, u


@njit(cache=True, inline="always")
def _outputs(P: Params, x: Array, ref: Array, meas: Array, ff: Array, out: Array) -> None:
    for i in range(out.shape[0]):
        out[i] = _terms(P, x, ref[i], meas[i], ff[i], i)[5]


@njit(cache=True, inline="always")
def _step(P: Params, x: Array, ref: Array, meas: Array, ff: Array) -> None:
    """The state recursions of the spec over one controller step."""
    n = P.kp.shape[0]
    h = P.h
    first = x[4 * n] == 0.0 and P.bumpless == 1
    unfiltered_form = P.derivative == 1
    for i in range(n):
        ki, kd, kb, tf = P.ki[i], P.kd[i], P.kb[i], P.tf[i]
        ei, ed, integ, D, v, u = _terms(P, x, ref[i], meas[i], ff[i], i)
        f, ei_prev, prev = x[n + i], x[2 * n + i], x[3 * n + i]
        unfiltered = (tf == 0.0) & unfiltered_form
        if first:  # the filter at rest on this tick's e_d: f = kd e_d, D_{k-1} = 0
            f = kd * ed
            if not unfiltered:
                prev = 0.0
        # integral: this step's increment (already in I_k except in the forward form)
        trapezoidal = ki * (h / 2.0) * (ei + ei_prev)
        inc = trapezoidal if P.integrator == 2 else ki * h * ei
        clamp = (P.anti_windup == 1) & (u != v) & (ei * (v - u) > 0.0)
        if P.integrator == 0:
            xi = integ if clamp else integ + inc
        else:
            xi = integ - inc if clamp else integ
        if P.anti_windup == 2:
            xi += kb * h * (u - v)
        x[i] = xi
        x[2 * n + i] = ei
        # derivative filter
        if unfiltered:
            x[n + i] = f
            x[3 * n + i] = ed
        elif P.derivative == 2:
            x[n + i] = f + (h / 2.0) * (D + prev)
            x[3 * n + i] = D
        else:
            x[n + i] = f + h * D
            x[3 * n + i] = prev
    x[4 * n] = 1.0


@njit(cache=True)
def _pid_out(t: float, P: Params, x: Array, u: Ports, y: Ports, dy: Ports) -> None:
    _outputs(P, x, u.ref, u.meas, P.zeros, y.u)


@njit(cache=True)
def _pid_out_ff(t: float, P: Params, x: Array, u: Ports, y: Ports, dy: Ports) -> None:
    _outputs(P, x, u.ref, u.meas, u.ff, y.u)


@njit(cache=True)
def _pid_advance(t: float, h: float, P: Params, x: Array, u: Ports, du: Ports) -> None:
    _step(P, x, u.ref, u.meas, P.zeros)


@njit(cache=True)
def _pid_advance_ff(t: float, h: float, P: Params, x: Array, u: Ports, du: Ports) -> None:
    _step(P, x, u.ref, u.meas, u.ff)


class PID(KernelBlock):
    """A discrete PID controller per channel, with setpoint weights, a filtered
    derivative, output limits, anti-windup and a bumpless start.

    ====  =========  =====  ==============================================
    port  direction  width  unit
    ====  =========  =====  ==============================================
    ref   in         n      any (that of meas)
    meas  in         n      that of ref
    ff    in         n      ``unit`` (only with ``feedforward = true``)
    u     out        n      ``unit``; feedthrough from ref, meas (and ff)
    ====  =========  =====  ==============================================

    Equation (docs/servo.md, sample period ``h = rate·dt``), per channel: errors with
    setpoint weights ``e_p = b·r − y``, ``e_i = r − y``, ``e_d = c·r − y`` (r = ``ref``,
    y = ``meas``)::

        v_k = kp·e_p,k + I_k + D_k + ff_k          (ff = 0 without feedforward)
        u_k = clamp(v_k, u_min, u_max)

    ``integ = ki·F_I(z)·e_i``, ``D = kd·N_f/(1 + N_f·F_D(z))·e_d`` with ``N_f = 1/tf`` and
    ``F(z)`` one of Simulink's discrete forms (``integrator`` chooses ``F_I``,
    ``derivative`` chooses ``F_D``)::

        forward Euler   F(z) = h / (z − 1)
        backward Euler  F(z) = h·z / (z − 1)
        trapezoidal     F(z) = (h/2)·(z + 1) / (z − 1)

    realised by the state recursions (``xi``: integrator state, ``f``: filter state)::

        forward:      I_k  = xi_k;            xi_{k+1} = xi_k + ki·h·e_i,k
                      D_k  = N_f·(kd·e_d,k − f_k);   f_{k+1} = f_k + h·D_k
        backward:     I_k  = xi_{k−1} + ki·h·e_i,k (= xi_k)
                      D_k  = N_f·(kd·e_d,k − f_{k−1}) / (1 + N_f·h);   f_k = f_{k−1} + h·D_k
        trapezoidal:  I_k  = xi_{k−1} + ki·(h/2)·(e_i,k + e_i,k−1)
                      D_k  = N_f·(kd·e_d,k − f_{k−1} − (h/2)·D_{k−1}) / (1 + N_f·h/2)
                      f_k  = f_{k−1} + (h/2)·(D_k + D_{k−1})

    ``tf = 0`` (no filter) is allowed with the backward form only:
    ``D_k = kd·(e_d,k − e_d,k−1)/h``; the forward-Euler filter is unstable for
    ``N_f·h > 2`` (an error before the run). Every state starts at zero
    (``e_{−1} = D_{−1} = 0``): the block is the discrete transfer function
    ``C(z) = kp + ki·F_I(z) + kd·N_f/(1 + N_f·F_D(z))`` from rest.

    Anti-windup when the output saturates: ``"clamping"`` (the integrator state does not
    take this step's increment when ``u ≠ v`` and ``e_i`` has the sign of ``v − u``),
    ``"back-calculation"`` (the integrator state also adds ``kb·h·(u_k − v_k)`` every
    step; ``kb`` [1/s] defaults to ``1/Tt``, ``Tt = sqrt(Ti·Td)`` with ``Ti = kp/ki``,
    ``Td = kd/kp``, or ``Tt = Ti`` when ``kd = 0``: Åström's rule), or ``"none"``;
    the default is ``"clamping"`` when a limit is finite, else ``"none"``.

    Bumpless start: with ``u0`` given, the first tick's derivative filter is at rest on
    its error (``D_0 = 0``) and the integrator takes the value that makes the first
    output ``v_0 = u0`` (e.g. the gravity torque of the starting pose); every run starts
    so (``reset`` + ``initialize`` return to the same state).

    Parameters
    ----------
    kp, ki, kd
        Gains (>= 0) [unit of u per unit of e, per s, times s].
    tf, N
        Derivative filter time constant [s] (>= 0), or its coefficient ``N = 1/tf``
        [1/s] (> 0; inf: no filter) — one or the other. Default: no filter.
    b, c
        Setpoint weights of the proportional and derivative terms (default 1).
    u_min, u_max
        Output limits (default ±inf).
    anti_windup, kb
        See above.
    integrator, derivative
        ``"forward"`` | ``"backward"`` | ``"trapezoidal"`` (defaults ``"forward"``, as
        Simulink's Discrete PID, and ``"backward"``, stable for every ``tf``).
    u0
        The first output of a bumpless start (default: none, every state zero).
    feedforward
        Add the input ``ff`` to ``v`` (default false: no ``ff`` port).
    unit
        The unit of ``u`` (and ``ff``).
    rate
        The controller runs every ``rate`` base ticks (``h = rate·dt``); the master holds
        ``u`` in between.
    """

    advance_kernel = _pid_advance
    output_kernel = _pid_out

    def __init__(
        self,
        name: str,
        *,
        kp: Any = 1.0,
        ki: Any = 0.0,
        kd: Any = 0.0,
        tf: Any = None,
        N: Any = None,
        b: Any = 1.0,
        c: Any = 1.0,
        u_min: Any = -math.inf,
        u_max: Any = math.inf,
        anti_windup: str | None = None,
        kb: Any = None,
        integrator: str = "forward",
        derivative: str = "backward",
        u0: Any = None,
        feedforward: bool = False,
        unit: str | None = None,
        rate: int = 1,
    ):
        super().__init__(name, rate=rate)
        given = {"kp": kp, "ki": ki, "kd": kd, "tf": tf, "N": N, "b": b, "c": c,
                 "u_min": u_min, "u_max": u_max, "anti_windup": anti_windup, "kb": kb,
                 "integrator": integrator, "derivative": derivative, "u0": u0,
                 "feedforward": feedforward, "unit": unit}  # fmt: skip
        for key, value in given.items():
            if value is not None:
                self.declare_parameter(key, value)
        raw: dict[str, Array] = {}
        for key, value in (("kp", kp), ("ki", ki), ("kd", kd)):
            raw[key] = _nonnegative(name, key, value)
        if tf is not None and N is not None:
            raise ConfigError("give tf or N, not both (N = 1/tf)", key=f"{name}.N")
        if N is not None:
            n_f = prm.vector(name, "N", N, allow_inf=True)
            if np.any(n_f <= 0.0):
                raise ConfigError(f"must be > 0, got {_first(n_f, n_f <= 0.0)!r}", key=f"{name}.N")
            raw["tf"] = np.where(np.isinf(n_f), 0.0, 1.0 / n_f)
            self._filter_key = "N"
        else:
            raw["tf"] = _nonnegative(name, "tf", 0.0 if tf is None else tf)
            self._filter_key = "tf"
        raw["b"] = prm.vector(name, "b", b)
        raw["c"] = prm.vector(name, "c", c)
        raw["u_min"] = prm.vector(name, "u_min", u_min, allow_inf=True)
        raw["u_max"] = prm.vector(name, "u_max", u_max, allow_inf=True)
        if kb is not None:
            raw["kb"] = _nonnegative(name, "kb", kb)
        if u0 is not None:
            raw["u0"] = prm.vector(name, "u0", u0)
        self.integrator = prm.choice(name, "integrator", integrator, FORMS)
        self.derivative = prm.choice(name, "derivative", derivative, FORMS)
        if anti_windup is not None:
            anti_windup = prm.choice(name, "anti_windup", anti_windup, ANTI_WINDUP)
        if kb is not None and anti_windup != "back-calculation":
            raise ConfigError("applies to anti_windup = 'back-calculation' only", key=f"{name}.kb")
        self._anti_windup = anti_windup
        if not isinstance(feedforward, bool):
            raise ConfigError(
                f"must be true or false, got {feedforward!r}", key=f"{name}.feedforward"
            )
        self.feedforward = feedforward
        self.bumpless = u0 is not None
        self._raw = raw
        width = prm.common_width(name, raw)
        self.declare_input("ref", width, inherit_width=True, inherit_unit=True)
        self.declare_input("meas", width, inherit_width=True, inherit_unit=True)
        if feedforward:
            self.declare_input("ff", width, prm.unit(name, unit), inherit_width=True,
                               inherit_unit=False)  # fmt: skip
            self.output_kernel = _pid_out_ff  # type: ignore[misc]
            self.advance_kernel = _pid_advance_ff  # type: ignore[misc]
        self.declare_output("u", width, prm.unit(name, unit), feedthrough=True,
                            inherit_width=True, inherit_unit=False)  # fmt: skip
        self.values: dict[str, Array] = {}
        self.anti_windup = "none"

    def setup(self) -> None:
        width = self.out_ports["u"].width
        assert width is not None
        v = prm.broadcast_all(self.name, self._raw, width)
        name = self.name
        bad = v["u_min"] > v["u_max"]
        if np.any(bad):
            j = int(np.flatnonzero(bad)[0])
            raise ConfigError(
                f"must be <= u_max{_channel(j, width)}: u_min = {float(v['u_min'][j])!r} > "
                f"u_max = {float(v['u_max'][j])!r}",
                key=f"{name}.u_min",
            )
        derivative = v["kd"] > 0.0
        unfiltered = derivative & (v["tf"] == 0.0)
        if np.any(unfiltered) and self.derivative != "backward":
            j = int(np.flatnonzero(unfiltered)[0])
            raise ConfigError(
                f"no derivative filter (tf = 0{_channel(j, width)}) needs derivative = "
                f"'backward', got '{self.derivative}'",
                key=f"{name}.{self._filter_key}",
            )
        finite = bool(np.any(np.isfinite(v["u_min"])) or np.any(np.isfinite(v["u_max"])))
        self.anti_windup = self._anti_windup or ("clamping" if finite else "none")
        if "u0" in v:
            out = np.clip(v["u0"], v["u_min"], v["u_max"])
            if np.any(out != v["u0"]):
                j = int(np.flatnonzero(out != v["u0"])[0])
                raise ConfigError(
                    f"must be within [u_min, u_max]{_channel(j, width)}, got {float(v['u0'][j])!r}",
                    key=f"{name}.u0",
                )
        if self.anti_windup == "back-calculation" and "kb" not in v:
            v["kb"] = self._default_kb(v, width)
        self.values = v

    def _default_kb(self, v: dict[str, Array], width: int) -> Array:
        """Åström's rule ``kb = 1/Tt``: ``Tt = sqrt(Ti·Td) = sqrt(kd/ki)``, or ``Ti = kp/ki``
        when ``kd = 0``; 0 where there is no integrator to unwind."""
        kb = np.zeros(width)
        for j in range(width):
            kp, ki, kd = v["kp"][j], v["ki"][j], v["kd"][j]
            if ki == 0.0:
                continue
            tt = math.sqrt(kd / ki) if kd > 0.0 else kp / ki
            if tt == 0.0:
                raise ConfigError(
                    f"must be given when kp = kd = 0{_channel(j, width)} (Tt = Ti = 0)",
                    key=f"{self.name}.kb",
                )
            kb[j] = 1.0 / tt
        return kb

    def check_run(self, dt: float) -> list[str]:
        h = self.rate * dt
        v = self.values
        if self.derivative == "forward":
            nf = np.where(v["tf"] > 0.0, 1.0 / np.where(v["tf"] > 0.0, v["tf"], 1.0), 0.0)
            bad = (v["kd"] > 0.0) & (nf * h > 2.0)
            if np.any(bad):
                j = int(np.flatnonzero(bad)[0])
                raise ConfigError(
                    f"the forward-Euler derivative filter is unstable at h = {h:g} s: N·h = "
                    f"{nf[j] * h:.4g} > 2{_channel(j, nf.size)} (give tf >= h/2 = {h / 2:g} s, "
                    "or derivative = 'backward')",
                    key=f"{self.name}.{self._filter_key}",
                )
        return []

    def kernel_params(self, h: float) -> PIDParams:
        v = self.values
        n = v["kp"].size
        tf = v["tf"]
        nf = np.where(tf > 0.0, 1.0 / np.where(tf > 0.0, tf, 1.0), 0.0)
        return PIDParams(
            v["kp"], v["ki"], v["kd"], v["b"], v["c"], tf, nf, v["u_min"], v["u_max"],
            v.get("kb", np.zeros(n)), v.get("u0", np.zeros(n)), float(h),
            FORMS.index(self.integrator), FORMS.index(self.derivative),
            ANTI_WINDUP.index(self.anti_windup), int(self.bumpless), np.zeros(n),
        )  # fmt: skip

    def initial_state(self) -> Array:
        return np.zeros(4 * self.values["kp"].size + 1)


def _nonnegative(block: str, key: str, value: Any) -> Array:
    arr = prm.vector(block, key, value)
    if np.any(arr < 0.0):
        raise ConfigError(f"must be >= 0, got {_first(arr, arr < 0.0)!r}", key=f"{block}.{key}")
    return arr


def _first(arr: Array, mask: Array) -> float:
    return float(arr[np.flatnonzero(mask)[0]])


def _channel(j: int, width: int) -> str:
    return f" on channel {j}" if width > 1 else ""
