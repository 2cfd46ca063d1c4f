"""What the commands share besides their output paths: argument types and the
progress bar."""

from __future__ import annotations

import argparse
import math
import sys
import time
from typing import Any, TextIO


def _at_least_one(text: str, wording: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(wording.format(text=text, value=value))
    return value


def positive_int(text: str) -> int:
    """An argparse type: an integer >= 1 ("must be an integer >= 1, got 0")."""
    return _at_least_one(text, "must be an integer >= 1, got {text}")


def count(text: str) -> int:
    """An argparse type: an integer >= 1, in the shorter wording of ``cosim figures`` and
    ``cosim verify`` ("must be >= 1, got 0")."""
    return _at_least_one(text, "must be >= 1, got {value}")


def positive_seconds(text: str) -> float:
    """An argparse type: a finite number of seconds > 0 ("must be seconds > 0, got -1")."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number of seconds: {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be seconds > 0, got {text}")
    return value


class ProgressBar:
    """A one-line progress bar on stderr, shown only once the work has taken ``delay``
    seconds; one line per 10 % when stderr is not a terminal (a log file)."""

    unit = "tick"
    #: how a run names it in an error (it is an observer of the run, cosim.core.observe)
    who, phase = "the progress bar", "progress"

    def __init__(self, stream: TextIO | None = None, delay: float = 2.0):
        # sys.stderr when called, not at import: a stream bound at import may be closed
        # by then (a test's captured stderr)
        self.stream = sys.stderr if stream is None else stream
        self.delay = delay
        self.start = time.perf_counter()
        self.shown = False
        self.last = -1
        self.anchor: tuple[int, float] | None = None  # (k, elapsed) of the first report

    def eta(self, k: int, n: int, elapsed: float) -> float:
        """Seconds left after ``k`` of ``n`` in ``elapsed`` seconds (inf: unknown), from
        the rate since the first report: the time before it (set-up, compiling the loop)
        is not the rate of the ticks."""
        if k >= n:
            return 0.0
        k0, e0 = self.anchor or (0, 0.0)
        if k <= k0 or elapsed <= e0:
            return math.inf
        return (elapsed - e0) * (n - k) / (k - k0)

    def __call__(self, k: int, n: int) -> None:
        elapsed = time.perf_counter() - self.start
        if self.anchor is None:
            self.anchor = (k, elapsed)
        if elapsed < self.delay or n == 0:
            return
        pct = int(100 * k / n)
        tty = self.stream.isatty()
        if not tty and pct < self.last + 10 and k < n:
            return
        self.last = pct
        bar = "#" * (pct // 4) + "." * (25 - pct // 4)
        eta = self.eta(k, n, elapsed)
        left = f"~{eta:.0f} s left" if math.isfinite(eta) else "?"
        line = f"[{bar}] {pct:3d}%  {self.unit} {k}/{n}  {elapsed:.1f} s elapsed, {left}"
        self.stream.write(("\r" + line) if tty else (line + "\n"))
        self.stream.flush()
        self.shown = True

    # as an observer of a run: once per chunk of ticks, closed at its end
    def on_chunk(self, run: Any, k0: int, k1: int, view: Any) -> None:
        self(min(k1, run.spec.n), run.spec.n)

    def on_end(self, run: Any, results: Any) -> None:
        self.close()

    def close(self) -> None:
        if self.shown and self.stream.isatty():
            self.stream.write("\n")
            self.stream.flush()
        self.shown = False


def add_plugin_argument(p: argparse.ArgumentParser) -> None:
    """``--plugin MODULE`` (repeatable): import a module of the user's block types before
    the diagram is read (:func:`cosim.blocks.registry.load_plugin`); ``cosim.cli.main``
    loads them. The user's explicit consent: a diagram file itself runs no code."""
    p.add_argument(
        "--plugin",
        action="append",
        default=[],
        metavar="MODULE",
        help="load block types from MODULE (a module on the Python path or a .py file that "
        "defines BLOCK_TYPES = {name: Block class}; repeatable)",
    )
