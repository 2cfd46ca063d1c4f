"""`Arm`: the public face of an arm model — kinematics, inverse kinematics and dynamics.

An Arm wraps an immutable :class:`~cosim.robot.model.ArmModel` and exposes the algorithms
of :mod:`cosim.robot.kinematics`, :mod:`cosim.robot.ik` and :mod:`cosim.robot.dynamics`
as methods. The methods validate their arguments (shape, finiteness) and call the free
functions, which only compute.
"""

from __future__ import annotations

from pathlib import Path

from cosim.robot.model import ArmModel, Payload, load_arm_model


class Arm:
    """A serial arm: ``Arm.load("models/arms/ur5e.toml")`` or ``Arm.load("ur5e")``."""

    __slots__ = ("model",)

    def __init__(self, model: ArmModel):
        self.model = model

    @classmethod
    def load(cls, path: str | Path) -> Arm:
        """Read an arm file (standard or modified D-H); see :mod:`cosim.robot.model`."""
        return cls(load_arm_model(path))

    @property
    def n(self) -> int:
        """Number of joints."""
        return self.model.n

    def with_payload(self, payload: Payload | None) -> Arm:
        """A new Arm whose model carries ``payload`` at the flange (``None``: no payload)."""
        return Arm(self.model.with_payload(payload))

    def __repr__(self) -> str:
        return f"Arm({self.model.name!r}, {self.model.convention} D-H, {self.n} joints)"

    # ------------------------------------------------------------------ kinematics

    # ------------------------------------------------------------------ dynamics
