"""Arm models, kinematics, inverse kinematics, dynamics and trajectories (numpy, numba)."""

from cosim.robot.arm import Arm
from cosim.robot.model import ArmModel, Payload, load_arm_model

__all__ = ["Arm", "ArmModel", "Payload", "load_arm_model"]
