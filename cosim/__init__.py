"""cosim: model a 6-DOF arm and co-simulate it as a block diagram of co-simulation units.

The names users rely on (docs/design.md, "Public names") are importable from here;
they are loaded on first use so that ``import cosim`` stays cheap.
"""

from __future__ import annotations

from importlib import import_module
from typing import Any

from cosim.errors import (
    ConfigError,
    CosimError,
    DiagramError,
    InputError,
    SimulationError,
)

try:  # one source of truth: the installed distribution's metadata (pyproject.toml)
    from importlib.metadata import PackageNotFoundError, version

    __version__ = version("armcosim")
except PackageNotFoundError:  # running from a source tree that was never installed
    __version__ = "0.0.0+unknown"

_LAZY = {
    "Arm": "cosim.robot.arm",
    "ArmModel": "cosim.robot.model",
    "Payload": "cosim.robot.model",
    "simulate": "cosim.core.master",
    "Run": "cosim.core.master",
    "Batch": "cosim.core.batch",
    "Results": "cosim.core.results",
    "Diagram": "cosim.core.diagram",
    "Block": "cosim.core.block",
    "load_diagram": "cosim.config.files",
}

__all__ = [
    "ConfigError",
    "CosimError",
    "DiagramError",
    "InputError",
    "SimulationError",
    "__version__",
    *_LAZY,
]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        value = getattr(import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'cosim' has no attribute {name!r}")
