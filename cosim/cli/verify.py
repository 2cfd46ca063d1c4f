"""``cosim verify ik|dynamics``: random-configuration consistency checks of the arm model."""

from __future__ import annotations

import argparse
from pathlib import Path

from cosim.cli._args import count
from cosim.cli._paths import output_dir, output_files

_EPILOG_IK = """example:
  cosim verify ik --samples 10000 --seed 1 --out out/verify-ik
"""
_EPILOG_DYN = """example:
  cosim verify dynamics --samples 200 --seed 1
"""


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    parser = sub.add_parser(
        "verify",
        help="random-configuration consistency checks (ik, dynamics)",
        description="Random-configuration consistency checks of the arm model.",
        epilog="examples:\n  cosim verify ik --samples 10000 --seed 1 --out out/verify-ik\n"
        "  cosim verify dynamics --samples 500 --arm ur5e_motors\n",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    checks = parser.add_subparsers(dest="check", metavar="CHECK", required=True,
                                   parser_class=type(parser))  # fmt: skip
    ik = checks.add_parser(
        "ik",
        help="FK -> IK (closed form and numerical) -> FK on random configurations",
        description="Draw N seeded random configurations, FK, IK back (closed form and "
        "numerical), FK again; print error statistics and success rates; save the error "
        "histogram and an IK convergence plot.",
        epilog=_EPILOG_IK,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    _common(ik, default_samples=1000)
    ik.add_argument("--out", type=Path, default=Path("out/verify-ik"),
                    help="directory for the PNG figures (default: %(default)s)")  # fmt: skip
    ik.set_defaults(func=_run_ik)

    dyn = checks.add_parser(
        "dynamics",
        help="dynamics identities on random states (symmetry, skew, inverse/forward, energy)",
        description="Check the dynamics identities on random states and print them as a table.",
        epilog=_EPILOG_DYN,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    _common(dyn, default_samples=200)
    dyn.set_defaults(func=_run_dynamics)


def _common(parser: argparse.ArgumentParser, *, default_samples: int) -> None:
    parser.add_argument("--arm", default="ur5e",
                        help="arm file or shipped arm name (default: %(default)s)")  # fmt: skip
    parser.add_argument("--samples", type=count, default=default_samples,
                        help="number of random configurations (default: %(default)s)")  # fmt: skip
    parser.add_argument("--seed", type=int, default=0,
                        help="seed of the random draw (default: %(default)s)")  # fmt: skip


# The arguments are judged before numba is imported (the arm file and the output paths
# need numpy only), so that a mistyped --arm or --out answers at once.


def _run_ik(args: argparse.Namespace) -> int:
    from cosim.robot.model import load_arm_model
    from cosim.verify.ik import FIGURES

    model = load_arm_model(args.arm)
    out = output_dir(args.out)  # before the draw, so a bad --out costs nothing
    output_files(out, FIGURES)  # and nothing in the way of a figure
    from cosim.figures.kinematics import ik_report_figures
    from cosim.robot.arm import Arm
    from cosim.verify.ik import verify_ik

    arm = Arm(model)
    report = ik_report_figures(arm, verify_ik(arm, samples=args.samples, seed=args.seed), out)
    print(report.table())
    return 0 if report.passed else 1


def _run_dynamics(args: argparse.Namespace) -> int:
    from cosim.robot.model import load_arm_model

    model = load_arm_model(args.arm)
    from cosim.robot.arm import Arm
    from cosim.verify.dynamics import verify_dynamics

    report = verify_dynamics(Arm(model), samples=args.samples, seed=args.seed)
    print(report.table())
    return 0 if report.passed else 1
