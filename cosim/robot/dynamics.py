"""Rigid-arm dynamics: inverse and forward dynamics, mass matrix, gravity, Coriolis, energy.

The equation of motion of the arm, joint side, is::

    τ = M(q) q̈ + C(q, q̇) q̇ + g(q) + τ_f(q̇)
    M(q) = M_rigid(q) + diag(N² Jm)                 reflected rotor inertia (armature)
    τ_f(q̇) = b ⊙ q̇ + τc ⊙ tanh(q̇ / w)               viscous + smooth Coulomb friction

``N`` is ``gear_ratio``, ``Jm`` ``rotor_inertia`` (motor side), ``b`` ``viscous``, ``τc``
``coulomb`` and ``w`` ``coulomb_velocity`` of the arm file's ``[motors]`` table (all zero
for a rigid arm). ``tanh`` regularises the Coulomb sign function: it reaches 76 % of
``τc`` at ``|q̇| = w`` and 99.9 % at ``4 w``, and has the finite slope ``τc / w`` at rest, so
fixed-step integrators do not chatter. The armature is the usual diagonal rotor model
(the rotor's gyroscopic coupling with the link is neglected; pinocchio's ``armature`` is
the same model). Gravity ``g`` is a vector in the base frame, default ``[0, 0, -9.81]``
m/s²; the payload of the model (:class:`~cosim.robot.model.Payload`) is merged into the
last link as one rigid body.

Every function takes an :class:`~cosim.robot.model.ArmModel` (an object carrying one as
``.model``, such as an :class:`~cosim.robot.arm.Arm`, is accepted too:
:func:`~cosim.robot.model.as_model`) and arrays whose last axis is the joint axis ``n``:
``q`` of shape ``(n,)`` gives one answer, ``(..., n)`` (a trajectory, time-major) gives
one per row. Arguments are validated (shape, finiteness,
named in the :class:`~cosim.errors.InputError`); ``motors=False`` drops the armature and
friction; ``gravity=`` overrides the gravity vector.

Algorithms (formulas in :mod:`cosim.robot._dyn_kernels`): recursive Newton–Euler in link
frames for ``τ``; the composite-rigid-body algorithm on world-frame joint axes for ``M``;
the Christoffel-symbol Coriolis matrix (``Ṁ − 2C`` skew-symmetric; pinocchio's
``computeCoriolisMatrix`` is the same matrix); energies from the link velocities.

Forward dynamics is ``q̈ = M⁻¹ (τ − h)`` with ``h = C q̇ + g + τ_f`` from one RNEA pass
at ``q̈ = 0``, ``M`` from CRBA on the same joint transforms, and a hand-written Cholesky
solve. It was chosen over the articulated-body algorithm by measurement: part 3 of
``benchmarks/dynamics.py`` runs both, written in the same style (numba, link frames, the
same inlined chain primitives), in one compiled loop over 10,000 states; they agree to
3e-13 relative, and M⁻¹(τ − h) took 1.55 µs per state against 2.37 µs for ABA (RNEA alone
0.84 µs). For six joints the O(n³) Cholesky of a 6x6 matrix is cheap, while ABA's
6x6 articulated-inertia updates and transforms cost more than CRBA's 3x3 composite sums.

Numba kernels
-------------
For numba-compiled tick loops the kernels are exported with plain-array arguments (no
validation; they return an int status, 0 = ok, see :mod:`cosim.robot._dyn_kernels`)::

    P = kernel_params(model)          # KernelParams: the arrays below, payload merged
    rnea_kernel(P.pre, P.post, P.offset, P.mass, P.com, P.inertia, P.armature, P.viscous,
                P.coulomb, P.coulomb_velocity, q, qd, qdd, gravity, out)        # out (n,)
    forward_dynamics_kernel(<same 10 arrays>, q, qd, tau, gravity, out)        # out (n,)
    rk4_step_kernel(<same 10 arrays>, q, qd, tau, gravity, dt, q_out, qd_out)
    mass_matrix_kernel(P.pre, P.post, P.offset, P.mass, P.com, P.inertia, P.armature,
                       q, out)                                                  # out (n, n)
    coriolis_kernel(P.pre, P.post, P.offset, P.mass, P.com, P.inertia, q, qd, out)
    energy_kernel(P.pre, P.post, P.offset, P.mass, P.com, P.inertia, P.armature,
                  q, qd, gravity, out)                                # out[0] T, out[1] V

with ``pre``, ``post`` (n, 4, 4), ``com`` (n, 3), ``inertia`` (n, 3, 3) about the COM in
link axes, everything else (n,) and ``gravity`` (3,), all float64. The kernels are small
(they copy their arguments into C-contiguous scratch and run the one compiled loop of
each formula) and inline into the numba function that calls them; pass the
C-contiguous arrays of :func:`kernel_params` so that every caller shares that loop.
``q_out``/``qd_out`` of the RK4 step may alias ``q``/``qd``.
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numba import types as _nt
from numpy.typing import ArrayLike, NDArray

from cosim.errors import InputError
from cosim.robot import _dyn_kernels as _k
from cosim.robot._dyn_kernels import (
    coriolis_kernel,
    energy_kernel,
    forward_dynamics_kernel,
    mass_matrix_kernel,
    rk4_step_kernel,
    rnea_kernel,
)
from cosim.robot._validate import floats, integer, not_finite, real
from cosim.robot.model import ArmModel, as_model

Array = NDArray[np.float64]

__all__ = [
    "GRAVITY",
    "Energy",
    "KernelParams",
    "TorqueCheck",
    "check_torque",
    "coriolis",
    "coriolis_kernel",
    "energy",
    "energy_kernel",
    "forward_dynamics",
    "forward_dynamics_kernel",
    "friction",
    "gravity",
    "integrate_rk4",
    "inverse_dynamics",
    "kernel_params",
    "mass_matrix",
    "mass_matrix_kernel",
    "merge_payload",
    "nonlinear_effects",
    "rk4_step_kernel",
    "rnea_kernel",
]

#: Default gravity [m/s²] in the base frame.
GRAVITY: tuple[float, float, float] = (0.0, 0.0, -9.81)
_G_DEFAULT = np.array(GRAVITY)


# ------------------------------------------------------------------ parameter packs


class KernelParams(NamedTuple):
    """The arm as the plain arrays the kernels take (payload merged into the last link).

    Attributes
    ----------
    pre, post
        (n, 4, 4) ``joint_pre``/``joint_post`` of the canonical chain.
    offset
        (n,) ``theta_offset`` [rad].
    mass, com, inertia
        (n,), (n, 3), (n, 3, 3): link mass [kg], COM [m] in link frame, inertia about the
        COM [kg m²] in link axes; the last link includes the payload.
    armature
        (n,) reflected rotor inertia ``gear_ratio² · rotor_inertia`` [kg m²].
    viscous, coulomb, coulomb_velocity
        (n,) friction law ``viscous q̇ + coulomb tanh(q̇ / coulomb_velocity)``.
    pack
        All of the above in one flat array of ``50 n`` values (the layout of
        :func:`cosim.robot._dyn_kernels.unpack`), for the packed entry points.
    """

    pre: Array
    post: Array
    offset: Array
    mass: Array
    com: Array
    inertia: Array
    armature: Array
    viscous: Array
    coulomb: Array
    coulomb_velocity: Array
    pack: Array


def merge_payload(model: ArmModel) -> tuple[Array, Array, Array]:
    """Link masses, COMs and inertias with the payload merged into the last link.

    Returns
    -------
    mass, com, inertia
        (n,), (n, 3), (n, 3, 3). For the last link, with ``d = c − c'`` and
        ``d_p = c_p − c'``::

            m' = m + m_p,  c' = (m c + m_p c_p) / m'
            I' = I + m (|d|² 1 − d dᵀ) + I_p + m_p (|d_p|² 1 − d_p d_pᵀ)
    """
    model = as_model(model)
    mass = np.array(model.mass, dtype=np.float64)
    com = np.array(model.com, dtype=np.float64)
    inertia = np.array(model.inertia, dtype=np.float64)
    pl = model.payload
    if pl.mass > 0.0:
        m, c, Il = mass[-1], com[-1], inertia[-1]
        mp, cp, Ip = pl.mass, np.asarray(pl.com, float), np.asarray(pl.inertia, float)
        mt = m + mp
        ct = (m * c + mp * cp) / mt
        d, dp = c - ct, cp - ct
        eye = np.eye(3)
        inertia[-1] = (
            Il + m * (d @ d * eye - np.outer(d, d)) + Ip + mp * (dp @ dp * eye - np.outer(dp, dp))
        )
        mass[-1], com[-1] = mt, ct
    elif np.any(pl.inertia):
        inertia[-1] = inertia[-1] + pl.inertia  # a massless rotor-like tool: inertia only
    return mass, com, inertia


def _build(model: ArmModel, motors: bool) -> Array:
    """The flat parameter pack of ``model`` (layout: :func:`cosim.robot._dyn_kernels.unpack`)."""
    n = model.n
    mass, com, inertia = merge_payload(model)
    if motors:
        armature = model.gear_ratio**2 * model.rotor_inertia
        viscous = np.array(model.viscous, dtype=np.float64)
        coulomb = np.array(model.coulomb, dtype=np.float64)
    else:
        armature, viscous, coulomb = np.zeros(n), np.zeros(n), np.zeros(n)
    parts = (
        model.joint_pre,
        model.joint_post,
        model.theta_offset,
        mass,
        com,
        inertia,
        armature,
        viscous,
        coulomb,
        model.coulomb_velocity,
    )
    pack = np.concatenate([np.ascontiguousarray(x, dtype=np.float64).ravel() for x in parts])
    assert pack.shape == (_k.PACK_WIDTH * n,)
    return pack


# model id -> (pack with motors, pack without, n). Keyed by id() rather than a
# WeakKeyDictionary (3x faster to look up); weakref.finalize drops the entry when the model
# dies, so an id is never reused while its entry exists. The packs never leave this module
# (kernel_params hands out copies), so nothing can change a model's dynamics through them.
_ENTRIES: dict[int, tuple[Array, Array, int]] = {}


def _entry(model: ArmModel) -> tuple[Array, Array, int]:
    e = _ENTRIES.get(id(model))
    if e is None:
        m = as_model(model)
        if m is not model:  # an Arm: the entry of its model
            return _entry(m)
        e = (_build(model, True), _build(model, False), model.n)
        _ENTRIES[id(model)] = e
        weakref.finalize(model, _ENTRIES.pop, id(model), None)
    return e


def kernel_params(model: ArmModel, *, motors: bool = True) -> KernelParams:
    """The kernel arrays of ``model``: a fresh copy per call (the named arrays are views
    into its ``pack``), so writing them cannot change the model's dynamics.

    ``motors=False`` gives zero armature and friction. Call it once, outside the loop
    that uses the arrays (it copies ``50 n`` values).

    Why copies and not read-only views of the shared pack: numba types a read-only array
    differently, so a compiled loop calling the kernels with read-only arrays compiles a
    second specialisation of every dynamics loop (measured: +24 s CPU on a cold cache for
    ID, FD and M), and read-only arrays are dispatched ~0.1 µs slower per call.
    """
    e = _entry(model)
    pack = (e[0] if motors else e[1]).copy()
    # the views, by numpy: the compiled unpack would cost a second of compiling a run's
    # set-up (a block's parameters) for what is slicing and reshaping
    unpack = getattr(_k.unpack, "py_func", _k.unpack)
    return KernelParams(*unpack(pack, e[2]), pack)


# ----------------------------------------------------------------------- validation

_ARG_OF_STATUS = {_k.BAD_Q: 0, _k.BAD_QD: 1, _k.BAD_QDD: 2}


def _arg(x: ArrayLike, n: int, name: str) -> Array:
    a = floats(x, name)
    if a.ndim == 0 or a.shape[-1] != n:
        raise InputError(f"{name}: expected shape ({n},) or (N, {n}), got {a.shape}")
    return a


def _args(n: int, names: tuple[str, ...], values: tuple[ArrayLike, ...]) -> list[Array]:
    """Convert and check arrays that must share one shape (..., n)."""
    arrays = [_arg(v, n, name) for name, v in zip(names, values, strict=True)]
    for name, a in zip(names[1:], arrays[1:], strict=True):
        if a.shape != arrays[0].shape:
            raise InputError(f"{name}: shape {a.shape} does not match {names[0]} {arrays[0].shape}")
    return arrays


def _gravity(gravity: ArrayLike | None) -> Array:
    if gravity is None:
        return _G_DEFAULT
    g = np.array(floats(gravity, "gravity"))  # a private, writable, contiguous copy
    if g.shape != (3,):
        raise InputError(f"gravity: expected 3 finite numbers, got shape {g.shape}")
    if not np.all(np.isfinite(g)):
        raise InputError(f"gravity: expected 3 finite numbers, got {np.array2string(g)}")
    return g


def _fail(status: int, row: int, names: tuple[str, ...]) -> InputError:
    at = f" (row {row})" if row >= 0 else ""
    if status in _ARG_OF_STATUS and _ARG_OF_STATUS[status] < len(names):
        return not_finite(names[_ARG_OF_STATUS[status]], row)
    if status == _k.NOT_PD:
        return InputError(f"mass matrix is not positive definite{at}: check the model inertias")
    return InputError(f"result is not finite{at}: inputs too large ({', '.join(names)})")


def _rows(a: Array) -> Array:
    """(..., n) -> C-contiguous, writable (B, n): the one array type the batch kernels are
    compiled for."""
    return np.require(a.reshape(-1, a.shape[-1]), np.float64, ("C", "W"))


def _batched(
    kernel: Callable[..., tuple[int, int]],
    pack: Array,
    arrays: list[Array],
    extra: tuple[Array, ...],
    out_tail: tuple[int, ...],
    names: tuple[str, ...],
) -> Array:
    """Run a batch kernel over the rows of ``arrays`` (..., n); output (..., *out_tail)."""
    lead = arrays[0].shape[:-1]
    out = np.empty((math.prod(lead), *out_tail))
    st, row = kernel(pack, *[_rows(a) for a in arrays], *extra, out)
    if st:
        raise _fail(st, row if lead else -1, names)
    return out.reshape((*lead, *out_tail))


# ------------------------------------------------------------------------ functions

_ND = np.ndarray

# The fast path hands the caller's arrays straight to a packed kernel compiled for exactly
# one signature -- read-only, any-layout 1-D float64 inputs (every 1-D float64 array
# converts to it), C-contiguous output -- and closed to further compilation. numba's
# dispatcher then does the type check in C (no Python-side dtype or layout tests); the
# kernel checks the lengths and finiteness. Anything else (another dtype, a list, a batch
# in qd only) raises TypeError there and takes the general path.
_RO1 = _nt.Array(_nt.float64, 1, "A", readonly=True)
_C1 = _nt.Array(_nt.float64, 1, "C")
_C2 = _nt.Array(_nt.float64, 2, "C")
_FAST_SIGNATURES = {
    _k.rnea_packed: _nt.int64(_C1, _RO1, _RO1, _RO1, _RO1, _C1),
    _k.forward_dynamics_packed: _nt.int64(_C1, _RO1, _RO1, _RO1, _RO1, _C1),
    _k.mass_matrix_packed: _nt.int64(_C1, _RO1, _C2),
}


def _fast(dispatcher: Any) -> Any:
    """``dispatcher`` with its one fast-path signature, compiled (or loaded from numba's
    cache) on its first use in the process, then closed to further compilation.

    Per kernel, not all three at once: a program that only asks for ``M(q)`` (the
    ArmDynamics block's set-up check) does not compile RNEA and forward dynamics (measured:
    17.5 s of the 72 s CPU of a first run of arm_quintic on a loaded 2-core machine)."""
    if dispatcher._can_compile:
        dispatcher.compile(_FAST_SIGNATURES[dispatcher])
        dispatcher.disable_compile()
    return dispatcher


_ID_NAMES = ("q", "qd", "qdd")
_FD_NAMES = ("q", "qd", "tau")


def inverse_dynamics(
    model: ArmModel,
    q: ArrayLike,
    qd: ArrayLike,
    qdd: ArrayLike,
    *,
    gravity: ArrayLike | None = None,
    motors: bool = True,
) -> Array:
    """Joint torques ``τ = M(q) q̈ + C(q, q̇) q̇ + g(q) + τ_f(q̇)`` by recursive Newton–Euler.

    Parameters
    ----------
    model
        The arm (its payload and, with ``motors``, its armature and friction included).
    q, qd, qdd
        Joint positions [rad], velocities [rad/s], accelerations [rad/s²]: (n,) or
        (..., n), all of the same shape.
    gravity
        (3,) gravity in the base frame [m/s²]; default :data:`GRAVITY`.
    motors
        Include the armature ``N² Jm q̈`` and the friction ``τ_f(q̇)``.

    Returns
    -------
    tau
        Joint torques [N m], the shape of ``q``.
    """
    e = _ENTRIES.get(id(model)) or _entry(model)
    g = _G_DEFAULT if gravity is None else _gravity(gravity)
    if type(q) is _ND and q.ndim == 1:  # fast path (see _FAST_SIGNATURES)
        out = np.empty(e[2])
        try:
            kernel = _fast(_k.rnea_packed)
            if kernel(e[0] if motors else e[1], q, qd, qdd, g, out) == 0:
                return out
        except TypeError:
            pass
    arrays = _args(e[2], _ID_NAMES, (q, qd, qdd))
    tau = _batched(_k.rnea_batch, e[0] if motors else e[1], arrays, (g,), (e[2],), _ID_NAMES)
    return tau


def nonlinear_effects(
    model: ArmModel,
    q: ArrayLike,
    qd: ArrayLike,
    *,
    gravity: ArrayLike | None = None,
    motors: bool = True,
) -> Array:
    """``h(q, q̇) = C(q, q̇) q̇ + g(q) + τ_f(q̇)``: the torque at ``q̈ = 0`` (shape of ``q``)."""
    e = _ENTRIES.get(id(model)) or _entry(model)
    q, qd = _args(e[2], ("q", "qd"), (q, qd))
    return inverse_dynamics(model, q, qd, np.zeros(q.shape), gravity=gravity, motors=motors)


def gravity(model: ArmModel, q: ArrayLike, *, gravity: ArrayLike | None = None) -> Array:
    """Gravity torque ``g(q) = ∂V/∂q`` [N m], ``V = −Σ m_i gᵀ c_i(q)``; the shape of ``q``."""
    e = _ENTRIES.get(id(model)) or _entry(model)
    (q,) = _args(e[2], ("q",), (q,))
    z = np.zeros(q.shape)
    return inverse_dynamics(model, q, z, z, gravity=gravity, motors=False)


def mass_matrix(model: ArmModel, q: ArrayLike, *, motors: bool = True) -> Array:
    """Joint-space mass matrix ``M(q)`` [kg m²] by the composite-rigid-body algorithm.

    Parameters
    ----------
    q
        (n,) or (..., n) joint positions [rad].
    motors
        Add the armature ``N² Jm`` to the diagonal.

    Returns
    -------
    M
        (n, n) or (..., n, n), symmetric positive definite.
    """
    e = _ENTRIES.get(id(model)) or _entry(model)
    n = e[2]
    if type(q) is _ND and q.ndim == 1:
        out = np.empty((n, n))
        try:
            kernel = _fast(_k.mass_matrix_packed)
            if kernel(e[0] if motors else e[1], q, out) == 0:
                return out
        except TypeError:
            pass
    (qa,) = _args(n, ("q",), (q,))
    return _batched(_k.mass_matrix_batch, e[0] if motors else e[1], [qa], (), (n, n), ("q",))


def coriolis(model: ArmModel, q: ArrayLike, qd: ArrayLike) -> Array:
    """Coriolis/centrifugal matrix ``C(q, q̇)`` [kg m²/s]: the Christoffel-symbol matrix,
    with ``C q̇`` the velocity-product torque and ``Ṁ − 2C`` skew-symmetric (formula:
    :func:`coriolis_kernel`); (n, n) or (..., n, n). The armature does not enter ``C``.
    """
    e = _ENTRIES.get(id(model)) or _entry(model)
    n = e[2]
    arrays = _args(n, ("q", "qd"), (q, qd))
    return _batched(_k.coriolis_batch, e[1], arrays, (), (n, n), ("q", "qd"))


def forward_dynamics(
    model: ArmModel,
    q: ArrayLike,
    qd: ArrayLike,
    tau: ArrayLike,
    *,
    gravity: ArrayLike | None = None,
    motors: bool = True,
) -> Array:
    """Joint accelerations ``q̈ = M(q)⁻¹ (τ − C(q, q̇) q̇ − g(q) − τ_f(q̇))`` [rad/s²].

    RNEA for the bias torque, CRBA for ``M`` and a Cholesky solve (why: module
    docstring). ``q, qd, tau`` are (n,) or (..., n) of one shape; the result has it too.
    """
    e = _ENTRIES.get(id(model)) or _entry(model)
    g = _G_DEFAULT if gravity is None else _gravity(gravity)
    if type(q) is _ND and q.ndim == 1:
        out = np.empty(e[2])
        try:
            kernel = _fast(_k.forward_dynamics_packed)
            if kernel(e[0] if motors else e[1], q, qd, tau, g, out) == 0:
                return out
        except TypeError:
            pass
    arrays = _args(e[2], _FD_NAMES, (q, qd, tau))
    pack = e[0] if motors else e[1]
    return _batched(_k.forward_dynamics_batch, pack, arrays, (g,), (e[2],), _FD_NAMES)


class Energy(NamedTuple):
    """Mechanical energy [J] (scalars, or arrays of the leading shape of ``q``)."""

    kinetic: Array | float
    potential: Array | float

    @property
    def total(self) -> Array | float:
        """``kinetic + potential``."""
        return self.kinetic + self.potential


def energy(
    model: ArmModel,
    q: ArrayLike,
    qd: ArrayLike,
    *,
    gravity: ArrayLike | None = None,
    motors: bool = True,
) -> Energy:
    """Kinetic and potential energy.

    ``T = ½ Σ_i (m_i |v_{c_i}|² + ω_iᵀ I_i ω_i) + ½ Σ_j N_j² Jm_j q̇_j²`` from the link
    velocities (so ``T = ½ q̇ᵀ M q̇`` is a check, not the definition) and
    ``V = −Σ_i m_i gᵀ c_i`` (zero with every COM at the base origin). ``motors=False``
    drops the rotor term.

    Returns
    -------
    Energy
        ``(kinetic, potential)``: floats for (n,) input, arrays of shape ``q.shape[:-1]``
        otherwise.
    """
    e = _ENTRIES.get(id(model)) or _entry(model)
    arrays = _args(e[2], ("q", "qd"), (q, qd))
    g = _gravity(gravity)
    out = _batched(_k.energy_batch, e[0] if motors else e[1], arrays, (g,), (2,), ("q", "qd"))
    if arrays[0].ndim == 1:
        return Energy(float(out[0]), float(out[1]))
    return Energy(out[..., 0], out[..., 1])


def friction(model: ArmModel, qd: ArrayLike) -> Array:
    """Joint friction ``τ_f = b ⊙ q̇ + τc ⊙ tanh(q̇ / w)`` [N m]; the shape of ``qd``."""
    e = _ENTRIES.get(id(model)) or _entry(model)
    arrays = _args(e[2], ("qd",), (qd,))
    return _batched(_k.friction_batch, e[0], arrays, (), (e[2],), ("qd",))


def integrate_rk4(
    model: ArmModel,
    q0: ArrayLike,
    qd0: ArrayLike,
    tau: ArrayLike,
    dt: float,
    steps: int,
    *,
    gravity: ArrayLike | None = None,
    motors: bool = True,
) -> tuple[Array, Array]:
    """Integrate ``q̈ = FD(q, q̇, τ)`` with classical RK4 at a fixed step, ``τ`` held.

    Parameters
    ----------
    q0, qd0, tau
        (n,) initial state and the constant joint torque.
    dt
        Step [s], > 0.
    steps
        Number of steps, >= 0.

    Returns
    -------
    q, qd
        (steps + 1, n) each: the state at ``t_k = k dt`` (row 0 is the initial state).
    """
    e = _ENTRIES.get(id(model)) or _entry(model)
    n = e[2]
    q0, qd0, tau = _args(n, ("q0", "qd0", "tau"), (q0, qd0, tau))
    for name, a in (("q0", q0), ("qd0", qd0), ("tau", tau)):
        if a.ndim != 1:
            raise InputError(f"{name}: expected shape ({n},), got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise not_finite(name)
    h = real(dt, "dt")
    if not (math.isfinite(h) and h > 0.0):
        raise InputError(f"dt: must be a finite number > 0, got {dt!r}")
    if integer(steps, "steps") < 0:
        raise InputError(f"steps: must be an integer >= 0, got {steps!r}")
    P = e[0] if motors else e[1]
    Q = np.empty((int(steps) + 1, n))
    QD = np.empty((int(steps) + 1, n))
    # private, writable, contiguous copies: the one array type rk4_run is compiled for (a
    # caller's read-only array, e.g. a row of a Results table, compiled it a second time)
    st, k = _k.rk4_run(
        P,
        np.array(q0, order="C"),
        np.array(qd0, order="C"),
        np.array(tau, order="C"),
        _gravity(gravity),
        h,
        int(steps),
        Q,
        QD,
    )
    if st:  # the inputs are finite: a non-finite RK4 stage is the integration diverging
        raise InputError(
            f"integration diverged at step {k} (t = {k * h:g} s): the state "
            "is no longer finite; reduce dt"
        )
    return Q, QD


@dataclass(frozen=True)
class TorqueCheck:
    """Result of :func:`check_torque`.

    Attributes
    ----------
    ok
        Every ``|τ_j| <= tau_max_j``.
    ratio
        ``|τ| / tau_max``, the shape of ``tau``.
    max_ratio
        The largest ratio.
    worst
        Index of the largest ratio into ``tau`` (a tuple; its last entry is the joint).
    """

    ok: bool
    ratio: Array
    max_ratio: float
    worst: tuple[int, ...]

    def __str__(self) -> str:
        state = "within" if self.ok else "EXCEEDS"
        row = "" if len(self.worst) == 1 else f" row {self.worst[:-1]}"
        return (
            f"torque {state} limits: max |tau|/tau_max = {self.max_ratio:.3g} at joint "
            f"{self.worst[-1] + 1}{row}"
        )


def check_torque(model: ArmModel, tau: ArrayLike) -> TorqueCheck:
    """Compare joint torques (n,) or (..., n) with the model's ``tau_max``."""
    model = as_model(model)
    t = _arg(tau, model.n, "tau")
    if t.size == 0:
        raise InputError(f"tau: needs at least one sample, got shape {t.shape}")
    if not np.all(np.isfinite(t)):
        raise not_finite("tau")
    ratio = np.abs(t) / model.tau_max
    idx = np.unravel_index(int(np.argmax(ratio)), ratio.shape)
    worst = tuple(int(i) for i in idx)
    max_ratio = float(ratio[idx])
    return TorqueCheck(ok=max_ratio <= 1.0, ratio=ratio, max_ratio=max_ratio, worst=worst)
