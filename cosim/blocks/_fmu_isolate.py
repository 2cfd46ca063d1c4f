"""An FMU in a process of its own (``isolate = true``): its crash or hang fails its block.

A native FMU can take the process that calls it down with it: a NULL dereference, an
``abort()``, an ``exit(0)`` inside ``doStep``, a call that never returns. An isolated FMU
block runs the FMU in a child process, so that any of these is a clean failure of that
block: a typed error naming the block, the FMU call and the tick, the run stopped as a
failing run stops (its results up to the failing tick kept, every other block
terminated), and the calling process alive — under ``cosim run --no-supervise`` and from
``simulate`` too, where no supervisor could save it.

**The same FMU calls.** The child builds the very :class:`~cosim.blocks.fmu.FMU` block the
parameters describe, its ports bound to views of a buffer shared with the parent, and runs
its kernels: the same FMI calls with the same values in the same order as the block in
process, so the results are equal bit for bit (both engines: to the master an isolated
FMU is a Python block; the compiled loop yields to it). The parent's block,
:class:`IsolatedFMU`, declares the FMU block's ports, output groups and parameters (it
reads the model description, never the binary) and per call:

* copies its inputs (and their slopes) and the time into the shared buffer, the buffer
  laid out once: ``[t, h | inputs | input slopes | outputs]`` (float64);
* writes one byte naming the call to the child's request pipe: output group ``g`` (0 …
  N_GROUPS − 1) or the step; the child runs the kernel and answers with one byte (0 done,
  1 failed, the FMU's message then on the control socket);
* after an output group, copies the group's outputs back.

A pair of pipes is the cheapest handshake with a bounded wait (a semaphore needs a timed
wait and a separate look at the child; a pipe's end closes when the child dies, so the
wait ends at once): about 10-20 µs a call (``benchmarks/fmu.py`` prints the cost per
step beside the block in process). The lifecycle (instantiate, parameters, initialize,
reset, terminate, free) and Get/SetFMUstate for checkpoints go through a control socket
(pickled messages) in the same handshake.

**Failures.** The child dies (a signal, or an exit): the parent's read ends, the child is
reaped and the call fails with ``(FMU, isolated) crashed with SIGSEGV in fmi2DoStep``
(or ``exited (code 0)``); a call that does not answer within the block's ``timeout``
(``cosim run --unit-timeout S`` gives it to isolated blocks without one) kills the child
and fails with ``did not return from fmi2DoStep within 1 s: stopped``. Ctrl-C while the
parent waits interrupts the run as usual (the child ignores SIGINT and is killed: its
state is no longer known). The error is :class:`IsolatedFMULost`, a
:class:`~cosim.core.block.BlockFailure`: the master puts its words after the block's
name (``block 'f' (FMU, isolated) crashed with SIGSEGV in fmi2DoStep at tick 50 (t =
0.5 s); 51 samples kept``). An FMU call that fails without a crash is an
:class:`IsolatedFMUError` with the FMU's own message. After a crash the block's next run
starts a new
child. The FMU's request to end the simulation (fmi2Discard with fmi2Terminated, FMI 3.0
``terminateSimulation``) ends the run normally there, as in process: the block raises
:class:`~cosim.core.block.StopRequest`, the Python blocks' twin of a kernel's stop.

**The child.** Forked when the calling process runs no other thread (it inherits the
loaded modules and compiled kernels), else a fresh interpreter (``python -c``, the
parent's ``sys.path``): forking a process with threads can deadlock the child. Either way
the child asks the kernel to kill it when its parent dies (``PR_SET_PDEATHSIG``, as the
sweep pool's workers do), ignores SIGINT (the parent decides), and exits when its request
pipe closes. An FMU's ``exit(status)`` ends the child at once with that status
(:func:`_exit_means_exit`): the exit handlers a fork inherits are the parent's. The
shared buffer is an unlinked file in ``/dev/shm`` mapped by both.
"""

from __future__ import annotations

import contextlib
import mmap
import os
import select
import signal
import socket
import subprocess
import sys
import tempfile
import time
import weakref
from collections.abc import Sequence
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

import numpy as np

from cosim.core.block import Block, BlockFailure, OutputGroup, StopRequest
from cosim.core.callmark import die_with_parent, signal_name
from cosim.core.forking import alone
from cosim.errors import ConfigError, InputError, SimulationError

#: requests: output group g is byte g; these are the others
OP_ADVANCE, OP_CONTROL = 254, 255
#: answers
DONE, FAILED = 0, 1
#: the prefix of a failure message that is the FMU's request to end the run normally
STOP = "stop: "
#: float64 slots before the ports in the shared buffer: t, h
HEADER = 2
#: seconds the set-up of the child (its imports, the kernels' loading) may take
SETUP_TIMEOUT = 600.0
#: seconds a child asked to exit gets before SIGKILL
GRACE = 2.0
#: seconds a child whose answer pipe closed gets to end (its exit status says how)
EXIT_WAIT = 30.0
#: seconds a supervised run's no-progress bound exceeds its isolated FMUs' (theirs fire
#: first, naming the call; ``cosim run --unit-timeout``)
ISOLATED_MARGIN = 2.0
#: the unpacked-FMU folder prefix of cosim.blocks.fmu (``<tmp>/cosim-fmu-pid<pid>-*``)
_FOLDER_PREFIX = "cosim-fmu-pid"


#: how a lost isolated FMU is named after its block's name
WHO = "(FMU, isolated)"


class IsolatedFMUError(RuntimeError):
    """An isolated FMU's process crashed, exited, did not answer in time, or a call
    failed (the message names the FMU call; the master adds the block and the tick)."""


class IsolatedFMULost(IsolatedFMUError, BlockFailure):  # noqa: N818 - see BlockFailure
    """The isolated FMU's process crashed, exited or hung in an FMU call: the message
    reads after the block's name (``block 'f' (FMU, isolated) crashed with SIGSEGV in
    fmi2DoStep at tick 50 (t = 0.5 s)``), the words a supervised run uses for an FMU in
    process."""


# ---------------------------------------------------------------------------- the child


class _Server:
    """The child's side: the FMU block bound to the shared buffer, serving requests."""

    def __init__(self, setup: dict[str, Any], shared: np.ndarray):
        self.shared = shared
        self.block = setup["cls"](setup["name"], **setup["kwargs"])
        if setup["released"]:
            self.block.release_inputs(setup["released"])
        block = self.block
        at = HEADER
        for port in block.in_ports.values():
            port.value = shared[at : at + port.width]
            at += port.width
        for port in block.in_ports.values():
            port.slope = shared[at : at + port.width]
            at += port.width
        for port in block.out_ports.values():
            port.value = shared[at : at + port.width]
            at += port.width
        self.pack: Any = None

    def bind(self, h: float, extrapolating: bool) -> None:
        """This run's kernel arguments, packed as the interpreted engine packs them (one
        pointer to unbox per call: :mod:`cosim.core.argpack`), and the compiled entry
        points of the kernels' wrappers."""
        from cosim.core.block import entry_point
        from cosim.core.compiled import kernel_pack, kernel_wrapper

        block = self.block
        block.extrapolating = extrapolating
        block.bind_kernel(h)
        group, advance = block.group_kernel(), block.kernels()[2]
        pack = kernel_pack(group, "grp", block.kernel_arguments())
        self.pack = pack
        self.status = block.kernel_arguments()[0].status
        self.group_call = entry_point(kernel_wrapper(group, "grp"), (0.0, pack, np.int64(0)))
        self.advance_call = entry_point(kernel_wrapper(advance, "adv"), (0.0, 0.0, pack))

    def call(self, op: int) -> str | None:
        """Run output group ``op`` or the step; the failure's message, or None."""
        shared = self.shared
        if op == OP_ADVANCE:
            self.advance_call(shared.item(0), shared.item(1), self.pack)
        else:
            self.group_call(shared.item(0), self.pack, np.int64(op))
        if self.status[0] == 0:
            return None
        block = self.block
        stop = block.stop_request()
        if stop is not None:  # the FMU asked to end the simulation: a normal end
            return STOP + stop
        block._note_kernel_failure()
        return str(block.failure_message())

    def control(self, method: str, args: tuple[Any, ...]) -> Any:
        if method == "bind":
            return self.bind(*args)
        if method in ("open", "initialize", "reset", "terminate", "close", "get_state",
                      "set_state", "context_state", "set_context_state"):  # fmt: skip
            return getattr(self.block, method)(*args)
        raise ValueError(f"unknown request {method!r}")  # pragma: no cover - a bug


def _serve(request: int, answer: int, control: Connection, shared: np.ndarray) -> None:
    """The child's loop: the set-up message, then one request after another until the
    request pipe closes (the parent closed the block, or died)."""
    server: _Server | None = None
    while True:
        op = os.read(request, 1)
        if not op:
            return
        code = op[0]
        if code != OP_CONTROL:
            assert server is not None
            try:
                message = server.call(code)
            except Exception as exc:  # a kernel's own error (a bug): said as such
                message = f"{type(exc).__name__}: {exc}"
            if message is None:
                os.write(answer, b"\x00")
            else:
                control.send(("error", "IsolatedFMUError", message))
                os.write(answer, b"\x01")
            continue
        method, args = control.recv()
        try:
            if method == "setup":
                server = _Server(args, shared)
                reply: Any = ("ok", None)
            elif method == "quit":
                server = None
                control.send(("ok", None))
                os.write(answer, b"\x00")
                return
            else:
                assert server is not None
                reply = ("ok", server.control(method, args))
        except Exception as exc:
            reply = ("error", type(exc).__name__, _message(exc))
        try:
            control.send(reply)
        except Exception as exc:  # a result that does not pickle
            control.send(("error", "IsolatedFMUError", f"{type(exc).__name__}: {exc}"))
        os.write(answer, b"\x00" if reply[0] == "ok" else b"\x01")


def _message(exc: BaseException) -> str:
    reason = getattr(exc, "reason", None)
    key = getattr(exc, "key", None)
    if isinstance(exc, ConfigError) and reason is not None:
        return f"{key}: {reason}" if key else str(reason)
    return str(exc)


def _child(request: int, answer: int, control_fd: int, shared_fd: int, size: int) -> None:
    """The child's life, forked or spawned; never returns."""
    code = 0
    try:
        import faulthandler

        faulthandler.disable()  # the parent reports a crash, in one line
        die_with_parent()
        _exit_means_exit()
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        mapping = mmap.mmap(shared_fd, size)
        os.close(shared_fd)
        shared = np.frombuffer(mapping, dtype=np.float64)
        _serve(request, answer, Connection(control_fd), shared)
    except BaseException:  # pragma: no cover - the parent sees the pipe close
        code = 1
    finally:
        _remove_folders(os.getpid())
        os._exit(code)


def _exit_means_exit() -> None:
    """Make an ``exit(status)`` in this child (an FMU's) end it at once with that status.

    C's ``exit`` runs every handler registered before it, the last first: the ``atexit``
    handlers and destructors of the libraries loaded so far, in a forked child the
    parent's (numpy's BLAS, LLVM, every library a test or a user loaded), run in a copy of
    a process they were not written for; one of them crashed there once, so a
    clean ``exit(0)`` was reported as a SIGSEGV. A handler registered here, before the FMU
    is loaded, runs after the FMU's own and before all of those: glibc's ``on_exit`` passes
    it the status, and the handler is ``_exit`` itself (its second argument, ``arg``,
    unused: an extra argument is harmless in C's calling conventions). Elsewhere (no
    ``on_exit``) ``exit`` stays as it is."""
    try:
        import ctypes

        libc = ctypes.CDLL(None)
        on_exit, now = libc.on_exit, libc._exit
    except (OSError, AttributeError):  # not glibc
        return
    on_exit.argtypes = (ctypes.c_void_p, ctypes.c_void_p)
    on_exit(ctypes.cast(now, ctypes.c_void_p), None)


def _remove_folders(pid: int) -> None:
    """Remove the FMU folders that process ``pid`` unpacked (it exited, or crashed)."""
    import shutil

    for folder in Path(tempfile.gettempdir()).glob(f"{_FOLDER_PREFIX}{pid}-*"):
        shutil.rmtree(folder, ignore_errors=True)


def _spawned() -> None:
    """Entry point of a spawned child: ``python -c ... REQUEST ANSWER CONTROL SHARED SIZE``."""
    request, answer, control, shared, size = (int(a) for a in sys.argv[1:6])
    _child(request, answer, control, shared, size)


# ---------------------------------------------------------------------------- the parent


class _Child:
    """The parent's handle on one child process (its pipes, socket and buffer)."""

    def __init__(self, size: int):
        self.size = size
        folder = "/dev/shm" if os.path.isdir("/dev/shm") else None
        with tempfile.TemporaryFile(dir=folder) as f:
            f.truncate(8 * size)
            shared_fd = os.dup(f.fileno())
        self.mapping = mmap.mmap(shared_fd, 8 * size)
        self.shared = np.frombuffer(self.mapping, dtype=np.float64)
        req_r, self.request = os.pipe()
        self.answer, ans_w = os.pipe()
        ours, theirs = socket.socketpair()
        self.control = Connection(ours.detach())
        theirs_fd = theirs.detach()
        child_fds = (req_r, ans_w, theirs_fd, shared_fd)
        self.pid = 0
        self.process: subprocess.Popen[bytes] | None = None
        try:
            if alone():
                pid = os.fork()
                if pid == 0:  # the child
                    os.close(self.request)
                    os.close(self.answer)
                    _child(req_r, ans_w, theirs_fd, shared_fd, 8 * size)
                self.pid = pid
            else:
                env = dict(os.environ)
                env["PYTHONPATH"] = os.pathsep.join(p for p in sys.path if p)
                code = "from cosim.blocks._fmu_isolate import _spawned; _spawned()"
                self.process = subprocess.Popen(
                    [sys.executable, "-c", code, *(str(fd) for fd in child_fds), str(8 * size)],
                    pass_fds=child_fds,
                    env=env,
                    start_new_session=True,  # a terminal's Ctrl-C is the parent's
                )
                self.pid = self.process.pid
        finally:
            for fd in child_fds:
                os.close(fd)
        self.exitcode: int | None = None
        self._poll = select.poll()
        self._poll.register(self.answer, select.POLLIN | select.POLLHUP | select.POLLERR)

    # -------------------------------------------------------------- waiting

    def reap(self, wait: float) -> int | None:
        """The child's exit code (negative: its signal) once it has ended, else None."""
        if self.exitcode is not None:
            return self.exitcode
        deadline = time.monotonic() + wait
        while True:
            try:
                pid, status = os.waitpid(self.pid, os.WNOHANG)
            except ChildProcessError:  # reaped elsewhere (a SIGCHLD handler): unknown
                self.exitcode = -signal.SIGKILL
                return self.exitcode
            if pid:
                self.exitcode = os.waitstatus_to_exitcode(status)
                if self.process is not None:
                    self.process.returncode = self.exitcode
                return self.exitcode
            if time.monotonic() >= deadline:
                return None
            time.sleep(0.002)

    def kill(self) -> None:
        """SIGKILL the child and reap it (a killed process always ends: the wait blocks,
        so that no zombie is left however long the kernel takes to tear it down)."""
        if self.exitcode is None:
            with contextlib.suppress(ProcessLookupError):
                os.kill(self.pid, signal.SIGKILL)
            try:
                _, status = os.waitpid(self.pid, 0)
                self.exitcode = os.waitstatus_to_exitcode(status)
            except ChildProcessError:  # reaped elsewhere
                self.exitcode = -signal.SIGKILL

    def close(self) -> None:
        """Release the pipes, socket and buffer (the child is gone, or goes on EOF)."""
        for fd in (self.request, self.answer):
            with contextlib.suppress(OSError):
                os.close(fd)
        self.request = self.answer = -1
        with contextlib.suppress(OSError):
            self.control.close()
        self.shared = np.zeros(0)
        with contextlib.suppress(BufferError):
            self.mapping.close()


class IsolatedFMU(Block):
    """An FMU block (``type = "FMU"``) whose FMU runs in a process of its own: made by
    ``FMU(..., isolate=True)`` (see :mod:`cosim.blocks._fmu_isolate`); its ports,
    parameters and output groups are the FMU block's.

    Parameters
    ----------
    fmu_class
        The in-process FMU block class (:class:`cosim.blocks.fmu.FMU`), built here to
        describe the block and in the child to run it.
    name
        The block's name.
    kwargs
        The FMU block's parameters (``isolate`` and ``timeout`` aside).
    timeout
        Seconds any single call may take before the child is killed and the call fails
        (None: no limit).
    """

    PATH_PARAMETERS = ("path",)
    groups_by_dependency = True
    #: the run sets it (cosim.core.context): whether the inputs carry slopes
    extrapolating = False

    def __init__(
        self, fmu_class: type, name: str, kwargs: dict[str, Any], timeout: float | None = None
    ):
        kwargs = dict(kwargs)
        self.template = fmu_class(name, **kwargs)
        super().__init__(name, rate=self.template.rate)
        self.timeout = timeout
        self.parameters = {**self.template.parameters, "isolate": True, "timeout": timeout}
        # the child builds the block from the FMU file found here (a path relative to this
        # process's working directory, or a shipped FMU built on demand)
        kwargs.pop("fmu", None)
        kwargs.pop("fmi_version", None)
        kwargs["path"] = str(Path(self.template.file).resolve())
        self._setup = {"cls": fmu_class, "name": name, "kwargs": kwargs, "released": []}
        self.extrapolation = self.template.extrapolation
        self.uses_input_derivatives = self.template.uses_input_derivatives  # type: ignore[misc]
        self.file = self.template.file
        self.fmi = self.template.fmi
        for port in self.template.in_ports.values():
            self.declare_input(
                port.name, port.width, port.unit, inherit_width=False, inherit_unit=False
            )
        for port in self.template.out_ports.values():
            self.declare_output(
                port.name,
                port.width,
                port.unit,
                feedthrough=port.feedthrough,
                depends=port.depends,
                inherit_width=False,
                inherit_unit=False,
            )
        self._child: _Child | None = None
        self._generation = 0  # children started: a state belongs to its child
        self._dt: float | None = None
        self._bound: tuple[float, bool] | None = None
        self._finalizer: Any = None
        names = self._call_names()
        self._step_call, self._outputs_call = names

    # ------------------------------------------------------------------ description

    def _call_names(self) -> tuple[str, str]:
        """The FMU call named when the step or an output group fails to answer."""
        fmi = f"fmi{self.fmi}"
        if self.template.model_exchange:
            return "the Model Exchange step", f"{fmi}Get outputs"
        get = "fmi2GetReal" if self.fmi == 2 else "fmi3GetFloat64"
        return f"{fmi}DoStep", get

    @property
    def unconnected_inputs(self) -> dict[str, str]:
        """The inputs no connection feeds and what they keep (``cosim check``)."""
        return self.template.unconnected_inputs  # type: ignore[no-any-return]

    def release_inputs(self, names: Sequence[str]) -> Sequence[str]:
        """As the FMU block (start values kept); the child releases the same inputs."""
        released = self.template.release_inputs(names)
        for name in released:
            del self.in_ports[name]
            self._setup["released"].append(name)
        for name, port in self.out_ports.items():
            mine = self.template.out_ports[name]
            port.feedthrough, port.depends = mine.feedthrough, mine.depends
        return released

    def _layout(self) -> int:
        """The shared buffer's float64 slots, and the parent's copies into and out of it
        (views of the child's buffer, per input, slope and output group)."""
        at = HEADER
        self._ins: list[tuple[str, int, int]] = []
        for name, port in self.in_ports.items():
            self._ins.append((name, at, at + int(port.width or 0)))
            at += int(port.width or 0)
        self._slopes: list[tuple[str, int, int]] = []
        for name, port in self.in_ports.items():
            self._slopes.append((name, at, at + int(port.width or 0)))
            at += int(port.width or 0)
        outs: dict[str, tuple[int, int]] = {}
        for name, port in self.out_ports.items():
            outs[name] = (at, at + int(port.width or 0))
            at += int(port.width or 0)
        self._outs = {
            g.index: [(p.name, *outs[p.name]) for p in g.ports] for g in self.output_groups()
        }
        return at

    # ------------------------------------------------------------------ the child

    def _start(self) -> _Child:
        child = _Child(self._layout())
        self._child = child
        self._generation += 1
        self._finalizer = weakref.finalize(self, _stop, child)
        self._bound = None
        self._request("setup", self._setup, what="the set-up", timeout=SETUP_TIMEOUT)
        return child

    def _lost(self, child: _Child) -> None:
        """The child is gone (or killed): forget it, and remove what it unpacked."""
        child.kill()
        child.close()
        _remove_folders(child.pid)
        if self._finalizer is not None:
            self._finalizer.detach()
        self._child = None

    def _wait(self, child: _Child, what: str, timeout: float | None) -> bool:
        """Wait for the child's answer to ``what``: True done, False failed (its message
        on the control socket); raises IsolatedFMUError when it died or timed out."""
        try:
            if timeout is not None and not child._poll.poll(max(1, int(timeout * 1000))):
                self._lost(child)
                raise IsolatedFMULost(
                    f"{WHO} did not return from {what} within {timeout:g} s: stopped"
                )
            answer = os.read(child.answer, 1)
        except IsolatedFMULost:
            raise
        except BaseException:  # Ctrl-C while waiting: the child's state is unknown
            self._lost(child)
            raise
        if answer:
            return answer == b"\x00"
        # the answer pipe closes as the child exits: its exit status follows (a large
        # process takes a while to be torn down on a loaded machine)
        code = child.reap(EXIT_WAIT)
        self._lost(child)
        if code is not None and code < 0:
            how = f"crashed with {signal_name(code)}"
        elif code is not None:
            how = f"exited (code {code})"
        else:  # pragma: no cover - closed its pipe yet lived on: killed
            how = "closed its answer pipe (killed)"
        raise IsolatedFMULost(f"{WHO} {how} in {what}")

    def _request(
        self,
        method: str,
        *args: Any,
        what: str,
        timeout: float | None = None,
    ) -> Any:
        """A control request to the child, its result (its error raised typed here)."""
        child = self._child
        if child is None:
            raise IsolatedFMULost(f"{WHO}: its process is not running ({what})")
        payload = args[0] if method == "setup" else args
        with contextlib.suppress(OSError):  # a child gone: the wait below says how
            child.control.send((method, payload))
            os.write(child.request, bytes([OP_CONTROL]))
        self._wait(child, what, self.timeout if timeout is None else timeout)
        reply = child.control.recv()
        if reply[0] == "ok":
            return reply[1]
        _, kind, message = reply
        if kind == "ConfigError":
            raise ConfigError(message)
        if kind == "SimulationError":
            raise SimulationError(message)
        if kind == "InputError":
            raise InputError(message)
        if kind == "NotImplementedError":
            raise NotImplementedError(message)
        if kind in ("RuntimeError", "IsolatedFMUError"):
            raise RuntimeError(message)
        raise IsolatedFMUError(f"{kind}: {message}")

    def _running(self) -> _Child:
        child = self._child
        if child is None:  # crashed in an earlier run: a new child for this one
            child = self._start()
            self._request("open", what=f"fmi{self.fmi}Instantiate")
        return child

    # ------------------------------------------------------------------ lifecycle

    def check_run(self, dt: float) -> list[str]:
        """The FMU block's check; the step ``rate * dt`` is kept for the child's binding."""
        self._dt = float(dt)
        return list(self.template.check_run(dt))

    def open(self) -> None:
        """Start the child, which builds the FMU block and instantiates."""
        self._start()
        try:
            self._request("open", what=f"fmi{self.fmi}Instantiate")
        except BaseException:
            self._close_child()
            raise

    def initialize(self, t0: float) -> None:
        """Bind the child's kernels for this run (when the step or extrapolation changed)
        and initialize there; a child lost in an earlier run is started again."""
        self._running()
        h = self.rate * (self._dt if self._dt is not None else 1.0)
        bound = (h, bool(self.extrapolating))
        if self._bound != bound:
            self._request("bind", *bound, what="binding the FMU's buffers",
                          timeout=SETUP_TIMEOUT)  # fmt: skip
            self._bound = bound
        self._request("initialize", float(t0), what=f"fmi{self.fmi}EnterInitializationMode")

    def group_outputs(self, group: OutputGroup, k: int, t: float) -> None:
        """Output group ``group`` computed by the child (see the module docstring)."""
        shared = self._exchange(group.index, self._outputs_call, t).shared
        outs = self.out_ports
        for name, a, b in self._outs[group.index]:
            outs[name].value[:] = shared[a:b]

    def advance(self, k: int, t: float, h: float) -> None:
        """The FMU's step over ``[t, t + h]``, made by the child."""
        self._exchange(OP_ADVANCE, self._step_call, t, h)

    def _exchange(self, op: int, what: str, t: float, h: float | None = None) -> _Child:
        """One call of the child: the time (and the step ``h`` with the inputs' slopes, for
        a step), the inputs into the shared buffer, the request ``op`` down the pipe, its
        answer awaited; raises what the child said of a failed call."""
        child = self._child
        if child is None:
            raise IsolatedFMULost(f"{WHO}: its process is not running")
        shared = child.shared
        shared[0] = t
        ports = self.in_ports
        for name, a, b in self._ins:
            shared[a:b] = ports[name].value
        if h is not None:
            shared[1] = h
            if self.extrapolating:
                for name, a, b in self._slopes:
                    shared[a:b] = ports[name].slope
        with contextlib.suppress(OSError):  # a child gone: the wait says how
            os.write(child.request, bytes([op]))
        if not self._wait(child, what, self.timeout):
            self._failed(child)
        return child

    def _failed(self, child: _Child) -> None:
        """Raise what the child said of a failed call: the FMU's request to end the run
        (:class:`~cosim.core.block.StopRequest`, a normal end as in process), or its
        error."""
        message = str(child.control.recv()[2])
        if message.startswith(STOP):
            raise StopRequest(message[len(STOP) :])
        raise IsolatedFMUError(message)

    def reset(self) -> None:
        """fmi2Reset / fmi3Reset in the child (nothing when it is gone: a new one comes)."""
        if self._child is not None:
            self._request("reset", what=f"fmi{self.fmi}Reset")

    def terminate(self) -> None:
        """fmi2Terminate / fmi3Terminate in the child (nothing when it is gone)."""
        if self._child is not None:
            self._request("terminate", what=f"fmi{self.fmi}Terminate")

    def close(self) -> None:
        """Free the instances in the child and let it exit (SIGKILL after GRACE)."""
        self._close_child()

    def _close_child(self) -> None:
        child = self._child
        if child is None:
            return
        with contextlib.suppress(Exception):
            self._request("close", what=f"fmi{self.fmi}FreeInstance", timeout=GRACE)
        if self._child is not None:
            self._finalizer.detach()
            self._child = None
            _stop(child)

    # ------------------------------------------------------------------ checkpoints

    def _state_call(self, method: str, *args: Any) -> Any:
        if self._child is None:
            raise InputError(
                f"block '{self.name}': its isolated FMU's process is not running: no state"
            )
        verb = "Set" if method.startswith("set") else "Get"
        what = f"fmi{self.fmi}{verb}{'FMUstate' if self.fmi == 2 else 'FMUState'}"
        return self._request(method, *args, what=what)

    def _own(self, state: Any) -> Any:
        generation, inner = state
        if generation != self._generation:
            raise InputError(
                f"block '{self.name}': the state was taken from an earlier process of its "
                "isolated FMU (it crashed or was stopped since): it cannot be set"
            )
        return inner

    def get_state(self) -> Any:
        """The child FMU block's ``get_state`` (serialized FMU states, or handles that are
        valid in that child only), tagged with the child it came from."""
        return self._generation, self._state_call("get_state")

    def set_state(self, state: Any) -> None:
        """Restore a :meth:`get_state` of the same child."""
        self._state_call("set_state", self._own(state))

    def context_state(self) -> Any:
        """The child block's context state (FMU states and lifecycle flags), tagged."""
        return self._generation, self._state_call("context_state")

    def set_context_state(self, state: Any) -> None:
        """Take back a :meth:`context_state` of the same child."""
        self._state_call("set_context_state", self._own(state))


def _stop(child: _Child) -> None:
    """Ask the child to exit (a quit request; closing its request pipe would not do when
    another forked child holds a copy of it), SIGKILL it after GRACE."""
    if child.request >= 0:
        with contextlib.suppress(OSError):
            child.control.send(("quit", None))
            os.write(child.request, bytes([OP_CONTROL]))
        with contextlib.suppress(OSError):
            os.close(child.request)
        child.request = -1
    if child.reap(GRACE) is None:
        child.kill()
    child.close()


def make(fmu_class: type, name: str, kwargs: dict[str, Any], timeout: Any) -> IsolatedFMU:
    """``FMU(name, isolate=True, timeout=..., **kwargs)``: the isolated block, its
    ``timeout`` checked (a number of seconds > 0, or None)."""
    if timeout is not None and (
        isinstance(timeout, bool)
        or not isinstance(timeout, (int, float))
        or not timeout > 0
        or timeout == float("inf")
    ):
        raise ConfigError(
            f"must be a number of seconds > 0, got {timeout!r}", key=f"{name}.timeout"
        )
    return IsolatedFMU(fmu_class, name, kwargs, None if timeout is None else float(timeout))


def apply_unit_timeout(blocks: Any, seconds: float | None) -> bool:
    """Give every isolated FMU block among ``blocks`` without a timeout of its own the
    bound ``seconds`` (``cosim run --unit-timeout``); returns whether any took it."""
    took = False
    if seconds is None:
        return took
    for block in blocks:
        if isinstance(block, IsolatedFMU) and block.timeout is None:
            block.timeout = float(seconds)
            block.parameters["timeout"] = block.timeout
            took = True
    return took
