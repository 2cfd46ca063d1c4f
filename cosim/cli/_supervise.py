"""A supervised ``cosim run``: the run in a child process, its results kept whatever it does.

A native unit (an FMU) can take its process down with it: a NULL dereference, ``abort()``,
``exit(0)`` inside ``doStep``, or a call that never returns. So ``cosim run`` forks a
child that makes the run exactly as ``--no-supervise`` would in-process (the same
summary, results file and figures), and the parent watches it:

* the child writes its record as it goes into ``OUT/STEM.record``
  (:class:`~cosim.core.results.RecordFile`, reserved up front, a committed-row counter
  written after each chunk of ticks by the :class:`Committer` observer), so the rows up to
  the last committed tick are on disk whatever happens to either process
  (:func:`~cosim.core.results.load_partial` reads them, after a ``kill -9`` of ``cosim
  run`` too);
* what the child prints goes through a pipe to the parent, which prints it (a test that
  captures ``sys.stdout`` in-process sees it as before);
* the child marks every FMU call it makes (:mod:`cosim.core.callmark`: a counter, the
  block and call, the simulation time, in memory shared with the parent; four stores a
  call), so the parent knows which call the child was in when it died or stopped;
* if the child dies by a signal or exits without saying it finished, the parent loads the
  record, saves it as the normal results file marked incomplete, prints its ``results``
  line and one error line (``block 'f' (FMU) crashed with SIGSEGV in fmi2DoStep near t =
  0.5 s``; without a call under way ``the run crashed with SIGSEGV near t = 0.47 s (the
  last committed tick)``) and returns 1;
* ``unit_timeout``: one FMU call that has not returned for that many seconds — in the
  set-up (instantiate, initialization) as in the run — is a hung unit: the child is
  killed, saved and reported the same way (``block 'f' (FMU) made no progress in
  fmi2DoStep for 1 s (--unit-timeout) near t = 0.5 s: stopped``). Building the diagram
  and compiling its loop make no FMU call and never count. Outside FMU calls, once the
  first chunk is committed and until the run ends, a committed tick that does not
  advance for that long (another unit hung in a tick: chunks are cut to a tenth of a
  second of wall time) stops the run the same way;
* SIGINT and SIGTERM to the parent are passed to the child as SIGINT, which stops the run
  and saves it as an interrupted run does in-process; a child that does not finish within
  GRACE seconds (hung in a native call) is killed and its record saved. The exit code is
  130 for SIGINT, 143 for SIGTERM.

The child is in its own process group (a terminal's Ctrl-C reaches the parent only, which
passes it on once) and dies with the parent (``PR_SET_PDEATHSIG``).
"""

from __future__ import annotations

import contextlib
import io
import multiprocessing as mp
import os
import signal
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from cosim.core.callmark import die_with_parent, signal_name
from cosim.core.observe import Observer

#: seconds between the parent's looks at the child
POLL = 0.05
#: seconds a signalled child gets to save and exit before SIGKILL
GRACE = 3.0
#: wall time between two committed chunks at most [s]
COMMIT_SECONDS = 0.1
#: chunks per run at least (so the last committed tick is near a crash; a chunk of the
#: interpreted loop costs about 1 ms on arm_quintic: 200 cost 40 % of its tick loop)
COMMIT_CHUNKS = 20

EXIT_FAILED_RUN, EXIT_INTERRUPTED, EXIT_TERMINATED = 1, 130, 143


class Committer(Observer):
    """Writes each chunk's records into the run's :class:`RecordFile` and stamps the
    shared progress clock ``beat`` (monotonic seconds; 0 until the first chunk)."""

    who = "the run's record file"
    phase = "writing the record"
    chunk_seconds = COMMIT_SECONDS

    def __init__(self, path: Path, beat: Any = None):
        self.path, self.beat = path, beat
        self.chunk_ticks: int | None = None

    def on_start(self, run: Any) -> None:
        """Reserve the record file (before the first tick: a full disk refuses the run)."""
        from cosim.core.results import RecordFile

        self.chunk_ticks = max(16, run.spec.n // COMMIT_CHUNKS)
        self.file = RecordFile.create(self.path, int(run.rec.shape[0]), run.results())

    def on_chunk(self, run: Any, k0: int, k1: int, view: Any) -> None:
        self.file.commit(view.m0, view.time, view.data)
        if self.beat is not None:
            self.beat.value = time.monotonic()

    def on_end(self, run: Any, results: Any) -> None:
        """The ticks are over (saving and drawing follow): no more chunks to wait for."""
        if self.beat is not None:
            self.beat.value = 0.0

    def on_restore(self, run: Any, snapshot: Any) -> None:  # pragma: no cover - CLI: none
        self.file.committed = min(self.file.committed, int(snapshot.m))


class _Forward(io.TextIOBase):
    """The child's sys.stdout / sys.stderr: every write goes to the parent."""

    def __init__(self, conn: Any, name: str, tty: bool):
        self.conn, self.name, self.tty = conn, name, tty

    def write(self, text: str) -> int:
        self.conn.send((self.name, text))
        return len(text)

    def isatty(self) -> bool:
        return self.tty

    def writable(self) -> bool:
        return True


def _isatty(stream: Any) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):
        return False


def _child(
    work: Callable[[Committer], int], record: Path, conn: Any, beat: Any, marker: Any
) -> None:
    """The child's life: the run, reported as ``cosim`` reports a command's end."""
    import faulthandler

    from cosim.core import callmark
    from cosim.errors import CosimError, SimulationError, printable

    faulthandler.disable()  # the parent reports a crash, in one line
    die_with_parent()
    callmark.install(marker)
    with contextlib.suppress(OSError):
        os.setpgid(0, 0)  # Ctrl-C at a terminal reaches the parent, which passes it on
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    sys.stdout = _Forward(conn, "out", _isatty(sys.__stdout__))
    sys.stderr = _Forward(conn, "err", _isatty(sys.__stderr__))
    code = EXIT_FAILED_RUN
    try:
        code = int(work(Committer(record, beat)) or 0)
    except SimulationError as exc:
        print(f"cosim: error: {printable(exc)}", file=sys.stderr)
        code = EXIT_INTERRUPTED if exc.interrupted else EXIT_FAILED_RUN
    except CosimError as exc:
        print(f"cosim: error: {printable(exc)}", file=sys.stderr)
        code = 2
    except KeyboardInterrupt:
        print("cosim: interrupted", file=sys.stderr)
        code = EXIT_INTERRUPTED
    except OSError as exc:
        print(f"cosim: error: {printable(exc)}", file=sys.stderr)
        code = EXIT_FAILED_RUN
    except BaseException as exc:  # a bug: its one line, and the parent keeps the record
        print(f"cosim: error: {type(exc).__name__}: {printable(exc)}", file=sys.stderr)
        code = EXIT_FAILED_RUN
    with contextlib.suppress(Exception):
        conn.send(("done", code))
    os._exit(code)


class _TerminatedError(Exception):
    """SIGTERM reached the supervising parent."""


def unit_timeout(option: float | None, settings: Any) -> tuple[float | None, str]:
    """The unit timeout of a run and where it comes from: ``--unit-timeout`` when given,
    else the diagram's ``simulation.unit_timeout`` (None: no limit)."""
    if option is not None:
        return option, "--unit-timeout"
    value = getattr(settings, "unit_timeout", None)
    return value, "simulation.unit_timeout"


def supervise(
    work: Callable[[Committer], int],
    record: Path,
    save: Callable[[Any], None],
    unit_timeout: float | None = None,
    timeout_key: str = "--unit-timeout",
) -> int:
    """Run ``work(committer)`` in a child process and watch it (see the module).

    ``work(committer)`` makes the run with the observer ``committer`` and returns the exit
    code;
    ``save(results)`` saves and reports the results of a child that did not finish
    (loaded from ``record``, marked incomplete); ``timeout_key`` names where
    ``unit_timeout`` came from in the message. Returns the exit code.
    """
    from cosim.core.callmark import CallMarker, Watch

    ctx = mp.get_context("fork")
    ours, theirs = ctx.Pipe(duplex=False)
    beat = ctx.RawValue("d", 0.0)
    marker = CallMarker()  # a shared anonymous mapping: the forked child writes into it
    watch = Watch(marker, unit_timeout)
    record.unlink(missing_ok=True)  # a stale record of an earlier run is not this one's
    process = ctx.Process(target=_child, args=(work, record, theirs, beat, marker), daemon=False)
    process.start()
    theirs.close()
    main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.getsignal(signal.SIGTERM) if main_thread else None

    def terminated(signum: int, frame: Any) -> None:
        raise _TerminatedError

    if main_thread:
        signal.signal(signal.SIGTERM, terminated)
    stopping: int | None = None  # the exit code of a stop asked by a signal
    deadline = float("inf")
    finished: int | None = None
    killed: str | None = None
    try:
        while True:
            try:
                finished = _pump(ours, process, finished)
                if not process.is_alive() and finished is None:
                    finished = _pump(ours, process, finished)
                if not process.is_alive():
                    break
                if time.monotonic() > deadline:
                    process.kill()
                    continue
                if stopping is not None or unit_timeout is None:
                    continue
                now = time.monotonic()
                hung = watch.look(now)
                last = beat.value
                if hung is not None:
                    detail = f" for {unit_timeout:g} s ({timeout_key})"
                    killed = hung.said("made no progress", detail) + ": stopped"
                    process.kill()
                elif not watch.in_call and last > 0.0 and now - last > unit_timeout:
                    killed = (
                        f"the run made no progress for {unit_timeout:g} s ({timeout_key}) "
                        "{where}: stopped"
                    )
                    process.kill()
            except KeyboardInterrupt:
                stopping = EXIT_INTERRUPTED if stopping is None else stopping
                deadline = min(deadline, time.monotonic() + GRACE)
                with contextlib.suppress(ProcessLookupError):
                    os.kill(process.pid, signal.SIGINT)
            except _TerminatedError:
                stopping = EXIT_TERMINATED
                deadline = min(deadline, time.monotonic() + GRACE)
                with contextlib.suppress(ProcessLookupError):
                    os.kill(process.pid, signal.SIGINT)
    finally:
        if main_thread:
            signal.signal(signal.SIGTERM, previous)
        if process.is_alive():  # the parent itself failed: the child goes with it
            process.kill()
        process.join()
        ours.close()
    if finished is not None:
        record.unlink(missing_ok=True)  # the child saved its results itself
        if stopping is not None and finished == EXIT_INTERRUPTED:
            return stopping
        return finished
    code = process.exitcode or 0
    mark = marker.read()  # the call the child was in, if any
    if stopping is not None:
        how = "interrupted (SIGINT)" if stopping == EXIT_INTERRUPTED else "terminated (SIGTERM)"
        reason = f"the run was {how} {{where}} and did not stop within {GRACE:g} s: killed"
        if mark.in_call:
            sig = "SIGINT" if stopping == EXIT_INTERRUPTED else "SIGTERM"
            reason = mark.said(f"did not stop within {GRACE:g} s of the {sig}") + ": killed"
    elif killed is not None:
        reason = killed
    elif mark.in_call and code < 0:
        reason = mark.said(f"crashed with {signal_name(code)}")
    elif mark.in_call:
        reason = mark.said(f"ended the process (exit code {code})")
    elif code < 0:
        reason = f"the run crashed with {signal_name(code)} {{where}}"
    else:
        reason = f"the run's process exited (code {code}) without finishing, {{where}}"
    return _salvage(record, reason, save, stopping or EXIT_FAILED_RUN)


def _pump(conn: Any, process: Any, finished: int | None) -> int | None:
    """Print what the child sent; the child's exit code once it says it finished."""
    from multiprocessing.connection import wait

    wait([conn, process.sentinel], timeout=POLL)
    while True:
        try:
            if not conn.poll():
                return finished
            kind, payload = conn.recv()
        except (EOFError, OSError):
            return finished
        if kind == "done":
            finished = int(payload)
        else:
            stream = sys.stdout if kind == "out" else sys.stderr
            stream.write(payload)
            stream.flush()


def _salvage(record: Path, reason: str, save: Callable[[Any], None], code: int) -> int:
    """Save what the record holds, marked incomplete with ``reason`` (its ``{where}`` the
    last committed tick)."""
    from cosim.core.results import load_partial
    from cosim.errors import CosimError, printable

    if not record.exists():  # it died in the set-up, before the run's first tick
        reason = reason.replace(" {where}", "").replace(", {where}", "")
        print(f"cosim: error: {printable(reason)} (before the first tick: no results)",
              file=sys.stderr)  # fmt: skip
        return code
    try:
        partial = load_partial(record, error="?")
    except CosimError as exc:
        reason = reason.replace(" {where}", "").replace(", {where}", "")
        print(f"cosim: error: {reason}; no results kept ({printable(exc)})", file=sys.stderr)
        return code
    where = (
        f"near t = {float(partial.time[-1]):.6g} s (the last committed tick)"
        if len(partial)
        else "before its first committed tick"
    )
    message = reason.replace("{where}", where)
    partial = load_partial(record, error=message)
    try:
        save(partial)
    except OSError as exc:
        print(
            f"cosim: error: could not save the results: {printable(exc)} "
            f"(the record stays in {record})",
            file=sys.stderr,
        )
    else:
        record.unlink(missing_ok=True)
    print(f"cosim: error: {printable(message)}", file=sys.stderr)
    return code
