"""Trajectory benchmark: sampling a joint quintic and planning a Cartesian line, vs peers.

Run from the repository root (about half a minute on 2 cores; never run by the tests)::

    python benchmarks/trajectory.py

Part 1 — a 6-joint rest-to-rest quintic sampled at 10,000 times (q, qd, qdd, each
(10000, 6)): ``JointTrajectory.sample`` (validation + allocation + the numba kernel;
results dropped, so the allocator reuses the memory), the same keeping every result
(each call then touches 1.4 MB of fresh pages: the page-fault cost of this machine),
``sample(t, out=...)`` and the raw ``pp_eval`` kernel into preallocated outputs, and
per sample ``pp_eval_one`` from a compiled loop (what the planner block does every
tick); a floor (a compiled loop that only stores the same three outputs: what this
machine's memory allows); against scipy's ``PPoly`` (three calls: position and two
derivatives), a plain vectorised numpy closed form, and roboticstoolbox ``jtraj`` at 100
and 10,000 steps.

Part 2 — a Cartesian straight line of 1,000 samples *including IK* on the UR5e
(``cartesian_line``: slerp, quintic time law, warm-started DLS per sample, branch checks,
qd and qdd), against roboticstoolbox ``ctraj`` (poses only, no IK) at 100 and 1,000
steps, ``ctraj`` + ``ikine_LM`` per pose (roboticstoolbox's UR5 D-H model, warm-started
from the previous solution; 100 steps), and a Python loop over the public ``Arm.ik`` per
sample (the same DLS, called 1,000 times through its validating wrapper).

Targets (issue 4): sampling <= 0.2 ms; Cartesian line with IK <= 20 ms. Every time
printed is a median of repeated runs in this one process; machines are noisy (±30 %).
"""

from __future__ import annotations

import sys
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np
from _common import fmt_time, measure, table
from numba import njit
from scipy.interpolate import PPoly
from scipy.spatial.transform import Rotation

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from cosim.robot import Arm  # noqa: E402
from cosim.robot.trajectory import cartesian_line, pp_eval, pp_eval_one, quintic  # noqa: E402

Q0 = np.array([0.0, -1.57, 0.0, -1.57, 0.0, 0.0])
QF = np.array([0.5, -1.2, 0.8, -1.2, 0.3, 0.0])
Q_A = np.array([0.3, -1.2, 1.4, -1.6, 1.2, 0.4])


@njit(cache=True)
def _tick_loop(
    breaks: np.ndarray, coefs: np.ndarray, t: np.ndarray, q: np.ndarray, qd: np.ndarray,
    qdd: np.ndarray,
) -> float:  # fmt: skip
    """What a compiled planner block does: one pp_eval_one per tick into its buffers."""
    acc = 0.0
    for k in range(t.shape[0]):
        pp_eval_one(breaks, coefs, t[k], q, qd, qdd)
        acc += q[0]
    return acc


@njit(cache=True)
def _store_floor(t: np.ndarray, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> None:
    """The hardware floor of sampling: the same 3 x (m, 6) stores, no arithmetic to speak
    of. On a machine with slow memory this alone can exceed the 0.2 ms target."""
    for i in range(t.shape[0]):
        x = t[i]
        for j in range(q.shape[1]):
            q[i, j] = x
            qd[i, j] = x
            qdd[i, j] = x


def _numpy_closed_form(t: np.ndarray, T: float) -> tuple[np.ndarray, ...]:
    u = (t / T)[:, None]
    h = QF - Q0
    return (
        Q0 + h * (10 * u**3 - 15 * u**4 + 6 * u**5),
        h * (30 * u**2 - 60 * u**3 + 30 * u**4) / T,
        h * (60 * u - 180 * u**2 + 120 * u**3) / T**2,
    )


def part1(rows: list[list[str]]) -> float:
    T = 2.0
    m = 10_000
    traj = quintic(Q0, QF, T)
    t = np.linspace(0.0, T, m)
    out = np.empty((3, m, 6))
    one = np.empty((3, 6))
    ref = PPoly(traj.coefs[:, ::-1, :].transpose(1, 0, 2), traj.breaks)
    dref, ddref = ref.derivative(1), ref.derivative(2)

    def discard(fn: Callable[[], object]) -> Callable[[], None]:
        """Time ``fn`` without keeping its result (freed memory is reused)."""

        def run() -> None:
            fn()

        return run

    kept: list[object] = []
    timings = {
        "cosim JointTrajectory.sample": measure(
            discard(lambda: traj.sample(t)), repeats=300, warmup=5
        ),
        "cosim sample, keeping every result (fresh pages)": measure(
            lambda: kept.append(traj.sample(t)), repeats=100, warmup=5
        ),
        "cosim sample(t, out=...) (preallocated)": measure(
            discard(lambda: traj.sample(t, out=(out[0], out[1], out[2]))), repeats=300, warmup=5
        ),
        "cosim pp_eval kernel (preallocated)": measure(
            lambda: pp_eval(traj.breaks, traj.coefs, t, out[0], out[1], out[2]),
            repeats=300,
            warmup=5,
        ),
        "cosim pp_eval_one x 10,000 (tick loop)": measure(
            lambda: _tick_loop(traj.breaks, traj.coefs, t, one[0], one[1], one[2]),
            repeats=300,
            warmup=5,
        ),
        "floor: numba loop storing the same 3 x (10,000, 6) outputs": measure(
            lambda: _store_floor(t, out[0], out[1], out[2]), repeats=300, warmup=5
        ),
        "scipy PPoly (q, qd, qdd)": measure(
            discard(lambda: (ref(t), dref(t), ddref(t))), repeats=100, warmup=2
        ),
        "numpy closed form": measure(
            discard(lambda: _numpy_closed_form(t, T)), repeats=100, warmup=2
        ),
    }
    kept.clear()
    # the numbers agree before they are compared
    q, qd, qdd = traj.sample(t)
    for a, b in zip((q, qd, qdd), _numpy_closed_form(t, T), strict=True):
        assert np.abs(a - b).max() < 1e-12
    try:
        import roboticstoolbox as rtb

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            timings["roboticstoolbox jtraj, 100 steps"] = measure(
                discard(lambda: rtb.jtraj(Q0, QF, 100)), repeats=100, warmup=2
            )
            timings["roboticstoolbox jtraj, 10,000 steps"] = measure(
                discard(lambda: rtb.jtraj(Q0, QF, m)), repeats=50, warmup=2
            )
            jt = rtb.jtraj(Q0, QF, np.linspace(0, T, m))
        assert np.abs(jt.q - q).max() < 1e-9
    except ImportError:
        print("(roboticstoolbox-python not installed: its rows are skipped)")
    base = timings["cosim JointTrajectory.sample"].median
    for name, tm in timings.items():
        rows.append(["quintic 6 joints x 10,000 times: " + name, fmt_time(tm.median),
                     f"{tm.median / base:.2f}"])  # fmt: skip
    return base


def part2(rows: list[list[str]]) -> float:
    arm = Arm.load(ROOT / "models" / "arms" / "ur5e.toml")
    T0 = arm.fk(Q_A)
    T1 = T0.copy()
    T1[:3, 3] += [0.1, -0.15, 0.05]
    T1[:3, :3] = Rotation.from_euler("xyz", [0.2, -0.1, 0.3]).as_matrix() @ T0[:3, :3]
    m = 1000
    line = cartesian_line(arm, T0, T1, Q_A, duration=2.0, samples=m)
    timings = {
        "cosim cartesian_line (with IK)": measure(
            lambda: cartesian_line(arm, T0, T1, Q_A, duration=2.0, samples=m) and None,
            repeats=30,
            warmup=2,
        )
    }

    def python_loop() -> np.ndarray:
        q = np.empty((m, 6))
        prev = Q_A
        for i in range(m):
            r = arm.ik(line.poses[i], prev, restarts=0, tol_orientation=1e-10)
            q[i] = prev = r.q
        return q

    timings["Python loop over Arm.ik (same DLS)"] = measure(python_loop, repeats=5, warmup=1)
    assert np.abs(timings["Python loop over Arm.ik (same DLS)"].results[0] - line.q).max() < 1e-9
    try:
        import roboticstoolbox as rtb
        from spatialmath import SE3

        S0, S1 = SE3(T0, check=False), SE3(T1, check=False)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            timings["roboticstoolbox ctraj, 100 poses (no IK)"] = measure(
                lambda: rtb.ctraj(S0, S1, 100) and None, repeats=30, warmup=2
            )
            timings["roboticstoolbox ctraj, 1,000 poses (no IK)"] = measure(
                lambda: rtb.ctraj(S0, S1, 1000) and None, repeats=10, warmup=1
            )
            ur5 = rtb.models.DH.UR5()
            poses = rtb.ctraj(S0, S1, 100)
            seed = ur5.ikine_LM(poses[0], q0=Q_A).q

            def rtb_ik() -> int:
                prev, ok = seed, 0
                for P in poses:
                    sol = ur5.ikine_LM(P, q0=prev)
                    ok += int(sol.success)
                    prev = sol.q
                return ok

            timings["roboticstoolbox ctraj + ikine_LM, 100 poses (UR5)"] = measure(
                rtb_ik, repeats=5, warmup=1
            )
    except ImportError:
        print("(roboticstoolbox-python not installed: its rows are skipped)")
    base = timings["cosim cartesian_line (with IK)"].median
    for name, tm in timings.items():
        rows.append(["Cartesian line, 1,000 samples: " + name, fmt_time(tm.median),
                     f"{tm.median / base:.2f}"])  # fmt: skip
    print(
        f"line: max IK iterations per sample {line.iterations.max()}, max position error"
        f" {line.position_error.max():.2g} m, orientation {line.orientation_error.max():.2g} rad"
    )
    return base


def main() -> None:
    rows: list[list[str]] = []
    sample = part1(rows)
    line = part2(rows)
    print(table(["what", "median", "ratio to cosim"], rows))
    print()
    print(f"target: quintic sampling <= 0.2 ms  -> {fmt_time(sample)}"
          f" ({'met' if sample <= 2e-4 else 'NOT met'})")  # fmt: skip
    print(f"target: Cartesian line with IK <= 20 ms -> {fmt_time(line)}"
          f" ({'met' if line <= 2e-2 else 'NOT met'})")  # fmt: skip


if __name__ == "__main__":
    main()
