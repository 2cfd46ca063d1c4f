"""The numba primitives every chain algorithm (FK, Jacobian, RNEA, ...) is built from.

A joint's local transform is ``joint_pre @ Rz(theta) @ joint_post`` (see
:mod:`cosim.robot.model`); a chain is the product of the local transforms. All are
written out on 4x4 rigid transforms (bottom row ``[0, 0, 0, 1]``, never read or
multiplied) because numpy's ``@`` on 4x4 arrays costs more than the arithmetic.

:func:`joint_local` and :func:`rigid_mul` build ``T_link[i]`` one joint at a time (frames,
RNEA); :func:`rot_z_right` with :func:`rigid_mul` runs the product in the fused order
``pre[0] Rz(q0) (post[0] pre[1]) Rz(q1) ... Rz(q[n-1]) post[n-1]`` with the constant
links precomputed (FK, Jacobian: about half the arithmetic per joint).
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray

Array = NDArray[np.float64]


@njit(cache=True, fastmath=False)
def joint_local(pre: Array, theta: float, post: Array, out: Array) -> None:
    """``out = pre @ Rz(theta) @ post`` for rigid 4x4 transforms."""
    c = np.cos(theta)
    s = np.sin(theta)
    # A = pre @ Rz(theta): only the first two columns of pre mix
    a00 = c * pre[0, 0] + s * pre[0, 1]
    a01 = -s * pre[0, 0] + c * pre[0, 1]
    a10 = c * pre[1, 0] + s * pre[1, 1]
    a11 = -s * pre[1, 0] + c * pre[1, 1]
    a20 = c * pre[2, 0] + s * pre[2, 1]
    a21 = -s * pre[2, 0] + c * pre[2, 1]
    a02 = pre[0, 2]
    a12 = pre[1, 2]
    a22 = pre[2, 2]
    for i in range(3):
        if i == 0:
            r0, r1, r2, t = a00, a01, a02, pre[0, 3]
        elif i == 1:
            r0, r1, r2, t = a10, a11, a12, pre[1, 3]
        else:
            r0, r1, r2, t = a20, a21, a22, pre[2, 3]
        for j in range(3):
            out[i, j] = r0 * post[0, j] + r1 * post[1, j] + r2 * post[2, j]
        out[i, 3] = r0 * post[0, 3] + r1 * post[1, 3] + r2 * post[2, 3] + t
    out[3, 0] = 0.0
    out[3, 1] = 0.0
    out[3, 2] = 0.0
    out[3, 3] = 1.0


@njit(cache=True, fastmath=False)
def rigid_mul(A: Array, B: Array, out: Array) -> None:
    """``out = A @ B`` for rigid 4x4 transforms; ``out`` must not alias ``A`` or ``B``."""
    for i in range(3):
        a0 = A[i, 0]
        a1 = A[i, 1]
        a2 = A[i, 2]
        for j in range(3):
            out[i, j] = a0 * B[0, j] + a1 * B[1, j] + a2 * B[2, j]
        out[i, 3] = a0 * B[0, 3] + a1 * B[1, 3] + a2 * B[2, 3] + A[i, 3]
    out[3, 0] = 0.0
    out[3, 1] = 0.0
    out[3, 2] = 0.0
    out[3, 3] = 1.0


@njit(cache=True, fastmath=False)
def rot_z_right(A: Array, theta: float) -> None:
    """``A = A @ Rz(theta)`` in place: only the first two columns of ``A`` mix."""
    c = np.cos(theta)
    s = np.sin(theta)
    for i in range(3):
        a0 = A[i, 0]
        a1 = A[i, 1]
        A[i, 0] = c * a0 + s * a1
        A[i, 1] = c * a1 - s * a0
