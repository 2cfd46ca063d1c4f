"""Observers of a run (libcosim's observer): called once per chunk of ticks, never per tick.

A :class:`~cosim.core.master.Run` computes its ticks in chunks; the record is written by
the tick loop itself (compiled, or the interpreted loop's compiled record), and after
every chunk the run calls each observer with a read-only view of the records the chunk
added. An observer is any object with these methods (:class:`Observer` has them all,
doing nothing; an object may define only some)::

    on_start(run)                   when it is attached (the run is initialised)
    on_chunk(run, k0, k1, view)     after ticks k0 .. k1-1: view is a Chunk
    on_resume(run)                  a step() call begins (optional)
    on_restore(run, snapshot)       the run rolled back to snapshot (its later records
                                    are discarded: they come again in later chunks)
    on_failure(run, error)          the run stopped at a failure: error is the
                                    SimulationError, error.result the results so far
    on_end(run, results)            once: the run computed its last tick, failed, or was
                                    closed before its end (results then incomplete)

and optionally the attributes ``chunk_seconds`` (a float: the observer wants a chunk at
least every so many seconds of wall time, e.g. 0.05 for a live view's 20 updates per
second) and ``chunk_ticks`` (an int: at most so many ticks per chunk, e.g. a pacer's
clock checks). An observer that raises stops the run with a SimulationError naming it.

The chunk's ``data`` and ``time`` are numpy views with ``writeable=False``, valid during
the call: a restore rewrites the rows after the snapshot, so an observer that keeps
records copies them.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from cosim.errors import InputError

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Chunk:
    """The records a chunk of ticks added: rows ``m0 .. m1-1`` of the run's record.

    ``time`` (r,) and ``data`` (r, W) are read-only views; ``names`` maps every recorded
    ``"block.port"`` to its ``(first column, width)``; ``chunk["pid.u"]`` is its (r, width)
    columns.
    """

    m0: int
    m1: int
    time: Array
    data: Array
    names: Mapping[str, tuple[int, int]]

    def __len__(self) -> int:
        return self.m1 - self.m0

    def __getitem__(self, name: str) -> Array:
        try:
            off, width = self.names[name]
        except KeyError:
            from cosim.errors import did_you_mean

            raise InputError(
                f"no recorded signal '{name}'{did_you_mean(name, self.names)}"
            ) from None
        return self.data[:, off : off + width]


class Observer:
    """An observer that does nothing; subclass it and override what you need."""

    #: wall time between chunks this observer wants at most [s] (None: no wish)
    chunk_seconds: float | None = None
    #: ticks per chunk at most (None: no wish)
    chunk_ticks: int | None = None

    def on_start(self, run: Any) -> None:
        """The observer was attached to ``run`` (initialised, at its tick ``run.k``)."""

    def on_chunk(self, run: Any, k0: int, k1: int, view: Chunk) -> None:
        """Ticks ``k0 .. k1-1`` were computed; ``view`` holds the records they added."""

    def on_restore(self, run: Any, snapshot: Any) -> None:
        """``run`` rolled back to ``snapshot`` (at its tick ``snapshot.k``)."""

    def on_failure(self, run: Any, error: Any) -> None:
        """``run`` stopped at ``error`` (a SimulationError; ``error.result`` so far)."""

    def on_end(self, run: Any, results: Any) -> None:
        """``run`` ended (once): complete, failed, or closed before its end."""


class ProgressCallback(Observer):
    """``progress(k, n)`` every few thousand ticks and at the end (``simulate``'s
    ``progress=`` argument)."""

    who = "the progress callback"
    phase = "progress"

    def __init__(self, progress: Callable[[int, int], None], every: int):
        self.progress, self.every = progress, every
        self.reported: int | None = None

    def on_start(self, run: Any) -> None:
        self.reported = run.k

    def on_chunk(self, run: Any, k0: int, k1: int, view: Chunk) -> None:
        n = run.spec.n
        if self.reported is None or k1 - self.reported >= self.every or k1 > n:
            self.reported = k1
            self.progress(min(k1, n), n)

    def on_restore(self, run: Any, snapshot: Any) -> None:
        self.reported = snapshot.k


class Pacer(Observer):
    """Paces a run to the wall clock, ``factor`` simulated seconds per second: after a
    chunk it sleeps until the chunk's last tick is due (``realtime=``). A chunk that ends
    more than a tick late counts its ticks as late; :meth:`report` is what the results'
    metadata say."""

    who = "the realtime pacer"
    phase = "realtime pacing"

    def __init__(self, factor: float, dt: float, period: float = 1e-3):
        self.factor, self.dt = factor, dt
        #: ticks between two looks at the clock (about ``period`` of wall time)
        self.chunk_ticks = max(1, round(period * factor / dt))
        self.late_ticks = 0
        self.worst = 0.0
        self._anchor: tuple[float, int] | None = None  # (wall, tick) the pace counts from

    def on_resume(self, run: Any) -> None:
        # a step() call begins: the pace counts from here (the time between two calls is
        # the caller's)
        self._anchor = (time.perf_counter(), run.k)

    def on_restore(self, run: Any, snapshot: Any) -> None:
        self._anchor = (time.perf_counter(), snapshot.k)

    def on_chunk(self, run: Any, k0: int, k1: int, view: Chunk) -> None:
        if self._anchor is None:
            self._anchor = (time.perf_counter(), k0)
        wall0, k_start = self._anchor
        due = wall0 + (k1 - k_start) * self.dt / self.factor
        now = time.perf_counter()
        if now < due:
            time.sleep(due - now)
        elif now - due > self.dt / self.factor:  # later than one tick: these ticks overran
            self.late_ticks += k1 - k0
            self.worst = max(self.worst, now - due)

    def report(self) -> dict[str, Any]:
        return {
            "factor": self.factor,
            "late_ticks": int(self.late_ticks),
            "worst_lateness_s": float(self.worst),
        }
