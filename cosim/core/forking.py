"""The processes this one may start: the cores it may use (:func:`cores`), and whether it
can be forked whole (:func:`alone`), the one check behind every fork cosim makes (the
compile helpers, the drawing process, the figure and sweep pools, isolated FMUs). Light
on purpose (no numpy, no numba): the drawing process and the test session's controller
import it.

A fork copies only the calling thread, and every lock as it is: a lock another thread
held stays held in the child forever. Python's threads are listed by :mod:`threading`;
numba's parallel worker threads (started by the first ``parallel=True`` kernel) are
native, and are found by asking numba whether its threading layer is up -- without
importing numba where nothing has.
"""

from __future__ import annotations

import os
import sys
import threading


def cores() -> int:
    """The cores this process may run on (its CPU affinity where the platform has one)."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # no affinity on macOS
        return os.cpu_count() or 1


def alone() -> bool:
    """Whether no other thread runs in this process: no other Python thread, and no
    numba worker threads."""
    if threading.active_count() != 1:
        return False
    if "numba" in sys.modules:
        import numba

        try:
            numba.threading_layer()
        except ValueError:  # "Threading layer is not initialized": no worker threads
            return True
        return False
    return True
