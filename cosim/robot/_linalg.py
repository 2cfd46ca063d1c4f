"""Small dense linear algebra for the numba kernels (one implementation of each solver).

Written out for the 6 x 6 (n x n) systems of the kinematics and dynamics kernels, where a
call into LAPACK costs more than the arithmetic. Inlined into the compiled callers.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray

Array = NDArray[np.float64]


@njit(cache=True, inline="always")
def cholesky_solve(A: Array, b: Array, x: Array) -> bool:
    """``x = A⁻¹ b`` for a symmetric positive definite ``A`` (n, n), by Cholesky.

    ``A = L Lᵀ`` is factored in place (the lower triangle of ``A`` is overwritten by
    ``L``; only the lower triangle is read), then ``L y = b`` and ``Lᵀ x = y`` are solved
    by substitution; ``x`` may alias ``b`` (``b[i]`` is read before ``x[i]`` is written).
    Returns ``False`` (``x`` unspecified) when a pivot is not
    ``> 0``: ``A`` is not positive definite (or holds NaN).
    """
    n = b.shape[0]
    for j in range(n):
        s = A[j, j]
        for k in range(j):
            s -= A[j, k] * A[j, k]
        if not s > 0.0:
            return False
        d = np.sqrt(s)
        A[j, j] = d
        for i in range(j + 1, n):
            s = A[i, j]
            for k in range(j):
                s -= A[i, k] * A[j, k]
            A[i, j] = s / d
    for i in range(n):  # L y = b
        s = b[i]
        for k in range(i):
            s -= A[i, k] * x[k]
        x[i] = s / A[i, i]
    for i in range(n - 1, -1, -1):  # Lᵀ x = y
        s = x[i]
        for k in range(i + 1, n):
            s -= A[k, i] * x[k]
        x[i] = s / A[i, i]
    return True
