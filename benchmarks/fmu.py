"""The FMU block against the peers: 10,000 ticks of 1 ms of the servo FMU, alone and in a
loop of two FMUs, side by side in one run.

Run from the repository root (a minute or two; never run by the tests)::

    python benchmarks/fmu.py                # --steps N, --repeats N

Three workloads on the servo FMU (fmus/servo):

1. **rigid**: the servo in rigid mode (its 1 kHz torque loop, 10 classical RK4 sub-steps
   a step: the model's own work) under a sine command, reading ``tau`` and ``current``;
2. **bench**: bench mode with one RK4 sub-step, so the call overhead shows;
3. **two FMUs**: the servo on a bench (command u = 1 N m, a start value) whose load is a
   torsion spring computed by a second FMU (fmus/feedthrough: ``y3 = u1 + u2``), coupled
   both ways: theta -> u1, y3 -> tau_load.

Each is run as a cosim diagram (a Sine source and the FMU block; the two FMU blocks) in
the **interpreted** and the **compiled** engine (the loop cached, as a second run finds
it), and by the peers on the same FMUs and the same values: a hand-written loop over
fmpy's ``FMU2Slave`` (setReal, doStep, getReal: how a Python master calls an FMU), a
numba loop over the same C functions through :mod:`cosim.fmu.capi` (the floor a
compiled loop can reach; ``benchmarks/fmu_raw.py`` has it and a C driver), and ecospy
0.7.2's C++ master (``sim.step(N)``, its input held; skipped with a note when it cannot
load: it needs ``tbb`` from PyPI on the library path). Every loop's outputs are checked
to be cosim's (bit for bit; ecospy only for plausibility: it holds its input and couples
two FMUs its own way) before anything is timed.

Printed: µs per step (median of the repeats, wall clock; cosim's includes setting up the
run: binding, instantiating, initializing) and the ratios behind the targets: the
interpreted block at most 1.2x the hand fmpy loop, the compiled one at most 2x the numba
floor and faster than ecospy.

**Isolated FMUs** (``isolate = true``; ``--isolate`` runs this section alone): the bench
workload (2.) with the servo in a child process, beside the same block in process, both
engines, the results checked bit for bit first: CPU per step beyond the run's set-up,
this process's and the child's (the child's counted once it is reaped: each measured run
builds, runs and closes its diagram), and the ratio isolated ÷ in process; first the
handshake alone (one byte each way with a forked child) over two pipes (what the block
uses), two semaphores (a bounded wait) and a socketpair.

Exported FMUs (``cosim fmu export``; ``--export`` runs these sections alone):

4. **export time**: ``cosim fmu export arm`` of arm_quintic's UR5e (ur5e_motors.toml), a
   fresh interpreter, the C compile (gcc -O2) included: wall clock, target <= 10 s;
5. **arm doStep in the compiled loop**: 8 s at 1 ms of the exported arm FMU (an FMU block)
   against the ArmDynamics block it was exported from (the same RK4 sub-step), both in
   the compiled engine under the same held torque: CPU per step beyond the run's set-up,
   target FMU <= 1.5x block;
6. **fmpy and pybullet**: fmpy's ``simulate_fmu`` (Co-Simulation, 1 ms) running the
   exported arm FMU on arm_quintic's recorded torques for 8 s, beside pybullet (DIRECT,
   1e-4 s steps, the same torques; the arm without its motors, which URDF cannot carry).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np
from _common import measure, table
from fmu_raw import DT, fmpy_loop, make_numba_loop

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from cosim.blocks import Sine  # noqa: E402
from cosim.blocks.fmu import FMU  # noqa: E402
from cosim.core.diagram import Diagram, Settings  # noqa: E402
from cosim.core.master import simulate  # noqa: E402
from cosim.fmu.build import build  # noqa: E402
from cosim.fmu.capi import Fmi2Library  # noqa: E402

# value references (fmus/servo, fmus/feedthrough)
VR_U, VR_TAU_LOAD, VR_THETA, VR_SUBSTEPS, VR_MODE = 1, 2, 6, 21, 22
VR_U1, VR_Y3 = 1, 5


def one_fmu_diagram(fmu: Path, mode: int, substeps: int, frequency: float) -> Diagram:
    d = Diagram("one_fmu").add(
        Sine("s", amplitude=30.0, frequency=frequency, unit="N m"),
        FMU(
            "servo",
            path=str(fmu),
            inputs=["u"],
            outputs=["tau", "current"],
            parameters={"mode": mode, "substeps": substeps},
        ),
    )
    d.connect("s.y -> servo.u")
    return d


def two_fmu_diagram(servo: Path, spring: Path) -> Diagram:
    d = Diagram("two_fmus").add(
        FMU(
            "servo",
            path=str(servo),
            inputs=["tau_load"],
            outputs=["theta"],
            parameters={"mode": 2, "substeps": 1, "u": 1.0},
        ),
        FMU("spring", path=str(spring), inputs=["u1"], outputs=["y3"]),
    )
    d.connect("servo.theta -> spring.u1").connect("spring.y3 -> servo.tau_load")
    return d


# ---------------------------------------------------------------------------- two FMUs


def fmpy_two(servo_dir: Path, spring_dir: Path, guids: tuple[str, str], steps: int) -> np.ndarray:
    """The hand fmpy loop of the two FMUs, in cosim's Gauss-Seidel order."""
    from fmpy.fmi2 import FMU2Slave

    a = FMU2Slave(guid=guids[0], unzipDirectory=str(servo_dir), modelIdentifier="servo")
    b = FMU2Slave(guid=guids[1], unzipDirectory=str(spring_dir), modelIdentifier="feedthrough")
    a.instantiate()
    b.instantiate()
    a.setupExperiment(startTime=0.0)
    a.setInteger([VR_MODE, VR_SUBSTEPS], [2, 1])
    a.setReal([VR_U], [1.0])
    b.setupExperiment(startTime=0.0)
    for f in (a, b):
        f.enterInitializationMode()
        f.exitInitializationMode()
    theta = np.empty(steps + 1)
    vt, vl, vu1, vy3 = [VR_THETA], [VR_TAU_LOAD], [VR_U1], [VR_Y3]
    for k in range(steps + 1):
        th = a.getReal(vt)
        theta[k] = th[0]
        b.setReal(vu1, th)
        y3 = b.getReal(vy3)
        if k < steps:
            a.setReal(vl, y3)
            a.doStep(k * DT, DT)
            b.doStep(k * DT, DT)
    for f in (a, b):
        f.terminate()
        f.freeInstance()
    return theta


def make_numba_two(a: Fmi2Library, b: Fmi2Library):  # type: ignore[no-untyped-def]
    """The same loop in numba over the C functions (the floor of a compiled master)."""
    import numba

    get_a, set_a, step_a = a.fmi2GetReal, a.fmi2SetReal, a.fmi2DoStep
    get_b, set_b, step_b = b.fmi2GetReal, b.fmi2SetReal, b.fmi2DoStep

    @numba.njit
    def loop(ia, ib, vr, buf, theta, dt):  # type: ignore[no-untyped-def]
        n = theta.size - 1
        p = vr.ctypes.data  # [theta, tau_load, u1, y3]
        for k in range(n + 1):
            s = get_a(ia, p, 1, buf[0:].ctypes.data)
            theta[k] = buf[0]
            s |= set_b(ib, p + 8, 1, buf[0:].ctypes.data)
            s |= get_b(ib, p + 12, 1, buf[1:].ctypes.data)
            if k < n:
                s |= set_a(ia, p + 4, 1, buf[1:].ctypes.data)
                s |= step_a(ia, k * dt, dt, 1)
                s |= step_b(ib, k * dt, dt, 1)
            if s > 1:
                return k
        return n + 1

    vr = np.array([VR_THETA, VR_TAU_LOAD, VR_U1, VR_Y3], dtype=np.uint32)

    def run(steps: int) -> np.ndarray:
        ia, ib = a.instantiate("servo"), b.instantiate("spring")
        a.set_integer(ia, np.array([VR_MODE, VR_SUBSTEPS], np.uint32), np.array([2, 1], np.int32))
        a.set_real(ia, np.array([VR_U], np.uint32), np.array([1.0]))
        a.setup(ia)
        b.setup(ib)
        theta = np.empty(steps + 1)
        done = loop(ia, ib, vr, np.zeros(2), theta, DT)
        a.free(ia)
        b.free(ib)
        if done != steps + 1:
            raise RuntimeError(f"step {done} failed")
        return theta

    return run


def _ecospy():  # type: ignore[no-untyped-def]
    """ecospy, with the tbb library it needs loaded first (from the tbb wheel)."""
    import ctypes
    import importlib.metadata as md

    try:
        for f in md.files("tbb") or []:
            if f.name.startswith("libtbb.so"):
                ctypes.CDLL(str(f.locate()), mode=ctypes.RTLD_GLOBAL)
                break
    except md.PackageNotFoundError:
        pass
    import ecospy

    return ecospy


#: medians [s] of (wall, CPU) of a run of N steps and CPU of a run of none, or why not
Timed = tuple[float, float, float] | str


def ecospy_run(
    models: dict[str, Path],
    connections: list[tuple[str, str]],
    parameters: dict[str, float],
    steps: int,
    repeats: int,
    check: str,
) -> Timed:
    """ecospy's C++ master stepping the models ``steps`` times (``sim.step(N)``; inputs
    not connected are held): medians of the stepping's wall and CPU seconds, or why it was
    skipped. ``check`` must end finite and within (0, 20) in magnitude."""
    try:
        ecospy = _ecospy()
    except (OSError, ImportError) as exc:
        return f"skipped: {type(exc).__name__}: {exc}"
    wall, cpu = [], []
    for _ in range(repeats):
        with ecospy.EcosSimulationStructure() as ss:
            for name, path in models.items():
                ss.add_model(name, str(path))
            for src, dst in connections:
                ss.make_real_connection(src, dst)
            ss.add_parameter_set("init", parameters)
            with ecospy.EcosSimulation(structure=ss, step_size=DT) as sim:
                sim.init(parameter_set="init")
                c, t = time.process_time(), time.perf_counter()
                sim.step(steps)
                wall.append(time.perf_counter() - t)
                cpu.append(time.process_time() - c)
                value = sim.get_real(check)
                sim.terminate()
        if not (math.isfinite(value) and 0.0 < abs(value) < 20.0):
            return f"skipped: ecospy's run ended at {check} = {value}"
    return float(np.median(wall)), float(np.median(cpu)), 0.0  # sim.step alone: no set-up


# ---------------------------------------------------------------------------- the run


def _timed(fn, steps: int, repeats: int) -> Timed:  # type: ignore[no-untyped-def]
    """``fn(n)`` runs n steps (set-up and tear-down included): the medians of N steps
    and the CPU median of none (what a run costs beyond its steps)."""
    full = measure(lambda: fn(steps), repeats=repeats)
    empty = measure(lambda: fn(0), repeats=repeats)
    return full.median, full.cpu_median, empty.cpu_median


def _per_step(value: Timed, steps: int) -> float:
    """CPU seconds per step beyond the run's set-up (nan if not measured)."""
    return (value[1] - value[2]) / steps if isinstance(value, tuple) else float("nan")


HEADERS = [
    "loop",
    "µs/step CPU",
    "run CPU/steps",
    "run wall/steps",
    "÷ fmpy",
    "÷ numba",
]


def _report(label: str, t: dict[str, Timed], names: dict[str, str], steps: int) -> None:
    rows = []
    for key, value in t.items():
        if isinstance(value, str):
            rows.append([names[key], value, "", "", "", ""])
            continue
        wall, cpu, _ = value
        per = _per_step(value, steps)
        rows.append(
            [
                names[key],
                f"{per * 1e6:.3f}",
                f"{cpu / steps * 1e6:.3f}",
                f"{wall / steps * 1e6:.3f}",
                f"{per / _per_step(t['fmpy'], steps):.2f}",
                f"{per / _per_step(t['numba'], steps):.2f}",
            ]
        )
    print(f"\n{label}")
    print(table(HEADERS, rows))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=10_000)
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--export", action="store_true", help="only the exported-FMU sections")
    parser.add_argument("--isolate", action="store_true", help="only the isolated-FMU section")
    args = parser.parse_args()
    steps, repeats = args.steps, args.repeats
    if args.export:
        export_sections(min(repeats, 3))
        return
    if args.isolate:
        isolate_section(steps, repeats)
        return
    t_end = steps * DT

    work = Path(tempfile.mkdtemp(prefix="cosim-bench-fmu-block-"))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        servo = build("servo", work)
        spring = build("feedthrough", work)
    lib = Fmi2Library.from_fmu(servo, work / "servo")
    lib_spring = Fmi2Library.from_fmu(spring, work / "spring")
    numba_loop = make_numba_loop(lib)
    frequency = 0.01 / (2 * math.pi * DT)  # u_k = 30 sin(0.01 k), as in fmu_raw.py
    summary: list[tuple[str, dict[str, Timed]]] = []
    names = {
        "fmpy": "hand fmpy loop (FMU2Slave setReal+doStep+getReal)",
        "numba": "numba loop over capi (the floor)",
        "ecospy": "ecospy 0.7.2 sim.step(N)",
        "interpreted": "cosim FMU block, interpreted engine",
        "compiled": "cosim FMU block, compiled engine",
    }

    print(f"servo FMU, {steps:,} steps of {DT * 1e3:g} ms, median of {repeats}")
    for mode, substeps, label in (
        (0, 10, "one FMU, rigid mode, 10 RK4 sub-steps (the model's work)"),
        (2, 1, "one FMU, bench mode, 1 RK4 sub-step (the call overhead)"),
    ):
        d = one_fmu_diagram(servo, mode, substeps, frequency)
        ours = {e: simulate(d, t_end, DT, engine=e) for e in ("interpreted", "compiled")}
        a, b = ours["interpreted"], ours["compiled"]
        if not np.array_equal(a.data, b.data):
            raise SystemExit(f"the engines differ ({label})")
        u = np.ascontiguousarray(a["s.y"][:steps, 0])
        ref = fmpy_loop(servo, work / "servo", str(lib.guid), u, substeps, mode)
        # fmpy's loop reads after doStep, before the next input: a state output (rigid tau)
        # is the next tick's, a feedthrough output (current; bench tau) this tick's input's
        tau = a["servo.tau"][1:, 0] if mode == 0 else a["servo.tau"][:steps, 0]
        if not (
            np.array_equal(tau, ref[:, 0])
            and np.array_equal(a["servo.current"][:steps, 0], ref[:, 1])
        ):
            raise SystemExit(f"the FMU block differs from the hand fmpy loop ({label})")
        if not np.array_equal(numba_loop(u, substeps, mode), ref):
            raise SystemExit(f"the numba loop differs from the hand fmpy loop ({label})")
        t: dict[str, Timed] = {}
        unzipped, guid = work / "servo", str(lib.guid)
        t["fmpy"] = _timed(
            lambda n, s=substeps, m=mode, u=u, z=unzipped, g=guid: fmpy_loop(
                servo, z, g, u[:n], s, m
            ),
            steps,
            repeats,
        )
        t["numba"] = _timed(
            lambda n, s=substeps, m=mode, u=u: numba_loop(u[:n], s, m), steps, repeats
        )
        t["ecospy"] = ecospy_run(
            {"servo": servo},
            [],
            {"servo::substeps": substeps, "servo::mode": mode, "servo::u": 10.0},
            steps,
            repeats,
            "servo::tau",
        )
        for engine in ("interpreted", "compiled"):
            t[engine] = _timed(
                lambda n, e=engine, d=d: simulate(d, n * DT, DT, engine=e), steps, repeats
            )
        d.close()
        _report(label, t, {**names, "ecospy": names["ecospy"] + ", input held"}, steps)
        summary.append((label, t))

    d = two_fmu_diagram(servo, spring)
    ours = {e: simulate(d, t_end, DT, engine=e) for e in ("interpreted", "compiled")}
    a, b = ours["interpreted"], ours["compiled"]
    if not np.array_equal(a.data, b.data):
        raise SystemExit("the engines differ (two FMUs)")
    guids = (str(lib.guid), str(lib_spring.guid))
    ref = fmpy_two(work / "servo", work / "spring", guids, steps)
    numba_two = make_numba_two(lib, lib_spring)
    if not np.array_equal(a["servo.theta"][:, 0], ref):
        raise SystemExit("the FMU blocks differ from the hand fmpy loop (two FMUs)")
    if not np.array_equal(numba_two(steps), ref):
        raise SystemExit("the numba loop differs from the hand fmpy loop (two FMUs)")
    t = {}
    t["fmpy"] = _timed(
        lambda n: fmpy_two(work / "servo", work / "spring", guids, n), steps, repeats
    )
    t["numba"] = _timed(numba_two, steps, repeats)
    t["ecospy"] = ecospy_run(
        {"servo": servo, "spring": spring},
        [("servo::theta", "spring::u1"), ("spring::y3", "servo::tau_load")],
        {"servo::mode": 2, "servo::substeps": 1, "servo::u": 1.0},
        steps,
        repeats,
        "servo::theta",
    )
    for engine in ("interpreted", "compiled"):
        t[engine] = _timed(lambda n, e=engine: simulate(d, n * DT, DT, engine=e), steps, repeats)
    d.close()
    label = "two FMUs in a loop (the servo on a bench, a spring FMU), 1 sub-step"
    two = {
        "fmpy": "hand fmpy loop (2 FMU2Slaves, 6 calls a step)",
        "numba": "numba loop over capi (the floor)",
        "ecospy": "ecospy 0.7.2 sim.step(N), two connected models",
        "interpreted": "cosim FMU blocks, interpreted engine",
        "compiled": "cosim FMU blocks, compiled engine",
    }
    _report(label, t, two, steps)
    summary.append((label, t))

    print("\ntargets (this run; CPU time per step beyond each run's set-up)")
    rows = []
    for label, t in summary:

        def per(key: str, t: dict[str, Timed] = t) -> float:
            return _per_step(t[key], steps)

        eco = "n/a" if isinstance(t["ecospy"], str) else f"{per('compiled') / per('ecospy'):.2f}"
        rows.append(
            [
                label.split(" (")[0],
                f"{per('interpreted') / per('fmpy'):.2f} (<= 1.2)",
                f"{per('compiled') / per('numba'):.2f} (<= 2)",
                f"{eco} (< 1)",
            ]
        )
    print(table(["workload", "interpreted ÷ fmpy", "compiled ÷ numba", "compiled ÷ ecospy"], rows))
    isolate_section(steps, repeats)
    export_sections(min(repeats, 3))


# ------------------------------------------------------------------- isolated FMUs


def _cpu_with_children() -> float:
    """CPU seconds of this process and of its reaped children."""
    import resource

    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def _round_trips(kind: str, n: int) -> tuple[float, float]:
    """(wall, CPU of both processes) per round trip of a one-byte handshake with a forked
    child: two pipes (what the isolated block uses), two semaphores, one socketpair."""
    import multiprocessing as mp
    import socket

    if kind == "semaphores":
        ctx = mp.get_context("fork")
        ping, pong = ctx.Semaphore(0), ctx.Semaphore(0)
        pid = os.fork()
        if pid == 0:
            for _ in range(n):
                ping.acquire()
                pong.release()
            os._exit(0)
        c, t = _cpu_with_children(), time.perf_counter()
        for _ in range(n):
            ping.release()
            pong.acquire(timeout=5.0)  # a bounded wait, as a timeout needs
        wall = time.perf_counter() - t
        os.waitpid(pid, 0)
        return wall / n, (_cpu_with_children() - c) / n
    if kind == "pipes":
        (r1, w1), (r2, w2) = os.pipe(), os.pipe()
        theirs, ours = (r1, w2), (w1, r2)
    else:
        p, q = socket.socketpair()
        theirs, ours = (q.fileno(), q.fileno()), (p.fileno(), p.fileno())
    pid = os.fork()
    if pid == 0:
        for _ in range(n):
            os.read(theirs[0], 1)
            os.write(theirs[1], b"\0")
        os._exit(0)
    c, t = _cpu_with_children(), time.perf_counter()
    for _ in range(n):
        os.write(ours[0], b"\1")
        os.read(ours[1], 1)
    wall = time.perf_counter() - t
    os.waitpid(pid, 0)
    return wall / n, (_cpu_with_children() - c) / n


def isolate_section(steps: int, repeats: int) -> None:
    """The isolated-FMU section of the module docstring."""
    rows = []
    for kind in ("pipes", "semaphores", "socketpair"):
        best = min((_round_trips(kind, steps) for _ in range(repeats)), key=lambda v: v[1])
        rows.append([kind, f"{best[1] * 1e6:.2f}", f"{best[0] * 1e6:.2f}"])
    print(f"\nhandshake with a forked child, {steps:,} round trips, best of {repeats}")
    print(table(["channel", "µs CPU (both)", "µs wall"], rows))
    work = Path(tempfile.mkdtemp(prefix="cosim-bench-fmu-isolate-"))
    servo = build("servo", work)
    frequency = 0.01 / (2 * math.pi * DT)

    def diagram(isolate: bool) -> Diagram:
        d = Diagram("one_fmu").add(
            Sine("s", amplitude=30.0, frequency=frequency, unit="N m"),
            FMU("servo", path=str(servo), inputs=["u"], outputs=["tau", "current"],
                parameters={"mode": 2, "substeps": 1}, isolate=isolate),
        )  # fmt: skip
        return d.connect("s.y -> servo.u")

    def run(isolate: bool, engine: str, n: int) -> Any:
        with diagram(isolate) as d:
            return simulate(d, max(n, 1) * DT, DT, engine=engine)

    def timed(isolate: bool, engine: str) -> tuple[float, float]:
        """Medians of (wall, CPU with the child) per step beyond a 1-step run."""
        walls: dict[int, list[float]] = {steps: [], 1: []}
        cpus: dict[int, list[float]] = {steps: [], 1: []}
        run(isolate, engine, steps)  # warm-up
        for _ in range(repeats):
            for n in (steps, 1):
                c, t = _cpu_with_children(), time.perf_counter()
                run(isolate, engine, n)
                walls[n].append(time.perf_counter() - t)
                cpus[n].append(_cpu_with_children() - c)
        wall = (np.median(walls[steps]) - np.median(walls[1])) / (steps - 1)
        cpu = (np.median(cpus[steps]) - np.median(cpus[1])) / (steps - 1)
        return float(wall), float(cpu)

    rows = []
    for engine in ("interpreted", "compiled"):
        a, b = run(False, engine, steps), run(True, engine, steps)
        if not np.array_equal(a.data, b.data):
            raise SystemExit(f"the isolated FMU differs from the FMU in process ({engine})")
        inside, isolated = timed(False, engine), timed(True, engine)
        rows.append([f"in process, {engine}", f"{inside[1] * 1e6:.2f}",
                     f"{inside[0] * 1e6:.2f}", "1.00"])  # fmt: skip
        rows.append([f"isolated, {engine}", f"{isolated[1] * 1e6:.2f}",
                     f"{isolated[0] * 1e6:.2f}", f"{isolated[1] / inside[1]:.2f}"])  # fmt: skip
        rows.append([f"  the isolation's cost per step, {engine}",
                     f"{(isolated[1] - inside[1]) * 1e6:.2f}",
                     f"{(isolated[0] - inside[0]) * 1e6:.2f}", ""])  # fmt: skip
    print(
        f"\nisolated servo FMU (bench mode, 1 sub-step: 2 calls a step, the output group and"
        f" the step), {steps:,} steps, median of {repeats}"
    )
    print(table(["FMU block", "µs/step CPU (with child)", "µs/step wall", "CPU ÷ in process"],
                rows))  # fmt: skip


# ------------------------------------------------------------------- exported FMUs

QUINTIC = ROOT / "models" / "diagrams" / "arm_quintic.toml"


def _arm_diagram(arm: Any, tau: Any) -> Diagram:
    """A held torque into ``arm`` (an ArmDynamics or an FMU block of the exported arm)."""
    from cosim.blocks import Constant

    d = Diagram("arm_step", settings=Settings(t_end=8.0, dt=DT, record=["arm.q"]))
    d.add(Constant("tau", value=list(tau)), arm)
    d.connect("tau.y -> arm.tau")
    return d


def export_sections(repeats: int) -> None:
    """Sections 4-6 of the module docstring."""
    import subprocess

    import fmpy

    from cosim.blocks.arm import ArmDynamics
    from cosim.config import load_diagram
    from cosim.fmu.export import export_diagram

    work = Path(tempfile.mkdtemp(prefix="cosim-bench-export-"))
    # 4. the export, as a user runs it
    import resource

    walls, cpus = [], []
    for k in range(repeats):
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        start = time.perf_counter()
        subprocess.run(
            [
                sys.executable,
                "-m",
                "cosim",
                "fmu",
                "export",
                "arm",
                "--diagram",
                str(QUINTIC),
                "-o",
                str(work / f"ur5e_{k}.fmu"),
            ],
            check=True,
            cwd=ROOT,
            capture_output=True,
            env={**os.environ, "PYTHONPATH": str(ROOT)},
        )
        walls.append(time.perf_counter() - start)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpus.append(after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime)
    print("\ncosim fmu export arm (UR5e, fresh interpreter, gcc -O2 included)")
    print(
        table(
            ["", "wall s (median)", "CPU s (median: Python + gcc)", "target"],
            [["export", f"{np.median(walls):.2f}", f"{np.median(cpus):.2f}", "<= 10 s"]],
        )
    )
    print(
        f"(load average now {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores: the wall clock "
        "waits for the CPU when the machine is shared)"
    )

    # 5. doStep in the compiled loop against the block's own step
    fmu_file = export_diagram(QUINTIC, "arm", work / "ur5e_arm.fmu")
    with load_diagram(QUINTIC) as q:
        tau0 = list(q["pid"].parameters["u0"])
    q_ports = {"tau": [f"tau[{i + 1}]" for i in range(6)], "q": [f"q[{i + 1}]" for i in range(6)]}
    model = ROOT / "models" / "arms" / "ur5e_motors.toml"
    q0 = [0.0, -1.57, 1.57, -1.57, -1.57, 0.0]

    def block_run(n: int) -> None:
        d = _arm_diagram(ArmDynamics("arm", model=str(model), q0=q0), tau0)
        simulate(d, engine="compiled", t_end=max(n, 1) * DT)

    def fmu_run(n: int) -> None:
        block = FMU(
            "arm", path=str(fmu_file), inputs=q_ports["tau"], outputs=q_ports["q"], ports=q_ports
        )
        simulate(_arm_diagram(block, tau0), engine="compiled", t_end=max(n, 1) * DT)

    n = 8000
    a, b = block_run(n), fmu_run(n)  # compile and cache both loops
    del a, b
    t_block, t_fmu = _timed(block_run, n, repeats), _timed(fmu_run, n, repeats)
    per_block, per_fmu = _per_step(t_block, n), _per_step(t_fmu, n)
    print("\nexported arm FMU's doStep in cosim's compiled loop vs the ArmDynamics block")
    print(
        table(
            ["loop", "µs/step CPU", "÷ block", "target"],
            [
                ["ArmDynamics block (RK4, 1 sub-step)", f"{per_block * 1e6:.3f}", "1.00", ""],
                [
                    "exported FMU (FMU block)",
                    f"{per_fmu * 1e6:.3f}",
                    f"{per_fmu / per_block:.2f}",
                    "<= 1.5",
                ],
            ],
        )
    )

    # 6. fmpy's simulate_fmu beside pybullet, 8 s of the recorded torques
    with load_diagram(QUINTIC) as q:
        run = simulate(q, engine="compiled")
    t, tau = run.time, run["servo.tau"]
    sig = np.zeros(len(t), dtype=[("time", float)] + [(f"tau[{i + 1}]", float) for i in range(6)])
    sig["time"] = t
    for i in range(6):
        sig[f"tau[{i + 1}]"] = tau[:, i]

    def fmpy_run() -> None:
        fmpy.simulate_fmu(
            str(fmu_file),
            fmi_type="CoSimulation",
            stop_time=8.0,
            step_size=DT,
            output_interval=DT,
            input=sig,
            output=q_ports["q"],
        )

    fmpy_wall = measure(fmpy_run, repeats=repeats).median
    rows = [["fmpy simulate_fmu, exported FMU (CS, 1 ms)", f"{fmpy_wall:.2f}"]]
    try:
        from cosim.robot.model import load_arm_model
        from cosim.verify.bullet import load

        rigid = load_arm_model(str(ROOT / "models" / "arms" / "ur5e.toml"))

        def bullet_run() -> None:
            b = load(rigid, work / "ur5e.urdf", dt=1e-4)
            b.reset(q0, [0.0] * 6)
            for k in range(len(t) - 1):
                for _ in range(10):
                    b.step(tau[k])
            b.close()

        bullet_wall = measure(bullet_run, repeats=repeats).median
        rows.append(["pybullet DIRECT, 1e-4 s steps (no motors)", f"{bullet_wall:.2f}"])
    except ImportError:
        rows.append(["pybullet", "not installed (pip install 'armcosim[bullet]')"])
    print("\n8 s of arm_quintic's recorded torques")
    print(table(["simulator", "wall s (median)"], rows))


if __name__ == "__main__":
    main()
