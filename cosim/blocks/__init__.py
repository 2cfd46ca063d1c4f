"""The standard block library and the registry of block type names.

Import a block from here (``from cosim.blocks import Gain``) or from its module; diagram
files name it by its type (:data:`BLOCK_TYPES`). A block class is imported from its module
when it is first named here (:data:`~cosim.blocks.registry.STANDARD_MODULES`), so that
``import cosim.blocks`` (which every block module does) costs nothing and a diagram
imports only the block modules it uses.
"""

from typing import Any

from cosim.blocks.registry import (
    BLOCK_TYPES,
    REQUIRED,
    STANDARD_MODULES,
    block_type,
    parameters_of_type,
)


def __getattr__(name: str) -> Any:
    """A standard block class, imported from its module on first use."""
    if name in STANDARD_MODULES:
        cls = BLOCK_TYPES[name]
        globals()[name] = cls
        return cls
    raise AttributeError(f"module 'cosim.blocks' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(__all__)


__all__ = [
    "BLOCK_TYPES",
    "FMU",
    "PID",
    "REQUIRED",
    "ArmDynamics",
    "CartesianLine",
    "Constant",
    "DeadZone",
    "Demux",
    "ForwardKinematics",
    "Gain",
    "Integrator",
    "InverseDynamics",
    "Mux",
    "Product",
    "Quantizer",
    "QuinticPlanner",
    "Ramp",
    "Recorder",
    "Saturation",
    "ServoPlant",
    "Sine",
    "StateSpace",
    "Step",
    "Sum",
    "Table",
    "TransferFunction",
    "UnitDelay",
    "ZeroOrderHold",
    "block_type",
    "parameters_of_type",
]
