"""The one adapter between the workbench and the core :class:`~cosim.core.master.Run`.

Everything the server does to a simulation goes through :class:`LiveRun`, on the core's
public API only:

* ``Run(diagram, replace=..., observers=..., chunk_seconds=...)`` — one run with its own
  context; an edit of a block's parameters is a run of the page's one built diagram with
  that block replaced (``replace=``), so the diagram is built once per page, not per edit;
* a :class:`Pulse` observer (``chunk_seconds``, :data:`CHUNK_S`) sees every chunk the run
  computes: it measures the tick rate (so that one :meth:`LiveRun.advance` call stays
  within its wall-time budget) and counts the chunks, at least 20 a second, that the
  server streams from;
* ``run.save_state()`` / ``run.restore(snapshot)`` — checkpoints and rollback;
* ``run.fork(replace=...)`` — a run continued from a checkpoint with other parameters:
  the parent is rolled back to the checkpoint, forked (the fork carries the parent's
  context, records before the checkpoint included), and put back where it was;
* ``run.results()``, ``run.close()``.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from cosim.core.block import Block
from cosim.core.diagram import Diagram
from cosim.core.master import Run, Snapshot
from cosim.core.observe import Chunk, Observer
from cosim.core.results import Results
from cosim.errors import InputError, SimulationError

#: The wall time between two chunks of a live run [s] (the observer's updates: 20 a second).
CHUNK_S = 0.05
#: The ticks a fresh run's first advance computes (before its tick rate is known).
FIRST_TICKS = 200
MIN_TICKS, MAX_TICKS = 20, 2_000_000


class Pulse(Observer):
    """Watches a live run's chunks: how many, and the wall time per tick of the latest."""

    chunk_seconds = CHUNK_S

    def __init__(self) -> None:
        self.chunks = 0
        self.tick_s = 0.0  # wall time per tick of the latest chunk [s] (0: unknown)
        self._wall = 0.0

    def on_resume(self, run: Any) -> None:
        self._wall = time.perf_counter()

    def on_chunk(self, run: Any, k0: int, k1: int, view: Chunk) -> None:
        now = time.perf_counter()
        if k1 > k0:
            self.tick_s = (now - self._wall) / (k1 - k0)
        self._wall = now
        self.chunks += 1


@dataclass
class Checkpoint:
    """A saved point of a live run (a core snapshot of that run)."""

    snapshot: Snapshot
    k: int
    t: float


class LiveRun:
    """One run of a page's diagram, stepped for bounded wall time per call.

    Parameters
    ----------
    diagram
        The page's built diagram (its blocks are only the run's description).
    engine
        ``"auto"``, ``"compiled"`` or ``"interpreted"`` (as for :class:`Run`).
    replace
        Blocks that take the place of the diagram's blocks of their names in this run.
    run
        An already made run to wrap (a fork), instead of making one.
    """

    def __init__(
        self,
        diagram: Diagram | None = None,
        *,
        engine: str = "auto",
        replace: Mapping[str, Block] | None = None,
        run: Run | None = None,
    ):
        self.pulse = Pulse()
        if run is None:
            assert diagram is not None
            run = Run(
                diagram,
                engine=engine,  # type: ignore[arg-type]
                replace=replace or None,
                observers=(self.pulse,),
                chunk_seconds=CHUNK_S,
            )
        else:
            run.observe(self.pulse)
        self.run = run
        self.n = int(run.spec.n)
        self.failure: str | None = None
        self._partial: Results | None = None  # the results of a failed run
        self.compute_s = 0.0  # wall time spent stepping

    @property
    def k(self) -> int:
        """The next tick to compute."""
        return int(self.run.k)

    @property
    def done(self) -> bool:
        """Every tick computed, or the run failed."""
        return self.failure is not None or bool(self.run.done)

    def advance(self, budget_s: float = 0.05, ticks: int | None = None) -> bool:
        """Step for about ``budget_s`` of wall time (and at most ``ticks`` ticks).

        Returns whether it stopped because the run (or ``ticks``) ended. A failure of
        the run is kept in :attr:`failure` (one line) with the results up to it.
        """
        if self.done:
            return True
        stop = self.n + 1 if ticks is None else min(self.n + 1, self.k + ticks)
        rate = self.pulse.tick_s
        want = FIRST_TICKS if rate <= 0 else int(min(MAX_TICKS, max(MIN_TICKS, budget_s / rate)))
        t0 = time.perf_counter()
        try:
            self.run.step(min(want, stop - self.k))
        except SimulationError as exc:
            self.failure = str(exc)
            self._partial = exc.result
        self.compute_s += time.perf_counter() - t0
        return self.done or self.k >= stop

    def results(self) -> Results:
        """What was recorded so far (a fork's records before its checkpoint included)."""
        return self._partial if self._partial is not None else self.run.results()

    def checkpoint(self) -> Checkpoint:
        """Save the run's state here."""
        return Checkpoint(self.run.save_state(), self.k, float(self.run.t))

    def rollback(self, checkpoint: Checkpoint) -> None:
        """Return to ``checkpoint`` (of this run): its records after it are discarded."""
        self.run.restore(checkpoint.snapshot)
        self.failure, self._partial = None, None

    def fork(self, checkpoint: Checkpoint, replace: Mapping[str, Block]) -> LiveRun:
        """A new run continued from ``checkpoint`` of this run with the blocks ``replace``
        (the same structure, other parameters): the same state at the same tick, the same
        records before it. This run is left where it was."""
        if self.failure is not None:
            raise InputError("the run failed: run it again before forking")
        present = self.run.save_state()
        self.run.restore(checkpoint.snapshot)
        try:
            child = self.run.fork(replace=dict(replace))
        finally:
            self.run.restore(present)
        return LiveRun(run=child)

    def close(self) -> None:
        """Terminate the blocks (a failure to terminate is kept, not raised)."""
        try:
            self.run.close()
        except SimulationError as exc:
            self.failure = self.failure or str(exc)

    def info(self) -> dict[str, Any]:
        """Progress for the page: tick, ticks, time, engine, compute time."""
        return {
            "k": min(self.k, self.n),
            "n": self.n,
            "t": float(self.run.t),
            "engine": self.run.engine,
            "compute_s": self.compute_s,
            "setup_s": float(self.run.setup_time),
            "chunks": self.pulse.chunks,
            "error": self.failure,
        }
