"""A drawing process started before the work whose figures it draws.

``cosim run`` spends about half a second of its figures importing matplotlib and loading
the style's font. Started when the command starts (before the diagram is loaded), a
:class:`DrawingProcess` does that on the machine's other core while this process loads
the diagram and makes the run; the run's figures are then drawn in it
(:meth:`DrawingProcess.call`) from the results sent over a pipe. It is forked before
numba is imported, so it never pays numba's start: what the figures need of a numba
kernel (the FK of the reference joints) is computed by the sender
(:func:`cosim.figures.tracking.tcp_reference`).

It ignores SIGINT (a terminal's Ctrl-C is the run's to handle), dies with its parent
(``PR_SET_PDEATHSIG``) and ends when the pipe closes (:meth:`DrawingProcess.close`).
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import os
import signal
from collections.abc import Callable
from typing import Any

from cosim.core.forking import alone

#: seconds :meth:`DrawingProcess.close` waits for the process to end before killing it
GRACE = 2.0


class ProcessGoneError(RuntimeError):
    """The drawing process ended before it answered (killed, crashed)."""


def can_fork() -> bool:
    """Whether forking copies this process whole: no other thread runs (numba's parallel
    threads included, :func:`cosim.core.forking.alone`), and the platform forks."""
    return "fork" in mp.get_all_start_methods() and alone()


class DrawingProcess:
    """A forked process that imports matplotlib at once, then runs the calls it is sent.

    Use :meth:`start` (None where this process cannot fork safely), :meth:`call` for each
    piece of work and :meth:`close` at the end. A process forked from this one after
    :meth:`start` (the supervised run's child) may make the calls; the one that started
    it closes it.
    """

    def __init__(self) -> None:
        ctx = mp.get_context("fork")
        self._conn, theirs = ctx.Pipe()
        self._owner = os.getpid()
        self._process = ctx.Process(target=_serve, args=(theirs, self._conn), daemon=False)
        self._process.start()
        theirs.close()

    @classmethod
    def start(cls) -> DrawingProcess | None:
        """A new drawing process, or None when this process runs other threads (a fork
        would copy their locks, not them) or the platform does not fork."""
        return cls() if can_fork() else None

    def call(self, fn: Callable[..., Any], *args: Any) -> Any:
        """``fn(*args)`` in the drawing process; what it returns, or what it raised,
        raised here (``fn`` and ``args`` cross the pipe pickled: ``fn`` a module's
        function).

        Raises
        ------
        ProcessGoneError
            The process ended before answering (the caller can draw in-process).
        """
        try:
            self._conn.send((fn, args))
            kind, payload = self._conn.recv()
        except (EOFError, OSError) as exc:
            raise ProcessGoneError(f"the drawing process ended: {exc}") from None
        if kind == "error":
            raise payload
        return payload

    def close(self) -> None:
        """End the process (in the process that started it; a no-op elsewhere)."""
        if os.getpid() != self._owner:
            return
        with contextlib.suppress(OSError):
            self._conn.close()
        self._process.join(GRACE)
        if self._process.is_alive():
            self._process.kill()
            self._process.join()


def _serve(conn: Any, parents_end: Any) -> None:
    """The drawing process: warm matplotlib, then answer calls until the pipe closes."""
    parents_end.close()
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    from cosim.core.callmark import die_with_parent

    die_with_parent()
    with contextlib.suppress(Exception):  # a broken install fails in the call, named
        from cosim.figures.style import warm_matplotlib

        warm_matplotlib()
    while True:
        try:
            fn, args = conn.recv()
        except (EOFError, OSError):
            break
        try:
            answer: tuple[str, Any] = ("ok", fn(*args))
        except BaseException as exc:  # every failure goes back to the caller
            answer = ("error", exc)
        try:
            conn.send(answer)
        except Exception as exc:  # an answer that does not pickle: its one line
            from cosim.errors import CosimError, printable

            conn.send(("error", CosimError(f"{type(exc).__name__}: {printable(answer[1])}")))
    os._exit(0)
