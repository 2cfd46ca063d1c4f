"""Whether this process can be forked whole: the one check behind every fork cosim makes
(the compile helpers, the drawing process, the figure and sweep pools, isolated FMUs).

A fork copies only the calling thread, and every lock as it is: a lock another thread
held stays held in the child forever. Python's threads are listed by :mod:`threading`;
numba's parallel worker threads (started by the first ``parallel=True`` kernel) are
native, and are found by asking numba whether its threading layer is up -- without
importing numba where nothing has.
"""

from __future__ import annotations

import sys
import threading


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
