"""Small dense linear algebra for the numba kernels (one implementation of each solver).

Written out for the 6 x 6 (n x n) systems of the kinematics and dynamics kernels, where a
call into LAPACK costs more than the arithmetic. Inlined into the compiled callers.

* Cholesky ``A = L Lᵀ`` of a symmetric positive definite ``A``: :func:`cholesky_factor`,
  :func:`cholesky_solve` (the DLS step of :mod:`cosim.robot.ik`, ``M⁻¹`` of forward
  dynamics), and ``sqrt(det A) = Π L_ii`` for the manipulability of non-square
  Jacobians;
* LU with partial pivoting ``P A = L U``: :func:`lu_factor`, :func:`lu_solve` (the joint
  rates of a Cartesian line), and ``|det A| = Π |U_kk|`` (the manipulability of a square
  Jacobian).
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray

Array = NDArray[np.float64]


@njit(cache=True, inline="always")
def cholesky_factor(A: Array) -> bool:
    """``A = L Lᵀ`` in place: the lower triangle of ``A`` (n, n) becomes ``L`` (only the
    lower triangle is read). ``False`` when a pivot is not ``> 0``: ``A`` is not positive
    definite (or holds NaN); ``A`` is then partly overwritten."""
    n = A.shape[0]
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
    return True


@njit(cache=True, inline="always")
def cholesky_solve(A: Array, b: Array, x: Array) -> bool:
    """``x = A⁻¹ b`` for a symmetric positive definite ``A`` (n, n), by Cholesky.

    ``A`` is factored in place (:func:`cholesky_factor`), then ``L y = b`` and ``Lᵀ x = y``
    are solved by substitution; ``x`` may alias ``b`` (``b[i]`` is read before ``x[i]`` is
    written). Returns ``False`` (``x`` unspecified) when ``A`` is not positive definite.
    """
    if not cholesky_factor(A):
        return False
    n = b.shape[0]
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


@njit(cache=True, inline="always")
def lu_factor(A: Array, piv: NDArray[np.int64]) -> None:
    """``P A = L U`` in place by Gaussian elimination with partial pivoting: ``U`` on and
    above the diagonal of ``A`` (n, n), the multipliers of the unit-lower ``L`` below it,
    ``piv`` (n,) the row order (row ``i`` of ``P A`` is row ``piv[i]`` of ``A``).

    Never fails: a zero pivot column is skipped, leaving ``U_kk = 0`` (judge singularity
    from the ``U_kk``, as :func:`lu_solve`'s callers do).
    """
    n = A.shape[0]
    for i in range(n):
        piv[i] = i
    for k in range(n):
        p = k
        for i in range(k + 1, n):
            if abs(A[i, k]) > abs(A[p, k]):
                p = i
        if p != k:
            for j in range(n):
                A[k, j], A[p, j] = A[p, j], A[k, j]
            piv[k], piv[p] = piv[p], piv[k]
        if A[k, k] == 0.0:
            continue
        for i in range(k + 1, n):
            f = A[i, k] / A[k, k]
            A[i, k] = f
            for j in range(k + 1, n):
                A[i, j] -= f * A[k, j]


@njit(cache=True, inline="always")
def lu_solve(LU: Array, piv: NDArray[np.int64], b: Array, x: Array) -> None:
    """``x = A⁻¹ b`` from the factors of :func:`lu_factor` (every ``U_kk`` must be non-zero);
    ``x`` must not alias ``b``."""
    n = LU.shape[0]
    for i in range(n):
        acc = b[piv[i]]
        for j in range(i):
            acc -= LU[i, j] * x[j]
        x[i] = acc
    for i in range(n - 1, -1, -1):
        acc = x[i]
        for j in range(i + 1, n):
            acc -= LU[i, j] * x[j]
        x[i] = acc / LU[i, i]
