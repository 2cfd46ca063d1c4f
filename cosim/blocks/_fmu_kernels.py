"""The FMU block's kernels: numba code that calls an FMU's C functions through pointers.

An FMU's functions are called at C speed from the compiled loop (and, through the same
kernels' entry points, from the interpreted one) through **function pointers held as
int64 values** in the kernel parameters, not baked into the machine code: numba's
on-disk cache keeps the compiled kernels and loops, and the addresses of a library
loaded in another process are data. The calls are made by small ``@intrinsic`` functions
that cast the int64 to a function pointer of the C signature (``inttoptr`` + ``call`` in
LLVM); the values exchanged with the FMU pass through scratch buffers that the kernels
address the same way (``load_f64`` / ``store_f64``, ...).

The parameter tuple :class:`FmuParams` has two arrays (every array is unboxed on each
call from Python, so few is fast): ``meta`` (int64) holds the layout — header, instance
pointers, function addresses, segment rows — and **addresses**: of the scratch buffers
and of every variable's value in the master's signal buffers (its port's slot for each
instance, bound once per run), so the kernels never touch the port tuples. The kernels
are one basic block that hands ``meta``'s and ``status``'s addresses to the worker,
which reads and writes through addresses only: numba counts references on every array
it handles (an atomic increment and decrement each time one is passed on), and on an
int64 none; the reference counts of the kernels' own array arguments cancel within
their single block. ``status`` is the failure channel of the core (``P.status[0] != 0``
stops the run, see :mod:`cosim.core.loopgen`)::

    status = [kind, function role, fmi status, instance, warnings]
    kind: 0 ok, FAIL_CALL a call returned Discard/Error/Fatal, FAIL_FREED the instance
          was freed (the diagram was closed), FAIL_TERMINATE the FMU asked to terminate
          (the run then ends normally, see FMU.stop_request), FAIL_EVENTS a Model
          Exchange event iteration did not converge

Variables are grouped in **segments**: one per output group (the outputs it gets and the
inputs they depend on, set first), and one more input segment with every input (set
before each doStep). A segment's variables are contiguous in the value-reference array,
Real first, then Integer, then Boolean, so each kind is one FMI call; the value of
variable ``j`` (numbered across all segments) for instance ``i`` is at the address
``meta[meta[H_ADDR] + j * n + i]`` (an input's slope at ``H_DADDR``; n instances).

Per output group g, per instance i:  set the inputs of segment g, get its outputs.
Per step, per instance i:            set every input, their derivatives (FMI 2.0, when
                                     the run extrapolates), doStep.

Every FMU call is **marked** (:func:`mark` before, :func:`unmark` after: a counter, the
call's code ``meta[H_MCODE] + role`` and its time, stored at ``meta[H_MARK]``), so that a
supervisor knows which block and call a process died or hung in
(:mod:`cosim.core.callmark`; without a marker the address is a scratch of the block's).

An FMU keeps an input's value until it is set again, so a set whose values are, bit for
bit, those the instance was last given is skipped (a cache per instance and input,
invalidated when the instance is reset or its state restored): the inputs a group set
for its outputs are not set again before the step, and a constant input is set once.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic
from numpy.typing import NDArray

# ---------------------------------------------------------------------------- layout

# The numbers below are numpy int64s, not Python ints: numba types a global Python int as
# a literal, and compiles a helper once for each literal it is called with (``_fail``
# had 26 versions, ``_m`` one per header field), where an int64 gives one version.


def _codes(start: int, stop: int) -> tuple[np.int64, ...]:
    return tuple(np.int64(i) for i in range(start, stop))


#: header fields of ``meta``
(
    H_NINST,  # number of instances
    H_FMI3,  # 1: FMI 3.0 signatures
    H_EXTRAP,  # 1: pass input derivatives before doStep
    H_NOSET,  # noSetFMUStatePriorToCurrentPoint
    H_NGROUPS,  # output groups G (input segments: G + 1)
    H_INST,  # offset of the instance pointers
    H_FN,  # offset of the function addresses
    H_INSEG,  # offset of the input segment rows
    H_OUTSEG,  # offset of the output segment rows
    H_ADDR,  # offset of the value addresses (variable j, instance i: j * n + i)
    H_DADDR,  # offset of the slope addresses of the inputs (same numbering; 0: none)
    H_VR,  # address of the value references (uint32)
    H_RBUF,  # address of the float64 scratch
    H_IBUF,  # address of the int32 scratch
    H_BBUF,  # address of the uint8 scratch
    H_ORDER,  # address of the derivative orders (int32 ones)
    H_SLOT,  # offset of each input variable's slot in the cache (input j: its FMU input)
    H_CACHE,  # address of the cache: the bits each input slot was last set to (int64)
    H_VALID,  # address of the cache's validity flags (int64; 0 after reset or restore)
    H_ME_NX,  # Model Exchange (cosim.blocks._fmu_me): continuous states per instance
    H_ME_NZ,  # event indicators per instance
    H_ME_SUBSTEPS,  # integrator steps per block step
    H_ME_SOLVER,  # 0 RK4, 1 forward Euler
    H_ME_BUF,  # address of the integrator's float64 scratch (H_ME_STRIDE per instance)
    H_ME_STRIDE,  # float64 values per instance in that scratch
    H_ME_CIS,  # 1: call completedIntegratorStep after each integrator step
    H_MARK,  # address of the call marker (cosim.core.callmark; else the block's scratch)
    H_MCODE,  # the block's code base in the marker (a call's code: base + its role)
) = _codes(0, 28)
HEADER = 32
#: a segment row: Real, Integer and Boolean counts, first variable index
SEG = 4
#: function roles (indices into the function addresses)
(F_GET_REAL, F_SET_REAL, F_GET_INT, F_SET_INT, F_GET_BOOL, F_SET_BOOL, F_SET_RDER,
 F_DO_STEP) = _codes(0, 8)  # fmt: skip
#: Model Exchange roles (cosim.blocks._fmu_me)
(
    F_SET_TIME,
    F_SET_X,
    F_GET_DX,
    F_GET_Z,
    F_GET_X,
    F_COMPLETED,
    F_ENTER_EVENT,
    F_UPDATE,
    F_ENTER_CT,
) = _codes(8, 17)
#: FMI 2.0 fmi2GetBooleanStatus (fmi2Terminated after a Discard)
F_BOOL_STATUS = np.int64(17)
ROLES = 18
#: the C functions of each role, FMI 2.0 and FMI 3.0 (None: the version has none)
FUNCTION_NAMES = {
    2: (
        "fmi2GetReal",
        "fmi2SetReal",
        "fmi2GetInteger",
        "fmi2SetInteger",
        "fmi2GetBoolean",
        "fmi2SetBoolean",
        "fmi2SetRealInputDerivatives",
        "fmi2DoStep",
        "fmi2SetTime",
        "fmi2SetContinuousStates",
        "fmi2GetDerivatives",
        "fmi2GetEventIndicators",
        "fmi2GetContinuousStates",
        "fmi2CompletedIntegratorStep",
        "fmi2EnterEventMode",
        "fmi2NewDiscreteStates",
        "fmi2EnterContinuousTimeMode",
        "fmi2GetBooleanStatus",
    ),
    3: (
        "fmi3GetFloat64",
        "fmi3SetFloat64",
        "fmi3GetInt32",
        "fmi3SetInt32",
        "fmi3GetBoolean",
        "fmi3SetBoolean",
        None,
        "fmi3DoStep",
        "fmi3SetTime",
        "fmi3SetContinuousStates",
        "fmi3GetContinuousStateDerivatives",
        "fmi3GetEventIndicators",
        "fmi3GetContinuousStates",
        "fmi3CompletedIntegratorStep",
        "fmi3EnterEventMode",
        "fmi3UpdateDiscreteStates",
        "fmi3EnterContinuousTimeMode",
        None,
    ),
}
#: the calls made from Python (set-up, lifecycle, states), numbered after the roles
(
    C_INSTANTIATE,
    C_SETUP,
    C_ENTER_INIT,
    C_EXIT_INIT,
    C_TERMINATE,
    C_RESET,
    C_FREE,
    C_GET_STATE,
    C_SET_STATE,
    C_FREE_STATE,
    C_STATE_SIZE,
    C_SERIALIZE,
    C_DESERIALIZE,
) = range(ROLES, ROLES + 13)
#: the library helper (cosim.fmu.capi ``_NAMES``) of each such call
HELPER_CALLS = {
    "exit": C_EXIT_INIT,
    "terminate": C_TERMINATE,
    "reset": C_RESET,
    "get_state": C_GET_STATE,
    "set_state": C_SET_STATE,
    "free_state": C_FREE_STATE,
    "state_size": C_STATE_SIZE,
    "serialize": C_SERIALIZE,
    "deserialize": C_DESERIALIZE,
}


def call_names(fmi: int, model_exchange: bool) -> tuple[str, ...]:
    """The C function of every marked call (a role, then a ``C_*`` call), for the call
    marker's directory: what a supervisor names when the process dies inside one."""
    if fmi == 2:
        rest = ("fmi2Instantiate", "fmi2SetupExperiment", "fmi2EnterInitializationMode",
                "fmi2ExitInitializationMode", "fmi2Terminate", "fmi2Reset", "fmi2FreeInstance",
                "fmi2GetFMUstate", "fmi2SetFMUstate", "fmi2FreeFMUstate",
                "fmi2SerializedFMUstateSize", "fmi2SerializeFMUstate",
                "fmi2DeSerializeFMUstate")  # fmt: skip
    else:
        kind = "ModelExchange" if model_exchange else "CoSimulation"
        rest = (f"fmi3Instantiate{kind}", "?", "fmi3EnterInitializationMode",
                "fmi3ExitInitializationMode", "fmi3Terminate", "fmi3Reset", "fmi3FreeInstance",
                "fmi3GetFMUState", "fmi3SetFMUState", "fmi3FreeFMUState",
                "fmi3SerializedFMUStateSize", "fmi3SerializeFMUState",
                "fmi3DeserializeFMUState")  # fmt: skip
    return tuple(f or "?" for f in FUNCTION_NAMES[fmi]) + rest


#: the set role of each variable kind (REAL, INTEGER, BOOLEAN)
SET_ROLE = (F_SET_REAL, F_SET_INT, F_SET_BOOL)
#: float64 scratch: the failure time, FMI 3.0's last successful time, then the values
R_FAIL_T, R_LAST, R_VALUES = _codes(0, 3)
#: uint8 scratch: FMI 3.0 doStep's three flags, then Boolean values
B_FLAGS, B_VALUES = np.int64(0), np.int64(3)
#: status fields and failure kinds
S_KIND, S_ROLE, S_FMI, S_INSTANCE, S_WARNINGS = _codes(0, 5)
STATUS_SIZE = 5
FAIL_CALL, FAIL_FREED, FAIL_TERMINATE, FAIL_EVENTS = _codes(1, 5)
#: variable kinds
REAL, INTEGER, BOOLEAN = 0, 1, 2


class FmuParams(NamedTuple):
    """The FMU block's kernel parameters (see the module docstring)."""

    meta: NDArray[np.int64]
    status: NDArray[np.int64]


# ---------------------------------------------------------------------------- intrinsics

_I8P = ir.IntType(8).as_pointer()
_I32 = ir.IntType(32)
_I64 = ir.IntType(64)
_F64 = ir.DoubleType()
_U8 = ir.IntType(8)


def _fn(builder: ir.IRBuilder, address: ir.Value, ret: ir.Type, args: list[ir.Type]) -> ir.Value:
    return builder.inttoptr(address, ir.FunctionType(ret, args).as_pointer())


def _p(builder: ir.IRBuilder, value: ir.Value) -> ir.Value:
    return builder.inttoptr(value, _I8P)


@intrinsic
def call_vsv(typingctx, fn, inst, vr, n, values):  # type: ignore[no-untyped-def]
    """``int fn(void *inst, const uint32 *vr, size_t n, void *values)``: fmi2Get/Set*."""
    sig = types.int32(types.int64, types.int64, types.int64, types.int64, types.int64)

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        f, c, v, k, x = args
        callee = _fn(builder, f, _I32, [_I8P, _I8P, _I64, _I8P])
        return builder.call(callee, [_p(builder, c), _p(builder, v), k, _p(builder, x)])

    return sig, codegen


@intrinsic
def call_vsvs(typingctx, fn, inst, vr, n, values, nvalues):  # type: ignore[no-untyped-def]
    """``int fn(void *, const uint32 *, size_t, void *, size_t)``: fmi3Get/Set*."""
    sig = types.int32(*([types.int64] * 6))

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        f, c, v, k, x, m = args
        callee = _fn(builder, f, _I32, [_I8P, _I8P, _I64, _I8P, _I64])
        return builder.call(callee, [_p(builder, c), _p(builder, v), k, _p(builder, x), m])

    return sig, codegen


@intrinsic
def call_vsvv(typingctx, fn, inst, vr, n, order, values):  # type: ignore[no-untyped-def]
    """``int fn(void *, const uint32 *, size_t, const int *, const double *)``:
    fmi2SetRealInputDerivatives."""
    sig = types.int32(*([types.int64] * 6))

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        f, c, v, k, o, x = args
        callee = _fn(builder, f, _I32, [_I8P, _I8P, _I64, _I8P, _I8P])
        return builder.call(
            callee, [_p(builder, c), _p(builder, v), k, _p(builder, o), _p(builder, x)]
        )

    return sig, codegen


@intrinsic
def call_vip(typingctx, fn, inst, kind, value):  # type: ignore[no-untyped-def]
    """``int fn(void *, int, void *)``: fmi2GetBooleanStatus."""
    sig = types.int32(types.int64, types.int64, types.int64, types.int64)

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        f, c, k, p = args
        callee = _fn(builder, f, _I32, [_I8P, _I32, _I8P])
        return builder.call(callee, [_p(builder, c), builder.trunc(k, _I32), _p(builder, p)])

    return sig, codegen


@intrinsic
def call_step2(typingctx, fn, inst, t, h, flag):  # type: ignore[no-untyped-def]
    """``int fmi2DoStep(void *, double, double, int)``."""
    sig = types.int32(types.int64, types.int64, types.float64, types.float64, types.int64)

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        f, c, t_, h_, b = args
        callee = _fn(builder, f, _I32, [_I8P, _F64, _F64, _I32])
        return builder.call(callee, [_p(builder, c), t_, h_, builder.trunc(b, _I32)])

    return sig, codegen


@intrinsic
def call_step3(typingctx, fn, inst, t, h, flag, p1, p2, p3, p4):  # type: ignore[no-untyped-def]
    """``int fmi3DoStep(void *, double, double, bool, bool *, bool *, bool *, double *)``
    (the bool passed as a 32-bit 0/1, which the C ABIs read as a bool)."""
    i64 = types.int64
    sig = types.int32(i64, i64, types.float64, types.float64, i64, i64, i64, i64, i64)

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        f, c, t_, h_, b, a1, a2, a3, a4 = args
        callee = _fn(builder, f, _I32, [_I8P, _F64, _F64, _I32, _I8P, _I8P, _I8P, _I8P])
        pointers = [_p(builder, a) for a in (a1, a2, a3, a4)]
        return builder.call(callee, [_p(builder, c), t_, h_, builder.trunc(b, _I32), *pointers])

    return sig, codegen


def _store(kind: ir.Type, numba_type: types.Type):  # type: ignore[no-untyped-def]
    @intrinsic
    def store(typingctx, address, value):  # type: ignore[no-untyped-def]
        sig = types.void(types.int64, numba_type)

        def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
            a, v = args
            builder.store(v, builder.inttoptr(a, kind.as_pointer()))
            return context.get_dummy_value()

        return sig, codegen

    return store


def _load(kind: ir.Type, numba_type: types.Type):  # type: ignore[no-untyped-def]
    @intrinsic
    def load(typingctx, address):  # type: ignore[no-untyped-def]
        sig = numba_type(types.int64)

        def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
            return builder.load(builder.inttoptr(args[0], kind.as_pointer()))

        return sig, codegen

    return load


store_f64 = _store(_F64, types.float64)
load_f64 = _load(_F64, types.float64)
store_i32 = _store(_I32, types.int32)
load_i32 = _load(_I32, types.int32)
store_u8 = _store(_U8, types.uint8)
load_u8 = _load(_U8, types.uint8)
store_i64 = _store(_I64, types.int64)
load_i64 = _load(_I64, types.int64)


@intrinsic
def address_of(typingctx, array):  # type: ignore[no-untyped-def]
    """The data address of a numpy array, as an int64 (no reference counted)."""
    if not isinstance(array, types.Array):
        return None
    sig = types.int64(array)

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        data = context.make_array(signature.args[0])(context, builder, args[0]).data
        return builder.ptrtoint(data, _I64)

    return sig, codegen


# ---------------------------------------------------------------------------- kernels


@njit(cache=True)
def _m(m, i):  # type: ignore[no-untyped-def]
    """``meta[i]``, ``m`` the address of ``meta``."""
    return load_i64(m + 8 * i)


@njit(cache=True)
def to_int32(v):  # type: ignore[no-untyped-def]
    """A signal value for an Integer input: rounded to the nearest integer (ties away
    from zero), clamped to the int32 range; nan gives 0."""
    if v != v:
        return np.int32(0)
    if v >= 2147483647.0:
        return np.int32(2147483647)
    if v <= -2147483648.0:
        return np.int32(-2147483648)
    r = math.floor(abs(v) + 0.5)
    return np.int32(r if v >= 0.0 else -r)


@njit(cache=True)
def mark(m, role, t):  # type: ignore[no-untyped-def]
    """The call of ``role`` at ``t`` begins (the call marker, see
    :mod:`cosim.core.callmark`: the counter, the call's code, its time)."""
    mk = _m(m, H_MARK)
    store_i64(mk, load_i64(mk) + 1)
    store_i64(mk + 8, _m(m, H_MCODE) + role)
    store_f64(mk + 16, t)


@njit(cache=True)
def unmark(m):  # type: ignore[no-untyped-def]
    """The call returned."""
    store_i64(_m(m, H_MARK) + 8, np.int64(0))


@njit(cache=True)
def _fail(m, st, kind, role, fmi_status, i, t):  # type: ignore[no-untyped-def]
    store_i64(st + 8 * S_KIND, kind)
    store_i64(st + 8 * S_ROLE, role)
    store_i64(st + 8 * S_FMI, fmi_status)
    store_i64(st + 8 * S_INSTANCE, i)
    store_f64(_m(m, H_RBUF) + 8 * R_FAIL_T, t)


@njit(cache=True)
def _ok(m, st, s, role, i, t):  # type: ignore[no-untyped-def]
    """Whether an FMI call's status lets the run go on (OK, or Warning: counted)."""
    if s == 0:
        return True
    if s == 1:
        store_i64(st + 8 * S_WARNINGS, load_i64(st + 8 * S_WARNINGS) + 1)
        return True
    _fail(m, st, FAIL_CALL, role, s, i, t)
    return False


@njit(cache=True)
def _call_array(m, role, inst, vr, n, values, t):  # type: ignore[no-untyped-def]
    fn = _m(m, _m(m, H_FN) + role)
    mark(m, role, t)
    if _m(m, H_FMI3) != 0:
        s = call_vsvs(fn, inst, vr, n, values, n)
    else:
        s = call_vsv(fn, inst, vr, n, values)
    unmark(m)
    return s


@njit(cache=True)
def _remember(m, slot, bits):  # type: ignore[no-untyped-def]
    """Whether input ``slot`` (instance-major) must be set to ``bits``; remembers them."""
    cache, valid = _m(m, H_CACHE) + 8 * slot, _m(m, H_VALID) + 8 * slot
    if load_i64(valid) != 0 and load_i64(cache) == bits:
        return False
    store_i64(cache, bits)
    store_i64(valid, 1)
    return True


@njit(cache=True)
def _set_segment(m, st, seg, i, inst, t):  # type: ignore[no-untyped-def]
    """Set the inputs of input segment ``seg`` of instance ``i``; False on a failure."""
    row = _m(m, H_INSEG) + SEG * seg
    n_real, n_int, n_bool, first = _m(m, row), _m(m, row + 1), _m(m, row + 2), _m(m, row + 3)
    vr = _m(m, H_VR) + 4 * first
    n = _m(m, H_NINST)
    addr = _m(m, H_ADDR) + first * n + i  # variable first + j: addr + j * n
    slots = _m(m, H_SLOT) + first
    if n_real > 0:
        values = _m(m, H_RBUF) + 8 * R_VALUES
        changed = False
        for j in range(n_real):
            bits = load_i64(_m(m, addr + j * n))
            changed |= _remember(m, _m(m, slots + j) * n + i, bits)
            store_i64(values + 8 * j, bits)
        if changed:
            s = _call_array(m, F_SET_REAL, inst, vr, n_real, values, t)
            if not _ok(m, st, s, F_SET_REAL, i, t):
                return False
    if n_int > 0:
        values = _m(m, H_IBUF)
        changed = False
        for j in range(n_int):
            v = to_int32(load_f64(_m(m, addr + (n_real + j) * n)))
            changed |= _remember(m, _m(m, slots + n_real + j) * n + i, np.int64(v))
            store_i32(values + 4 * j, v)
        if changed:
            s = _call_array(m, F_SET_INT, inst, vr + 4 * n_real, n_int, values, t)
            if not _ok(m, st, s, F_SET_INT, i, t):
                return False
    if n_bool > 0:
        fmi3 = _m(m, H_FMI3) != 0
        values = _m(m, H_BBUF) + B_VALUES if fmi3 else _m(m, H_IBUF)
        changed = False
        for j in range(n_bool):
            on = load_f64(_m(m, addr + (n_real + n_int + j) * n)) != 0.0
            changed |= _remember(m, _m(m, slots + n_real + n_int + j) * n + i, np.int64(on))
            if fmi3:
                store_u8(values + j, np.uint8(1 if on else 0))
            else:
                store_i32(values + 4 * j, np.int32(1 if on else 0))
        if changed:
            s = _call_array(m, F_SET_BOOL, inst, vr + 4 * (n_real + n_int), n_bool, values, t)
            if not _ok(m, st, s, F_SET_BOOL, i, t):
                return False
    return True


@njit(cache=True)
def _get_segment(m, st, seg, i, inst, t):  # type: ignore[no-untyped-def]
    """Get the outputs of output segment ``seg`` of instance ``i``; False on a failure."""
    row = _m(m, H_OUTSEG) + SEG * seg
    n_real, n_int, n_bool, first = _m(m, row), _m(m, row + 1), _m(m, row + 2), _m(m, row + 3)
    vr = _m(m, H_VR) + 4 * first
    n = _m(m, H_NINST)
    addr = _m(m, H_ADDR) + first * n + i
    if n_real > 0:
        values = _m(m, H_RBUF) + 8 * R_VALUES
        s = _call_array(m, F_GET_REAL, inst, vr, n_real, values, t)
        if not _ok(m, st, s, F_GET_REAL, i, t):
            return False
        for j in range(n_real):
            store_f64(_m(m, addr + j * n), load_f64(values + 8 * j))
    if n_int > 0:
        values = _m(m, H_IBUF)
        s = _call_array(m, F_GET_INT, inst, vr + 4 * n_real, n_int, values, t)
        if not _ok(m, st, s, F_GET_INT, i, t):
            return False
        for j in range(n_int):
            store_f64(_m(m, addr + (n_real + j) * n), float(load_i32(values + 4 * j)))
    if n_bool > 0:
        fmi3 = _m(m, H_FMI3) != 0
        values = _m(m, H_BBUF) + B_VALUES if fmi3 else _m(m, H_IBUF)
        s = _call_array(m, F_GET_BOOL, inst, vr + 4 * (n_real + n_int), n_bool, values, t)
        if not _ok(m, st, s, F_GET_BOOL, i, t):
            return False
        for j in range(n_bool):
            on = load_u8(values + j) != 0 if fmi3 else load_i32(values + 4 * j) != 0
            store_f64(_m(m, addr + (n_real + n_int + j) * n), 1.0 if on else 0.0)
    return True


@njit(cache=True)
def _set_derivatives(m, st, seg, i, inst, t):  # type: ignore[no-untyped-def]
    """fmi2SetRealInputDerivatives (order 1) of the Real inputs of segment ``seg``."""
    row = _m(m, H_INSEG) + SEG * seg
    n_real, first = _m(m, row), _m(m, row + 3)
    if n_real == 0:
        return True
    n = _m(m, H_NINST)
    addr = _m(m, H_DADDR) + first * n + i
    values = _m(m, H_RBUF) + 8 * R_VALUES
    for j in range(n_real):
        store_f64(values + 8 * j, load_f64(_m(m, addr + j * n)))
    fn = _m(m, _m(m, H_FN) + F_SET_RDER)
    mark(m, F_SET_RDER, t)
    s = call_vsvv(fn, inst, _m(m, H_VR) + 4 * first, n_real, _m(m, H_ORDER), values)
    unmark(m)
    return _ok(m, st, s, F_SET_RDER, i, t)


@njit(cache=True)
def _group_outputs(t, m, st, g):  # type: ignore[no-untyped-def]
    for i in range(_m(m, H_NINST)):
        inst = _m(m, _m(m, H_INST) + i)
        if inst == 0:
            _fail(m, st, FAIL_FREED, F_GET_REAL, 0, i, t)
            return
        if not _set_segment(m, st, g, i, inst, t):
            return
        if not _get_segment(m, st, g, i, inst, t):
            return


@njit(cache=True)
def fmu_group_outputs(t, P, x, u, y, dy, g):  # type: ignore[no-untyped-def]
    """Output group ``g``: per instance, set the inputs it depends on, get its outputs.

    The kernels are one basic block around a call with plain integers: numba's reference
    counts of the array arguments then cancel within the block (its refcount pruning),
    where the loops and branches of the work would keep them (~10 ns an array a call).
    """
    _group_outputs(t, address_of(P.meta), address_of(P.status), g)


@njit(cache=True)
def fmu_outputs(t, P, x, u, y, dy):  # type: ignore[no-untyped-def]
    """Every output group in turn (the block's outputs when called on its own)."""
    for g in range(P.meta[H_NGROUPS]):
        fmu_group_outputs(t, P, x, u, y, dy, np.int64(g))
        if P.status[S_KIND] != 0:
            return


@njit(cache=True)
def fmu_advance(t, h, P, x, u, du):  # type: ignore[no-untyped-def]
    """doStep over [t, t + h] of every instance, its inputs (and their derivatives) set."""
    _advance(t, h, address_of(P.meta), address_of(P.status))


#: fmi2StatusKind fmi2Terminated
_FMI2_TERMINATED = np.int64(3)


@njit(cache=True)
def _terminated2(m, inst, t):  # type: ignore[no-untyped-def]
    """Whether an FMI 2.0 FMU whose doStep returned Discard asks to terminate
    (fmi2GetBooleanStatus(fmi2Terminated); False when it cannot say)."""
    fn = _m(m, _m(m, H_FN) + F_BOOL_STATUS)
    if fn == 0:
        return False
    flag = _m(m, H_IBUF)
    store_i32(flag, np.int32(0))
    mark(m, F_BOOL_STATUS, t)
    s = call_vip(fn, inst, _FMI2_TERMINATED, flag)
    unmark(m)
    return s <= 1 and load_i32(flag) != 0


@njit(cache=True)
def _advance(t, h, m, st):  # type: ignore[no-untyped-def]
    every = _m(m, H_NGROUPS)  # the input segment of all inputs
    fmi3 = _m(m, H_FMI3) != 0
    fn = _m(m, _m(m, H_FN) + F_DO_STEP)
    noset = _m(m, H_NOSET)
    for i in range(_m(m, H_NINST)):
        inst = _m(m, _m(m, H_INST) + i)
        if inst == 0:
            _fail(m, st, FAIL_FREED, F_DO_STEP, 0, i, t)
            return
        if not _set_segment(m, st, every, i, inst, t):
            return
        if _m(m, H_EXTRAP) != 0 and not _set_derivatives(m, st, every, i, inst, t):
            return
        if fmi3:
            flags = _m(m, H_BBUF) + B_FLAGS
            last = _m(m, H_RBUF) + 8 * R_LAST
            store_u8(flags + 1, np.uint8(0))
            mark(m, F_DO_STEP, t)
            s = call_step3(fn, inst, t, h, noset, flags, flags + 1, flags + 2, last)
            unmark(m)
            if s <= 2 and load_u8(flags + 1) != 0:  # terminateSimulation
                _fail(m, st, FAIL_TERMINATE, F_DO_STEP, s, i, t)
                return
            if not _ok(m, st, s, F_DO_STEP, i, t):
                return
        else:
            mark(m, F_DO_STEP, t)
            s = call_step2(fn, inst, t, h, noset)
            unmark(m)
            if s == 2 and _terminated2(m, inst, t):  # Discard: the FMU may ask to stop
                _fail(m, st, FAIL_TERMINATE, F_DO_STEP, s, i, t)
                return
            if not _ok(m, st, s, F_DO_STEP, i, t):
                return
