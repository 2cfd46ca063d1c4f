"""Engine benchmark: the co-simulation master against an inline loop and its peers.

Run from the repository root (about 2-3 minutes on 2 cores; never run by the tests)::

    python benchmarks/engine.py

Part 1 — a single-joint loop, 10 s at 1 kHz (10,001 ticks), built with the API::

    ref = Step  ->  err = Sum("+-")  ->  ctl = TransferFunction  ->  plant = TransferFunction
                         ^-------------------------------------------------------'

    C(s) = (kd s + kp) / (tf s + 1)      kd = 2, kp = 10, tf = 0.01 s (PD, filtered)
    P(s) = 1 / (J s^2 + b s)             J = 0.05, b = 1 (an inertia with viscous friction)

timed through the compiled engine (warm; the one-off compile and the cached load of a
fresh process are measured in subprocesses with temporary ``COSIM_CACHE_DIR`` /
``NUMBA_CACHE_DIR``, once more with ``OPENBLAS_NUM_THREADS=1``), the
interpreted engine, a hand-written inline Python loop of the same arithmetic (the blocks'
own zero-order-hold matrices from ``kernel_params``, the same gauss-seidel order; its
output must equal the engine's), bdsim 1.4 on the same diagram (continuous blocks
integrated by ``solve_ivp``; bdsim has no fixed-step solver, so it runs RK45 with
``max_step`` = 1 ms and, separately, with its default ``max_step`` = T/100, both
reporting on a 1 ms grid), and python-control's ``forced_response`` and
``input_output_response`` of the loop discretised with zero-order hold.

Part 2 — engine overhead per block per tick: a Constant feeding a chain of B
pass-through blocks (Gain, k = 1) for B in {1, 10, 50}, through both engines, and a chain
of trivial Python blocks (``outputs`` copies u to y) through the interpreted engine. The
overhead is ``(t(B) - t(1)) / ((B - 1) * ticks)`` and the least-squares slope of t(B),
from the loop time the master reports (``metadata["wall_time_s"]``: initialize + tick
loop, without the per-run set-up).

A diagnostic table shows where the interpreted engine's time goes: the cost of one
``outputs()`` / ``advance()`` call per block, of its kernel called through numba's
dispatcher, and of the same compiled function called directly (``entry_point``).

Part 5 — the first compiled run in fresh processes (a fresh ``COSIM_CACHE_DIR``): the
single-joint loop, Gain chains of 10 and 100 blocks, a second diagram of the same block
types and a chain of another length in the 100-chain's cache, two interleaved Gain/Sum
chains of 200 blocks (one loop over a repeated pattern) and then of 120 in its cache, a
subsystem of 50 gains (one run in its segment) and then of 37 in its cache, against issue
17's targets
(100-chain <= 3x the 10-chain and <= 5 s; a second diagram <= 1 s), judged by CPU time
(wall beside it: the machine may be shared), with the master's set-up and loop
compile/load times; and numba's one-off start-up alone, which the first function loaded
from numba's cache in any process pays — ``BaseContext.refresh()``: importing numba's
typing and lowering registries (``numba.np.arraymath``'s BLAS check imports
``scipy.linalg``) — and which is most of a second diagram's first run. ``--compile-scaling``
runs only this part.

Per tick — the compiled loop's CPU time per tick, warm, on servo_step, arm_quintic, a
50-Gain chain (a run) and two interleaved Gain/Sum chains (a pattern); issue 17: within
10 % of the code before (run it on both trees in one sitting, e.g.
``PYTHONPATH=<other tree> python benchmarks/engine.py --per-tick``).
``--per-tick`` runs only this part; the full benchmark prints it last.

Targets (issue 5): engine <= 3x the inline loop, >= 50x faster than bdsim, <= 2 µs per
block per tick. Every time printed is a median of repeated runs in this one process. The
first run on a machine also compiles the chains' loops (about 15 s for B = 50, once; they
are cached in ``$COSIM_CACHE_DIR``, default ``~/.cache/cosim``).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from _common import Timing, fmt_time, measure, median, table
from numpy.typing import NDArray

from cosim.blocks.continuous import TransferFunction
from cosim.blocks.math import Gain, Sum
from cosim.blocks.sources import TIME_EPS, Constant, Sine, Step
from cosim.core.block import Block, KernelBlock
from cosim.core.diagram import Diagram, Settings
from cosim.core.master import simulate
from cosim.core.results import Results

Array = NDArray[np.float64]

T_END = 10.0  # [s]
DT = 1e-3  # [s]
TICKS = round(T_END / DT) + 1  # k = 0 .. n: 10,001
KP, KD, TF = 10.0, 2.0, 0.01  # controller C(s) = (kd s + kp) / (tf s + 1)
J, B_VISC = 0.05, 1.0  # plant P(s) = 1 / (J s^2 + b s)
CHAIN = (1, 10, 50)
SIGNALS = ("ref.y", "plant.y", "err.y", "ctl.y")
COMMAND = "python benchmarks/engine.py"


# ---------------------------------------------------------------------------- diagrams


def single_joint_loop() -> Diagram:
    """Step reference -> PD with filter -> second-order plant, unity feedback."""
    d = Diagram("single-joint", settings=Settings(t_end=T_END, dt=DT))
    d.add(
        Step("ref", time=0.0, before=0.0, after=1.0),
        Sum("err", signs="+-"),
        TransferFunction("ctl", num=[KD, KP], den=[TF, 1.0]),
        TransferFunction("plant", num=[1.0], den=[J, B_VISC, 0.0]),
    )
    for c in ("ref.y -> err.u1", "plant.y -> err.u2", "err.y -> ctl.u", "ctl.y -> plant.u"):
        d.connect(c)
    return d


class Copy(Block):
    """A trivial Python block: ``y = u`` (width 1, direct feedthrough).

    ====  =========  =====  ====
    port  direction  width  unit
    ====  =========  =====  ====
    u     in         1      any
    y     out        1      u's
    ====  =========  =====  ====
    """

    def __init__(self, name: str):
        super().__init__(name)
        self.u = self.declare_input("u", 1)
        self.y = self.declare_output("y", 1, feedthrough=True)

    def outputs(self, k: int, t: float) -> None:
        self.y.value[:] = self.u.value


def chain(n_blocks: int, python: bool = False) -> Diagram:
    """``Constant -> b0 -> b1 -> ... -> b{B-1}`` of Gain(k=1) or :class:`Copy` blocks."""
    d = Diagram(f"chain-{n_blocks}", settings=Settings(t_end=T_END, dt=DT))
    make: Callable[[str], Block] = Copy if python else (lambda name: Gain(name, k=1.0))
    d.add(Constant("c", value=1.0), *(make(f"b{i}") for i in range(n_blocks)))
    d.connect("c.y -> b0.u")
    for i in range(1, n_blocks):
        d.connect(f"b{i - 1}.y -> b{i}.u")
    return d


def interleaved_chains(pairs: int) -> Diagram:
    """Two chains ``c -> Gain -> Sum -> Gain -> Sum ...`` of ``pairs`` Gain/Sum pairs
    each (every Sum subtracts the constant), declared alternating between the chains."""
    d = Diagram(f"pairs-{pairs}", settings=Settings(t_end=T_END, dt=DT))
    d.add(Constant("c", value=1.0))
    for j in range(pairs):
        for ch in "ab":
            d.add(Gain(f"{ch}g{j}", k=1.0), Sum(f"{ch}s{j}", signs="+-"))
    for ch in "ab":
        d.connect(f"c.y -> {ch}g0.u")
        for j in range(pairs):
            d.connect(f"{ch}g{j}.y -> {ch}s{j}.u1")
            d.connect(f"c.y -> {ch}s{j}.u2")
            if j + 1 < pairs:
                d.connect(f"{ch}s{j}.y -> {ch}g{j + 1}.u")
    return d


# ---------------------------------------------------------------------------- baselines


def inline_loop(d: Diagram) -> Callable[[], dict[str, list[float]]]:
    """A hand-written loop of the engine's arithmetic for :func:`single_joint_loop`.

    Scalar Python floats, the blocks' own discretised matrices (``kernel_params``), the
    plan's gauss-seidel order (ref, plant, err, ctl; then advance plant and ctl with the
    inputs of the tick) and the kernels' order of floating-point operations, so its
    output should equal the engine's bit for bit. Records the four outputs every tick.
    """
    d.build()  # setup: resolves widths, fills the source's parameter vectors
    ref, ctl, plant = d["ref"], d["ctl"], d["plant"]
    assert isinstance(ref, Step)
    assert isinstance(ctl, TransferFunction)
    assert isinstance(plant, TransferFunction)
    sp = ref.kernel_params(DT)
    s_time, s_before, s_after = float(sp.time[0]), float(sp.before[0]), float(sp.after[0])
    cp, pp = ctl.kernel_params(DT), plant.kernel_params(DT)
    cA, cB, cC, cD = cp.Ad, cp.Bd, cp.C, cp.D
    pA, pB, pC, pD = pp.Ad, pp.Bd, pp.C, pp.D
    assert cA.shape == (1, 1)
    assert pA.shape == (2, 2)
    ca, cb, cc, cd = float(cA[0, 0]), float(cB[0]), float(cC[0]), float(cD[0])
    a00, a01, a10, a11 = (float(v) for v in pA.ravel())
    b0, b1, c0, c1, dp = float(pB[0]), float(pB[1]), float(pC[0]), float(pC[1]), float(pD[0])
    threshold = s_time - TIME_EPS * abs(s_time)
    n, t0, dt = TICKS - 1, 0.0, DT

    def run() -> dict[str, list[float]]:
        rec_r, rec_y, rec_e, rec_u = [0.0] * TICKS, [0.0] * TICKS, [0.0] * TICKS, [0.0] * TICKS
        x0 = x1 = xc = 0.0
        u = 0.0  # ctl.y of the previous tick: what plant's (zero) feedthrough term reads
        for k in range(TICKS):
            t = t0 + k * dt
            r = s_after if t >= threshold else s_before
            y = dp * u + c0 * x0 + c1 * x1
            e = r - y
            u = cd * e + cc * xc
            rec_r[k], rec_y[k], rec_e[k], rec_u[k] = r, y, e, u
            if k == n:
                break
            x0, x1 = b0 * u + a00 * x0 + a01 * x1, b1 * u + a10 * x0 + a11 * x1
            xc = cb * e + ca * xc
        return {"ref.y": rec_r, "plant.y": rec_y, "err.y": rec_e, "ctl.y": rec_u}

    return run


def bdsim_loop(max_step: float | None) -> Callable[[], Array]:
    """bdsim 1.4: the same diagram with STEP, SUM, LTI_SISO; returns plant y on the grid."""
    import bdsim

    sim = bdsim.BDSim(
        banner=False, toolboxes=False, sysargs=False, graphics=False, progress=False, quiet=True
    )
    bd = sim.blockdiagram()
    ref = bd.STEP(T=0.0)
    err = bd.SUM("+-")
    ctl = bd.LTI_SISO([KD, KP], [TF, 1.0])
    plant = bd.LTI_SISO([1.0], [J, B_VISC, 0.0])
    bd.connect(ref, err[0])
    bd.connect(plant, err[1])
    bd.connect(err, ctl)
    bd.connect(ctl, plant)
    bd.compile(report=False)
    kwargs: dict[str, Any] = {"dt": DT}
    if max_step is not None:
        kwargs["max_step"] = max_step

    def run() -> Array:
        out = sim.run(bd, T=T_END, watch=[plant], **kwargs)
        assert out.t.shape == (TICKS,), out.t.shape
        return np.asarray(out.y)[:, 0]

    return run


def control_references(time_: Array) -> dict[str, Callable[[], Array]]:
    """python-control: the loop discretised with zero-order hold, and the continuous loop."""
    import control

    C = control.tf([KD, KP], [TF, 1.0])
    P = control.tf([1.0], [J, B_VISC, 0.0])
    Cd, Pd = control.sample_system(C, DT, "zoh"), control.sample_system(P, DT, "zoh")
    closed_d = control.feedback(Pd * Cd, 1)
    ctl = control.ss(Cd, inputs="e", outputs="u", name="ctl")
    plant = control.ss(Pd, inputs="u", outputs="y", name="plant")
    err = control.summing_junction(inputs=["r", "-y"], output="e", dt=DT)
    loop_io = control.interconnect([ctl, plant, err], inputs="r", outputs="y")
    closed_c = control.feedback(P * C, 1)
    U = np.ones_like(time_)

    def forced() -> Array:
        return np.asarray(control.forced_response(closed_d, T=time_, U=U).outputs)

    def io() -> Array:
        return np.asarray(control.input_output_response(loop_io, T=time_, U=U).outputs)

    def continuous() -> Array:
        return np.asarray(control.forced_response(closed_c, T=time_, U=U).outputs)

    return {"forced": forced, "io": io, "continuous": continuous}


# ---------------------------------------------------------------------------- compile cost


def _child() -> None:
    """In a fresh process: time the first, second and later compiled runs; print JSON."""
    from cosim.core import compiled

    d = single_joint_loop()
    plan = d.build()
    before = compiled.is_cached(plan, False, False, set())
    t = time.perf_counter()
    simulate(d, engine="compiled")
    first = time.perf_counter() - t
    t = time.perf_counter()
    simulate(d, engine="compiled")
    second = time.perf_counter() - t
    warm = measure(lambda: simulate(d, engine="compiled"), repeats=7, warmup=0)
    after = compiled.is_cached(plan, False, False, set())
    auto = simulate(d).metadata["engine"]
    out = {"first": first, "second": second, "warm": warm.median}
    print(json.dumps({**out, "cached_before": before, "cached_after": after, "auto": auto}))


def compile_costs() -> list[tuple[str, dict[str, Any]]]:
    """Fresh processes: fully cold, cold loop (kernels cached by numba), cached load."""
    script = os.path.abspath(__file__)
    rows: list[tuple[str, dict[str, Any]]] = []
    with tempfile.TemporaryDirectory(prefix="cosim-bench-") as tmp:
        base = {k: v for k, v in os.environ.items() if k not in ("COSIM_CACHE_DIR",)}
        cold_numba = os.path.join(tmp, "numba")
        scenarios = [
            (
                "fully cold (fresh COSIM_CACHE_DIR and NUMBA_CACHE_DIR)",
                {"COSIM_CACHE_DIR": os.path.join(tmp, "a"), "NUMBA_CACHE_DIR": cold_numba},
            ),
            (
                "cold loop (fresh COSIM_CACHE_DIR, block kernels in numba's cache)",
                {"COSIM_CACHE_DIR": os.path.join(tmp, "b")},
            ),
            (
                "cached load (the same COSIM_CACHE_DIR again)",
                {"COSIM_CACHE_DIR": os.path.join(tmp, "b")},
            ),
            (
                "cached load, OPENBLAS_NUM_THREADS=1",
                {"COSIM_CACHE_DIR": os.path.join(tmp, "b"), "OPENBLAS_NUM_THREADS": "1"},
            ),
        ]
        for label, extra in scenarios:
            env = {**base, **extra}  # a NUMBA_CACHE_DIR of ours is kept: kernels cached
            t = time.perf_counter()
            proc = subprocess.run(
                [sys.executable, script, "--child"], env=env, capture_output=True, text=True
            )
            wall = time.perf_counter() - t
            if proc.returncode != 0:
                raise RuntimeError(f"child '{label}' failed:\n{proc.stderr}")
            data = json.loads(proc.stdout.strip().splitlines()[-1])
            rows.append((label, {**data, "process": wall}))
    return rows


# ---------------------------------------------------------------------------- measurements


def _loop_time(t: Timing) -> float:
    """Median of the loop time the master reports for each timed run [s]."""
    return median([r.metadata["wall_time_s"] for r in t.results])


def _max_diff(a: Array | list[float], b: Array | list[float]) -> float:
    return float(np.max(np.abs(np.asarray(a, dtype=float).ravel() - np.asarray(b).ravel())))


def _slope(by_b: dict[int, float]) -> float:
    """Least-squares slope of a time over the chain length B, per tick [s]."""
    return float(np.polyfit(list(by_b), list(by_b.values()), 1)[0]) / TICKS


def _ratio(x: float) -> str:
    return f"{x:,.0f}x" if x >= 100 else f"{x:.3g}x"


def _verdict(ok: bool) -> str:
    return "meets" if ok else "MISSES"


def _row(what: str, t: Timing, inline: Timing, note: str = "") -> list[str]:
    wall, cpu = _ratio(t.median / inline.median), _ratio(t.cpu_median / inline.cpu_median)
    return [
        what,
        fmt_time(t.median),
        fmt_time(t.best),
        fmt_time(t.cpu_median),
        str(t.n),
        wall,
        cpu,
        note,
    ]


class Part1:
    """The single-joint loop through both engines, the inline loop and the peers."""

    def __init__(self, repeats: int, slow: int, peers: bool):
        d = single_joint_loop()
        self.d = d
        t = time.perf_counter()
        first = simulate(d, engine="interpreted")
        self.first_interpreted = time.perf_counter() - t
        t = time.perf_counter()
        simulate(d, engine="compiled")
        self.first_compiled = time.perf_counter() - t
        self.compiled = measure(lambda: simulate(d, engine="compiled"), repeats=repeats)
        self.interpreted = measure(lambda: simulate(d, engine="interpreted"), repeats=repeats)
        self.auto = simulate(d).metadata["engine"]
        # the per-run set-up: every block's kernel_params (TransferFunction: scipy expm),
        # timed right after a run, when it is paid in simulate()
        setup = []
        for _ in range(repeats):
            simulate(d, engine="compiled")
            t = time.perf_counter()
            for b in d.build().order:
                assert isinstance(b, KernelBlock)
                b.kernel_params(DT)
            setup.append(time.perf_counter() - t)
        self.kernel_params = median(setup)
        self.inline = measure(inline_loop(single_joint_loop()), repeats=repeats)
        rc: Results = self.compiled.results[-1]
        ri: Results = self.interpreted.results[-1]
        same = np.array_equal(rc.data, ri.data) and np.array_equal(rc.data, first.data)
        rec = self.inline.results[-1]
        self.checks = [
            ["compiled == interpreted (all recorded signals, bitwise)", str(bool(same))],
            [
                "inline loop vs engine, max |diff| over the 4 outputs",
                f"{max(_max_diff(rec[s], rc[s]) for s in SIGNALS):.3g}",
            ],
        ]
        self.y = rc["plant.y"][:, 0]
        self.peer_rows: list[list[str]] = []
        self.bdsim: dict[str, Timing] = {}
        if peers:
            self._peers(rc.time, repeats, slow)

    def _peers(self, time_: Array, repeats: int, slow: int) -> None:
        refs = control_references(time_)
        y_cont = refs["continuous"]()
        forced = measure(refs["forced"], repeats=repeats)
        io = measure(refs["io"], repeats=slow, warmup=0)
        self.checks += [
            [
                "engine vs continuous-time loop (ZOH coupling error, O(dt))",
                f"{_max_diff(self.y, y_cont):.3g}",
            ],
            [
                "python-control forced_response (ZOH) vs engine",
                f"{_max_diff(forced.results[-1], self.y):.3g}",
            ],
            [
                "python-control input_output_response (ZOH) vs engine",
                f"{_max_diff(io.results[-1], self.y):.3g}",
            ],
        ]
        inline = self.inline
        try:
            runs = [
                ("bdsim 1.4, RK45, max_step = 1 ms", bdsim_loop(DT)),
                ("bdsim 1.4, RK45, default max_step = T/100", bdsim_loop(None)),
            ]
        except ImportError:
            self.peer_rows.append(["bdsim", "not installed", "", "", "", "", "", ""])
            runs = []
        for label, fn in runs:
            bt = measure(fn, repeats=slow, warmup=0)
            self.bdsim[label] = bt
            note = f"vs continuous loop {_max_diff(bt.results[-1], y_cont):.2g}"
            self.peer_rows.append(_row(label, bt, inline, note))
        self.peer_rows.append(_row("python-control forced_response, ZOH loop", forced, inline))
        self.peer_rows.append(
            _row("python-control input_output_response, ZOH interconnect", io, inline)
        )

    def report(self) -> str:
        inline = self.inline
        loop_c, loop_i = _loop_time(self.compiled), _loop_time(self.interpreted)
        rows = [
            _row(
                "cosim compiled (warm), simulate()",
                self.compiled,
                inline,
                f"loop only {fmt_time(loop_c)}",
            ),
            _row(
                "cosim interpreted, simulate()",
                self.interpreted,
                inline,
                f"loop only {fmt_time(loop_i)}",
            ),
            _row("inline Python loop (same arithmetic)", self.inline, inline),
            *self.peer_rows,
        ]
        headers = [
            "single-joint loop, 10,001 ticks",
            "median",
            "best",
            "cpu",
            "n",
            "/ inline",
            "cpu / inline",
            "note",
        ]
        return "\n".join(
            [
                "PART 1 — single-joint loop: step -> PD+filter -> 1/(J s^2 + b s), 10 s at 1 kHz",
                table(headers, rows),
                "",
                f"first calls in this process: interpreted {fmt_time(self.first_interpreted)}, "
                f"compiled {fmt_time(self.first_compiled)} (compiles unless the loop is cached "
                f"in $COSIM_CACHE_DIR, default ~/.cache/cosim); engine='auto' chose "
                f"{self.auto!r}",
                f"per tick: interpreted {fmt_time(loop_i / TICKS)} (4 outputs + 2 advance "
                f"calls), compiled {fmt_time(loop_c / TICKS)}",
                f"compiled, per-run set-up (simulate() - loop): "
                f"{fmt_time(self.compiled.median - loop_c)}; the 4 blocks' kernel_params "
                f"(2 x scipy.linalg.expm) alone, right after a run: "
                f"{fmt_time(self.kernel_params)} (scipy's OpenBLAS threads waking up: see "
                f"the OPENBLAS_NUM_THREADS=1 process below)",
            ]
        )


def compile_report(rows: list[tuple[str, dict[str, Any]]]) -> str:
    body = [
        [
            label,
            fmt_time(r["first"]),
            fmt_time(r["second"]),
            fmt_time(r["warm"]),
            fmt_time(r["process"]),
            f"{r['cached_before']}/{r['cached_after']}",
            r["auto"],
        ]
        for label, r in rows
    ]
    headers = [
        "scenario",
        "1st simulate()",
        "2nd",
        "warm (median 7)",
        "process",
        "is_cached before/after",
        "auto",
    ]
    return "\n".join(
        [
            "compiled engine in fresh processes (subprocesses, temporary cache directories)",
            table(headers, body),
        ]
    )


#: the chains of part 2
CHAINS: dict[str, str] = {
    "interpreted": "Gain chain, interpreted",
    "compiled": "Gain chain, compiled",
    "python": "Python Copy chain, interpreted",
}


class Part2:
    """Chains of B pass-through blocks: overhead per block per tick."""

    def __init__(self, repeats: int):
        self.loops: dict[str, dict[int, float]] = {k: {} for k in CHAINS}
        self.totals: dict[str, dict[int, float]] = {k: {} for k in CHAINS}
        self.cpu: dict[str, dict[int, float]] = {k: {} for k in CHAINS}
        for n_blocks in CHAIN:
            for kind in CHAINS:
                dc = chain(n_blocks, python=kind == "python")
                engine = "compiled" if kind == "compiled" else "interpreted"
                tm = measure(lambda dc=dc, e=engine: simulate(dc, engine=e), repeats=repeats)
                res = tm.results[-1]
                assert res.metadata["engine"] == engine
                assert float(res[f"b{n_blocks - 1}.y"][-1, 0]) == 1.0
                self.loops[kind][n_blocks] = _loop_time(tm)
                self.totals[kind][n_blocks] = tm.median
                self.cpu[kind][n_blocks] = tm.cpu_median
        self.diffs: dict[str, dict[int, float]] = {}
        self.slope: dict[str, float] = {}
        self.cpu_slope: dict[str, float] = {}
        for kind, by_b in self.loops.items():
            self.diffs[kind] = {b: (by_b[b] - by_b[1]) / ((b - 1) * TICKS) for b in CHAIN[1:]}
            self.slope[kind] = _slope(by_b)
            self.cpu_slope[kind] = _slope(self.cpu[kind])

    def report(self) -> str:
        rows = []
        for kind, label in CHAINS.items():
            times = [
                f"{fmt_time(self.loops[kind][b])} ({fmt_time(self.totals[kind][b])})" for b in CHAIN
            ]
            diffs = [fmt_time(self.diffs[kind][b]) for b in CHAIN[1:]]
            slopes = [fmt_time(self.slope[kind]), fmt_time(self.cpu_slope[kind])]
            rows.append([label, *times, *diffs, *slopes])
        headers = ["chain", *(f"B={b}" for b in CHAIN)]
        headers += [f"(t(B)-t(1))/((B-1) ticks), B={b}" for b in CHAIN[1:]]
        headers += ["slope", "slope, cpu of whole calls"]
        return "\n".join(
            [
                "PART 2 — engine overhead: Constant -> chain of B pass-through blocks, "
                f"{TICKS:,} ticks",
                "loop time (whole simulate() call in parentheses); overhead per block per "
                "tick from the loop times",
                table(headers, rows),
            ]
        )


def call_costs(d: Diagram, cpu_per_tick: float, calls: int = 20_000) -> str:
    """Where the interpreted engine's time goes: the cost of one call per block.

    After a run the blocks stay bound to the run's buffers, so the functions the engine
    calls each tick (each kernel's compiled wrapper on the block's argument pack,
    :mod:`cosim.core.argpack`), the kernel's own entry point with its arguments unpacked,
    the ``outputs()`` method and the kernels through numba's dispatcher can be called
    alone. ``entry_point`` is the compiled function numba's dispatcher picks after typing
    the arguments. What is left
    of the run's CPU time per tick (``cpu_per_tick``) is the master's own work (the tick
    loop, the nan/inf check, recording).
    """

    def per_call(fn: Callable[[], Any]) -> float:
        fn()
        t = time.perf_counter()
        for _ in range(calls):
            fn()
        return (time.perf_counter() - t) / calls

    def cost(x: float | None) -> str:
        return "-" if x is None else fmt_time(x)

    from cosim.core.block import entry_point
    from cosim.core.compiled import kernel_pack, kernel_wrapper

    simulate(d, engine="interpreted")
    rows, per_tick = [], 0.0
    for b in d.build().order:
        assert isinstance(b, KernelBlock)
        P, x, u, du, y, dy = b.kernel_arguments()
        out, _, adv = b.kernels()
        A = kernel_pack(out, "out", (P, x, u, du, y, dy))
        out_args = (1e-3, P, x, u, y, dy)
        w_out = entry_point(kernel_wrapper(out, "out"), (1e-3, A))
        t_out = per_call(lambda e=w_out, A=A: e(1e-3, A))
        e_out = entry_point(out, out_args)
        t_adv = None
        if adv is not None:
            w_adv = entry_point(kernel_wrapper(adv, "adv"), (1e-3, 1e-3, A))
            t_adv = per_call(lambda e=w_adv, A=A: e(1e-3, 1e-3, A))
        per_tick += t_out + (t_adv or 0.0)
        rows.append(
            [
                f"{b.name} ({type(b).__name__}, P: {len(P)} fields)",
                cost(t_out),
                cost(t_adv),
                cost(per_call(lambda e=e_out, a=out_args: e(*a))),
                cost(per_call(lambda b=b: b.outputs(1, 1e-3))),
                cost(per_call(lambda out=out, a=out_args: out(*a))),
            ]
        )
    dc = chain(1, python=True)
    simulate(dc, engine="interpreted")
    copy = dc["b0"]
    rows.append(["b0 (Python Copy block)", cost(per_call(lambda: copy.outputs(1, 1e-3))), "-"])
    rows[-1] += ["", "", ""]
    headers = [
        "block",
        "outputs (wrapper on the pack: what the interpreted loop calls)",
        "advance (wrapper on the pack)",
        "outputs kernel entry point, unpacked arguments",
        "outputs() method",
        "kernel via dispatcher",
    ]
    rest = cpu_per_tick - per_tick
    own = (
        f"the master's own work {fmt_time(rest)}"
        if rest > 0
        else "nothing measurable left for the master's own work (the calls alone, timed "
        "outside the loop, cost more than inside it)"
    )
    return "\n".join(
        [
            "where the interpreted time goes: one call, per block of the single-joint loop",
            table(headers, rows),
            f"interpreted run, CPU time per tick {fmt_time(cpu_per_tick)} = block calls "
            f"{fmt_time(per_tick)} (one record call included in the rest); {own} (tick loop, "
            f"nan/inf check, recording, per-run set-up)",
        ]
    )


# ---------------------------------------------------------------------------- part 3, 4, 5


def mixed_loop() -> Diagram:
    """The single-joint loop with one trivial Python block (``Copy``) between the
    controller and the plant: the same numbers, one Python call per tick."""
    d = Diagram("mixed", settings=Settings(t_end=T_END, dt=DT))
    d.add(
        Step("ref", time=0.0, before=0.0, after=1.0),
        Sum("err", signs="+-"),
        TransferFunction("ctl", num=[KD, KP], den=[TF, 1.0]),
        Copy("copy"),
        TransferFunction("plant", num=[1.0], den=[J, B_VISC, 0.0]),
    )
    for c in (
        "ref.y -> err.u1",
        "plant.y -> err.u2",
        "err.y -> ctl.u",
        "ctl.y -> copy.u",
        "copy.y -> plant.u",
    ):
        d.connect(c)
    return d


def loop_diagram() -> Diagram:
    """An algebraic loop solved every tick: y = r - 0.5 y (Newton on the torn input); r is a
    sine, so every tick starts away from its solution (the previous tick's)."""
    d = Diagram("loop", settings=Settings(t_end=T_END, dt=DT, algebraic_loops="solve"))
    d.add(Sine("r", frequency=1.0), Sum("s", signs="+-"), Gain("g", k=0.5))
    d.connect("r.y -> s.u1").connect("s.y -> g.u").connect("g.y -> s.u2")
    return d


def no_loop_diagram() -> Diagram:
    """The same three blocks without the loop (g fed by the sine): the baseline."""
    d = Diagram("no-loop", settings=Settings(t_end=T_END, dt=DT))
    d.add(Sine("r", frequency=1.0), Sum("s", signs="+-"), Gain("g", k=0.5))
    d.connect("r.y -> s.u1").connect("r.y -> g.u").connect("g.y -> s.u2")
    return d


def gains_subsystem(n_gains: int) -> Diagram:
    """``Constant -> sub -> out``: a subsystem ``sub`` of ``n_gains`` chained Gain blocks
    (its segment makes them one run), a Gain after it."""
    inner = Diagram("gains")
    inner.add(*(Gain(f"b{i}", k=1.0) for i in range(n_gains)))
    for i in range(1, n_gains):
        inner.connect(f"b{i - 1}.y -> b{i}.u")
    d = Diagram(f"subsystem-{n_gains}", settings=Settings(t_end=T_END, dt=DT))
    d.add(Constant("c", value=1.0), Gain("out", k=2.0))
    d.add_subsystem("sub", inner, inputs={"u": "b0.u"}, outputs={"y": f"b{n_gains - 1}.y"})
    d.connect("c.y -> sub.u")
    d.connect("sub.y -> out.u")
    return d


class Part3:
    """Mixed diagrams (a Python block in the compiled loop) and algebraic-loop ticks."""

    def __init__(self, repeats: int, p1: Part1):
        self.p1 = p1
        mixed = mixed_loop()
        simulate(mixed, engine="compiled")  # compiles once
        self.mixed_c = measure(lambda: simulate(mixed, engine="compiled"), repeats=repeats)
        self.mixed_i = measure(lambda: simulate(mixed, engine="interpreted"), repeats=repeats)
        same = np.array_equal(self.mixed_c.results[-1]["plant.y"], p1.y[:, None])
        self.same = same and np.array_equal(
            self.mixed_c.results[-1].data, self.mixed_i.results[-1].data
        )
        loop, flat = loop_diagram(), no_loop_diagram()
        simulate(loop, engine="compiled")
        simulate(flat, engine="compiled")
        self.loop = {
            e: measure(lambda e=e: simulate(loop, engine=e), repeats=repeats)
            for e in ("compiled", "interpreted")
        }
        self.flat = {
            e: measure(lambda e=e: simulate(flat, engine=e), repeats=repeats)
            for e in ("compiled", "interpreted")
        }
        stats = self.loop["compiled"].results[-1].metadata["loops"][0]
        self.stats = stats
        y = self.loop["compiled"].results[-1]["s.y"][:, 0]
        r = self.loop["compiled"].results[-1]["r.y"][:, 0]
        self.loop_error = float(np.max(np.abs(y - 2.0 * r / 3.0)))

    def extra_per_tick(self) -> float:
        """Mixed compiled loop time minus the all-compiled loop time, per tick [s]."""
        return (_loop_time(self.mixed_c) - _loop_time(self.p1.compiled)) / TICKS

    def loop_per_tick(self, engine: str) -> float:
        return (_loop_time(self.loop[engine]) - _loop_time(self.flat[engine])) / TICKS

    def report(self) -> str:
        rows = [
            [
                "single-joint loop, all kernels, compiled",
                fmt_time(_loop_time(self.p1.compiled)),
                fmt_time(_loop_time(self.p1.compiled) / TICKS),
            ],
            [
                "+ one Python block (Copy), compiled (the loop yields to it)",
                fmt_time(_loop_time(self.mixed_c)),
                fmt_time(_loop_time(self.mixed_c) / TICKS),
            ],
            [
                "+ one Python block (Copy), interpreted",
                fmt_time(_loop_time(self.mixed_i)),
                fmt_time(_loop_time(self.mixed_i) / TICKS),
            ],
        ]
        lrows = []
        for e in ("compiled", "interpreted"):
            lrows.append(
                [
                    f"y = r - 0.5 y solved every tick, {e}",
                    fmt_time(_loop_time(self.loop[e])),
                    fmt_time(_loop_time(self.flat[e])),
                    fmt_time(self.loop_per_tick(e)),
                ]
            )
        s = self.stats
        return "\n".join(
            [
                "PART 3 — a Python block inside the compiled loop (10,001 ticks)",
                table(["diagram", "loop time", "per tick"], rows),
                f"mixed compiled - all compiled: {fmt_time(self.extra_per_tick())} per tick; "
                f"mixed == all-kernel loop and compiled == interpreted, bitwise: {self.same}",
                "",
                "PART 4 — an algebraic loop solved every tick (Newton, finite-difference "
                "Jacobian), 10,001 ticks",
                table(["diagram", "loop time", "without the loop", "solve per tick"], lrows),
                f"Newton iterations: {s['iterations'] / max(s['ticks'], 1):.3g} per tick on "
                f"average, at most {s['max_iterations']} in a tick; {s['evaluations']:,} "
                f"evaluations of the loop in {s['ticks']:,} ticks; max |y - 2r/3| = "
                f"{self.loop_error:.3g}",
            ]
        )


def _compile_child(kind: str) -> None:
    """In a fresh process: time the first compiled simulate() of diagram ``kind``
    (``single``, ``N`` a chain of N gains, ``N-other`` the same chain with other values)."""
    if kind == "numba":  # numba's one-off start-up, what the first cache load pays
        from numba.core.registry import cpu_target

        t, c = time.perf_counter(), time.process_time()
        cpu_target.target_context.refresh()
        wall, cpu = time.perf_counter() - t, time.process_time() - c
        print(json.dumps({"first": wall, "cpu": cpu, "setup": 0.0, "compile": 0.0}))
        return
    if kind == "single":
        d = single_joint_loop()
    elif kind.startswith("pairs"):
        d = interleaved_chains(int(kind[5:]))
    elif kind.startswith("sub"):
        d = gains_subsystem(int(kind[3:]))
    else:
        n, _, other = kind.partition("-")
        d = chain(int(n))
        if other:  # another diagram of the same block types: other gains and input
            d = Diagram(f"chain-{n}-other", settings=Settings(t_end=T_END, dt=DT))
            d.add(Constant("c", value=2.0), *(Gain(f"b{i}", k=0.5) for i in range(int(n))))
            d.connect("c.y -> b0.u")
            for i in range(1, int(n)):
                d.connect(f"b{i - 1}.y -> b{i}.u")
    t, c = time.perf_counter(), time.process_time()
    r = simulate(d, engine="compiled", t_end=0.01)
    wall, cpu = time.perf_counter() - t, time.process_time() - c
    meta = r.metadata
    print(
        json.dumps(
            {
                "first": wall,
                "cpu": cpu,
                "setup": meta.get("setup_time_s", 0.0),
                "compile": meta.get("compile_time_s", 0.0),
            }
        )
    )


#: (label, diagram kind, cache): a fresh COSIM_CACHE_DIR per cache name, in this order
SCALING: tuple[tuple[str, str, str], ...] = (
    ("single-joint loop (4 blocks)", "single", "single"),
    ("Gain chain, 10 blocks", "10", "10"),
    ("Gain chain, 100 blocks", "100", "100"),
    ("then: 100 other gains, same cache (a second diagram)", "100-other", "100"),
    ("then: 37 gains, same cache (another run length)", "37", "100"),
    ("two interleaved Gain/Sum chains, 50 pairs each (200 blocks)", "pairs50", "pairs"),
    ("then: 30 pairs each, same cache (another pattern length)", "pairs30", "pairs"),
    ("a subsystem of 50 Gain blocks", "sub50", "sub"),
    ("then: a subsystem of 37 Gain blocks, same cache", "sub37", "sub"),
    ("numba's start-up alone (its target context's refresh), a fresh process", "numba", "100"),
)


def compile_scaling() -> dict[str, dict[str, float]]:
    """First compiled simulate() per diagram, each in a fresh process: a fresh
    COSIM_CACHE_DIR per cache name of :data:`SCALING` (block kernels in numba's cache):
    wall and CPU time of the call, and the master's set-up and compile times in it."""
    script = os.path.abspath(__file__)
    out: dict[str, dict[str, float]] = {}
    base = {k: v for k, v in os.environ.items() if k != "COSIM_CACHE_DIR"}
    with tempfile.TemporaryDirectory(prefix="cosim-bench-") as tmp:
        for label, kind, cache in SCALING:
            env = {**base, "COSIM_CACHE_DIR": os.path.join(tmp, cache)}
            proc = subprocess.run(
                [sys.executable, script, "--compile-child", kind],
                env=env,
                capture_output=True,
                text=True,
            )
            if proc.returncode != 0:
                raise RuntimeError(f"compile child {kind} failed:\n{proc.stderr}")
            out[label] = json.loads(proc.stdout.strip().splitlines()[-1])
    return out


def compile_scaling_targets(times: dict[str, dict[str, float]]) -> list[list[str]]:
    """Issue 17's compile targets: ``[metric, value, target, verdict]`` rows, judged by
    CPU time (the machine is shared; wall time beside it)."""
    ten, hundred = times[SCALING[1][0]], times[SCALING[2][0]]
    second = times[SCALING[3][0]]

    numba = times[SCALING[-1][0]]

    def both(t: dict[str, float]) -> str:
        return f"{fmt_time(t['cpu'])} CPU ({fmt_time(t['first'])} wall)"

    ratio = hundred["cpu"] / ten["cpu"]
    return [
        ["100-Gain chain / 10-Gain chain, first compile",
         f"{_ratio(ratio)} CPU ({_ratio(hundred['first'] / ten['first'])} wall)", "<= 3x",
         _verdict(ratio <= 3)],
        ["100-Gain chain, first compile", both(hundred), "<= 5 s", _verdict(hundred["cpu"] <= 5)],
        ["a second diagram of compiled block types", both(second), "<= 1 s",
         _verdict(second["cpu"] <= 1)],
        *([label.removeprefix("then: "), both(times[label]), "<= 1 s",
           _verdict(times[label]["cpu"] <= 1)]
          for label, _, _ in SCALING[4:] if label.startswith("then: ")),
        ["  of which numba's one-off start-up", f"{fmt_time(numba['cpu'])} CPU", "", ""],
    ]  # fmt: skip


def compile_scaling_report(times: dict[str, dict[str, float]]) -> str:
    rows = [
        [label, fmt_time(v["first"]), fmt_time(v["cpu"]), fmt_time(v["setup"]),
         fmt_time(v["compile"])]
        for label, v in times.items()
    ]  # fmt: skip
    return "\n".join(
        [
            "PART 5 — first compiled simulate() (compile included) in fresh processes, block "
            "kernels in numba's cache; a fresh COSIM_CACHE_DIR unless said; set-up and compile "
            "as the master reports them (metadata setup_time_s, compile_time_s)",
            table(["diagram", "wall", "CPU", "set-up", "loop compile/load"], rows),
            "",
            table(["target (issue 17)", "value", "target", "verdict"],
                  compile_scaling_targets(times)),
        ]
    )  # fmt: skip


#: the shipped diagrams whose compiled loop's cost per tick issue 17 pins
PER_TICK = ("servo_step", "arm_quintic")


def per_tick_costs(repeats: int) -> dict[str, float]:
    """Best CPU time per tick of a warm compiled run's stepping (set-up excluded) of
    :data:`PER_TICK`, of a 50-Gain chain and of two interleaved chains of 100 blocks."""
    from pathlib import Path

    from cosim.config import load_diagram
    from cosim.core.master import Run

    models = Path(__file__).resolve().parents[1] / "models" / "diagrams"
    diagrams = {name: load_diagram(models / f"{name}.toml") for name in PER_TICK}
    diagrams["Gain chain, 50 blocks (a run)"] = chain(50)
    diagrams["two interleaved Gain/Sum chains, 50 pairs each (a pattern)"] = interleaved_chains(50)
    out = {}
    for name, d in diagrams.items():
        Run(d, engine="compiled").step().close()  # compile or load
        best = float("inf")
        for _ in range(repeats):
            run = Run(d, engine="compiled")
            t = time.process_time()
            run.step()
            best = min(best, (time.process_time() - t) / (run.spec.n + 1))
            run.close()
        out[name] = best
    return out


def per_tick_report(costs: dict[str, float]) -> str:
    rows = [[name, fmt_time(t)] for name, t in costs.items()]
    return "\n".join(
        [
            "PER TICK — the compiled loop's CPU time per tick, warm (best of the repeats); "
            "issue 17: within 10 % of the code before (run this on both trees, one sitting)",
            table(["diagram", "CPU per tick"], rows),
        ]
    )


def summary(
    p1: Part1,
    p2: Part2,
    compile_rows: list[tuple[str, dict[str, Any]]],
    p3: Part3,
    scaling: dict[str, dict[str, float]],
) -> str:
    """Every target with its wall-clock and CPU-time value."""
    inline = p1.inline

    def both(t: Timing, base: Timing) -> tuple[float, float]:
        return t.median / base.median, t.cpu_median / base.cpu_median

    def verdict(ok: tuple[bool, bool]) -> str:
        return "/".join("meets" if x else "MISSES" for x in ok)

    rows = []
    for label, t, target in (
        ("compiled", p1.compiled, 0.6),
        ("interpreted", p1.interpreted, 5.0),
    ):
        w, c = both(t, inline)
        rows.append(
            [
                f"{label} engine / inline loop",
                _ratio(w),
                _ratio(c),
                f"<= {target:g}x",
                verdict((w <= target, c <= target)),
            ]
        )
    loop_c = _loop_time(p1.compiled) / inline.median
    rows.append(["compiled engine, loop only / inline loop", _ratio(loop_c), "", "", ""])
    extra = p3.extra_per_tick()
    rows.append(
        [
            "mixed (one Python block) - all compiled, per tick",
            fmt_time(extra),
            "",
            "<= 2 µs",
            _verdict(extra <= 2e-6),
        ]
    )
    its = p3.stats["max_iterations"]
    rows.append(
        [
            "algebraic loop: Newton iterations per tick (at most)",
            str(its),
            "",
            "<= 3",
            _verdict(its <= 3),
        ]
    )
    rows.append(
        [
            "algebraic loop: solve per tick, compiled / interpreted",
            f"{fmt_time(p3.loop_per_tick('compiled'))} / "
            f"{fmt_time(p3.loop_per_tick('interpreted'))}",
            "",
            "report",
            "",
        ]
    )
    single = scaling.get(SCALING[0][0])
    if single is not None:
        rows.append(
            [
                "first compile of the single-joint loop, fresh cache",
                fmt_time(single["first"]),
                fmt_time(single["cpu"]),
                "<= 3 s",
                _verdict(single["cpu"] <= 3.0),
            ]
        )
    for label, r in compile_rows:
        if "OPENBLAS_NUM_THREADS=1" in label:
            ratio = r["warm"] / inline.median
            rows.append(
                [
                    "compiled, warm, OPENBLAS_NUM_THREADS=1 process / inline",
                    _ratio(ratio),
                    "",
                    "",
                    "",
                ]
            )
    for label, tb in p1.bdsim.items():
        short = label.removeprefix("bdsim 1.4, RK45, ")
        for eng, te in (("compiled", p1.compiled), ("interpreted", p1.interpreted)):
            w, c = both(tb, te)
            rows.append(
                [
                    f"bdsim ({short}) / {eng}",
                    _ratio(w),
                    _ratio(c),
                    ">= 50x",
                    verdict((w >= 50, c >= 50)),
                ]
            )
    for kind, label in CHAINS.items():
        w, c = p2.slope[kind], p2.cpu_slope[kind]
        rows.append(
            [
                f"overhead per block per tick, {label}",
                fmt_time(w),
                fmt_time(c),
                "<= 2 µs",
                verdict((w <= 2e-6, c <= 2e-6)),
            ]
        )
    for label, r in compile_rows:
        if label.startswith(("fully cold", "cached load (")):
            rows.append(
                [
                    f"1st simulate(), {label.split(' (')[0]} process",
                    fmt_time(r["first"]),
                    "",
                    "",
                    "",
                ]
            )
    return "\n".join(
        [
            "SUMMARY (medians; engine times are whole simulate() calls; cpu = process CPU time,"
            " which does not count waiting for a core on a shared machine)",
            table(["metric", "wall", "cpu", "target", "wall/cpu"], rows),
        ]
    )


def main(argv: list[str] | None = None) -> int:
    """Run every measurement and print the tables (see the module docstring)."""
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7, help="timed runs of fast cases")
    parser.add_argument("--slow-repeats", type=int, default=3, help="timed runs of peers > 1 s")
    parser.add_argument("--no-peers", action="store_true", help="skip bdsim and python-control")
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--compile-child", help=argparse.SUPPRESS)
    parser.add_argument(
        "--compile-scaling", action="store_true", help="only part 5: first compiles"
    )
    parser.add_argument(
        "--per-tick", action="store_true", help="only the compiled loop's cost per tick"
    )
    args = parser.parse_args(argv)
    if args.child:
        _child()
        return 0
    if args.compile_child:
        _compile_child(args.compile_child)
        return 0
    if args.compile_scaling or args.per_tick:
        if args.compile_scaling:
            print(compile_scaling_report(compile_scaling()), end="\n\n")
        if args.per_tick:
            print(per_tick_report(per_tick_costs(args.repeats)))
        return 0
    import numba

    wall = time.perf_counter()
    print(f"cosim engine benchmark — {COMMAND}")
    print(
        f"python {platform.python_version()}, numpy {np.__version__}, numba {numba.__version__}"
        f", {os.cpu_count()} cores, {platform.machine()}; load average "
        f"{os.getloadavg()[0]:.2f} at start; medians of {args.repeats} runs "
        f"({args.slow_repeats} for peers over 1 s), wall clock\n"
    )
    p1 = Part1(args.repeats, args.slow_repeats, not args.no_peers)
    print(p1.report(), end="\n\n")
    compile_rows = compile_costs()
    print(compile_report(compile_rows), end="\n\n")
    print("checks\n" + table(["check", "value"], p1.checks), end="\n\n")
    print(call_costs(single_joint_loop(), p1.interpreted.cpu_median / TICKS), end="\n\n")
    p2 = Part2(args.repeats)
    print(p2.report(), end="\n\n")
    p3 = Part3(args.repeats, p1)
    print(p3.report(), end="\n\n")
    scaling = compile_scaling()
    print(compile_scaling_report(scaling), end="\n\n")
    print(summary(p1, p2, compile_rows, p3, scaling), end="\n\n")
    print(per_tick_report(per_tick_costs(args.repeats)))
    took = time.perf_counter() - wall
    print(f"\ncommand: {COMMAND}   (this run: {took:.0f} s, load {os.getloadavg()[0]:.2f} at end)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
