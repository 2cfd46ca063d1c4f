"""``cosim figures``: draw the figure set (every registered figure, or a selection)."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from cosim.cli._args import count
from cosim.cli._paths import output_dir
from cosim.figures.style import DPI, FORMATS

_EPILOG = """examples:
  cosim figures
  cosim figures --out thesis/figures --format pdf
  cosim figures --only arm_poses ik_convergence --format svg

The figures (name: what it shows) are listed by --list. Every random draw is seeded
(--seed), so the set is the same on every run.
"""


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "figures",
        help="draw the figure set (poses, workspace, trajectories, IK)",
        description="Draw the figure set of the arm model and write one file per figure; "
        "prints each file and the time it took.",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--out", type=Path, default=Path("out/figures"),
                   help="output directory (default: %(default)s)")  # fmt: skip
    p.add_argument("--format", choices=FORMATS, default="png",
                   help="file format (default: %(default)s)")  # fmt: skip
    p.add_argument("--only", nargs="+", metavar="NAME", default=None,
                   help="draw only these figures (names: see --list)")  # fmt: skip
    p.add_argument("--arm", default="ur5e",
                   help="arm file or shipped arm name (default: %(default)s)")  # fmt: skip
    p.add_argument("--seed", type=int, default=0,
                   help="seed of every random draw (default: %(default)s)")  # fmt: skip
    p.add_argument("--dpi", type=count, default=DPI,
                   help="resolution of png files (default: %(default)s)")  # fmt: skip
    p.add_argument("--jobs", type=count, default=None, metavar="N",
                   help="draw on up to N processes, one per chain of figures that compile "
                   "the same kernels (default: one per core)")  # fmt: skip
    p.add_argument("--quick", action="store_true",
                   help="a tenth of the samples (a fast draft of the set)")  # fmt: skip
    p.add_argument("--list", action="store_true", help="list the figures and exit")
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from cosim.figures.registry import FIGURES, DrawnFigure, FigureContext, draw_figures, select

    if args.list:
        for m in FIGURES.values():
            print(f"{m.number:>2}  {m.name:<20} {m.description}")
        return 0
    makers = select(args.only)  # an unknown name costs one line, before any work
    from cosim.core.forking import cores
    from cosim.robot.arm import Arm

    arm = Arm.load(args.arm)
    out = output_dir(args.out)

    def report(item: DrawnFigure) -> None:
        print(f"wrote {item.path}  ({item.seconds:.2f} s)", flush=True)

    t0 = time.perf_counter()
    drawn = draw_figures(FigureContext(arm, seed=args.seed, quick=args.quick), out, args.format,
                         [m.name for m in makers], dpi=args.dpi, progress=report,
                         jobs=args.jobs or cores())  # fmt: skip
    print(f"{len(drawn)} figure{'s' if len(drawn) != 1 else ''} in "
          f"{time.perf_counter() - t0:.1f} s")  # fmt: skip
    return 0
