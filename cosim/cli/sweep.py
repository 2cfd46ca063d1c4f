"""``cosim sweep DIAGRAM``: a parameter sweep or Monte Carlo study of a diagram file.

The key and spec syntax is :mod:`cosim.sweep.spec`'s, the metrics are
:mod:`cosim.sweep.metrics`', the files :mod:`cosim.sweep.table`'s; this module parses the
options, picks the engine, prints what happens and draws the sensitivity figure.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any, TextIO

from cosim.cli._args import ProgressBar, add_plugin_argument, positive_int, positive_seconds
from cosim.cli._paths import output_dir
from cosim.errors import CosimError

_EPILOG = """examples:
  cosim sweep models/diagrams/servo_step.toml --grid pid.kp=500:2500:100
  cosim sweep models/diagrams/servo_step.toml --grid pid.kp=500:2500:100 \
      --grid 'pid.kd=[40, 57.2, 80]'
  cosim sweep models/diagrams/servo_step.toml --grid 'pid.kp*=logspace(0.25, 4, 9)' --best itae
  cosim sweep models/diagrams/servo_step.toml --random 'servo.rotor_inertia=±20%' \
      --samples 500 --seed 1
  cosim sweep models/diagrams/servo_tf.toml --grid 'ctl.num[1]=linspace(500, 3000, 26)' --workers 2
  cosim sweep models/diagrams/servo_step.toml --grid pid.kp=500:2500:10 --scheduler tcp://10.0.0.5:8786
  cosim sweep models/diagrams/servo_step.toml --grid pid.kp=500:2500:10 --resume

keys: block.param, block.param[i] (element i, 0-based), block.param* (scale the file's value
by a factor), simulation.key.
grid specs: start:stop:step (stop included when on the grid), linspace(a, b, n),
logspace(a, b, n) (end values, not exponents), [v1, v2, ...], a value. Several --grid keys
make the Cartesian product (the last varies fastest).
random specs: uniform(a, b), normal(mu, sigma), lognormal(mu, sigma), ±P% (the file's value
times U[1-P%, 1+P%), per element). Run i draws from SeedSequence(S).spawn(n)[i].
metrics: ise, iae, itae, max_error, overshoot [%], settling_time [s], and with a torque
signal peak_torque, tau_sq_integral, saturation_time (left Riemann sums on the recorded
grid; see cosim.sweep.metrics). Signals by convention: planner.q/ref.y, arm.q/servo.theta/
joint.y, servo.tau/pid.u/ctl.y.
files in --out: sweep.csv (one row per run), sweep.json (the sweep), sweep_log.csv (where
and when each run ran), sweep.parquet (with pyarrow), sweep_METRIC.png.
Dask: start workers with 'dask worker ADDRESS --nthreads 1' (a simulation holds the GIL);
they need cosim installed and the diagram's files at the same paths.

exit codes: 0 done (failed runs are rows of the table), 1 every run failed, 2 bad file, key,
spec or option, 130 interrupted (the table keeps the finished runs: --resume continues).
"""


class SweepUsageError(CosimError):
    """A bad option of ``cosim sweep`` (one line, exit 2)."""


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "sweep",
        help="parameter sweeps and Monte Carlo over diagram keys (local pool, Dask)",
        description="Run a diagram for every point of a grid of parameter values and/or "
        "random draws, compute tracking and torque metrics of every run, write one row per "
        "run, report the best run and draw the sensitivity figure. Runs are batched "
        "ensembles when every varied key is a kernel block's parameter.",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("diagram", type=Path, metavar="DIAGRAM", help="diagram file (.toml)")
    what = p.add_argument_group("what to vary")
    what.add_argument(
        "--grid",
        action="append",
        default=[],
        metavar="KEY=SPEC",
        help="a grid axis (repeatable: the Cartesian product)",
    )
    what.add_argument(
        "--random",
        action="append",
        default=[],
        metavar="KEY=DIST",
        help="a random key (repeatable), drawn --samples times per grid point",
    )
    what.add_argument(
        "--samples",
        type=positive_int,
        metavar="N",
        help="random draws per grid point (default 100 with --random)",
    )
    what.add_argument(
        "--seed", type=int, metavar="S", help="root seed of the draws (required with --random)"
    )
    what.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a fixed override of every run (repeatable; as cosim run --set)",
    )
    add_plugin_argument(what)
    sig = p.add_argument_group("metrics")
    sig.add_argument("--reference", metavar="BLOCK.PORT", help="the reference signal")
    sig.add_argument("--actual", metavar="BLOCK.PORT", help="the signal that tracks it")
    sig.add_argument("--torque", metavar="BLOCK.PORT", help="the actuator torque signal")
    sig.add_argument(
        "--torque-limit",
        type=_limits,
        metavar="L[,L...]",
        help="±L per channel for saturation_time (default: the block's limits)",
    )
    sig.add_argument(
        "--best",
        default="ise",
        metavar="METRIC",
        help="report (and draw) the run with the smallest METRIC (default: ise)",
    )
    eng = p.add_argument_group("engine (one of)")
    one = eng.add_mutually_exclusive_group()
    one.add_argument(
        "--workers",
        type=positive_int,
        metavar="N",
        help="local process pool of N supervised workers (default: every core)",
    )
    one.add_argument(
        "--scheduler", metavar="ADDRESS", help="an existing Dask scheduler, tcp://HOST:PORT"
    )
    one.add_argument(
        "--dask-local",
        type=positive_int,
        metavar="N",
        help="a Dask LocalCluster of N worker processes",
    )
    eng.add_argument(
        "--batch",
        choices=("auto", "off"),
        default="auto",
        help="batched ensembles where possible (default), or per-run",
    )
    eng.add_argument(
        "--unit-timeout",
        type=positive_seconds,
        metavar="S",
        help="a run with an FMU call that has not returned for S seconds (a hung FMU) is "
        "stopped and recorded as failed (default: the diagram's simulation.unit_timeout, "
        "else no limit)",
    )
    eng.add_argument(
        "--chunk",
        type=positive_int,
        metavar="N",
        help="runs per task (default: by memory and workers)",
    )
    out = p.add_argument_group("output")
    out.add_argument(
        "--out",
        type=Path,
        metavar="DIR",
        help="output directory (default: out/sweep/<diagram name>)",
    )
    out.add_argument(
        "--resume",
        action="store_true",
        help="continue the sweep in --out: run only what its table misses",
    )
    out.add_argument("--overwrite", action="store_true", help="replace an existing table in --out")
    out.add_argument(
        "--save-results",
        action="store_true",
        help="also save every run's results (DIR/runs/run_NNNNNN.npz)",
    )
    out.add_argument("--no-plot", action="store_true", help="do not draw the figure")
    p.set_defaults(func=main)


def _limits(text: str) -> list[float]:
    try:
        values = [float(v) for v in text.replace(" ", "").strip("[]").split(",") if v]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected L or L1,L2,... [N m], got {text!r}") from None
    if not values or not all(math.isfinite(v) and v > 0 for v in values):
        raise argparse.ArgumentTypeError(f"every limit must be finite and > 0, got {text!r}")
    return values


class RunProgress(ProgressBar):
    """The progress bar of runs, with the time left from the rate of this session's runs
    (a resumed sweep's kept runs do not count)."""

    unit = "run"

    def __init__(self, stream: TextIO | None = None, delay: float = 1.0):
        super().__init__(stream, delay)
        self.first: int | None = None

    def eta(self, k: int, n: int, elapsed: float) -> float:
        rate = (k - (self.first or 0)) / elapsed if elapsed > 0 else 0.0
        return (n - k) / rate if rate > 0 else math.inf

    def __call__(self, done: int, total: int) -> None:
        if self.first is None:
            self.first = done
        super().__call__(done, total)


def make_engine(args: argparse.Namespace, settings: Any = None) -> Any:
    """The engine the options ask for (Dask connects here: an unreachable scheduler is
    one line, exit 2); the unit timeout from ``--unit-timeout``, else the diagram's
    ``simulation.unit_timeout`` (``settings``)."""
    from cosim.cli._supervise import unit_timeout
    from cosim.core.forking import cores
    from cosim.sweep import engines

    timeout, key = unit_timeout(args.unit_timeout, settings)
    if args.scheduler is not None:
        return engines.DaskEngine(address=args.scheduler, unit_timeout=timeout, timeout_key=key)
    if args.dask_local is not None:
        return engines.DaskEngine(
            local_workers=args.dask_local, unit_timeout=timeout, timeout_key=key
        )
    n = args.workers if args.workers is not None else cores()
    # a pool even of one: a run that crashes its process is then a failed row, not the
    # end of the sweep (engines.Serial, in this process, stays the API's default)
    return engines.LocalPool(n, unit_timeout=timeout, timeout_key=key)


def main(args: argparse.Namespace) -> int:
    from cosim.cli.run import overrides
    from cosim.sweep.driver import prepare, run_sweep
    from cosim.sweep.engines import check_address
    from cosim.sweep.metrics import metric_index
    from cosim.sweep.spec import make_sweep

    if args.scheduler is not None:
        check_address(args.scheduler)  # the syntax, before anything is read
    sweep = make_sweep(args.grid, args.random, args.samples, args.seed)
    out: Path = args.out if args.out is not None else Path("out/sweep") / args.diagram.stem
    if args.resume and args.overwrite:
        raise SweepUsageError("cosim sweep: --resume and --overwrite contradict each other")
    table = out / "sweep.csv"
    if table.exists() and not (args.resume or args.overwrite):
        raise SweepUsageError(
            f"{table} exists (an earlier sweep): --resume continues it, --overwrite starts again"
        )
    prepared = prepare(
        args.diagram,
        sweep,
        fixed=overrides(args),
        reference=args.reference,
        actual=args.actual,
        torque=args.torque,
        torque_limit=args.torque_limit,
        batch=args.batch,
    )
    best_column = metric_index("--best", args.best, prepared.signals.columns)
    output_dir(out)
    s = prepared.signals
    print(f"sweep     {prepared.spec.name} ({args.diagram}): {sweep.describe()}")
    print(f"signals   reference {s.reference}, actual {s.actual}, "
          f"torque {s.torque or '(none: no torque metrics)'}")  # fmt: skip
    engine = make_engine(args, prepared.spec.settings)
    try:
        from cosim.sweep.driver import chunk_size

        size = args.chunk or chunk_size(prepared, len(prepared.runs), engine.workers)
        print(f"engine    {engine.name}")
        print(f"mode      {prepared.mode} ({size} run{'s' if size != 1 else ''} per task)")
        sys.stdout.flush()
        bar = RunProgress()
        try:
            result = run_sweep(
                prepared,
                engine,
                out=out,
                resume=args.resume,
                chunk=args.chunk,
                save_results=args.save_results,
                progress=bar,
                note=lambda line: print(f"note      {line}", flush=True),
            )
        finally:
            bar.close()
    finally:
        engine.shutdown()
    n_failed = len(result.failed)
    kept = len(result.rows) - result.executed
    resumed = f" ({kept:,} kept from the table)" if kept else ""
    print(f"done      {len(result.rows):,} runs{resumed} in {result.wall:.1f} s: "
          f"{len(result.rows) - n_failed:,} ok, {n_failed:,} failed")  # fmt: skip
    for row in result.failed[:3]:
        print(f"failed    run {row.index}: {row.error}")
    if n_failed > 3:
        print(f"failed    ... {n_failed - 3} more (the table's error column)")
    files = str(result.table) + (f", {result.parquet}" if result.parquet else "")
    print(f"table     {files}")
    best = result.best(args.best)
    if best is not None:
        from cosim.sweep.driver import _describe

        print(f"best      run {best.index} by {args.best} = {best.metrics[best_column]:.6g}: "
              f"{_describe(prepared.keys, best.values)}")  # fmt: skip
    if not args.no_plot and n_failed < len(result.rows):
        from cosim.figures.sweep import save_sweep_figure

        path = save_sweep_figure(result, args.best, out)
        print(f"figures   {path}")
    return 1 if n_failed == len(result.rows) and result.rows else 0
