"""Call markers: which unit call a process is inside, readable by another process.

A native unit (an FMU) that crashes its process or never returns leaves nothing behind
to say where it was. So a supervised process (a supervised ``cosim run``'s child, a
sweep pool's worker) gets a :class:`CallMarker`: a small block of memory shared with its
supervisor, into which each call into a unit writes, just before it, a call counter, the
call's code and its simulation time, and clears the code just after it — four stores
around a C call, from the compiled kernels (through the marker's address, held in
the kernel parameters) and from Python alike. After the process dies, or while a call
does not return, the supervisor reads what it was doing (:meth:`CallMarker.where`):
``block 'f' (FMU)``, ``fmi2DoStep``, ``t = 0.5``.

Layout (int64 words, native byte order): ``[0]`` the calls begun, ``[1]`` the call under
way (0 none, else ``(caller + 1) << 8 | call``), ``[2]`` its simulation time (float64
bits; nan when it has none, as in instantiation), ``[3]`` the bytes of the directory
used; from byte :data:`HEADER` the directory: one JSON line per caller registered
(:meth:`CallMarker.register`: its block name, kind and call names), its line number
the caller's number.

The marker of a process is :func:`installed` (set once by the supervised process with
:func:`install`): it describes the process itself, as its pid does, which is why it is
the one process-wide setting here. A process without one runs its units unmarked (their
kernels write into a scratch of their own).

Beside the marker, the two things every supervisor (the run's, the sweep pool's, an
isolated FMU's) needs of the process it watches: :func:`die_with_parent` and
:func:`signal_name`.
"""

from __future__ import annotations

import json
import math
import mmap
import signal
from dataclasses import dataclass
from typing import Any

import numpy as np

#: bytes before the directory
HEADER = 64
#: the whole marker [bytes]: the header and a directory of some hundred callers
SIZE = 1 << 16
#: words of the header
W_CALLS, W_CODE, W_TIME, W_USED = range(4)
#: calls per caller at most (a code's low byte)
CALLS = 256


@dataclass(frozen=True)
class Mark:
    """What a marked process was doing: the call under way (None: no call)."""

    calls: int  # calls begun so far (a change: the process made progress)
    code: int  # the call under way (0: none)
    block: str | None = None
    kind: str | None = None
    call: str | None = None
    time: float = math.nan

    @property
    def in_call(self) -> bool:
        return self.code != 0

    def who(self) -> str:
        """``block 'f' (FMU)`` (``a unit`` when the caller is not known)."""
        if self.block is None:
            return "a unit"
        return f"block '{self.block}' ({self.kind})" if self.kind else f"block '{self.block}'"

    def when(self) -> str:
        """``near t = 0.5 s`` (empty when the call has no simulation time)."""
        return f"near t = {self.time:.6g} s" if math.isfinite(self.time) else ""

    def said(self, what: str, detail: str = "", where: str = "{where}") -> str:
        """One line: ``block 'f' (FMU) crashed with SIGSEGV in fmi2DoStep near t = 0.5 s``
        (``what`` = "crashed with SIGSEGV"; ``detail`` after the call; ``where`` when the
        call has no simulation time)."""
        call = f" in {self.call}" if self.call else ""
        return f"{self.who()} {what}{call}{detail} {self.when() or where}"


class CallMarker:
    """A call marker over ``buffer`` (writable, :data:`SIZE` bytes; default: an anonymous
    shared mapping, inherited by a forked child). Pass a ``multiprocessing`` ``RawArray``
    of :data:`SIZE` bytes to share it with a process started otherwise."""

    def __init__(self, buffer: Any = None):
        if buffer is None:
            buffer = mmap.mmap(-1, SIZE)  # MAP_SHARED | MAP_ANONYMOUS
        self.buffer = buffer
        self._bytes = np.frombuffer(buffer, np.uint8, SIZE)
        self._words = np.frombuffer(buffer, np.int64, HEADER // 8)
        self._times = np.frombuffer(buffer, np.float64, HEADER // 8)
        #: the address of word 0 (for the compiled kernels)
        self.address = int(self._bytes.ctypes.data)
        self._registered: dict[tuple[str, str, tuple[str, ...]], int] = {}

    @classmethod
    def shared(cls, ctx: Any) -> CallMarker:
        """A marker in a ``RawArray`` of the multiprocessing context ``ctx`` (picklable
        to a process it starts, whatever its start method)."""
        return cls(ctx.RawArray("b", SIZE))

    def __reduce__(self) -> tuple[Any, ...]:
        return (CallMarker, (self.buffer,))

    # ------------------------------------------------------------------ the marked side

    def register(self, block: str, kind: str, calls: tuple[str, ...]) -> int:
        """The code base of a caller (``code = base + call``, ``call`` an index into
        ``calls``); 0 when the directory is full (its calls are then marked as a unit's)."""
        key = (block, kind, tuple(calls))
        if key in self._registered:
            return self._registered[key]
        if len(calls) > CALLS:
            raise ValueError(f"at most {CALLS} calls per caller, got {len(calls)}")
        line = (json.dumps({"block": block, "kind": kind, "calls": list(calls)}) + "\n").encode()
        used = int(self._words[W_USED])
        if HEADER + used + len(line) > SIZE:
            return 0
        number = self._bytes[HEADER : HEADER + used].tobytes().count(b"\n")
        self._bytes[HEADER + used : HEADER + used + len(line)] = np.frombuffer(line, np.uint8)
        self._words[W_USED] = used + len(line)  # after the line: a reader never sees half
        base = (number + 1) << 8
        self._registered[key] = base
        return base

    def enter(self, code: int, t: float = math.nan) -> None:
        """A call begins (from Python; the kernels store the same words)."""
        self._words[W_CALLS] += 1
        self._words[W_CODE] = code
        self._times[W_TIME] = t

    def leave(self) -> None:
        """The call returned."""
        self._words[W_CODE] = 0

    # ------------------------------------------------------------------ the supervisor

    def read(self) -> Mark:
        """The counter and the call under way, named."""
        calls, code = int(self._words[W_CALLS]), int(self._words[W_CODE])
        t = float(self._times[W_TIME])
        if code == 0:
            return Mark(calls, 0)
        number, call = (code >> 8) - 1, code & (CALLS - 1)
        entry = self._directory()
        if number < 0 or number >= len(entry):
            return Mark(calls, code, time=t)
        names = entry[number].get("calls", [])
        name = names[call] if call < len(names) else f"call {call}"
        return Mark(calls, code, entry[number]["block"], entry[number]["kind"], name, t)

    def _directory(self) -> list[dict[str, Any]]:
        used = min(max(int(self._words[W_USED]), 0), SIZE - HEADER)
        text = self._bytes[HEADER : HEADER + used].tobytes().decode("utf-8", "replace")
        entries = []
        for line in text.splitlines():
            try:
                entries.append(json.loads(line))
            except json.JSONDecodeError:  # pragma: no cover - a torn write of a dying process
                entries.append({"block": "?", "kind": "", "calls": []})
        return entries

    def words(self) -> tuple[int, int]:
        """The calls begun and the call under way (0: none), unnamed (cheap)."""
        return int(self._words[W_CALLS]), int(self._words[W_CODE])

    def clear(self) -> None:
        """Forget the call under way (a supervisor's new task in the same worker)."""
        self._words[W_CODE] = 0


class _Slot:
    marker: CallMarker | None = None


def install(marker: CallMarker | None) -> None:
    """Make ``marker`` this process's (None: none); see the module docstring."""
    _Slot.marker = marker


def installed() -> CallMarker | None:
    """This process's marker, or None."""
    return _Slot.marker


class Watch:
    """A supervisor's look at a marker: tells a call that has not returned for
    ``timeout`` seconds (None: never). Call :meth:`look` every few tens of milliseconds;
    a call is timed from the first look that sees it, so what happens between calls (a
    build, a compile, Python code) never counts."""

    def __init__(self, marker: CallMarker, timeout: float | None):
        self.marker, self.timeout = marker, timeout
        self._seen: tuple[int, int] | None = None
        self._since = 0.0

    def look(self, now: float) -> Mark | None:
        """The call under way when it is over its time, else None."""
        calls, code = self.marker.words()
        if code == 0:
            self._seen = None
            return None
        if (calls, code) != self._seen:
            self._seen, self._since = (calls, code), now
            return None
        if self.timeout is not None and now - self._since > self.timeout:
            return self.marker.read()
        return None

    @property
    def in_call(self) -> bool:
        """Whether the last look saw a call under way."""
        return self._seen is not None


def signal_name(code: int) -> str:
    """The name of the signal that ended a process with the (negative) exit code ``code``
    as :mod:`multiprocessing` and :mod:`subprocess` report it: ``SIGSEGV`` for -11."""
    try:
        return signal.Signals(-code).name
    except ValueError:
        return f"signal {-code}"


def die_with_parent() -> None:
    """Ask the kernel to SIGKILL this process when its parent ends (Linux's
    ``PR_SET_PDEATHSIG``; elsewhere the supervisor's pipe reaching EOF ends it)."""
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        pr_set_pdeathsig = 1
        libc.prctl(pr_set_pdeathsig, signal.SIGKILL, 0, 0, 0)
    except (OSError, AttributeError):  # not Linux
        pass
