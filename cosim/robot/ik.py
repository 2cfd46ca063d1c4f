"""Inverse kinematics: numerical damped least squares, closed form, and the best solution.

* :func:`ik` -- damped least squares (Levenberg-Marquardt) from a seed ``q0``, with
  error-adaptive damping and a damping floor, step limiting, rejection of steps that do
  not lower the error (divergence guard), NaN guards, joint limits and seeded random
  restarts. Success is decided by the pose error in metres and radians (defaults 1e-10 m
  and 1e-9 rad), never by a squared norm.
* :func:`ik_all` -- every closed-form solution of a UR-type arm (:mod:`cosim.robot._ik_ur`).
* :func:`branch_signs` -- the (shoulder, elbow, wrist) branch labels of a configuration.

Choosing one closed-form solution (``ik_best``, by travel or by energy) is
:mod:`cosim.robot.selection`.

Targets ``T`` must be rigid transforms: finite, bottom row ``[0, 0, 0, 1]``, rotation
orthonormal to 1e-9 (``max |RᵀR - I|``) with ``det R = +1``; anything else raises
:class:`~cosim.errors.InputError` naming the argument. An unreachable target is not an
error: :func:`ik` returns a failed :class:`IKResult` and :func:`ik_all` an empty
``(0, 6)`` array, each with the reason.

Damped least squares
--------------------
With the pose error ``e = [p* - p; log(R* Rᵀ)]`` (base frame, ``log`` the rotation vector)
and the weight ``W = diag(1, 1, 1, w², w², w²)`` (``w`` [m/rad] makes 1 rad of orientation
error count like ``w`` metres of position error, so neither dominates), each iteration
solves ::

    (Jᵀ W J + λ I) Δq = Jᵀ W e,        λ = μ E + λ_floor,   E = ½ eᵀ W e

(Sugihara's error-adaptive damping: strong far from the target and near singularities,
vanishing at convergence down to the floor ``λ_floor``), scales ``Δq`` so that
``max |Δq_i| <= max_step``, clips ``q + Δq`` to the joint limits, and accepts the step only
if ``E`` decreases (then ``μ`` is halved, not below 1); otherwise ``μ`` grows eightfold and
the step is retried. An attempt ends when the tolerances are met, after
``max_iterations`` iterations, when stalled (12 rejections in a row, or ``E`` not halved
over 10 iterations while ``E > 1e-10``: a local minimum, typically the stretched elbow
q3 = 0 reaching for a target on the other shoulder side, or a joint limit; closer to the
target slow progress is allowed to go on, as near singular targets), or on a non-finite
value. Failed
attempts restart from configurations drawn uniformly within the joint limits (clipped to
±π) by ``np.random.default_rng(seed)`` (:func:`restart_configurations`); the attempt that
converged, else the one with the least ``E``, is returned.

Defaults (``w = 0.2`` m/rad, ``λ_floor = 1e-12``, ``max_step = 0.5`` rad, 100 iterations
per attempt, 40 restarts) were tuned on random UR5e targets from one fixed seed
configuration: about 20 iterations on average, 10 % of the targets need a restart (those
near the workspace boundary or a singular pose), and about 1 in 40,000 fails. A larger
floor slows the final convergence near singular targets (where ``σ_min² ~ λ_floor``).
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass
from typing import Literal, NamedTuple, overload

import numpy as np
from numba import njit
from numpy.typing import NDArray

from cosim.errors import CosimError, InputError
from cosim.robot._ik_ur import REASONS, branch_signs_kernel, ik_all_kernel, ur_geometry
from cosim.robot._linalg import cholesky_solve
from cosim.robot._validate import (
    finite_floats,
    finite_real,
    floats,
    integer,
    not_finite,
    real,
)
from cosim.robot.kinematics import chain_arrays, jacobian_into, joint_angles, rotation_parts
from cosim.robot.model import ArmModel, as_model

Array = NDArray[np.float64]

__all__ = [
    "IKResult",
    "IKSolutions",
    "branch_signs",
    "check_transform",
    "ik",
    "ik_all",
    "nearest_equivalents",
    "reachable",
    "restart_configurations",
]

#: Orthonormality tolerance of a target rotation, ``max |RᵀR - I|``.
RIGID_TOL = 1e-9

_CONVERGED, _MAX_ITER, _STALLED, _NONFINITE = 0, 1, 2, 3
#: An attempt stalls after this many rejected steps in a row (module docstring).
MAX_REJECTIONS = 12
#: :func:`dls_kernel` codes for a bad seed (1-4 are :func:`transform_status` codes of T).
Q0_NOT_FINITE, Q0_OUTSIDE_LIMITS = 10, 20
_STATUS = {
    _MAX_ITER: "iteration limit reached",
    _STALLED: "stalled (local minimum or joint limit)",
    _NONFINITE: "non-finite step",
}


class IKResult(NamedTuple):
    """Outcome of :func:`ik` (an immutable named tuple: fields by name).

    Attributes
    ----------
    q
        ``(n,)`` joint angles [rad] within the joint limits: the solution, or on failure
        the best configuration found (always finite).
    success
        Whether ``position_error <= tol_position`` and ``orientation_error <=
        tol_orientation``.
    iterations
        Iterations over all attempts.
    position_error, orientation_error
        Final pose error [m], [rad] (:func:`cosim.robot.kinematics.pose_error`).
    history
        ``(iterations + attempts, 2)``: position and orientation error at the start of
        every attempt and after every iteration, attempts one after another.
    reason
        ``"converged"``, or why it failed.
    restarts
        Random restarts used (0 when the seed ``q0`` converged).
    """

    q: Array
    success: bool
    iterations: int
    position_error: float
    orientation_error: float
    history: Array
    reason: str
    restarts: int = 0

    def __repr__(self) -> str:
        q = np.array2string(self.q, precision=6)
        return (
            f"IKResult(success={self.success}, q={q}, iterations={self.iterations}, "
            f"position_error={self.position_error:.3g}, "
            f"orientation_error={self.orientation_error:.3g}, reason={self.reason!r})"
        )


@dataclass(frozen=True, eq=False)
class IKSolutions:
    """Closed-form solutions with their branches, from ``ik_all(..., with_reason=True)``.

    Attributes
    ----------
    q
        ``(k, 6)``, ``k <= 8``, angles wrapped to (-π, π]; ``(0, 6)`` when out of reach.
    branches
        ``(k, 3)`` int: (shoulder, elbow, wrist) signs, as
        :func:`branch_signs`.
    reason
        ``""`` when ``k > 0``, otherwise why there is no solution.
    q6_adjusted
        True when the wrist is singular and the caller's ``q6`` put the wrist point out of
        the elbow's reach, so that some solutions carry the nearest ``q6`` that does not
        (their ``q[:, 5]`` differs from the ``q6`` asked for; :func:`ik_all`).
    """

    q: Array
    branches: NDArray[np.int64]
    reason: str
    q6_adjusted: bool = False

    def __len__(self) -> int:
        return int(self.q.shape[0])


# ----------------------------------------------------------------------------- validation


@njit(cache=True)
def transform_status(T: Array) -> tuple[int, float]:
    """(code, value) for a 4x4 ``T``: 0 rigid; 1 not finite; 2 bottom row not [0, 0, 0, 1]
    (value: its max deviation); 3 ``max |RᵀR - I|`` = value > :data:`RIGID_TOL`;
    4 ``det R`` = value < 0 (a reflection)."""
    for i in range(4):
        for j in range(4):
            if not math.isfinite(T[i, j]):
                return 1, 0.0
    bottom = max(abs(T[3, 0]), abs(T[3, 1]), abs(T[3, 2]), abs(T[3, 3] - 1.0))
    if bottom > 1e-12:
        return 2, bottom
    dev = 0.0
    for i in range(3):
        for j in range(3):
            g = T[0, i] * T[0, j] + T[1, i] * T[1, j] + T[2, i] * T[2, j]
            dev = max(dev, abs(g - (1.0 if i == j else 0.0)))
    if dev > RIGID_TOL:
        return 3, dev
    det = (
        T[0, 0] * (T[1, 1] * T[2, 2] - T[1, 2] * T[2, 1])
        - T[0, 1] * (T[1, 0] * T[2, 2] - T[1, 2] * T[2, 0])
        + T[0, 2] * (T[1, 0] * T[2, 1] - T[1, 1] * T[2, 0])
    )
    if det < 0.0:
        return 4, det
    return 0, 0.0


def _transform_error(name: str, code: int, value: float) -> InputError:
    what = {
        1: "must be finite (no nan or inf)",
        2: f"is not a rigid transform: bottom row must be [0, 0, 0, 1] (off by {value:.3g})",
        3: f"is not a rigid transform: rotation not orthonormal (max |RᵀR - I| = {value:.3g}"
        f" > {RIGID_TOL:g})",
        4: "is not a rigid transform: rotation has det = -1 (a reflection)",
    }[code]
    return InputError(f"{name}: {what}")


def check_transform(T: object, name: str = "T") -> Array:
    """``T`` as a float ``(4, 4)`` array, or InputError naming ``name`` (module docstring)."""
    T = np.ascontiguousarray(floats(T, name))
    if T.shape != (4, 4):
        raise InputError(f"{name}: expected a 4x4 transform, got shape {T.shape}")
    code, value = transform_status(T)
    if code:
        raise _transform_error(name, code, value)
    return T


def _check_q(model: ArmModel, q: object, name: str) -> Array:
    q = floats(q, name)
    if q.shape != (model.n,):
        raise InputError(f"{name}: expected shape ({model.n},), got {q.shape}")
    return finite_floats(q, name)


def _check_candidates(model: ArmModel, candidates: object) -> Array:
    """Joint vectors ``(k, n)`` (one ``(n,)`` vector is ``k = 1``), finite."""
    c = finite_floats(candidates, "candidates")
    if c.ndim == 1:
        c = c[None]
    if c.ndim != 2 or c.shape[1] != model.n:
        raise InputError(f"candidates: expected shape (k, {model.n}), got {c.shape}")
    return c


# ----------------------------------------------------------------------------- DLS kernel


@njit(cache=True)
def _pose_residual(
    T: Array, Tt: Array, w: float, e: Array, re: Array
) -> tuple[float, float, float]:
    """``e`` (6,) = [p* - p; w log(R* Rᵀ)]; returns (position error, angle, E = ½|e|²).
    ``re`` (3, 3) is scratch (it receives ``R* Rᵀ``)."""
    ex = Tt[0, 3] - T[0, 3]
    ey = Tt[1, 3] - T[1, 3]
    ez = Tt[2, 3] - T[2, 3]
    for i in range(3):
        for j in range(3):
            re[i, j] = Tt[i, 0] * T[j, 0] + Tt[i, 1] * T[j, 1] + Tt[i, 2] * T[j, 2]
    vx, vy, vz, sn, cs = rotation_parts(re)
    angle = math.atan2(sn, cs)
    if sn > 1e-6 or cs > 0.0:
        scale = angle / sn if sn > 1e-300 else 1.0
        ox, oy, oz = vx * scale, vy * scale, vz * scale
    else:  # angle near π: the axis from the symmetric part (R + Rᵀ)/2 = c I + (1 - c) a aᵀ
        best = 0
        for i in range(1, 3):
            if re[i, i] > re[best, best]:
                best = i
        col = np.empty(3)
        for i in range(3):
            col[i] = 0.5 * (re[i, best] + re[best, i]) - (cs if i == best else 0.0)
        norm = math.sqrt(col[0] ** 2 + col[1] ** 2 + col[2] ** 2)
        sgn = -1.0 if col[0] * vx + col[1] * vy + col[2] * vz < 0.0 else 1.0
        ox, oy, oz = (sgn * angle * col[0] / norm, sgn * angle * col[1] / norm,
                      sgn * angle * col[2] / norm)  # fmt: skip
    e[0] = ex
    e[1] = ey
    e[2] = ez
    e[3] = w * ox
    e[4] = w * oy
    e[5] = w * oz
    E = 0.0
    for i in range(6):
        E += e[i] * e[i]
    return math.sqrt(ex * ex + ey * ey + ez * ez), angle, 0.5 * E


@njit(cache=True)
def _dls_attempt(
    chain: Array,
    q_min: Array,
    q_max: Array,
    Tt: Array,
    q_init: Array,
    tol_p: float,
    tol_o: float,
    max_iter: int,
    w: float,
    floor: float,
    max_step: float,
    q_res: Array,
    hist: Array,
    h0: int,
) -> tuple[int, int, float, float, float]:
    """One DLS attempt from ``q_init`` (formulas: module docstring).

    ``q_res`` (n,) receives the final configuration; ``hist[h0 : h0 + it + 1]`` the error
    at the start and after every iteration. Returns (status, iterations, position error,
    orientation error, E).
    """
    n = chain.shape[0]
    J = np.empty((6, n))
    T = np.empty((4, 4))
    e = np.empty(6)
    Jn = np.empty((6, n))
    Tn = np.empty((4, 4))
    en = np.empty(6)
    q = np.empty(n)
    qn = np.empty(n)
    A = np.empty((n, n))
    g = np.empty(n)
    dq = np.empty(n)
    W = np.empty((2, 4, 4))  # jacobian_into scratch, one allocation per attempt
    P = np.empty((2, n, 3))
    R3 = np.empty((3, 3))  # _pose_residual scratch
    for i in range(n):
        q[i] = min(max(q_init[i], q_min[i]), q_max[i])
    jacobian_into(chain, q, J, T, W, P)
    pe, oe, E = _pose_residual(T, Tt, w, e, R3)
    hist[h0, 0] = pe
    hist[h0, 1] = oe
    w2 = w * w
    mu = 1.0
    rejects = 0
    it = 0
    status = _MAX_ITER
    E_mark = E
    while True:
        if not math.isfinite(E):
            status = _NONFINITE
            break
        if pe <= tol_p and oe <= tol_o:
            status = _CONVERGED
            break
        if it >= max_iter:
            status = _MAX_ITER
            break
        if rejects >= MAX_REJECTIONS:
            status = _STALLED
            break
        if it % 10 == 0 and it > 0:
            if 0.5 * E_mark < E and E > 1e-10:
                status = _STALLED
                break
            E_mark = E
        it += 1
        lam = mu * E + floor
        for i in range(n):
            gi = 0.0
            for r in range(6):
                gi += J[r, i] * e[r] * (1.0 if r < 3 else w)
            g[i] = gi
            for j in range(i, n):
                a = J[0, i] * J[0, j] + J[1, i] * J[1, j] + J[2, i] * J[2, j]
                b = J[3, i] * J[3, j] + J[4, i] * J[4, j] + J[5, i] * J[5, j]
                A[i, j] = a + w2 * b
                A[j, i] = a + w2 * b
            A[i, i] += lam
        if not cholesky_solve(A, g, dq):
            status = _NONFINITE
            break
        big = 0.0
        for i in range(n):
            big = max(big, abs(dq[i]))
        if not math.isfinite(big):
            status = _NONFINITE
            break
        scale = max_step / big if big > max_step else 1.0
        for i in range(n):
            qn[i] = min(max(q[i] + scale * dq[i], q_min[i]), q_max[i])
        jacobian_into(chain, qn, Jn, Tn, W, P)
        pn, on, En = _pose_residual(Tn, Tt, w, en, R3)
        if En < E:
            q, qn = qn, q
            J, Jn = Jn, J
            T, Tn = Tn, T
            e, en = en, e
            pe, oe, E = pn, on, En
            mu = max(0.5 * mu, 1.0)
            rejects = 0
        else:
            mu *= 8.0
            rejects += 1
        hist[h0 + it, 0] = pe
        hist[h0 + it, 1] = oe
    for i in range(n):
        q_res[i] = q[i]
    return status, it, pe, oe, E


@njit(cache=True)
def dls_kernel(
    chain: Array,
    limits: Array,
    Tt: Array,
    q0: Array,
    starts: Array,
    tol_p: float,
    tol_o: float,
    max_iter: int,
    w: float,
    floor: float,
    max_step: float,
    q_out: Array,
) -> tuple[int, int, float, int, int, int, float, float, Array]:
    """Validated DLS from ``q0`` (n,), then from each row of ``starts`` (S, n) in turn
    until one converges (algorithm: module docstring).

    ``limits`` is (2, n): ``q_min``, ``q_max``; the scalars are the options of :func:`ik`
    (``w`` the orientation weight, ``floor`` the damping floor). ``q_out`` (n,) receives
    the converged (else the lowest-error) configuration.

    Returns ``(code, joint, value, status, iterations, attempts, position error,
    orientation error, history)``: ``code`` is 0, a :func:`transform_status` code of
    ``Tt`` (``value`` as there), :data:`Q0_NOT_FINITE` or :data:`Q0_OUTSIDE_LIMITS` (then
    ``joint`` is the 0-based index of the bad entry of ``q0`` and ``value`` that entry;
    else ``joint`` is -1); ``status`` that of the attempt kept; ``history`` (rows used, 2).
    """
    n = chain.shape[0]
    code, value = transform_status(Tt)
    if code:
        return code, -1, value, _NONFINITE, 0, 0, np.inf, np.inf, np.empty((0, 2))
    for j in range(n):
        if not math.isfinite(q0[j]):
            return Q0_NOT_FINITE, j, q0[j], _NONFINITE, 0, 0, np.inf, np.inf, np.empty((0, 2))
        if q0[j] < limits[0, j] or q0[j] > limits[1, j]:
            return Q0_OUTSIDE_LIMITS, j, q0[j], _NONFINITE, 0, 0, np.inf, np.inf, np.empty((0, 2))
    S = starts.shape[0] + 1
    hist = np.empty((S * (max_iter + 1), 2))
    q = np.empty(n)
    best_E = np.inf
    best_status, best_p, best_o = _NONFINITE, np.inf, np.inf
    total = 0
    # h is typed int64 from its first use: a literal 0 would compile _dls_attempt once
    # more, for Literal[int](0)
    h = np.int64(0)
    attempts = 0
    # one buffer of each, so that _dls_attempt is compiled for one set of array types
    # whatever the caller's arrays are (read-only or writable limits and seeds)
    start = np.empty(n)
    q_min = limits[0].copy()
    q_max = limits[1].copy()
    for s in range(S):
        attempts += 1
        for j in range(n):
            start[j] = q0[j] if s == 0 else starts[s - 1, j]
        status, it, pe, oe, E = _dls_attempt(chain, q_min, q_max, Tt, start, tol_p, tol_o,
                                             max_iter, w, floor, max_step, q, hist,
                                             h)  # fmt: skip
        total += it
        h += it + 1
        if status == _CONVERGED or (math.isfinite(E) and best_E > E) or s == 0:
            best_E = E if math.isfinite(E) else np.inf
            best_status, best_p, best_o = status, pe, oe
            for i in range(n):
                q_out[i] = q[i]
        if status == _CONVERGED:
            break
    return 0, -1, 0.0, best_status, total, attempts, best_p, best_o, hist[:h]


class _Context:
    """Per-model arrays of :func:`ik`, derived once: the chain, the limits (2, n) and the
    restart seeds per (count, seed).

    The limits and the seeds are writable arrays that only :func:`dls_kernel` sees (it
    reads them): the Cartesian tracker (:mod:`cosim.robot.trajectory._cartesian`) passes
    writable arrays too, and numba compiles a kernel once per set of argument types,
    read-only or not. :func:`restart_configurations` hands out read-only views."""

    __slots__ = ("chain", "limits", "starts")

    def __init__(self, model: ArmModel):
        self.chain = chain_arrays(model)
        self.limits = np.stack([model.q_min, model.q_max])
        self.starts: dict[tuple[int, int], Array] = {}


_CONTEXTS: weakref.WeakKeyDictionary[ArmModel, _Context] = weakref.WeakKeyDictionary()


def _context(model: ArmModel) -> _Context:
    ctx = _CONTEXTS.get(model)
    if ctx is None:
        ctx = _CONTEXTS[model] = _Context(model)
    return ctx


def restart_configurations(model: ArmModel, restarts: int, seed: int) -> Array:
    """The ``(restarts, n)`` restart seeds of :func:`ik`: uniform within the joint limits
    clipped to ±π, drawn by ``np.random.default_rng(seed)``.

    They depend only on the model, the count and the seed, so they are drawn once and
    cached (read-only).
    """
    model = as_model(model)
    n, s = integer(restarts, "restarts"), integer(seed, "seed")
    if n < 0 or s < 0:
        raise InputError(f"restarts, seed: must be >= 0, got {n}, {s}")
    view = _restart_draw(model, _context(model), n, s).view()
    view.setflags(write=False)
    return view


def _restart_draw(model: ArmModel, ctx: _Context, restarts: int, seed: int) -> Array:
    cache = ctx.starts
    key = (restarts, seed)
    starts = cache.get(key)
    if starts is None:
        lo = np.maximum(model.q_min, -np.pi)
        hi = np.minimum(model.q_max, np.pi)
        starts = np.random.default_rng(seed).uniform(lo, hi, size=(int(restarts), model.n))
        cache[key] = starts
    return starts


# ----------------------------------------------------------------------------- public


def ik(
    model: ArmModel,
    T: object,
    q0: object,
    *,
    tol_position: float = 1e-10,
    tol_orientation: float = 1e-9,
    max_iterations: int = 100,
    restarts: int = 40,
    seed: int = 0,
    orientation_weight: float = 0.2,
    damping_floor: float = 1e-12,
    max_step: float = 0.5,
) -> IKResult:
    """Numerical IK by damped least squares (algorithm: module docstring).

    Parameters
    ----------
    model
        The arm.
    T
        ``(4, 4)`` target base->flange pose (a rigid transform).
    q0
        ``(n,)`` seed [rad], finite and within the joint limits. Avoid singular seeds
        (``q = 0`` is singular at the elbow and the wrist).
    tol_position, tol_orientation
        Success thresholds on the pose error [m], [rad].
    max_iterations
        Iterations per attempt.
    restarts
        Random restarts after the seed fails (0: none); see
        :func:`restart_configurations`.
    seed
        Seed of the restart draw (``np.random.default_rng(seed)``).
    orientation_weight
        ``w`` [m/rad]: how many metres one radian of orientation error counts for.
    damping_floor
        ``λ_floor``, the least damping (units of ``Jᵀ W J``, m²).
    max_step
        Largest joint step per iteration [rad].

    Returns
    -------
    IKResult
        Never NaN; ``success`` False with ``reason`` when no attempt converged (e.g. an
        unreachable target).

    Raises
    ------
    InputError
        ``T`` not a finite rigid 4x4 transform, ``q0`` of the wrong shape, not finite or
        outside the limits, or invalid options.
    """
    if type(model) is not ArmModel:  # the per-call cost: skip the call when it is
        model = as_model(model)
    Tt = np.ascontiguousarray(floats(T, "T"))
    if Tt.shape != (4, 4):
        raise InputError(f"T: expected a 4x4 transform, got shape {Tt.shape}")
    q0a = np.ascontiguousarray(floats(q0, "q0"))
    if q0a.shape != (model.n,):
        raise InputError(f"q0: expected shape ({model.n},), got {q0a.shape}")
    if not (Tt.flags.writeable and q0a.flags.writeable):  # one kernel signature (_Context)
        Tt, q0a = Tt.copy(), q0a.copy()
    tol_p, tol_o, w, floor, step = (
        tol_position, tol_orientation, orientation_weight, damping_floor, max_step
    )  # fmt: skip
    iters_max, n_restarts, seed_ = max_iterations, restarts, seed
    # the per-call cost: the type checks only when the options are not plain floats/ints
    if not (type(tol_p) is float and type(tol_o) is float and type(w) is float
            and type(floor) is float and type(step) is float):  # fmt: skip
        tol_p, tol_o = real(tol_p, "tol_position"), real(tol_o, "tol_orientation")
        w, floor = real(w, "orientation_weight"), real(floor, "damping_floor")
        step = real(step, "max_step")
    if not (type(iters_max) is int and type(n_restarts) is int and type(seed_) is int):
        iters_max = integer(iters_max, "max_iterations")
        n_restarts, seed_ = integer(n_restarts, "restarts"), integer(seed_, "seed")
    if not (tol_p > 0 and tol_o > 0 and iters_max >= 1 and n_restarts >= 0 and w > 0
            and floor >= 0 and step > 0 and seed_ >= 0):  # fmt: skip
        raise InputError(
            "ik options: tolerances, orientation_weight and max_step must be > 0, "
            "max_iterations >= 1, restarts, seed and damping_floor >= 0"
        )
    ctx = _context(model)
    starts = _restart_draw(model, ctx, n_restarts, seed_)
    q = np.empty(model.n)
    code, j, value, status, iters, attempts, pe, oe, hist = dls_kernel(
        ctx.chain, ctx.limits, Tt, q0a, starts, tol_p, tol_o, iters_max, w, floor, step, q,
    )  # fmt: skip
    if code == Q0_NOT_FINITE:
        raise not_finite("q0")
    if code == Q0_OUTSIDE_LIMITS:
        raise InputError(f"q0: joint {j + 1} = {value:.6g} rad is outside its limits "
                         f"[{model.q_min[j]:.6g}, {model.q_max[j]:.6g}]")  # fmt: skip
    if code:
        raise _transform_error("T", code, value)
    if status == _CONVERGED:
        reason = "converged"
    else:
        reason = (f"no convergence from q0 and {attempts - 1} restarts ({_STATUS[status]}); "
                  f"best position error {pe:.3g} m, orientation error {oe:.3g} rad")  # fmt: skip
        hint = _reach_hint(model, Tt)
        if hint:
            reason += f"; {hint}"
    return IKResult(q, status == _CONVERGED, iters, pe, oe, hist, reason, attempts - 1)


def _reach_hint(model: ArmModel, T: Array) -> str:
    """Why the closed form finds no solution, for a UR-type arm ('' otherwise)."""
    try:
        g = ur_geometry(model)
    except CosimError:  # not UR-type: no hint
        return ""
    out = np.empty((8, 6))
    br = np.empty((8, 3), dtype=np.int64)
    k, code, _ = ik_all_kernel(g.params, g.base_inv, g.flange_inv, g.delta, T, 0.0, out, br)
    return f"closed form: {REASONS[code]}" if k == 0 else ""


@overload
def ik_all(
    model: ArmModel, T: object, q6: float = ..., *, with_reason: Literal[False] = ...
) -> Array | list[Array]: ...
@overload
def ik_all(
    model: ArmModel, T: object, q6: float = ..., *, with_reason: Literal[True]
) -> IKSolutions | list[IKSolutions]: ...
def ik_all(
    model: ArmModel, T: object, q6: float = 0.0, *, with_reason: bool = False
) -> Array | list[Array] | IKSolutions | list[IKSolutions]:
    """Every closed-form IK solution of a UR-type arm (formulas: :mod:`cosim.robot._ik_ur`).

    Parameters
    ----------
    model
        A UR-type arm (either D-H convention); otherwise ConfigError.
    T
        ``(4, 4)`` target pose, or ``(N, 4, 4)`` for a batch (rigid transforms).
    q6
        Joint 6's angle [rad] where the wrist is singular (``sin θ5 = 0``: q6 is free
        and q2, q3, q4 follow it). If this value leaves the wrist point out of the
        elbow's reach, it is replaced by the nearest q6 that does not (the wrist point
        mid-annulus; :mod:`cosim.robot._ik_ur`) and ``IKSolutions.q6_adjusted`` says so:
        the returned ``q[:, 5]`` is then not the caller's value.
    with_reason
        Return :class:`IKSolutions` (solutions, branch signs, the reason when there is
        none) instead of the bare array.

    Returns
    -------
    ndarray or list
        ``(k, 6)``, ``k <= 8`` distinct solutions, angles wrapped to (-π, π] (fixed branch
        order: shoulder +, - outermost, then wrist, then elbow); ``(0, 6)`` when out of
        reach (``with_reason=True`` says why). A batch gives a list of N such results.
        Solutions may lie outside the joint limits (see
        :func:`cosim.robot.selection.ik_best`).
    """
    if type(model) is not ArmModel:  # the per-call cost: skip the call when it is
        model = as_model(model)
    g = ur_geometry(model)
    Ts = np.ascontiguousarray(floats(T, "T"))
    single = Ts.shape == (4, 4)
    if not single and not (Ts.ndim == 3 and Ts.shape[1:] == (4, 4)):
        raise InputError(f"T: expected shape (4, 4) or (N, 4, 4), got {Ts.shape}")
    if not (type(q6) is float and math.isfinite(q6)):
        q6 = finite_real(q6, "q6")
    if single and not with_reason:  # the per-call fast path
        one = np.empty((8, 6))
        br1 = np.empty((8, 3), dtype=np.int64)
        code, value, k = _ik_all_one(g.params, g.base_inv, g.flange_inv, g.delta, Ts, q6, one,
                                     br1)  # fmt: skip
        if code:
            raise _transform_error("T", code, value)
        return one[:k]
    Tb = Ts.reshape(-1, 4, 4)
    out = np.empty((Tb.shape[0], 8, 6))
    br = np.empty((Tb.shape[0], 8, 3), dtype=np.int64)
    counts = np.empty(Tb.shape[0], dtype=np.int64)
    reasons = np.empty(Tb.shape[0], dtype=np.int64)
    adjusted = np.empty(Tb.shape[0], dtype=np.bool_)
    bad, code, value = _ik_all_batch(g.params, g.base_inv, g.flange_inv, g.delta, Tb, q6, out,
                                     br, counts, reasons, adjusted)  # fmt: skip
    if bad >= 0:
        raise _transform_error("T" if single else f"T[{bad}]", code, value)
    if with_reason:
        res = [
            IKSolutions(
                out[i, : counts[i]],
                br[i, : counts[i]],
                "" if counts[i] else REASONS[int(reasons[i])],
                bool(adjusted[i]),
            )
            for i in range(Tb.shape[0])
        ]
        return res[0] if single else res
    sols = [out[i, : counts[i]] for i in range(Tb.shape[0])]
    return sols[0] if single else sols


def reachable(model: ArmModel, T: object, q6: float = 0.0) -> NDArray[np.bool_]:
    """Whether :func:`ik_all` has a solution for each pose of ``T`` (N, 4, 4): the
    closed-form workspace of a UR-type arm (joint limits not applied), ``(N,)`` bool.

    Raises ConfigError for a chain that is not UR-type, InputError for a ``T`` that is
    not a batch of rigid transforms.
    """
    model = as_model(model)
    g = ur_geometry(model)
    Tb = np.ascontiguousarray(floats(T, "T"))
    if not (Tb.ndim == 3 and Tb.shape[1:] == (4, 4)):
        raise InputError(f"T: expected shape (N, 4, 4), got {Tb.shape}")
    N = Tb.shape[0]
    counts = np.empty(N, dtype=np.int64)
    bad, code, value = _ik_all_batch(
        g.params, g.base_inv, g.flange_inv, g.delta, Tb, finite_real(q6, "q6"),
        np.empty((N, 8, 6)), np.empty((N, 8, 3), dtype=np.int64), counts,
        np.empty(N, dtype=np.int64), np.empty(N, dtype=np.bool_),
    )  # fmt: skip
    if bad >= 0:
        raise _transform_error(f"T[{bad}]", code, value)
    return counts > 0


@njit(cache=True)
def _ik_all_one(
    params: Array,
    base_inv: Array,
    flange_inv: Array,
    delta: Array,
    T: Array,
    q6: float,
    out: Array,
    branches: NDArray[np.int64],
) -> tuple[int, float, int]:
    """Validated :func:`ik_all_kernel` of one pose: (transform_status code, value, k)."""
    code, value = transform_status(T)
    if code:
        return code, value, 0
    k, _, _ = ik_all_kernel(params, base_inv, flange_inv, delta, T, q6, out, branches)
    return 0, 0.0, k


@njit(cache=True)
def _ik_all_batch(
    params: Array,
    base_inv: Array,
    flange_inv: Array,
    delta: Array,
    T: Array,
    q6: float,
    out: Array,
    branches: NDArray[np.int64],
    counts: NDArray[np.int64],
    reasons: NDArray[np.int64],
    adjusted: NDArray[np.bool_],
) -> tuple[int, int, float]:
    """:func:`ik_all_kernel` over ``T`` (N, 4, 4) into ``out``, ``branches``, ``counts``,
    ``reasons`` and ``adjusted`` (q6 replaced); returns (first bad index or -1, its
    :func:`transform_status` code, value)."""
    for i in range(T.shape[0]):
        code, value = transform_status(T[i])
        if code:
            return i, code, value
        counts[i], reasons[i], adjusted[i] = ik_all_kernel(
            params, base_inv, flange_inv, delta, T[i], q6, out[i], branches[i]
        )
    return -1, 0, 0.0


def nearest_equivalents(model: ArmModel, candidates: Array, q_now: Array) -> tuple[Array, Array]:
    """Move every joint of every candidate to its 2π-equivalent nearest ``q_now`` within the
    joint limits.

    Returns ``(q, ok)``: ``q`` (k, n) the moved candidates and ``ok`` (k,) bool, False where
    some joint has no equivalent within its limits.
    """
    model = as_model(model)
    q_now = _check_q(model, q_now, "q_now")
    c = _check_candidates(model, candidates)
    base = q_now + np.remainder(c - q_now + np.pi, 2 * np.pi) - np.pi  # nearest, any limits
    shifts = np.array([0.0, -2 * np.pi, 2 * np.pi, -4 * np.pi, 4 * np.pi])
    options = base[..., None] + shifts  # (k, n, 5), nearest first
    inside = (options >= model.q_min[:, None]) & (options <= model.q_max[:, None])
    dist = np.where(inside, np.abs(options - q_now[:, None]), np.inf)
    pick = np.argmin(dist, axis=-1)
    q = np.take_along_axis(options, pick[..., None], axis=-1)[..., 0]
    ok = np.all(np.isfinite(np.take_along_axis(dist, pick[..., None], axis=-1)[..., 0]), axis=1)
    return q, ok


def branch_signs(model: ArmModel, q: object) -> NDArray[np.int64]:
    """IK branch labels (shoulder, elbow, wrist), each +1 or -1, of a UR-type arm.

    They are the labels of :func:`ik_all`: the solution of branch
    ``(σ_s, σ_e, σ_w)`` has ``branch_signs == (σ_s, σ_e, σ_w)`` (away from the singular
    poses, where two branches meet and the label of the meeting point is +1). In the
    Hawkins angles ``θ = q + δ`` of :mod:`cosim.robot._ik_ur`:

    * shoulder ``σ_s``: ``θ1 = φ + π/2 + σ_s acos(d4 / r)``, ``(r, φ)`` the polar
      coordinates of the wrist centre; computed as ``sign(sin(θ1 - φ - π/2))``;
    * elbow ``σ_e = sign(sin θ3)``;
    * wrist ``σ_w = sign(sin θ5)``.

    ``q`` (6,) gives ``(3,)``; ``(N, 6)`` gives ``(N, 3)``. Raises ConfigError for a chain
    that is not UR-type.
    """
    model = as_model(model)
    q = joint_angles(model, q)
    g = ur_geometry(model)
    chain = chain_arrays(model)
    qs = q.reshape(-1, model.n)
    out = np.empty((qs.shape[0], 3), dtype=np.int64)
    for k in range(qs.shape[0]):
        if not branch_signs_kernel(chain, g.params, g.base_inv, g.flange_inv, g.delta, qs[k],
                                   out[k]):  # fmt: skip
            raise not_finite("q", k if q.ndim == 2 else -1)
    return out[0] if q.ndim == 1 else out
