"""The master's own per-tick work, compiled: the finiteness check and the record."""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray


@njit(cache=True)
def check_and_record(
    sig: NDArray[np.float64],
    rec: NDArray[np.float64],
    m: int,
    cols: NDArray[np.intp],
    all_cols: bool,
    record: bool,
) -> int:
    """Check every signal is finite, then (if ``record``) write row ``m`` of ``rec``.

    Returns the number of rows written so far (``m`` or ``m + 1``), or ``-1 - j`` when
    column ``j`` is the first that is nan or inf (nothing is recorded then).
    """
    for j in range(sig.shape[0]):
        if not np.isfinite(sig[j]):
            return -1 - j
    if not record:
        return m
    if all_cols:
        for j in range(sig.shape[0]):
            rec[m, j] = sig[j]
    else:
        for j in range(cols.shape[0]):
            rec[m, j] = sig[cols[j]]
    return m + 1
