"""Any diagram file, chosen by its suffix: a TOML diagram (:mod:`cosim.config.loader`) or
an SSP 1.0 system of FMUs (:mod:`cosim.config.ssp`).

This sits above both: the SSP reader makes the loader's specs and builds them with the
loader's builder, so the loader does not know of it (no import cycle).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from cosim.config import loader

if TYPE_CHECKING:
    from cosim.core.diagram import Diagram

#: the suffixes of SSP files: an ``.ssp`` archive, a bare ``.ssd`` system structure
SSP_SUFFIXES = (".ssp", ".ssd")


def load_diagram(path: str | Path, overrides: Mapping[str, Any] | None = None) -> Diagram:
    """Read a diagram file, apply ``overrides`` and build it (checked, not yet run).

    A ``.ssp`` archive or ``.ssd`` file is an SSP 1.0 system of FMUs
    (:func:`cosim.config.ssp.load_ssp`); any other file a TOML diagram
    (:func:`cosim.config.loader.load_diagram`).

    >>> d = load_diagram("models/diagrams/servo_tf.toml", overrides={"ctl.num": [2.0, 10.0]})
    """
    p = Path(path)
    if p.suffix.lower() in SSP_SUFFIXES:
        from cosim.config.ssp import load_ssp  # lxml and the FMU reader: only for SSP

        return load_ssp(p, overrides)
    return loader.load_diagram(p, overrides)
