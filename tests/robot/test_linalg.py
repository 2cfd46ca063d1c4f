"""The one Cholesky solver of the kernels (cosim.robot._linalg), against numpy."""

from __future__ import annotations

import numpy as np
from numba import njit

from cosim.robot import _dyn_kernels, ik
from cosim.robot._linalg import cholesky_solve


@njit
def _solve(A: np.ndarray, b: np.ndarray, x: np.ndarray) -> bool:
    return cholesky_solve(A, b, x)


def test_cholesky_solve_matches_numpy_on_random_spd_systems() -> None:
    rng = np.random.default_rng(0)
    for n in (1, 2, 6, 9):
        for _ in range(20):
            B = rng.normal(size=(n, n))
            A = B @ B.T + 1e-3 * np.eye(n)
            b = rng.normal(size=n)
            x = np.empty(n)
            assert _solve(A.copy(), b, x)
            np.testing.assert_allclose(A @ x, b, rtol=0, atol=1e-9 * np.abs(b).max())
            np.testing.assert_allclose(x, np.linalg.solve(A, b), rtol=1e-8)
            y = b.copy()
            assert _solve(A.copy(), y, y)  # in place: x may alias b
            np.testing.assert_array_equal(y, x)


def test_cholesky_solve_refuses_what_is_not_positive_definite() -> None:
    x = np.empty(2)
    assert not _solve(np.array([[1.0, 2.0], [2.0, 1.0]]), np.ones(2), x)  # indefinite
    assert not _solve(np.zeros((2, 2)), np.ones(2), x)
    assert not _solve(np.array([[np.nan, 0.0], [0.0, 1.0]]), np.ones(2), x)


def test_ik_and_dynamics_share_the_solver() -> None:
    assert ik.cholesky_solve is cholesky_solve
    assert _dyn_kernels.cholesky_solve is cholesky_solve
