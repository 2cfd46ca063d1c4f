"""Model Exchange for the FMU block: numba kernels that integrate an FMU over a step.

A Model Exchange FMU gives its state derivatives and event indicators; the importer
integrates. :func:`fmu_me_advance` is the FMU block's advance kernel for
``interface = "me"``: it calls the FMU's C functions through their addresses, like the
Co-Simulation kernels of :mod:`cosim.blocks._fmu_kernels` (whose layout of ``meta``,
scratch buffers and failure channel it shares), so the compiled engine runs it in its
machine-code loop and the interpreted engine calls the same kernel: the two make the same
FMI calls with the same values, bit for bit.

Over a block step ``[t, t + h]``, per instance, with the inputs of ``t`` held:

1. read the continuous states ``x`` (``getContinuousStates``) and event indicators ``z``;
2. take ``substeps`` fixed steps of RK4 (or forward Euler) on the grid
   ``t + j h / substeps``, each shortened to end at the FMU's next **time event** when one
   falls inside it (an event within 1e-12 relative of a grid point is taken at its own
   time, which the FMU asked for: so a counter stepping at t = 1 has stepped at the
   tick t = 1);
3. after each step: ``setTime``, ``setContinuousStates`` at its end and the event
   indicators. A **state event** (an indicator crossed zero: from > 0 to <= 0 or from
   < 0 to >= 0) is located by bisection to ``event_tolerance`` seconds, each trial point
   one solver step from the step's start; the step then ends at the first trial point
   past the crossing (the right end of the final bracket). ``completedIntegratorStep``
   when the FMU needs it (a **step event** when it says so);
4. at an event: ``enterEventMode``, the **event iteration** (``newDiscreteStates`` /
   ``updateDiscreteStates`` until no more are needed; at most :data:`MAX_ITERATIONS`),
   ``enterContinuousTimeMode``, the states read again when the FMU changed them, the
   next time event remembered.

An FMU that asks to terminate (in an event update or ``completedIntegratorStep``) sets
the failure kind FAIL_TERMINATE: the run ends normally at that tick. The integrator's
scratch (per instance: the next time event, the event info, x and the solver's stages,
z) is a float64 array whose address is ``meta[H_ME_BUF]``; its layout is ``O_*`` below.
"""

from __future__ import annotations

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

from cosim.blocks._fmu_kernels import (
    F_COMPLETED,
    F_ENTER_CT,
    F_ENTER_EVENT,
    F_GET_DX,
    F_GET_X,
    F_GET_Z,
    F_SET_TIME,
    F_SET_X,
    F_UPDATE,
    FAIL_EVENTS,
    FAIL_FREED,
    FAIL_TERMINATE,
    H_FMI3,
    H_FN,
    H_INST,
    H_ME_BUF,
    H_ME_CIS,
    H_ME_NX,
    H_ME_NZ,
    H_ME_SOLVER,
    H_ME_STRIDE,
    H_ME_SUBSTEPS,
    H_NGROUPS,
    H_NINST,
    _fail,
    _m,
    _ok,
    _set_segment,
    address_of,
    load_f64,
    load_i32,
    load_u8,
    mark,
    store_f64,
    unmark,
)

#: solvers (``meta[H_ME_SOLVER]``)
RK4, EULER = np.int64(0), np.int64(1)  # int64s, not literals (see _fmu_kernels)
SOLVERS = {"rk4": RK4, "euler": EULER}
#: event updates allowed per event before the iteration is a failure
MAX_ITERATIONS = np.int64(100)
#: events allowed per instance and block step
MAX_EVENTS = np.int64(10000)
#: per-instance scratch (float64 offsets): next time event defined and its time, the
#: event tolerance [s], the event info (8 values: 64 bytes of the FMI structures), then
#: x, the step's end, a trial point, a stage state, k1..k4 (nx each), z at the step's
#: start, at its end and at a trial point (nz each)
O_NEXT_DEFINED, O_NEXT, O_TOL, O_INFO = (np.int64(i) for i in range(4))
O_STATES = np.int64(12)


def stride(nx: int, nz: int) -> int:
    """float64 values of one instance's scratch."""
    return O_STATES + 8 * nx + 3 * nz


_I8P = ir.IntType(8).as_pointer()
_I32 = ir.IntType(32)
_F64 = ir.DoubleType()


def _fn(builder: ir.IRBuilder, address: ir.Value, args: list[ir.Type]) -> ir.Value:
    return builder.inttoptr(address, ir.FunctionType(_I32, args).as_pointer())


def _p(builder: ir.IRBuilder, value: ir.Value) -> ir.Value:
    return builder.inttoptr(value, _I8P)


@intrinsic
def call_v(typingctx, fn, inst):  # type: ignore[no-untyped-def]
    """``int fn(void *)``: enterEventMode, enterContinuousTimeMode."""
    sig = types.int32(types.int64, types.int64)

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        f, c = args
        return builder.call(_fn(builder, f, [_I8P]), [_p(builder, c)])

    return sig, codegen


@intrinsic
def call_vd(typingctx, fn, inst, t):  # type: ignore[no-untyped-def]
    """``int fn(void *, double)``: setTime."""
    sig = types.int32(types.int64, types.int64, types.float64)

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        f, c, t_ = args
        return builder.call(_fn(builder, f, [_I8P, _F64]), [_p(builder, c), t_])

    return sig, codegen


@intrinsic
def call_vpn(typingctx, fn, inst, values, n):  # type: ignore[no-untyped-def]
    """``int fn(void *, double *, size_t)``: set/getContinuousStates, getDerivatives,
    getEventIndicators (FMI 2.0 and 3.0 alike)."""
    sig = types.int32(types.int64, types.int64, types.int64, types.int64)

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        f, c, x, k = args
        callee = _fn(builder, f, [_I8P, _I8P, ir.IntType(64)])
        return builder.call(callee, [_p(builder, c), _p(builder, x), k])

    return sig, codegen


@intrinsic
def call_vp(typingctx, fn, inst, info):  # type: ignore[no-untyped-def]
    """``int fn(void *, void *)``: fmi2NewDiscreteStates."""
    sig = types.int32(types.int64, types.int64, types.int64)

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        f, c, p = args
        return builder.call(_fn(builder, f, [_I8P, _I8P]), [_p(builder, c), _p(builder, p)])

    return sig, codegen


@intrinsic
def call_vipp(typingctx, fn, inst, flag, p1, p2):  # type: ignore[no-untyped-def]
    """``int fn(void *, int, void *, void *)``: completedIntegratorStep (FMI 3.0's bool
    passed as a 32-bit 0/1, which the C ABIs read as a bool)."""
    sig = types.int32(*([types.int64] * 5))

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        f, c, b, a1, a2 = args
        callee = _fn(builder, f, [_I8P, _I32, _I8P, _I8P])
        return builder.call(
            callee, [_p(builder, c), builder.trunc(b, _I32), _p(builder, a1), _p(builder, a2)]
        )

    return sig, codegen


@intrinsic
def call_v6p(typingctx, fn, inst, p1, p2, p3, p4, p5, p6):  # type: ignore[no-untyped-def]
    """``int fn(void *, bool *, bool *, bool *, bool *, bool *, double *)``:
    fmi3UpdateDiscreteStates."""
    sig = types.int32(*([types.int64] * 8))

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        f, c, *ps = args
        callee = _fn(builder, f, [_I8P] * 7)
        return builder.call(callee, [_p(builder, c), *(_p(builder, p) for p in ps)])

    return sig, codegen


# ---------------------------------------------------------------------------- helpers


@njit(cache=True)
def _f(m, role):  # type: ignore[no-untyped-def]
    return _m(m, _m(m, H_FN) + role)


@njit(cache=True)
def _at(b, offset):  # type: ignore[no-untyped-def]
    """The address of float64 ``offset`` of the instance scratch at ``b``."""
    return b + 8 * offset


@njit(cache=True)
def _states_to(m, st, i, inst, t, x, nx):  # type: ignore[no-untyped-def]
    """setTime(t) and setContinuousStates(x)."""
    mark(m, F_SET_TIME, t)
    s = call_vd(_f(m, F_SET_TIME), inst, t)
    unmark(m)
    if not _ok(m, st, s, F_SET_TIME, i, t):
        return False
    if nx > 0:
        mark(m, F_SET_X, t)
        s = call_vpn(_f(m, F_SET_X), inst, x, nx)
        unmark(m)
        if not _ok(m, st, s, F_SET_X, i, t):
            return False
    return True


@njit(cache=True)
def _derivatives(m, st, i, inst, t, x, dx, nx):  # type: ignore[no-untyped-def]
    """The derivatives at (t, x) into ``dx``."""
    if not _states_to(m, st, i, inst, t, x, nx):
        return False
    mark(m, F_GET_DX, t)
    s = call_vpn(_f(m, F_GET_DX), inst, dx, nx)
    unmark(m)
    return _ok(m, st, s, F_GET_DX, i, t)


@njit(cache=True)
def _solver_step(m, st, i, inst, b, nx, t, dt, src, dst):  # type: ignore[no-untyped-def]
    """One solver step of size ``dt`` from the state at ``src`` (time t) into ``dst``."""
    if nx == 0:
        return True
    xt = _at(b, O_STATES + 3 * nx)
    k1 = _at(b, O_STATES + 4 * nx)
    k2, k3, k4 = k1 + 8 * nx, k1 + 16 * nx, k1 + 24 * nx
    if not _derivatives(m, st, i, inst, t, src, k1, nx):
        return False
    if _m(m, H_ME_SOLVER) == EULER:
        for j in range(nx):
            store_f64(dst + 8 * j, load_f64(src + 8 * j) + dt * load_f64(k1 + 8 * j))
        return True
    half = 0.5 * dt
    for j in range(nx):
        store_f64(xt + 8 * j, load_f64(src + 8 * j) + half * load_f64(k1 + 8 * j))
    if not _derivatives(m, st, i, inst, t + half, xt, k2, nx):
        return False
    for j in range(nx):
        store_f64(xt + 8 * j, load_f64(src + 8 * j) + half * load_f64(k2 + 8 * j))
    if not _derivatives(m, st, i, inst, t + half, xt, k3, nx):
        return False
    for j in range(nx):
        store_f64(xt + 8 * j, load_f64(src + 8 * j) + dt * load_f64(k3 + 8 * j))
    if not _derivatives(m, st, i, inst, t + dt, xt, k4, nx):
        return False
    sixth = dt / 6.0
    for j in range(nx):
        a, b1 = load_f64(k1 + 8 * j), load_f64(k2 + 8 * j)
        c, d = load_f64(k3 + 8 * j), load_f64(k4 + 8 * j)
        store_f64(dst + 8 * j, load_f64(src + 8 * j) + sixth * (a + 2.0 * b1 + 2.0 * c + d))
    return True


@njit(cache=True)
def _indicators(m, st, i, inst, t, z, nz):  # type: ignore[no-untyped-def]
    if nz == 0:
        return True
    mark(m, F_GET_Z, t)
    s = call_vpn(_f(m, F_GET_Z), inst, z, nz)
    unmark(m)
    return _ok(m, st, s, F_GET_Z, i, t)


@njit(cache=True)
def _crossed(z0, z1, nz):  # type: ignore[no-untyped-def]
    """Whether an event indicator crossed zero between ``z0`` and ``z1``."""
    for j in range(nz):
        a, b = load_f64(z0 + 8 * j), load_f64(z1 + 8 * j)
        if (a > 0.0 and b <= 0.0) or (a < 0.0 and b >= 0.0):
            return True
    return False


@njit(cache=True)
def _copy(src, dst, n):  # type: ignore[no-untyped-def]
    for j in range(n):
        store_f64(dst + 8 * j, load_f64(src + 8 * j))


@njit(cache=True)
def _event_iteration(m, st, i, inst, b, t, enter):  # type: ignore[no-untyped-def]
    """Event mode at ``t`` (entered when ``enter``): update the discrete states until
    none is needed, back to continuous-time mode; x and z read anew. False on a failure
    (a termination request included)."""
    fmi3 = _m(m, H_FMI3) != 0
    nx, nz = _m(m, H_ME_NX), _m(m, H_ME_NZ)
    if enter:
        mark(m, F_ENTER_EVENT, t)
        s = call_v(_f(m, F_ENTER_EVENT), inst)
        unmark(m)
        if not _ok(m, st, s, F_ENTER_EVENT, i, t):
            return False
    info = _at(b, O_INFO)
    changed = False
    done = False
    for _ in range(MAX_ITERATIONS):
        for j in range(8):
            store_f64(info + 8 * j, 0.0)
        if fmi3:
            fn = _f(m, F_UPDATE)
            mark(m, F_UPDATE, t)
            s = call_v6p(fn, inst, info, info + 1, info + 2, info + 3, info + 4, info + 8)
            unmark(m)
            more, stop = load_u8(info) != 0, load_u8(info + 1) != 0
            changed |= load_u8(info + 3) != 0
            defined, next_time = load_u8(info + 4) != 0, load_f64(info + 8)
        else:  # fmi2EventInfo: five fmi2Booleans (int32), then the time at offset 24
            mark(m, F_UPDATE, t)
            s = call_vp(_f(m, F_UPDATE), inst, info)
            unmark(m)
            more, stop = load_i32(info) != 0, load_i32(info + 4) != 0
            changed |= load_i32(info + 12) != 0
            defined, next_time = load_i32(info + 16) != 0, load_f64(info + 24)
        if stop and s <= 2:
            _fail(m, st, FAIL_TERMINATE, F_UPDATE, s, i, t)
            return False
        if not _ok(m, st, s, F_UPDATE, i, t):
            return False
        store_f64(_at(b, O_NEXT_DEFINED), 1.0 if defined else 0.0)
        store_f64(_at(b, O_NEXT), next_time)
        if not more:
            done = True
            break
    if not done:
        _fail(m, st, FAIL_EVENTS, F_UPDATE, 0, i, t)
        return False
    mark(m, F_ENTER_CT, t)
    s = call_v(_f(m, F_ENTER_CT), inst)
    unmark(m)
    if not _ok(m, st, s, F_ENTER_CT, i, t):
        return False
    if changed and nx > 0:
        mark(m, F_GET_X, t)
        s = call_vpn(_f(m, F_GET_X), inst, _at(b, O_STATES), nx)
        unmark(m)
        if not _ok(m, st, s, F_GET_X, i, t):
            return False
    return _indicators(m, st, i, inst, t, _at(b, O_STATES + 8 * nx), nz)


# ---------------------------------------------------------------------------- kernels


@njit(cache=True)
def _start(t, m, st):  # type: ignore[no-untyped-def]
    for i in range(_m(m, H_NINST)):
        inst = _m(m, _m(m, H_INST) + i)
        if inst == 0:
            _fail(m, st, FAIL_FREED, F_UPDATE, 0, i, t)
            return
        b = _m(m, H_ME_BUF) + 8 * _m(m, H_ME_STRIDE) * i
        if not _event_iteration(m, st, i, inst, b, t, False):
            return


@njit(cache=True)
def fmu_me_start(t, meta, status):  # type: ignore[no-untyped-def]
    """After exitInitializationMode (the FMU is in event mode): the initial event
    iteration of every instance, then continuous-time mode."""
    _start(t, address_of(meta), address_of(status))


@njit(cache=True)
def _advance(t, h, m, st):  # type: ignore[no-untyped-def]
    every = _m(m, H_NGROUPS)  # the input segment of all inputs
    nx, nz = _m(m, H_ME_NX), _m(m, H_ME_NZ)
    n = _m(m, H_ME_SUBSTEPS)
    cis = _m(m, H_ME_CIS) != 0
    t_end = t + h
    for i in range(_m(m, H_NINST)):
        inst = _m(m, _m(m, H_INST) + i)
        if inst == 0:
            _fail(m, st, FAIL_FREED, F_SET_TIME, 0, i, t)
            return
        b = _m(m, H_ME_BUF) + 8 * _m(m, H_ME_STRIDE) * i
        x = _at(b, O_STATES)
        xn, xm = x + 8 * nx, x + 16 * nx
        z0 = _at(b, O_STATES + 8 * nx)
        z1, zt = z0 + 8 * nz, z0 + 16 * nz
        tol = load_f64(_at(b, O_TOL))
        if not _set_segment(m, st, every, i, inst, t):
            return
        if nx > 0:
            mark(m, F_GET_X, t)
            s = call_vpn(_f(m, F_GET_X), inst, x, nx)
            unmark(m)
            if not _ok(m, st, s, F_GET_X, i, t):
                return
        if not _indicators(m, st, i, inst, t, z0, nz):
            return
        tc = t
        j = 0
        events = 0
        while j < n:
            tg = t_end if j + 1 == n else t + h * (j + 1) / n
            te = tg
            time_event = False
            if load_f64(_at(b, O_NEXT_DEFINED)) != 0.0:
                due = load_f64(_at(b, O_NEXT))
                if due <= tg + 1e-12 * (abs(tg) + h):
                    te = max(due, tc)
                    time_event = True
            state_event = False
            if te > tc:
                if not _solver_step(m, st, i, inst, b, nx, tc, te - tc, x, xn):
                    return
                if not _states_to(m, st, i, inst, te, xn, nx):
                    return
                if not _indicators(m, st, i, inst, te, z1, nz):
                    return
                if nz > 0 and _crossed(z0, z1, nz):
                    state_event = True
                    lo, hi = tc, te
                    while hi - lo > tol:
                        mid = lo + 0.5 * (hi - lo)
                        if mid <= lo or mid >= hi:
                            break
                        if not _solver_step(m, st, i, inst, b, nx, tc, mid - tc, x, xm):
                            return
                        if not _states_to(m, st, i, inst, mid, xm, nx):
                            return
                        if not _indicators(m, st, i, inst, mid, zt, nz):
                            return
                        if _crossed(z0, zt, nz):
                            hi = mid
                            _copy(xm, xn, nx)
                            _copy(zt, z1, nz)
                        else:
                            lo = mid
                    if hi < te:  # the step ends at the crossing, before the time event
                        time_event = False
                        te = hi
                    if not _states_to(m, st, i, inst, te, xn, nx):
                        return
                step_event = False
                if cis:
                    flags = _at(b, O_INFO)
                    store_f64(flags, 0.0)
                    mark(m, F_COMPLETED, te)
                    s = call_vipp(_f(m, F_COMPLETED), inst, 1, flags, flags + 4)
                    unmark(m)
                    fmi3 = _m(m, H_FMI3) != 0
                    if fmi3:
                        step_event, stop = load_u8(flags) != 0, load_u8(flags + 4) != 0
                    else:
                        step_event, stop = load_i32(flags) != 0, load_i32(flags + 4) != 0
                    if stop and s <= 2:
                        _fail(m, st, FAIL_TERMINATE, F_COMPLETED, s, i, te)
                        return
                    if not _ok(m, st, s, F_COMPLETED, i, te):
                        return
                _copy(xn, x, nx)
                _copy(z1, z0, nz)
                tc = te
            else:
                step_event = False
            if time_event or state_event or step_event:
                events += 1
                if events > MAX_EVENTS:  # the FMU keeps asking for events at one time
                    _fail(m, st, FAIL_EVENTS, F_ENTER_EVENT, 0, i, tc)
                    return
                if not _event_iteration(m, st, i, inst, b, tc, True):
                    return
            if not state_event or te >= tg:
                if time_event and te < tg - 1e-12 * (abs(tg) + h):
                    continue  # a time event inside the step: go on to the grid point
                j += 1
        # the FMU's time: the block step's end (a time event may have left it an ulp off)
        if tc != t_end and not _states_to(m, st, i, inst, t_end, x, nx):
            return


@njit(cache=True)
def fmu_me_advance(t, h, P, x, u, du):  # type: ignore[no-untyped-def]
    """Integrate every instance over [t, t + h] with its inputs of t (module docstring)."""
    _advance(t, h, address_of(P.meta), address_of(P.status))
