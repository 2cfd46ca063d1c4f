"""What an FMU declares, read through fmpy into pure data, and fmpy's validation of it.

:func:`describe` opens an ``.fmu`` (any tool's, FMI 2.0 or 3.0), checks that it is a
sound zip archive with a ``modelDescription.xml``, reads that through
``fmpy.read_model_description`` and returns an :class:`FmuDescription`: the variables
(causality, variability, type, unit, start), the capabilities (Co-Simulation, Model
Exchange, input interpolation, FMU states, output derivatives), the output dependencies
of the ModelStructure by name, the FMI version, GUID (FMI 3.0: instantiation token) and
the platforms it has binaries for. ``require_cs=True`` also checks what a co-simulation
needs: a Co-Simulation interface and a binary for this platform. Every problem is one
line naming the file (:class:`cosim.errors.ConfigError`)::

    x.fmu: no such file
    x.fmu: not an FMU (not a zip archive)
    x.fmu: corrupt zip archive (Bad CRC-32 for file 'binaries/linux64/servo.so')
    x.fmu: no modelDescription.xml in the archive
    x.fmu: no binary for this platform (linux64); the FMU has: c-code, win64
    x.fmu: a Model Exchange FMU (no Co-Simulation interface): cosim co-simulates Co-Simulation FMUs
    x.fmu: an FMI 3.0 Scheduled Execution FMU: Scheduled Execution is not supported ...

``require_run=True`` checks what the FMU block needs instead: a Co-Simulation or a Model
Exchange interface (the block integrates a Model Exchange FMU itself) and its binary.

:meth:`FmuDescription.report` is the text of ``cosim fmu info``.
"""

from __future__ import annotations

import os
import zipfile
import zlib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

from cosim.errors import ConfigError, InputError, did_you_mean, printable

Start = float | int | bool | str | None


@dataclass(frozen=True)
class Variable:
    """One model variable, as the model description declares it."""

    name: str
    value_reference: int
    type: str  # FMI 2.0: Real, Integer, Boolean, String, Enumeration; FMI 3.0: Float64, Int32, ...
    causality: str  # parameter, calculatedParameter, input, output, local, independent, ...
    variability: str  # constant, fixed, tunable, discrete, continuous
    initial: str | None  # exact, approx, calculated (None: not given)
    unit: str | None
    start: Start
    description: str | None = None


@dataclass(frozen=True)
class Capabilities:
    """What the FMU's interfaces can do (FMI 2.0 attribute names in snake case)."""

    co_simulation: bool
    model_exchange: bool
    model_identifier: str  # of the Co-Simulation interface when there is one
    can_interpolate_inputs: bool = False  # FMI 2.0 only (FMI 3.0 removed input derivatives)
    can_get_and_set_fmu_state: bool = False
    can_serialize_fmu_state: bool = False
    max_output_derivative_order: int = 0
    can_handle_variable_communication_step_size: bool = False
    provides_intermediate_update: bool = False  # FMI 3.0 only
    scheduled_execution: bool = False  # FMI 3.0 only: clocked partitions, not run here
    me_model_identifier: str = ""  # of the Model Exchange interface ("" without one)
    number_of_continuous_states: int = 0  # Model Exchange
    number_of_event_indicators: int = 0  # Model Exchange
    needs_completed_integrator_step: bool = False  # Model Exchange


@dataclass(frozen=True)
class FmuDescription:
    """A pure-data summary of an FMU's model description.

    ``dependencies`` maps each output to the names of the variables it depends on
    directly (FMI's ModelStructure), ``()`` for none (a state-only output) and ``None``
    when the FMU does not declare them (then it may depend on every input).
    """

    path: Path
    fmi_version: str
    model_name: str
    guid: str
    description: str | None
    generation_tool: str | None
    variables: tuple[Variable, ...]
    capabilities: Capabilities
    dependencies: Mapping[str, tuple[str, ...] | None]
    platforms: tuple[str, ...]
    default_experiment: Mapping[str, float] = field(default_factory=dict)

    @property
    def fmi_major(self) -> int:
        """2 or 3."""
        return int(self.fmi_version.split(".")[0])

    @property
    def inputs(self) -> tuple[Variable, ...]:
        return tuple(v for v in self.variables if v.causality == "input")

    @property
    def outputs(self) -> tuple[Variable, ...]:
        return tuple(v for v in self.variables if v.causality == "output")

    @property
    def parameters(self) -> tuple[Variable, ...]:
        return tuple(
            v for v in self.variables if v.causality in ("parameter", "structuralParameter")
        )

    def variable(self, name: str) -> Variable:
        """The variable called ``name``; InputError naming the closest one if none is."""
        for v in self.variables:
            if v.name == name:
                return v
        names = [v.name for v in self.variables]
        raise InputError(f"{self.path}: no variable '{name}'{did_you_mean(name, names)}")

    def report(self) -> str:
        """The readable summary printed by ``cosim fmu info``."""
        cap = self.capabilities
        kinds = [
            k
            for k, on in (
                ("Co-Simulation", cap.co_simulation),
                ("Model Exchange", cap.model_exchange),
                ("Scheduled Execution", cap.scheduled_execution),
            )
            if on
        ]
        flags = [
            name
            for name, on in (
                ("canInterpolateInputs", cap.can_interpolate_inputs),
                ("canGetAndSetFMUstate", cap.can_get_and_set_fmu_state),
                ("canSerializeFMUstate", cap.can_serialize_fmu_state),
                (
                    "canHandleVariableCommunicationStepSize",
                    cap.can_handle_variable_communication_step_size,
                ),
                ("providesIntermediateUpdate", cap.provides_intermediate_update),
            )
            if on
        ]
        lines = [
            f"{self.path.name}: FMI {self.fmi_version} {' and '.join(kinds) or '(no interface)'}"
            f", model '{self.model_name}' (identifier {cap.model_identifier})",
        ]
        facts = [
            ("token" if self.fmi_major >= 3 else "guid", self.guid),
            ("description", self.description),
            ("generated by", self.generation_tool),
            ("platforms", ", ".join(self.platforms) or "none"),
            (
                "capabilities",
                f"{', '.join(flags) or 'none'}; "
                f"maxOutputDerivativeOrder {cap.max_output_derivative_order}",
            ),
            (
                "experiment",
                ", ".join(f"{k} {_fmt(v)} s" for k, v in self.default_experiment.items()),
            ),
        ]
        if cap.model_exchange:
            facts.append(
                (
                    "model exch.",
                    f"{cap.number_of_continuous_states} continuous states, "
                    f"{cap.number_of_event_indicators} event indicators"
                    + (
                        ", needsCompletedIntegratorStep"
                        if cap.needs_completed_integrator_step
                        else ""
                    ),
                )
            )
        if cap.scheduled_execution and not (cap.co_simulation or cap.model_exchange):
            facts.append(("note", _SE_REFUSED))
        lines += [f"  {label:<12}  {text}" for label, text in facts if text]
        rows = [
            (
                v.name,
                v.causality,
                v.variability,
                v.type,
                _fmt(v.start),
                v.unit or "",
                v.description or "",
            )
            for v in self.variables
        ]
        lines += ["", f"variables ({len(rows)})"]
        lines += _table(
            ("name", "causality", "variability", "type", "start", "unit", "description"), rows
        )
        lines += ["", "output dependencies (direct feedthrough)"]
        width = max((len(n) for n in self.dependencies), default=0)
        for out, deps in self.dependencies.items():
            text = (
                "not declared (may depend on every input)"
                if deps is None
                else ", ".join(deps)
                if deps
                else "none (state only)"
            )
            lines.append(f"  {out:<{width}}  <- {text}")
        if not self.dependencies:
            lines.append("  (no outputs)")
        return "\n".join(lines)


#: why a Scheduled Execution-only FMU cannot be run
_SE_REFUSED = (
    "Scheduled Execution is not supported (cosim runs Co-Simulation and Model Exchange FMUs)"
)


def describe(
    path: str | os.PathLike[str], *, require_cs: bool = False, require_run: bool = False
) -> FmuDescription:
    """Read the model description of the FMU at ``path``.

    Parameters
    ----------
    path
        An ``.fmu`` archive.
    require_cs
        Also check that the FMU can be co-simulated here: a Co-Simulation interface and a
        binary for this platform.
    require_run
        Also check that the FMU block can run it: a Co-Simulation or a Model Exchange
        interface (not Scheduled Execution alone) and a binary for this platform.

    Raises
    ------
    ConfigError
        One line naming the file: missing, not a zip archive, corrupt, without
        ``modelDescription.xml``, an unreadable model description, and with
        ``require_cs`` a Model Exchange-only FMU or no binary for this platform, with
        ``require_run`` an FMU without Co-Simulation and Model Exchange interfaces; a
        Scheduled Execution-only FMU is refused as such.
    """
    import fmpy
    from fmpy.model_description import read_model_description

    p = Path(path)
    names = _check_archive(p)
    try:
        md = read_model_description(str(p), validate=False)
    except Exception as exc:  # lxml syntax errors, fmpy's own checks: all one line
        raise ConfigError(f"modelDescription.xml: {_one_line(exc)}", file=p) from None
    cs, me = md.coSimulation, md.modelExchange
    se = getattr(md, "scheduledExecution", None)
    if (require_cs or require_run) and cs is None and me is None:
        if se is not None:
            raise ConfigError(f"an FMI 3.0 Scheduled Execution FMU: {_SE_REFUSED}", file=p)
        raise ConfigError("no Co-Simulation or Model Exchange interface", file=p)
    if require_cs and cs is None:
        raise ConfigError(
            "a Model Exchange FMU (no Co-Simulation interface): "
            "cosim co-simulates Co-Simulation FMUs",
            file=p,
        )
    platforms = tuple(fmpy.supported_platforms(str(p)))
    interface = cs if cs is not None else me if me is not None else se
    identifier = interface.modelIdentifier if interface is not None else ""
    if require_cs or require_run:
        _check_binary(p, names, md.fmiVersion, identifier, platforms)
    variables = tuple(_variable(v, p) for v in md.modelVariables)
    dependencies: dict[str, tuple[str, ...] | None] = {}
    for unknown in md.outputs:
        deps = unknown.dependencies
        dependencies[unknown.variable.name] = None if deps is None else tuple(d.name for d in deps)
    experiment: dict[str, float] = {}
    if md.defaultExperiment is not None:
        for key, attr in (("start", "startTime"), ("stop", "stopTime"), ("step", "stepSize")):
            value = getattr(md.defaultExperiment, attr, None)
            if value is not None:
                experiment[key] = float(value)
    capabilities = Capabilities(
        co_simulation=cs is not None,
        model_exchange=me is not None,
        model_identifier=identifier,
        can_interpolate_inputs=bool(getattr(cs, "canInterpolateInputs", False)),
        can_get_and_set_fmu_state=bool(getattr(interface, "canGetAndSetFMUstate", False)),
        can_serialize_fmu_state=bool(getattr(interface, "canSerializeFMUstate", False)),
        max_output_derivative_order=int(getattr(cs, "maxOutputDerivativeOrder", 0) or 0),
        can_handle_variable_communication_step_size=bool(
            getattr(cs, "canHandleVariableCommunicationStepSize", False)
        ),
        provides_intermediate_update=bool(getattr(cs, "providesIntermediateUpdate", False)),
        scheduled_execution=se is not None,
        me_model_identifier=me.modelIdentifier if me is not None else "",
        number_of_continuous_states=int(getattr(md, "numberOfContinuousStates", 0) or 0),
        number_of_event_indicators=int(getattr(md, "numberOfEventIndicators", 0) or 0),
        needs_completed_integrator_step=bool(getattr(me, "needsCompletedIntegratorStep", False)),
    )
    return FmuDescription(
        path=p,
        fmi_version=str(md.fmiVersion),
        model_name=str(md.modelName),
        guid=str(md.guid if md.fmiVersion == "2.0" else md.instantiationToken),
        description=md.description,
        generation_tool=md.generationTool,
        variables=variables,
        capabilities=capabilities,
        dependencies=MappingProxyType(dependencies),
        platforms=platforms,
        default_experiment=MappingProxyType(experiment),
    )


def validate(path: str | os.PathLike[str]) -> list[str]:
    """fmpy's validation of the FMU at ``path`` (``fmpy.validation.validate_fmu``: the XML
    schema, variable names, ModelStructure, start values, causality/variability
    combinations, units); ``[]`` when it finds no problem.

    Raises
    ------
    ConfigError
        When ``path`` is not an FMU at all (the same checks as :func:`describe`).
    """
    from fmpy.validation import validate_fmu

    p = Path(path)
    _check_archive(p)
    return list(validate_fmu(str(p)))


def _check_archive(p: Path) -> list[str]:
    """The archive's member names, after the checks that it is a sound FMU archive."""
    if not p.exists():
        raise ConfigError("no such file", file=p)
    if p.is_dir():
        raise ConfigError("is a directory, not an .fmu archive", file=p)
    if not zipfile.is_zipfile(p):
        with p.open("rb") as f:
            head = f.read(4)
        if head == b"PK\x03\x04":  # a zip's first entry, but no central directory
            raise ConfigError("corrupt zip archive (truncated: no central directory)", file=p)
        raise ConfigError("not an FMU (not a zip archive)", file=p)
    try:
        with zipfile.ZipFile(p) as zf:
            check_unpacked_size(zf, p)  # before testzip, which inflates every member
            bad = zf.testzip()  # reads every member: CRC and inflate errors
            names = zf.namelist()
    except (zipfile.BadZipFile, zlib.error, EOFError, OSError) as exc:
        raise ConfigError(f"corrupt zip archive ({_one_line(exc)})", file=p) from None
    if bad is not None:
        raise ConfigError(f"corrupt zip archive (bad CRC-32 for '{bad}')", file=p)
    if "modelDescription.xml" not in names:
        raise ConfigError("no modelDescription.xml in the archive", file=p)
    return names


#: the unpacked size an FMU archive may have (bytes; ``COSIM_FMU_MAX_BYTES`` overrides)
MAX_UNPACKED_BYTES = 1 << 30
#: the compression ratio a big member may have (``COSIM_FMU_MAX_RATIO`` overrides)
MAX_RATIO = 100.0
#: members smaller than this unpack whatever their ratio (a zero-filled table compresses well)
_RATIO_FLOOR = 1 << 20


def _limit(name: str, default: float) -> float:
    text = os.environ.get(name)
    if not text:
        return default
    try:
        value = float(text)
    except ValueError:
        raise ConfigError(f"not a number: {printable(text)!r}", key=name) from None
    if not value > 0:
        raise ConfigError(f"must be > 0, not {printable(text)!r}", key=name)
    return value


def check_unpacked_size(zf: zipfile.ZipFile, p: Path) -> None:
    """Refuse an archive whose members would unpack too big, before anything is inflated.

    The sizes are the ones the zip's central directory declares; :mod:`zipfile` never
    inflates a member past its declared size (a member that lies fails its CRC check), so a
    check of the declared sizes bounds what extraction writes. The limits are
    :data:`MAX_UNPACKED_BYTES` in all and :data:`MAX_RATIO` for each member of 1 MiB or more,
    overridden by the environment variables ``COSIM_FMU_MAX_BYTES`` and
    ``COSIM_FMU_MAX_RATIO``.
    """
    max_bytes = _limit("COSIM_FMU_MAX_BYTES", MAX_UNPACKED_BYTES)
    max_ratio = _limit("COSIM_FMU_MAX_RATIO", MAX_RATIO)
    total = 0
    for info in zf.infolist():
        total += info.file_size
        ratio = info.file_size / max(info.compress_size, 1)
        if info.file_size >= _RATIO_FLOOR and ratio > max_ratio:
            raise ConfigError(
                f"member '{printable(info.filename)}' would unpack {info.compress_size} bytes "
                f"to {info.file_size} (ratio {ratio:.0f} > {max_ratio:g}, "
                "COSIM_FMU_MAX_RATIO): refused as a zip bomb",
                file=p,
            )
        if total > max_bytes:
            raise ConfigError(
                f"the archive would unpack to more than {max_bytes:.0f} bytes "
                "(COSIM_FMU_MAX_BYTES): refused",
                file=p,
            )


def binary_member(fmi_major: int, identifier: str) -> str:
    """Where an FMU keeps its binary for this platform: ``binaries/<folder>/<identifier>``
    and the shared-library extension, the folder named as fmpy names it (``linux64`` for
    FMI 2.0, ``x86_64-linux`` for FMI 3.0)."""
    import fmpy

    folder = fmpy.platform if fmi_major == 2 else fmpy.platform_tuple
    return f"binaries/{folder}/{identifier}{fmpy.sharedLibraryExtension}"


def _check_binary(
    p: Path, names: list[str], fmi_version: str, identifier: str, platforms: tuple[str, ...]
) -> None:
    binary = binary_member(int(fmi_version.split(".")[0]), identifier)
    folder = binary.split("/")[1]
    if binary not in names:
        has = ", ".join(platforms) or "none"
        raise ConfigError(
            f"no binary for this platform ({folder}: {binary} is missing); the FMU has: {has}",
            file=p,
        )


def _variable(v: Any, p: Path) -> Variable:
    vr = v.valueReference
    if not (isinstance(vr, int) and 0 <= vr < 1 << 32):  # fmi2ValueReference is a uint32
        raise ConfigError(
            f"modelDescription.xml: variable '{printable(v.name)}' has valueReference "
            f"{printable(vr)}, not an unsigned 32-bit integer (0 .. 4294967295)",
            file=p,
        )
    return Variable(
        name=str(v.name),
        value_reference=vr,
        type=str(v.type),
        causality=str(v.causality),
        variability=str(v.variability),
        initial=v.initial,
        unit=v.unit if v.unit is not None else (v.declaredType.unit if v.declaredType else None),
        start=_start(v.type, v.start),
        description=v.description,
    )


def _start(type_: str, start: Any) -> Start:
    """The start value as a Python value of the variable's type (fmpy keeps the text)."""
    if start is None or not isinstance(start, str):
        return start  # type: ignore[no-any-return]
    text = start.strip()
    try:
        if type_ in ("Real", "Float64", "Float32"):
            return float(text)
        if type_ == "Boolean":
            return text.lower() in ("true", "1")
        if type_ in ("Integer", "Enumeration") or type_.startswith(("Int", "UInt")):
            return int(text)
    except ValueError:
        return text  # an array start (FMI 3.0) or an odd literal: the text as written
    return text


def _fmt(value: Start) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return f"{value:g}"
    return str(value)


def _table(headers: tuple[str, ...], rows: list[tuple[str, ...]]) -> list[str]:
    widths = [max([len(h)] + [len(r[i]) for r in rows]) for i, h in enumerate(headers)]
    out = ["  " + "  ".join(h.ljust(w) for h, w in zip(headers, widths, strict=True)).rstrip()]
    for r in rows:
        out.append("  " + "  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip())
    return out


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text or type(exc).__name__
