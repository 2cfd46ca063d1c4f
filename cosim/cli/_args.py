"""What the commands share besides their output paths: argument types and the
progress bar."""

from __future__ import annotations

import argparse
import math
import sys
import time
from typing import TextIO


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


class ProgressBar:
    """A one-line progress bar on stderr, shown only once the work has taken ``delay``
    seconds; one line per 10 % when stderr is not a terminal (a log file)."""

    unit = "tick"

    def __init__(self, stream: TextIO | None = None, delay: float = 2.0):
        # sys.stderr now, not at import: a caller may have replaced it since
        self.stream = stream if stream is not None else sys.stderr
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

    def close(self) -> None:
        if self.shown and self.stream.isatty():
            self.stream.write("\n")
            self.stream.flush()
