"""``cosim fmu build|info|validate|export``: build the C FMUs of fmus/, describe and validate
FMUs, export a block as an FMU (:mod:`cosim.cli._fmu_export`)."""

from __future__ import annotations

import argparse
from pathlib import Path

_EPILOG = """examples:
  cosim fmu build                      # every FMU of fmus/ into fmus/build (FMI 2.0)
  cosim fmu build servo --fmi 3        # fmus/build/servo_fmi3.fmu
  cosim fmu info fmus/build/servo.fmu
  cosim fmu validate fmus/build/servo.fmu
"""
_EPILOG_BUILD = """examples:
  cosim fmu build
  cosim fmu build servo feedthrough --out out/fmus
  cosim fmu build servo --fmi 3 --force
"""
_EPILOG_INFO = """example:
  cosim fmu info fmus/build/servo.fmu
"""
_EPILOG_VALIDATE = """example:
  cosim fmu validate fmus/build/servo.fmu      # exit 0: no problem, 1: problems, 2: not an FMU
"""


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    parser = sub.add_parser(
        "fmu",
        help="build the C FMUs of fmus/, describe and validate FMUs",
        description="Build the FMUs written in C (fmus/), show what an FMU declares, "
        "validate an FMU with fmpy.",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    actions = parser.add_subparsers(
        dest="action", metavar="ACTION", required=True, parser_class=type(parser)
    )
    build = actions.add_parser(
        "build",
        help="compile fmus/<NAME> into .fmu archives with the system C compiler",
        description="Compile fmus/<NAME> (every FMU when no NAME is given) with the system C "
        "compiler and zip it with its model description and sources into <NAME>.fmu "
        "(FMI 2.0) or <NAME>_fmi3.fmu. Up-to-date archives are kept.",
        epilog=_EPILOG_BUILD,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    build.add_argument(
        "names", nargs="*", metavar="NAME", help="FMU names (folders of fmus/); default: all"
    )
    build.add_argument(
        "--fmi", type=int, choices=(2, 3), default=2, help="FMI version (default: %(default)s)"
    )
    build.add_argument(
        "--out", type=Path, default=None, help="output directory (default: fmus/build)"
    )
    build.add_argument(
        "--force", action="store_true", help="rebuild even when the archive is up to date"
    )
    build.set_defaults(func=_build)

    info = actions.add_parser(
        "info",
        help="variables, causality, units, capabilities and dependencies of an FMU",
        description="Print what an FMU declares: FMI version, GUID, platforms, capabilities, "
        "every variable (causality, variability, type, start, unit) and the direct "
        "dependencies of its outputs.",
        epilog=_EPILOG_INFO,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    info.add_argument("path", type=Path, metavar="PATH", help="an .fmu file")
    info.set_defaults(func=_info)

    validate = actions.add_parser(
        "validate",
        help="fmpy's validation of an FMU (exit 1 when it finds problems)",
        description="Validate an FMU with fmpy (XML schema, variable names, ModelStructure, "
        "start values, causality and variability, units) and print every problem. Exit "
        "code 0: no problem, 1: problems, 2: not an FMU.",
        epilog=_EPILOG_VALIDATE,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    validate.add_argument("path", type=Path, metavar="PATH", help="an .fmu file")
    validate.set_defaults(func=_validate)

    from cosim.cli import _fmu_export

    _fmu_export.register(actions)


def _build(args: argparse.Namespace) -> int:
    import warnings

    from cosim.fmu.build import build, fmu_path, resolve

    for name in resolve(args.names or None, args.fmi):  # every name checked first
        target = fmu_path(name, args.out, args.fmi)
        before = target.stat().st_mtime_ns if target.is_file() else None
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            path = build(name, args.out, args.fmi, force=args.force)
        for w in caught:
            print(f"cosim: warning: {w.message}")
        fresh = before is None or path.stat().st_mtime_ns != before
        print(f"{'built     ' if fresh else 'up to date'}  {path}")
    return 0


def _info(args: argparse.Namespace) -> int:
    from cosim.fmu.describe import describe

    print(describe(args.path).report())
    return 0


def _validate(args: argparse.Namespace) -> int:
    from cosim.fmu.describe import validate

    problems = validate(args.path)
    for problem in problems:
        print(f"{args.path}: {problem}")
    if problems:
        print(f"{args.path}: {len(problems)} problem{'s' if len(problems) > 1 else ''} found")
        return 1
    print(f"{args.path}: no problems found")
    return 0
