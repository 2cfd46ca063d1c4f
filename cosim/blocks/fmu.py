"""The FMU block: an FMI 2.0 or 3.0 Co-Simulation or Model Exchange FMU as a unit.

Ports come from the model description: every input and output variable of a supported
type is a port of its name (characters a port name cannot hold become ``_``:
``"a.b"`` → ``a_b``), its unit the variable's (FMI's ``N.m``, ``kg.m2`` written ``N m``,
``kg m^2``), checked against the connections by the diagram's unit inference::

    [blocks.servo]
    type = "FMU"
    fmu = "servo"                      # a shipped FMU source (fmus/servo), built on demand
    # path = "../fmus/servo.fmu"       # or any FMU file, relative to the diagram file
    inputs = ["u"]                     # the inputs that become ports (default: all; an
                                       # input left out keeps its start value)
    outputs = ["tau", "current"]       # the outputs that become ports (default: all)
    ports = { q = ["q"] }              # vector ports: a port per list of variables
    instances = 6                      # six instances behind 6-wide ports
    parameters = { mode = 0, gear_ratio = [101, 101, 101, 101, 101, 101] }
    logging = false                    # the FMU's loggingOn (debug messages)
    extrapolation = "linear"           # pass input derivatives (canInterpolateInputs)
    interface = "me"                   # Model Exchange (default: Co-Simulation when the
                                       # FMU has it, else Model Exchange)
    solver = "rk4"                     # Model Exchange: "rk4" (default) or "euler",
    substeps = 10                      # fixed steps per block step (default 10),
    event_tolerance = 1e-12            # state events located to this [s]
    isolate = true                     # run the FMU in a process of its own (a crash
    timeout = 5.0                      # or a hang fails this block only); a bound [s]
                                       # on any one of its calls (isolated blocks)

An input no connection feeds keeps its start value (or its ``parameters`` value), as in
fmpy and OMSimulator; ``cosim check`` lists such inputs. An FMU that asks to terminate
the simulation (fmi2Discard with fmi2Terminated, FMI 3.0 ``terminateSimulation``) ends
the run normally at that tick (:meth:`FMU.stop_request`). **Model Exchange** FMUs are
integrated by the block over each step, with time, state and step events and event
iteration (:mod:`cosim.blocks._fmu_me`). FMI 3.0 Scheduled Execution is refused.

Real, Integer (FMI 3.0: Int32; FMI 2.0 Enumeration) and Boolean variables are carried as
float64 signals and set and got through the FMI function of their type (an Integer input
takes the signal rounded to the nearest integer, a Boolean input ``signal != 0``; an
Integer output gives its value, a Boolean output 0 or 1). ``instances = n`` runs n
instances of the FMU: a port of k variables is n·k wide, instance i's values at
``[i·k, (i+1)·k)``. ``parameters`` sets start values and parameters before
initialization (a scalar for every instance or a list of n values).

**Feedthrough** comes from the ModelStructure: an output port depends on the input ports
holding the variables its variables depend on (all inputs when not declared); the block
computes its outputs in one output group per distinct dependency set (state-only outputs
in a group of their own), so a loop closed through a state output is no algebraic loop.
Per tick and instance: each group sets the inputs it depends on and gets its outputs;
each step sets every input, their derivatives when the FMU can interpolate inputs and
the run extrapolates (``fmi2SetRealInputDerivatives`` order 1 with the master's slopes;
FMI 3.0 has none: inputs are held) and calls doStep.

**One implementation for both engines.** The FMU's C functions are called from numba
kernels through their addresses (:mod:`cosim.blocks._fmu_kernels`), so the compiled
engine runs a diagram of kernel blocks and FMUs as one machine-code loop; the
interpreted engine calls the same kernels through their entry points, so the two make
the same FMI calls with the same values in the same order: bit-identical by
construction. fmpy reads the model description (:func:`cosim.fmu.describe`); the
binary is unpacked once per process and FMU file and loaded with its own handle
(:mod:`cosim.fmu.capi`).

**Lifecycle**: ``open`` instantiates (once per diagram), ``initialize`` sets the start
values and initializes, ``reset`` (fmi2Reset) before a rerun, ``terminate`` after every
run, ``close`` frees the instances. Every FMI status is checked: Warning is counted and
its message logged (logger ``cosim.fmu``), Discard, Error and Fatal stop the run with the
function, the time and the FMU's last message (the results so far are kept). FMU states
serve the master's checkpoints (fmi2GetFMUstate / SetFMUstate, serialized when the FMU
can) when the FMU declares canGetAndSetFMUstate. The Ports table is the class's.
"""

from __future__ import annotations

import atexit
import collections
import ctypes
import dataclasses
import difflib
import functools
import hashlib
import logging as _logging
import math
import os
import re
import shutil
import tempfile
import weakref
import zipfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from cosim.blocks import _fmu_kernels as fk
from cosim.core.block import EXTRAPOLATIONS, Array, KernelBlock
from cosim.errors import ConfigError, InputError, SimulationError

_log = _logging.getLogger("cosim.fmu")

#: FMI variable types -> kind of exchange (REAL, INTEGER, BOOLEAN) per FMI major version
_KINDS = {
    2: {"Real": fk.REAL, "Integer": fk.INTEGER, "Enumeration": fk.INTEGER, "Boolean": fk.BOOLEAN},
    3: {"Float64": fk.REAL, "Int32": fk.INTEGER, "Boolean": fk.BOOLEAN},
}
_STATUS = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")
_PORT_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_MESSAGES = 64  # the FMU's last messages kept for error messages


def fmi_unit(unit: str | None) -> str | None:
    """An FMI (Modelica) unit in cosim's spelling: ``"N.m"`` → ``"N m"``, ``"kg.m2"`` →
    ``"kg m^2"``, ``"m/s2"`` → ``"m/s^2"``, ``"s-1"`` → ``"s^-1"``."""
    if unit is None or unit == "":
        return None

    def factor(token: str) -> str:
        m = re.fullmatch(r"([A-Za-z_]+)(-?\d+)", token)
        return f"{m[1]}^{m[2]}" if m else token

    return "/".join(" ".join(factor(t) for t in part.split(".")) for part in unit.split("/"))


def port_name(variable: str, empty: str = "v", prefix: str = "v") -> str:
    """The port name of an FMU variable: characters other than letters, digits and ``_``
    become ``_`` (``"tau[1]"`` → ``tau_1``, ``"a.b"`` → ``a_b``); ``empty`` when none is
    left, ``prefix`` before a leading digit (an SSP component's block name: ``"component"``,
    ``"c"``)."""
    name = re.sub(r"[^A-Za-z0-9_]", "_", variable).strip("_") or empty
    return name if not name[0].isdigit() else f"{prefix}{name}"


# ---------------------------------------------------------------------------- the FMU file


@functools.lru_cache(maxsize=64)
def _describe(path: str, mtime_ns: int, size: int) -> Any:
    from cosim.fmu.describe import describe

    return describe(path, require_run=True)


def describe_cached(path: Path) -> Any:
    """:func:`cosim.fmu.describe` (``require_run``: Co-Simulation or Model Exchange),
    read once per file version."""
    if not path.is_file():  # describe says what is wrong with it
        from cosim.fmu.describe import describe

        return describe(path, require_run=True)
    st = path.stat()
    return _describe(str(path.resolve()), st.st_mtime_ns, st.st_size)


#: the binaries loaded, by the SHA-256 of their FMU file (Fmi2Library | Fmi3Library)
_LOADED: dict[str, Any] = {}


#: an unpacked FMU's folder is ``<tmp>/cosim-fmu-pid<owner pid>-<random>``
_FOLDER_PREFIX = "cosim-fmu-pid"


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError, ValueError):
        return True  # another user's process (or not a pid at all): leave its folder be
    return True


def remove_stale_folders(tmp: str | None = None) -> list[Path]:
    """Remove the unpacked-FMU folders whose owner process is gone, and return them.

    A process that crashes (or is killed) never runs its ``atexit`` clean-up; its folder
    names its pid, so the next process unpacking an FMU removes it.
    """
    removed = []
    for folder in Path(tmp or tempfile.gettempdir()).glob(f"{_FOLDER_PREFIX}*-*"):
        pid = folder.name[len(_FOLDER_PREFIX) :].split("-", 1)[0]
        if pid.isdigit() and folder.is_dir() and not _alive(int(pid)):
            shutil.rmtree(folder, ignore_errors=True)
            removed.append(folder)
    return removed


def _load(path: Path, desc: Any, model_exchange: bool = False) -> Any:
    """The FMU's binary, unpacked and loaded once per process and file content (the
    library stays loaded: compiled loops may hold its function addresses)."""
    from cosim.fmu.capi import Fmi2Library, Fmi3Library
    from cosim.fmu.describe import binary_member

    digest = hashlib.sha256(path.read_bytes()).hexdigest() + (":me" if model_exchange else "")
    loaded = _LOADED.get(digest)
    if loaded is not None:
        return loaded
    from cosim.fmu.describe import check_unpacked_size

    remove_stale_folders()
    with zipfile.ZipFile(path) as zf:
        check_unpacked_size(zf, path)
        folder = tempfile.mkdtemp(prefix=f"{_FOLDER_PREFIX}{os.getpid()}-")
        atexit.register(shutil.rmtree, folder, True)
        zf.extractall(folder)
    cap = desc.capabilities
    ident = cap.me_model_identifier if model_exchange else cap.model_identifier
    out = Path(folder)
    binary = out / binary_member(desc.fmi_major, ident)
    if desc.fmi_major == 2:
        make = functools.partial(
            Fmi2Library, guid=desc.guid, resource_uri=(out / "resources").as_uri(), model=ident
        )
    else:
        resources = str(out / "resources") + os.sep
        make = functools.partial(Fmi3Library, token=desc.guid, resource_path=resources, model=ident)
    try:
        library = make(binary)
    except (OSError, AttributeError) as exc:  # not loadable here, or an FMI function missing
        raise ConfigError(f"cannot load its binary {binary.name}: {exc}", file=path) from None
    _LOADED[digest] = library
    return library


# ---------------------------------------------------------------------------- the block


@dataclass(frozen=True)
class _Var:
    """A variable behind a port: element ``element`` of ``k`` per instance."""

    name: str
    vr: int
    kind: int
    port: int  # index of the port among the block's inputs (or outputs)
    element: int
    k: int


class _CallFailedError(Exception):
    def __init__(self, function: str, status: int, instance: int):
        super().__init__(function)
        self.function, self.status, self.instance = function, status, instance


class FMU(KernelBlock):
    """An FMI 2.0 / 3.0 Co-Simulation or Model Exchange FMU (see the module docstring for
    the file keys).

    Its ports are named by the model description (a port per input and output variable,
    or per ``ports`` entry):

    ====================  =========  =============  ==========================
    port                  direction  width          unit
    ====================  =========  =============  ==========================
    an input variable     in         instances      the variable's
    an output variable    out        instances      the variable's
    a ``ports`` entry     in or out  instances · k  its k variables' (one unit)
    ====================  =========  =============  ==========================

    Equation: the FMU's own, stepped by its ``doStep`` over ``[t, t + rate·dt]`` with the
    inputs of ``t`` (held, or extrapolated with their slopes when the FMU can interpolate
    inputs); an output feeds through from the inputs its ModelStructure names.

    Parameters
    ----------
    path
        The ``.fmu`` file (relative to the diagram file in a diagram).
    fmu
        Instead of ``path``: the name of a shipped FMU source (``fmus/<name>``, see
        ``cosim fmu build``), built on demand.
    fmi_version
        With ``fmu``: which build, 2 (default) or 3.
    inputs, outputs
        The input and output variables that become ports (default: all of a supported
        type); an input left out keeps its start value.
    ports
        Vector ports: ``{port: [variable, ...]}`` (all inputs or all outputs).
    instances
        Instances of the FMU behind every port (ports are ``instances`` times wider).
    parameters
        Start values and parameters, ``{variable: value}`` (or a list, one per instance).
    logging
        The FMU's ``loggingOn`` (its debug messages go to the logger ``cosim.fmu``).
    extrapolation
        ``"hold"`` or ``"linear"`` (default: the run's): pass input derivatives when the
        FMU can interpolate its inputs.
    rate
        Run every ``rate`` base ticks.
    interface
        ``"cs"`` or ``"me"``: which of the FMU's interfaces runs (default: Co-Simulation
        when the FMU has it, else Model Exchange).
    solver, substeps, event_tolerance
        Model Exchange: the integrator (``"rk4"`` or ``"euler"``), its fixed steps per
        block step (default 10) and the time tolerance of state events (default 1e-12 s).
    isolate
        Run the FMU in a child process (cosim.blocks._fmu_isolate): a crash,
        exit or hang of the FMU fails this block's run, naming the FMU call, instead of
        ending the process; the same FMI calls and results, 10-20 µs more per call.
    timeout
        With ``isolate``: seconds any one call of the FMU may take before its process is
        killed and the run fails (default: no limit; ``cosim run --unit-timeout``).
    """

    PATH_PARAMETERS = ("path",)
    groups_by_dependency = True
    reports_failures = True
    batchable = False  # the state is the FMU instance's, not P and x
    output_kernel = fk.fmu_outputs
    group_output_kernel = fk.fmu_group_outputs
    advance_kernel = fk.fmu_advance
    #: the kernels reach the ports through the addresses in ``P.meta``: one compiled
    #: version of them (and of their wrappers) serves every FMU, whatever its ports
    reads_ports = False

    def __new__(cls, *args: Any, **kwargs: Any) -> Any:
        """``isolate = true`` makes the isolated block (:mod:`cosim.blocks._fmu_isolate`),
        which runs this class in its child process."""
        isolate = kwargs.pop("isolate", False)
        name = args[0] if args else kwargs.get("name", "?")
        if not isinstance(isolate, bool):
            raise ConfigError(f"must be true or false, got {isolate!r}", key=f"{name}.isolate")
        if not isolate:
            return super().__new__(cls)
        from cosim.blocks._fmu_isolate import make

        timeout = kwargs.pop("timeout", None)
        return make(cls, name, {k: v for k, v in kwargs.items() if k != "name"}, timeout)

    def __init__(
        self,
        name: str,
        *,
        path: str | None = None,
        fmu: str | None = None,
        fmi_version: int | None = None,
        inputs: Sequence[str] | None = None,
        outputs: Sequence[str] | None = None,
        ports: Mapping[str, Sequence[str]] | None = None,
        instances: int = 1,
        parameters: Mapping[str, Any] | None = None,
        logging: bool = False,
        extrapolation: str | None = None,
        rate: int = 1,
        interface: str | None = None,
        solver: str | None = None,
        substeps: int | None = None,
        event_tolerance: float | None = None,
        isolate: bool = False,
        timeout: float | None = None,
    ):
        super().__init__(name, rate=rate)
        if timeout is not None:
            raise ConfigError(
                "applies to an isolated FMU (isolate = true)", key=self._key("timeout")
            )
        for key, value in (
            ("path", path),
            ("fmu", fmu),
            ("fmi_version", fmi_version),
            ("inputs", inputs),
            ("outputs", outputs),
            ("ports", ports),
            ("instances", instances),
            ("parameters", parameters),
            ("logging", logging),
            ("extrapolation", extrapolation),
            ("interface", interface),
            ("solver", solver),
            ("substeps", substeps),
            ("event_tolerance", event_tolerance),
        ):
            self.declare_parameter(key, value)
        self.file = self._file(path, fmu, fmi_version)
        try:
            self.desc = describe_cached(self.file)
        except ConfigError as exc:
            raise ConfigError(f"{self.file}: {exc.reason}", key=self._key("path")) from None
        self.fmi = self.desc.fmi_major
        if self.fmi not in _KINDS:
            raise ConfigError(
                f"{self.file.name} is an FMI {self.desc.fmi_version} FMU; the FMU block runs "
                "FMI 2.0 and 3.0",
                key=self._key("path"),
            )
        if isinstance(instances, bool) or not isinstance(instances, int) or instances < 1:
            raise ConfigError(
                f"must be an integer >= 1, got {instances!r}", key=self._key("instances")
            )
        if not isinstance(logging, bool):
            raise ConfigError(f"must be true or false, got {logging!r}", key=self._key("logging"))
        self.instances = instances
        self.logging = logging
        cap = self.desc.capabilities
        self.model_exchange = self._interface(interface)
        self._integrator(solver, substeps, event_tolerance)
        self.can_interpolate = (
            self.fmi == 2 and cap.can_interpolate_inputs and not self.model_exchange
        )
        self.can_get_state = cap.can_get_and_set_fmu_state
        self.can_serialize = cap.can_get_and_set_fmu_state and cap.can_serialize_fmu_state
        if extrapolation is not None and extrapolation not in EXTRAPOLATIONS:
            raise ConfigError(
                f"must be one of {', '.join(repr(e) for e in EXTRAPOLATIONS)}, "
                f"got {extrapolation!r}",
                key=self._key("extrapolation"),
            )
        self.extrapolation = extrapolation
        # this instance reads slopes only when its FMU can interpolate inputs
        self.uses_input_derivatives = self.can_interpolate  # type: ignore[misc]
        self._in_vars, self._out_vars = self._declare_ports(inputs, outputs, ports)
        self._starts = self._parameters(parameters)
        #: inputs no connection feeds (released by the diagram): port -> what they keep
        self.unconnected_inputs: dict[str, str] = {}
        self._marker: Any = None  # the process's call marker (cosim.core.callmark), if any
        self._mark_base = 0  # this block's code base in it
        self._mark_scratch = np.zeros(4, dtype=np.int64)  # where calls are marked without
        self._layout()
        self._lib: Any = None
        self._inst = [0] * instances  # instance pointers (0: none)
        self._initialized = [False] * instances
        self._broken = [False] * instances  # returned Error: only reset/free allowed
        self._fatal = False
        self._state_slots = [0] * instances  # FMU states reused by get/set_state
        self._handles: list[tuple[int, int]] = []  # (instance, state) kept for close
        self._messages: collections.deque[tuple[int, Any]] = collections.deque(maxlen=_MESSAGES)

    # ------------------------------------------------------------------ construction

    def _key(self, param: str) -> str:
        return f"{self.name}.{param}"

    def _interface(self, interface: str | None) -> bool:
        """Whether the block runs the FMU's Model Exchange interface: ``interface = "me"``,
        or by default when the FMU has no Co-Simulation interface."""
        cap = self.desc.capabilities
        if interface is None:
            return not cap.co_simulation
        if interface not in ("cs", "me"):
            raise ConfigError(
                f"must be 'cs' (Co-Simulation) or 'me' (Model Exchange), got {interface!r}",
                key=self._key("interface"),
            )
        has = cap.co_simulation if interface == "cs" else cap.model_exchange
        if not has:
            kind = "Co-Simulation" if interface == "cs" else "Model Exchange"
            raise ConfigError(
                f"{self.file.name} has no {kind} interface", key=self._key("interface")
            )
        return interface == "me"

    def _integrator(
        self, solver: str | None, substeps: int | None, event_tolerance: float | None
    ) -> None:
        """The Model Exchange integrator's settings (:mod:`cosim.blocks._fmu_me`)."""
        from cosim.blocks import _fmu_me as me

        for key, value in (
            ("solver", solver),
            ("substeps", substeps),
            ("event_tolerance", event_tolerance),
        ):
            if value is not None and not self.model_exchange:
                raise ConfigError(
                    "applies to Model Exchange (interface = 'me'); this block runs the FMU's "
                    "Co-Simulation interface",
                    key=self._key(key),
                )
        solver = "rk4" if solver is None else solver
        if solver not in me.SOLVERS:
            raise ConfigError(
                f"must be one of {', '.join(repr(k) for k in me.SOLVERS)}, got {solver!r}",
                key=self._key("solver"),
            )
        substeps = 10 if substeps is None else substeps
        if isinstance(substeps, bool) or not isinstance(substeps, int) or substeps < 1:
            raise ConfigError(
                f"must be an integer >= 1, got {substeps!r}", key=self._key("substeps")
            )
        tol = 1e-12 if event_tolerance is None else event_tolerance
        if (
            isinstance(tol, bool)
            or not isinstance(tol, (int, float))
            or not math.isfinite(tol)
            or tol <= 0
        ):
            raise ConfigError(
                f"must be a number > 0 [s], got {event_tolerance!r}",
                key=self._key("event_tolerance"),
            )
        self.solver, self.substeps, self.event_tolerance = solver, substeps, float(tol)
        if self.model_exchange:  # the instance's kernel: integrate over each step
            self.advance_kernel = me.fmu_me_advance  # type: ignore[misc]

    def _file(self, path: str | None, fmu: str | None, fmi_version: int | None) -> Path:
        if (path is None) == (fmu is None):
            raise ConfigError(
                "give the FMU as path = '...fmu' or as fmu = 'name' (a shipped FMU source), "
                "exactly one of them",
                key=self._key("path" if path is not None else "fmu"),
            )
        if path is not None:
            if not isinstance(path, (str, os.PathLike)):
                raise ConfigError(f"must be a file name, got {path!r}", key=self._key("path"))
            if fmi_version is not None:
                raise ConfigError(
                    "applies to fmu = 'name' (a path names its FMU file)",
                    key=self._key("fmi_version"),
                )
            return Path(path)
        if not isinstance(fmu, str):
            raise ConfigError(
                f"must be the name of an FMU source, got {fmu!r}", key=self._key("fmu")
            )
        version = 2 if fmi_version is None else fmi_version
        if version not in (2, 3) or isinstance(version, bool):
            raise ConfigError(f"must be 2 or 3, got {fmi_version!r}", key=self._key("fmi_version"))
        from cosim.fmu.build import build

        try:
            return build(fmu, fmi_version=version)
        except (ConfigError, InputError) as exc:
            reason = exc.reason if isinstance(exc, ConfigError) else str(exc)
            raise ConfigError(reason, key=self._key("fmu")) from None

    def _variable(self, name: Any, key: str) -> Any:
        if not isinstance(name, str):
            raise ConfigError(f"a variable name must be a string, got {name!r}", key=key)
        for v in self.desc.variables:
            if v.name == name:
                return v
        names = [v.name for v in self.desc.variables]
        close = difflib.get_close_matches(name, names, n=3)
        hint = f"; close: {', '.join(repr(c) for c in close)}" if close else ""
        raise ConfigError(f"{self.file.name} has no variable '{name}'{hint}", key=key)

    def _kind(self, v: Any, key: str) -> int:
        kind = _KINDS[self.fmi].get(v.type)
        if kind is None:
            supported = ", ".join(_KINDS[self.fmi])
            raise ConfigError(
                f"variable '{v.name}' is a {v.type}; the FMU block exchanges {supported} variables",
                key=key,
            )
        return kind

    def _names(self, value: Any, key: str) -> list[str]:
        if not isinstance(value, (list, tuple)) or not all(isinstance(n, str) for n in value):
            raise ConfigError(f"must be a list of variable names, got {value!r}", key=key)
        if len(set(value)) != len(value):
            twice = next(n for n in value if list(value).count(n) > 1)
            raise ConfigError(f"lists '{twice}' twice", key=key)
        return list(value)

    def _declare_ports(
        self,
        inputs: Sequence[str] | None,
        outputs: Sequence[str] | None,
        ports: Mapping[str, Sequence[str]] | None,
    ) -> tuple[list[_Var], list[_Var]]:
        """Select the variables, group them into ports and declare the ports."""
        n = self.instances
        groups: dict[str, list[Any]] = {}  # explicit port -> its variables
        grouped: dict[str, str] = {}  # variable -> its explicit port
        if ports is not None:
            if not isinstance(ports, Mapping):
                raise ConfigError(
                    "must be a table of port = [variable, ...]", key=self._key("ports")
                )
            for pname, names in ports.items():
                key = self._key(f"ports.{pname}")
                if not _PORT_NAME.match(str(pname)):
                    raise ConfigError(
                        "a port name is letters, digits and '_' (not starting with a digit)",
                        key=key,
                    )
                names = self._names(names, key)
                if not names:
                    raise ConfigError("must list at least one variable", key=key)
                variables = [self._variable(v, key) for v in names]
                for v in variables:
                    if v.causality not in ("input", "output"):
                        raise ConfigError(
                            f"variable '{v.name}' is a {v.causality}, not an input or output",
                            key=key,
                        )
                    if v.name in grouped:
                        raise ConfigError(
                            f"variable '{v.name}' is in ports.{grouped[v.name]} already", key=key
                        )
                    grouped[v.name] = str(pname)
                    self._kind(v, key)
                if len({v.causality for v in variables}) > 1:
                    raise ConfigError("mixes inputs and outputs", key=key)
                units = {fmi_unit(v.unit) for v in variables}
                if len(units) > 1:
                    raise ConfigError(
                        "holds variables of different units: "
                        + ", ".join(f"'{v.name}' [{v.unit or ''}]" for v in variables),
                        key=key,
                    )
                groups[str(pname)] = variables

        def selected(causality: str, names: Sequence[str] | None) -> list[Any]:
            key = self._key("inputs" if causality == "input" else "outputs")
            if names is None:  # every variable of a supported type
                return [
                    v
                    for v in self.desc.variables
                    if v.causality == causality and v.type in _KINDS[self.fmi]
                ]
            chosen = []
            for name in self._names(names, key):
                v = self._variable(name, key)
                if v.causality != causality:
                    settable = v.causality in ("parameter", "structuralParameter")
                    raise ConfigError(
                        f"variable '{name}' is {_a(v.causality)}, not {_a(causality)}"
                        + (" (set it in parameters)" if settable else ""),
                        key=key,
                    )
                self._kind(v, key)
                chosen.append(v)
            return chosen

        tables: dict[str, list[_Var]] = {}
        for causality, names in (("input", inputs), ("output", outputs)):
            chosen = {v.name for v in selected(causality, names)}
            chosen |= {v for v, p in grouped.items() if groups[p][0].causality == causality}
            layout: list[tuple[str, list[Any]]] = []  # ports in the FMU's variable order
            done: set[str] = set()
            for v in self.desc.variables:
                if v.name not in chosen or v.causality != causality:
                    continue
                if v.name in grouped:
                    pname = grouped[v.name]
                    if pname not in done:
                        layout.append((pname, groups[pname]))
                        done.add(pname)
                    continue
                layout.append((port_name(v.name), [v]))
            seen: dict[str, str] = {}
            for pname, variables in layout:
                if pname in seen or pname in self.in_ports or pname in self.out_ports:
                    raise ConfigError(
                        f"variables '{seen.get(pname, pname)}' and '{variables[0].name}' "
                        f"would both be port '{pname}': name the ports with ports = {{...}}",
                        key=self._key("ports"),
                    )
                seen[pname] = variables[0].name
            entries: list[_Var] = []
            for index, (pname, variables) in enumerate(layout):
                k = len(variables)
                unit = fmi_unit(variables[0].unit)
                if causality == "input":
                    self.declare_input(pname, k * n, unit, inherit_width=False, inherit_unit=False)
                else:  # the inputs are declared: the dependencies can be resolved
                    self._declare_output(pname, k * n, unit, variables, tables["input"])
                for e, v in enumerate(variables):
                    entries.append(_Var(v.name, v.value_reference, self._kind(v, ""), index, e, k))
            tables[causality] = entries
        return tables["input"], tables["output"]

    def _declare_output(
        self, pname: str, width: int, unit: str | None, variables: list[Any], in_vars: list[_Var]
    ) -> None:
        """An output port, feedthrough from the input ports holding the variables its
        variables depend on (ModelStructure; every input when not declared)."""
        inputs = list(self.in_ports)
        port_of = {v.name: inputs[v.port] for v in in_vars}
        needs: set[str] = set()
        for v in variables:
            deps = self.desc.dependencies.get(v.name)
            if deps is None:
                needs.update(inputs)
            else:  # an input that is no port keeps its start value: no dependency
                needs.update(port_of[d] for d in deps if d in port_of)
        depends = [p for p in inputs if p in needs]
        self.declare_output(
            pname,
            width,
            unit,
            feedthrough=bool(depends),
            depends=depends or None,
            inherit_width=False,
            inherit_unit=False,
        )

    def _parameters(self, parameters: Mapping[str, Any] | None) -> list[tuple[_Var, list[Any]]]:
        """``parameters`` checked: (variable, value per instance)."""
        if parameters is None:
            return []
        if not isinstance(parameters, Mapping):
            raise ConfigError("must be a table of variable = value", key=self._key("parameters"))
        out = []
        for name, value in parameters.items():
            key = self._key(f"parameters.{name}")
            v = self._variable(name, self._key("parameters"))
            if v.causality not in ("parameter", "structuralParameter", "input"):
                raise ConfigError(
                    f"variable '{name}' is {_a(v.causality)}: only parameters and inputs "
                    "take values",
                    key=key,
                )
            if v.variability == "constant":
                raise ConfigError(f"variable '{name}' is a constant", key=key)
            kind = self._kind(v, key)
            if isinstance(value, (list, tuple)):
                if self.instances == 1 or len(value) != self.instances:
                    want = "a value" if self.instances == 1 else f"a value or {self.instances}"
                    raise ConfigError(
                        f"must be {want} (one per instance), got {len(value)} values", key=key
                    )
                values = list(value)
            else:
                values = [value] * self.instances
            out.append(
                (
                    _Var(v.name, v.value_reference, kind, -1, 0, 1),
                    [_value(kind, x, key) for x in values],
                )
            )
        return out

    def release_inputs(self, names: Sequence[str]) -> Sequence[str]:
        """Unconnected inputs keep their start values (or the value ``parameters`` gives),
        as in fmpy and OMSimulator: their ports are removed, outputs no longer depend on
        them, and the FMU never gets them set. Listed by ``cosim check``."""
        released = [n for n in names if n in self.in_ports]
        if not released:
            return ()
        given = {var.name: values for var, values in self._starts}
        old = list(self.in_ports)
        for name in released:
            variables = [v for v in self._in_vars if old[v.port] == name]
            values = []
            for v in variables:
                start = given.get(v.name, [self.desc.variable(v.name).start])
                values.append(f"{v.name} = {_shown(start)}")
            self.unconnected_inputs[name] = ", ".join(values)
            del self.in_ports[name]
        kept = list(self.in_ports)
        self._in_vars = [
            dataclasses.replace(v, port=kept.index(old[v.port]))
            for v in self._in_vars
            if old[v.port] in self.in_ports
        ]
        for port in self.out_ports.values():
            if not port.feedthrough:
                continue
            depends = [d for d in (port.depends or old) if d in self.in_ports]
            port.feedthrough = bool(depends)
            port.depends = tuple(depends) if depends else None
        self._layout()
        return released

    def _layout(self) -> None:
        """The kernels' tables: segments of variables per output group, and the buffers
        they address (allocated once: their addresses stay valid for the block's life).
        ``meta`` is made per run from this template (:meth:`kernel_params`)."""
        groups = self.output_groups()
        in_names, out_names = list(self.in_ports), list(self.out_ports)
        segments_in: list[list[_Var]] = []
        segments_out: list[list[_Var]] = []
        for g in groups:
            wanted_in = {p.name for p in g.depends}
            wanted_out = {p.name for p in g.ports}
            segments_in.append([v for v in self._in_vars if in_names[v.port] in wanted_in])
            segments_out.append([v for v in self._out_vars if out_names[v.port] in wanted_out])
        segments_in.append(list(self._in_vars))  # every input: before each doStep
        n_groups = len(groups)
        vr: list[int] = []
        rows: list[list[int]] = []
        #: every segment variable in value-reference order: (variable, is an input)
        self._flat: list[tuple[_Var, bool]] = []
        for index, segment in enumerate([*segments_in, *segments_out]):
            ordered = sorted(segment, key=lambda v: v.kind)  # stable: Real, Integer, Boolean
            rows.append(
                [sum(v.kind == kind for v in ordered) for kind in (fk.REAL, fk.INTEGER, fk.BOOLEAN)]
                + [len(vr)]
            )
            for v in ordered:
                vr.append(v.vr)
                self._flat.append((v, index <= n_groups))
        biggest = max([len(s) for s in (*segments_in, *segments_out)] + [1])
        self._vr = np.array(vr or [0], dtype=np.uint32)
        self._rbuf = np.zeros(fk.R_VALUES + biggest)
        self._ibuf = np.zeros(biggest, dtype=np.int32)
        self._bbuf = np.zeros(fk.B_VALUES + biggest, dtype=np.uint8)
        self._order = np.ones(biggest, dtype=np.int32)
        n = self.instances
        inst_at = fk.HEADER
        fn_at = inst_at + n
        inseg_at = fn_at + fk.ROLES
        outseg_at = inseg_at + fk.SEG * (n_groups + 1)
        addr_at = outseg_at + fk.SEG * n_groups
        daddr_at = addr_at + len(self._flat) * n
        slot_at = daddr_at + len(self._flat) * n
        meta = np.zeros(slot_at + len(self._flat), dtype=np.int64)
        slot_of = {id(v): k for k, v in enumerate(self._in_vars)}
        meta[slot_at:] = [slot_of[id(v)] if is_input else -1 for v, is_input in self._flat]
        # the bits each input of each instance was last set to, and whether they are known
        self._cache = np.zeros(max(len(self._in_vars) * n, 1), dtype=np.int64)
        self._valid = np.zeros_like(self._cache)
        meta[fk.H_NINST] = n
        meta[fk.H_FMI3] = int(self.fmi == 3)
        meta[fk.H_NOSET] = int(not self.can_get_state)  # a master that may roll back: 0
        meta[fk.H_NGROUPS] = n_groups
        meta[fk.H_INST] = inst_at
        meta[fk.H_FN] = fn_at
        meta[fk.H_INSEG] = inseg_at
        meta[fk.H_OUTSEG] = outseg_at
        meta[fk.H_ADDR] = addr_at
        meta[fk.H_DADDR] = daddr_at
        meta[fk.H_VR] = self._vr.ctypes.data
        meta[fk.H_RBUF] = self._rbuf.ctypes.data
        meta[fk.H_IBUF] = self._ibuf.ctypes.data
        meta[fk.H_BBUF] = self._bbuf.ctypes.data
        meta[fk.H_ORDER] = self._order.ctypes.data
        meta[fk.H_SLOT] = slot_at
        meta[fk.H_CACHE] = self._cache.ctypes.data
        meta[fk.H_VALID] = self._valid.ctypes.data
        meta[fk.H_MARK] = self._marker.address if self._marker else self._mark_scratch.ctypes.data
        meta[fk.H_MCODE] = self._mark_base
        self._layout_integrator(meta)
        meta[inseg_at:addr_at] = np.array(rows, dtype=np.int64).ravel()
        self._template = meta
        self._metas: list[weakref.ref[NDArray[np.int64]]] = []  # the runs' metas, alive
        self._status = np.zeros(fk.STATUS_SIZE, dtype=np.int64)

    def _layout_integrator(self, meta: NDArray[np.int64]) -> None:
        """The Model Exchange fields of ``meta`` and the integrator's scratch."""
        from cosim.blocks import _fmu_me as me

        cap = self.desc.capabilities
        nx = cap.number_of_continuous_states if self.model_exchange else 0
        nz = cap.number_of_event_indicators if self.model_exchange else 0
        stride = me.stride(nx, nz)
        self._me = np.zeros(stride * self.instances)
        meta[fk.H_ME_NX] = nx
        meta[fk.H_ME_NZ] = nz
        meta[fk.H_ME_SUBSTEPS] = self.substeps
        meta[fk.H_ME_SOLVER] = me.SOLVERS[self.solver]
        meta[fk.H_ME_BUF] = self._me.ctypes.data
        meta[fk.H_ME_STRIDE] = stride
        meta[fk.H_ME_CIS] = int(cap.needs_completed_integrator_step)
        self._me_stride = stride

    def _live_metas(self) -> list[NDArray[np.int64]]:
        """The template and every run's ``meta`` still referenced (to update pointers)."""
        alive = [m for m in (r() for r in self._metas) if m is not None]
        self._metas = [weakref.ref(m) for m in alive]
        return [self._template, *alive]

    def _set_pointer(self, role_or_instance: str, index: int, value: int) -> None:
        field = fk.H_INST if role_or_instance == "instance" else fk.H_FN
        for meta in self._live_metas():
            meta[int(meta[field]) + index] = value

    # ------------------------------------------------------------------ lifecycle

    def open(self) -> None:
        """Load the binary (once per process and file) and instantiate every instance."""
        lib = _load(self.file, self.desc, self.model_exchange)
        if self.model_exchange:
            missing = [
                f
                for f in fk.FUNCTION_NAMES[self.fmi][fk.F_SET_TIME : fk.F_ENTER_CT + 1]
                if f and not lib.has(f)
            ]
            if missing:
                raise ConfigError(
                    f"block '{self.name}': {self.file.name}: its binary lacks the Model "
                    f"Exchange function {missing[0]}"
                )
        for role, fname in enumerate(fk.FUNCTION_NAMES[self.fmi]):
            self._set_pointer("function", role, lib.address(fname) if fname else 0)
        self._lib = lib
        self._install_marker()
        try:
            for i in range(self.instances):
                self._instantiate(i)
        except BaseException:
            self._free_all()
            raise

    def _install_marker(self) -> None:
        """Mark this block's FMU calls in the process's call marker, when it has one (a
        supervised run: its supervisor names the block and the call a crash or a hang
        happened in, see :mod:`cosim.core.callmark`)."""
        from cosim.core import callmark

        marker = callmark.installed()
        if marker is self._marker:
            return
        calls = fk.call_names(self.fmi, self.model_exchange)
        self._marker = marker
        self._mark_base = marker.register(self.name, "FMU", calls) if marker else 0
        address = marker.address if marker else self._mark_scratch.ctypes.data
        for meta in self._live_metas():
            meta[fk.H_MARK], meta[fk.H_MCODE] = address, self._mark_base

    def _marked(self, call: int, fn: Any, *args: Any, t: float = math.nan, **kw: Any) -> Any:
        """``fn(*args, **kw)``, marked as the FMU call ``call`` (a role or ``fk.C_*``) at
        ``t`` (see :mod:`cosim.core.callmark`)."""
        marker = self._marker
        if marker is None:
            return fn(*args, **kw)
        marker.enter(self._mark_base + call, t)
        try:
            return fn(*args, **kw)
        finally:
            marker.leave()

    def _instance_name(self, i: int) -> str:
        return self.name if self.instances == 1 else f"{self.name}[{i}]"

    def _instantiate(self, i: int) -> None:
        from cosim.fmu.capi import FmiCallError

        sink = functools.partial(self._on_message, i)
        try:
            inst = self._marked(
                fk.C_INSTANTIATE,
                self._lib.instantiate,
                self._instance_name(i),
                logging=self.logging,
                sink=sink,
                model_exchange=self.model_exchange,
            )
        except FmiCallError as exc:
            function = exc.function
            said = self._last_message(i)
            raise ConfigError(
                f"block '{self.name}': {self.file.name}: {function} failed"
                + (f": {said}" if said else "")
            ) from None
        self._inst[i] = inst
        self._set_pointer("instance", i, inst)
        self._initialized[i] = False
        self._broken[i] = False

    def kernel_params(self, h: float) -> fk.FmuParams:
        """This run's ``meta``: the template with the addresses of every variable's value
        (and an input's slope) in the master's buffers, bound for the run."""
        self._install_marker()  # opened before the process had its marker: from now on
        meta = self._template.copy()
        meta[fk.H_EXTRAP] = int(self.extrapolating and self.can_interpolate)
        n = self.instances
        addr, daddr = int(meta[fk.H_ADDR]), int(meta[fk.H_DADDR])
        inputs, outputs = list(self.in_ports.values()), list(self.out_ports.values())
        for j, (v, is_input) in enumerate(self._flat):
            port = (inputs if is_input else outputs)[v.port]
            for i in range(n):
                offset = 8 * (i * v.k + v.element)
                meta[addr + j * n + i] = port.value.ctypes.data + offset
                if is_input and port.slope.size:
                    meta[daddr + j * n + i] = port.slope.ctypes.data + offset
        # a sweep binds a meta per run: forget the dead ones here, not only when a pointer
        # changes (the list grew by one per run)
        self._metas = [r for r in self._metas if r() is not None]
        self._metas.append(weakref.ref(meta))
        self._status[:] = 0
        return fk.FmuParams(meta, self._status)

    def initial_state(self) -> Array:
        return np.zeros(0)

    def initialize(self, t0: float) -> None:
        super().initialize(t0)
        self._status[:] = 0
        self._valid[:] = 0  # the instances have their start values: set every input
        for i in range(self.instances):
            if self._inst[i] == 0:  # freed after a Fatal: a new instance
                self._instantiate(i)
            try:
                self._initialize_instance(i, t0)
            except _CallFailedError as exc:
                raise SimulationError(
                    f"block '{self.name}' failed in initialize: {self._said(exc, t0)}"
                ) from None
        if self.model_exchange:
            self._start_integrator(t0)

    def _start_integrator(self, t0: float) -> None:
        """Model Exchange: the initial event iteration (the FMU leaves initialization in
        event mode), through the same kernel code as the events of the run."""
        from cosim.blocks import _fmu_me as me

        self._me[:] = 0.0
        self._me[me.O_TOL :: self._me_stride] = self.event_tolerance
        me.fmu_me_start(t0, self._template, self._status)
        if self._status[fk.S_KIND] != 0:
            self._note_kernel_failure()
            what = self.failure_message()
            self._status[:] = 0
            raise SimulationError(
                f"block '{self.name}' failed in initialize (the initial event update): {what}"
            )

    def _initialize_instance(self, i: int, t0: float) -> None:
        lib, inst, call = self._lib, self._inst[i], self._marked
        if self.fmi == 2:
            status = call(fk.C_SETUP, lib.fmi2SetupExperiment, inst, 0, 0.0, t0, 0, 0.0, t=t0)
            self._check(i, "fmi2SetupExperiment", status)
        for var, values in self._starts:
            self._set_start(i, var, values[i])
        if self.fmi == 2:
            status = call(fk.C_ENTER_INIT, lib.fmi2EnterInitializationMode, inst, t=t0)
            self._check(i, "fmi2EnterInitializationMode", status)
            status = call(fk.C_EXIT_INIT, lib.fmi2ExitInitializationMode, inst, t=t0)
            self._check(i, "fmi2ExitInitializationMode", status)
        else:
            enter = lib.fmi3EnterInitializationMode
            status = call(fk.C_ENTER_INIT, enter, inst, False, 0.0, t0, False, 0.0, t=t0)
            self._check(i, "fmi3EnterInitializationMode", status)
            status = call(fk.C_EXIT_INIT, lib.fmi3ExitInitializationMode, inst, t=t0)
            self._check(i, "fmi3ExitInitializationMode", status)
        self._initialized[i] = True

    def _set_start(self, i: int, var: _Var, value: Any) -> None:
        lib, inst = self._lib, self._inst[i]
        vr = np.array([var.vr], dtype=np.uint32)
        if var.kind == fk.REAL:
            buf: Any = np.array([value], dtype=np.float64)
        elif var.kind == fk.INTEGER:
            buf = np.array([value], dtype=np.int32)
        else:
            buf = np.array([value], dtype=np.int32 if self.fmi == 2 else np.bool_)
        function = fk.FUNCTION_NAMES[self.fmi][fk.SET_ROLE[var.kind]]
        args = (inst, vr.ctypes.data, 1, buf.ctypes.data) + (() if self.fmi == 2 else (1,))
        status = self._marked(fk.SET_ROLE[var.kind], getattr(lib, function), *args)
        if status > 1:
            said = self._last_message(i)
            raise ConfigError(
                f"{function} returned {_STATUS[status]} for {var.name} = {value!r}"
                + (f": {said}" if said else ""),
                key=self._key(f"parameters.{var.name}"),
            )

    def reset(self) -> None:
        """fmi2Reset / fmi3Reset of every instance (a new instance after a Fatal)."""
        if self._fatal:  # no call is allowed after Fatal: forget those instances
            self._inst = [0] * self.instances
            for i in range(self.instances):
                self._set_pointer("instance", i, 0)
            self._fatal = False
        for i in range(self.instances):
            self._initialized[i] = False
            self._broken[i] = False
            if self._inst[i] == 0:
                continue
            try:
                self._call(i, "reset", self._inst[i])
            except _CallFailedError as exc:
                raise SimulationError(
                    f"block '{self.name}' failed in reset: {self._said(exc, None)}"
                ) from None

    def terminate(self) -> None:
        """fmi2Terminate of every initialized instance that is not in error."""
        self._note_kernel_failure()
        warnings = int(self._status[fk.S_WARNINGS])
        if warnings:
            _log.warning("block '%s': %d FMI calls returned Warning", self.name, warnings)
            self._status[fk.S_WARNINGS] = 0
        if self._fatal:
            return
        first: _CallFailedError | None = None
        for i in range(self.instances):
            if not self._initialized[i] or self._broken[i] or self._inst[i] == 0:
                continue
            self._initialized[i] = False
            try:
                self._call(i, "terminate", self._inst[i])
            except _CallFailedError as exc:
                first = first or exc
        if first is not None:
            raise RuntimeError(self._said(first, None))

    def close(self) -> None:
        """Free every instance and FMU state; the kernels see the pointers zeroed."""
        self._free_all()

    def _free_all(self) -> None:
        lib = self._lib
        if lib is None:
            return
        free_state = getattr(lib, lib._NAMES["free_state"])  # unchecked: freeing anyway
        for i, state in [*self._handles, *enumerate(self._state_slots)]:
            if state and self._inst[i] and not self._fatal:
                slot = ctypes.c_void_p(state)
                self._marked(fk.C_FREE_STATE, free_state, self._inst[i], ctypes.addressof(slot))
        self._handles.clear()
        self._state_slots = [0] * self.instances
        for i in range(self.instances):
            inst, self._inst[i] = self._inst[i], 0
            self._set_pointer("instance", i, 0)
            if inst and not self._fatal:
                self._marked(fk.C_FREE, lib.free, inst)
            self._initialized[i] = False

    # ------------------------------------------------------------------ checkpoints

    def get_state(self) -> Any:
        """Every instance's FMU state: serialized bytes when the FMU can serialize (the
        snapshot owns them), else FMU state handles (freed when the block closes)."""
        if not self.can_get_state:
            raise NotImplementedError(
                f"block '{self.name}': {self.file.name} cannot get and set its state "
                "(canGetAndSetFMUstate is false): a run with it cannot be checkpointed"
            )
        states = []
        for i in range(self.instances):
            try:
                if self.can_serialize:
                    self._state_slots[i] = self._get_fmu_state(i, self._state_slots[i])
                    states.append(self._serialize(i, self._state_slots[i]))
                else:
                    handle = self._get_fmu_state(i, 0)
                    self._handles.append((i, handle))
                    states.append(handle)
            except _CallFailedError as exc:
                raise SimulationError(
                    f"block '{self.name}' failed in get_state: {self._said(exc, None)}"
                ) from None
        if self.model_exchange:  # the integrator's own state: the next time events
            states.append(self._me.copy())
        return tuple(states)

    def set_state(self, state: Any) -> None:
        """Restore the instances' FMU states from :meth:`get_state`."""
        if not self.can_get_state:
            raise NotImplementedError(
                f"block '{self.name}': {self.file.name} cannot get and set its state "
                "(canGetAndSetFMUstate is false): a run with it cannot be restored"
            )
        if self.model_exchange:
            self._me[:] = state[-1]
            state = state[:-1]
        for i, s in enumerate(state):
            try:
                if self.can_serialize:
                    self._state_slots[i] = self._deserialize(i, s, self._state_slots[i])
                    handle = self._state_slots[i]
                else:
                    handle = s
                self._call(i, "set_state", self._inst[i], handle)
            except _CallFailedError as exc:
                raise SimulationError(
                    f"block '{self.name}' failed in set_state: {self._said(exc, None)}"
                ) from None
            self._broken[i] = False
        self._status[:] = 0
        self._valid[:] = 0  # the restored state has the inputs of its time

    def context_state(self) -> Any:
        """The FMU states and the block's view of its instances' lifecycle, kept by a
        run's context while another run of the diagram uses the instances."""
        return self.get_state(), list(self._initialized), list(self._broken)

    def set_context_state(self, state: Any) -> None:
        fmu_states, initialized, broken = state
        self.set_state(fmu_states)
        self._initialized[:], self._broken[:] = initialized, broken

    def _get_fmu_state(self, i: int, state: int) -> int:
        slot = ctypes.c_void_p(state or None)
        self._call(i, "get_state", self._inst[i], ctypes.addressof(slot))
        return int(slot.value or 0)

    def _serialize(self, i: int, state: int) -> bytes:
        size = ctypes.c_size_t()
        inst = self._inst[i]
        self._call(i, "state_size", inst, state, ctypes.addressof(size))
        buf = ctypes.create_string_buffer(size.value)
        self._call(i, "serialize", inst, state, ctypes.addressof(buf), size.value)
        return buf.raw

    def _deserialize(self, i: int, data: bytes, state: int) -> int:
        buf = ctypes.create_string_buffer(data, len(data))
        slot = ctypes.c_void_p(state or None)
        self._call(i, "deserialize", self._inst[i], ctypes.addressof(buf), len(data),
                   ctypes.addressof(slot))  # fmt: skip
        return int(slot.value or 0)

    # ------------------------------------------------------------------ failures, messages

    def _call(self, i: int, helper: str, *args: Any) -> None:
        """The C function of the library's ``helper`` (its FMI 2.0 or 3.0 name, from the
        library's own table), its status checked."""
        function = self._lib._NAMES[helper]
        call = fk.HELPER_CALLS[helper]
        self._check(i, function, self._marked(call, getattr(self._lib, function), *args))

    def _check(self, i: int, function: str, status: int) -> None:
        if status == 1:
            self._status[fk.S_WARNINGS] += 1
        elif status > 1:
            if status >= 3:
                self._broken[i] = True
            if status == 4:
                self._fatal = True
            raise _CallFailedError(function, status, i)

    def _note_kernel_failure(self) -> None:
        """After a kernel failure: the instance in error takes no more calls but reset."""
        st = self._status
        if st[fk.S_KIND] == fk.FAIL_CALL and st[fk.S_FMI] >= 3:
            self._broken[int(st[fk.S_INSTANCE])] = True
            if st[fk.S_FMI] == 4:
                self._fatal = True

    def _on_message(self, i: int, message: Any) -> None:
        self._messages.append((i, message))
        if message.status == 1:
            _log.warning("block '%s': %s", self._instance_name(i), message.text)
        elif message.status == 0:
            _log.info("block '%s': %s", self._instance_name(i), message.text)

    def _last_message(self, i: int) -> str:
        for j, message in reversed(self._messages):
            if j == i:
                return str(message.text)
        return ""

    def _said(self, exc: _CallFailedError, t: float | None) -> str:
        who = f" of instance {exc.instance}" if self.instances > 1 else ""
        when = f" at t = {t:.9g} s" if t is not None else ""
        said = self._last_message(exc.instance)
        return f"{exc.function}{who} returned {_STATUS[exc.status]}{when}" + (
            f": {said}" if said else ""
        )

    def stop_request(self) -> str | None:
        """When the kernels stopped because the FMU asked to terminate the simulation
        (FMI 2.0 ``fmi2Discard`` with ``fmi2Terminated``, FMI 3.0 ``terminateSimulation``,
        a Model Exchange event update or completed step): what to say. The run then
        ends normally at that tick, as fmpy's master ends it; None otherwise."""
        if int(self._status[fk.S_KIND]) != fk.FAIL_TERMINATE:
            return None
        return self.failure_message()

    def failure_message(self) -> str:
        st = self._status
        kind, role, status, i = (int(v) for v in st[: fk.S_WARNINGS])
        t = float(self._rbuf[fk.R_FAIL_T])
        function = fk.FUNCTION_NAMES[self.fmi][role] or "?"
        who = f" of instance {i}" if self.instances > 1 else ""
        said = self._last_message(i)
        tail = f": {said}" if said else ""
        if kind == fk.FAIL_FREED:
            return f"the FMU instance{who} was freed (the diagram was closed) at t = {t:.9g} s"
        if kind == fk.FAIL_TERMINATE:
            return f"{function}{who} asked to terminate the simulation at t = {t:.9g} s{tail}"
        if kind == fk.FAIL_EVENTS:
            return (
                f"the event iteration{who} at t = {t:.9g} s did not converge ({function} "
                "kept asking for new discrete states, or events kept coming at one time)"
            )
        name = _STATUS[status] if 0 <= status < len(_STATUS) else str(status)
        return f"{function}{who} returned {name} at t = {t:.9g} s{tail}"


def _shown(values: list[Any]) -> str:
    """A start value per instance, shown once when all are equal."""
    if all(v == values[0] for v in values):
        return repr(values[0])
    return "[" + ", ".join(repr(v) for v in values) + "]"


def _a(word: str) -> str:
    article = "an" if word[:1] in "aeiou" else "a"
    return f"{article} {word}"


def _value(kind: int, value: Any, key: str) -> Any:
    """A parameter value of the variable's kind (a clear error otherwise)."""
    if kind == fk.BOOLEAN:
        if not isinstance(value, bool):
            raise ConfigError(f"must be true or false, got {value!r}", key=key)
        return value
    if kind == fk.INTEGER:
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
            raise ConfigError(f"must be an integer, got {value!r}", key=key)
        if not -(2**31) <= int(value) < 2**31:
            raise ConfigError(f"must fit in 32 bits, got {value!r}", key=key)
        return int(value)
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ConfigError(f"must be a number, got {value!r}", key=key)
    if math.isnan(value):
        raise ConfigError("must not be nan", key=key)
    return float(value)
