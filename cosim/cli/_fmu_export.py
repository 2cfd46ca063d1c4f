"""``cosim fmu export``: a ServoPlant or ArmDynamics block of a diagram as a native FMU."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

_EPILOG = """examples:
  cosim fmu export arm --diagram models/diagrams/arm_quintic.toml -o ur5e_arm.fmu
  cosim fmu export servo --diagram models/diagrams/arm_quintic.toml -o drives.fmu --fmi 3
  cosim fmu export --diagram models/diagrams/servo_step_rigid.toml -o servo.fmu   # whole diagram
"""


def register(actions: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add ``export`` to the ``cosim fmu`` actions."""
    export = actions.add_parser(
        "export",
        help="export a ServoPlant or ArmDynamics block as a native FMU (C, no Python)",
        description="Generate C from the block's parameters (and its arm file), compile it "
        "with the system C compiler and zip it into an FMU with Co-Simulation and Model "
        "Exchange, its model description and its sources. Without BLOCK the diagram is "
        "exported as a whole, which needs every block to have a C form (ServoPlant, "
        "ArmDynamics).",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    export.add_argument("block", nargs="?", metavar="BLOCK", help="the block's name")
    export.add_argument(
        "--diagram", type=Path, required=True, metavar="FILE", help="the diagram file"
    )
    export.add_argument(
        "-o",
        "--out",
        type=Path,
        required=True,
        metavar="NAME.fmu",
        help="the FMU to write (its stem is the model identifier)",
    )
    export.add_argument(
        "--fmi", type=int, choices=(2, 3), default=2, help="FMI version (default: %(default)s)"
    )
    export.set_defaults(func=_export)


def _export(args: argparse.Namespace) -> int:
    import cosim.config  # noqa: F401  (registers the diagram reader the exporter reads with)
    from cosim.fmu.export import export_diagram

    start = time.perf_counter()
    path = export_diagram(args.diagram, args.block, args.out, fmi_version=args.fmi)
    print(f"exported  {path}  (FMI {args.fmi}.0, {time.perf_counter() - start:.1f} s)")
    return 0
