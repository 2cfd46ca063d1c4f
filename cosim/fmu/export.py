"""Export a block as a native FMU: C generated from its parameters, no Python at run time.

:func:`export` writes one ``.fmu`` archive, FMI 2.0 or 3.0, with **both** interfaces
(Co-Simulation and Model Exchange) for

* an :class:`~cosim.blocks.arm.ArmDynamics` block: the rigid arm of its arm file (any
  chain :mod:`cosim.robot.model` reads — standard or modified D-H — with the link
  inertias, the payload, and with ``motors`` the reflected rotor inertia and the joint
  friction); the C forward dynamics (``cosim/fmu/templates/arm.c``) is RNEA for the bias,
  the composite-rigid-body mass matrix and a Cholesky solve, transcribed from
  :mod:`cosim.robot._dyn_kernels` in the same order of operations;
* a :class:`~cosim.blocks.servo.ServoPlant` block (rigid, flexible or bench mode, any
  number of joints; ``cosim/fmu/templates/servo.c``): the block's equations, in the
  block's order of operations.

What is generated is a C header of numbers (``arm_params.h`` / ``servo_params.h``: every
double written as a C99 hexadecimal literal, so the FMU holds the block's values bit for
bit) and the two model descriptions; the model's C file is the template, the FMI layer
is that of the shipped C FMUs (``fmus/common``, :mod:`cosim.fmu.build`). Co-Simulation
integrates as the block does (classical RK4 in the block's ``substeps`` per communication
step, inputs held or continued with the slopes of ``fmi2SetRealInputDerivatives``), so
the FMU run by any master that holds the inputs reproduces the block to rounding.

Each archive holds ``modelDescription.xml`` (units, ModelStructure: the states ``q``,
``qd`` as outputs without dependencies, ``qdd`` depending on ``tau`` and the states), the
binary for this platform and ``sources/`` (every C file and header, with
``buildDescription.xml`` for FMI 3.0 and the ``SourceFiles`` lists for FMI 2.0) so that
another platform can rebuild it. The variables are scalars named ``tau[1]`` ...
(``variableNamingConvention="structured"``); in a cosim diagram an FMU block groups them
into vector ports with ``ports = { tau = ["tau[1]", ...] }``.

Tunable parameters (settable between steps): the arm's payload (mass, COM, inertia) and
friction (viscous, Coulomb, its velocity); the servo's current limit, torque-loop
bandwidth and damping, and its friction.

A diagram as a whole exports only when all of its blocks have a C form; the first block
that has none is named in the error (:func:`export_diagram`).
"""

from __future__ import annotations

import hashlib
import importlib
import math
import os
import re
import subprocess
import tempfile
import uuid
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any
from xml.sax.saxutils import quoteattr

import numpy as np

from cosim.errors import ConfigError, InputError

_build = importlib.import_module("cosim.fmu.build")  # the module (cosim.fmu.build is its function)

#: the block types that have a C form
EXPORTABLE = ("ArmDynamics", "ServoPlant")

_GENERATOR = "cosim fmu export"
_UNITS = {
    "rad": 'rad="1"',
    "rad/s": 's="-1" rad="1"',
    "rad/s2": 's="-2" rad="1"',
    "N.m": 'kg="1" m="2" s="-2"',
    "kg": 'kg="1"',
    "m": 'm="1"',
    "m/s2": 'm="1" s="-2"',
    "kg.m2": 'kg="1" m="2"',
    "N.m.s/rad": 'kg="1" m="2" s="-1" rad="-1"',
    "A": 'A="1"',
    "N.m/A": 'kg="1" m="2" s="-2" A="-1"',
    "N.m/rad": 'kg="1" m="2" s="-2" rad="-1"',
    "Hz": 's="-1"',
}


class ExportError(ConfigError):
    """A block or diagram cannot be exported (no C form, bad arguments)."""


@dataclass(frozen=True)
class _Var:
    """One scalar variable of the model description (FMI 2.0 and 3.0 alike)."""

    name: str
    vr: int
    causality: str  # input, output, local, parameter
    variability: str  # continuous, fixed, tunable
    start: float | int | None = None
    unit: str | None = None
    description: str = ""
    initial: str | None = None  # exact, calculated (None: the FMI default)
    derivative_of: int | None = None  # the value reference of the state it is d/dt of
    integer: bool = False
    depends: tuple[int, ...] | None = None  # outputs: value references (None: not an output)


@dataclass(frozen=True)
class _Model:
    """What the builder needs of one generated model."""

    identifier: str
    description: str
    template: str  # the C file under cosim/fmu/templates
    header_name: str
    header: str
    variables: list[_Var]
    states: list[int]  # value references of the continuous states, in order
    step: float  # DefaultExperiment stepSize


# ------------------------------------------------------------------------ public API


#: reads a diagram file (cosim.config.load_diagram): registered by cosim.config, which
#: sits above this layer, so that a diagram naming an exported FMU builds it on demand
_LOADER: list[Callable[[Path], Any]] = []


def use_diagram_loader(load: Callable[[Path], Any]) -> None:
    """Register the function that reads diagram files (:mod:`cosim.config` does, when it
    is imported), for :func:`export_diagram` (and so for :func:`cosim.fmu.build.build` of
    an exported FMU)."""
    _LOADER[:] = [load]


def diagram_loader() -> Callable[[Path], Any]:
    """The registered diagram loader (importing :mod:`cosim.config` registers it)."""
    if not _LOADER:
        raise ExportError(
            "an exported FMU is built from its diagram file: import cosim.config (or use "
            "cosim fmu build NAME) so that diagram files can be read"
        )
    return _LOADER[0]


def export(
    block: Any,
    out: str | os.PathLike[str],
    *,
    fmi_version: int = 2,
    dt: float | None = None,
) -> Path:
    """Export ``block`` (an ArmDynamics or a ServoPlant of a built diagram) as ``out``.

    Parameters
    ----------
    block
        The block, its widths resolved (:meth:`cosim.core.diagram.Diagram.build`).
    out
        The ``.fmu`` file to write; its stem (made a C identifier) is the model identifier.
    fmi_version
        2 or 3.
    dt
        The communication step the block runs at [s] (the default experiment's step and,
        for a ServoPlant without ``substeps``, what its default sub-steps are chosen for);
        default the block's diagram step, else 1 ms.

    Returns
    -------
    Path
        ``out``.

    Raises
    ------
    ExportError
        The block has no C form, or ``out`` does not end in ``.fmu``.
    BuildError
        No C compiler, or the generated sources do not compile.
    """
    if fmi_version not in _build.FMI_VERSIONS or isinstance(fmi_version, bool):
        raise InputError(f"fmi_version must be 2 or 3, got {fmi_version!r}")
    target = Path(out)
    if target.suffix != ".fmu":
        raise ExportError(f"the output must be a .fmu file, got '{target.name}'", file=str(out))
    identifier = re.sub(r"\W", "_", target.stem) or "model"
    if identifier[0].isdigit():
        identifier = "m" + identifier
    kind = type(block).__name__
    h = float(dt) if dt is not None else 1e-3
    if kind == "ArmDynamics":
        model = _arm_model(block, identifier, h)
    elif kind == "ServoPlant":
        model = _servo_model(block, identifier, h)
    else:
        raise ExportError(_no_c_form(block), key=getattr(block, "name", None))
    return _build_fmu(model, target, fmi_version)


def export_diagram(
    path: str | os.PathLike[str],
    block: str | None,
    out: str | os.PathLike[str],
    *,
    fmi_version: int = 2,
    load: Any = None,
) -> Path:
    """Export block ``block`` of the diagram file ``path`` (``cosim fmu export``).

    ``load(path)`` reads the diagram (default: the loader :mod:`cosim.config` registered
    with :func:`use_diagram_loader`; this layer does not import it).

    ``block=None`` exports the diagram as a whole: that needs every block to have a C
    form (the first that has none is named in the ExportError); a diagram of several
    blocks, all with C forms, is refused too (composing them into one FMU is not
    implemented: export the blocks one by one and connect the FMUs in a diagram).
    """
    if load is None:  # the diagram loader sits above this layer (cosim.config)
        load = diagram_loader()
    with load(path) as diagram:
        diagram.build()
        h = diagram.settings.dt
        if block is None:
            for b in diagram.blocks.values():
                if type(b).__name__ not in EXPORTABLE:
                    raise ExportError(_no_c_form(b), file=str(path))
            if len(diagram.blocks) != 1:
                raise ExportError(
                    f"exporting a diagram of {len(diagram.blocks)} blocks as one FMU is not "
                    "implemented; export its blocks one by one",
                    file=str(path),
                )
            (chosen,) = diagram.blocks.values()
        else:
            chosen = diagram[block]
        rate = getattr(chosen, "rate", 1)
        return export(
            chosen, out, fmi_version=fmi_version, dt=None if h is None else rate * float(h)
        )


def _no_c_form(block: Any) -> str:
    return (
        f"block '{getattr(block, 'name', block)}' ({type(block).__name__}) has no C form; "
        f"the blocks that export: {', '.join(EXPORTABLE)}"
    )


# ----------------------------------------------------------------------- the arm


def _c(x: float) -> str:
    """A double as an exact C99 literal."""
    x = float(x)
    if math.isnan(x):
        return "NAN"
    if math.isinf(x):
        return "INFINITY" if x > 0 else "(-INFINITY)"
    return x.hex()


def _c_array(a: Any) -> str:
    a = np.asarray(a, dtype=np.float64)
    if a.ndim == 0:
        return _c(float(a))
    return "{" + ", ".join(_c_array(x) for x in a) + "}"


def _arm_model(block: Any, identifier: str, h: float) -> _Model:
    dyn = importlib_robot("dynamics")
    arm = block.model
    n = arm.n
    kp = dyn.kernel_params(arm, motors=block.motors)
    payload = arm.payload
    Ip = np.asarray(payload.inertia, dtype=np.float64)
    six = [Ip[0, 0], Ip[0, 1], Ip[0, 2], Ip[1, 1], Ip[1, 2], Ip[2, 2]]
    arrays = {
        "ARM_PRE": kp.pre,
        "ARM_POST": kp.post,
        "ARM_OFFSET": kp.offset,
        "ARM_MASS": np.asarray(arm.mass, float),
        "ARM_COM": np.asarray(arm.com, float),
        "ARM_INERTIA": np.asarray(arm.inertia, float),
        "ARM_ARMATURE": kp.armature,
        "ARM_VISCOUS": kp.viscous,
        "ARM_COULOMB": kp.coulomb,
        "ARM_COULOMB_VELOCITY": kp.coulomb_velocity,
        "ARM_Q0": block.q0,
        "ARM_QD0": block.qd0,
        "ARM_PAYLOAD_COM": np.asarray(payload.com, float),
        "ARM_PAYLOAD_INERTIA": six,
        "ARM_GRAVITY": block.gravity,
    }
    dims = {
        "ARM_PRE": "[ARM_N][4][4]",
        "ARM_POST": "[ARM_N][4][4]",
        "ARM_COM": "[ARM_N][3]",
        "ARM_INERTIA": "[ARM_N][3][3]",
        "ARM_PAYLOAD_COM": "[3]",
        "ARM_PAYLOAD_INERTIA": "[6]",
        "ARM_GRAVITY": "[3]",
    }
    lines = [
        f"/* {identifier}: the numbers of ArmDynamics block '{block.name}' ({_arm_name(arm)}, "
        f"motors = {str(block.motors).lower()}), written by {_GENERATOR}. */",
        "#ifndef ARM_PARAMS_H",
        "#define ARM_PARAMS_H",
        "#include <math.h>",
        f"#define ARM_N {n}",
        f'#define ARM_IDENTIFIER "{identifier}"',
        f"#define ARM_SUBSTEPS {int(block.substeps)}",
        f"static const double ARM_PAYLOAD_MASS = {_c(payload.mass)};",
    ]
    for name, value in arrays.items():
        lines.append(f"static const double {name}{dims.get(name, '[ARM_N]')} = {_c_array(value)};")
    lines.append("#endif")
    header = "\n".join(lines) + "\n"

    def j(base: int) -> list[int]:
        return [base + i for i in range(n)]

    tau, q, qd, qdd = j(1), j(101), j(201), j(301)
    v: list[_Var] = []
    for i in range(n):
        v.append(
            _Var(
                f"tau[{i + 1}]",
                tau[i],
                "input",
                "continuous",
                0.0,
                "N.m",
                f"torque at joint {i + 1}",
            )
        )
    for i in range(n):
        v.append(
            _Var(
                f"q[{i + 1}]",
                q[i],
                "output",
                "continuous",
                float(block.q0[i]),
                "rad",
                f"position of joint {i + 1} (state)",
                "exact",
                depends=(),
            )
        )
    for i in range(n):
        v.append(
            _Var(
                f"qd[{i + 1}]",
                qd[i],
                "output",
                "continuous",
                float(block.qd0[i]),
                "rad/s",
                f"velocity of joint {i + 1} (state)",
                "exact",
                derivative_of=q[i],
                depends=(),
            )
        )
    for i in range(n):
        v.append(
            _Var(
                f"qdd[{i + 1}]",
                qdd[i],
                "output",
                "continuous",
                None,
                "rad/s2",
                f"acceleration of joint {i + 1} (forward dynamics)",
                "calculated",
                derivative_of=qd[i],
                depends=(*tau, *q, *qd),
            )
        )
    v.append(
        _Var(
            "payload_mass",
            401,
            "parameter",
            "tunable",
            float(payload.mass),
            "kg",
            "payload at the flange: mass",
        )
    )
    for r, axis in enumerate("xyz"):
        v.append(
            _Var(
                f"payload_com[{r + 1}]",
                402 + r,
                "parameter",
                "tunable",
                float(payload.com[r]),
                "m",
                f"payload COM, {axis} in the flange frame",
            )
        )
    for r, comp in enumerate(("xx", "xy", "xz", "yy", "yz", "zz")):
        v.append(
            _Var(
                f"payload_inertia[{r + 1}]",
                405 + r,
                "parameter",
                "tunable",
                six[r],
                "kg.m2",
                f"payload inertia I{comp} about its COM, flange axes",
            )
        )
    for base, key, unit, what in (
        (501, "viscous", "N.m.s/rad", "viscous friction"),
        (601, "coulomb", "N.m", "Coulomb friction (tanh-smoothed)"),
        (701, "coulomb_velocity", "rad/s", "smoothing velocity of the Coulomb term"),
    ):
        values = getattr(kp, key)
        for i in range(n):
            v.append(
                _Var(
                    f"{key}[{i + 1}]",
                    base + i,
                    "parameter",
                    "tunable",
                    float(values[i]),
                    unit,
                    f"joint {i + 1}: {what}",
                )
            )
    v.append(
        _Var(
            "substeps",
            801,
            "parameter",
            "fixed",
            int(block.substeps),
            None,
            "classical RK4 sub-steps per communication step",
            integer=True,
        )
    )
    for r, axis in enumerate("xyz"):
        v.append(
            _Var(
                f"gravity[{r + 1}]",
                901 + r,
                "parameter",
                "fixed",
                float(block.gravity[r]),
                "m/s2",
                f"gravity, {axis} in the base frame",
            )
        )
    return _Model(
        identifier=identifier,
        description=f"Rigid arm {_arm_name(arm)} ({n} joints): forward dynamics by RNEA and "
        f"a Cholesky solve of M, exported from ArmDynamics block '{block.name}'",
        template="arm.c",
        header_name="arm_params.h",
        header=header,
        variables=v,
        states=[*q, *qd],
        step=h,
    )


def _arm_name(arm: Any) -> str:
    return str(getattr(arm, "name", "") or "arm")


def importlib_robot(module: str) -> Any:
    """``cosim.robot.<module>``, imported when an arm is exported (numba compiles it)."""
    import importlib

    return importlib.import_module(f"cosim.robot.{module}")


# ----------------------------------------------------------------------- the servo

_SERVO_PARAMETERS = (  # (name, unit, default, description) in the C order of servo.c
    ("gear_ratio", None, 101.0, "harmonic drive ratio N"),
    ("torque_constant", "N.m/A", 0.11, "motor torque constant Kt"),
    ("current_limit", "A", math.inf, "current saturation i_max (INF: none)"),
    ("torque_bandwidth", "Hz", 1000.0, "torque loop bandwidth f_c (rigid mode)"),
    ("torque_damping", None, 0.7, "torque loop damping zeta (rigid mode)"),
    ("rotor_inertia", "kg.m2", 1.0, "motor rotor inertia Jm (motor side)"),
    ("motor_viscous", "N.m.s/rad", 0.0, "motor viscous friction Bm (motor side)"),
    ("coulomb", "N.m", 0.0, "Coulomb friction at the output (tanh-smoothed)"),
    ("coulomb_velocity", "rad/s", 1.0, "smoothing velocity w of the Coulomb term"),
    ("gear_stiffness", "N.m/rad", 0.0, "torsional stiffness k (flexible mode)"),
    ("gear_damping", "N.m.s/rad", 0.0, "torsional damping c (flexible mode)"),
)
_TUNABLE = {
    "current_limit",
    "torque_bandwidth",
    "torque_damping",
    "motor_viscous",
    "coulomb",
    "coulomb_velocity",
}


def _servo_model(block: Any, identifier: str, h: float) -> _Model:
    from cosim.servo.plant import MODES, USES

    n = block.in_ports["u"].width
    if n is None:
        raise ExportError(
            "its width is not resolved: export it from a built diagram", key=block.name
        )
    mode = block.mode
    P = block.kernel_params(h)
    values = [
        np.broadcast_to(block._value(name, default), (n,)).astype(np.float64)
        for name, _, default, _ in _SERVO_PARAMETERS
    ]
    x0 = np.asarray(block.initial_state(), dtype=np.float64)
    header = (
        "\n".join(
            [
                f"/* {identifier}: the numbers of ServoPlant block '{block.name}' (mode {mode}), "
                f"written by {_GENERATOR}. */",
                "#ifndef SERVO_PARAMS_H",
                "#define SERVO_PARAMS_H",
                "#include <math.h>",
                f"#define SERVO_N {n}",
                f"#define SERVO_MODE {MODES.index(mode)}",
                f'#define SERVO_IDENTIFIER "{identifier}"',
                f"#define SERVO_SUBSTEPS {int(P.substeps)}",
                f"static const double SERVO_PARAMETERS[{len(values)}][SERVO_N] = "
                f"{_c_array(values)};",
                f"static const double SERVO_X0[2 * SERVO_N] = {_c_array(x0)};",
                "#endif",
            ]
        )
        + "\n"
    )

    def j(base: int) -> list[int]:
        return [base + i for i in range(n)]

    u, q, qd, load = j(1), j(101), j(201), j(301)
    a, b, der_b, tau, current = j(401), j(501), j(601), j(701), j(801)
    inputs = {
        "rigid": [("u", u)],
        "flexible": [("u", u), ("q", q), ("qd", qd)],
        "bench": [("u", u), ("tau_load", load)],
    }[mode]
    units = {"u": "N.m", "q": "rad", "qd": "rad/s", "tau_load": "N.m"}
    what = {
        "u": "torque command",
        "q": "link angle",
        "qd": "link velocity",
        "tau_load": "load torque",
    }
    v: list[_Var] = []
    for name, vrs in inputs:
        for i in range(n):
            v.append(
                _Var(
                    f"{name}[{i + 1}]",
                    vrs[i],
                    "input",
                    "continuous",
                    0.0,
                    units[name],
                    f"joint {i + 1}: {what[name]}",
                )
            )
    rigid = mode == "rigid"
    sa, sb = ("tau", "tau_rate") if rigid else ("theta", "omega")
    ua, ub, ud = ("N.m", None, None) if rigid else ("rad", "rad/s", "rad/s2")
    for i in range(n):
        v.append(
            _Var(
                f"{sa}[{i + 1}]",
                a[i],
                "output",
                "continuous",
                float(x0[i]),
                ua,
                f"joint {i + 1}: "
                + (
                    "the torque loop's output (state)"
                    if rigid
                    else "motor angle, link side (state)"
                ),
                "exact",
                depends=(),
            )
        )
    for i in range(n):
        v.append(
            _Var(
                f"{sb}[{i + 1}]",
                b[i],
                "local" if rigid else "output",
                "continuous",
                float(x0[n + i]),
                "N.m/s" if rigid else ub,
                f"joint {i + 1}: "
                + ("the torque's rate (state)" if rigid else "motor velocity, link side (state)"),
                "exact",
                derivative_of=a[i],
                depends=None if rigid else (),
            )
        )
    for i in range(n):
        v.append(
            _Var(
                f"der({sb}[{i + 1}])",
                der_b[i],
                "local",
                "continuous",
                None,
                "N.m/s2" if rigid else ud,
                f"joint {i + 1}: d/dt of {sb}",
                "calculated",
                derivative_of=b[i],
            )
        )
    if not rigid:
        for i in range(n):
            deps = (q[i], qd[i], a[i], b[i]) if mode == "flexible" else (u[i],)
            v.append(
                _Var(
                    f"tau[{i + 1}]",
                    tau[i],
                    "output",
                    "continuous",
                    None,
                    "N.m",
                    f"joint {i + 1}: "
                    + ("the gear torque" if mode == "flexible" else "the motor torque"),
                    "calculated",
                    depends=deps,
                )
            )
    for i in range(n):
        v.append(
            _Var(
                f"current[{i + 1}]",
                current[i],
                "output",
                "continuous",
                None,
                "A",
                f"joint {i + 1}: motor current after the saturation",
                "calculated",
                depends=(u[i],),
            )
        )
    for p, (name, unit, _, text) in enumerate(_SERVO_PARAMETERS):
        if name not in USES[mode]:
            continue
        for i in range(n):
            v.append(
                _Var(
                    f"{name}[{i + 1}]",
                    1001 + 100 * p + i,
                    "parameter",
                    "tunable" if name in _TUNABLE else "fixed",
                    float(values[p][i]),
                    unit,
                    f"joint {i + 1}: {text}",
                )
            )
    v.append(
        _Var(
            "substeps",
            2101,
            "parameter",
            "fixed",
            int(P.substeps),
            None,
            "classical RK4 sub-steps per communication step",
            integer=True,
        )
    )
    return _Model(
        identifier=identifier,
        description=f"Joint servo plant ({n} joints, {mode} mode), exported from ServoPlant "
        f"block '{block.name}'",
        template="servo.c",
        header_name="servo_params.h",
        header=header,
        variables=v,
        states=[*a, *b],
        step=h,
    )


# ------------------------------------------------------------------ model descriptions


def _units_xml(variables: Sequence[_Var]) -> str:
    used = sorted({v.unit for v in variables if v.unit})
    lines = ["  <UnitDefinitions>"]
    for u in used:
        base = _UNITS.get(u)
        if base is None:  # N.m/s, N.m/s2 (the torque loop's rates)
            base = {"N.m/s": 'kg="1" m="2" s="-3"', "N.m/s2": 'kg="1" m="2" s="-4"'}[u]
        lines.append(f'    <Unit name="{u}"><BaseUnit {base}/></Unit>')
    lines.append("  </UnitDefinitions>")
    return "\n".join(lines)


_LOG_CATEGORIES = """  <LogCategories>
    <Category name="logAll" description="debug messages (loggingOn)"/>
    <Category name="logStatusWarning"/>
    <Category name="logStatusDiscard"/>
    <Category name="logStatusError"/>
    <Category name="logStatusFatal"/>
  </LogCategories>"""


def _start(x: float | int) -> str:
    if isinstance(x, int):
        return str(x)
    if math.isinf(x):
        return "INF" if x > 0 else "-INF"
    return repr(float(x))


def _description2(m: _Model, sources: list[str]) -> str:
    index = {v.vr: k + 1 for k, v in enumerate(m.variables)}
    files = "\n".join(f'      <File name="{s}"/>' for s in sources)
    common = (
        'canGetAndSetFMUstate="true" canSerializeFMUstate="true" '
        'canNotUseMemoryManagementFunctions="true" providesDirectionalDerivative="false"'
    )
    out = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        "<fmiModelDescription",
        '  fmiVersion="2.0"',
        f'  modelName="{m.identifier}"',
        '  guid="@GUID@"',
        f"  description={quoteattr(m.description)}",
        f'  generationTool="{_GENERATOR}"',
        '  variableNamingConvention="structured"',
        '  numberOfEventIndicators="0">',
        f'  <ModelExchange modelIdentifier="{m.identifier}" '
        f'completedIntegratorStepNotNeeded="true" {common}>',
        f"    <SourceFiles>\n{files}\n    </SourceFiles>",
        "  </ModelExchange>",
        f'  <CoSimulation modelIdentifier="{m.identifier}" '
        'canHandleVariableCommunicationStepSize="true" canInterpolateInputs="true" '
        f'maxOutputDerivativeOrder="0" {common}>',
        f"    <SourceFiles>\n{files}\n    </SourceFiles>",
        "  </CoSimulation>",
        _units_xml(m.variables),
        _LOG_CATEGORIES,
        f'  <DefaultExperiment startTime="0" stopTime="1" stepSize="{m.step!r}"/>',
        "  <ModelVariables>",
    ]
    for k, v in enumerate(m.variables):
        attrs = (
            f'name="{v.name}" valueReference="{v.vr}" causality="{v.causality}" '
            f'variability="{v.variability}"'
        )
        if v.initial:
            attrs += f' initial="{v.initial}"'
        inner = ""
        if v.start is not None:
            inner += f' start="{_start(v.start)}"'
        if v.integer:
            inner += ' min="1"'
        if v.unit:
            inner += f' unit="{v.unit}"'
        if v.derivative_of is not None:
            inner += f' derivative="{index[v.derivative_of]}"'
        kind = "Integer" if v.integer else "Real"
        out.append(
            f"    <!-- {k + 1} --> <ScalarVariable {attrs} "
            f"description={quoteattr(v.description)}><{kind}{inner}/></ScalarVariable>"
        )
    out += ["  </ModelVariables>", "  <ModelStructure>", "    <Outputs>"]
    for v in m.variables:
        if v.causality == "output":
            deps = " ".join(str(index[d]) for d in v.depends or ())
            out.append(f'      <Unknown index="{index[v.vr]}" dependencies="{deps}"/>')
    out += ["    </Outputs>", "    <Derivatives>"]
    for v in m.variables:
        if v.derivative_of is not None:
            out.append(f'      <Unknown index="{index[v.vr]}"/>')
    out += ["    </Derivatives>", "    <InitialUnknowns>"]
    for v in m.variables:
        if v.initial == "calculated" and (v.causality == "output" or v.derivative_of):
            out.append(f'      <Unknown index="{index[v.vr]}"/>')
    out += ["    </InitialUnknowns>", "  </ModelStructure>", "</fmiModelDescription>"]
    return "\n".join(out) + "\n"


def _description3(m: _Model) -> str:
    common = 'canGetAndSetFMUState="true" canSerializeFMUState="true"'
    out = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        "<fmiModelDescription",
        '  fmiVersion="3.0"',
        f'  modelName="{m.identifier}"',
        '  instantiationToken="@GUID@"',
        f"  description={quoteattr(m.description)}",
        f'  generationTool="{_GENERATOR}"',
        '  variableNamingConvention="structured">',
        f'  <ModelExchange modelIdentifier="{m.identifier}" '
        f'needsCompletedIntegratorStep="false" {common}/>',
        f'  <CoSimulation modelIdentifier="{m.identifier}" '
        f'canHandleVariableCommunicationStepSize="true" {common} '
        'maxOutputDerivativeOrder="0" hasEventMode="false" providesIntermediateUpdate="false" '
        'mightReturnEarlyFromDoStep="false"/>',
        _units_xml(m.variables),
        _LOG_CATEGORIES,
        f'  <DefaultExperiment startTime="0" stopTime="1" stepSize="{m.step!r}"/>',
        "  <ModelVariables>",
        '    <Float64 name="time" valueReference="0" causality="independent" '
        'variability="continuous" description="simulation time"/>',
    ]
    for v in m.variables:
        attrs = (
            f'name="{v.name}" valueReference="{v.vr}" causality="{v.causality}" '
            f'variability="{v.variability}"'
        )
        if v.initial:
            attrs += f' initial="{v.initial}"'
        if v.start is not None:
            attrs += f' start="{_start(v.start)}"'
        if v.integer:
            attrs += ' min="1"'
        if v.unit:
            attrs += f' unit="{v.unit}"'
        if v.derivative_of is not None:
            attrs += f' derivative="{v.derivative_of}"'
        kind = "Int32" if v.integer else "Float64"
        out.append(f"    <{kind} {attrs} description={quoteattr(v.description)}/>")
    out += ["  </ModelVariables>", "  <ModelStructure>"]
    for v in m.variables:
        if v.causality == "output":
            deps = " ".join(str(d) for d in v.depends or ())
            out.append(f'    <Output valueReference="{v.vr}" dependencies="{deps}"/>')
    for v in m.variables:
        if v.derivative_of is not None:
            out.append(f'    <ContinuousStateDerivative valueReference="{v.vr}"/>')
    for v in m.variables:
        if v.initial == "calculated" and (v.causality == "output" or v.derivative_of):
            out.append(f'    <InitialUnknown valueReference="{v.vr}"/>')
    out += ["  </ModelStructure>", "</fmiModelDescription>"]
    return "\n".join(out) + "\n"


# ------------------------------------------------------------------------- the build


def templates() -> Path:
    """The folder of the C templates (package data of cosim.fmu)."""
    return Path(str(resources.files("cosim.fmu") / "templates"))


def _build_fmu(m: _Model, target: Path, fmi_version: int) -> Path:
    common = _build.fmu_sources() / "common"
    if not (common / "fmu.h").is_file():
        raise _build.BuildError("the FMI layer's sources (fmus/common) are not installed")
    api = f"fmi{fmi_version}_api.c"
    model_c = f"{m.identifier}.c"
    c_sources = {
        model_c: (templates() / m.template).read_bytes(),
        "fmu_instance.c": (common / "fmu_instance.c").read_bytes(),
        api: (common / api).read_bytes(),
    }
    headers = {
        m.header_name: m.header.encode(),
        "fmu.h": (common / "fmu.h").read_bytes(),
        "fmu_instance.h": (common / "fmu_instance.h").read_bytes(),
    }
    xml = _description2(m, list(c_sources)) if fmi_version == 2 else _description3(m)
    digest = hashlib.sha256(f"{m.identifier}:fmi{fmi_version}".encode() + xml.encode())
    for name, data in sorted({**c_sources, **headers}.items()):
        digest.update(name.encode() + b"\0" + data + b"\0")
    guid = "{" + str(uuid.uuid5(_build._GUID_NAMESPACE, "cosim-export:" + digest.hexdigest())) + "}"
    xml = xml.replace("@GUID@", guid)
    headers["model_guid.h"] = f'#define MODEL_GUID "{guid}"\n'.encode()
    member = _build.binary_member(fmi_version, m.identifier)
    compiler = _build._compiler()
    with tempfile.TemporaryDirectory(prefix=f"cosim-export-{m.identifier}-") as tmp:
        work = Path(tmp)
        for name, data in {**c_sources, **headers}.items():
            (work / name).write_bytes(data)
        binary = work / member.rpartition("/")[2]
        command = [
            compiler,
            *_build._FLAGS,
            f"-I{work}",
            f"-I{_build._fmi_headers()}",
            *c_sources,
            "-o",
            str(binary),
            "-lm",
        ]
        done = subprocess.run(command, cwd=work, capture_output=True, text=True, check=False)
        if done.returncode != 0 or "warning:" in done.stderr:
            kind = "error" if done.returncode != 0 else "warning"
            raise _build.BuildError(
                f"the generated C sources do not compile cleanly: "
                f"{_build._first_line(done.stderr, kind)}",
                file=str(target),
            )
        members: list[tuple[str, bytes]] = [
            ("modelDescription.xml", xml.encode()),
            (member, binary.read_bytes()),
        ]
        members += [(f"sources/{name}", data) for name, data in {**c_sources, **headers}.items()]
        if fmi_version == 3:
            members.append(
                (
                    "sources/buildDescription.xml",
                    _build._build_description(m.identifier, [Path(c) for c in c_sources]),
                )
            )
        _build._write_zip(target, members)
    return target
