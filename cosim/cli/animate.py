"""``cosim animate RESULTS -o FILE``: the arm following a run, as a gif or mp4."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from cosim.cli._paths import OutputPathError
from cosim.cli.diagram import output_file

_EPILOG = """examples:
  cosim animate out/arm_quintic.npz -o out/arm.gif
  cosim animate out/arm_quintic.npz -o arm.mp4 --fps 30 --signal arm.q --reference planner.q
  cosim animate run.npz -o arm.gif --arm models/arms/ur5e_mdh.toml

The joint signal (--signal, default arm.q) must have one channel per joint of the arm.
The reference TCP path is FK of --reference (default: planner.q when it was recorded).
One frame per 1/fps of simulated time, at most 600 (a longer run becomes a time-lapse).
mp4 needs ffmpeg on the PATH; gif is written by pillow.
"""

#: The reference drawn when --reference is not given and it was recorded.
DEFAULT_REFERENCE = "planner.q"


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "animate",
        help="animate the arm following a run (gif, mp4)",
        description="Animate the arm following a run's joint signal, with the reference TCP path.",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("results", type=Path, metavar="RESULTS",
                   help="results file of 'cosim run' (.npz, .csv, .mat)")  # fmt: skip
    p.add_argument("-o", "--output", type=Path, required=True, metavar="FILE",
                   help="the animation: .gif or .mp4")  # fmt: skip
    p.add_argument("--arm", default="ur5e",
                   help="arm file or shipped arm name (default: %(default)s)")  # fmt: skip
    p.add_argument("--signal", default="arm.q",
                   help="joint angles to animate (default: %(default)s)")  # fmt: skip
    p.add_argument("--reference", default=None,
                   help=f"reference joint angles whose TCP path is drawn (default: "
                   f"{DEFAULT_REFERENCE} when recorded)")  # fmt: skip
    p.add_argument("--fps", type=_fps, default=20.0,
                   help="frames per second of simulated time (default: %(default)g)")  # fmt: skip
    p.add_argument("--dpi", type=int, default=100,
                   help="resolution (default: %(default)s: 800 px wide)")  # fmt: skip
    p.set_defaults(func=main)


def _fps(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be finite and > 0, got {text}")
    return value


def main(args: argparse.Namespace) -> int:
    from cosim.core.results import Results
    from cosim.figures.animation import arm_animation, save_animation, writer_for
    from cosim.robot.arm import Arm

    if args.dpi < 1:
        raise OutputPathError(f"--dpi: must be >= 1, got {args.dpi}")
    path = output_file(args.output, (".gif", ".mp4"))
    writer_for(path)  # mp4 without ffmpeg: one line, before any work
    results = Results.load(args.results)
    arm = Arm.load(args.arm)
    reference = args.reference
    if reference is None and DEFAULT_REFERENCE in results:
        reference = DEFAULT_REFERENCE
    anim = arm_animation(arm, results, args.signal, reference, fps=args.fps)
    save_animation(anim, path, dpi=args.dpi)
    lapse = anim.motion.time_lapse
    note = f", time-lapse x{lapse:.3g}" if lapse > 1 else ""
    ref = f", reference {reference}" if reference else ""
    print(f"wrote {path}  ({anim.frames} frames at {args.fps:g} fps{note}; {args.signal}{ref})")
    return 0
