"""Loop analysis: step metrics, margins, the sampled loop at the diagram's dt, robustness.

Step metrics (:class:`StepMetrics`, MATLAB ``stepinfo``'s definitions, measured from the
step time and relative to the value before the step, ``z = (y − y0)/(y_final − y0)``):

* rise time: from ``z = 0.1`` to ``z = 0.9`` (first crossings);
* settling time: from the step until ``|z − 1|`` stays within the band (2 %);
* overshoot: ``100·max(0, max z − 1)`` %, undershoot ``100·max(0, −min z)`` %;
* peak: ``y`` where ``z`` is largest, at the peak time (from the step);
* steady state: ``y_final`` (the closed loop's DC gain for a system, the last sample for a
  signal unless given).

:func:`response_metrics` measures a sampled signal ``(t, y)`` — a co-simulated run — and
:func:`step_metrics` a system's step response the same way. Crossing times are linearly
interpolated between samples (``interpolate=False``: the first sample at or past the
level, as ``control.step_info``).

Margins (:class:`LoopMargins`) are computed from the loop's frequency response, the factors
of the loop evaluated separately (``s = jω``, or ``z = e^{jωh}`` up to the Nyquist frequency
π/h for a sampled loop) on a log grid, crossings refined with ``brentq`` and peaks with a
bounded scalar search: gain crossover and phase margin, phase crossover and gain margin
(where several, the ones ``control.stability_margins`` would report: the phase margin of
smallest magnitude, the gain margin closest to 1), the sensitivity peak
``Ms = max |1/(1 + L)|``, the balanced disk margin ``α = 1/max |S − 1/2|`` with its gain
margin ``(2 + α)/(2 − α)`` and phase margin ``2·atan(α/2)`` (Seiler, Packard & Gahinet, "An
introduction to disk margins", IEEE Control Systems 2020; ``control.disk_margins`` with
skew 0), and the closed loop's bandwidth: the first frequency where ``|L/(1 + L)|`` drops
3 dB (to 70.79 %) below its DC value, as MATLAB's and python-control's ``bandwidth``.

The sampled loop (:func:`evaluate` with ``dt``): the plant discretised with a zero-order
hold (``control.sample_system(P, h, 'zoh')``: the servo's input is held over each
communication step) in closed loop with the discrete PID of docs/servo.md
(:func:`~cosim.servo.pid.discrete_pid`), which, as the PID block under the Gauss–Seidel
scheme, computes ``u_k`` from ``y_k`` with no extra delay. Its step metrics are measured
on the samples ``y_k`` (what a co-simulation records at its ticks), its margins on the
unit circle. A :class:`ServoDesign` always carries both loops.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from cosim.errors import InputError
from cosim.servo._checks import siso
from cosim.servo.pid import PIDGains, continuous_pid, discrete_pid

if TYPE_CHECKING:
    from control import TransferFunction

    from cosim.robot.model import ArmModel
    from cosim.servo.plant import ServoParams

Array = NDArray[np.float64]

__all__ = [
    "LoopMargins",
    "LoopReport",
    "Robustness",
    "RobustnessCase",
    "ServoDesign",
    "StepMetrics",
    "evaluate",
    "inertia_samples",
    "load_robustness",
    "loop_margins",
    "response_metrics",
    "robustness",
    "step_metrics",
]

_NAN = math.nan
#: a response this many step sizes away from its final value has diverged
DIVERGED = 100.0


# --------------------------------------------------------------------------- step metrics


@dataclass(frozen=True)
class StepMetrics:
    """Step-response metrics (see the module docstring); times in s from the step.

    ``rise_start``/``rise_end`` are the times (from the step) of the 10 % and 90 %
    crossings, ``band`` the settling band (0.02), ``y0`` the value before the step and
    ``t_step`` the step's time on the signal's own time axis. ``horizon`` is how long
    after the step the response was measured: a nan ``settling_time`` means "not settled
    within ``horizon``". ``diverged_at`` (nan unless) is the time from the step when the
    response left ``DIVERGED`` times the step's size from its final value: an unstable
    run, whose other metrics mean nothing.
    """

    rise_time: float
    settling_time: float
    overshoot: float
    undershoot: float
    peak: float
    peak_time: float
    steady_state: float
    rise_start: float = _NAN
    rise_end: float = _NAN
    band: float = 0.02
    y0: float = 0.0
    t_step: float = 0.0
    horizon: float = _NAN
    diverged_at: float = _NAN

    @staticmethod
    def undefined(band: float = 0.02) -> StepMetrics:
        """All nan: the metrics of an unstable loop."""
        return StepMetrics(_NAN, _NAN, _NAN, _NAN, _NAN, _NAN, _NAN, band=band)


def _crossing(t: Array, z: Array, level: float, interpolate: bool) -> float:
    """First time ``z`` reaches ``level`` (from below), nan if never."""
    idx = np.flatnonzero(z >= level)
    if idx.size == 0:
        return _NAN
    i = int(idx[0])
    if i == 0 or not interpolate:
        return float(t[i])
    z0, z1 = z[i - 1], z[i]
    return float(t[i - 1] + (level - z0) / (z1 - z0) * (t[i] - t[i - 1]))


def response_metrics(
    t: ArrayLike,
    y: ArrayLike,
    *,
    t_step: float | None = None,
    y0: float | None = None,
    final: float | None = None,
    band: float = 0.02,
    interpolate: bool = True,
) -> StepMetrics:
    """Step metrics of a sampled signal (a co-simulated step response).

    Parameters
    ----------
    t, y
        (N,) increasing times [s] and the response (one channel).
    t_step
        When the step was applied (default ``t[0]``); only samples at ``t >= t_step`` count.
    y0
        The value before the step (default: ``y`` at the last sample at or before
        ``t_step``).
    final
        The steady state (default the last sample).
    band
        Settling band as a fraction of the step (default 0.02).
    interpolate
        Interpolate crossing times linearly between samples.

    Raises
    ------
    InputError
        Shapes, non-finite values, fewer than 2 samples after the step, a response that
        does not move (``final == y0``).
    """
    ta = np.asarray(t, dtype=np.float64)
    ya = np.asarray(y, dtype=np.float64)
    if ta.ndim != 1 or ya.shape != ta.shape:
        raise InputError(f"t, y: expected two (N,) arrays, got shapes {ta.shape} and {ya.shape}")
    if not (np.all(np.isfinite(ta)) and np.all(np.isfinite(ya))):
        raise InputError("t, y: must be finite (no nan or inf)")
    if ta.size > 1 and np.any(np.diff(ta) <= 0.0):
        raise InputError("t: must be strictly increasing")
    if not (0.0 < band < 1.0):
        raise InputError(f"band: must be in (0, 1), got {band!r}")
    ts = float(ta[0]) if t_step is None else float(t_step)
    before = np.flatnonzero(ta <= ts)
    start = int(before[-1]) if before.size else 0
    v0 = float(ya[start]) if y0 is None else float(y0)
    after = ta >= ts
    tt, yy = ta[after] - ts, ya[after]
    if tt.size < 2:
        raise InputError(f"t_step: fewer than 2 samples at or after t_step = {ts:g} s")
    yf = float(yy[-1]) if final is None else float(final)
    delta = yf - v0
    if not math.isfinite(delta) or delta == 0.0:
        raise InputError(f"y: the response does not move (final {yf:g} = initial {v0:g})")
    z = (yy - v0) / delta
    far = np.flatnonzero(np.abs(z - 1.0) > DIVERGED)
    diverged = float(tt[far[0]]) if far.size and final is not None else _NAN
    r10 = _crossing(tt, z, 0.1, interpolate)
    r90 = _crossing(tt, z, 0.9, interpolate)
    outside = np.flatnonzero(np.abs(z - 1.0) > band)
    if outside.size == 0:
        settling = 0.0
    elif outside[-1] == z.size - 1:
        settling = _NAN
    else:
        i = int(outside[-1])
        settling = float(tt[i + 1])
        if interpolate:
            # where |z - 1| comes back to the band between samples i (out) and i + 1 (in)
            edge = 1.0 + band if z[i] > 1.0 else 1.0 - band
            settling = float(tt[i] + (edge - z[i]) / (z[i + 1] - z[i]) * (tt[i + 1] - tt[i]))
    k = int(np.argmax(z))
    return StepMetrics(
        rise_time=r90 - r10,
        settling_time=settling,
        overshoot=100.0 * max(0.0, float(z[k]) - 1.0),
        undershoot=100.0 * max(0.0, -float(np.min(z))),
        peak=float(yy[k]),
        peak_time=float(tt[k]),
        steady_state=yf,
        rise_start=r10,
        rise_end=r90,
        band=band,
        y0=v0,
        t_step=ts,
        horizon=float(tt[-1]),
        diverged_at=diverged,
    )


def _poles(sys: Any) -> Array:
    return np.asarray(sys.poles(), dtype=np.complex128)


def _is_stable(poles: Array, dt: float) -> bool:
    if poles.size == 0:
        return True
    if dt:
        return bool(np.max(np.abs(poles)) < 1.0 - 1e-12)
    return bool(np.max(poles.real) < -1e-9 * max(1.0, float(np.max(np.abs(poles)))))


def _decay_rates(poles: Array, dt: float) -> Array:
    """Decay rate σ [1/s] of each pole (continuous: −Re p; discrete: −ln|z|/h)."""
    if dt:
        mag = np.maximum(np.abs(poles), 1e-300)
        return -np.log(mag) / dt
    return -poles.real


def step_metrics(
    sys: Any,
    t: ArrayLike | None = None,
    *,
    band: float = 0.02,
    interpolate: bool = True,
) -> StepMetrics:
    """Step metrics of a (closed-loop) SISO system's unit-step response, continuous or
    discrete; the steady state is its DC gain. All nan when the system is unstable.

    ``t`` is the time grid (default: long enough for the slowest pole to decay by e⁻⁸;
    for a discrete system every sample).
    """
    import control

    dt = float(sys.dt) if sys.isdtime(strict=True) else 0.0
    poles = _poles(sys)
    if not _is_stable(poles, dt):
        return StepMetrics.undefined(band)
    grid = _time_grid(poles, dt) if t is None else np.asarray(t, dtype=np.float64)
    resp = control.step_response(sys, grid)
    y = np.asarray(resp.outputs, dtype=np.float64).reshape(-1)
    final = float(np.real(sys.dcgain()))
    return response_metrics(resp.time, y, final=final, band=band, interpolate=interpolate)


def _time_grid(poles: Array, dt: float, points: int = 5001, max_samples: int = 400_000) -> Array:
    """A step-response horizon long enough for the slowest pole to decay by e⁻⁸ (at most
    10⁶ time constants of the fastest), so that a slow tail (a small integral gain) shows
    in the settling time instead of being cut off: ``points`` uniform times, more (at the
    resolution of ``points`` over 10⁴ fastest time constants, at most ``max_samples``) when
    the horizon is longer than that, or every sample of a discrete system (at most
    ``max_samples``)."""
    sigma = _decay_rates(poles, dt)
    sigma = sigma[sigma > 0.0]
    fast = float(np.max(sigma)) if sigma.size else 1.0
    t_end = 8.0 / float(np.min(sigma)) if sigma.size else 10.0
    t_end = min(t_end, 1e6 / fast)
    if dt:
        n = int(min(math.ceil(t_end / dt), max_samples))
        return np.arange(n + 1) * dt
    n = int(min(max(points, math.ceil(points * t_end * fast / 1e4)), max_samples))
    return np.linspace(0.0, t_end, n)


# --------------------------------------------------------------------------- frequency domain


class _Freq:
    """Frequency response of a product of SISO transfer functions (evaluated per factor)."""

    def __init__(self, factors: Sequence[Any]):
        self.parts: list[tuple[Array, Array]] = []
        dts = set()
        for f in factors:
            self.parts.append(
                (
                    np.asarray(f.num[0][0], dtype=np.float64),
                    np.asarray(f.den[0][0], dtype=np.float64),
                )
            )
            dts.add(float(f.dt) if f.isdtime(strict=True) else 0.0)
        if len(dts) != 1:
            raise InputError(f"loop: the factors have different sample times {sorted(dts)}")
        self.dt = dts.pop()
        roots = np.concatenate([np.concatenate([np.roots(n), np.roots(d)]) for n, d in self.parts])
        if self.dt:
            roots = roots[np.abs(roots) > 1e-12]
            freqs = np.abs(np.log(roots.astype(np.complex128))) / self.dt
        else:
            freqs = np.abs(roots)
        freqs = freqs[(freqs > 1e-12) & np.isfinite(freqs)]
        self.nyquist = math.pi / self.dt if self.dt else math.inf
        lo = float(np.min(freqs)) / 1e3 if freqs.size else 1e-3
        hi = float(np.max(freqs)) * 1e3 if freqs.size else 1e3
        if self.dt:
            hi = self.nyquist
            lo = min(lo, hi * 1e-6)
        for _ in range(10):  # extend until |L| > 1 below the grid (integrators, low gains)
            if abs(self(lo)) > 1.0 or lo < 1e-12:
                break
            lo /= 100.0
        if not self.dt:
            for _ in range(10):
                if abs(self(hi)) < 1.0:
                    break
                hi *= 100.0
        self.lo, self.hi = lo, hi

    def __call__(self, w: Any) -> Any:
        w = np.asarray(w, dtype=np.float64)
        x = np.exp(1j * w * self.dt) if self.dt else 1j * w
        out = np.ones(np.shape(w), dtype=np.complex128)
        for n, d in self.parts:
            out = out * (np.polyval(n, x) / np.polyval(d, x))
        return out

    def grid(self, points: int = 3000) -> Array:
        w = np.logspace(math.log10(self.lo), math.log10(self.hi), points)
        if self.dt:
            w[-1] = self.nyquist
        return w


@dataclass(frozen=True)
class LoopMargins:
    """Margins of a loop ``L`` (see the module docstring). Frequencies in rad/s.

    ``gain_margin`` is a ratio (inf: the phase never crosses −180°), ``gain_margin_db`` its
    dB value; ``phase_margin`` [deg] at ``crossover`` (nan: no gain crossover); ``Ms`` at
    ``Ms_frequency``; ``disk_margin`` α with ``disk_gain_margin`` (ratio) and
    ``disk_phase_margin`` [deg]; ``bandwidth`` of the closed loop ``L/(1 + L)`` (inf when
    it does not drop by 3 dB below the Nyquist frequency of a sampled loop).
    """

    gain_margin: float
    phase_crossover: float
    phase_margin: float
    crossover: float
    Ms: float
    Ms_frequency: float
    disk_margin: float
    disk_gain_margin: float
    disk_phase_margin: float
    bandwidth: float
    crossovers: tuple[float, ...] = ()
    phase_crossovers: tuple[float, ...] = ()
    gain_margins: tuple[float, ...] = ()  # 1/|L| at each phase crossover

    @property
    def gain_margin_db(self) -> float:
        """``20·log10(gain_margin)`` [dB]."""
        return _db(self.gain_margin)

    @property
    def gain_increase_margin(self) -> float:
        """The smallest gain margin above 1 (how much the gain may grow; inf: unbounded)."""
        return self._pick(lambda g: g > 1.0, min, math.inf)[0]

    @property
    def gain_increase_frequency(self) -> float:
        """The phase crossover [rad/s] of :attr:`gain_increase_margin` (nan: none)."""
        return self._pick(lambda g: g > 1.0, min, math.inf)[1]

    @property
    def gain_decrease_margin(self) -> float:
        """The largest gain margin below 1 (how far the gain may drop, a conditionally
        stable loop; 0: unbounded)."""
        return self._pick(lambda g: g < 1.0, max, 0.0)[0]

    @property
    def gain_decrease_frequency(self) -> float:
        """The phase crossover [rad/s] of :attr:`gain_decrease_margin` (nan: none)."""
        return self._pick(lambda g: g < 1.0, max, 0.0)[1]

    def _pick(self, keep: Any, best: Any, default: float) -> tuple[float, float]:
        cands = [(g, w) for g, w in zip(self.gain_margins, self.phase_crossovers, strict=True)
                 if keep(g)]  # fmt: skip
        return best(cands, key=lambda c: c[0]) if cands else (default, _NAN)


def _db(x: float) -> float:
    return 20.0 * math.log10(x) if x > 0 else -math.inf


def _roots_of(f: Any, w: Array) -> list[float]:
    """Refined roots of the real function ``f`` between sign changes on grid ``w``."""
    from scipy.optimize import brentq

    v = f(w)
    out = []
    for i in np.flatnonzero(np.sign(v[:-1]) * np.sign(v[1:]) < 0):
        a, b = float(w[i]), float(w[i + 1])
        out.append(float(brentq(f, a, b, xtol=1e-14 * b, rtol=1e-13)))
    out += [float(x) for x in w[v == 0.0]]
    return sorted(out)


def _peak(f: Any, w: Array) -> tuple[float, float]:
    """(max of f, its frequency) on grid ``w``, refined by a bounded search in log ω."""
    from scipy.optimize import minimize_scalar

    v = f(w)
    i = int(np.argmax(v))
    if i in (0, w.size - 1):
        return float(v[i]), float(w[i])
    lo, hi = math.log(w[i - 1]), math.log(w[i + 1])
    res = minimize_scalar(
        lambda u: -float(f(math.exp(u))),
        bounds=(lo, hi),
        method="bounded",
        options={"xatol": 1e-12},
    )
    if -res.fun > v[i]:
        return float(-res.fun), float(math.exp(res.x))
    return float(v[i]), float(w[i])


def loop_margins(loop: Any, *, factors: Sequence[Any] | None = None) -> LoopMargins:
    """Gain, phase, sensitivity and disk margins and the closed-loop bandwidth of ``loop``.

    Parameters
    ----------
    loop
        The loop transfer function L (continuous or discrete SISO ``control`` system);
        ignored when ``factors`` is given.
    factors
        L as a product of transfer functions (e.g. ``[C, P]``), evaluated separately for
        accuracy.
    """
    import control

    if factors is None:
        factors = [control.tf(loop)]
    fr = _Freq(factors)
    w = fr.grid()

    def mag_log(x: Any) -> Any:
        return np.log(np.abs(fr(x)))

    def imag_norm(x: Any) -> Any:  # Im L / |L|: crosses 0 on the real axis
        v = fr(x)
        return v.imag / np.abs(v)

    wc = _roots_of(mag_log, w)
    pms = [float(np.remainder(np.degrees(np.angle(fr(x))), 360.0) - 180.0) for x in wc]
    w180 = [x for x in _roots_of(imag_norm, w) if fr(x).real < 0.0]
    if (
        fr.dt
        and fr(fr.nyquist).real < 0.0
        and abs(fr(fr.nyquist).imag) < 1e-9 * abs(fr(fr.nyquist))
    ):  # a sampled loop is real (negative) at Nyquist
        w180.append(fr.nyquist)
    gms = [float(1.0 / abs(fr(x))) for x in w180]
    if gms:
        k = int(np.argmin(np.abs(np.log(gms))))
        gm, wpc = gms[k], w180[k]
    else:
        gm, wpc = math.inf, _NAN
    if pms:
        k = int(np.argmin(np.abs(pms)))
        pm, wgc = pms[k], wc[k]
    else:
        pm, wgc = math.inf, _NAN

    ms, wms = _peak(lambda x: np.abs(1.0 / (1.0 + fr(x))), w)
    dist, _ = _peak(lambda x: np.abs(1.0 / (1.0 + fr(x)) - 0.5), w)
    alpha = 1.0 / dist
    dgm = (2.0 + alpha) / (2.0 - alpha) if alpha < 2.0 else math.inf
    dpm = math.degrees(2.0 * math.atan(alpha / 2.0))

    def t_mag(x: Any) -> Any:
        v = fr(x)
        return np.abs(v / (1.0 + v))

    t0 = float(t_mag(fr.lo))
    bw_roots = _roots_of(lambda x: t_mag(x) - t0 * 10.0 ** (-3.0 / 20.0), w)  # 70.79 %
    bw = bw_roots[0] if bw_roots else math.inf
    return LoopMargins(
        gain_margin=gm,
        phase_crossover=wpc,
        phase_margin=pm,
        crossover=wgc,
        Ms=ms,
        Ms_frequency=wms,
        disk_margin=alpha,
        disk_gain_margin=dgm,
        disk_phase_margin=dpm,
        bandwidth=bw,
        crossovers=tuple(wc),
        phase_crossovers=tuple(w180),
        gain_margins=tuple(gms),
    )


# --------------------------------------------------------------------------- the design report


@dataclass(frozen=True, eq=False)
class LoopReport:
    """One closed loop (continuous or sampled): stability, margins, step metrics and the
    step response ``(t, y)`` they were measured on (time-major, the closed loop's output
    for a unit step of the reference)."""

    kind: str  # "continuous" or "sampled"
    dt: float  # 0 for continuous
    stable: bool
    poles: Array
    margins: LoopMargins
    step: StepMetrics
    t: Array = field(repr=False)
    y: Array = field(repr=False)
    loop: Any = field(repr=False)  # L(s) or L(z) as a control.TransferFunction
    factors: tuple[Any, ...] = field(repr=False, default=())  # (C, P): L = C·P


@dataclass(frozen=True, eq=False)
class ServoDesign:
    """PID gains with their continuous *and* sampled loops (:func:`evaluate`)."""

    gains: PIDGains
    plant: Any = field(repr=False)
    continuous: LoopReport
    sampled: LoopReport | None
    integrator: str = "forward"
    derivative: str = "backward"
    units: tuple[str, str] | None = None  # (plant input unit, output unit) for the gains

    def table(self) -> str:
        """A readable plain-text report."""
        return design_table(self)


def _closed_loop(C: Any, P: Any) -> Any:
    """The unity-feedback loop ``C·P/(1 + C·P)`` as a state-space system (the product
    realised factor by factor, not as one transfer function)."""
    import control

    return control.feedback(control.ss(C) * control.ss(P), 1)


def _loop_report(kind: str, C: Any, P: Any, dt: float, t: Array | None) -> LoopReport:
    import control

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        L = C * P
        closed = _closed_loop(C, P)
        poles = _poles(closed)
        stable = _is_stable(poles, dt)
        margins = loop_margins(L, factors=[C, P])
        if t is None:
            grid = _time_grid(poles, dt) if stable else _unstable_grid(margins, dt)
        else:
            grid = np.arange(math.floor(t[-1] / dt + 1e-9) + 1) * dt if dt else t
        resp = control.step_response(closed, grid)
        y = np.asarray(resp.outputs, dtype=np.float64).reshape(-1)
        tt = np.asarray(resp.time, dtype=np.float64)
    if stable:
        final = float(np.real(closed.dcgain()))
        step = response_metrics(tt, y, final=final)
    else:
        step = StepMetrics.undefined()
    return LoopReport(kind, dt, stable, poles, margins, step, tt, y, L, (C, P))


def _unstable_grid(m: LoopMargins, dt: float) -> Array:
    w = m.crossover if math.isfinite(m.crossover) else 1.0
    t_end = 10.0 * 2.0 * math.pi / w
    if dt:
        return np.arange(int(min(t_end / dt, 20_000)) + 1) * dt
    return np.linspace(0.0, t_end, 2001)


def evaluate(
    plant: TransferFunction | Any,
    gains: PIDGains,
    dt: float | None = 0.001,
    *,
    integrator: str = "forward",
    derivative: str = "backward",
    units: tuple[str, str] | None = None,
) -> ServoDesign:
    """The continuous loop ``C(s)·P(s)`` and the sampled loop ``C(z)·P_zoh(z)`` at ``dt``.

    Parameters
    ----------
    plant
        Continuous SISO plant (``control.TransferFunction``/``StateSpace`` or (num, den)).
    gains
        The PID gains.
    dt
        Sample period [s] of the sampled loop (the diagram's dt times the PID's rate);
        ``None``: continuous only.
    integrator, derivative
        The discrete PID's methods (docs/servo.md).
    units
        (input, output) units of the plant, e.g. ``("N m", "rad")``, for the table.

    Returns
    -------
    ServoDesign
        Both loops' stability, poles, margins and step metrics (the sampled step response
        on the same horizon as the continuous one).
    """
    import control

    num, den = siso(plant)
    P = control.tf(num, den)
    C = continuous_pid(gains)
    cont = _loop_report("continuous", C, P, 0.0, None)
    sampled = None
    if dt is not None:
        h = float(dt)
        Cd = discrete_pid(gains, h, integrator=integrator, derivative=derivative)  # type: ignore[arg-type]
        Pd = control.sample_system(P, h, "zoh")
        horizon = cont.t if cont.stable else None
        sampled = _loop_report("sampled", Cd, Pd, h, horizon)
    return ServoDesign(gains, P, cont, sampled, integrator, derivative, units)


# --------------------------------------------------------------------------- text


def _fmt(x: float, spec: str = ".4g") -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return format(x, spec)


def _gain_units(units: tuple[str, str] | None) -> tuple[str, str, str]:
    if units is None:
        return "", "", ""
    u, y = units
    return f" {u}/{y}", f" {u}/({y} s)", f" {u} s/{y}"


def design_table(d: ServoDesign) -> str:
    """The text of :meth:`ServoDesign.table`."""
    g = d.gains
    up, ui, ud = _gain_units(d.units)
    lines = [
        f"gains ({g.form.upper()}, {g.method}): kp = {_fmt(g.kp)}{up}, ki = {_fmt(g.ki)}{ui}, "
        f"kd = {_fmt(g.kd)}{ud}, tf = {_fmt(g.tf)} s",
    ]
    if math.isfinite(g.target_crossover):
        verdict = "met" if g.met else "NOT met"
        lines.append(
            f"target: crossover {_fmt(g.target_crossover)} rad/s "
            f"({_fmt(g.target_crossover / (2 * math.pi))} Hz), phase margin >= "
            f"{_fmt(g.target_phase_margin, '.3g')} deg: {verdict}"
        )
    if g.message:
        lines.append(f"design: {g.message}")
    loops = [d.continuous] + ([d.sampled] if d.sampled is not None else [])
    heads = ["continuous"] + (
        [f"sampled (dt = {_fmt(d.sampled.dt * 1e3, '.4g')} ms)"] if d.sampled is not None else []
    )
    rows: list[list[str]] = [["", *heads]]

    def row(name: str, fn: Any) -> None:
        rows.append([name, *(fn(lp) for lp in loops)])

    row("closed loop", lambda lp: "stable" if lp.stable else "UNSTABLE")
    row("crossover [rad/s]", lambda lp: _fmt(lp.margins.crossover))
    row("phase margin [deg]", lambda lp: _fmt(lp.margins.phase_margin, ".3g"))
    row("gain margin, increase [dB]", lambda lp: _fmt(_db(lp.margins.gain_increase_margin), ".3g"))
    row("gain margin, decrease [dB]", lambda lp: _fmt(_db(lp.margins.gain_decrease_margin), ".3g"))
    row("Ms (sensitivity peak)", lambda lp: _fmt(lp.margins.Ms, ".3g"))
    row("disk margin alpha", lambda lp: _fmt(lp.margins.disk_margin, ".3g"))
    row("bandwidth -3 dB [rad/s]", lambda lp: _fmt(lp.margins.bandwidth))
    row("rise time 10-90% [s]", lambda lp: _fmt(lp.step.rise_time))
    row("gain crossovers", _crossings)
    row("settling time 2% [s]", _settling)
    row("overshoot [%]", lambda lp: _fmt(lp.step.overshoot, ".3g"))
    row("peak (at t [s])", lambda lp: f"{_fmt(lp.step.peak)} ({_fmt(lp.step.peak_time)})")
    row("steady state", lambda lp: _fmt(lp.step.steady_state))
    if d.sampled is not None:
        lines.append(
            f"discrete PID: integrator {d.integrator}, derivative {d.derivative}; plant "
            "under zero-order hold"
        )
    lines.append(aligned(rows))
    return "\n".join(lines)


def _crossings(lp: LoopReport) -> str:
    """How many times |L| crosses 0 dB; more than one is flagged: the loop's gain dips
    back below 1 (or rises above it again), and the step can sag or creep."""
    n = len(lp.margins.crossovers)
    return f"{n} (SEVERAL)" if n > 1 else str(n)


def _settling(lp: LoopReport) -> str:
    s = lp.step
    if lp.stable and math.isnan(s.settling_time) and math.isfinite(s.horizon):
        return f"not within {_fmt(s.horizon, '.3g')}"
    return _fmt(s.settling_time)


def aligned(rows: Sequence[Sequence[str]]) -> str:
    """Rows of cells as text columns two spaces apart: the first column left-aligned
    (the row names), the others right-aligned (the values)."""
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    return "\n".join(
        "  ".join(
            v.rjust(w) if i else v.ljust(w) for i, (v, w) in enumerate(zip(r, widths, strict=True))
        )
        for r in rows
    )


# --------------------------------------------------------------------------- robustness


@dataclass(frozen=True)
class RobustnessCase:
    """One load case: the link inertia and the loop's margins (continuous; sampled when a
    dt was given)."""

    load: float
    stable: bool
    crossover: float
    phase_margin: float
    gain_margin: float
    Ms: float
    sampled_stable: bool | None = None
    sampled_phase_margin: float = _NAN
    sampled_Ms: float = _NAN  # noqa: N815 (the field symbol Ms)


@dataclass(frozen=True)
class Robustness:
    """Margins over a set of load cases and the worst of each."""

    cases: tuple[RobustnessCase, ...]

    @property
    def all_stable(self) -> bool:
        """Every case stable (continuous and, if computed, sampled)."""
        return all(c.stable and c.sampled_stable is not False for c in self.cases)

    @property
    def worst_phase_margin(self) -> RobustnessCase:
        """The case of smallest phase margin (sampled when computed)."""
        return min(self.cases, key=_worst_pm)

    @property
    def worst_Ms(self) -> RobustnessCase:
        """The case of largest sensitivity peak (sampled when computed)."""
        return max(self.cases, key=_worst_ms)

    @property
    def worst_gain_margin(self) -> RobustnessCase:
        """The case whose gain margin is closest to 1 (0 dB)."""
        return min(
            self.cases, key=lambda c: abs(math.log(c.gain_margin)) if c.gain_margin > 0 else 0.0
        )

    def table(self) -> str:
        """One row per case, the worst cases marked."""
        sampled = any(c.sampled_stable is not None for c in self.cases)
        head = (
            f"{'load [kg m^2]':>14} {'stable':>6} {'wc [rad/s]':>10} {'PM [deg]':>8} "
            f"{'GM [dB]':>8} {'Ms':>6}"
        )
        if sampled:
            head += f" {'sampled PM':>10} {'sampled Ms':>10}"
        lines = [head]
        wp, wm = self.worst_phase_margin, self.worst_Ms
        for c in self.cases:
            line = (
                f"{c.load:>14.5g} {('yes' if c.stable else 'NO'):>6} {_fmt(c.crossover):>10} "
                f"{_fmt(c.phase_margin, '.3g'):>8} {_fmt(_db(c.gain_margin), '.3g'):>8} "
                f"{_fmt(c.Ms, '.3g'):>6}"
            )
            if sampled:
                line += (
                    f" {_fmt(c.sampled_phase_margin, '.3g'):>10} {_fmt(c.sampled_Ms, '.3g'):>10}"
                )
            marks = [m for m, w in (("worst PM", wp), ("worst Ms", wm)) if w is c]
            lines.append(line + ("  <- " + ", ".join(marks) if marks else ""))
        return "\n".join(lines)


def _worst_pm(c: RobustnessCase) -> float:
    pm = c.sampled_phase_margin if c.sampled_stable is not None else c.phase_margin
    ok = c.stable and c.sampled_stable is not False
    return pm if ok and math.isfinite(pm) else -math.inf


def _worst_ms(c: RobustnessCase) -> float:
    ms = c.sampled_Ms if c.sampled_stable is not None else c.Ms
    ok = c.stable and c.sampled_stable is not False
    return ms if ok else math.inf


def robustness(
    gains: PIDGains,
    plants: Sequence[Any],
    loads: Sequence[float],
    *,
    dt: float | None = None,
    integrator: str = "forward",
    derivative: str = "backward",
) -> Robustness:
    """Margins of ``gains`` on each of ``plants`` (labelled by ``loads``)."""
    import control

    if len(plants) != len(loads) or not plants:
        raise InputError(
            f"plants, loads: expected two sequences of one length >= 1, got "
            f"{len(plants)} and {len(loads)}"
        )
    C = continuous_pid(gains)
    Cd: TransferFunction | None = None
    if dt is not None:
        Cd = discrete_pid(gains, dt, integrator=integrator, derivative=derivative)  # type: ignore[arg-type]
    cases = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for load, P in zip(loads, plants, strict=True):
            P = control.tf(P)
            poles = _poles(_closed_loop(C, P))
            m = loop_margins(None, factors=[C, P])
            kw: dict[str, Any] = {}
            if Cd is not None:
                Pd = control.sample_system(P, dt, "zoh")
                pd_ = _poles(_closed_loop(Cd, Pd))
                md = loop_margins(None, factors=[Cd, Pd])
                kw = {
                    "sampled_stable": _is_stable(pd_, float(dt)),  # type: ignore[arg-type]
                    "sampled_phase_margin": md.phase_margin,
                    "sampled_Ms": md.Ms,
                }
            cases.append(
                RobustnessCase(
                    float(load),
                    _is_stable(poles, 0.0),
                    m.crossover,
                    m.phase_margin,
                    m.gain_margin,
                    m.Ms,
                    **kw,
                )
            )
    return Robustness(tuple(cases))


def inertia_samples(
    model: ArmModel | Any, joint: int, n: int, *, seed: int, q_range: float = math.pi
) -> Array:
    """``M_jj`` [kg·m²] of joint ``joint`` at ``n`` seeded random configurations, uniform
    within the joint limits clipped to ``±q_range``."""
    from cosim.robot.dynamics import mass_matrix
    from cosim.servo.plant import _model

    m = _model(model)
    j = m.joint_index(joint)
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise InputError(f"n: expected an integer >= 1, got {n!r}")
    rng = np.random.default_rng(seed)
    lo = np.maximum(m.q_min, -q_range)
    hi = np.minimum(m.q_max, q_range)
    q = rng.uniform(lo, hi, size=(n, m.n))
    return np.asarray(mass_matrix(m, q, motors=False)[:, j, j], dtype=np.float64)


def load_robustness(
    gains: PIDGains,
    model: ArmModel | Any,
    joint: int,
    loads: ArrayLike,
    *,
    params: ServoParams | None = None,
    torque_loop: bool = False,
    dt: float | None = None,
    integrator: str = "forward",
    derivative: str = "backward",
) -> Robustness:
    """:func:`robustness` of a joint's PID over link inertias ``loads`` [kg·m²] (e.g. a
    range around the nominal ``M_jj``, or :func:`inertia_samples`), each plant
    :func:`~cosim.servo.plant.joint_plant` with ``load_inertia=load``."""
    from cosim.servo.plant import _model, from_arm, joint_plant

    # the arm and its servo parameters once, not once per load
    m = _model(model)
    p = from_arm(m) if params is None else params
    values = np.atleast_1d(np.asarray(loads, dtype=np.float64))
    plants = [
        joint_plant(m, joint, params=p, load_inertia=float(v), torque_loop=torque_loop)
        for v in values
    ]
    return robustness(
        gains, plants, list(values), dt=dt, integrator=integrator, derivative=derivative
    )
