"""The one adapter between the workbench and the core :class:`~cosim.core.master.Run`.

Everything the server does to a simulation goes through :class:`LiveRun`, so that moving
to the per-run contexts (``Run.fork()``, the observer API) is a change to this module
only. Today's public API is used:

* ``Run(diagram, engine=...)`` — one run of a freshly built diagram (the page's own
  blocks, never shared with another page);
* ``run.step(ticks)`` — streaming is stepping in chunks from a worker thread, the chunk
  size adapted so that one :meth:`LiveRun.advance` call stays within its wall-time budget
  (the observer API's ``on_chunk(run, k0, k1, view)`` will replace the loop);
* ``run.save_state()`` / ``run.restore(snapshot)`` — checkpoints and rollback;
* ``run.results()`` — what was recorded so far (``run.k``, ``run.done``, ``run.spec.n``
  give the progress);
* ``run.close()`` — terminate the blocks.

Fork (a run continued from a checkpoint with other parameters) has no public call yet:
:meth:`LiveRun.fork` restores the checkpoint's buffers and block states into a new Run of
a fresh diagram (re-tagging the snapshot with that run's token, the one private access)
and keeps the parent's records before the checkpoint. ``Run.fork()`` replaces it.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from cosim.core.diagram import Diagram
from cosim.core.master import Run, Snapshot
from cosim.core.results import Results
from cosim.errors import SimulationError

#: The chunk a fresh run starts with [ticks]; it adapts to the budget after each step.
FIRST_CHUNK = 200
MIN_CHUNK, MAX_CHUNK = 20, 200_000


@dataclass
class Checkpoint:
    """A saved point of a live run: the core snapshot and the records before it (a fork
    starts from them)."""

    snapshot: Snapshot
    k: int
    t: float
    prefix: Results


class LiveRun:
    """One run of a page's diagram, stepped in chunks of bounded wall time.

    Parameters
    ----------
    diagram
        A diagram built for this run alone.
    engine
        ``"auto"``, ``"compiled"`` or ``"interpreted"`` (as for :class:`Run`).
    """

    def __init__(self, diagram: Diagram, *, engine: str = "auto"):
        self.run = Run(diagram, engine=engine)  # type: ignore[arg-type]
        self.n = int(self.run.spec.n)
        self.failure: str | None = None
        self._partial: Results | None = None  # the results of a failed run
        self._prefix: Results | None = None  # a fork's records before its checkpoint
        self._chunk = FIRST_CHUNK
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
        """Step for at most ``budget_s`` of wall time (and at most ``ticks`` ticks).

        Returns whether it stopped because the run (or ``ticks``) ended. A failure of
        the run is kept in :attr:`failure` (one line) with the results up to it.
        """
        if self.done:
            return True
        stop = self.n + 1 if ticks is None else min(self.n + 1, self.k + ticks)
        start = time.perf_counter()
        while self.k < stop:
            chunk = min(self._chunk, stop - self.k)
            t0 = time.perf_counter()
            try:
                self.run.step(chunk)
            except SimulationError as exc:
                self.failure = str(exc)
                self._partial = exc.result
                self.compute_s += time.perf_counter() - t0
                return True
            spent = time.perf_counter() - t0
            self.compute_s += spent
            # aim at half the budget per step, so that a step never overruns it by much
            want = chunk * (0.5 * budget_s) / max(spent, 1e-6)
            self._chunk = int(min(MAX_CHUNK, max(MIN_CHUNK, want)))
            if time.perf_counter() - start >= budget_s:
                break
        return self.k >= stop

    def results(self) -> Results:
        """What was recorded so far (a fork's records before its checkpoint included)."""
        res = self._partial if self._partial is not None else self.run.results()
        if self._prefix is None:
            return res
        m = min(len(self._prefix), len(res))
        data = np.array(res.data, copy=True)
        data[:m] = self._prefix.data[:m]
        return Results(
            res.time,
            data,
            dict(res.signals),
            units=dict(res.units),
            metadata=dict(res.metadata),
            complete=res.complete,
            error=res.error,
        )

    def checkpoint(self) -> Checkpoint:
        """Save the run's state here."""
        snap = self.run.save_state()
        res = self.results()
        prefix = Results(
            res.time.copy(),
            np.array(res.data, copy=True),
            dict(res.signals),
            units=dict(res.units),
            metadata=dict(res.metadata),
            complete=False,
            error="checkpoint",
        )
        return Checkpoint(snap, self.k, float(self.run.t), prefix)

    def rollback(self, checkpoint: Checkpoint) -> None:
        """Return to ``checkpoint`` (of this run): its records after it are discarded."""
        self.run.restore(checkpoint.snapshot)
        self.failure, self._partial = None, None

    def fork(self, checkpoint: Checkpoint, diagram: Diagram, *, engine: str = "auto") -> LiveRun:
        """A new run of ``diagram`` (the same wiring, other parameters) continued from
        ``checkpoint`` of this run: the same state at the same tick, the same records
        before it."""
        child = LiveRun(diagram, engine=engine)
        snap = dataclasses.replace(checkpoint.snapshot, run=child.run._token)
        child.run.restore(snap)
        child._prefix = checkpoint.prefix
        return child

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
            "engine": getattr(self.run, "engine", "?"),
            "compute_s": self.compute_s,
            "setup_s": float(getattr(self.run, "setup_time", 0.0)),
            "error": self.failure,
        }
