"""``cosim run DIAGRAM``: run a diagram file, save its results, draw every recorded signal."""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path
from typing import Any

from cosim.cli._args import ProgressBar, add_plugin_argument, positive_int
from cosim.cli._paths import output_dir
from cosim.errors import InputError, SimulationError, writing

_EPILOG = """examples:
  cosim run models/diagrams/servo_tf.toml
  cosim run models/diagrams/servo_tf.toml --set ctl.num=[4,20] --t-end 2 --format csv
  cosim run models/diagrams/servo_tf.toml --scheme jacobi --out out/jacobi --no-plot
  cosim run models/diagrams/servo_tf.toml --t-end 1000 --decimation 100
  cosim run models/diagrams/servo_tf.toml --realtime       # paced to the wall clock

The run is made in a child process that this one watches (--no-supervise: in this one):
if a unit crashes the process (SIGSEGV, abort, exit), hangs (--unit-timeout), or this
process gets SIGINT or SIGTERM, the results up to the last committed tick are saved,
marked incomplete. While it runs, OUT/STEM.record holds them (a kill -9 of cosim run
leaves it: cosim.core.results.load_partial reads it).

exit codes: 0 done, 1 the run started and failed (what it computed is saved, marked
incomplete), 2 bad file, key or argument, 130 interrupted (SIGINT), 143 terminated
(SIGTERM).
"""


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "run",
        help="run a diagram file, save results, draw figures",
        description="Run a diagram file, save its results and draw every recorded signal "
        "(one axes per block).",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_diagram_arguments(p)
    p.add_argument("--t-end", type=_time(">= 0"), help="final time [s] (default: from the file)")
    p.add_argument("--dt", type=_time("> 0"), help="base step [s] (default: from the file)")
    p.add_argument(
        "--out", type=Path, default=Path("out"), help="output directory (default: %(default)s)"
    )
    p.add_argument(
        "--format",
        choices=("npz", "csv", "mat"),
        default="npz",
        help="results file format (default: %(default)s)",
    )
    p.add_argument(
        "--decimation",
        type=positive_int,
        metavar="N",
        help="record every N-th tick (default: from the file, else 1)",
    )
    p.add_argument(
        "--realtime",
        type=_factor,
        nargs="?",
        const=1.0,
        metavar="FACTOR",
        help="pace the run to the wall clock, FACTOR simulated seconds per second "
        "(default 1); overruns are reported",
    )
    p.add_argument("--no-plot", action="store_true", help="do not draw figures")
    p.add_argument(
        "--no-supervise",
        action="store_true",
        help="run in this process (default: in a child process watched by this one, so "
        "that a crashing or hanging unit loses nothing computed)",
    )
    p.add_argument(
        "--unit-timeout",
        type=_time("> 0"),
        metavar="S",
        help="stop a supervised run when one FMU call has not returned for S seconds (a "
        "hung unit, set-up included), keeping its results (default: the diagram's "
        "simulation.unit_timeout, else no limit)",
    )
    p.add_argument(
        "--engine",
        choices=("auto", "interpreted", "compiled"),
        default="auto",
        help="tick-loop engine (default: %(default)s)",
    )
    p.set_defaults(func=main)


def _time(rule: str) -> Any:
    """An argparse type: a finite float obeying ``rule`` (``"> 0"`` or ``">= 0"``), so a
    bad --dt / --t-end is reported as the option, not as the diagram file's value."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
        if not math.isfinite(value) or (value <= 0 if rule == "> 0" else value < 0):
            raise argparse.ArgumentTypeError(f"must be finite and {rule}, got {text}")
        return value

    return parse


def _factor(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text}")
    return value


def check_options(diagram: Any, args: argparse.Namespace) -> None:
    """Everything the run would refuse before its first tick; a refusal that the command
    line's own options cause names them (``with --dt 0.0007: ...``), not the file."""
    from cosim.core.master import check

    try:
        check(
            diagram,
            t_end=getattr(args, "t_end", None),
            dt=getattr(args, "dt", None),
            scheme=args.scheme,
            decimation=getattr(args, "decimation", None),
        )
    except InputError as exc:
        given = [
            f"--{name.replace('_', '-')} {value:g}"
            for name, value in (
                ("t_end", getattr(args, "t_end", None)),
                ("dt", getattr(args, "dt", None)),
                ("decimation", getattr(args, "decimation", None)),
            )
            if value is not None
        ]
        if not given:
            raise
        reason = str(exc).removeprefix(f"{diagram.file}: ")
        raise InputError(f"with {' '.join(given)}: {reason}") from None


def add_diagram_arguments(p: argparse.ArgumentParser) -> None:
    """DIAGRAM, --set, --scheme and --plugin, shared with ``cosim check``."""
    p.add_argument(
        "diagram", type=Path, metavar="DIAGRAM", help="diagram file (.toml; or an SSP .ssp, .ssd)"
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a parameter, e.g. --set ctl.num=[40,750] or --set simulation.dt=0.002 "
        "(repeatable; VALUE is a TOML value)",
    )
    p.add_argument(
        "--scheme",
        choices=("gauss-seidel", "jacobi"),
        help="coupling scheme (default: from the file)",
    )
    add_plugin_argument(p)


def overrides(args: argparse.Namespace) -> dict[str, Any]:
    from cosim.config import parse_override

    return dict(parse_override(text) for text in args.set)


def main(args: argparse.Namespace) -> int:
    drawing = None
    if not args.no_plot:  # matplotlib is imported there while this process works
        from cosim.figures._process import DrawingProcess

        drawing = DrawingProcess.start()
    try:
        return _main(args, drawing)
    finally:
        if drawing is not None:
            drawing.close()


def _main(args: argparse.Namespace, drawing: Any) -> int:
    from cosim.config import load_diagram

    diagram = load_diagram(args.diagram, overrides(args))
    check_options(diagram, args)  # wiring, settings and memory before anything runs
    from cosim.blocks._fmu_isolate import ISOLATED_MARGIN, apply_unit_timeout
    from cosim.cli._supervise import unit_timeout

    timeout, timeout_key = unit_timeout(args.unit_timeout, diagram.settings)
    # an isolated FMU's own bound names the call; the supervisor's comes a little later
    isolated = apply_unit_timeout(diagram.blocks.values(), timeout)
    out: Path = output_dir(args.out)
    stem = args.diagram.stem
    if not args.no_plot:
        output_dir(out / stem)  # the figures' directory, also before the run
    if args.no_supervise:
        return execute(diagram, args, out, stem, drawing=drawing)
    from cosim.cli._supervise import supervise

    def save_partial(result: Any) -> None:
        path = result.save(out / f"{stem}.{args.format}")
        print(
            f"results   {path}  ({len(result)} samples x {result.data.shape[1]} columns)"
            "  INCOMPLETE"
        )

    return supervise(
        lambda committer: execute(diagram, args, out, stem, committer, drawing),
        out / f"{stem}.record",
        save_partial,
        timeout + ISOLATED_MARGIN if isolated and timeout is not None else timeout,
        timeout_key,
    )


def execute(
    diagram: Any,
    args: argparse.Namespace,
    out: Path,
    stem: str,
    committer: Any = None,
    drawing: Any = None,
) -> int:
    """The run, its results file, figures and summary, in this process (``committer``:
    the observer that keeps its record file, when supervised; ``drawing``: the
    :class:`~cosim.figures._process.DrawingProcess` that draws the figures, else here).

    The results file and the summary come from an observer of the run
    (:class:`RunSummary`), at the run's end; the figures are drawn after it, so a figure
    that cannot be written (a full disk) is an error of its own (exit 2) after the
    ``results`` line, whose file stays."""
    from cosim.core import master

    bar = ProgressBar()
    report = RunSummary(out / f"{stem}.{args.format}")
    failure: SimulationError | None = None
    try:
        result = master.simulate(
            diagram,
            t_end=args.t_end,
            dt=args.dt,
            scheme=args.scheme,
            decimation=args.decimation,
            engine=args.engine,
            realtime=args.realtime,
            observers=[
                _FromFirstTick(bar),
                bar,
                *([] if committer is None else [committer]),
                report,
            ],
        )
    except SimulationError as exc:
        from cosim.core.results import RecordSpaceError

        if isinstance(exc.__cause__, RecordSpaceError):  # no room for the record: no run
            raise exc.__cause__ from None
        failure, result = exc, exc.result
    finally:
        bar.close()
    if report.save_error is not None:
        if failure is None:
            raise report.save_error
        # the run's own failure is the news: say why nothing was saved, then report it
        print(f"cosim: error: could not save the results: {report.save_error}", file=sys.stderr)
        raise failure from None
    if not args.no_plot and len(result) > 0:
        figures = draw_run_figures(result, out / stem, drawing)  # OutputError: exit 2
        if figures:
            print(figures_line(figures))
    if failure is not None:
        raise failure
    return 0


class RunSummary:
    """The observer of a ``cosim run`` that saves its results file and prints its summary
    at the run's end (:mod:`cosim.core.observe`): the settings, the run and set-up times,
    the ``results`` line and what the loop did (:func:`summary`, :func:`loop_report`).

    It runs at ``on_end`` (a complete run, or a failed one with the results up to the
    failure, marked incomplete); ``on_failure`` keeps the failure. A results file that
    cannot be written is not raised into the run (that would turn it into a failure of
    the run): it is kept as :attr:`save_error` and nothing is printed, for the command to
    report."""

    who, phase = "the run summary", "the summary"

    def __init__(self, path: Path):
        self.path = path
        #: the results file written, once the run ended
        self.saved: Path | None = None
        #: the error that kept the results file from being written (a full disk)
        self.save_error: OSError | None = None
        #: the run's failure (a SimulationError), when it failed
        self.failure: SimulationError | None = None

    def on_failure(self, run: Any, error: Any) -> None:
        self.failure = error

    def on_end(self, run: Any, results: Any) -> None:
        try:
            with writing(self.path):  # a full disk names the file
                self.saved = results.save(self.path)
        except OSError as exc:
            self.save_error = exc
            return
        print(summary(results, self.saved))
        report = loop_report(results)
        if report:
            print(report)


def figures_line(figures: list[Path]) -> str:
    """The summary's ``figures`` line, printed once the figures are written."""
    return f"figures   {', '.join(str(f) for f in figures)}"


class _FromFirstTick:
    """Starts the progress bar's clock when the run is set up (the set-up has its own line
    in the summary; a run that is quick once set up shows no bar)."""

    def __init__(self, bar: ProgressBar):
        self.bar = bar

    def on_start(self, run: Any) -> None:
        self.bar.start = time.perf_counter()


def draw_run_figures(result: Any, directory: Path, drawing: Any = None) -> list[Path]:
    """The figures a run's signals call for: the tracking set for an arm diagram (reference
    vs actual per joint, the error, torques against their limits, the TCP path), the step
    response with its metrics for a servo step, else every recorded signal by block.

    ``drawing``: a :class:`~cosim.figures._process.DrawingProcess` to draw them in (the
    same files; what needs numba, the FK of the reference path, is computed here first);
    drawn here when it is None or has ended."""
    reference_path = _tcp_reference(result)
    if drawing is not None:
        from cosim.figures._process import ProcessGoneError

        try:
            return drawing.call(_draw, result, directory, reference_path)  # type: ignore[no-any-return]
        except ProcessGoneError:
            pass
    return _draw(result, directory, reference_path)


def _is_arm_run(result: Any) -> bool:
    from cosim.figures.tracking import REFERENCES

    return "arm.q" in result.names and any(r in result.names for r in REFERENCES)


def _tcp_reference(result: Any) -> Any:
    """The reference TCP path of an arm run (its FK: numba), None for another run or
    when the path figure will say what is missing itself."""
    if not (_is_arm_run(result) and "arm.pose" in result.names):
        return None
    from cosim.figures.tracking import tcp_reference

    try:
        return tcp_reference(result)
    except InputError:
        return None


def _draw(result: Any, directory: Path, reference_path: Any) -> list[Path]:
    from cosim.figures.response import find_step_signals

    if _is_arm_run(result):
        from cosim.core.forking import cores
        from cosim.figures.tracking import save_tracking_figures

        return save_tracking_figures(result, directory, jobs=cores(), reference_path=reference_path)
    step = find_step_signals(result)
    figures: list[Path] = []
    if step is not None:
        from cosim.figures import style
        from cosim.figures.response import step_response

        try:
            fig = step_response(result, *step)
        except InputError:  # the output never moved: no step metrics, the signals still
            pass
        else:
            directory.mkdir(parents=True, exist_ok=True)
            figures.append(style.save(fig, directory / "step_response.png"))
    from cosim.figures.signals import save_signal_figures

    return figures + save_signal_figures(result, directory)


def loop_report(result: Any) -> str:
    """What the loop did, for the summary: per-joint tracking errors of an arm run, or
    the step metrics of a servo step (empty when the run is neither, or failed early)."""
    if len(result) < 2:
        return ""
    if _is_arm_run(result):
        from cosim.figures.tracking import tracking_summary

        return str(tracking_summary(result))
    from cosim.figures.response import find_step_signals, step_metrics_of

    step = find_step_signals(result)
    if step is None:
        return ""
    diverged = _diverged(result, step[1])
    try:
        m = step_metrics_of(result, *step) if diverged is None else None
    except InputError:
        return ""
    if m is not None and math.isfinite(m.diverged_at):
        diverged = f"{m.t_step + m.diverged_at:.4g} s (beyond 100 step sizes)"
    if diverged is not None or m is None:
        return f"step      {step[1]} following {step[0]}: diverged at t = {diverged}: unstable"
    unit = result.units.get(step[1], "")
    return (
        f"step      {step[1]} following {step[0]}: rise {1e3 * m.rise_time:.3g} ms, "
        f"settling (2 %) {1e3 * m.settling_time:.3g} ms, overshoot {m.overshoot:.3g} %, "
        f"peak {m.peak:.4g} {unit}".rstrip()
    )


def _diverged(result: Any, signal: str) -> str | None:
    """When ``signal`` stopped being finite (an unstable loop's overflow), or None."""
    import numpy as np

    bad = np.flatnonzero(~np.isfinite(np.asarray(result[signal])[:, 0]))
    return None if bad.size == 0 else f"{float(result.time[bad[0]]):.4g} s (not finite)"


def _setup_line(setup: float, compiling: float) -> str:
    """The set-up's own line when it is worth a word: binding and discretising the blocks
    and loading their kernels, and compiling the loop (the first run on a machine pays
    it; numba's cache makes the next ones load it)."""
    if setup + compiling < 0.5:
        return ""
    text = f"set-up    {setup:.2f} s (binding the blocks, loading their kernels)"
    if compiling > 0.0:
        text += f", compiling (or loading) the loop {compiling:.2f} s (cached for the next run)"
    return text


def summary(result: Any, path: Path) -> str:
    """The one-screen summary printed after a run (its figures line comes once they are
    written: :func:`figures_line`)."""
    m = result.metadata
    stopped = m.get("stopped")
    if result.complete and not stopped:
        sim_time = m["t_end"] - m["t0"]
    else:
        sim_time = float(result.time[-1] - m["t0"]) if len(result) else 0.0
    wall = m["wall_time_s"]
    rtf = sim_time / wall if wall > 0 else float("inf")
    blocks = ", ".join(f"{n}" + (f" (every {r})" if r > 1 else "") for n, r in m["rates"].items())
    lines = [
        f"diagram   {m['diagram']}  ({m['file']})",
        f"blocks    {len(m['rates'])}: {blocks}",
        f"scheme    {m['scheme']}, dt = {m['dt']:g} s, {m['ticks']} ticks, {m['engine']} engine"
        + (f" ({m['engine_reason']})" if m.get("engine_reason") else ""),
        f"run       {wall:.3f} s wall for {sim_time:g} s simulated (real-time factor {rtf:.3g})",
        _setup_line(m.get("setup_time_s", 0.0), m.get("compile_time_s", 0.0)),
        f"results   {path}  ({len(result)} samples x {result.data.shape[1]} columns)"
        + ("" if result.complete else "  INCOMPLETE"),
    ]
    if stopped:
        lines.append(
            f"stopped   block '{stopped['block']}' ended the run at t = {stopped['t']:.9g} s: "
            f"{stopped['reason']}"
        )
    for loop in m.get("loops", []):
        mean = loop["iterations"] / max(loop["ticks"], 1)
        lines.append(
            f"loop      {loop['cycle']} solved at {', '.join(loop['cut'])}: "
            f"{mean:.2g} Newton iterations per tick (at most {loop['max_iterations']})"
        )
    rt = m.get("realtime")
    if rt is not None:
        lines.append(
            f"realtime  factor {rt['factor']:g}: {rt['late_ticks']} ticks late, worst "
            f"{1e3 * rt['worst_lateness_s']:.2f} ms"
        )
    for warning in m.get("warnings", []):
        lines.append(f"warning   {warning}")
    return "\n".join(line for line in lines if line)
