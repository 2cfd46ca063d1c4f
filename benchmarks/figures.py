"""Figure benchmark: the time of every figure of ``cosim figures``, and its floors.

Run from the repository root (about a minute on 2 cores; never run by the tests)::

    python benchmarks/figures.py [--repeats 3]
    python benchmarks/figures.py --commands [--baseline /work/main]   # several minutes
    python benchmarks/figures.py --commands --only figures [--baseline /work/main]

Part 0 (``--commands``, only that part) -- the two commands as a new user runs them, in
fresh processes: ``cosim figures`` and ``cosim animate`` (161 frames of arm_quintic),
each in a fresh copy of ``cosim/`` and ``models/`` without any ``__pycache__`` (numba's
cache files live there) with an empty ``HOME`` (matplotlib's font cache is built again)
and ``COSIM_CACHE_DIR``: the first run is cold, the second warm (the caches the first
one wrote). Each row gives the process's wall and CPU time (user + system, children
included: the figures' worker processes too; on a shared machine judge by CPU), and
for ``cosim figures`` the time of every figure as the command prints it (a worker's wall
time). ``--baseline TREE`` measures another checkout (say the main branch) the same way,
back to back, and prints the ratios. Targets (issue 19): figures <= 40 s, animate <= 10 s.

Part 1 -- each registered figure at full sample counts: drawing (the computation and
the artists, ``maker(context)``) and writing a 150 dpi PNG (matplotlib lays the figure
out and renders it only then), medians over the repeats
after one warm-up (numba kernels compiled or loaded from their cache, fonts loaded),
and the whole set as ``cosim figures`` runs it once, cold in this process.

Part 2 -- the floors the figures sit on: an empty 2D and an empty 3D axes of the same
page size written as PNG (what matplotlib alone costs), each shipped diagram drawn and
written by ``cosim diagram``, and one frame of ``cosim animate`` (drawn and grabbed by
pillow at 80 dpi).

Target (issue 13): the whole set <= 60 s on this machine. Every time printed is a median
in this one process; machines are noisy (±30 %).
"""

from __future__ import annotations

import argparse
import io
import os
import re
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from _common import Timing, fmt_time, measure, table

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import matplotlib  # noqa: E402

matplotlib.use("Agg")

from cosim.config import load_diagram  # noqa: E402
from cosim.core.results import Results  # noqa: E402
from cosim.figures import style  # noqa: E402
from cosim.figures.animation import arm_animation  # noqa: E402
from cosim.figures.diagram import diagram_figure  # noqa: E402
from cosim.figures.registry import FIGURES, FigureContext, draw_figures  # noqa: E402
from cosim.robot import Arm  # noqa: E402
from cosim.robot.trajectory import quintic  # noqa: E402


def _png(fig: object) -> None:
    buf = io.BytesIO()
    with matplotlib.rc_context(style.rc()):
        fig.savefig(buf, format="png", dpi=style.DPI)  # type: ignore[attr-defined]


@style.styled
def _empty(projection: str | None) -> object:
    fig = style.figure(style.TEXT_WIDTH, style.HEIGHT)
    fig.add_subplot(projection=projection)
    return fig


def _draw_and_write(make: Callable[[], object], repeats: int, warmup: int = 1) -> tuple[
    Timing, Timing
]:  # fmt: skip
    """Medians of drawing ``make()`` and of writing the last figure drawn as PNG."""
    figs: list[object] = []
    draw = measure(lambda: figs.append(make()), repeats=repeats, warmup=warmup)
    save = measure(lambda: _png(figs[-1]), repeats=repeats, warmup=0)
    return draw, save


def _fresh_copy(tree: Path, dest: Path) -> None:
    """``cosim/`` and ``models/`` of ``tree``, without compiled files of any kind."""
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "*.nbi", "*.nbc")
    for part in ("cosim", "models"):
        shutil.copytree(tree / part, dest / part, ignore=ignore)


def _command(tree: Path, home: Path, argv: list[str]) -> tuple[float, float, str]:
    """Wall and CPU time (children included) of ``python -m cosim ARGV`` in ``tree``
    with ``home`` as HOME and cache, and its output."""
    env = {k: v for k, v in os.environ.items()
           if k not in ("NUMBA_CACHE_DIR", "XDG_CACHE_HOME", "MPLCONFIGDIR")}  # fmt: skip
    env.update(HOME=str(home), COSIM_CACHE_DIR=str(home / "cosim-cache"), PYTHONPATH=str(tree))
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    out = subprocess.run([sys.executable, "-m", "cosim", *argv], cwd=tree, env=env,
                         capture_output=True, text=True)  # fmt: skip
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if out.returncode != 0:
        raise SystemExit(f"cosim {' '.join(argv)} failed ({out.returncode}) in {tree}:\n"
                         f"{out.stdout}\n{out.stderr}")  # fmt: skip
    cpu = after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime
    return wall, cpu, out.stdout


_WROTE = re.compile(r"^wrote .*?([A-Za-z0-9_]+)\.png\s+\(([0-9.]+) s\)", re.M)


def commands(trees: dict[str, Path], whats: tuple[str, ...] = ("figures", "animate")) -> None:
    """Part 0: ``cosim figures`` and ``cosim animate`` (or one of them), cold then warm,
    per tree."""
    print(f"Part 0: the commands in fresh copies with empty caches; {os.cpu_count()} cores, "
          f"load average {os.getloadavg()[0]:.2f}")  # fmt: skip
    rows, split, totals = [], {}, {}
    with tempfile.TemporaryDirectory(prefix="cosim-figures-") as tmp_:
        tmp = Path(tmp_)
        # the run animated, made once by this tree in a cache of its own
        run_home = tmp / "run"
        run_home.mkdir()
        if "animate" in whats:
            _command(ROOT, run_home, ["run", str(ROOT / "models/diagrams/arm_quintic.toml"),
                                      "--no-plot", "--out", str(run_home)])  # fmt: skip
        npz = run_home / "arm_quintic.npz"
        for label, tree in trees.items():
            for what in whats:
                work = tmp / f"{label}-{what}"
                clone, home = work / "clone", work / "home"
                home.mkdir(parents=True)
                _fresh_copy(tree, clone)
                if what == "figures":
                    argv = ["figures", "--out", str(home / "figures")]
                else:
                    argv = ["animate", str(npz), "-o", str(home / "arm.gif")]
                for state in ("cold", "warm"):
                    wall, cpu, out = _command(clone, home, argv)
                    totals[label, what, state] = (wall, cpu)
                    rows.append([label, f"cosim {what}", state, f"{wall:.1f} s", f"{cpu:.1f} s"])
                    print(f"  {label}: cosim {what} {state}: {wall:.1f} s wall, {cpu:.1f} s CPU "
                          f"(load average {os.getloadavg()[0]:.1f})", flush=True)  # fmt: skip
                    if what == "figures":
                        split[label, state] = {m[1]: float(m[2]) for m in _WROTE.finditer(out)}
                shutil.rmtree(work, ignore_errors=True)
    print(table(["tree", "command", "caches", "wall", "CPU"], rows))
    labels = list(trees)
    if len(labels) == 2:
        a, b = labels
        print(f"\nratios {a} / {b} (CPU; wall in brackets):")
        for what in whats:
            for state in ("cold", "warm"):
                wa, ca = totals[a, what, state]
                wb, cb = totals[b, what, state]
                print(f"  cosim {what:<8} {state}: {ca / cb:.2f} ({wa / wb:.2f})")
    if "figures" not in whats:
        return
    names = list(FIGURES)
    heads = [f"{label} {state}" for label in labels for state in ("cold", "warm")]
    body = [[n, *(f"{split[label, state].get(n, float('nan')):.2f} s" for label in labels
                  for state in ("cold", "warm"))] for n in names]  # fmt: skip
    print("\nper figure, as `cosim figures` prints it (drawing + writing, a worker's wall time):")
    print(table(["figure", *heads], body))
    print("targets (issue 19): cosim figures <= 40 s, cosim animate (161 frames) <= 10 s")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument(
        "--commands",
        action="store_true",
        help="part 0 only: the two commands, cold and warm, in fresh copies",
    )
    parser.add_argument(
        "--baseline",
        type=Path,
        default=None,
        metavar="TREE",
        help="with --commands: also measure this checkout (e.g. /work/main)",
    )
    parser.add_argument(
        "--only",
        choices=("figures", "animate"),
        default=None,
        help="with --commands: measure only this command",
    )
    args = parser.parse_args()
    if args.commands:
        trees = {"this tree": ROOT}
        if args.baseline is not None:
            trees["baseline"] = args.baseline.resolve()
        commands(trees, (args.only,) if args.only else ("figures", "animate"))
        return
    arm = Arm.load("ur5e")
    ctx = FigureContext(arm)

    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        cold = draw_figures(ctx, tmp, "png")
        whole = time.perf_counter() - t0

    rows = []
    total_draw = total_save = 0.0
    for m in FIGURES.values():
        draw, save = _draw_and_write(lambda m=m: m.make(ctx), args.repeats, warmup=1)
        total_draw += draw.median
        total_save += save.median
        rows.append([f"{m.number}. {m.name}", fmt_time(draw.median), fmt_time(save.median),
                     fmt_time(draw.median + save.median)])  # fmt: skip
    rows.append(["sum of medians", fmt_time(total_draw), fmt_time(total_save),
                 fmt_time(total_draw + total_save)])  # fmt: skip
    print("Part 1: the figure set, full sample counts (median of "
          f"{args.repeats}, after one warm-up)")  # fmt: skip
    print(table(["figure", "draw", "write png", "total"], rows))
    print(f"\nthe whole set once, cold in this process (as `cosim figures`): {whole:.1f} s "
          f"for {len(cold)} figures (target <= 60 s)")  # fmt: skip
    print("  " + ", ".join(f"{d.name} {d.seconds:.2f} s" for d in cold))

    rows = []
    for name, projection in (("empty 2D axes", None), ("empty 3D axes", "3d")):
        draw, save = _draw_and_write(lambda p=projection: _empty(p), 5)
        rows.append([name, fmt_time(draw.median), fmt_time(save.median)])
    for path in sorted((ROOT / "models" / "diagrams").glob("*.toml")):
        d = load_diagram(path)
        draw, save = _draw_and_write(lambda d=d: diagram_figure(d), 5)
        rows.append([f"diagram {path.stem}", fmt_time(draw.median), fmt_time(save.median)])
    t = np.arange(2001) * 0.001
    q = quintic([0.0, -1.57, 1.57, -1.57, -1.57, 0.0], [1.0, -1.0, 1.0, -2.0, -1.0, 0.8],
                1.5).sample(t)[0]  # fmt: skip
    run = Results(t, np.hstack([q, q]), {"arm.q": (0, 6), "planner.q": (6, 6)})
    anim = arm_animation(arm, run, reference="planner.q", fps=20)
    frame = [0]

    def one_frame() -> None:
        anim.draw(frame[0] % anim.frames)
        frame[0] += 1
        buf = io.BytesIO()
        with matplotlib.rc_context({**style.rc(), "savefig.bbox": None}):
            anim.figure.savefig(buf, format="rgba", dpi=80)

    grab = measure(one_frame, repeats=10)
    rows.append(["animation frame (80 dpi)", "", fmt_time(grab.median)])
    print("\nPart 2: floors (median of 5; the frame of 10)")
    print(table(["what", "draw", "write png / grab"], rows))


if __name__ == "__main__":
    main()
