"""PID design: loop shaping at a target crossover and phase margin, and the classic rules.

:func:`tune` — loop shaping (what MATLAB's ``pidtune`` does with a given crossover)
------------------------------------------------------------------------------------
With ``P(jωc) = |P|·e^{jφ}`` (φ the continuous phase, unwrapped from ω = 0 by summing the
angles of the zeros and poles), the loop ``L = C·P`` crosses 0 dB at ωc with phase margin
PM exactly when ``C(jωc) = e^{jθ}/|P|`` with ``θ = -180° + PM − φ``: the controller must
supply the gain ``1/|P|`` and the phase θ at ωc. Writing ``C = kp·C̃`` the phase of C̃
depends on the time constants only, so each form solves for them from θ and then sets
``kp = 1/(|P|·|C̃(jωc)|)``:

=======  ==========================================================  ====================
form     C(s)                                                        phase θ it can give
=======  ==========================================================  ====================
p        kp                                                          0
pi       kp·(1 + 1/(Ti s)), exact: ``ωc·Ti = −1/tan θ``             (−90°, 0]
pd       kp·(1 + Td s/(Tf s + 1)), Tf = Td/N, exact in closed form   [0, asin(N/(N+2)))
pid      kp·(1 + 1/(Ti s) + Td s/(Tf s + 1)), Ti = r·Td, Tf = Td/N   (−90°, θ_max(r, N)]
pidf     the pid form with N solved for as well (below)              (−90°, θ_max(r, N_max)]
=======  ==========================================================  ====================

``r = ti_td_ratio`` (default 4: the ideal PID's zeros coincide, ``(2 Td s + 1)²/(4 Td s)``)
and ``N = filter_ratio`` (default 10) are fixed; the pid phase of ``x = ωc·Td`` rises from
−90° to a maximum θ_max(r, N) (55.7° for r = 4, N = 10) and falls again, and the solution
is taken on the rising branch (the smallest Td). For **pidf** the filter is a design
variable too: N is the smallest value in [2, 1000] whose maximum lead reaches θ, so the
crossover sits at the controller's phase maximum (the most filtering that meets the
margin; the loop's phase is then stationary at crossover, as in the symmetric optimum).
PID and PD get the filter ``tf = Td/N`` because the ideal forms are improper.

Targets. The phase margin is a **minimum** (as in ``pidtune``) and the crossover a target:

* θ inside the form's range: exact (``|L(jωc)| = 1`` and the phase margin equal the
  targets to rounding).
* θ below the range (the plant has more phase than the target needs; a P or PD controller
  cannot add lag, a PI no more than 80° here, so that its zero stays near crossover): the
  nearest feasible θ; the crossover is met and the phase margin is larger than asked
  (``met`` is true).
* θ above the range (the form cannot add that much lead at ωc): the crossover is lowered
  to the highest frequency in ``[ωc·1e-4, ωc]`` at which the form meets the phase margin
  (for PI with its zero a decade below that crossover, ``ω·Ti = 10``), and that design is
  returned with ``met = False``. For the pid forms that highest crossover needs their
  largest lead, which can leave a tiny integral gain and a loop that crosses 0 dB three
  times (a step that peaks, sags and creeps for minutes); they return instead, of the
  crossovers in ``[w/100, w]``, the design that meets the margin with one gain crossover
  and the fastest settling step (:func:`_best_reachable`). When no frequency in that range
  gives the margin, the design at ωc with the largest phase margin the form can give
  there is returned (``met = False``).

Every design is then verified on the full loop with ``control``: ``stability_margins``
gives the crossover, phase and gain margins reported (independently of the algebra above;
with several gain crossovers it reports the one of smallest phase margin), and the
closed-loop poles decide ``stable``. ``met`` requires stability, the reported crossover
within 1 % of the target and the phase margin no more than 0.5° below it.

Rules
-----
:func:`simc_integrating`, :func:`simc_double_integrating` and :func:`simc_servo` — S.
Skogestad, "Simple analytic rules for model reduction and PID controller tuning", Journal of
Process Control 13 (2003) 291–309 (SIMC), in its series (cascade) form
``Kc·(1 + 1/(τI s))·(1 + τD s)``, converted to the parallel form exactly:
``kp = Kc·(1 + τD/τI)``, ``ki = Kc/τI``, ``kd = Kc·τD``; the derivative then gets the
filter ``tf = Td/N``:

* integrating process ``k'·e^{−θs}/s``: PI, ``Kc = 1/(k'(τc + θ))``, ``τI = 4(τc + θ)``;
* with a lag, ``k'·e^{−θs}/(s(τ2 s + 1))``: PID (or PD, ``τI = ∞``) with the same Kc, τI
  and ``τD = τ2``; PI with the lag counted as delay, θ + τ2;
* double integrating ``k''·e^{−θs}/s²``: ``Kc = 1/(4k''(τc + θ)²)``, ``τI = τD = 4(τc + θ)``.

``τc`` is the desired closed-loop time constant; SIMC recommends ``τc = θ`` (the default
when θ > 0). The joint servo ``K/(s(J s + b))`` is the integrating process with a lag,
``k' = K/b``, ``τ2 = J/b`` (double integrating, ``k'' = K/J``, when b = 0).

:func:`ziegler_nichols` — Ziegler & Nichols (1942), ultimate-sensitivity method: the gain
``Ku`` at which the proportional loop ``Ku·P`` is marginally stable, oscillating with the
period ``Tu = 2π/ωu`` (ωu where the phase of P crosses -180°). P: ``kp = 0.5 Ku``; PI:
``kp = 0.45 Ku``, ``Ti = Tu/1.2``; PID: ``kp = 0.6 Ku``, ``Ti = Tu/2``, ``Td = Tu/8``.
It applies only when such a finite ultimate gain exists (:func:`ultimate_gain` refuses
otherwise, e.g. on ``K/(s(J s + b))``, whose phase never reaches -180°).
"""

from __future__ import annotations

import math
from dataclasses import replace
from functools import lru_cache
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from cosim.errors import InputError
from cosim.servo._checks import nonnegative, positive, siso
from cosim.servo.analysis import _is_stable
from cosim.servo.pid import PIDGains, _form, continuous_pid

if TYPE_CHECKING:
    from control import TransferFunction

Array = NDArray[np.float64]

__all__ = [
    "UltimateGain",
    "format_tf",
    "simc_double_integrating",
    "simc_integrating",
    "simc_servo",
    "tune",
    "ultimate_gain",
    "verify",
    "ziegler_nichols",
]

N_MIN, N_MAX = 2.0, 1000.0  # the filter ratios pidf chooses from
_PI_LAG_MIN = -80.0  # deg: the most lag a PI (or the pid forms) is asked for
_PI_FALLBACK_LAG = -math.degrees(math.atan(0.1))  # PI zero a decade below crossover
_CROSSOVER_TOL, _PM_TOL = 0.01, 0.5  # relative; degrees
_SEARCH_DECADES = 4


# --------------------------------------------------------------------------- plants


class _Plant:
    """A continuous SISO rational plant: polynomials, roots, and its continuous phase."""

    def __init__(self, num: Array, den: Array):
        num, den = np.trim_zeros(num, "f"), np.trim_zeros(den, "f")
        self.num, self.den = num, den
        self.gain = num[0] / den[0]
        self.zeros = np.roots(num)
        self.poles = np.roots(den)

    def response(self, w: Any) -> Any:
        s = 1j * np.asarray(w, dtype=np.float64)
        return np.polyval(self.num, s) / np.polyval(self.den, s)

    def magnitude(self, w: Any) -> Any:
        return np.abs(self.response(w))

    def phase(self, w: Any) -> Any:
        """Continuous phase [rad]: sum of the factor angles (not wrapped to ±180°)."""
        s = 1j * np.atleast_1d(np.asarray(w, dtype=np.float64))[:, None]
        ph = np.angle(s - self.zeros[None, :]).sum(axis=1) - np.angle(s - self.poles[None, :]).sum(
            axis=1
        )
        ph = ph + (math.pi if self.gain < 0 else 0.0)
        return ph if np.ndim(w) else float(ph[0])


def _poly_str(c: Array) -> str:
    deg = c.size - 1
    parts: list[str] = []
    for i, a in enumerate(c):
        p = deg - i
        if a == 0.0:
            continue
        mag = abs(a)
        coef = "" if (mag == 1.0 and p > 0) else f"{mag:.6g}"
        var = "" if p == 0 else ("s" if p == 1 else f"s^{p}")
        term = f"{coef} {var}".strip() if coef and var else (coef or var)
        sign = "-" if a < 0 else "+"
        parts.append(f"{sign} {term}" if parts else (f"-{term}" if a < 0 else term))
    return " ".join(parts) or "0"


def format_tf(plant: object) -> str:
    """One line, ``"1 / (s^3 + 3 s^2 + 3 s + 1)"``, of a SISO plant."""
    num, den = siso(plant)
    n, d = _poly_str(num), _poly_str(den)
    return f"{_parenthesised(n)} / {_parenthesised(d)}"


def _parenthesised(text: str) -> str:
    return f"({text})" if " " in text else text


# --------------------------------------------------------------------------- controller phase


def _pid_tilde(x: Any, r: float, n: float) -> Any:
    """``C̃(jω)`` of the pid form at ``x = ω·Td``: ``1 − j/(r x) + j x/(1 + j x/N)``."""
    x = np.asarray(x, dtype=np.float64)
    deriv = 1j * x / (1.0 + 1j * x / n) if math.isfinite(n) else 1j * x
    integ = -1j / (r * x) if math.isfinite(r) else 0.0
    return 1.0 + integ + deriv


@lru_cache(maxsize=256)
def _pid_peak(r: float, n: float) -> tuple[float, float]:
    """(x_peak, θ_max [rad]) of the pid form's phase over x = ω·Td."""
    from scipy.optimize import minimize_scalar

    u = np.linspace(math.log(1e-4), math.log(1e5), 400)
    ph = np.angle(_pid_tilde(np.exp(u), r, n))
    i = int(np.argmax(ph))
    lo, hi = u[max(i - 1, 0)], u[min(i + 1, u.size - 1)]
    res = minimize_scalar(
        lambda v: -float(np.angle(_pid_tilde(math.exp(v), r, n))),
        bounds=(lo, hi),
        method="bounded",
        options={"xatol": 1e-12},
    )
    return math.exp(res.x), -float(res.fun)


def _pid_x(theta: float, r: float, n: float) -> float:
    """x = ω·Td on the rising branch where the pid form's phase equals θ [rad]."""
    from scipy.optimize import brentq

    x_peak, th_max = _pid_peak(r, n)
    if theta >= th_max:
        return x_peak

    def f(u: float) -> float:
        return float(np.angle(_pid_tilde(math.exp(u), r, n))) - theta

    lo = math.log(x_peak) - 1.0
    for _ in range(40):  # the phase tends to -90 deg (0 without integral action) as x -> 0
        if f(lo) <= 0.0:
            break
        lo -= 2.0
    return math.exp(brentq(f, lo, math.log(x_peak), xtol=1e-14))


def _pidf_n(theta: float, r: float) -> float:
    """The smallest filter ratio N in [N_MIN, N_MAX] whose maximum lead reaches θ."""
    from scipy.optimize import brentq

    if _pid_peak(r, N_MIN)[1] >= theta:
        return N_MIN
    u = brentq(
        lambda v: _pid_peak(r, math.exp(v))[1] - theta, math.log(N_MIN), math.log(N_MAX), xtol=1e-12
    )
    return math.exp(u)


def _pd_x(theta: float, n: float) -> float:
    """x = ω·Td where ``(1 + j x a)/(1 + j x b)`` (a = 1 + 1/N, b = 1/N) has phase θ."""
    t = math.tan(theta)
    if not math.isfinite(n):
        return t
    a, b = 1.0 + 1.0 / n, 1.0 / n
    disc = max(1.0 - 4.0 * a * b * t * t, 0.0)
    return (1.0 - math.sqrt(disc)) / (2.0 * a * b * t)


def _lead_range(form: str, r: float, n: float) -> tuple[float, float]:
    """(θ_min, θ_max) [rad] the form is asked for; θ_max is its largest lead."""
    lag = math.radians(_PI_LAG_MIN)
    if form == "p":
        return 0.0, 0.0
    if form == "pi":
        return lag, 0.0
    if form == "pd":
        top = math.asin(n / (n + 2.0)) if math.isfinite(n) else math.pi / 2
        return 0.0, top
    low = lag if math.isfinite(r) else 0.0  # without integral action no lag at all
    if form == "pid":
        return low, _pid_peak(r, n)[1]
    return low, _pid_peak(r, N_MAX)[1]


def _design(form: str, w: float, mag: float, theta: float, r: float, n: float) -> PIDGains:
    """Gains giving ``C(jw) = e^{jθ}/mag`` (θ clipped to the form's range by the caller)."""
    mc = 1.0 / mag
    if form == "p" or (theta <= 0.0 and (form == "pd" or not math.isfinite(r))):
        return PIDGains(kp=mc, form=form)
    if form == "pi":
        if theta >= 0.0:
            return PIDGains(kp=mc, form=form)
        kp = mc * math.cos(theta)
        return PIDGains(kp=kp, ki=-w * mc * math.sin(theta), form=form)
    if form == "pd":
        x = _pd_x(theta, n)
        td = x / w
        ct = 1.0 + 1j * x / (1.0 + 1j * x / n) if math.isfinite(n) else 1.0 + 1j * x
        kp = mc / abs(ct)
        return PIDGains(kp=kp, kd=kp * td, tf=td / n if math.isfinite(n) else 0.0, form=form)
    if form == "pidf":
        n = _pidf_n(theta, r)
    x = _pid_x(theta, r, n)
    td = x / w
    kp = mc / abs(complex(_pid_tilde(x, r, n)))
    ki = kp / (r * td) if math.isfinite(r) else 0.0
    return PIDGains(kp=kp, ki=ki, kd=kp * td, tf=td / n if math.isfinite(n) else 0.0, form=form)


# --------------------------------------------------------------------------- verification


class _Check(NamedTuple):
    crossover: float
    phase_margin: float
    gain_margin: float
    stable: bool
    crossings: int


def _verify(gains: PIDGains, plant_tf: TransferFunction) -> _Check:
    import control

    L = continuous_pid(gains) * plant_tf
    gms, pms, _, _, wcs, _ = control.stability_margins(L, returnall=True)
    # the selection stability_margins makes without returnall: the gain margin closest to
    # 1 (in log), the phase margin of smallest magnitude
    gms, pms, wcs = np.asarray(gms), np.asarray(pms), np.asarray(wcs)
    with np.errstate(divide="ignore"):
        gm = (
            float(gms[np.argmin(np.abs(np.log(gms)))])
            if gms.size and not np.all(np.isinf(gms))
            else math.inf
        )
    k = int(np.argmin(np.abs(pms))) if pms.size else -1
    pm, wgc = (float(pms[k]), float(wcs[k])) if k >= 0 else (math.inf, math.nan)
    stable = _is_stable(np.asarray(control.feedback(L, 1).poles()), 0.0)
    return _Check(wgc, pm, gm, stable, int(wcs.size))


def verify(gains: PIDGains, plant: TransferFunction) -> PIDGains:
    """``gains`` with crossover, phase and gain margins and stability measured by
    ``control`` on the loop ``C(s)·plant`` (the design's own numbers are replaced)."""
    num, den = siso(plant)
    import control

    c = _verify(gains, control.tf(num, den))
    return replace(
        gains,
        crossover=c.crossover,
        phase_margin=c.phase_margin,
        gain_margin=c.gain_margin,
        stable=c.stable,
    )


# --------------------------------------------------------------------------- tune


def tune(
    plant: TransferFunction | Any,
    crossover: float,
    phase_margin: float = 60.0,
    form: str = "pid",
    *,
    ti_td_ratio: float = 4.0,
    filter_ratio: float = 10.0,
) -> PIDGains:
    """Design PID gains for a target crossover and phase margin by loop shaping.

    Parameters
    ----------
    plant
        Continuous SISO ``control.TransferFunction`` (or StateSpace, or ``(num, den)``).
    crossover
        Target gain-crossover frequency ωc [rad/s].
    phase_margin
        Minimum phase margin [deg], in (0, 180).
    form
        ``"p"``, ``"pi"``, ``"pd"``, ``"pid"`` or ``"pidf"`` (see the module docstring).
    ti_td_ratio
        ``r = Ti/Td`` of the pid forms (> 0; inf: no integral action).
    filter_ratio
        ``N = Td/tf`` of the pd and pid forms (finite, > 0: the ideal derivative is
        improper). Not used by pidf, which chooses N in [2, 1000].

    Returns
    -------
    PIDGains
        The gains, the targets, the achieved crossover [rad/s], phase margin [deg] and
        gain margin measured by ``control.stability_margins``, ``stable``, ``met`` and a
        one-line ``message``. A negative plant gain gives negative controller gains.
    """
    import control

    num, den = siso(plant)
    wc = positive("crossover", crossover)
    pm = positive("phase_margin", phase_margin, upper=180.0)
    form = _form(form)
    r = positive("ti_td_ratio", ti_td_ratio, allow_inf=True)
    n = positive("filter_ratio", filter_ratio)
    p = _Plant(num, den)
    sign = -1.0 if p.gain < 0 else 1.0
    if sign < 0:
        p = _Plant(-num, den)

    w_design, need, note, reachable, lowered = _operating_point(p, wc, pm, form, r, n)
    if lowered and form in ("pid", "pidf"):  # the best reachable crossover, not the highest
        w_design, need, note = _best_reachable(p, control.tf(num, den), w_design, pm, form,
                                               r, n, sign, note)  # fmt: skip
    gains = _design(form, w_design, float(p.magnitude(w_design)), need, r, n)
    if sign < 0:
        gains = replace(gains, kp=-gains.kp, ki=-gains.ki, kd=-gains.kd)

    c = _verify(gains, control.tf(num, den))
    met = (
        reachable
        and c.stable
        and abs(c.crossover / wc - 1.0) <= _CROSSOVER_TOL
        and c.phase_margin >= pm - _PM_TOL
    )
    message = _message(c, met, reachable, note)
    return replace(
        gains,
        method="loop-shaping",
        target_crossover=wc,
        target_phase_margin=pm,
        crossover=c.crossover,
        phase_margin=c.phase_margin,
        gain_margin=c.gain_margin,
        stable=c.stable,
        met=met,
        message=message,
    )


class _Point(NamedTuple):
    w: float  # the crossover designed for [rad/s]
    theta: float  # the controller phase there [rad]
    note: str
    reachable: bool
    lowered: bool = False  # w is the highest crossover that meets the margin


def _best_reachable(
    p: _Plant,
    plant_tf: Any,
    w_top: float,
    pm: float,
    form: str,
    r: float,
    n: float,
    sign: float,
    note: str,
) -> tuple[float, float, str]:
    """The crossover, controller phase and note of the best design when the target
    crossover is out of reach: among crossovers in ``[w_top/100, w_top]`` (``w_top`` the
    highest that meets the margin), the designs that meet the phase margin with a stable
    loop crossing 0 dB once, the one whose step settles fastest (2 % band, on a horizon
    of the slowest pole). The highest crossover alone is no good choice: there the form
    needs its largest lead, which can leave a tiny integral gain (a step that sags and
    creeps for minutes) and a loop gain that dips back through 0 dB."""
    from cosim.servo.analysis import _time_grid, step_metrics

    th_lo, th_hi = _lead_range(form, r, n)
    th_best = math.radians(_PI_FALLBACK_LAG) if form == "pi" else th_hi
    best: tuple[float, float, float] | None = None  # (settling, w, theta)
    for w in w_top * np.logspace(0.0, -2.0, 25):
        need = math.radians(-180.0 + pm) - float(p.phase(w))
        theta = min(max(need, th_lo), th_best)
        if need > th_best + 1e-9:
            continue
        gains = _design(form, float(w), float(p.magnitude(w)), theta, r, n)
        if sign < 0:
            gains = replace(gains, kp=-gains.kp, ki=-gains.ki, kd=-gains.kd)
        c = _verify(gains, plant_tf)
        if not c.stable or c.crossings != 1 or c.phase_margin < pm - _PM_TOL:
            continue
        import control

        closed = control.feedback(continuous_pid(gains) * plant_tf, 1)
        poles = np.asarray(closed.poles(), dtype=np.complex128)
        settling = step_metrics(closed, _time_grid(poles, 0.0, max_samples=20_001)).settling_time
        if math.isfinite(settling) and (best is None or settling < best[0]):
            best = (settling, float(w), theta)
    if best is None:  # nothing better found: the highest reachable crossover, as before
        need = math.radians(-180.0 + pm) - float(p.phase(w_top))
        return w_top, min(max(need, th_lo), th_best), note
    settling, w, theta = best
    head = note.split(f"; {pm:g} deg is met", 1)[0]
    return (
        w,
        theta,
        (
            f"{head}; {pm:g} deg is met at crossovers up to {w_top:.4g} rad/s, and this design "
            f"uses {w:.4g} rad/s, where the step settles fastest ({settling:.3g} s) with one "
            "gain crossover"
        ),
    )


def _operating_point(p: _Plant, wc: float, pm: float, form: str, r: float, n: float) -> _Point:
    """Where to design and with which controller phase (the module docstring's rules)."""
    th_lo, th_hi = _lead_range(form, r, n)
    # the best PI keeps some integral action (its zero a decade below crossover)
    th_best = math.radians(_PI_FALLBACK_LAG) if form == "pi" else th_hi
    need = math.radians(-180.0 + pm) - p.phase(wc)
    if need < th_lo:
        excess = math.degrees(th_lo - need)
        note = (
            f"the plant has {excess:.1f} deg more phase at {wc:.4g} rad/s than the target "
            f"needs and a {form.upper()} controller cannot add that lag: the phase margin "
            "is larger than asked"
        )
        return _Point(wc, th_lo, note, True)
    if need <= th_hi + 1e-12:
        return _Point(wc, min(need, th_hi), "", True)

    # not reachable at wc: the highest crossover in the search range where it is
    def best_pm(w: Any) -> Any:
        return 180.0 + np.degrees(p.phase(w) + th_best)

    head = (
        f"target not reachable: a {form.upper()} controller gives at most "
        f"{float(best_pm(wc)):.1f} deg of phase margin at {wc:.4g} rad/s (the plant's phase "
        f"there is {math.degrees(p.phase(wc)):.1f} deg)"
    )
    grid = wc * np.logspace(0.0, -_SEARCH_DECADES, 60 * _SEARCH_DECADES + 1)
    ok = best_pm(grid) >= pm
    if not np.any(ok):
        note = (
            f"{head}, and no crossover down to {grid[-1]:.3g} rad/s gives {pm:g} deg; this "
            "design has the largest phase margin the form gives at the target crossover"
        )
        return _Point(wc, th_best, note, False)
    from scipy.optimize import brentq

    i = int(np.argmax(ok))
    w = wc if i == 0 else float(brentq(lambda x: float(best_pm(x)) - pm, grid[i], grid[i - 1],
                                       xtol=1e-12 * wc))  # fmt: skip
    note = f"{head}; {pm:g} deg is met at the lower crossover {w:.4g} rad/s, which this design uses"
    return _Point(w, th_best, note, False, True)


def _message(c: _Check, met: bool, reachable: bool, note: str) -> str:
    achieved = f"crossover {c.crossover:.4g} rad/s, phase margin {c.phase_margin:.1f} deg"
    if c.crossings > 1:  # |L| dips back through 0 dB: the step can sag and creep
        achieved += f" (the loop crosses 0 dB {c.crossings} times)"
    if not c.stable:
        return f"the closed loop is unstable ({achieved}); {note or 'check the plant'}"
    if met:
        return f"met: {achieved}" + (f"; {note}" if note else "")
    if not reachable:
        return f"{note}: {achieved}"
    return f"not met: {achieved}" + (f"; {note}" if note else "")


# --------------------------------------------------------------------------- Ziegler-Nichols


class UltimateGain(NamedTuple):
    """The ultimate gain ``ku``, frequency ``wu`` [rad/s] and period ``tu`` [s]."""

    ku: float
    wu: float
    tu: float


def ultimate_gain(plant: TransferFunction | Any) -> UltimateGain:
    """The gain at which the proportional loop ``k·P`` becomes marginally stable.

    Raises
    ------
    InputError
        ``Ziegler-Nichols does not apply: ...`` when the phase of P never reaches -180°
        (no finite ultimate gain), or the proportional loop is not stable just below it.
    """
    import control

    num, den = siso(plant)
    p = _Plant(num, den)
    text = format_tf((num, den))
    # Im P(jw) = 0  <=>  Im[num(jw)·den(-jw)] = 0 (real coefficients): a polynomial in w
    cn = num * (1j ** np.arange(num.size - 1, -1, -1))
    cd = den * ((-1j) ** np.arange(den.size - 1, -1, -1))
    prod = np.polymul(cn, cd)
    im = np.where(np.abs(prod.imag) > 1e-12 * np.max(np.abs(prod)), prod.imag, 0.0)
    im = np.trim_zeros(im, "f")
    if im.size == 0:
        raise InputError(
            f"Ziegler-Nichols does not apply: the phase of {text} is constant (0° or -180°) "
            "at every frequency, so there is no ultimate gain"
        )
    roots = np.roots(im)
    w = np.sort(roots.real[(np.abs(roots.imag) < 1e-9 * (1 + np.abs(roots))) & (roots.real > 0)])
    w = np.array([x for x in w if np.real(p.response(x)) < 0.0 and np.isfinite(p.magnitude(x))])
    if w.size == 0:
        raise InputError(
            f"Ziegler-Nichols does not apply: the phase of {text} never reaches -180°, so "
            "there is no ultimate gain"
        )
    wu = float(w[0])
    ku = float(1.0 / p.magnitude(wu))
    sys = control.tf(num, den)

    def stable(k: float) -> bool:
        poles = control.feedback(k * sys, 1).poles()
        return bool(np.max(poles.real) < 0.0)

    if not stable(0.99 * ku) or stable(1.01 * ku):
        raise InputError(
            f"Ziegler-Nichols does not apply: the proportional loop k·P of {text} does not "
            f"go from stable to unstable at the first -180° crossing (k = {ku:.4g} at "
            f"{wu:.4g} rad/s), so that k is not an ultimate gain"
        )
    return UltimateGain(ku, wu, 2.0 * math.pi / wu)


def ziegler_nichols(
    plant: TransferFunction | Any, form: str = "pid", *, filter_ratio: float = 10.0
) -> PIDGains:
    """Ziegler-Nichols ultimate-gain rules (P, PI, PID; the PID's derivative filtered with
    ``tf = Td/N``). Margins measured on ``plant`` by ``control``; see :func:`ultimate_gain`."""
    f = _form(form)
    if f not in ("p", "pi", "pid"):
        raise InputError(f"form: Ziegler-Nichols has rules for 'p', 'pi' and 'pid', got {form!r}")
    n = positive("filter_ratio", filter_ratio)
    u = ultimate_gain(plant)
    if f == "p":
        g = PIDGains(kp=0.5 * u.ku, form=f)
    elif f == "pi":
        kp = 0.45 * u.ku
        g = PIDGains(kp=kp, ki=kp / (u.tu / 1.2), form=f)
    else:
        kp, ti, td = 0.6 * u.ku, u.tu / 2.0, u.tu / 8.0
        g = PIDGains(kp=kp, ki=kp / ti, kd=kp * td, tf=td / n, form=f)
    g = replace(
        g,
        method="ziegler-nichols",
        message=f"Ziegler-Nichols: Ku = {u.ku:.4g} at wu = {u.wu:.4g} rad/s (Tu = {u.tu:.4g} s)",
    )
    return verify(g, plant)


# --------------------------------------------------------------------------- SIMC


def _tau_c(tau_c: float | None, theta: float) -> float:
    if tau_c is None:
        if theta == 0.0:
            raise InputError(
                "tau_c: SIMC's default tau_c = theta needs a delay; without one give the "
                "desired closed-loop time constant tau_c [s]"
            )
        return theta
    return positive("tau_c", tau_c)


def _series_to_parallel(kc: float, ti: float, td: float, n: float, form: str) -> PIDGains:
    """``Kc (1 + 1/(τI s))(1 + τD s)`` -> kp, ki, kd (exact), tf = Td/N."""
    ki = kc / ti if math.isfinite(ti) else 0.0
    kp = kc * (1.0 + td / ti) if math.isfinite(ti) else kc
    kd = kc * td
    tf = (kd / kp) / n if kd > 0.0 and math.isfinite(n) else 0.0
    return PIDGains(kp=kp, ki=ki, kd=kd, tf=tf, form=form, method="simc")


def _with_delay(plant: TransferFunction, theta: float) -> TransferFunction:
    import control

    if theta == 0.0:
        return plant
    num, den = control.pade(theta, 8)
    return plant * control.tf(num, den)


def simc_integrating(
    k: float,
    theta: float = 0.0,
    *,
    tau_c: float | None = None,
    tau2: float = 0.0,
    form: str = "pid",
    filter_ratio: float = 10.0,
) -> PIDGains:
    """SIMC for ``k·e^{−θs}/(s(τ2 s + 1))`` (``τ2 = 0``: the pure integrating process).

    ``form``: ``"pi"`` (the lag counted as delay), ``"pid"`` (``τD = τ2``) or ``"pd"``
    (``τI = ∞``). Margins are measured with ``control`` on the process, the delay as an
    8th-order Padé approximation.
    """
    import control

    if isinstance(k, bool) or not isinstance(k, int | float) or not math.isfinite(k) or k == 0:
        raise InputError(f"k: must be a finite non-zero number, got {k!r}")
    th = nonnegative("theta", theta)
    t2 = nonnegative("tau2", tau2)
    f = _form(form)
    if f not in ("pi", "pid", "pd"):
        raise InputError(
            f"form: SIMC for integrating processes is 'pi', 'pid' or 'pd', got {form!r}"
        )
    n = positive("filter_ratio", filter_ratio)
    if f == "pi":
        th_eff = th + t2
        tc = _tau_c(tau_c, th_eff)
        kc, ti, td = 1.0 / (k * (tc + th_eff)), 4.0 * (tc + th_eff), 0.0
    else:
        if f == "pid" and t2 == 0.0:
            raise InputError("tau2: SIMC's PID for an integrating process needs the lag tau2 > 0")
        tc = _tau_c(tau_c, th)
        kc, td = 1.0 / (k * (tc + th)), t2
        ti = 4.0 * (tc + th) if f == "pid" else math.inf
    g = _series_to_parallel(kc, ti, td, n, f)
    plant = control.tf([k], np.polymul([1.0, 0.0], [t2, 1.0]) if t2 > 0 else [1.0, 0.0])
    g = replace(g, message=f"SIMC: tau_c = {tc:.4g} s, theta = {th:.4g} s")
    return verify(g, _with_delay(plant, th))


def simc_double_integrating(
    k2: float,
    theta: float = 0.0,
    *,
    tau_c: float | None = None,
    form: str = "pid",
    filter_ratio: float = 10.0,
) -> PIDGains:
    """SIMC for ``k''·e^{−θs}/s²``: ``Kc = 1/(4k''(τc + θ)²)``, ``τI = τD = 4(τc + θ)``
    (``form="pd"``: ``τI = ∞``)."""
    import control

    if isinstance(k2, bool) or not isinstance(k2, int | float) or not math.isfinite(k2) or k2 == 0:
        raise InputError(f"k2: must be a finite non-zero number, got {k2!r}")
    th = nonnegative("theta", theta)
    f = _form(form)
    if f not in ("pid", "pd"):
        raise InputError(
            f"form: SIMC for a double integrating process is 'pid' or 'pd', got {form!r}"
        )
    n = positive("filter_ratio", filter_ratio)
    tc = _tau_c(tau_c, th)
    t = 4.0 * (tc + th)
    g = _series_to_parallel(1.0 / (k2 * t * (tc + th)), t if f == "pid" else math.inf, t, n, f)
    g = replace(g, message=f"SIMC: tau_c = {tc:.4g} s, theta = {th:.4g} s")
    return verify(g, _with_delay(control.tf([k2], [1.0, 0.0, 0.0]), th))


def simc_servo(
    J: float,
    b: float,
    K: float = 1.0,
    *,
    theta: float = 0.0,
    tau_c: float | None = None,
    form: str = "pid",
    filter_ratio: float = 10.0,
) -> PIDGains:
    """SIMC for the joint servo ``K·e^{−θs}/(s(J s + b))`` [rad/(N·m)]: the integrating
    process with the lag ``τ2 = J/b`` and ``k' = K/b``, or (b = 0) the double integrating
    process with ``k'' = K/J``."""
    j = positive("J", J)
    bb = nonnegative("b", b)
    if bb == 0.0:
        return simc_double_integrating(
            K / j, theta, tau_c=tau_c, form=form, filter_ratio=filter_ratio
        )
    return simc_integrating(
        K / bb, theta, tau_c=tau_c, tau2=j / bb, form=form, filter_ratio=filter_ratio
    )
