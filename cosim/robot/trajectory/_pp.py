"""The one joint-space trajectory type: a piecewise polynomial, and its numba kernel.

Representation
--------------
A trajectory of ``n`` joints made of ``S`` polynomial pieces of degree at most 5 is

* ``breaks`` : ``(S + 1,)`` non-decreasing times, ``breaks[0] = 0``,
  ``breaks[S] = duration``;
* ``coefs`` : ``(S, K, n)`` with ``K = 6``, coefficients in *ascending* powers of the
  local time ``tau = t - breaks[s]`` (lower degrees are zero-padded: one unrolled kernel
  for every profile)::

      q_j(t)   = sum_k coefs[s, k, j] * tau**k
      qd_j(t)  = sum_k k * coefs[s, k, j] * tau**(k-1)
      qdd_j(t) = sum_k k (k-1) * coefs[s, k, j] * tau**(k-2)

  for ``breaks[s] <= t < breaks[s+1]`` (the last piece also owns ``t = breaks[S]``).
  So ``coefs[s, 0] = q``, ``coefs[s, 1] = qd`` and ``coefs[s, 2] = qdd / 2`` at the start
  of piece ``s``. A zero-length piece (``breaks[s] == breaks[s+1]``) is never evaluated
  except as the last piece of a zero-duration trajectory.

Outside ``[0, duration]`` the trajectory **holds**: before 0 it returns the start
position, after the duration the end position, both with ``qd = qdd = 0``. For a
rest-to-rest move this is exactly the end state; for a move that ends with a non-zero
velocity the held signal has a velocity step at the duration (by design: the hold is a
standing arm, not an extrapolation).

Kernels
-------
:func:`pp_eval_one` evaluates one time into ``(n,)`` output vectors and :func:`pp_eval`
an array of times into ``(m, n)`` outputs; both locate the piece, form the powers of the
local time and evaluate the polynomial with the same three compiled helpers
(``_locate``, ``_powers``, ``_poly5``). They are ``numba.njit(cache=True)`` functions of
plain arrays, so a compiled tick loop (the planner block) can call them directly with
preallocated outputs, e.g. ``pp_eval_one(traj.breaks, traj.coefs, t, q, qd, qdd)``.
Times must be finite (the Python :meth:`JointTrajectory.sample` checks them).

A synchronised move (every single move: one normalised time law scaled per joint, so
``coefs[s, k, j] = [k == 0] q0[j] + delta[j] profile[s, k]``) is detected when the
trajectory is built and sampled by :func:`pp_eval_synchronised`, which evaluates the
profile once per time instead of once per joint (the results agree with :func:`pp_eval`
to rounding, about 1e-15 relative).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from cosim.errors import InputError
from cosim.robot._validate import floats, not_finite

Array = NDArray[np.float64]


#: Number of coefficients per piece: every piece is stored as a quintic (degree 5);
#: lower degrees are zero-padded, so one unrolled kernel serves every profile.
K = 6


@njit(cache=True)
def _locate(breaks: Array, t: float) -> tuple[int, float, bool]:
    """Piece index ``s``, local time ``tau`` and whether ``t`` is outside (held)."""
    S = breaks.shape[0] - 1
    if t < breaks[0]:
        return 0, 0.0, True
    if t > breaks[S]:
        return S - 1, breaks[S] - breaks[S - 1], True
    lo = 0
    hi = S - 1
    while lo < hi:  # bisection: the last piece with breaks[s] <= t
        mid = (lo + hi + 1) >> 1
        if breaks[mid] <= t:
            lo = mid
        else:
            hi = mid - 1
    return lo, t - breaks[lo], False


_W = tuple[float, float, float, float, float, float, float, float, float, float, float, float]


@njit(cache=True)
def _powers(x: float) -> _W:
    """Powers of the local time shared by all joints: ``x .. x⁵`` and the derivative
    weights ``2x, 3x², 4x³, 5x⁴`` (for qd) and ``6x, 12x², 20x³`` (for qdd)."""
    x2 = x * x
    x3 = x2 * x
    x4 = x2 * x2
    return (
        x, x2, x3, x4, x4 * x,
        2.0 * x, 3.0 * x2, 4.0 * x3, 5.0 * x4,
        6.0 * x, 12.0 * x2, 20.0 * x3,
    )  # fmt: skip


@njit(cache=True)
def _poly5(
    c0: float, c1: float, c2: float, c3: float, c4: float, c5: float, w: _W
) -> tuple[float, float, float]:
    """``p = sum_{k=0..5} c_k x^k`` and its first two derivatives, from ``w = _powers(x)``."""
    x, x2, x3, x4, x5, d2, d3, d4, d5, e3, e4, e5 = w
    p = (c0 + c1 * x) + (c2 * x2 + c3 * x3) + (c4 * x4 + c5 * x5)
    dp = (c1 + c2 * d2) + (c3 * d3 + c4 * d4) + c5 * d5
    ddp = (2.0 * c2 + c3 * e3) + (c4 * e4 + c5 * e5)
    return p, dp, ddp


@njit(cache=True)
def pp_eval_one(breaks: Array, coefs: Array, t: float, q: Array, qd: Array, qdd: Array) -> None:
    """Evaluate a piecewise polynomial and its first two derivatives at one time.

    Parameters
    ----------
    breaks : (S+1,) float64
        Non-decreasing piece boundaries.
    coefs : (S, 6, n) float64
        Ascending-power coefficients in local time (see the module docstring); degree 5,
        lower degrees zero-padded.
    t : float
        Time [s]; must be finite (NaN gives NaN). Outside ``[breaks[0], breaks[S]]`` the
        boundary position is held with zero velocity and acceleration.
    q, qd, qdd : (n,) float64
        Outputs, overwritten.

    Notes
    -----
    The piece is found by bisection (``O(log S)``); for ``tau = t - breaks[s]``::

        q   = c0 + c1 tau + c2 tau² + c3 tau³ + c4 tau⁴ + c5 tau⁵
        qd  = c1 + 2 c2 tau + 3 c3 tau² + 4 c4 tau³ + 5 c5 tau⁴
        qdd = 2 c2 + 6 c3 tau + 12 c4 tau² + 20 c5 tau³
    """
    s, x, hold = _locate(breaks, t)
    w = _powers(x)
    for j in range(coefs.shape[2]):
        p, dp, ddp = _poly5(
            coefs[s, 0, j], coefs[s, 1, j], coefs[s, 2, j],
            coefs[s, 3, j], coefs[s, 4, j], coefs[s, 5, j], w,
        )  # fmt: skip
        q[j] = p
        qd[j] = 0.0 if hold else dp
        qdd[j] = 0.0 if hold else ddp


@njit(cache=True)
def pp_eval(
    breaks: Array, coefs: Array, t: Array, q_out: Array, qd_out: Array, qdd_out: Array
) -> None:
    """Evaluate a piecewise polynomial at ``m`` times (the batched :func:`pp_eval_one`).

    Parameters
    ----------
    breaks : (S+1,) float64
    coefs : (S, 6, n) float64
    t : (m,) float64
        Times in any order (finite).
    q_out, qd_out, qdd_out : (m, n) float64
        Outputs, overwritten (time-major).
    """
    n = coefs.shape[2]
    for i in range(t.shape[0]):
        s, x, hold = _locate(breaks, t[i])
        w = _powers(x)
        for j in range(n):
            p, dp, ddp = _poly5(
                coefs[s, 0, j], coefs[s, 1, j], coefs[s, 2, j],
                coefs[s, 3, j], coefs[s, 4, j], coefs[s, 5, j], w,
            )  # fmt: skip
            q_out[i, j] = p
            qd_out[i, j] = dp
            qdd_out[i, j] = ddp
        if hold:
            for j in range(n):
                qd_out[i, j] = 0.0
                qdd_out[i, j] = 0.0


@njit(cache=True)
def pp_eval_synchronised(
    breaks: Array,
    profile: Array,
    q0: Array,
    delta: Array,
    t: Array,
    q_out: Array,
    qd_out: Array,
    qdd_out: Array,
) -> None:
    """:func:`pp_eval` for a synchronised move: every joint on one normalised profile.

    When ``coefs[s, k, j] = [k == 0] q0[j] + delta[j] profile[s, k]`` (what every
    single rest-to-rest move is: one time law scaled per joint), the polynomial and its
    derivatives are evaluated once per time and mapped to the joints,
    ``q = q0 + delta p``, ``qd = delta p'``, ``qdd = delta p''``: the same formula
    (:func:`_poly5`) with a sixth of the work.

    Parameters
    ----------
    breaks : (S+1,) float64
    profile : (S, 6) float64
        Ascending-power coefficients of the normalised profile ``p``.
    q0, delta : (n,) float64
    t : (m,) float64
    q_out, qd_out, qdd_out : (m, n) float64
        Outputs, overwritten.
    """
    n = q0.shape[0]
    for i in range(t.shape[0]):
        s, x, hold = _locate(breaks, t[i])
        w = _powers(x)
        p, dp, ddp = _poly5(
            profile[s, 0], profile[s, 1], profile[s, 2],
            profile[s, 3], profile[s, 4], profile[s, 5], w,
        )  # fmt: skip
        if hold:
            dp = 0.0
            ddp = 0.0
        for j in range(n):
            q_out[i, j] = q0[j] + delta[j] * p
            qd_out[i, j] = delta[j] * dp
            qdd_out[i, j] = delta[j] * ddp


def synchronised_profile(coefs: Array) -> tuple[Array, Array, Array] | None:
    """``(profile (S, 6), q0 (n,), delta (n,))`` if ``coefs`` is one profile scaled per
    joint (to 1e-14 of each joint's largest coefficient), else ``None``."""
    q0 = coefs[0, 0, :].copy()
    rest = coefs.copy()
    rest[:, 0, :] -= q0
    mag = np.abs(rest).max(axis=(0, 1))
    jm = int(np.argmax(mag))
    if mag[jm] == 0.0:
        return None  # a standing trajectory: nothing to share
    p = rest[..., jm]
    delta = np.einsum("skj,sk->j", rest, p) / np.einsum("sk,sk->", p, p)
    err = np.abs(rest - p[..., None] * delta).max(axis=(0, 1))
    if np.all(err <= 1e-14 * np.maximum(mag, np.finfo(float).tiny)):
        return np.ascontiguousarray(p), q0, delta
    return None


class JointTrajectory:
    """A joint-space trajectory: one piecewise polynomial for all joints.

    Every planner function (:func:`~cosim.robot.trajectory.quintic`, ``cubic``,
    ``trapezoid``, ``scurve``, ``multi_segment``) returns one of these. Sample it with
    :meth:`sample`; hand ``breaks`` and ``coefs`` to :func:`pp_eval` /
    :func:`pp_eval_one` in compiled code.

    Parameters
    ----------
    breaks : (S+1,) array
        Piece boundaries [s], non-decreasing, ``breaks[0] == 0``.
    coefs : (S, K, n) array, K <= 6
        Ascending-power coefficients in local time (module docstring); stored
        zero-padded to ``(S, 6, n)``.
    kind : str
        What built it (``"quintic"``, ``"trapezoid"``, ...), for display.
    waypoint_times : (W,) array, optional
        Times of the waypoints the trajectory was planned through (default
        ``[0, duration]``); a subset of ``breaks``.

    Attributes
    ----------
    breaks, coefs, waypoint_times
        Read-only arrays as above.
    kind : str
    """

    __slots__ = ("_sync", "breaks", "coefs", "kind", "waypoint_times")

    def __init__(
        self,
        breaks: ArrayLike,
        coefs: ArrayLike,
        kind: str = "piecewise",
        waypoint_times: ArrayLike | None = None,
    ):
        b = np.array(floats(breaks, "breaks"))  # copies: the arrays are frozen below
        c = np.array(floats(coefs, "coefs"))
        if b.ndim != 1 or b.shape[0] < 2:
            raise InputError(f"breaks: expected shape (S+1,) with S >= 1, got {b.shape}")
        bad_shape = c.ndim != 3 or c.shape[0] != b.shape[0] - 1 or c.shape[2] < 1
        if bad_shape or not 1 <= c.shape[1] <= K:
            raise InputError(
                f"coefs: expected shape ({b.shape[0] - 1}, K, n) with K <= {K} (degree <= 5)"
                f" for {b.shape[0]} breaks, got {c.shape}"
            )
        if c.shape[1] < K:  # zero-pad to the kernel's quintic layout
            c = np.concatenate([c, np.zeros((c.shape[0], K - c.shape[1], c.shape[2]))], axis=1)
        if not np.all(np.isfinite(b)):
            raise not_finite("breaks")
        if not np.all(np.isfinite(c)):
            raise not_finite("coefs")
        if b[0] != 0.0 or np.any(np.diff(b) < 0.0):
            raise InputError(f"breaks: must start at 0 and be non-decreasing, got {b}")
        if waypoint_times is None:
            w = np.array([0.0, b[-1]])
        else:
            w = np.array(floats(waypoint_times, "waypoint_times"))
            if w.ndim != 1 or not np.all(np.isin(w, b)):
                raise InputError("waypoint_times: expected a 1-D subset of breaks")
        for a in (b, c, w):
            a.setflags(write=False)
        self.breaks: Array = b
        self.coefs: Array = c
        self.kind = kind
        self.waypoint_times: Array = w
        self._sync = synchronised_profile(c)

    @property
    def synchronised(self) -> bool:
        """Whether all joints follow one normalised profile (sampled by
        :func:`pp_eval_synchronised`, a sixth of the arithmetic of :func:`pp_eval`)."""
        return self._sync is not None

    def _eval(self, t: Array, q: Array, qd: Array, qdd: Array) -> None:
        if self._sync is not None:
            pp_eval_synchronised(self.breaks, *self._sync, t, q, qd, qdd)
        else:
            pp_eval(self.breaks, self.coefs, t, q, qd, qdd)

    # ------------------------------------------------------------------ properties

    @property
    def duration(self) -> float:
        """Total time [s] (``breaks[-1]``)."""
        return float(self.breaks[-1])

    @property
    def n(self) -> int:
        """Number of joints."""
        return int(self.coefs.shape[2])

    @property
    def degree(self) -> int:
        """Highest polynomial degree with a non-zero coefficient (storage is always 5)."""
        nz = np.flatnonzero(np.any(self.coefs != 0.0, axis=(0, 2)))
        return int(nz[-1]) if nz.size else 0

    @property
    def n_segments(self) -> int:
        """Number of polynomial pieces ``S``."""
        return int(self.coefs.shape[0])

    @property
    def q_start(self) -> Array:
        """``(n,)`` position at ``t = 0``."""
        return self.coefs[0, 0].copy()

    @property
    def q_end(self) -> Array:
        """``(n,)`` position at ``t = duration``."""
        return self.sample(self.duration)[0]

    # ------------------------------------------------------------------ sampling

    def sample(
        self, t: ArrayLike, out: tuple[Array, Array, Array] | None = None
    ) -> tuple[Array, Array, Array]:
        """Positions, velocities and accelerations at the times ``t``.

        Parameters
        ----------
        t : float or (m,) array
            Times [s], any order; outside ``[0, duration]`` the end state is held
            (position constant, ``qd = qdd = 0``).
        out : (q, qd, qdd), optional
            Preallocated C-contiguous float64 ``(m, n)`` arrays to fill (1-D arrays
            only); saves the allocation when sampling repeatedly.

        Returns
        -------
        q, qd, qdd : (m, n) arrays (time-major), or (n,) each for a scalar ``t``.
        """
        ta = floats(t, "t")
        if ta.ndim > 1:
            raise InputError(f"t: expected a scalar or a 1-D array of times, got {ta.shape}")
        t1 = np.ascontiguousarray(ta.reshape(-1))
        if not np.isfinite(t1).all():
            raise not_finite("t")
        m = t1.shape[0]
        if out is not None:
            if ta.ndim == 0 or len(out) != 3:
                raise InputError("out: expected (q, qd, qdd) arrays for a 1-D t")
            for a in out:
                if not (
                    isinstance(a, np.ndarray)
                    and a.shape == (m, self.n)
                    and a.dtype == np.float64
                    and a.flags.c_contiguous
                    and a.flags.writeable
                ):
                    raise InputError(
                        f"out: expected writeable C-contiguous float64 arrays ({m}, {self.n})"
                    )
            if any(np.may_share_memory(out[i], out[k]) for i, k in ((0, 1), (0, 2), (1, 2))):
                raise InputError("out: the three arrays must not overlap")
            self._eval(t1, out[0], out[1], out[2])
            return out[0], out[1], out[2]
        buf = np.empty((3, m, self.n))
        self._eval(t1, buf[0], buf[1], buf[2])
        if ta.ndim == 0:
            return buf[0, 0], buf[1, 0], buf[2, 0]
        return buf[0], buf[1], buf[2]

    # ------------------------------------------------------------------ analysis

    def peaks(self) -> tuple[Array, Array]:
        """Exact maxima of ``|qd|`` and ``|qdd|`` over the trajectory, per joint.

        Each piece's derivative polynomial is maximised in closed form: the extrema of
        ``|p|`` on ``[0, h]`` are at the ends or at real roots of ``p'`` inside it.

        Returns
        -------
        qd_peak, qdd_peak : (n,) arrays
        """
        d1 = _derivative(self.coefs)
        d2 = _derivative(d1)
        h = np.diff(self.breaks)
        return _abs_max(d1, h), _abs_max(d2, h)

    def to_ppoly(self) -> Any:
        """The same trajectory as a ``scipy.interpolate.PPoly`` (positions, axis 0 = time).

        scipy stores descending powers, shape ``(K, S, n)``; ``PPoly(..., extrapolate=
        False)`` returns NaN outside ``[0, duration]`` instead of holding.
        """
        from scipy.interpolate import PPoly

        return PPoly(self.coefs[:, ::-1, :].transpose(1, 0, 2).copy(), self.breaks, False)

    def __repr__(self) -> str:
        return (
            f"JointTrajectory({self.kind!r}, duration={self.duration:.6g} s, n={self.n},"
            f" segments={self.n_segments}, degree={self.degree})"
        )


def _derivative(coefs: Array) -> Array:
    """Coefficients ``(S, K-1, n)`` of the time derivative (at least one column)."""
    K = coefs.shape[1]
    if K == 1:
        return np.zeros_like(coefs)
    k = np.arange(1, K, dtype=np.float64)[None, :, None]
    return coefs[:, 1:, :] * k


def _abs_max(coefs: Array, h: Array) -> Array:
    """Max over pieces of ``max_{tau in [0, h_s]} |sum_k coefs[s,k,j] tau^k|``, shape (n,)."""
    S, K, n = coefs.shape
    best = np.zeros(n)
    for s in range(S):
        hs = h[s]
        for j in range(n):
            c = coefs[s, :, j]
            cand = [0.0, hs] if hs > 0.0 else [0.0]
            if K >= 3 and hs > 0.0:
                dc = c[1:] * np.arange(1, K)
                nz = np.flatnonzero(dc)
                if nz.size and nz[-1] > 0:
                    r = np.roots(dc[: nz[-1] + 1][::-1])
                    r = r.real[np.abs(r.imag) <= 1e-9 * max(1.0, hs)]
                    cand.extend(x for x in r if 0.0 < x < hs)
            tau = np.asarray(cand)
            v = np.polynomial.polynomial.polyval(tau, c)
            best[j] = max(best[j], float(np.max(np.abs(v))))
    return best


#: How far [rad] a part of :func:`concatenate` may start from where the previous one ends.
JOIN_TOL = 1e-9


def concatenate(parts: list[JointTrajectory], kind: str) -> JointTrajectory:
    """Join trajectories end to start in time.

    Each part must have the same joints and start where the previous one ends: its
    ``q_start`` within :data:`JOIN_TOL` (times ``max(1, |q|)``) of the previous ``q_end``,
    else InputError naming the part and the joint. Velocities are not checked (a part
    may start from rest after one that ends moving: the joined trajectory then has a
    velocity step there, as the planner's hold does).
    """
    if len(parts) == 0:
        raise InputError("parts: needs at least one trajectory")
    for i, p in enumerate(parts):
        if not isinstance(p, JointTrajectory):
            raise InputError(f"parts[{i}]: expected a JointTrajectory, got {type(p).__name__}")
        if p.n != parts[0].n:
            raise InputError(f"parts[{i}]: has {p.n} joints, parts[0] has {parts[0].n}")
        if i > 0:
            end, start = parts[i - 1].q_end, p.q_start
            gap = np.abs(start - end)
            bad = gap > JOIN_TOL * np.maximum(1.0, np.abs(end))
            if np.any(bad):
                j = int(np.flatnonzero(bad)[0])
                raise InputError(
                    f"parts[{i}]: starts {gap[j]:.3g} rad from where parts[{i - 1}] ends (joint "
                    f"{j + 1}); each part must start where the previous one ends"
                )
    breaks = [np.zeros(1)]
    coefs = []
    way = [0.0]
    t0 = 0.0
    for p in parts:
        coefs.append(p.coefs)
        breaks.append(t0 + p.breaks[1:])
        way.extend(t0 + p.waypoint_times[1:])
        t0 += p.duration
    return JointTrajectory(np.concatenate(breaks), np.concatenate(coefs), kind, np.array(way))
