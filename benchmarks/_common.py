"""Small timing helpers shared by the benchmark scripts (never imported by cosim or tests).

``measure(fn, repeats=, warmup=)`` runs ``fn()`` ``warmup`` times untimed, then
``repeats`` times under :func:`time.perf_counter` (wall clock) and
:func:`time.process_time` (CPU time of the process, all its threads), and returns a
:class:`Timing` (median, best, every sample, and every return value, so that a caller can
also take the median of something the run reports about itself). On a shared machine the
CPU time is the steadier of the two: it does not count the time the process waits for a
core. ``table(headers, rows)`` formats a plain-text
table; ``fmt_time`` prints a duration with a unit that suits it; ``per_tick_cpu(diagram,
repeats)`` is a warm compiled run's best CPU time per tick. Machines are noisy
(medians on 2 shared cores vary by ±30 %): compare numbers taken in one process run.

Use from a script in this folder with ``from _common import measure, table`` (the
script's folder is ``sys.path[0]`` when it is run as ``python benchmarks/NAME.py``).
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any


@dataclass(frozen=True)
class Timing:
    """Wall-clock samples of one measured callable [s]."""

    times: tuple[float, ...]
    results: tuple[Any, ...] = field(repr=False, default=())
    cpu: tuple[float, ...] = ()  # process CPU time of each sample [s]

    @property
    def median(self) -> float:
        """Median of the samples [s]."""
        return statistics.median(self.times)

    @property
    def best(self) -> float:
        """Fastest sample [s]."""
        return min(self.times)

    @property
    def cpu_median(self) -> float:
        """Median of the CPU-time samples [s] (nan if none were taken)."""
        return statistics.median(self.cpu) if self.cpu else float("nan")

    @property
    def n(self) -> int:
        """Number of samples."""
        return len(self.times)


def measure(fn: Callable[[], Any], *, repeats: int = 5, warmup: int = 1) -> Timing:
    """Time ``repeats`` calls of ``fn()`` after ``warmup`` untimed ones.

    Returns
    -------
    Timing
        ``times`` and ``cpu`` (repeats,) in seconds and the ``results`` of the timed calls.
    """
    if repeats < 1:
        raise ValueError(f"repeats must be >= 1, got {repeats!r}")
    for _ in range(warmup):
        fn()
    times, cpu, results = [], [], []
    for _ in range(repeats):
        c = time.process_time()
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
        cpu.append(time.process_time() - c)
        results.append(out)
    return Timing(tuple(times), tuple(results), tuple(cpu))


def median(values: Sequence[float]) -> float:
    """The median of ``values``."""
    return statistics.median(values)


def fmt_time(seconds: float) -> str:
    """``1.23 s``, ``45.6 ms``, ``789 µs`` or ``12.3 ns`` (three significant digits)."""
    a = abs(seconds)
    for scale, unit in ((1.0, "s"), (1e-3, "ms"), (1e-6, "µs")):
        if a >= scale:
            return f"{seconds / scale:.3g} {unit}"
    return f"{seconds / 1e-9:.3g} ns"


def table(headers: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    """A plain-text table: first column left-aligned, the others right-aligned."""
    cells = [[str(h) for h in headers], *[[str(c) for c in row] for row in rows]]
    widths = [max(len(r[i]) for r in cells) for i in range(len(headers))]

    def line(row: list[str]) -> str:
        parts = [row[0].ljust(widths[0])]
        parts += [c.rjust(w) for c, w in zip(row[1:], widths[1:], strict=True)]
        return "  ".join(parts).rstrip()

    rule = "  ".join("-" * w for w in widths)
    return "\n".join([line(cells[0]), rule, *(line(r) for r in cells[1:])])


def per_tick_cpu(diagram: Any, repeats: int) -> float:
    """Best CPU time per tick [s] of a warm compiled run's stepping of ``diagram`` (set-up
    excluded): its loop compiled or loaded by a first run, then ``repeats`` fresh runs."""
    from cosim.core.master import Run

    Run(diagram, engine="compiled").step().close()  # compile or load
    best = float("inf")
    for _ in range(repeats):
        run = Run(diagram, engine="compiled")
        t = time.process_time()
        run.step()
        best = min(best, (time.process_time() - t) / (run.spec.n + 1))
        run.close()
    return best
