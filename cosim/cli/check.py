"""``cosim check DIAGRAM``: validate a diagram file and print its execution order."""

from __future__ import annotations

import argparse

from cosim.cli.run import add_diagram_arguments, check_options, overrides

_EPILOG = """example:
  cosim check models/diagrams/servo_tf.toml --set ctl.num=[4,20]
"""


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "check",
        help="validate a diagram file and print the execution order",
        description="Validate a diagram file without running it: keys, block types and "
        "parameters, wiring, widths, units, algebraic loops, run settings and recorded "
        "signals; print the blocks in execution order with their ports.",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_diagram_arguments(p)
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from cosim.config import load_diagram

    diagram = load_diagram(args.diagram, overrides(args))
    check_options(diagram, args)  # settings, recorded signals and memory too, as run would
    print(diagram.describe(args.scheme))
    for block in diagram.blocks.values():  # inputs a block runs without (an FMU's)
        for port, kept in getattr(block, "unconnected_inputs", {}).items():
            print(f"unconnected input {block.name}.{port} keeps its start value: {kept}")
    print(f"ok: {args.diagram} is valid")
    return 0
