"""Multi-segment joint paths through via points: stopping at each, or passing through."""

from __future__ import annotations

import math
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from cosim.errors import InputError
from cosim.robot._validate import floats, not_finite
from cosim.robot.trajectory._limits import Limits, positive_duration, resolve_limits
from cosim.robot.trajectory._pp import JointTrajectory, concatenate
from cosim.robot.trajectory._profiles import (
    QUINTIC_PEAKS,
    _need_finite,
    _shape_min_time,
    cubic,
    hermite_quintic,
    quintic,
    scurve,
    trapezoid,
)

Array = NDArray[np.float64]

_PROFILES = {"quintic": quintic, "cubic": cubic, "trapezoid": trapezoid, "scurve": scurve}


def multi_segment(
    waypoints: ArrayLike,
    durations: ArrayLike | None = None,
    *,
    limits: Any = None,
    mode: Literal["stop", "through"] = "stop",
    profile: Literal["quintic", "cubic", "trapezoid", "scurve"] = "quintic",
) -> JointTrajectory:
    """A joint path through ``m + 1`` waypoints in ``m`` segments, at rest at both ends.

    Parameters
    ----------
    waypoints : (m+1, n) array
        Configurations [rad], ``m >= 1``; the first is the start, the last the goal.
    durations : (m,) array or float, optional
        Segment durations [s] (a scalar is used for every segment). ``None``: minimum
        time from ``limits``.
    limits : Arm, ArmModel, Limits or (qd_max, qdd_max) tuple, optional
        Required when ``durations`` is None; otherwise the result is checked against them.
    mode : {"stop", "through"}
        ``"stop"``: every segment is a rest-to-rest move of ``profile`` (the arm stops at
        each via point); with ``durations=None`` each segment takes its own minimum time.
        ``"through"``: the arm passes through the via points without stopping, with
        continuous velocity and acceleration (see Notes); ``profile`` must be "quintic".
    profile : {"quintic", "cubic", "trapezoid", "scurve"}
        The move of each segment in ``"stop"`` mode.

    Returns
    -------
    JointTrajectory
        ``waypoint_times`` holds the times of the waypoints (``m + 1``).

    Notes
    -----
    ``"through"`` is the minimum-jerk interpolating spline: one quintic per segment with
    the via velocities ``qd_i`` and accelerations ``qdd_i`` chosen so that jerk and snap
    are continuous too (``C⁴``, the piecewise-quintic minimiser of ``∫ q'''² dt`` through
    the via points at the given times), with ``qd = qdd = 0`` at both ends. Per joint,
    the ``2(m-1)`` continuity conditions at the interior points are one linear system
    shared by all joints. With ``durations=None`` the segment durations start
    proportional to each segment's minimum rest-to-rest quintic time; then the whole
    path is time-scaled, ``q(t) -> q(t/λ)``, with
    ``λ = max_j max(peak|qd_j| / qd_max_j, sqrt(peak|qdd_j| / qdd_max_j))`` from the
    exact peaks, so the limiting joint reaches its limit exactly.
    """
    W = np.array(floats(waypoints, "waypoints"))  # a private copy
    if W.ndim != 2 or W.shape[0] < 2 or W.shape[1] < 1:
        raise InputError(f"waypoints: expected shape (m+1, n) with m >= 1, got {W.shape}")
    if not np.all(np.isfinite(W)):
        raise not_finite("waypoints")
    m, n = W.shape[0] - 1, W.shape[1]
    if mode not in ("stop", "through"):
        raise InputError(f"mode: expected 'stop' or 'through', got {mode!r}")
    if profile not in _PROFILES:
        raise InputError(f"profile: expected one of {sorted(_PROFILES)}, got {profile!r}")
    T = _durations(durations, m)
    if T is None and limits is None:
        raise InputError("durations: None needs limits= (an Arm, ArmModel, Limits or tuple)")
    lim = None if limits is None else resolve_limits(limits, n)

    if mode == "stop":
        build = _PROFILES[profile]
        parts = [
            build(W[i], W[i + 1], None if T is None else float(T[i]), limits=lim) for i in range(m)
        ]
        return concatenate(parts, f"multi_segment({profile}, stop)")

    if profile != "quintic":
        raise InputError(f"profile: mode='through' uses the quintic spline, got {profile!r}")
    kind = "multi_segment(quintic, through)"
    if T is not None:
        traj = min_jerk_spline(W, T, kind)
        if lim is not None:
            v, a = traj.peaks()
            if np.any(v > lim.qd_max) or np.any(a > lim.qdd_max):
                raise InputError(
                    "durations: the path exceeds the limits; pass durations=None for the"
                    " minimum time"
                )
        return traj
    assert lim is not None
    rel = np.empty(m)
    for i in range(m):
        h = W[i + 1] - W[i]
        _need_finite(h, lim, acc=False)
        rel[i] = _shape_min_time(h, lim, *QUINTIC_PEAKS)
    if np.any(rel == 0.0):
        i = int(np.flatnonzero(rel == 0.0)[0])
        raise InputError(
            f"waypoints: rows {i} and {i + 1} are equal; with durations=None the 'through'"
            " mode needs every segment to move (give durations to dwell)"
        )
    return _scale_to_limits(min_jerk_spline(W, rel, kind), lim)


def _durations(durations: ArrayLike | None, m: int) -> Array | None:
    if durations is None:
        return None
    d = floats(durations, "durations")
    if d.ndim == 0:
        d = np.full(m, positive_duration(d, "durations"))
    if d.shape != (m,):
        raise InputError(f"durations: expected {m} segment durations, got shape {d.shape}")
    for i, x in enumerate(d):
        positive_duration(x, f"durations[{i}]")
    return d


def _segments(W: Array, V: Array, Acc: Array, T: Array) -> Array:
    """``(m, 6, n)`` quintic coefficients of every segment from the via states."""
    c = hermite_quintic(W[:-1], V[:-1], Acc[:-1], W[1:], V[1:], Acc[1:], T[:, None])
    return c.transpose(1, 0, 2)


def _residual(W: Array, x: Array, T: Array) -> Array:
    """Jerk and snap jumps at the interior points, ``(2(m-1), n)``, for the interior via
    velocities/accelerations ``x = [qd_1, qdd_1, qd_2, qdd_2, ...]`` of shape
    ``(2(m-1), n)`` (linear in ``x`` and ``W``)."""
    m, n = W.shape[0] - 1, W.shape[1]
    V = np.zeros((m + 1, n))
    Acc = np.zeros((m + 1, n))
    V[1:-1] = x[0::2]
    Acc[1:-1] = x[1::2]
    c = _segments(W, V, Acc, T)
    Te = T[:-1, None]
    left, right = c[:-1], c[1:]
    jerk_end = 6.0 * left[:, 3] + 24.0 * left[:, 4] * Te + 60.0 * left[:, 5] * Te**2
    snap_end = 24.0 * left[:, 4] + 120.0 * left[:, 5] * Te
    r = np.empty((2 * (m - 1), n))
    r[0::2] = jerk_end - 6.0 * right[:, 3]
    r[1::2] = snap_end - 24.0 * right[:, 4]
    return r


def min_jerk_spline(W: Array, T: Array, kind: str = "min_jerk_spline") -> JointTrajectory:
    """The ``C⁴`` piecewise quintic through the rows of ``W`` ``(m+1, n)`` with segment
    durations ``T`` ``(m,)``, at rest (``qd = qdd = 0``) at both ends."""
    m, n = W.shape[0] - 1, W.shape[1]
    V = np.zeros((m + 1, n))
    Acc = np.zeros((m + 1, n))
    if m > 1:
        k = 2 * (m - 1)
        r0 = _residual(W, np.zeros((k, n)), T)
        M = np.empty((k, k))
        Wz = np.zeros((m + 1, 1))
        for col in range(k):
            e = np.zeros((k, 1))
            e[col] = 1.0
            M[:, col] = _residual(Wz, e, T)[:, 0]
        x = np.linalg.solve(M, -r0)
        V[1:-1] = x[0::2]
        Acc[1:-1] = x[1::2]
    coefs = _segments(W, V, Acc, T)
    breaks = np.concatenate(([0.0], np.cumsum(T)))
    return JointTrajectory(breaks, coefs, kind, breaks.copy())


def _scale_to_limits(traj: JointTrajectory, lim: Limits) -> JointTrajectory:
    """Time-scale ``q(t) -> q(t/λ)`` so the limiting joint meets its limit exactly."""
    v, a = traj.peaks()
    lam = float(np.max(np.maximum(v / lim.qd_max, np.sqrt(a / lim.qdd_max))))
    if not (lam > 0.0 and math.isfinite(lam)):
        raise InputError("limits: no finite bound on this path, so no minimum time")
    k = np.arange(traj.coefs.shape[1], dtype=np.float64)
    coefs = traj.coefs / lam ** k[None, :, None]
    return JointTrajectory(traj.breaks * lam, coefs, traj.kind, traj.waypoint_times * lam)
