"""Single moves between two joint configurations: quintic, cubic, trapezoid (LSPB), S-curve.

Every move is **synchronised**: one duration ``T`` for all joints. A rest-to-rest move is
``q(t) = q0 + h * s(t / T)`` with ``h = qf - q0`` and one normalised profile ``s`` shared
by every joint, so the joint-space path is the straight segment from ``q0`` to ``qf``.

Automatic timing (``duration=None``, ``limits=...``): the shortest ``T`` for which every
joint stays within its limits. With the closed-form peaks of the normalised profile,
``max|s'| = sigma_v`` and ``max|s''| = sigma_a``, joint ``j`` needs::

    T >= sigma_v |h_j| / qd_max_j        and        T >= sqrt(sigma_a |h_j| / qdd_max_j)

and ``T`` is the largest of these bounds: the limiting joint meets its limit exactly, the
others are stretched to the same ``T`` and stay below theirs.

=============  ====================================  ==========  ===============
profile        s(u), u = t/T                         sigma_v     sigma_a
=============  ====================================  ==========  ===============
cubic          3u² - 2u³                             3/2         6 (a step at both ends)
quintic        10u³ - 15u⁴ + 6u⁵                     15/8        10/√3
trapezoid      parabolic blends of length βT         1/(1-β)     1/(β(1-β))
S-curve        jerk-limited blends (7 phases)        see scurve  see scurve
=============  ====================================  ==========  ===============
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from cosim.errors import InputError
from cosim.robot.trajectory._limits import (
    Limits,
    fraction,
    joint_vector,
    positive_duration,
    resolve_limits,
)
from cosim.robot.trajectory._pp import JointTrajectory

Array = NDArray[np.float64]

#: Closed-form peaks of the normalised rest-to-rest profiles: (max |s'|, max |s''|).
QUINTIC_PEAKS = (15.0 / 8.0, 10.0 / math.sqrt(3.0))
CUBIC_PEAKS = (1.5, 6.0)

#: Default blend fraction ``t_blend / T`` of a trapezoid or S-curve of given duration.
DEFAULT_BLEND = 1.0 / 3.0
#: Default S-curve smoothing ``t_jerk / t_blend`` when no jerk limit is given.
DEFAULT_SMOOTHING = 0.25

_REL = 1e-12  # relative slack when checking a given duration against the minimum


# ---------------------------------------------------------------------- polynomials


def hermite_quintic(
    q0: Array, qd0: Array, qdd0: Array, qf: Array, qdf: Array, qddf: Array, T: float | Array
) -> Array:
    """Coefficients ``(6, ...)`` (ascending powers of ``t``) of the quintic with the given
    position, velocity and acceleration at ``t = 0`` and ``t = T`` (arguments broadcast;
    ``(n,)`` vectors give ``(6, n)``)::

        c0 = q0,  c1 = qd0,  c2 = qdd0/2
        c3 = (20h - (8 qdf + 12 qd0) T - (3 qdd0 - qddf) T²) / (2T³)
        c4 = (-30h + (14 qdf + 16 qd0) T + (3 qdd0 - 2 qddf) T²) / (2T⁴)
        c5 = (12h - 6 (qdf + qd0) T + (qddf - qdd0) T²) / (2T⁵),   h = qf - q0
    """
    h = qf - q0
    c = np.empty((6, *np.shape(h)))
    c[0] = q0
    c[1] = qd0
    c[2] = 0.5 * qdd0
    c[3] = (20.0 * h - (8.0 * qdf + 12.0 * qd0) * T - (3.0 * qdd0 - qddf) * T**2) / (2.0 * T**3)
    c[4] = (-30.0 * h + (14.0 * qdf + 16.0 * qd0) * T + (3.0 * qdd0 - 2.0 * qddf) * T**2) / (
        2.0 * T**4
    )
    c[5] = (12.0 * h - 6.0 * (qdf + qd0) * T + (qddf - qdd0) * T**2) / (2.0 * T**5)
    return c


def hermite_cubic(q0: Array, qd0: Array, qf: Array, qdf: Array, T: float) -> Array:
    """Coefficients ``(4, n)`` of the cubic with the given position and velocity at both
    ends: ``c2 = (3h - (2 qd0 + qdf) T) / T²``, ``c3 = (-2h + (qd0 + qdf) T) / T³``."""
    h = qf - q0
    c = np.empty((4, q0.shape[0]))
    c[0] = q0
    c[1] = qd0
    c[2] = (3.0 * h - (2.0 * qd0 + qdf) * T) / T**2
    c[3] = (-2.0 * h + (qd0 + qdf) * T) / T**3
    return c


def _single(coefs: Array, T: float, kind: str) -> JointTrajectory:
    return JointTrajectory(np.array([0.0, T]), coefs[None], kind)


# ---------------------------------------------------------------------- timing helpers


def _bounds(h: Array, lim: Limits) -> tuple[float, float, float]:
    """The synchronised bounds ``max_j |h_j| / qd_max_j`` (A), ``... / qdd_max_j`` (B) and
    ``... / qddd_max_j`` (C)."""
    a = np.abs(h)
    return (
        float(np.max(a / lim.qd_max)),
        float(np.max(a / lim.qdd_max)),
        float(np.max(a / lim.qddd_max)),
    )


def _need_finite(h: Array, lim: Limits, *, acc: bool, jerk: bool = False) -> None:
    """Every moving joint needs a finite limit that bounds its time: ``qdd_max`` when
    ``acc`` (or ``qddd_max`` too when ``jerk``), else ``qd_max`` or ``qdd_max``."""
    moving = np.abs(h) > 0.0
    if acc:
        ok = np.isfinite(lim.qdd_max) | (jerk & np.isfinite(lim.qddd_max))
        what = "qdd_max or qddd_max" if jerk else "qdd_max"
    else:
        ok = np.isfinite(lim.qd_max) | np.isfinite(lim.qdd_max)
        what = "qd_max or qdd_max"
    bad = moving & ~ok
    if np.any(bad):
        j = int(np.flatnonzero(bad)[0])
        raise InputError(
            f"limits: joint {j + 1} moves but has no finite {what}, so no minimum time"
        )


def _shape_min_time(h: Array, lim: Limits, sigma_v: float, sigma_a: float) -> float:
    """Minimum ``T`` of a fixed normalised profile with peaks ``sigma_v``, ``sigma_a``."""
    A, B, _ = _bounds(h, lim)
    return max(sigma_v * A, math.sqrt(sigma_a * B))


def _check_given(T: float, T_min: float, what: str) -> None:
    if T_min * (1.0 - _REL) > T:
        raise InputError(
            f"duration: {T:.6g} s is shorter than the {T_min:.6g} s the limits allow for this"
            f" {what}; pass duration=None for the minimum time"
        )


def _boundary_vector(value: ArrayLike | None, name: str, n: int) -> Array:
    return np.zeros(n) if value is None else joint_vector(value, name, n)


def _check_boundary(value: Array, limit: Array, name: str, limit_name: str) -> None:
    bad = np.abs(value) > limit
    if np.any(bad):
        j = int(np.flatnonzero(bad)[0])
        raise InputError(
            f"{name}: joint {j + 1} value {value[j]:.6g} exceeds {limit_name} {limit[j]:.6g}"
        )


def _feasible(traj: JointTrajectory, lim: Limits) -> bool:
    v, a = traj.peaks()
    return bool(np.all(v <= lim.qd_max) and np.all(a <= lim.qdd_max))


def _min_time_search(build: Any, lim: Limits, T_lb: float) -> float:
    """Smallest ``T`` with ``build(T)`` inside the limits (exact peaks), for moves with
    given boundary velocities where no closed form exists: doubling from a lower bound,
    then bisection to 1e-12 relative."""
    T_hi = max(T_lb, 1e-9)
    T_lo = 0.0
    for _ in range(200):
        if _feasible(build(T_hi), lim):
            break
        T_lo, T_hi = T_hi, 2.0 * T_hi
    else:
        raise InputError(
            "limits: no duration satisfies them with these boundary velocities/accelerations"
        )
    while T_hi - T_lo > 1e-12 * T_hi:
        T_mid = 0.5 * (T_lo + T_hi)
        if _feasible(build(T_mid), lim):
            T_hi = T_mid
        else:
            T_lo = T_mid
    return T_hi


def _start(q0: ArrayLike, qf: ArrayLike) -> tuple[Array, Array]:
    a = joint_vector(q0, "q0")
    b = joint_vector(qf, "qf", a.shape[0])
    return a, b


def _timing(duration: Any, limits: Any, n: int) -> tuple[float | None, Limits | None]:
    lim = None if limits is None else resolve_limits(limits, n)
    if duration is None:
        if lim is None:
            raise InputError("duration: None needs limits= (an Arm, ArmModel, Limits or tuple)")
        return None, lim
    return positive_duration(duration), lim


# ---------------------------------------------------------------------- polynomials


def quintic(
    q0: ArrayLike,
    qf: ArrayLike,
    duration: float | None = 2.0,
    *,
    limits: Any = None,
    qd0: ArrayLike | None = None,
    qdf: ArrayLike | None = None,
    qdd0: ArrayLike | None = None,
    qddf: ArrayLike | None = None,
) -> JointTrajectory:
    """Quintic joint move: position, velocity and acceleration continuous and prescribed
    at both ends (rest-to-rest by default).

    Parameters
    ----------
    q0, qf : (n,) array
        Start and end configuration [rad].
    duration : float or None
        Move time [s]. ``None`` takes the minimum time allowed by ``limits``.
    limits : Arm, ArmModel, Limits or (qd_max, qdd_max) tuple, optional
        Required when ``duration`` is None; when both are given the duration is checked
        against the limits (InputError if too short).
    qd0, qdf, qdd0, qddf : (n,) array, optional
        Boundary velocities [rad/s] and accelerations [rad/s²] (default 0).

    Returns
    -------
    JointTrajectory
        One piece of degree 5, ``q(t) = sum_k c_k t^k`` with the coefficients of
        :func:`hermite_quintic`.

    Notes
    -----
    Rest to rest, ``s(u) = 10u³ - 15u⁴ + 6u⁵`` has ``max s' = 15/8`` (at u = 1/2) and
    ``max |s''| = 10/√3`` (at u = 1/2 ∓ √3/6), so the minimum time is
    ``T = max_j max(15/8 |h_j| / qd_max_j, sqrt(10/√3 |h_j| / qdd_max_j))``. With
    non-zero boundary velocities or accelerations there is no closed form; ``T`` is the
    smallest duration whose exact peaks (roots of the derivative polynomials) respect the
    limits, found by bisection to 1e-12 relative.
    """
    a, b = _start(q0, qf)
    n = a.shape[0]
    T, lim = _timing(duration, limits, n)
    v0 = _boundary_vector(qd0, "qd0", n)
    vf = _boundary_vector(qdf, "qdf", n)
    a0 = _boundary_vector(qdd0, "qdd0", n)
    af = _boundary_vector(qddf, "qddf", n)
    rest = not (v0.any() or vf.any() or a0.any() or af.any())

    def build(T_: float) -> JointTrajectory:
        return _single(hermite_quintic(a, v0, a0, b, vf, af, T_), T_, "quintic")

    if lim is not None:
        for val, name in ((v0, "qd0"), (vf, "qdf")):
            _check_boundary(val, lim.qd_max, name, "qd_max")
        for val, name in ((a0, "qdd0"), (af, "qddf")):
            _check_boundary(val, lim.qdd_max, name, "qdd_max")
    return _timed_polynomial(a, b, v0, vf, T, lim, build, rest, QUINTIC_PEAKS, 6, "quintic")


def cubic(
    q0: ArrayLike,
    qf: ArrayLike,
    duration: float | None = 2.0,
    *,
    limits: Any = None,
    qd0: ArrayLike | None = None,
    qdf: ArrayLike | None = None,
) -> JointTrajectory:
    """Cubic joint move: position and velocity prescribed at both ends (rest by default).

    The acceleration is linear in time and does *not* start or end at zero: a rest-to-rest
    cubic has acceleration steps of ``6 h / T²`` at both ends (compare :func:`quintic`).

    Parameters
    ----------
    q0, qf : (n,) array
    duration : float or None
        ``None``: minimum time, ``T = max_j max(3/2 |h_j| / qd_max_j, sqrt(6 |h_j| /
        qdd_max_j))`` rest to rest (bisection on the exact peaks otherwise).
    limits : see :func:`quintic`
    qd0, qdf : (n,) array, optional
        Boundary velocities (default 0).

    Returns
    -------
    JointTrajectory
        One piece of degree 3 (coefficients of :func:`hermite_cubic`).
    """
    a, b = _start(q0, qf)
    n = a.shape[0]
    T, lim = _timing(duration, limits, n)
    v0 = _boundary_vector(qd0, "qd0", n)
    vf = _boundary_vector(qdf, "qdf", n)

    def build(T_: float) -> JointTrajectory:
        return _single(hermite_cubic(a, v0, b, vf, T_), T_, "cubic")

    if lim is not None:
        _check_boundary(v0, lim.qd_max, "qd0", "qd_max")
        _check_boundary(vf, lim.qd_max, "qdf", "qd_max")
    rest = not (v0.any() or vf.any())
    return _timed_polynomial(a, b, v0, vf, T, lim, build, rest, CUBIC_PEAKS, 4, "cubic")


def _timed_polynomial(
    a: Array,
    b: Array,
    v0: Array,
    vf: Array,
    T: float | None,
    lim: Limits | None,
    build: Callable[[float], JointTrajectory],
    rest: bool,
    peaks: tuple[float, float],
    K: int,
    kind: str,
) -> JointTrajectory:
    """The timing shared by :func:`quintic` and :func:`cubic` (``build(T)`` makes the
    move of duration ``T``, ``K`` its number of coefficients).

    Rest to rest: the minimum time of the normalised profile with ``peaks`` (``T = None``)
    or a check of the given ``T`` against it, and a hold for a move of zero length. With
    boundary velocities or accelerations: the smallest feasible ``T`` by bisection on the
    exact peaks, or a feasibility check of the given one.
    """
    h = b - a
    if rest:
        if lim is not None:
            _need_finite(h, lim, acc=False)
            T_min = _shape_min_time(h, lim, *peaks)
            if T is None:
                T = T_min
            else:
                _check_given(T, T_min, kind)
        assert T is not None
        return _hold(a, K, kind) if T == 0.0 else build(T)
    if T is None:
        assert lim is not None
        _need_finite(np.maximum(np.abs(h), np.abs(v0) + np.abs(vf)), lim, acc=False)
        return build(_min_time_search(build, lim, _velocity_lower_bound(h, v0, vf, lim)))
    traj = build(T)
    if lim is not None and not _feasible(traj, lim):
        raise InputError(
            f"duration: {T:.6g} s exceeds the limits with these boundary conditions;"
            " pass duration=None for the minimum time"
        )
    return traj


def _velocity_lower_bound(h: Array, v0: Array, vf: Array, lim: Limits) -> float:
    """A duration no feasible move can beat: ``|h| <= qd_max T`` and
    ``|qdf - qd0| <= qdd_max T``."""
    return float(max(np.max(np.abs(h) / lim.qd_max), np.max(np.abs(vf - v0) / lim.qdd_max)))


def _hold(q: Array, K: int, kind: str) -> JointTrajectory:
    """A zero-duration trajectory that holds ``q`` (a move with nothing to move)."""
    c = np.zeros((1, K, q.shape[0]))
    c[0, 0] = q
    return JointTrajectory(np.zeros(2), c, kind)


# ---------------------------------------------------------------------- trapezoid, S-curve


def _phases(q0: Array, phases: list[tuple[float, Array, Array]], kind: str) -> JointTrajectory:
    """Integrate phases of constant jerk. Each phase is ``(duration, qdd_start, qddd)``;
    position and velocity are carried over, the acceleration at each phase start is
    given (a trapezoid's acceleration steps). Zero-length phases are dropped."""
    n = q0.shape[0]
    p = q0.copy()
    v = np.zeros(n)
    coefs = []
    breaks = [0.0]
    for d, acc, jerk in phases:
        if d <= 0.0:
            continue
        c = np.empty((4, n))
        c[0] = p
        c[1] = v
        c[2] = 0.5 * acc
        c[3] = jerk / 6.0
        coefs.append(c)
        p = p + v * d + 0.5 * acc * d**2 + jerk * d**3 / 6.0
        v = v + acc * d + 0.5 * jerk * d**2
        breaks.append(breaks[-1] + d)
    T = breaks[-1]
    return JointTrajectory(np.array(breaks), np.array(coefs), kind, np.array([0.0, T]))


def trapezoid(
    q0: ArrayLike,
    qf: ArrayLike,
    duration: float | None = 2.0,
    *,
    limits: Any = None,
    blend: float | None = None,
) -> JointTrajectory:
    """Trapezoidal velocity (LSPB: linear segment with parabolic blends), rest to rest.

    Three pieces of degree 2: constant acceleration ``a_j`` for ``t_b``, cruise at
    ``V_j = h_j / (T - t_b)`` and constant deceleration ``-a_j`` for ``t_b``, with
    ``a_j = V_j / t_b``. The velocity has kinks and the acceleration steps (``0 -> a_j``
    at 0, ``a_j -> 0`` at ``t_b``, ``0 -> -a_j`` at ``T - t_b``, ``-a_j -> 0`` at ``T``);
    ``breaks`` holds those times.

    Parameters
    ----------
    q0, qf : (n,) array
    duration : float or None
        ``None``: minimum time from ``limits``.
    limits : see :func:`quintic`. A moving joint needs a finite ``qdd_max``.
    blend : float, optional
        ``β = t_b / T`` in (0, 1/2] (1/2 is the triangular profile). Default: 1/3 for a
        given duration (cruise at 1.5 times the mean speed); for ``duration=None`` the
        time-optimal blend.

    Notes
    -----
    With ``A = max_j |h_j|/qd_max_j`` and ``B = max_j |h_j|/qdd_max_j`` every joint needs
    ``T - t_b >= A`` and ``t_b (T - t_b) >= B``. The shortest synchronised move is
    ``c = max(A, √B)``, ``t_b = B / c``, ``T = c + t_b``: the joint defining ``A`` cruises
    at its speed limit and the joint defining ``B`` blends at its acceleration limit
    (triangular, ``T = 2√B``, when ``√B >= A``). For a fixed ``β``:
    ``T = max(A / (1-β), sqrt(B / (β (1-β))))``.
    """
    a, b = _start(q0, qf)
    n = a.shape[0]
    T, lim = _timing(duration, limits, n)
    h = b - a
    if blend is not None:
        beta: float | None = fraction(blend, "blend")
    else:
        beta = DEFAULT_BLEND if T is not None else None
    if lim is not None:
        _need_finite(h, lim, acc=True)
        A, B, _ = _bounds(h, lim)
        if beta is None:
            c = max(A, math.sqrt(B))
            T_min, tb = (c + B / c, B / c) if c > 0.0 else (0.0, 0.0)
        else:
            T_min = max(A / (1.0 - beta), math.sqrt(B / (beta * (1.0 - beta))))
            tb = beta * T_min
        if T is None:
            T = T_min
        else:
            _check_given(T, T_min, "trapezoid")
            assert beta is not None
            tb = beta * T
    else:
        assert T is not None
        assert beta is not None
        tb = beta * T
    if T == 0.0:
        return _hold(a, 3, "trapezoid")
    V = h / (T - tb)
    acc = V / tb
    zero = np.zeros(n)
    return _phases(a, [(tb, acc, zero), (T - 2.0 * tb, zero, zero), (tb, -acc, zero)], "trapezoid")


def scurve_times(A: float, B: float, C: float, smoothing: float) -> tuple[float, float, float]:
    """Time-optimal synchronised S-curve ``(T, t_a, t_j)`` for the bounds ``A`` (speed),
    ``B`` (acceleration) and ``C`` (jerk); see :func:`scurve`. ``C = 0``: no jerk limit,
    ``t_j = smoothing * t_a``."""
    if C == 0.0:
        r = smoothing
        c = max(A, math.sqrt(B / (1.0 - r)))
        if c == 0.0:
            return 0.0, 0.0, 0.0
        ta = B / ((1.0 - r) * c)
        return c + ta, ta, r * ta
    # Jerk-limited double-S (Biagiotti & Melchiorri 2008, §3.4, zero boundary velocities) for
    # the virtual unit-distance joint with v = 1/A, a = 1/B, j = 1/C. First assume the
    # speed limit is reached:
    if B > 0.0 and B * B >= A * C:
        tj = C / B
        ta = tj + B / A if A > 0.0 else math.inf
    else:
        tj = math.sqrt(C / A) if A > 0.0 else math.inf
        ta = 2.0 * tj
    if ta <= A:
        return ta + A, ta, tj
    # speed limit not reached: no cruise, T = 2 t_a and 1 = t_a * a (t_a - t_j)
    if B > 0.0:
        tj = C / B
        ta = 0.5 * tj + math.sqrt(0.25 * tj * tj + B)
        if ta >= 2.0 * tj:
            return 2.0 * ta, ta, tj
    tj = (0.5 * C) ** (1.0 / 3.0)
    return 4.0 * tj, 2.0 * tj, tj


def scurve(
    q0: ArrayLike,
    qf: ArrayLike,
    duration: float | None = 2.0,
    *,
    limits: Any = None,
    blend: float | None = None,
    smoothing: float = DEFAULT_SMOOTHING,
) -> JointTrajectory:
    """S-curve (jerk-limited, "double S") move, rest to rest: a trapezoid whose
    acceleration steps are replaced by ramps, so the acceleration is continuous.

    Seven pieces of degree 3 (shorter phases are dropped when zero): jerk ``+J_j`` for
    ``t_j``, acceleration ``A_j`` for ``t_a - 2 t_j``, jerk ``-J_j`` for ``t_j``, cruise at
    ``V_j`` for ``T - 2 t_a``, and the mirror image, with::

        V_j = h_j / (T - t_a),   A_j = V_j / (t_a - t_j),   J_j = A_j / t_j

    Parameters
    ----------
    q0, qf : (n,) array
    duration : float or None
        ``None``: minimum time from ``limits`` (``qd_max``, ``qdd_max`` and, if finite,
        ``qddd_max``).
    limits : see :func:`quintic`. A moving joint needs a finite ``qdd_max``.
    blend : float, optional
        ``β = t_a / T`` in (0, 1/2]. Default: 1/3 for a given duration; for
        ``duration=None`` the time-optimal blend (a given ``β`` fixes the shape and the
        minimum time of that shape is taken).
    smoothing : float
        ``t_j / t_a`` in (0, 1/2] (default 1/4; 1/2 gives a triangular acceleration):
        the shape of the blends when no jerk limit is given.

    Notes
    -----
    With ``A, B, C = max_j |h_j|`` divided by ``qd_max_j``, ``qdd_max_j``, ``qddd_max_j``
    the synchronised move is the time-optimal double-S of one virtual joint of unit
    distance and limits ``1/A, 1/B, 1/C`` (:func:`scurve_times`); the limiting joints reach
    their limits exactly. Without a jerk limit, ``c = max(A, sqrt(B / (1-r)))``,
    ``t_a = B / ((1-r) c)``, ``t_j = r t_a``, ``T = c + t_a`` (``r`` = smoothing).
    """
    a, b = _start(q0, qf)
    n = a.shape[0]
    T, lim = _timing(duration, limits, n)
    h = b - a
    r = fraction(smoothing, "smoothing")
    beta = None if blend is None else fraction(blend, "blend")
    if beta is None and T is not None:
        beta = DEFAULT_BLEND
    if lim is not None:
        _need_finite(h, lim, acc=True, jerk=True)
        A, B, C = _bounds(h, lim)
        if beta is None:
            T, ta, tj = scurve_times(A, B, C, r)
        else:
            # a fixed shape (β, r): V = h/((1-β)T), A = V/(β(1-r)T), J = A/(rβT)
            k = (1.0 - beta) * beta * (1.0 - r)
            T_min = max(A / (1.0 - beta), math.sqrt(B / k), (C / (k * r * beta)) ** (1.0 / 3.0))
            if T is None:
                T = T_min
            else:
                _check_given(T, T_min, "S-curve")
            ta, tj = beta * T, r * beta * T
    else:
        assert T is not None
        assert beta is not None
        ta, tj = beta * T, r * beta * T
    if T == 0.0:
        return _hold(a, 4, "scurve")
    V = h / (T - ta)
    Acc = V / (ta - tj)
    J = Acc / tj
    z = np.zeros(n)
    phases = [
        (tj, z, J),
        (ta - 2.0 * tj, Acc, z),
        (tj, Acc, -J),
        (T - 2.0 * ta, z, z),
        (tj, z, -J),
        (ta - 2.0 * tj, -Acc, z),
        (tj, -Acc, J),
    ]
    return _phases(a, phases, "scurve")
