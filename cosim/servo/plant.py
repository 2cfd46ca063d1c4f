"""Joint servo plants: the parameters of docs/servo.md and the transfer functions a PID sees.

Everything is **link side** (at the gearbox output): angles in rad, torques in N·m. The
derived quantities are ``J = N²·Jm`` (reflected rotor inertia), ``B = N²·Bm`` (reflected
motor viscous friction), ``τ_max = N·Kt·i_max`` and ``ω_c = 2π·f_c``.

Transfer functions (all from the torque command ``u`` [N·m])
------------------------------------------------------------
:func:`servo_tf` — the servo alone, as each mode of the ServoPlant block has it:

* bench:    ``θ/u = 1 / (J s² + B s)``                        (motor on a test bench)
* rigid:    ``τ/u = ω_c² / (s² + 2ζω_c s + ω_c²)``            (the drive's torque loop)
* flexible: ``τ/u = (c s + k) / (J s² + (B + c) s + k)``      (the link held still, q = 0)

:func:`joint_plant` — one joint of the arm, linearised at a configuration ``q``, from the
torque command to the link angle ``q_j``:

* rigid (default): ``1 / ((J + M_jj) s² + B s)``, optionally times the torque-loop lag
  ``ω_c² / (s² + 2ζω_c s + ω_c²)`` (``torque_loop=True``);
* flexible: the two-mass model of the flexible mode with the link inertia ``M_jj``,
  ``(c s + k) / (s·(J M s³ + (J c + M (B + c)) s² + (k (J + M) + B c) s + B k))``, which
  resonates at :func:`coupled_frequency` ``sqrt(k (1/J + 1/M))``.

``M_jj`` is the diagonal entry of the **rigid** arm's mass matrix
(``mass_matrix(model, q, motors=False)``): the arm file's own armature is left out and the
reflected rotor inertia ``N²·Jm`` of the :class:`ServoParams` is added here, so that
parameters passed explicitly (``params=``) are the ones the plant uses. The diagonal entry
is the inertia the joint sees when the other joints are held by their own (stiff) servos.
Coulomb friction and current saturation are nonlinear and not part of the linearisation.

The arm file's ``[motors]`` table holds ``gear_ratio``, ``rotor_inertia`` (motor side),
``viscous`` (joint side), ``coulomb`` (joint side) and ``coulomb_velocity``;
:func:`from_arm` converts ``viscous`` to the motor-side ``motor_viscous = viscous / N²``
and takes the other servo parameters (torque constant, current limit, gear stiffness,
torque loop) from docs/servo.md's defaults unless given.

``control`` and ``cosim.robot`` are imported inside the functions that use them.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from cosim.errors import ConfigError, InputError, did_you_mean
from cosim.servo._checks import positive

if TYPE_CHECKING:
    from control import TransferFunction

    from cosim.robot.arm import Arm
    from cosim.robot.model import ArmModel

Array = NDArray[np.float64]
Mode = Literal["rigid", "flexible", "bench"]
MODES: tuple[str, ...] = ("rigid", "flexible", "bench")  # index = the block's integer code

#: the parameters each mode of the ServoPlant block reads (the others are errors when given)
USES: dict[str, tuple[str, ...]] = {
    "rigid": ("gear_ratio", "torque_constant", "current_limit", "torque_bandwidth",
              "torque_damping", "tau0"),
    "flexible": ("gear_ratio", "rotor_inertia", "motor_viscous", "torque_constant",
                 "current_limit", "coulomb", "coulomb_velocity", "gear_stiffness",
                 "gear_damping", "q0", "tau0", "link_inertia"),
    "bench": ("gear_ratio", "rotor_inertia", "motor_viscous", "torque_constant",
              "current_limit", "coulomb", "coulomb_velocity", "theta0"),
}  # fmt: skip

__all__ = [
    "MODES",
    "ServoParams",
    "coupled_frequency",
    "from_arm",
    "joint_plant",
    "link_inertia",
    "servo_tf",
]

# name -> (rule, allow inf); rules: "> 0", ">= 0"
_RULES: dict[str, tuple[str, bool]] = {
    "gear_ratio": ("> 0", False),
    "rotor_inertia": (">= 0", False),
    "motor_viscous": (">= 0", False),
    "torque_constant": ("> 0", False),
    "current_limit": ("> 0", True),
    "coulomb": (">= 0", False),
    "coulomb_velocity": ("> 0", False),
    "gear_stiffness": ("> 0", False),
    "gear_damping": (">= 0", False),
    "torque_bandwidth": ("> 0", False),
    "torque_damping": ("> 0", False),
}


@dataclass(frozen=True, eq=False)
class ServoParams:
    """The parameters of one joint servo, or of ``n`` joints (docs/servo.md's table).

    Every numeric field is a scalar (shared by every joint) or a 1-D array with one value
    per joint; the arrays of one instance all have the same length :attr:`n`. Arrays are
    stored as read-only float64 copies, scalars as ``float``.

    Parameters
    ----------
    gear_ratio
        N, harmonic drive ratio (> 0). Default 101.
    rotor_inertia
        Jm [kg·m²], motor side (>= 0; > 0 in the bench and flexible modes). Default 1e-4.
    motor_viscous
        Bm [N·m·s/rad], motor side (>= 0). Default 0.
    torque_constant
        Kt [N·m/A] (> 0). Default 0.11.
    current_limit
        i_max [A] (> 0; inf: no saturation). Default inf.
    coulomb
        τc [N·m] at the output (>= 0). Default 0.
    coulomb_velocity
        w [rad/s], smoothing velocity of the Coulomb term (> 0). Default 0.01.
    gear_stiffness
        k [N·m/rad], torsional stiffness (flexible mode, > 0). Default 3e4.
    gear_damping
        c [N·m·s/rad], torsional damping (flexible mode, >= 0). Default 0.
    torque_bandwidth
        f_c [Hz], torque-loop bandwidth (rigid mode, > 0). Default 1000.
    torque_damping
        ζ, damping of the torque loop (rigid mode, > 0). Default 0.7.
    substeps
        m, RK4 sub-steps per communication step (integer >= 1). Default 10.
    mode
        ``"rigid"``, ``"flexible"`` or ``"bench"`` (or the block's codes 0, 1, 2).

    Raises
    ------
    InputError
        ``ServoParams.<name>: ...`` naming the parameter (and the joint, 1-based).
    """

    gear_ratio: float | Array = 101.0
    rotor_inertia: float | Array = 1e-4
    motor_viscous: float | Array = 0.0
    torque_constant: float | Array = 0.11
    current_limit: float | Array = math.inf
    coulomb: float | Array = 0.0
    coulomb_velocity: float | Array = 0.01
    gear_stiffness: float | Array = 3e4
    gear_damping: float | Array = 0.0
    torque_bandwidth: float | Array = 1000.0
    torque_damping: float | Array = 0.7
    substeps: int = 10
    mode: Mode = "rigid"

    def __post_init__(self) -> None:
        n: int | None = None
        first = ""
        for name, (rule, allow_inf) in _RULES.items():
            value = _checked(name, getattr(self, name), rule, allow_inf)
            if isinstance(value, np.ndarray):
                if n is None:
                    n, first = value.shape[0], name
                elif value.shape[0] != n:
                    raise InputError(
                        f"ServoParams.{name}: has {value.shape[0]} values but {first} has {n} "
                        "(one value per joint, or a scalar)"
                    )
            object.__setattr__(self, name, value)
        object.__setattr__(self, "_n", n)
        m = self.substeps
        if isinstance(m, bool) or not isinstance(m, int | np.integer) or m < 1:
            raise InputError(f"ServoParams.substeps: must be an integer >= 1, got {m!r}")
        object.__setattr__(self, "substeps", int(m))
        mode = self.mode
        if isinstance(mode, int | np.integer) and not isinstance(mode, bool) and 0 <= mode < 3:
            mode = MODES[int(mode)]
        if mode not in MODES:
            raise InputError(
                f"ServoParams.mode: must be 'rigid', 'flexible' or 'bench' (0, 1, 2), got "
                f"{self.mode!r}{did_you_mean(str(self.mode), MODES)}"
            )
        object.__setattr__(self, "mode", mode)
        jm = np.atleast_1d(np.asarray(self.rotor_inertia))
        if mode != "rigid" and np.any(jm <= 0.0):
            j = int(np.argmax(jm <= 0.0))
            at = f" at joint {j + 1}" if jm.shape[0] > 1 else ""
            raise InputError(
                f"ServoParams.rotor_inertia: must be > 0 in the {mode} mode (the servo "
                f"integrates the rotor), got {float(jm[j])!r}{at}"
            )

    # ------------------------------------------------------------------ shape

    @property
    def n(self) -> int | None:
        """Number of joints the arrays describe; ``None`` when every field is a scalar."""
        return self._n  # type: ignore[attr-defined,no-any-return]

    def joint(self, j: int) -> ServoParams:
        """The parameters of joint ``j`` (0-based) alone, every field a scalar."""
        j = self._index(j)
        values = {
            name: float(v[j]) if isinstance(v := getattr(self, name), np.ndarray) else v
            for name in _RULES
        }
        return replace(self, **values)

    def value(self, name: str, j: int | None = None) -> float:
        """Parameter ``name`` of joint ``j`` (0-based) as a float; ``j`` may be omitted
        when the parameter is a scalar."""
        if name not in _RULES:
            raise InputError(f"ServoParams: unknown parameter {name!r}{did_you_mean(name, _RULES)}")
        v = getattr(self, name)
        if isinstance(v, np.ndarray):
            if j is None:
                raise InputError(
                    f"ServoParams.{name}: has one value per joint; pass the joint index"
                )
            return float(v[self._index(j)])
        if j is not None:
            self._index(j)
        return float(v)

    def _index(self, j: object) -> int:
        return _joint_index(j, self.n)

    # ------------------------------------------------------------------ derived

    @property
    def J(self) -> float | Array:
        """Reflected rotor inertia ``N²·Jm`` [kg·m²], link side."""
        return _derived(np.square(self.gear_ratio) * self.rotor_inertia)

    @property
    def B(self) -> float | Array:
        """Reflected motor viscous friction ``N²·Bm`` [N·m·s/rad], link side."""
        return _derived(np.square(self.gear_ratio) * self.motor_viscous)

    @property
    def tau_max(self) -> float | Array:
        """Torque limit ``N·Kt·i_max`` [N·m] at the output (inf: none)."""
        return _derived(np.multiply(self.gear_ratio, self.torque_constant) * self.current_limit)

    @property
    def omega_c(self) -> float | Array:
        """Torque-loop bandwidth ``2π·f_c`` [rad/s]."""
        return _derived(2.0 * math.pi * np.asarray(self.torque_bandwidth))

    # ------------------------------------------------------------------ files

    @classmethod
    def from_dict(
        cls, data: Mapping[str, Any], *, file: object | None = None, key: str | None = None
    ) -> ServoParams:
        """Build from a table (a diagram block's parameters, a TOML table).

        Unknown names and invalid values raise :class:`~cosim.errors.ConfigError` keyed
        ``<key>.<name>`` (``key`` is e.g. the block name) and naming ``file``.
        """
        valid = [f.name for f in fields(cls)]
        for name in data:
            if name not in valid:
                raise ConfigError(
                    f"unknown servo parameter{did_you_mean(name, valid)}",
                    file=file,
                    key=f"{key}.{name}" if key else name,
                )
        try:
            return cls(**dict(data))
        except InputError as exc:
            text = str(exc).removeprefix("ServoParams.")
            name, _, reason = text.partition(": ")
            raise ConfigError(reason, file=file, key=f"{key}.{name}" if key else name) from None


def _checked(name: str, value: object, rule: str, allow_inf: bool) -> float | Array:
    where = f"ServoParams.{name}"
    if isinstance(value, bool | str):
        raise InputError(f"{where}: must be a number or one number per joint, got {value!r}")
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(
            f"{where}: must be a number or one number per joint, got {value!r}"
        ) from None
    if arr.ndim > 1 or arr.size == 0:
        raise InputError(f"{where}: must be a number or a 1-D list, got shape {arr.shape}")
    bad_nan = np.isnan(arr)
    bad_inf = np.isinf(arr) & (not allow_inf or arr < 0)
    bad_rule = (arr <= 0.0) if rule == "> 0" else (arr < 0.0)
    bad = bad_nan | bad_inf | bad_rule
    if np.any(bad):
        j = int(np.argmax(np.atleast_1d(bad)))
        v = float(np.atleast_1d(arr)[j])
        at = f" at joint {j + 1}" if arr.ndim == 1 else ""
        finite = "" if allow_inf else "finite and "
        raise InputError(f"{where}: must be {finite}{rule}, got {v!r}{at}")
    if arr.ndim == 0:
        return float(arr)
    arr.setflags(write=False)
    return arr


def _derived(x: object) -> float | Array:
    arr = np.asarray(x, dtype=np.float64)
    return float(arr) if arr.ndim == 0 else arr


# --------------------------------------------------------------------------- arm files


def _model(model: object) -> ArmModel:
    """An ArmModel from an ArmModel, an Arm, a path or a shipped arm's name."""
    from cosim.robot.model import ArmModel, load_arm_model

    if isinstance(model, ArmModel):
        return model
    if isinstance(model, str | Path):
        return load_arm_model(model)
    inner = getattr(model, "model", None)  # cosim.robot.arm.Arm
    if isinstance(inner, ArmModel):
        return inner
    raise InputError(
        f"model: expected an ArmModel, an Arm or an arm file, got {type(model).__name__}"
    )


def from_arm(model: ArmModel | Arm | str | Path, **overrides: Any) -> ServoParams:
    """The servo parameters of every joint from an arm file's ``[motors]`` table.

    ``gear_ratio``, ``rotor_inertia``, ``coulomb`` and ``coulomb_velocity`` are taken as
    they are; the arm file's joint-side ``viscous`` becomes the motor-side
    ``motor_viscous = viscous / N²``. The parameters an arm file does not hold (torque
    constant, current limit, gear stiffness and damping, torque loop, substeps, mode)
    take docs/servo.md's defaults unless given in ``overrides`` (which may also replace
    the arm's own values, e.g. ``torque_constant=[0.11]*3 + [0.035]*3``).

    Raises
    ------
    ConfigError
        The arm file has no motor model (every rotor inertia 0, gear ratio 1) and the
        mode needs a rotor (``bench``, ``flexible``), or an override is invalid
        (keyed ``motors.<name>``, naming the arm file).
    """
    m = _model(model)
    values: dict[str, Any] = {
        "gear_ratio": np.array(m.gear_ratio),
        "rotor_inertia": np.array(m.rotor_inertia),
        "motor_viscous": np.array(m.viscous) / np.square(m.gear_ratio),
        "coulomb": np.array(m.coulomb),
        "coulomb_velocity": np.array(m.coulomb_velocity),
    }
    values.update(overrides)
    return ServoParams.from_dict(values, file=m.source, key="motors")


def link_inertia(model: ArmModel | Arm | str | Path, joint: int | str, q: ArrayLike) -> float:
    """``M_jj(q)`` [kg·m²]: the diagonal entry of the rigid arm's mass matrix (no
    armature) for joint ``joint`` at configuration ``q`` (n,); ``joint`` as in
    :func:`joint_plant`."""
    from cosim.robot.dynamics import mass_matrix

    m = _model(model)
    j = m.joint_index(joint)  # 0-based, 'joint K' (1-based) or the arm file's name
    qa = np.asarray(q, dtype=np.float64)
    if qa.shape != (m.n,):
        raise InputError(f"q: expected shape ({m.n},), got {qa.shape}")
    return float(mass_matrix(m, qa, motors=False)[j, j])


def _joint_index(joint: object, n: int | None) -> int:
    """``joint`` as an index into ``n`` joints (``None``: any index >= 0)."""
    if isinstance(joint, bool) or not isinstance(joint, int | np.integer):
        raise InputError(f"joint: expected an integer index, got {joint!r}")
    if n is None:
        if joint < 0:
            raise InputError(f"joint: index must be >= 0, got {joint}")
    elif not 0 <= joint < n:
        raise InputError(f"joint: index {joint} out of range for {n} joints (0..{n - 1})")
    return int(joint)


# --------------------------------------------------------------------------- transfer functions


def _scalar_params(params: ServoParams, joint: int | None) -> ServoParams:
    if not isinstance(params, ServoParams):
        raise InputError(f"params: expected a ServoParams, got {type(params).__name__}")
    if joint is None:
        if params.n is not None:
            raise InputError(
                f"joint: the parameters describe {params.n} joints; pass the joint index"
            )
        return params
    return params.joint(joint)


def servo_tf(
    params: ServoParams, joint: int | None = None, *, mode: Mode | None = None
) -> TransferFunction:
    """The servo's own transfer function from the torque command ``u`` [N·m].

    Parameters
    ----------
    params
        The servo parameters.
    joint
        Joint index (0-based); required when ``params`` holds per-joint arrays.
    mode
        Overrides ``params.mode``.

    Returns
    -------
    control.TransferFunction
        bench: ``θ/u = 1 / (J s² + B s)`` [rad/(N·m)]; rigid: ``τ/u = ω_c² / (s² + 2ζω_c s
        + ω_c²)`` [1]; flexible: ``τ/u = (c s + k) / (J s² + (B + c) s + k)`` with the link
        held still (q = 0) [1].
    """
    import control

    p = _scalar_params(params, joint)
    if mode is not None:
        p = replace(p, mode=mode)
    J, B = float(p.J), float(p.B)
    if p.mode == "bench":
        return control.tf([1.0], [J, B, 0.0])
    if p.mode == "rigid":
        return _torque_loop(p)
    k, c = float(p.gear_stiffness), float(p.gear_damping)
    return control.tf([c, k], [J, B + c, k])


def _torque_loop(p: ServoParams) -> TransferFunction:
    import control

    wc, zeta = float(p.omega_c), float(p.torque_damping)
    return control.tf([wc * wc], [1.0, 2.0 * zeta * wc, wc * wc])


def joint_plant(
    model: ArmModel | Arm | str | Path,
    joint: int | str,
    q: ArrayLike | None = None,
    *,
    params: ServoParams | None = None,
    load_inertia: float | None = None,
    torque_loop: bool = False,
    flexible: bool = False,
) -> TransferFunction:
    """The rigid linearisation a joint's position PID sees: torque command → link angle.

    Parameters
    ----------
    model
        The arm (ArmModel, Arm, arm file or shipped name).
    joint
        Which joint: a 0-based index into ``q`` (``2`` is the third joint), or, to say it
        the way the command line and the tables do, ``"joint 3"`` (counted from 1) or the
        arm file's name for it (``"elbow"``); see docs/design.md, "Joint numbering".
    q
        (n,) configuration [rad] at which ``M_jj`` is evaluated; not needed when
        ``load_inertia`` is given.
    params
        Servo parameters (default :func:`from_arm` of ``model``).
    load_inertia
        The link-side inertia ``M_jj`` [kg·m²] to use instead of the arm's (for
        robustness sweeps over the load).
    torque_loop
        Multiply by the rigid servo's torque-loop lag ``ω_c² / (s² + 2ζω_c s + ω_c²)``.
    flexible
        The flexible-joint (two-mass) plant instead of the rigid one (see the module
        docstring); the flexible servo has no torque loop.

    Returns
    -------
    control.TransferFunction
        ``1 / ((N²Jm + M_jj) s² + N²Bm s)`` [rad/(N·m)] (rigid), see the module docstring.
    """
    import control

    m = _model(model)
    j = m.joint_index(joint)  # 0-based, 'joint K' (1-based) or the arm file's name
    p = (from_arm(m) if params is None else params).joint(j)
    if flexible and torque_loop:
        raise InputError("torque_loop: the flexible servo has no torque loop (docs/servo.md)")
    if load_inertia is None:
        if q is None:
            raise InputError("q: a configuration is needed to evaluate M_jj (or pass load_inertia)")
        M = link_inertia(m, j, q)
    else:
        M = positive("load_inertia", load_inertia)
    J, B = float(p.J), float(p.B)
    if flexible:
        if J <= 0.0:
            raise InputError("params.rotor_inertia: must be > 0 for the flexible plant")
        k, c = float(p.gear_stiffness), float(p.gear_damping)
        den = [J * M, J * c + M * (B + c), k * (J + M) + B * c, B * k, 0.0]
        return control.tf([c, k], den)
    plant = control.tf([1.0], [J + M, B, 0.0])
    return plant * _torque_loop(p) if torque_loop else plant


def coupled_frequency(params: ServoParams, M_jj: ArrayLike, joint: int | None = None) -> Any:
    """The flexible mode's coupled frequency ``ω = sqrt(k·(1/J + 1/M_jj))`` [rad/s].

    ``J = N²·Jm``. With ``joint`` the parameters of that joint and a scalar ``M_jj``; without
    it, every joint at once (``M_jj`` (n,) or a scalar), broadcasting like numpy.
    """
    p = params if joint is None else params.joint(joint)
    J = np.asarray(p.J, dtype=np.float64)
    M = np.asarray(M_jj, dtype=np.float64)
    if np.any(J <= 0.0):
        raise InputError("params.rotor_inertia: must be > 0 for the flexible mode's frequency")
    if not np.all(np.isfinite(M)) or np.any(M <= 0.0):
        raise InputError(f"M_jj: must be finite and > 0, got {M_jj!r}")
    w = np.sqrt(np.asarray(p.gear_stiffness) * (1.0 / J + 1.0 / M))
    return float(w) if w.ndim == 0 else w
