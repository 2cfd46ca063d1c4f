"""The figure set of ``cosim figures``: an explicit registry, name -> maker(context).

Each entry of :data:`FIGURES` is a :class:`FigureMaker`: a name (also the file stem),
the number of the figure in the thesis set (issue 13), a one-line description and a
function of a :class:`FigureContext` returning a :class:`matplotlib.figure.Figure`.

:func:`draw_figures` draws the set (or a selection) and writes one file per figure,
timing each. Sample counts are fixed and every draw is seeded, so the set is the same on
every run; ``FigureContext(quick=True)`` takes about a tenth of the samples (tests).
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from cosim.errors import InputError, did_you_mean
from cosim.figures import style
from cosim.figures._paths import shipped_diagram

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from cosim.core.results import Results
    from cosim.robot.arm import Arm
    from cosim.servo.analysis import ServoDesign


@dataclass(frozen=True)
class FigureContext:
    """What every figure maker gets.

    Attributes
    ----------
    arm
        The arm drawn and analysed.
    seed
        Seed of every random draw.
    quick
        Use about a tenth of the samples (for tests; the full set is the default).
    """

    arm: Arm
    seed: int = 0
    quick: bool = False

    def samples(self, full: int) -> int:
        """``full``, or a tenth of it (at least 20) when :attr:`quick`."""
        return max(20, full // 10) if self.quick else full


@dataclass(frozen=True)
class FigureMaker:
    """One figure of the set: ``make(context)`` draws it."""

    name: str
    number: int
    description: str
    make: Callable[[FigureContext], Figure]


@dataclass(frozen=True)
class DrawnFigure:
    """A figure :func:`draw_figures` wrote: its name, file and the time it took [s]."""

    name: str
    path: Path
    seconds: float


# ----------------------------------------------------------------------------- makers


def _arm_poses(ctx: FigureContext) -> Figure:
    from cosim.figures.kinematics import arm_poses

    return arm_poses(ctx.arm)


def _workspace(ctx: FigureContext) -> Figure:
    from cosim.figures.kinematics import workspace

    return workspace(ctx.arm, samples=ctx.samples(20000), seed=ctx.seed)


def _joint_trajectories(ctx: FigureContext) -> Figure:
    from cosim.figures.trajectories import joint_trajectories

    return joint_trajectories()


def _cartesian_line(ctx: FigureContext) -> Figure:
    from cosim.figures.trajectories import cartesian_tracking

    return cartesian_tracking(ctx.arm)


def _ik_convergence(ctx: FigureContext) -> Figure:
    from cosim.figures.kinematics import ik_damping

    return ik_damping(ctx.arm, targets=ctx.samples(500), seed=ctx.seed)


def _ik_verification(ctx: FigureContext) -> Figure:
    from cosim.figures.kinematics import ik_verification

    return ik_verification(ctx.arm, samples=ctx.samples(2000), seed=ctx.seed)


def _optimal_ik(ctx: FigureContext) -> Figure:
    from cosim.figures.optimal_ik import optimal_ik

    return optimal_ik(ctx.arm)


@functools.lru_cache(maxsize=1)
def _servo_design() -> ServoDesign:
    """The PIDF design of the UR5e elbow (joint 3) at 10 Hz / 60 deg, with the torque loop,
    as ``cosim tune`` makes it: the continuous loop and the loop sampled at 1 kHz
    (memoised: figure 7's step and Bode makers draw the same design)."""
    import math

    from cosim.robot.arm import Arm
    from cosim.servo import evaluate, joint_plant, tune
    from cosim.servo.plant import from_arm

    arm = Arm.load("ur5e_motors")  # the drive parameters (the context's arm may have none)
    q = [0.0, -1.2, 1.4, -1.6, -1.57, 0.0]
    plant = joint_plant(arm.model, 2, q, params=from_arm(arm.model), torque_loop=True)
    gains = tune(plant, crossover=2 * math.pi * 10.0, phase_margin=60.0, form="pidf")
    return evaluate(plant, gains, dt=1e-3, units=("N m", "rad"))


def _servo_step(ctx: FigureContext) -> Figure:
    from cosim.figures.servo import plot_step

    return plot_step(_servo_design(), title="UR5e joint 3: continuous design vs 1 kHz loop")


def _servo_bode(ctx: FigureContext) -> Figure:
    from cosim.figures.servo import plot_bode

    return plot_bode(_servo_design(), title="UR5e joint 3: loop gain with margins")


def _anti_windup(ctx: FigureContext) -> Figure:
    """servo_step with the torque command limited to ±20 N m: the integrator winds up
    without anti-windup; clamping and back-calculation cut the overshoot."""
    from cosim.config import load_diagram
    from cosim.core.master import simulate
    from cosim.figures.response import compare_responses

    path = shipped_diagram("servo_step.toml")
    runs, notes = {}, {}
    for label, mode in (("no anti-windup", "none"), ("clamping", "clamping"),
                        ("back-calculation", "back-calculation")):  # fmt: skip
        d = load_diagram(path, overrides={"pid.u_min": -20.0, "pid.u_max": 20.0,
                                          "pid.anti_windup": mode})  # fmt: skip
        runs[label] = simulate(d, engine="interpreted")
        kb = d["pid"].values.get("kb")  # the block's gain (Åström's default when unset)
        if kb is not None:
            notes[label] = f"kb = {float(kb[0]):.3g} 1/s"
    return compare_responses(runs, title="servo_step, command limited to ±20 N m", notes=notes)


@functools.lru_cache(maxsize=4)
def _arm_run(name: str) -> Results:
    """A run of a shipped arm diagram (memoised: figure 8's makers share it)."""
    from cosim.config import load_diagram
    from cosim.core.master import simulate

    return simulate(load_diagram(shipped_diagram(f"{name}.toml")))


def _tracking(ctx: FigureContext) -> Figure:
    from cosim.figures.tracking import joint_tracking

    return joint_tracking(_arm_run("arm_quintic"))


def _tracking_error(ctx: FigureContext) -> Figure:
    from cosim.figures.tracking import tracking_error

    return tracking_error(_arm_run("arm_quintic"))


def _torques(ctx: FigureContext) -> Figure:
    from cosim.figures.tracking import joint_torques

    return joint_torques(_arm_run("arm_quintic"))


def _tcp(ctx: FigureContext) -> Figure:
    from cosim.figures.tracking import tcp_path

    return tcp_path(_arm_run("arm_cartesian_line"))


def _feedforward(ctx: FigureContext) -> Figure:
    from cosim.figures.tracking import feedforward_comparison

    return feedforward_comparison(_arm_run("arm_quintic"), _arm_run("arm_feedforward"))


def _gain_sweep(ctx: FigureContext) -> Figure:
    from cosim.figures.sweep import gain_sweep

    return gain_sweep(points=(6, 4) if ctx.quick else (16, 10))


def _sweep_1d(ctx: FigureContext) -> Figure:
    """servo_step's overshoot against kp (factors of the file's design), one batched sweep."""
    from cosim.figures.sweep import sweep_figure
    from cosim.sweep.driver import prepare, run_sweep
    from cosim.sweep.spec import make_sweep

    n = 8 if ctx.quick else 25
    sweep = make_sweep([f"pid.kp*=logspace(0.25, 4, {n})"], [], None, None)
    result = run_sweep(prepare(shipped_diagram("servo_step.toml"), sweep))
    return sweep_figure(result, "overshoot")


def _monte_carlo(ctx: FigureContext) -> Figure:
    """arm_quintic's largest tracking error over a payload of 3 kg ±20 % (seeded)."""
    from cosim.figures.sweep import sweep_figure
    from cosim.sweep.driver import prepare, run_sweep
    from cosim.sweep.spec import make_sweep

    n = 20 if ctx.quick else 200
    sweep = make_sweep([], ["arm.payload_mass=uniform(2.4, 3.6)"], n, ctx.seed or 1)
    result = run_sweep(prepare(shipped_diagram("arm_quintic.toml"), sweep,
                               fixed={"simulation.t_end": 5.0}))  # fmt: skip
    return sweep_figure(result, "max_error")


#: The figure set, in the order of the thesis (``number``); name -> maker.
FIGURES: dict[str, FigureMaker] = {
    m.name: m
    for m in (
        FigureMaker("arm_poses", 1, "the arm in typical poses, drawn from its joint frames",
                    _arm_poses),
        FigureMaker("workspace", 2, "reachable flange positions: 3D scatter and x-z slice",
                    _workspace),
        FigureMaker("joint_trajectories", 3, "q, qd, qdd of a quintic and a trapezoidal move",
                    _joint_trajectories),
        FigureMaker("cartesian_line", 4, "straight TCP line: target vs FK path, pose errors",
                    _cartesian_line),
        FigureMaker("ik_convergence", 5, "DLS IK error vs iteration for two damping floors, "
                    "iteration histogram", _ik_convergence),
        FigureMaker("ik_verification", 6, "FK -> IK -> FK errors on random configurations",
                    _ik_verification),
        FigureMaker("servo_step", 7, "servo design: continuous vs sampled step response, "
                    "metrics marked", _servo_step),
        FigureMaker("servo_bode", 7, "servo design: Bode plot with its margins", _servo_bode),
        FigureMaker("anti_windup", 7, "a saturating step without and with anti-windup",
                    _anti_windup),
        FigureMaker("arm_tracking", 8, "arm_quintic: reference vs actual, per joint",
                    _tracking),
        FigureMaker("arm_tracking_error", 8, "arm_quintic: tracking error per joint",
                    _tracking_error),
        FigureMaker("arm_torques", 8, "arm_quintic: drive torques against their limits",
                    _torques),
        FigureMaker("arm_tcp_path", 8, "arm_cartesian_line: TCP path against the line",
                    _tcp),
        FigureMaker("arm_feedforward", 8, "PID vs PID + inverse-dynamics feed-forward",
                    _feedforward),
        FigureMaker("optimal_ik", 9, "every analytic IK solution, travel and energy costs",
                    _optimal_ik),
        FigureMaker("sweep_kp", 10, "servo_step overshoot against kp (a batched sweep)",
                    _sweep_1d),
        FigureMaker("gain_sweep", 10, "servo_step ITAE over a kp x kd grid, the 5 % overshoot "
                    "contour (a batched sweep)", _gain_sweep),
        FigureMaker("monte_carlo", 10, "arm_quintic max tracking error, payload 3 kg ±20 % "
                    "(Monte Carlo)", _monte_carlo),
    )
}  # fmt: skip


def select(only: Sequence[str] | None) -> list[FigureMaker]:
    """The makers named in ``only`` (registry order, each once), or all of them.

    Raises
    ------
    InputError
        A name that is not registered (with the closest one).
    """
    if not only:
        return list(FIGURES.values())
    for name in only:
        if name not in FIGURES:
            raise InputError(f"unknown figure '{name}'{did_you_mean(name, FIGURES)}; "
                             f"figures: {', '.join(FIGURES)}")  # fmt: skip
    wanted = set(only)
    return [m for m in FIGURES.values() if m.name in wanted]


def _draw_one(
    name: str, context: FigureContext, out_dir: Path, format: str, dpi: int
) -> DrawnFigure:
    """Draw and write one figure of the set (in this process or a pool's worker)."""
    t0 = time.perf_counter()
    fig = FIGURES[name].make(context)
    path = style.save(fig, out_dir / f"{name}.{format}", format, dpi=dpi)
    return DrawnFigure(name, path, time.perf_counter() - t0)


#: The figures drawn one after the other by one worker process when the set is drawn
#: on several: each chain's figures compile the same numba kernels (or share a
#: memoised run), which two processes compiling at the same time would both pay for
#: (seconds each on a new user's first run, when nothing is in numba's disk cache).
#: The chains go to the workers longest first, each to the next free worker: the
#: 200-run Monte Carlo of arm_quintic (its blocks' kernels, their wrappers, the batched
#: loop); the kinematics and IK figures (FK, Jacobian and DLS kernels); the servo
#: figures (the memoised servo design, the servo_step diagram's kernels, the batched
#: sweeps' loop); and last the arm runs of figure 8 (the memoised arm_quintic run, the
#: feed-forward's kernels), when the Monte Carlo has put the arm's kernels into numba's
#: cache. A selected figure in no chain is a chain of its own, after these.
_CHAINS: tuple[tuple[str, ...], ...] = (
    ("monte_carlo",),
    ("arm_poses", "workspace", "cartesian_line", "ik_convergence", "ik_verification",
     "optimal_ik", "joint_trajectories"),
    ("servo_step", "servo_bode", "anti_windup", "sweep_kp", "gain_sweep"),
    ("arm_tracking", "arm_tracking_error", "arm_torques", "arm_feedforward", "arm_tcp_path"),
)  # fmt: skip


def _chains(names: Sequence[str]) -> list[tuple[str, ...]]:
    """The chains of :data:`_CHAINS` restricted to ``names`` (empty ones dropped), then
    every name in no chain as a chain of its own."""
    wanted = set(names)
    chains = [c for c in (tuple(n for n in chain if n in wanted) for chain in _CHAINS) if c]
    chained = {n for chain in _CHAINS for n in chain}
    return chains + [(n,) for n in names if n not in chained]


def draw_figures(
    context: FigureContext,
    out: str | Path,
    format: str = "png",
    only: Sequence[str] | None = None,
    *,
    dpi: int = style.DPI,
    progress: Callable[[DrawnFigure], None] | None = None,
    jobs: int = 1,
) -> list[DrawnFigure]:
    """Draw the figures (all, or those named in ``only``) and write ``out/<name>.<format>``.

    ``progress`` is called with each figure as soon as it is written. ``jobs > 1`` draws
    them on up to that many worker processes, a chain of :data:`_CHAINS` per task (each
    figure is seeded, so the files are the same as drawn one after the other).
    Returns them in registry order, each with its drawing + writing time.
    """
    if format not in style.FORMATS:
        raise InputError(f"format {format!r}: expected one of {', '.join(style.FORMATS)}")
    style.check_int("jobs", jobs)
    makers = select(only)
    out_dir = Path(out)
    out_dir.mkdir(parents=True, exist_ok=True)
    names = [m.name for m in makers]
    chains = _chains(names)
    drawn: dict[str, DrawnFigure] = {}
    if jobs == 1 or len(chains) == 1:
        for name in names:
            drawn[name] = item = _draw_one(name, context, out_dir, format, dpi)
            if progress is not None:
                progress(item)
        return [drawn[name] for name in names]
    import concurrent.futures as cf

    context_ = _pool_context()
    if context_.get_start_method() == "fork":
        _import_for_workers()
    written = context_.SimpleQueue()  # each figure as a worker writes it
    stop = context_.Event()  # set when a figure failed (or Ctrl-C): chains end there

    def report() -> None:
        while not written.empty():
            item = written.get()
            if progress is not None:
                progress(item)

    workers = min(jobs, len(chains))
    with cf.ProcessPoolExecutor(workers, mp_context=context_, initializer=_Worker.start,
                                initargs=(written, stop)) as pool:  # fmt: skip
        futures = [pool.submit(_draw_chain, c, context, out_dir, format, dpi) for c in chains]
        pending = set(futures)
        try:
            while pending:
                done, pending = cf.wait(pending, timeout=0.05, return_when=cf.FIRST_COMPLETED)
                report()
                for future in done:
                    drawn.update((item.name, item) for item in future.result())
            report()
        except BaseException:  # a figure failed, or Ctrl-C: do not draw the rest
            stop.set()
            for future in futures:
                future.cancel()
            raise
    return [drawn[name] for name in names]


class _Worker:
    """What a worker process of :func:`draw_figures` holds (set once, by the pool's
    initializer, in the worker): the queue it puts each figure on as soon as it is
    written, and the event that says the set failed (its chain ends after the figure
    it is drawing)."""

    written: Any = None
    stop: Any = None

    @staticmethod
    def start(written: Any, stop: Any) -> None:
        _Worker.written, _Worker.stop = written, stop


def _draw_chain(
    names: Sequence[str], context: FigureContext, out_dir: Path, format: str, dpi: int
) -> list[DrawnFigure]:
    """Draw one chain of figures, in order, in a worker (each reported as it is written)."""
    drawn = []
    for name in names:
        if _Worker.stop is not None and _Worker.stop.is_set():
            break
        item = _draw_one(name, context, out_dir, format, dpi)
        if _Worker.written is not None:
            _Worker.written.put(item)
        drawn.append(item)
    return drawn


def _import_for_workers() -> None:
    """Import what every figure draws with before the workers are forked, so that they
    inherit it instead of importing it each: matplotlib with its Agg canvas and 3D
    axes, and matplotlib's font list (read from its cache, or on a new user's first run
    built once here rather than once per worker)."""
    import importlib

    for name in ("matplotlib.figure", "matplotlib.backends.backend_agg",
                 "matplotlib.font_manager", "mpl_toolkits.mplot3d"):  # fmt: skip
        importlib.import_module(name)  # (font_manager reads or builds the list on import)


def _pool_context() -> Any:
    """fork when this process runs no other thread (the workers start at once, with
    what is imported), else spawn (fork would copy a lock some thread holds)."""
    import multiprocessing as mp

    from cosim.figures._process import can_fork

    return mp.get_context("fork" if can_fork() else "spawn")


__all__ = ["FIGURES", "DrawnFigure", "FigureContext", "FigureMaker", "draw_figures", "select"]
