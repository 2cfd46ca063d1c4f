"""FMUs written in C for cosim, their builder and model-description inspection.

* :func:`build` / :func:`build_all` compile ``fmus/<name>`` into ``.fmu`` archives
  (FMI 2.0 or 3.0) with the system C compiler (:mod:`cosim.fmu.build`);
* :func:`describe` reads any FMU's model description through fmpy into a pure-data
  :class:`FmuDescription` (variables, capabilities, output dependencies) and a text
  report (:mod:`cosim.fmu.describe`);
* :func:`validate` is fmpy's validation of an FMU;
* :mod:`cosim.fmu.export` writes a ServoPlant or ArmDynamics block as a native FMU
  (``cosim fmu export``: C generated from the block's parameters, CS and ME);
* :mod:`cosim.fmu.capi` calls an FMI 2.0 binary's C functions through ctypes function
  pointers with plain argument types, which numba can call in nopython mode.

fmpy is imported only inside the functions that use it.
"""

from __future__ import annotations

from cosim.fmu.build import (
    BuildError,
    BuildWarning,
    available,
    build,
    build_all,
    default_out_dir,
    fmu_path,
    fmu_sources,
)
from cosim.fmu.describe import Capabilities, FmuDescription, Variable, describe, validate

__all__ = [
    "BuildError",
    "BuildWarning",
    "Capabilities",
    "FmuDescription",
    "Variable",
    "available",
    "build",
    "build_all",
    "default_out_dir",
    "describe",
    "fmu_path",
    "fmu_sources",
    "validate",
]
