"""The seeded configuration draw shared by ``cosim verify ik`` and ``cosim verify dynamics``."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from cosim.robot.model import ArmModel

Array = NDArray[np.float64]


def joint_configurations(model: ArmModel, rng: np.random.Generator, samples: int) -> Array:
    """``(samples, n)`` joint angles uniform within the joint limits, joint 3 (the elbow)
    within ±π, its physical range (the arm file allows ±2π), drawn from ``rng``."""
    lo, hi = model.q_min.copy(), model.q_max.copy()
    if model.n >= 3:
        lo[2], hi[2] = max(lo[2], -math.pi), min(hi[2], math.pi)
    return rng.uniform(lo, hi, size=(samples, model.n))
