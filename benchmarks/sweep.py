"""Sweep benchmark: one gain sweep of servo_step through every engine, beside a plain loop
over ``simulate`` and python-control's step responses of the same loops; a Monte Carlo
of arm_quintic.

Run from the repository root (about 4 minutes on 2 free cores; never run by the tests)::

    python benchmarks/sweep.py                 # --runs N, --arm-runs N, --no-arm, --no-dask

1. **servo_step gain sweep**: ``pid.kp`` (40 values) x ``pid.kd`` (25 values) = 1,000
   runs of 1 s at 1 kHz (1,001 ticks; PID + bench ServoPlant, 10 RK4 sub-steps a tick).
   Timed end to end (pool and cluster start included; the diagram's loops compiled once
   before, in the shared cache):

   * a plain Python loop: ``simulate(load_diagram(path, overrides))`` per run + numpy ISE;
   * ``run_sweep`` serial per-run (``Serial()``, ``batch="off"``) — the baseline of the
     targets;
   * the local pool of 2 processes, per-run and batched;
   * batched ensembles in this process (one core);
   * a Dask LocalCluster of 2 workers, per-run and batched (its start timed apart, and
     the same sweep again on the started cluster);
   * python-control: the 1,000 closed loops ``feedback(C(z) P(z), 1)`` (the spec's
     discrete PID, ``cosim.servo.discrete_pid``, and the zero-order-hold plant) through
     one ``control.step_response`` call on the list of systems.

   Every sweep's table must be the same bytes; the plain loop's ISE equals the sweep's
   (1e-12), python-control's equals it to the plant's integration error (RK4 against the
   exact ZOH). Where the batch's time goes: building the member blocks, the batch set-up
   (every block's ``kernel_params`` per member, stacking), the compiled loop, the metrics.

2. **arm_quintic Monte Carlo**: 1,000 runs (8 s at 1 kHz: planner, 6-wide PID, rigid
   drives, the UR5e) with the payload ``arm.payload_mass=±20%`` of 3 kg, batched on the
   local pool; per-run serial on 20 runs for the per-run cost.

Every row also says how many cores the machine gave it: (CPU time of this process + of
its ended worker processes) / wall (worker processes from a forkserver, after a Dask
client left threads behind, are not this process's children: not counted). On 2 cores
shared with other jobs a pool may get one core; quote ratios with that column.

Targets (issue 12): local pool >= 1.7x faster than serial on 2 cores; batched >= 50x
faster than serial per-run; a Dask LocalCluster within 1.3x of the local pool; the arm
Monte Carlo <= 60 s.
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from _common import fmt_time, table

ROOT = Path(__file__).resolve().parents[1]
SERVO_STEP = ROOT / "models" / "diagrams" / "servo_step.toml"
ARM = ROOT / "models" / "diagrams" / "arm_quintic.toml"
COMMAND = "python benchmarks/sweep.py"


def _grid(runs: int) -> tuple[list[float], list[float]]:
    n_kd = 25 if runs >= 100 else max(1, runs // 4)
    n_kp = max(1, runs // n_kd)
    kp = [float(v) for v in np.linspace(500.0, 2500.0, n_kp)]
    kd = [float(v) for v in np.linspace(30.0, 90.0, n_kd)]
    return kp, kd


def _sweep_args(kp: list[float], kd: list[float]) -> list[str]:
    return [f"pid.kp={kp!r}", f"pid.kd={kd!r}"]


def _children_cpu() -> float:
    """CPU seconds of this process's ended (waited-for) child processes."""
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _timed(fn):  # type: ignore[no-untyped-def]
    """``(result, wall, CPU of this process, CPU of child processes that ended)``."""
    c, k = time.process_time(), _children_cpu()
    t = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t, time.process_time() - c, _children_cpu() - k


def plain_loop(kp: list[float], kd: list[float]) -> np.ndarray:
    """What a user writes without cosim.sweep: load, simulate, numpy."""
    from cosim.config import load_diagram
    from cosim.core.master import simulate

    out = []
    for a in kp:
        for b in kd:
            r = simulate(load_diagram(SERVO_STEP, {"pid.kp": a, "pid.kd": b}), engine="compiled")
            e = r["ref.y"] - r["servo.theta"]
            out.append(1e-3 * float(np.sum(e[:-1] ** 2)))
    return np.array(out)


def control_loops(kp: list[float], kd: list[float]) -> tuple[np.ndarray, float, float]:
    """ISE of python-control's step responses of the same sampled loops: (ise, build, step)."""
    import tomllib

    import control

    from cosim.servo import discrete_pid
    from cosim.servo.pid import PIDGains

    pid = tomllib.loads(SERVO_STEP.read_text())["blocks"]["pid"]
    servo = tomllib.loads(SERVO_STEP.read_text())["blocks"]["servo"]
    N = servo["gear_ratio"]
    J, B = N * N * servo["rotor_inertia"], N * N * servo["motor_viscous"]
    h = 1e-3
    t0 = time.perf_counter()
    P = control.sample_system(control.tf([1.0], [J, B, 0.0]), h, "zoh")
    loops = [
        control.feedback(discrete_pid(PIDGains(a, pid["ki"], b, pid["tf"]), h) * P, 1)
        for a in kp
        for b in kd
    ]
    build = time.perf_counter() - t0
    t = np.arange(901) * h  # the step at 0.1 s: 900 ticks after it
    t0 = time.perf_counter()
    resp = control.step_response(loops, t)
    step = time.perf_counter() - t0
    ys = [np.asarray(r.outputs).reshape(-1) for r in resp]
    amp = 0.1  # the diagram's step
    ise = np.array([h * float(np.sum((amp - amp * y[:-1]) ** 2)) for y in ys])
    return ise, build, step


def breakdown(p, runs: int) -> list[list[str]]:  # type: ignore[no-untyped-def]
    """Where a batch of ``runs`` members spends its time (one process, one thread)."""
    from cosim.core.batch import simulate_batch
    from cosim.sweep.metrics import compute
    from cosim.sweep.runner import Job, member, template

    job = Job(p.token, p.spec, p.keys, p.bases, tuple(p.runs[:runs]), p.signals, True)
    d = template(job)
    t = time.perf_counter()
    variants = [member(job, r)[1] for r in job.runs]
    t_blocks = time.perf_counter() - t
    t = time.perf_counter()
    batch = simulate_batch(d, variants, record=p.signals.record, parallel=False)
    t_batch = time.perf_counter() - t
    t = time.perf_counter()
    s = p.signals
    compute(batch.signal(s.reference), batch.signal(s.actual), 1e-3, batch.signal(s.torque))
    t_metrics = time.perf_counter() - t
    total = t_blocks + t_batch + t_metrics
    rows = []
    for what, sec in (
        ("member blocks (loader, cached by value)", t_blocks),
        ("batch set-up (kernel_params of every block per member, stacking)", t_batch - batch.wall),
        ("the compiled loop", batch.wall),
        ("metrics (one compiled function)", t_metrics),
    ):
        rows.append([what, fmt_time(sec / runs), f"{100 * sec / total:.0f} %"])
    return rows


def servo_benchmark(runs: int, dask: bool) -> None:
    from cosim.sweep.driver import prepare, run_sweep
    from cosim.sweep.engines import DaskEngine, LocalPool, Serial
    from cosim.sweep.spec import make_sweep

    kp, kd = _grid(runs)
    n = len(kp) * len(kd)
    sweep = make_sweep(_sweep_args(kp, kd), [], None, None)
    print(f"servo_step: {n} runs (pid.kp {len(kp)} x pid.kd {len(kd)}), 1 s at 1 kHz each")
    t = time.perf_counter()
    per_run = prepare(SERVO_STEP, sweep, batch="off")
    batched = prepare(SERVO_STEP, sweep, batch="auto")
    print(f"  prepare (checks, probe batch, loops compiled or loaded): "
          f"{time.perf_counter() - t:.1f} s; {batched.mode}")  # fmt: skip
    work = Path(tempfile.mkdtemp(prefix="cosim-sweep-bench-"))
    tables: dict[str, bytes] = {}
    rows = []

    def run(name: str, p, engine, start: float = 0.0, own: bool = False) -> float:  # type: ignore[no-untyped-def]
        """One sweep into its own table; ``own``: ``engine`` is a factory whose engine
        is started and shut down inside the timing (its children's CPU time counted)."""
        out = work / name.replace(" ", "_").replace(",", "")

        def go() -> None:
            e = engine() if own else engine
            try:
                run_sweep(p, e, out=out)
            finally:
                if own:
                    e.shutdown()

        _, wall, cpu, kids = _timed(go)
        tables[name] = (out / "sweep.csv").read_bytes()
        wall += start
        cores = f"{(cpu + kids) / wall:.2f}" if own or isinstance(engine, Serial) else "-"
        rows.append([name, f"{wall:.2f} s", f"{cpu:.2f} s", f"{kids:.2f} s" if own else "-",
                     cores, fmt_time(wall / n)])  # fmt: skip
        return wall

    plain, wall, cpu, _ = _timed(lambda: plain_loop(kp, kd))
    rows.append(["plain loop over simulate (load_diagram + simulate + numpy)", f"{wall:.2f} s",
                 f"{cpu:.2f} s", "-", f"{cpu / wall:.2f}", fmt_time(wall / n)])  # fmt: skip
    t_plain = wall
    t_serial = run("sweep serial, per-run", per_run, Serial())
    t_batch1 = run("sweep batched, this process (1 core)", batched, Serial())
    t_pool = run("sweep local pool (2 processes), per-run", per_run, lambda: LocalPool(2), own=True)
    t_poolb = run(
        "sweep local pool (2 processes), batched", batched, lambda: LocalPool(2), own=True
    )
    t_dask = t_daskb = t_daskw = float("nan")
    start_dask = float("nan")
    if dask:
        t = time.perf_counter()
        engine = DaskEngine(local_workers=2)
        start_dask = time.perf_counter() - t
        try:
            t_dask = run(
                "sweep Dask LocalCluster (2 workers), per-run", per_run, engine, start_dask
            )
            t_daskw = run("  the same again on the started cluster", per_run, engine)
            t_daskb = run("sweep Dask LocalCluster (2 workers), batched", batched, engine)
        finally:
            engine.shutdown()
    ise_c, build, step = control_loops(kp, kd)
    rows.append(["python-control: build 1000 discrete closed loops", f"{build:.2f} s", "", "",
                 "", fmt_time(build / n)])  # fmt: skip
    rows.append(["python-control: step_response(list of loops)", f"{step:.2f} s", "", "", "",
                 fmt_time(step / n)])  # fmt: skip
    print(table(["what", "wall", "CPU here", "CPU workers", "cores used", "per run"], rows))
    print(
        "  (cores used = CPU time of this process and of its ended worker processes / wall:"
        " what the machine gave; on 2 cores shared with other jobs it can stay near 1)"
    )
    first = next(iter(tables.values()))
    same = all(v == first for v in tables.values())
    from cosim.sweep import table as tbl

    t_ = tbl.read_table(work / "sweep_serial_per-run" / "sweep.csv")
    ise = np.array(t_.values("ise"))
    print(f"  every table identical: {same} ({len(tables)} tables)")
    print(f"  plain loop ISE vs sweep ISE: max rel diff {np.max(np.abs(plain / ise - 1)):.1e}")
    # before the step r = y = 0 in the diagram: both sum the 900 ticks after it
    diff = np.max(np.abs(ise_c / ise - 1))
    print(f"  python-control ISE vs sweep ISE: max rel diff {diff:.1e} (exact ZOH vs RK4)")
    print("ratios (targets):")
    print(f"  local pool / serial per-run:        {t_serial / t_pool:5.2f}x   (>= 1.7)")
    print(f"  batched pool / serial per-run:      {t_serial / t_poolb:5.2f}x   (>= 50)")
    print(f"  batched 1 core / serial per-run:    {t_serial / t_batch1:5.2f}x")
    print(f"  plain loop / serial per-run:        {t_plain / t_serial:5.2f}x")
    if dask:
        print(f"  Dask LocalCluster / local pool:     {t_dask / t_pool:5.2f}x   (<= 1.3; "
              f"its start {start_dask:.1f} s included)")  # fmt: skip
        print(f"  Dask, started cluster / local pool: {t_daskw / t_pool:5.2f}x")
        print(f"  Dask batched / local pool batched:  {t_daskb / t_poolb:5.2f}x")
    print(f"  python-control step_response / batched pool: {step / t_poolb:5.2f}x")
    print("where a batch's time goes (200 members, one process):")
    print(table(["part", "per member", "share"], breakdown(batched, min(200, n))))
    shutil.rmtree(work, ignore_errors=True)


def arm_benchmark(runs: int) -> None:
    from cosim.sweep.driver import prepare, run_sweep
    from cosim.sweep.engines import LocalPool, Serial
    from cosim.sweep.spec import make_sweep

    fixed = {"arm.payload_mass": 3.0}
    sweep = make_sweep([], ["arm.payload_mass=±20%"], runs, seed=0)
    print(f"\narm_quintic Monte Carlo: {runs} runs, payload 3 kg ±20 %, 8 s at 1 kHz each")
    t = time.perf_counter()
    p = prepare(ARM, sweep, fixed=fixed)
    took = time.perf_counter() - t
    print(f"  prepare (the first ever compiles the batch function): {took:.1f} s; {p.mode}")
    small = prepare(ARM, make_sweep([], ["arm.payload_mass=±20%"], 20, seed=0), fixed=fixed,
                    batch="off")  # fmt: skip
    _, wall1, cpu1, _ = _timed(lambda: run_sweep(small, Serial()))

    def go():  # type: ignore[no-untyped-def]
        pool = LocalPool(2)
        try:
            return run_sweep(p, pool)
        finally:
            pool.shutdown()

    res, wall, cpu, kids = _timed(go)
    m = res.metric("max_error")
    print(table(["what", "wall", "CPU", "cores used", "per run"], [
        ["per-run serial, 20 runs", f"{wall1:.2f} s", f"{cpu1:.2f} s", f"{cpu1 / wall1:.2f}",
         fmt_time(wall1 / 20)],
        [f"batched, local pool of 2, {runs} runs (target <= 60 s)", f"{wall:.1f} s",
         f"{cpu + kids:.1f} s", f"{(cpu + kids) / wall:.2f}", fmt_time(wall / runs)],
    ]))  # fmt: skip
    print(f"  {len(res.failed)} failed; max tracking error over the payloads: median "
          f"{np.median(m) * 1e3:.3f} mrad, 5-95 % {np.quantile(m, 0.05) * 1e3:.3f}-"
          f"{np.quantile(m, 0.95) * 1e3:.3f} mrad")  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=1000)
    ap.add_argument("--arm-runs", type=int, default=1000)
    ap.add_argument("--no-arm", action="store_true")
    ap.add_argument("--no-dask", action="store_true")
    args = ap.parse_args()
    print(f"{COMMAND}   ({os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f}, "
          f"python {sys.version.split()[0]})")  # fmt: skip
    servo_benchmark(args.runs, not args.no_dask)
    if not args.no_arm:
        arm_benchmark(args.arm_runs)


if __name__ == "__main__":
    main()
