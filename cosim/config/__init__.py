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
from cosim.fmu import export as _export

# a diagram that names an FMU exported from another diagram's block (fmus/<name>/export.toml)
# builds it on demand; the exporter (cosim.fmu, a lower layer) reads that diagram through
# this loader
_export.use_diagram_loader(load_diagram)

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
