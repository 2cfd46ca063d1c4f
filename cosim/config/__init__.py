"""Diagram files (TOML, SSP) -> typed, validated specs -> :class:`~cosim.core.diagram.Diagram`."""

from cosim.config.files import load_diagram
from cosim.config.loader import (
    BlockSpec,
    DiagramSpec,
    apply_overrides,
    build_diagram,
    loads_diagram,
    parse_diagram,
    parse_override,
)

__all__ = [
    "BlockSpec",
    "DiagramSpec",
    "apply_overrides",
    "build_diagram",
    "load_diagram",
    "loads_diagram",
    "parse_diagram",
    "parse_override",
]
