"""The arm as data: D-H table, link inertia, limits and motor parameters, from a TOML file.

An :class:`ArmModel` is immutable and validated on construction. Every algorithm
(kinematics, dynamics) reads it; none writes it.

Frames
------
Both D-H conventions are reduced at load time to one canonical chain, so kinematics and
dynamics have a single implementation each. For joint ``i`` (0-based here)::

    T_link[i] = T_link[i-1] @ joint_pre[i] @ Rz(q[i] + theta_offset[i]) @ joint_post[i]

with ``T_link[-1] = I`` the base frame. The axis of joint ``i`` is the z axis of
``T_link[i-1] @ joint_pre[i]``. Link ``i``'s mass, centre of mass and inertia are
expressed in ``T_link[i]``, and the flange is ``T_link[n-1]``.

* standard D-H (row ``i`` holds ``a_i, d_i, alpha_i``):
  ``joint_pre = I``, ``joint_post = Tz(d_i) Tx(a_i) Rx(alpha_i)``;
* modified D-H (row ``i`` holds ``a_{i-1}, alpha_{i-1}, d_i``, Craig's convention):
  ``joint_pre = Rx(alpha_{i-1}) Tx(a_{i-1})``, ``joint_post = Tz(d_i)``.

File layout (every group carries a ``source`` line in the shipped files)::

    name = "UR5e"
    convention = "standard"          # or "modified"
    [dh]      a, d, alpha, theta_offset (optional, default 0)
    [links]   mass, com (n x 3), inertia (n x 6: Ixx, Ixy, Ixz, Iyy, Iyz, Izz about the COM)
    [limits]  q_min, q_max, qd_max, tau_max, qdd_max (optional, default inf)
    [motors]  (optional) gear_ratio (1), rotor_inertia (0), viscous (0), coulomb (0),
              coulomb_velocity (0.01 rad/s: the width of the smooth Coulomb law)
    [payload] (optional) mass, com (3), inertia (6), all at the flange frame

A key named ``source`` is allowed in every table and ignored.

The arm argument
----------------
Every algorithm of :mod:`cosim.robot` takes an :class:`ArmModel` and converts its
argument with :func:`as_model`. That also accepts any object whose ``model`` attribute
is an ArmModel -- the :class:`~cosim.robot.arm.Arm` facade -- by duck typing, so that
``fk(arm, q)`` works without this package's modules importing the facade built on top
of them (``cosim.robot.arm`` is imported by no module below it). Anything else is an
:class:`~cosim.errors.InputError` naming the argument:
``"model: expected an ArmModel or an Arm, got str"``.
"""

from __future__ import annotations

import difflib
import math
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from cosim.errors import ConfigError, InputError
from cosim.robot._transforms import rot_x, translation
from cosim.robot._validate import floats, real

Array = NDArray[np.float64]


def _shipped_arms(files: Callable[[str], Any] | None = None) -> Path:
    """``models/arms`` of the source tree (a clone, an editable install), else the
    ``share/cosim/models/arms`` that pyproject's data-files installed: where the
    distribution's own file list says (venv, ``--user``, ``--prefix``, a system prefix),
    or beside the installed package (``pip --target`` moves the files and leaves its file
    list pointing elsewhere). ``files`` stands in for :func:`importlib.metadata.files`."""
    here = Path(__file__).resolve()
    tree = here.parents[2] / "models" / "arms"
    if tree.is_dir():
        return tree
    from importlib import metadata

    try:
        listed = (files or metadata.files)("armcosim") or []
    except metadata.PackageNotFoundError:
        listed = []
    candidates = [
        Path(f.locate()).resolve().parent
        for f in listed
        if "share/cosim/models/arms/" in str(f).replace("\\", "/") and str(f).endswith(".toml")
    ]
    site = here.parents[2]  # the directory holding the cosim package
    for base in (site, *site.parents[:3]):
        candidates.append(base / "share" / "cosim" / "models" / "arms")
    for c in candidates:
        if c.is_dir():
            return c
    return tree  # installed without its data: the lookup then reports "no such arm file"


#: Where the shipped arm files live (``models/arms`` of the repository).
ARMS_DIR = _shipped_arms()

_TOP_KEYS = {"name", "convention", "source", "dh", "links", "limits", "motors", "payload"}
_TABLE_KEYS: dict[str, dict[str, bool]] = {  # key -> required
    "dh": {"a": True, "d": True, "alpha": True, "theta_offset": False},
    "links": {"mass": True, "com": True, "inertia": True},
    "limits": {"q_min": True, "q_max": True, "qd_max": True, "tau_max": True, "qdd_max": False},
    "motors": {
        "gear_ratio": False,
        "rotor_inertia": False,
        "viscous": False,
        "coulomb": False,
        "coulomb_velocity": False,
    },
    "payload": {"mass": True, "com": True, "inertia": True},
}
_MOTOR_DEFAULTS = {
    "gear_ratio": 1.0,
    "rotor_inertia": 0.0,
    "viscous": 0.0,
    "coulomb": 0.0,
    "coulomb_velocity": 0.01,
}


@dataclass(frozen=True, eq=False)
class Payload:
    """A rigid tool at the flange: mass [kg], centre of mass [m] and inertia about it [kg m²],
    both in the flange frame.

    Immutable: ``com`` (3,) and ``inertia`` (3, 3) are read-only float64 copies of the
    arguments (the caller's arrays are neither kept nor frozen) and ``mass`` is a float.
    Non-numeric arguments or wrong shapes raise InputError; the physical checks (mass >=
    0, inertia symmetric positive semi-definite) happen when a model takes the payload
    (:meth:`ArmModel.with_payload`, the arm file), as ConfigError.
    """

    mass: float
    com: Array
    inertia: Array

    def __post_init__(self) -> None:
        object.__setattr__(self, "mass", real(self.mass, "payload.mass"))
        for name, shape in (("com", (3,)), ("inertia", (3, 3))):
            arr = np.array(floats(getattr(self, name), f"payload.{name}"))  # a private copy
            if arr.shape != shape:
                raise InputError(f"payload.{name}: expected shape {shape}, got {arr.shape}")
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    @staticmethod
    def none() -> Payload:
        """A massless payload (no tool)."""
        return Payload(0.0, np.zeros(3), np.zeros((3, 3)))


@dataclass(frozen=True, eq=False)
class ArmModel:
    """Validated arm parameters. Build with :func:`load_arm_model` or :meth:`from_dict`.

    Arrays are read-only; shapes use ``n`` = number of joints.
    """

    name: str
    convention: Literal["standard", "modified"]
    a: Array  # (n,) m
    d: Array  # (n,) m
    alpha: Array  # (n,) rad
    theta_offset: Array  # (n,) rad
    mass: Array  # (n,) kg
    com: Array  # (n, 3) m, in link frame i
    inertia: Array  # (n, 3, 3) kg m², about the COM, axes of link frame i
    q_min: Array  # (n,) rad
    q_max: Array  # (n,) rad
    qd_max: Array  # (n,) rad/s
    qdd_max: Array  # (n,) rad/s², inf when not given
    tau_max: Array  # (n,) N m
    gear_ratio: Array  # (n,) motor turns per joint turn
    rotor_inertia: Array  # (n,) kg m², motor side
    viscous: Array  # (n,) N m s/rad, joint side
    coulomb: Array  # (n,) N m, joint side
    coulomb_velocity: Array  # (n,) rad/s, width of the smooth Coulomb law
    payload: Payload = field(default_factory=Payload.none)
    source: str | None = None
    joint_pre: Array = field(init=False, repr=False)  # (n, 4, 4)
    joint_post: Array = field(init=False, repr=False)  # (n, 4, 4)

    def __post_init__(self) -> None:
        for name in (
            "a", "d", "alpha", "theta_offset", "mass", "com", "inertia", "q_min", "q_max",
            "qd_max", "qdd_max", "tau_max", "gear_ratio", "rotor_inertia", "viscous",
            "coulomb", "coulomb_velocity",
        ):  # fmt: skip
            # a private read-only copy: the caller's array (dataclasses.replace(model,
            # viscous=v)) is neither kept nor frozen
            arr = np.array(getattr(self, name), dtype=np.float64)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        pre, post = _canonical_chain(self.convention, self.a, self.d, self.alpha)
        pre.setflags(write=False)
        post.setflags(write=False)
        object.__setattr__(self, "joint_pre", pre)
        object.__setattr__(self, "joint_post", post)

    @property
    def n(self) -> int:
        """Number of joints."""
        return int(self.a.shape[0])

    @property
    def has_motors(self) -> bool:
        """Whether any motor term (rotor inertia, friction) is non-zero."""
        return bool(np.any(self.rotor_inertia) or np.any(self.viscous) or np.any(self.coulomb))

    def with_payload(self, payload: Payload | None) -> ArmModel:
        """A copy of this model carrying ``payload`` at the flange (``None`` removes it)."""
        if payload is None:
            payload = Payload.none()
        if not isinstance(payload, Payload):
            raise InputError(f"payload: expected a Payload or None, got {type(payload).__name__}")
        _check_payload(payload, file=self.source, key="payload")
        return replace(self, payload=payload)

    @classmethod
    def from_dict(cls, data: dict[str, Any], *, file: str | Path | None = None) -> ArmModel:
        """Validate a parsed arm file; every error names ``file`` and the key."""
        return _parse(data, None if file is None else str(file))


def shipped_arms() -> list[str]:
    """The names of the shipped arm files in :data:`ARMS_DIR`, sorted (``["ur5e", ...]``)."""
    return sorted(f.stem for f in ARMS_DIR.glob("*.toml"))


def model_of(x: object) -> ArmModel | None:
    """The :class:`ArmModel` of ``x``: ``x`` itself, or ``x.model`` when that is one (an
    :class:`~cosim.robot.arm.Arm`, by duck typing); None for anything else."""
    if isinstance(x, ArmModel):
        return x
    m = getattr(x, "model", None)
    return m if isinstance(m, ArmModel) else None


def as_model(x: object, name: str = "model") -> ArmModel:
    """:func:`model_of`, else ``InputError("<name>: expected an ArmModel or an Arm, got
    <type>")``."""
    if type(x) is ArmModel:  # the per-call cost of the common case
        return x
    m = model_of(x)
    if m is None:
        raise InputError(f"{name}: expected an ArmModel or an Arm, got {type(x).__name__}")
    return m


def load_arm_model(path: str | Path) -> ArmModel:
    """Read and validate an arm file.

    ``path`` is a file path, or the bare name of a shipped arm (``"ur5e"``,
    ``"ur5e_mdh"``; :func:`shipped_arms`) looked up in :data:`ARMS_DIR`.

    Raises
    ------
    ConfigError
        A bare name that is neither a file nor a shipped arm: ``"unknown arm 'ur6';
        shipped arms: ur5e, ur5e_mdh, ur5e_motors (or give a path to an arm file)"``; a
        path that does not exist (``"<path>: no such arm file"``), cannot be read or is
        not a valid arm file (naming the file and the key).
    """
    p = Path(path)
    if not p.exists() and p.suffix == "" and len(p.parts) == 1:  # a bare name
        shipped = ARMS_DIR / f"{p.name}.toml"
        if not shipped.is_file():
            names = ", ".join(shipped_arms()) or "none"
            raise ConfigError(
                f"unknown arm '{p.name}'; shipped arms: {names} (or give a path to an arm file)"
            )
        p = shipped
    try:
        with p.open("rb") as fh:
            data = tomllib.load(fh)
    except FileNotFoundError:
        raise ConfigError("no such arm file", file=p) from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"malformed TOML: {exc}", file=p) from None
    except RecursionError:
        raise ConfigError("malformed TOML: arrays or tables nested too deeply", file=p) from None
    except OSError as exc:
        raise ConfigError(f"cannot read: {exc.strerror}", file=p) from None
    return _parse(data, str(p))


# --------------------------------------------------------------------------- parsing


def _suggest(key: str, valid: set[str] | dict[str, Any]) -> str:
    close = difflib.get_close_matches(key, sorted(valid), n=1)
    return f" (did you mean '{close[0]}'?)" if close else ""


def _check_keys(table: dict[str, Any], valid: set[str], file: str | None, prefix: str) -> None:
    for key in table:
        if key not in valid and key != "source":
            where = f"{prefix}.{key}" if prefix else key
            raise ConfigError(f"unknown key{_suggest(key, valid)}", file=file, key=where)


def _array(value: Any, shape: tuple[int, ...], file: str | None, key: str) -> Array:
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ConfigError("must be a number or an array of numbers", file=file, key=key) from None
    if arr.shape != shape:
        want = "a number" if shape == () else f"shape {shape}"
        raise ConfigError(f"expected {want}, got shape {arr.shape}", file=file, key=key)
    if not np.all(np.isfinite(arr)) and not key.endswith("qdd_max"):
        raise ConfigError("must be finite (no nan or inf)", file=file, key=key)
    return arr


def _inertia_from_six(six: Array) -> Array:
    ixx, ixy, ixz, iyy, iyz, izz = six
    return np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])


def _check_inertia(inertia: Array, file: str | None, key: str, *, allow_zero: bool) -> None:
    if allow_zero and not np.any(inertia):
        return
    eig = np.linalg.eigvalsh(inertia)
    if eig[0] <= 0.0:
        raise ConfigError(
            f"inertia is not positive definite (eigenvalues {np.array2string(eig, precision=3)})",
            file=file,
            key=key,
        )
    # a physical body has principal moments with I1 + I2 >= I3 for every ordering
    tol = 1e-12 * eig[-1]
    if eig[0] + eig[1] < eig[2] - tol:
        raise ConfigError(
            "inertia breaks the triangle inequality of principal moments "
            f"({eig[0]:.6g} + {eig[1]:.6g} < {eig[2]:.6g})",
            file=file,
            key=key,
        )


def _check_payload(p: Payload, *, file: str | None, key: str) -> None:
    # Payload itself guarantees a float mass, com (3,) and inertia (3, 3)
    if not (math.isfinite(p.mass) and p.mass >= 0.0):
        raise ConfigError("payload mass must be finite and >= 0", file=file, key=f"{key}.mass")
    com, inertia = p.com, p.inertia
    if not np.all(np.isfinite(com)):
        raise ConfigError("payload com must be 3 finite numbers", file=file, key=f"{key}.com")
    if not np.all(np.isfinite(inertia)):
        raise ConfigError("payload inertia must be 3x3 and finite", file=file, key=f"{key}.inertia")
    if not np.allclose(inertia, inertia.T, rtol=0, atol=1e-15):
        raise ConfigError("payload inertia must be symmetric", file=file, key=f"{key}.inertia")
    _check_inertia(inertia, file, f"{key}.inertia", allow_zero=True)


def _parse(data: dict[str, Any], file: str | None) -> ArmModel:
    _check_keys(data, _TOP_KEYS, file, "")
    for table in ("dh", "links", "limits"):
        if table not in data:
            raise ConfigError("missing table", file=file, key=table)
    tables: dict[str, dict[str, Any]] = {}
    for table, keys in _TABLE_KEYS.items():
        if table not in data:
            continue
        tab = data[table]
        if not isinstance(tab, dict):
            raise ConfigError("must be a table", file=file, key=table)
        _check_keys(tab, set(keys), file, table)
        for key, required in keys.items():
            if required and key not in tab:
                raise ConfigError("missing key", file=file, key=f"{table}.{key}")
        tables[table] = tab

    name = data.get("name", Path(file).stem if file else "arm")
    if not isinstance(name, str):
        raise ConfigError("must be a string", file=file, key="name")
    convention = data.get("convention", "standard")
    if convention not in ("standard", "modified"):
        raise ConfigError(
            f"must be 'standard' or 'modified', got {convention!r}", file=file, key="convention"
        )

    dh = tables["dh"]
    try:
        n = len(dh["a"])
    except TypeError:
        raise ConfigError("must be an array of numbers", file=file, key="dh.a") from None
    if n < 1:
        raise ConfigError("needs at least one joint", file=file, key="dh.a")

    def vec(table: str, key: str, default: float | None = None) -> Array:
        tab = tables.get(table, {})
        if key not in tab:
            assert default is not None
            return np.full(n, default)
        return _array(tab[key], (n,), file, f"{table}.{key}")

    a, d, alpha = vec("dh", "a"), vec("dh", "d"), vec("dh", "alpha")
    theta_offset = vec("dh", "theta_offset", 0.0)

    links = tables["links"]
    mass = vec("links", "mass")
    if np.any(mass <= 0.0):
        j = int(np.argmax(mass <= 0.0))
        raise ConfigError(f"mass of link {j + 1} must be > 0, got {mass[j]}", file=file,
                          key="links.mass")  # fmt: skip
    com = _array(links["com"], (n, 3), file, "links.com")
    six = _array(links["inertia"], (n, 6), file, "links.inertia")
    inertia = np.stack([_inertia_from_six(row) for row in six])
    for j in range(n):
        _check_inertia(inertia[j], file, f"links.inertia[{j}]", allow_zero=False)

    q_min, q_max = vec("limits", "q_min"), vec("limits", "q_max")
    if np.any(q_min >= q_max):
        j = int(np.argmax(q_min >= q_max))
        raise ConfigError(f"joint {j + 1}: q_min must be < q_max", file=file, key="limits.q_min")
    qd_max, tau_max = vec("limits", "qd_max"), vec("limits", "tau_max")
    qdd_max = vec("limits", "qdd_max", math.inf)
    for key, arr in (("qd_max", qd_max), ("tau_max", tau_max), ("qdd_max", qdd_max)):
        if np.any(~(arr > 0.0)):
            raise ConfigError("must be > 0 for every joint", file=file, key=f"limits.{key}")

    motors = {key: vec("motors", key, dflt) for key, dflt in _MOTOR_DEFAULTS.items()}
    if np.any(motors["gear_ratio"] <= 0.0):
        raise ConfigError("must be > 0 for every joint", file=file, key="motors.gear_ratio")
    for key in ("rotor_inertia", "viscous", "coulomb"):
        if np.any(motors[key] < 0.0):
            raise ConfigError("must be >= 0 for every joint", file=file, key=f"motors.{key}")
    if np.any(motors["coulomb_velocity"] <= 0.0):
        raise ConfigError("must be > 0 for every joint", file=file, key="motors.coulomb_velocity")

    payload = Payload.none()
    if "payload" in tables:
        tab = tables["payload"]
        pmass = _array(tab["mass"], (), file, "payload.mass")
        payload = Payload(
            float(pmass),
            _array(tab["com"], (3,), file, "payload.com"),
            _inertia_from_six(_array(tab["inertia"], (6,), file, "payload.inertia")),
        )
        _check_payload(payload, file=file, key="payload")

    return ArmModel(
        name=name,
        convention=convention,
        a=a,
        d=d,
        alpha=alpha,
        theta_offset=theta_offset,
        mass=mass,
        com=com,
        inertia=inertia,
        q_min=q_min,
        q_max=q_max,
        qd_max=qd_max,
        qdd_max=qdd_max,
        tau_max=tau_max,
        payload=payload,
        source=file,
        **motors,
    )


# ------------------------------------------------------------------ canonical chain


def _canonical_chain(convention: str, a: Array, d: Array, alpha: Array) -> tuple[Array, Array]:
    n = a.shape[0]
    pre = np.empty((n, 4, 4))
    post = np.empty((n, 4, 4))
    for i in range(n):
        if convention == "standard":
            pre[i] = np.eye(4)
            post[i] = translation(z=d[i]) @ translation(x=a[i]) @ rot_x(alpha[i])
        else:
            pre[i] = rot_x(alpha[i]) @ translation(x=a[i])
            post[i] = translation(z=d[i])
    return pre, post
