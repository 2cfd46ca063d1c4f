"""Cost functionals of a sampled joint trajectory: torque squared, mechanical and positive work.

For samples ``t_k`` (N,) of the joint torques ``τ_k`` and velocities ``q̇_k`` (N, n)::

    J_ττ   = ∫ τᵀτ dt                        [N² m² s]  (proportional to copper losses)
    W_abs  = ∫ Σ_j |τ_j q̇_j| dt              [J]        (mechanical work, both directions)
    W_pos  = ∫ Σ_j max(τ_j q̇_j, 0) dt        [J]        (work the motors deliver)

Quadrature
----------
``J_ττ`` is the composite trapezoidal rule on the samples of ``τᵀτ``. The work integrals
are the exact integrals of ``|p|`` and ``max(p, 0)`` for the piecewise-linear interpolant
``p`` of each joint power ``p_j = τ_j q̇_j``: on an interval where ``p`` changes sign the
zero crossing is placed by linear interpolation instead of being smeared by the trapezoid.
Both rules are exact for piecewise-linear integrands and second-order accurate (error
``O(h²)``) for smooth ones; the samples may be non-uniform. The net work
``W_net = 2 W_pos − W_abs = ∫ Σ τ_j q̇_j dt`` equals the change of mechanical energy of a
frictionless arm, which the tests use as a check.

Batches: ``tau`` and ``qd`` of shape (..., N, n) give costs of shape (...); ``t`` is (N,)
(shared) or (..., N).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from cosim.errors import InputError
from cosim.robot._validate import floats, not_finite

Array = NDArray[np.float64]

__all__ = [
    "TrajectoryCosts",
    "mechanical_work",
    "positive_work",
    "torque_squared",
    "trajectory_costs",
]


def _time(t: ArrayLike, lead: tuple[int, ...], N: int) -> Array:
    ta = floats(t, "t")
    if ta.ndim == 0 or ta.shape[-1] != N:
        raise InputError(f"t: expected {N} sample times (the rows of tau), got shape {ta.shape}")
    if not np.all(np.isfinite(ta)):
        raise not_finite("t")
    try:
        ta = np.broadcast_to(ta, (*lead, N))
    except ValueError:
        raise InputError(f"t: shape {ta.shape} does not fit tau's batch shape {lead}") from None
    if N >= 2 and not np.all(np.diff(ta, axis=-1) > 0.0):
        raise InputError("t: sample times must be strictly increasing")
    return ta


def _samples(x: ArrayLike, name: str, min_ndim: int = 2) -> Array:
    a = floats(x, name)
    if a.ndim < min_ndim:
        raise InputError(f"{name}: expected shape (N, n) or (..., N, n), got {a.shape}")
    if a.shape[-2] < 2:
        raise InputError(f"{name}: needs at least 2 samples, got {a.shape[-2]}")
    if not np.all(np.isfinite(a)):
        raise not_finite(name)
    return a


def _power(t: ArrayLike, tau: ArrayLike, qd: ArrayLike) -> tuple[Array, Array]:
    ta_ = _samples(tau, "tau")
    qa = _samples(qd, "qd")
    if qa.shape != ta_.shape:
        raise InputError(f"qd: shape {qa.shape} does not match tau {ta_.shape}")
    times = _time(t, ta_.shape[:-2], ta_.shape[-2])
    return times, ta_ * qa


def _trapezoid(times: Array, f: Array) -> Array:
    """``∫ f dt`` by the trapezoid over the last axis of ``f`` (..., N)."""
    h = np.diff(times, axis=-1)
    return np.sum(0.5 * h * (f[..., 1:] + f[..., :-1]), axis=-1)


def _positive_part_integral(times: Array, p: Array) -> Array:
    """``∫ max(p̂, 0) dt`` for the piecewise-linear interpolant ``p̂`` of ``p`` (..., N, n),
    summed over the joints: on a segment with ends ``a, b`` and length ``h`` it is
    ``h (a + b) / 2`` if both are >= 0, ``h max(a, b)² / (2 (|a| + |b|))`` if they have
    opposite signs, and 0 if both are <= 0."""
    h = np.diff(times, axis=-1)[..., :, None]  # (..., N-1, 1)
    a, b = p[..., :-1, :], p[..., 1:, :]
    both = (a >= 0.0) & (b >= 0.0)
    mixed = (a * b) < 0.0
    den = np.where(mixed, np.abs(a) + np.abs(b), 1.0)
    seg = np.where(both, 0.5 * h * (a + b), 0.0)
    seg = seg + np.where(mixed, 0.5 * h * np.maximum(a, b) ** 2 / den, 0.0)
    return np.sum(seg, axis=(-2, -1))


def torque_squared(t: ArrayLike, tau: ArrayLike) -> float | Array:
    """``∫ τᵀτ dt`` [N² m² s] by the trapezoid; ``tau`` (N, n) or (..., N, n), ``t`` (N,)."""
    ta_ = _samples(tau, "tau")
    times = _time(t, ta_.shape[:-2], ta_.shape[-2])
    out = _trapezoid(times, np.sum(ta_ * ta_, axis=-1))
    return float(out) if out.ndim == 0 else out


def mechanical_work(t: ArrayLike, tau: ArrayLike, qd: ArrayLike) -> float | Array:
    """``∫ Σ_j |τ_j q̇_j| dt`` [J], exact for the piecewise-linear joint powers."""
    times, p = _power(t, tau, qd)
    out = _positive_part_integral(times, p) + _positive_part_integral(times, -p)
    return float(out) if out.ndim == 0 else out


def positive_work(t: ArrayLike, tau: ArrayLike, qd: ArrayLike) -> float | Array:
    """``∫ Σ_j max(τ_j q̇_j, 0) dt`` [J], exact for the piecewise-linear joint powers."""
    times, p = _power(t, tau, qd)
    out = _positive_part_integral(times, p)
    return float(out) if out.ndim == 0 else out


@dataclass(frozen=True)
class TrajectoryCosts:
    """The three costs of one trajectory (floats) or of a batch (arrays of the batch shape).

    Attributes
    ----------
    torque_squared
        ``∫ τᵀτ dt`` [N² m² s].
    work
        ``∫ Σ |τ_j q̇_j| dt`` [J].
    positive_work
        ``∫ Σ max(τ_j q̇_j, 0) dt`` [J].
    """

    torque_squared: float | Array
    work: float | Array
    positive_work: float | Array

    @property
    def net_work(self) -> float | Array:
        """``∫ Σ τ_j q̇_j dt = 2 W_pos − W_abs`` [J]: the energy put into the arm."""
        return 2.0 * self.positive_work - self.work


def trajectory_costs(t: ArrayLike, tau: ArrayLike, qd: ArrayLike) -> TrajectoryCosts:
    """All three costs of a sampled trajectory (quadrature: module docstring)."""
    times, p = _power(t, tau, qd)
    ta_ = floats(tau, "tau")
    jtt = _trapezoid(times, np.sum(ta_ * ta_, axis=-1))
    pos = _positive_part_integral(times, p)
    neg = _positive_part_integral(times, -p)
    if jtt.ndim == 0:
        return TrajectoryCosts(float(jtt), float(pos + neg), float(pos))
    return TrajectoryCosts(jtt, pos + neg, pos)
