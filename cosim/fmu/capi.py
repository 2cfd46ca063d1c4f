"""Call an FMI 2.0 Co-Simulation binary's C functions directly, from Python or from numba.

fmpy wraps every FMI call in Python (argument conversion, status check, logging): about
1-3 µs a call. A compiled co-simulation loop calls the binary instead: this module loads
it with **its own** ``ctypes.CDLL`` handle (so it stays loaded whatever fmpy does with
its handle) and resolves each FMI 2.0 function as a ctypes function pointer whose
argument types are all plain — ``c_void_p`` (the instance and every array, passed as an
address: ``arr.ctypes.data``), ``c_double``, ``c_size_t``, ``c_int`` — which numba calls
in nopython mode, at the cost of a C call::

    lib = Fmi2Library.from_fmu("fmus/build/servo.fmu", unzip_dir)
    inst = lib.instantiate("servo")              # the instance pointer, an int
    lib.setup(inst, start_time=0.0)              # setupExperiment + enter/exit init
    do_step, set_real = lib.fmi2DoStep, lib.fmi2SetReal   # ctypes function pointers

    @numba.njit
    def run(inst, vr, u, n, dt):
        for k in range(n):
            status = set_real(inst, vr.ctypes.data, 1, u[k:].ctypes.data)
            status |= do_step(inst, k * dt, dt, 1)
            if status > 1:
                return k            # the Python caller reads lib.messages
        return n

The callbacks structure (a Python logger that keeps the FMU's messages in
:attr:`Fmi2Library.messages`, and libc ``calloc``/``free``) is allocated once per library
and kept alive with it. The thin Python methods (:meth:`~Fmi2Library.get_real`, ...) take
numpy arrays and raise :class:`FmiCallError` naming the function, the status and the
FMU's last message; the numba path checks the returned status itself.

:class:`Fmi3Library` does the same for FMI 3.0 Co-Simulation binaries (``fmi3GetFloat64``,
``fmi3DoStep``, ...; its logger callback has no format arguments). Both can route one
instance's messages to a callable of its own (``instantiate(..., sink=f)``: the
``componentEnvironment`` / ``instanceEnvironment`` pointer tells the instances apart), so
several blocks sharing one loaded library each see their own messages.

The library is never unloaded: compiled code may hold its function addresses.
"""

from __future__ import annotations

import ctypes
import itertools
import os
import zipfile
from collections.abc import Callable
from ctypes import c_bool, c_char_p, c_double, c_int, c_size_t, c_void_p
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from cosim.errors import CosimError

#: fmi2Status values
OK, WARNING, DISCARD, ERROR, FATAL, PENDING = range(6)
STATUS_NAMES = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")
#: fmi2Type and fmi2StatusKind values
CO_SIMULATION = 1
LAST_SUCCESSFUL_TIME, TERMINATED = 2, 3

_P, _D, _I, _S = c_void_p, c_double, c_int, c_size_t
#: name -> (restype, argtypes) of every function this module resolves
FUNCTIONS: dict[str, tuple[Any, tuple[Any, ...]]] = {
    "fmi2Instantiate": (_P, (c_char_p, _I, c_char_p, c_char_p, _P, _I, _I)),
    "fmi2FreeInstance": (None, (_P,)),
    "fmi2SetupExperiment": (_I, (_P, _I, _D, _D, _I, _D)),
    "fmi2EnterInitializationMode": (_I, (_P,)),
    "fmi2ExitInitializationMode": (_I, (_P,)),
    "fmi2Terminate": (_I, (_P,)),
    "fmi2Reset": (_I, (_P,)),
    "fmi2GetReal": (_I, (_P, _P, _S, _P)),
    "fmi2SetReal": (_I, (_P, _P, _S, _P)),
    "fmi2GetInteger": (_I, (_P, _P, _S, _P)),
    "fmi2SetInteger": (_I, (_P, _P, _S, _P)),
    "fmi2GetBoolean": (_I, (_P, _P, _S, _P)),
    "fmi2SetBoolean": (_I, (_P, _P, _S, _P)),
    "fmi2SetRealInputDerivatives": (_I, (_P, _P, _S, _P, _P)),
    "fmi2DoStep": (_I, (_P, _D, _D, _I)),
    "fmi2GetFMUstate": (_I, (_P, _P)),
    "fmi2SetFMUstate": (_I, (_P, _P)),
    "fmi2FreeFMUstate": (_I, (_P, _P)),
    "fmi2SerializedFMUstateSize": (_I, (_P, _P, _P)),
    "fmi2SerializeFMUstate": (_I, (_P, _P, _P, _S)),
    "fmi2DeSerializeFMUstate": (_I, (_P, _P, _S, _P)),
    "fmi2GetRealStatus": (_I, (_P, _I, _P)),
    "fmi2GetBooleanStatus": (_I, (_P, _I, _P)),
    # Model Exchange (resolved when the binary has them: a Co-Simulation-only binary may not)
    "fmi2EnterEventMode": (_I, (_P,)),
    "fmi2NewDiscreteStates": (_I, (_P, _P)),
    "fmi2EnterContinuousTimeMode": (_I, (_P,)),
    "fmi2CompletedIntegratorStep": (_I, (_P, _I, _P, _P)),
    "fmi2SetTime": (_I, (_P, _D)),
    "fmi2SetContinuousStates": (_I, (_P, _P, _S)),
    "fmi2GetDerivatives": (_I, (_P, _P, _S)),
    "fmi2GetEventIndicators": (_I, (_P, _P, _S)),
    "fmi2GetContinuousStates": (_I, (_P, _P, _S)),
}
#: fmi2Type values
MODEL_EXCHANGE = 0
#: the functions of one interface only: a binary without that interface may lack them
INTERFACE_ONLY = frozenset(
    {
        "fmi2DoStep", "fmi2SetRealInputDerivatives", "fmi2GetRealStatus",
        "fmi2GetBooleanStatus", "fmi2EnterEventMode", "fmi2NewDiscreteStates",
        "fmi2EnterContinuousTimeMode", "fmi2CompletedIntegratorStep", "fmi2SetTime",
        "fmi2SetContinuousStates", "fmi2GetDerivatives", "fmi2GetEventIndicators",
        "fmi2GetContinuousStates", "fmi3InstantiateCoSimulation", "fmi3DoStep",
        "fmi3InstantiateModelExchange", "fmi3EnterEventMode", "fmi3UpdateDiscreteStates",
        "fmi3EnterContinuousTimeMode", "fmi3CompletedIntegratorStep", "fmi3SetTime",
        "fmi3SetContinuousStates", "fmi3GetContinuousStateDerivatives",
        "fmi3GetEventIndicators", "fmi3GetContinuousStates",
    }
)  # fmt: skip

_B = c_bool  # fmi3Boolean
#: name -> (restype, argtypes) of every FMI 3.0 function :class:`Fmi3Library` resolves
FUNCTIONS3: dict[str, tuple[Any, tuple[Any, ...]]] = {
    "fmi3InstantiateCoSimulation": (
        _P,
        (c_char_p, c_char_p, c_char_p, _B, _B, _B, _B, _P, _S, _P, _P, _P),
    ),
    "fmi3FreeInstance": (None, (_P,)),
    "fmi3EnterInitializationMode": (_I, (_P, _B, _D, _D, _B, _D)),
    "fmi3ExitInitializationMode": (_I, (_P,)),
    "fmi3Terminate": (_I, (_P,)),
    "fmi3Reset": (_I, (_P,)),
    "fmi3GetFloat64": (_I, (_P, _P, _S, _P, _S)),
    "fmi3SetFloat64": (_I, (_P, _P, _S, _P, _S)),
    "fmi3GetInt32": (_I, (_P, _P, _S, _P, _S)),
    "fmi3SetInt32": (_I, (_P, _P, _S, _P, _S)),
    "fmi3GetBoolean": (_I, (_P, _P, _S, _P, _S)),
    "fmi3SetBoolean": (_I, (_P, _P, _S, _P, _S)),
    "fmi3DoStep": (_I, (_P, _D, _D, _B, _P, _P, _P, _P)),
    "fmi3GetFMUState": (_I, (_P, _P)),
    "fmi3SetFMUState": (_I, (_P, _P)),
    "fmi3FreeFMUState": (_I, (_P, _P)),
    "fmi3SerializedFMUStateSize": (_I, (_P, _P, _P)),
    "fmi3SerializeFMUState": (_I, (_P, _P, _P, _S)),
    "fmi3DeserializeFMUState": (_I, (_P, _P, _S, _P)),
    # Model Exchange
    "fmi3InstantiateModelExchange": (_P, (c_char_p, c_char_p, c_char_p, _B, _B, _P, _P)),
    "fmi3EnterEventMode": (_I, (_P,)),
    "fmi3UpdateDiscreteStates": (_I, (_P, _P, _P, _P, _P, _P, _P)),
    "fmi3EnterContinuousTimeMode": (_I, (_P,)),
    "fmi3CompletedIntegratorStep": (_I, (_P, _B, _P, _P)),
    "fmi3SetTime": (_I, (_P, _D)),
    "fmi3SetContinuousStates": (_I, (_P, _P, _S)),
    "fmi3GetContinuousStateDerivatives": (_I, (_P, _P, _S)),
    "fmi3GetEventIndicators": (_I, (_P, _P, _S)),
    "fmi3GetContinuousStates": (_I, (_P, _P, _S)),
}

#: environment keys of instances whose messages go to a sink of their own
_SINK_KEYS = itertools.count(1)
Sink = Callable[["FmiMessage"], None]

# fmi2CallbackLogger is variadic (a printf format); the FMUs of fmus/ pass the finished
# message as the format, so the fixed arguments carry it (as fmpy's logger assumes).
_LOGGER = ctypes.CFUNCTYPE(None, c_void_p, c_char_p, c_int, c_char_p, c_char_p)


class _Callbacks(ctypes.Structure):
    _fields_ = [
        ("logger", _LOGGER),
        ("allocateMemory", c_void_p),
        ("freeMemory", c_void_p),
        ("stepFinished", c_void_p),
        ("componentEnvironment", c_void_p),
    ]


class FmiCallError(CosimError):
    """An FMI function returned Discard, Error or Fatal.

    ``function``, ``status`` (the fmi2Status number) and ``messages`` (what the FMU
    logged during the call) are attributes.
    """

    def __init__(self, model: str, function: str, status: int, messages: list[FmiMessage]):
        self.function, self.status, self.messages = function, status, messages
        name = STATUS_NAMES[status] if 0 <= status < len(STATUS_NAMES) else str(status)
        last = messages[-1].text if messages else ""
        last = last[len(model) + 2 :] if last.startswith(f"{model}: ") else last
        said = f": {last}" if last else ""
        super().__init__(f"{model}: {function} returned {name} ({status}){said}")


@dataclass(frozen=True)
class FmiMessage:
    """One message the FMU logged."""

    instance: str
    status: int
    category: str
    text: str


class _Library:
    """What the FMI 2.0 and 3.0 libraries share: function addresses, status checks, and
    the helpers whose C functions differ only in name (:attr:`_NAMES`)."""

    model: str
    messages: list[FmiMessage]
    #: helper -> the C function it calls
    _NAMES: ClassVar[dict[str, str]]

    def _load(
        self, path: str | os.PathLike[str], model: str | None, functions: dict[str, Any]
    ) -> None:
        """Load the binary (our own handle: it stays loaded) and bind ``functions``."""
        self.path = Path(path)
        self.model = model or self.path.stem
        self.messages = []
        self._sinks: dict[int, Sink] = {}  # environment key -> where its messages go
        self._dll = ctypes.CDLL(str(self.path))
        for name, (restype, argtypes) in functions.items():
            try:
                fn = getattr(self._dll, name)
            except AttributeError:
                if name in INTERFACE_ONLY:  # the binary lacks that interface
                    continue
                raise
            fn.restype, fn.argtypes = restype, list(argtypes)
            setattr(self, name, fn)

    def has(self, name: str) -> bool:
        """Whether the binary exports the function ``name``."""
        return hasattr(self, name)

    def address(self, name: str) -> int:
        """The C address of the function ``name`` (0 when the binary lacks it)."""
        if not self.has(name):
            return 0
        return int(ctypes.cast(getattr(self, name), c_void_p).value or 0)

    def check(self, function: str, status: int, since: int = 0) -> int:
        """Raise :class:`FmiCallError` when ``status`` is Discard or worse; returns it."""
        if status > WARNING:
            raise FmiCallError(self.model, function, status, self.messages[since:])
        return status

    def _call(self, function: str, *args: Any, since: int | None = None) -> int:
        """Call the C function ``function`` and check its status (the error carries the
        messages logged since ``since``, default: since this call)."""
        n = len(self.messages) if since is None else since
        return self.check(function, getattr(self, function)(*args), n)

    def enter(self, inst: int, start_time: float = 0.0, stop_time: float | None = None) -> None:
        raise NotImplementedError

    def exit(self, inst: int) -> None:
        """fmi2/fmi3ExitInitializationMode."""
        self._call(self._NAMES["exit"], inst)

    def setup(self, inst: int, start_time: float = 0.0, stop_time: float | None = None) -> None:
        """Enter and exit initialization mode (set parameters and start values before,
        with :meth:`enter` and :meth:`exit` in between when inputs must be set during
        initialization)."""
        self.enter(inst, start_time, stop_time)
        self.exit(inst)

    def get_state(self, inst: int, state: int = 0) -> int:
        """fmi2GetFMUstate / fmi3GetFMUState (into ``state`` when given); returns the
        state pointer."""
        slot = c_void_p(state or None)
        self._call(self._NAMES["get_state"], inst, ctypes.addressof(slot))
        return int(slot.value or 0)

    def set_state(self, inst: int, state: int) -> None:
        """fmi2SetFMUstate / fmi3SetFMUState."""
        self._call(self._NAMES["set_state"], inst, state)

    def free_state(self, inst: int, state: int) -> None:
        """fmi2FreeFMUstate / fmi3FreeFMUState."""
        slot = c_void_p(state)
        self._call(self._NAMES["free_state"], inst, ctypes.addressof(slot))

    def serialize(self, inst: int, state: int) -> bytes:
        """The serialized FMU state: its size, then the bytes."""
        size = c_size_t()
        n = len(self.messages)
        self._call(self._NAMES["state_size"], inst, state, ctypes.addressof(size), since=n)
        buf = ctypes.create_string_buffer(size.value)
        self._call(
            self._NAMES["serialize"], inst, state, ctypes.addressof(buf), size.value, since=n
        )
        return buf.raw

    def deserialize(self, inst: int, data: bytes) -> int:
        """Deserialize ``data`` into a new FMU state; returns its pointer."""
        buf = ctypes.create_string_buffer(data, len(data))
        slot = c_void_p(None)
        self._call(
            self._NAMES["deserialize"], inst, ctypes.addressof(buf), len(data),
            ctypes.addressof(slot),
        )  # fmt: skip
        return int(slot.value or 0)

    def terminate(self, inst: int) -> None:
        """fmi2/fmi3Terminate."""
        self._call(self._NAMES["terminate"], inst)

    def reset(self, inst: int) -> None:
        """fmi2/fmi3Reset."""
        self._call(self._NAMES["reset"], inst)


class Fmi2Library(_Library):
    """An FMI 2.0 binary and its functions as ctypes function pointers.

    Attributes
    ----------
    path
        The shared library.
    guid
        The GUID to instantiate with (from the model description when loaded with
        :meth:`from_fmu`, else ``None``: pass it to :meth:`instantiate`).
    resource_uri
        ``file:`` URI of the FMU's ``resources`` folder (``""`` when not known).
    messages
        Everything the FMU logged, oldest first (clear it at will).
    fmi2DoStep, fmi2SetReal, ...
        Every function of :data:`FUNCTIONS`, callable from Python and numba.
    """

    _NAMES: ClassVar[dict[str, str]] = {
        "exit": "fmi2ExitInitializationMode", "get_state": "fmi2GetFMUstate",
        "set_state": "fmi2SetFMUstate", "free_state": "fmi2FreeFMUstate",
        "state_size": "fmi2SerializedFMUstateSize", "serialize": "fmi2SerializeFMUstate",
        "deserialize": "fmi2DeSerializeFMUstate", "terminate": "fmi2Terminate",
        "reset": "fmi2Reset",
    }  # fmt: skip

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        guid: str | None = None,
        resource_uri: str = "",
        model: str | None = None,
    ):
        self._load(path, model, FUNCTIONS)
        self.guid = guid
        self.resource_uri = resource_uri
        self._instances: dict[int, tuple[Any, int]] = {}  # instance -> (callbacks, key)
        libc = ctypes.CDLL(None)
        self._logger = _LOGGER(self._log)  # kept alive with the library
        self._callbacks = _Callbacks(
            logger=self._logger,
            allocateMemory=ctypes.cast(libc.calloc, c_void_p).value,
            freeMemory=ctypes.cast(libc.free, c_void_p).value,
            stepFinished=None,
            componentEnvironment=None,
        )

    @classmethod
    def from_fmu(
        cls, fmu: str | os.PathLike[str], unzip_dir: str | os.PathLike[str]
    ) -> Fmi2Library:
        """Unpack the FMI 2.0 Co-Simulation FMU ``fmu`` into ``unzip_dir`` and load its
        binary for this platform (:func:`cosim.fmu.describe` checks it first)."""
        import fmpy

        from cosim.fmu.describe import describe

        desc = describe(fmu, require_cs=True)
        if desc.fmi_major != 2:
            raise CosimError(f"{fmu}: an FMI {desc.fmi_version} FMU; capi calls FMI 2.0 binaries")
        out = Path(unzip_dir)
        with zipfile.ZipFile(fmu) as zf:
            zf.extractall(out)
        ident = desc.capabilities.model_identifier
        binary = out / "binaries" / fmpy.platform / f"{ident}{fmpy.sharedLibraryExtension}"
        return cls(
            binary, guid=desc.guid, resource_uri=(out / "resources").resolve().as_uri(), model=ident
        )

    # ---- Python-speed helpers that check the status ----

    def instantiate(
        self,
        name: str | None = None,
        guid: str | None = None,
        *,
        logging: bool = False,
        sink: Sink | None = None,
        model_exchange: bool = False,
    ) -> int:
        """fmi2Instantiate for Co-Simulation (``model_exchange``: for Model Exchange);
        returns the instance pointer as an int.

        ``sink``: where this instance's messages go (instead of :attr:`messages`); it gets
        a callbacks structure of its own, kept until :meth:`free`.
        """
        since = len(self.messages)
        guid = guid if guid is not None else self.guid
        if guid is None:
            raise CosimError(f"{self.model}: instantiate needs the GUID of the model description")
        callbacks, key = self._callbacks, 0
        if sink is not None:
            key = next(_SINK_KEYS)
            self._sinks[key] = sink
            callbacks = _Callbacks(
                logger=self._logger,
                allocateMemory=self._callbacks.allocateMemory,
                freeMemory=self._callbacks.freeMemory,
                stepFinished=None,
                componentEnvironment=key,
            )
        inst = self.fmi2Instantiate(  # type: ignore[attr-defined]
            (name or self.model).encode(),
            MODEL_EXCHANGE if model_exchange else CO_SIMULATION,
            guid.encode(),
            self.resource_uri.encode(),
            ctypes.addressof(callbacks),
            0,
            int(logging),
        )
        if not inst:
            self._sinks.pop(key, None)
            raise FmiCallError(self.model, "fmi2Instantiate", ERROR, self.messages[since:])
        self._instances[int(inst)] = (callbacks, key)
        return int(inst)

    def enter(self, inst: int, start_time: float = 0.0, stop_time: float | None = None) -> None:
        """fmi2SetupExperiment and fmi2EnterInitializationMode."""
        n = len(self.messages)
        self._call(
            "fmi2SetupExperiment", inst, 0, 0.0, start_time, int(stop_time is not None),
            stop_time or 0.0, since=n,
        )  # fmt: skip
        self._call("fmi2EnterInitializationMode", inst, since=n)

    def _array_call(self, function: str, inst: int, vr: NDArray[np.uint32], values: Any) -> None:
        self._call(function, inst, vr.ctypes.data, vr.size, values.ctypes.data)

    def get_real(self, inst: int, vr: NDArray[np.uint32], out: NDArray[np.float64]) -> None:
        """fmi2GetReal of ``vr`` into ``out`` (contiguous, same length)."""
        self._array_call("fmi2GetReal", inst, vr, out)

    def set_real(self, inst: int, vr: NDArray[np.uint32], values: NDArray[np.float64]) -> None:
        """fmi2SetReal of ``vr`` to ``values``."""
        self._array_call("fmi2SetReal", inst, vr, values)

    def get_integer(self, inst: int, vr: NDArray[np.uint32], out: NDArray[np.int32]) -> None:
        """fmi2GetInteger of ``vr`` into ``out`` (int32)."""
        self._array_call("fmi2GetInteger", inst, vr, out)

    def set_integer(self, inst: int, vr: NDArray[np.uint32], values: NDArray[np.int32]) -> None:
        """fmi2SetInteger of ``vr`` to ``values`` (int32)."""
        self._array_call("fmi2SetInteger", inst, vr, values)

    def set_input_derivatives(
        self, inst: int, vr: NDArray[np.uint32], values: NDArray[np.float64]
    ) -> None:
        """fmi2SetRealInputDerivatives of order 1 (linear extrapolation)."""
        order = np.ones(vr.size, dtype=np.int32)
        self._call(
            "fmi2SetRealInputDerivatives", inst, vr.ctypes.data, vr.size, order.ctypes.data,
            values.ctypes.data,
        )  # fmt: skip

    def do_step(self, inst: int, t: float, h: float) -> None:
        """fmi2DoStep from ``t`` over ``h``."""
        self._call("fmi2DoStep", inst, t, h, 1)

    def free(self, inst: int) -> None:
        """fmi2FreeInstance (the library stays loaded)."""
        self.fmi2FreeInstance(inst)  # type: ignore[attr-defined]
        _, key = self._instances.pop(int(inst), (None, 0))
        self._sinks.pop(key, None)

    def _log(
        self,
        env: Any,
        instance: bytes | None,
        status: int,
        category: bytes | None,
        message: bytes | None,
    ) -> None:
        msg = FmiMessage(
            _text(instance), int(status), _text(category), _text(message).replace("%%", "%")
        )
        _deliver(self, env, msg)


def _text(b: bytes | None) -> str:
    return b.decode("utf-8", "replace") if b else ""


def _deliver(lib: Fmi2Library | Fmi3Library, env: int | None, msg: FmiMessage) -> None:
    """To the sink of the instance's environment key, else to ``lib.messages``."""
    sink = lib._sinks.get(env or 0)
    if sink is None:
        lib.messages.append(msg)
        return
    try:
        sink(msg)
    except Exception:  # a callback from C must not raise
        lib.messages.append(msg)


# fmi3LogMessageCallback(instanceEnvironment, status, category, message): no format
_LOGGER3 = ctypes.CFUNCTYPE(None, c_void_p, c_int, c_char_p, c_char_p)


class Fmi3Library(_Library):
    """An FMI 3.0 Co-Simulation binary and its functions as ctypes function pointers.

    The FMI 3.0 counterpart of :class:`Fmi2Library` (the same attributes; ``guid`` is the
    instantiation token, ``resource_path`` the ``resources`` folder as a path): every
    function of :data:`FUNCTIONS3`, callable from Python and numba, and thin Python
    helpers that check the status.
    """

    _NAMES: ClassVar[dict[str, str]] = {
        "exit": "fmi3ExitInitializationMode", "get_state": "fmi3GetFMUState",
        "set_state": "fmi3SetFMUState", "free_state": "fmi3FreeFMUState",
        "state_size": "fmi3SerializedFMUStateSize", "serialize": "fmi3SerializeFMUState",
        "deserialize": "fmi3DeserializeFMUState", "terminate": "fmi3Terminate",
        "reset": "fmi3Reset",
    }  # fmt: skip

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        token: str | None = None,
        resource_path: str = "",
        model: str | None = None,
    ):
        self._load(path, model, FUNCTIONS3)
        self.guid = token
        self.resource_path = resource_path
        self._names: dict[int, str] = {}  # environment key -> instance name (for messages)
        self._instances: dict[int, int] = {}  # instance -> environment key
        self._logger = _LOGGER3(self._log)  # kept alive with the library

    @classmethod
    def from_fmu(
        cls, fmu: str | os.PathLike[str], unzip_dir: str | os.PathLike[str]
    ) -> Fmi3Library:
        """Unpack the FMI 3.0 Co-Simulation FMU ``fmu`` into ``unzip_dir`` and load its
        binary for this platform."""
        import fmpy

        from cosim.fmu.describe import describe

        desc = describe(fmu, require_cs=True)
        if desc.fmi_major != 3:
            raise CosimError(f"{fmu}: an FMI {desc.fmi_version} FMU; Fmi3Library loads FMI 3.0")
        out = Path(unzip_dir)
        with zipfile.ZipFile(fmu) as zf:
            zf.extractall(out)
        ident = desc.capabilities.model_identifier
        binary = out / "binaries" / fmpy.platform_tuple / f"{ident}{fmpy.sharedLibraryExtension}"
        resources = str((out / "resources").resolve()) + os.sep
        return cls(binary, token=desc.guid, resource_path=resources, model=ident)

    def instantiate(
        self,
        name: str | None = None,
        token: str | None = None,
        *,
        logging: bool = False,
        sink: Sink | None = None,
        model_exchange: bool = False,
    ) -> int:
        """fmi3InstantiateCoSimulation (no event mode, no early return; ``model_exchange``:
        fmi3InstantiateModelExchange); returns the instance pointer as an int. ``sink`` as
        for :meth:`Fmi2Library.instantiate`."""
        since = len(self.messages)
        token = token if token is not None else self.guid
        if token is None:
            raise CosimError(f"{self.model}: instantiate needs the instantiation token")
        key = next(_SINK_KEYS)
        name = name or self.model
        self._names[key] = name
        if sink is not None:
            self._sinks[key] = sink
        logger = ctypes.cast(self._logger, c_void_p).value
        function = (
            "fmi3InstantiateModelExchange" if model_exchange else "fmi3InstantiateCoSimulation"
        )
        if not self.has(function):
            raise FmiCallError(self.model, function, ERROR, [])
        if model_exchange:
            inst = self.fmi3InstantiateModelExchange(  # type: ignore[attr-defined]
                name.encode(), token.encode(), self.resource_path.encode(), False,
                bool(logging), key, logger,
            )  # fmt: skip
        else:
            inst = self.fmi3InstantiateCoSimulation(  # type: ignore[attr-defined]
                name.encode(), token.encode(), self.resource_path.encode(), False,
                bool(logging), False, False, None, 0, key, logger, None,
            )  # fmt: skip
        if not inst:
            self._sinks.pop(key, None)
            self._names.pop(key, None)
            raise FmiCallError(self.model, function, ERROR, self.messages[since:])
        self._instances[int(inst)] = key
        return int(inst)

    def enter(self, inst: int, start_time: float = 0.0, stop_time: float | None = None) -> None:
        """fmi3EnterInitializationMode."""
        self._call(
            "fmi3EnterInitializationMode", inst, False, 0.0, start_time,
            stop_time is not None, stop_time or 0.0,
        )  # fmt: skip

    def _array_call(self, function: str, inst: int, vr: NDArray[np.uint32], values: Any) -> None:
        self._call(function, inst, vr.ctypes.data, vr.size, values.ctypes.data, vr.size)

    def get_real(self, inst: int, vr: NDArray[np.uint32], out: NDArray[np.float64]) -> None:
        """fmi3GetFloat64 of ``vr`` into ``out``."""
        self._array_call("fmi3GetFloat64", inst, vr, out)

    def set_real(self, inst: int, vr: NDArray[np.uint32], values: NDArray[np.float64]) -> None:
        """fmi3SetFloat64 of ``vr`` to ``values``."""
        self._array_call("fmi3SetFloat64", inst, vr, values)

    def get_integer(self, inst: int, vr: NDArray[np.uint32], out: NDArray[np.int32]) -> None:
        """fmi3GetInt32 of ``vr`` into ``out``."""
        self._array_call("fmi3GetInt32", inst, vr, out)

    def set_integer(self, inst: int, vr: NDArray[np.uint32], values: NDArray[np.int32]) -> None:
        """fmi3SetInt32 of ``vr`` to ``values``."""
        self._array_call("fmi3SetInt32", inst, vr, values)

    def get_boolean(self, inst: int, vr: NDArray[np.uint32], out: NDArray[np.bool_]) -> None:
        """fmi3GetBoolean of ``vr`` into ``out`` (numpy bool, one byte each)."""
        self._array_call("fmi3GetBoolean", inst, vr, out)

    def set_boolean(self, inst: int, vr: NDArray[np.uint32], values: NDArray[np.bool_]) -> None:
        """fmi3SetBoolean of ``vr`` to ``values``."""
        self._array_call("fmi3SetBoolean", inst, vr, values)

    def do_step(self, inst: int, t: float, h: float) -> bool:
        """fmi3DoStep from ``t`` over ``h``; returns whether the FMU asked to terminate."""
        flags = (c_bool * 3)()
        last = c_double()
        at = ctypes.addressof(flags)
        self._call("fmi3DoStep", inst, t, h, True, at, at + 1, at + 2, ctypes.addressof(last))
        return bool(flags[1])

    def free(self, inst: int) -> None:
        """fmi3FreeInstance (the library stays loaded)."""
        self.fmi3FreeInstance(inst)  # type: ignore[attr-defined]
        key = self._instances.pop(int(inst), 0)
        self._sinks.pop(key, None)
        self._names.pop(key, None)

    def _log(self, env: Any, status: int, category: bytes | None, message: bytes | None) -> None:
        name = self._names.get(env or 0, self.model)
        _deliver(self, env, FmiMessage(name, int(status), _text(category), _text(message)))
