"""PID gains and their transfer functions: the continuous C(s) and the discrete PID of
docs/servo.md.

Continuous, parallel form with a filtered derivative (docs/servo.md)::

    C(s) = kp + ki/s + kd·s/(tf·s + 1)          Ti = kp/ki, Td = kd/kp, N = Td/tf

Discrete (the PID block, sample period h), Simulink's discrete forms::

    C(z) = kp + ki·F_I(z) + kd·N_f / (1 + N_f·F_D(z)),        N_f = 1/tf

    forward Euler   F(z) = h / (z − 1)
    backward Euler  F(z) = h·z / (z − 1)
    trapezoidal     F(z) = (h/2)·(z + 1) / (z − 1)

``integrator`` chooses F_I (default ``"forward"``, as Simulink's Discrete PID),
``derivative`` chooses F_D (default ``"backward"``, stable for every tf). ``tf = 0`` (no
filter) is allowed with the backward derivative only, ``D(z) = kd·(z − 1)/(h·z)``; the
forward-Euler filter is unstable for ``N_f·h > 2`` and refused. Every form is the
substitution ``1/s → F(z)`` in C(s), so forward/backward/trapezoidal on both terms equal
``control.sample_system(C, h, 'forward_diff' | 'backward_diff' | 'tustin')``.

Setpoint weights (``e_p = b·r − y``, ``e_i = r − y``, ``e_d = c·r − y``): with the standard
``b = c = 1`` the PID is one transfer function of ``e = r − y`` (:func:`continuous_pid`,
:func:`discrete_pid`); otherwise :func:`two_dof_pid` gives the pair ``(C_r, C_y)`` with
``u = C_r·r − C_y·y``, where ``C_y`` is the transfer function above and
``C_r = b·kp + ki·F_I + c·D``. Output limits, anti-windup and the feed-forward input are
not linear and not represented (the transfer functions are the PID between saturations).

The transfer functions are built from the formulas' own polynomial coefficients (no
pole-zero cancellation by arithmetic): a term with a zero gain adds no pole (``ki = 0``
gives no integrator pole at z = 1, ``kd = 0`` no filter pole).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from numpy.typing import NDArray

from cosim.errors import InputError, did_you_mean
from cosim.servo._checks import finite, positive

if TYPE_CHECKING:
    from control import TransferFunction

Array = NDArray[np.float64]
Method = Literal["forward", "backward", "trapezoidal"]
METHODS: tuple[str, ...] = ("forward", "backward", "trapezoidal")
FORMS: tuple[str, ...] = ("p", "pi", "pd", "pid", "pidf")

__all__ = ["FORMS", "METHODS", "PIDGains", "continuous_pid", "discrete_pid", "two_dof_pid"]


@dataclass(frozen=True)
class PIDGains:
    """PID gains, ``C(s) = kp + ki/s + kd·s/(tf·s + 1)``, and how they were designed.

    Attributes
    ----------
    kp, ki, kd
        Proportional [N·m/rad], integral [N·m/(rad·s)], derivative [N·m·s/rad] gains (for
        a joint plant; in general the plant's input per output unit).
    tf
        Derivative filter time constant [s] (0: no filter).
    form
        ``"p"``, ``"pi"``, ``"pd"``, ``"pid"`` or ``"pidf"``.
    method
        ``"loop-shaping"`` (:func:`~cosim.servo.tune`), ``"simc"``,
        ``"ziegler-nichols"`` or ``"manual"``.
    target_crossover, target_phase_margin
        What was asked [rad/s, deg] (nan when there was no target).
    crossover, phase_margin, gain_margin
        The designed continuous loop's gain-crossover frequency [rad/s], phase margin
        [deg] and gain margin [ratio, not dB], as ``control.stability_margins`` reports
        them (nan when no plant was given; gain margin inf when the phase never crosses
        −180°).
    stable
        Whether the continuous closed loop is stable (``None``: not checked).
    met
        Whether the design meets its target (``None`` when it had none).
    message
        One line on how the target was (or was not) met.
    """

    kp: float
    ki: float = 0.0
    kd: float = 0.0
    tf: float = 0.0
    form: str = "pid"
    method: str = "manual"
    target_crossover: float = math.nan
    target_phase_margin: float = math.nan
    crossover: float = math.nan
    phase_margin: float = math.nan
    gain_margin: float = math.nan
    stable: bool | None = None
    met: bool | None = None
    message: str = ""

    def __post_init__(self) -> None:
        for name in ("kp", "ki", "kd", "tf"):
            object.__setattr__(self, name, finite(f"PIDGains.{name}", getattr(self, name)))
        if self.tf < 0.0:
            raise InputError(f"PIDGains.tf: must be >= 0, got {self.tf!r}")
        object.__setattr__(self, "form", _form(self.form, "PIDGains.form"))

    @property
    def Ti(self) -> float:
        """Integral time ``kp/ki`` [s] (inf without integral action)."""
        return self.kp / self.ki if self.ki != 0.0 else math.inf

    @property
    def Td(self) -> float:
        """Derivative time ``kd/kp`` [s] (inf for pure derivative action)."""
        if self.kp == 0.0:
            return math.inf if self.kd != 0.0 else 0.0
        return self.kd / self.kp

    @property
    def N(self) -> float:
        """Filter ratio ``Td/tf`` (inf without filter)."""
        return self.Td / self.tf if self.tf > 0.0 else math.inf

    def as_dict(self) -> dict[str, Any]:
        """Every field, for printing or saving (JSON-safe: floats, str, bool, None)."""
        return asdict(self)


def _form(value: object, name: str = "form") -> str:
    """``value`` as one of :data:`FORMS` (case-insensitive)."""
    form = str(value).lower()
    if form not in FORMS:
        raise InputError(
            f"{name}: expected one of {', '.join(map(repr, FORMS))}, got {value!r}"
            f"{did_you_mean(form, FORMS)}"
        )
    return form


def _coefficients(gains: object) -> PIDGains:
    if not isinstance(gains, PIDGains):
        raise InputError(f"gains: expected a PIDGains, got {type(gains).__name__}")
    return gains


def _ratio(terms: list[tuple[Array, Array]]) -> tuple[Array, Array]:
    """The sum of rational terms ``num_i/den_i`` over the product of the distinct
    denominators (terms share no denominator factor by construction)."""
    den = np.array([1.0])
    for _, d in terms:
        den = np.polymul(den, d)
    num = np.zeros(1)
    for i, (n, _) in enumerate(terms):
        part = n
        for k, (_, d) in enumerate(terms):
            if k != i:
                part = np.polymul(part, d)
        num = np.polyadd(num, part)
    return num, den


def _continuous_parts(g: PIDGains, wp: float, wd: float) -> tuple[Array, Array]:
    terms: list[tuple[Array, Array]] = [(np.array([wp * g.kp]), np.array([1.0]))]
    if g.ki != 0.0:
        terms.append((np.array([g.ki]), np.array([1.0, 0.0])))
    if g.kd != 0.0:
        terms.append((np.array([wd * g.kd, 0.0]), np.array([g.tf, 1.0])))
    return _ratio(terms)


def _proper(g: PIDGains) -> None:
    if g.kd != 0.0 and g.tf == 0.0:
        raise InputError(
            "gains.tf: kd != 0 with tf = 0 gives an improper C(s); continuous analysis "
            "needs a derivative filter (tf > 0)"
        )


def continuous_pid(gains: PIDGains) -> TransferFunction:
    """``C(s) = kp + ki/s + kd·s/(tf·s + 1)`` as a SISO ``control.TransferFunction`` of the
    error (setpoint weights: :func:`two_dof_pid`).

    Raises
    ------
    InputError
        ``kd != 0`` with ``tf = 0``: C(s) is improper (continuous analysis needs a filter).
    """
    import control

    g = _coefficients(gains)
    _proper(g)
    return control.tf(*_continuous_parts(g, 1.0, 1.0))


def _method(name: str, value: object) -> str:
    if value not in METHODS:
        raise InputError(
            f"{name}: expected 'forward', 'backward' or 'trapezoidal', got {value!r}"
            f"{did_you_mean(str(value), METHODS)}"
        )
    return str(value)


def _F(method: str, h: float) -> tuple[Array, Array]:
    """``F(z) = num/den`` of the discrete integrator ``method``, coefficients in z."""
    if method == "forward":
        return np.array([h]), np.array([1.0, -1.0])
    if method == "backward":
        return np.array([h, 0.0]), np.array([1.0, -1.0])
    return np.array([h / 2.0, h / 2.0]), np.array([1.0, -1.0])


def discrete_pid(
    gains: PIDGains,
    h: float,
    *,
    integrator: Method = "forward",
    derivative: Method = "backward",
) -> TransferFunction:
    """The discrete PID of docs/servo.md as a discrete ``control.TransferFunction`` (dt = h).

    Parameters
    ----------
    gains
        kp, ki, kd, tf.
    h
        Sample period [s] of the PID (the block's ``rate·dt``).
    integrator, derivative
        ``"forward"``, ``"backward"`` or ``"trapezoidal"`` for F_I and F_D.

    Returns
    -------
    control.TransferFunction
        ``C(z) = U(z)/E(z)`` with ``e = r − y`` (setpoint weights: :func:`two_dof_pid`).

    Raises
    ------
    InputError
        ``h`` not finite and > 0; an unknown method; ``tf = 0`` with ``kd != 0`` and a
        derivative other than backward; the forward-Euler filter with ``h/tf > 2``.
    """
    import control

    return control.tf(*_discrete_parts(gains, h, integrator, derivative, 1.0, 1.0), float(h))


def _discrete_parts(
    gains: PIDGains, h: float, integrator: str, derivative: str, wp: float, wd: float
) -> tuple[Array, Array]:
    g = _coefficients(gains)
    h = positive("h", h)
    integrator = _method("integrator", integrator)
    derivative = _method("derivative", derivative)
    terms: list[tuple[Array, Array]] = [(np.array([wp * g.kp]), np.array([1.0]))]
    if g.ki != 0.0:
        fn, fd = _F(integrator, h)
        terms.append((g.ki * fn, fd))
    if g.kd != 0.0:
        if g.tf == 0.0:
            if derivative != "backward":
                raise InputError(
                    f"derivative: tf = 0 (no filter) is allowed with the backward derivative "
                    f"only, got {derivative!r}"
                )
            # the limit N_f -> inf of the backward form: kd (z - 1) / (h z)
            d_num, d_den = np.array([g.kd, -g.kd]), np.array([h, 0.0])
        else:
            nf = 1.0 / g.tf
            if derivative == "forward" and nf * h > 2.0:
                raise InputError(
                    f"derivative: the forward-Euler filter is unstable for h/tf > 2, got "
                    f"h/tf = {nf * h:.6g} (h = {h:g} s, tf = {g.tf:g} s); use 'backward'"
                )
            # with F = fn/(z - 1): D = kd N_f / (1 + N_f F) = kd N_f (z - 1) / ((z - 1) + N_f fn)
            fn, fd = _F(derivative, h)
            d_num = g.kd * nf * fd
            d_den = np.polyadd(fd, nf * fn)
        terms.append((wd * d_num, d_den))
    return _ratio(terms)


def two_dof_pid(
    gains: PIDGains,
    h: float | None = None,
    *,
    b: float = 1.0,
    c: float = 1.0,
    integrator: Method = "forward",
    derivative: Method = "backward",
) -> tuple[TransferFunction, TransferFunction]:
    """The PID with setpoint weights as the pair ``(C_r, C_y)``: ``u = C_r·r − C_y·y``.

    ``C_y`` is :func:`continuous_pid` (``h=None``) or :func:`discrete_pid` (sample period
    ``h``), ``C_r`` the same with ``kp`` weighted by ``b`` and the derivative by ``c``
    (``e_p = b·r − y``, ``e_d = c·r − y``). Two SISO transfer functions rather than one 1×2
    system: python-control realises a MIMO transfer function only with slycot.
    """
    import control

    g = _coefficients(gains)
    bw, cw = finite("b", b), finite("c", c)
    if h is None:
        C_y = continuous_pid(g)
        return control.tf(*_continuous_parts(g, bw, cw)), C_y
    C_y = discrete_pid(g, h, integrator=integrator, derivative=derivative)
    return control.tf(*_discrete_parts(g, h, integrator, derivative, bw, cw), C_y.dt), C_y
