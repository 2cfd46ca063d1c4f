"""Kinematics benchmark: FK, closed-form IK and numerical IK of the UR5e, against peers.

Run from the repository root (about a minute on 2 cores; never run by the tests)::

    python benchmarks/kinematics.py

Part 1 -- forward kinematics, per call: ``Arm.fk`` (validating wrapper), the raw
``fk_kernel`` (what compiled loops call), pinocchio ``forwardKinematics`` (oracle model of
tests/golden/oracle.py, flange placement read), ur-analytic-ik ``forward_kinematics``,
roboticstoolbox ETS ``fkine`` (C), plain numpy (textbook D-H product).

Part 2 -- batched FK at N = 100,000: ``Arm.fk(Q)`` per configuration, against a
vectorised numpy D-H product and pinocchio per call.

Part 3 -- closed-form IK, all solutions: ``Arm.ik_all(T)`` on a batch of 10,000 poses and
per call, against ur-analytic-ik ``inverse_kinematics`` per call (C++). Both are then
asked for the upright pose [0, -π/2, 0, -π/2, 0, 0].

Part 4 -- numerical IK on 1,000 seeded random reachable targets from one fixed
non-singular q0, success judged by an independent FK (plain numpy) at 1e-10 m and
1e-9 rad: ``Arm.ik`` (defaults), pinocchio's documented damped-least-squares loop (CLIK
example: ``log6`` error, ``Jlog6``, damping 1e-12, full steps, up to 200 iterations, no
restarts, stop at |err| < 1e-11), and roboticstoolbox ``ik_LM`` (C++ ETS, Wampler
damping, its default 30 iterations and 100 searches; its ``tol`` bounds ½eᵀe, so its
default 1e-6 accepts millimetre errors: run at the default and at 1e-24).

Targets (issue 2): batched FK <= 1 µs per configuration; ik_all <= 20 µs per pose
batched; ik <= 150 µs mean per solve at >= 99.9% success. Every time printed is the
median of repeated runs in this one process; machines are noisy (±30 %).
"""

from __future__ import annotations

import importlib.util
import sys
import time
from pathlib import Path

import numpy as np
from _common import fmt_time, measure, table

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests" / "golden"))

from cosim.robot import Arm  # noqa: E402
from cosim.robot.kinematics import chain_arrays, fk_kernel  # noqa: E402

Q0 = np.array([0.1, -1.2, 1.4, -1.5, 1.2, 0.3])
UPRIGHT = np.array([0.0, -np.pi / 2, 0.0, -np.pi / 2, 0.0, 0.0])
TOL_P, TOL_O = 1e-10, 1e-9


def have(name: str) -> bool:
    return importlib.util.find_spec(name) is not None


def per_call(fn, args_list, repeats: int = 5) -> float:  # type: ignore[no-untyped-def]
    """Median over ``repeats`` of the mean time of ``fn(*a)`` over ``args_list`` [s]."""

    def run() -> None:
        for a in args_list:
            fn(*a)

    return measure(run, repeats=repeats).median / len(args_list)


def dh_numpy(arm: Arm, Q: np.ndarray) -> np.ndarray:
    """Textbook standard D-H product, vectorised over the batch: (N, 6) -> (N, 4, 4)."""
    m = arm.model
    Q = np.atleast_2d(Q)
    T = np.broadcast_to(np.eye(4), (Q.shape[0], 4, 4))
    for i in range(6):
        th = Q[:, i] + m.theta_offset[i]
        ct, st = np.cos(th), np.sin(th)
        ca, sa = np.cos(m.alpha[i]), np.sin(m.alpha[i])
        A = np.zeros((Q.shape[0], 4, 4))
        A[:, 0, 0], A[:, 0, 1], A[:, 0, 2], A[:, 0, 3] = ct, -st * ca, st * sa, m.a[i] * ct
        A[:, 1, 0], A[:, 1, 1], A[:, 1, 2], A[:, 1, 3] = st, ct * ca, -ct * sa, m.a[i] * st
        A[:, 2, 1], A[:, 2, 2], A[:, 2, 3] = sa, ca, m.d[i]
        A[:, 3, 3] = 1.0
        T = T @ A
    return T


def errors(Ta: np.ndarray, Tb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Independent pose errors: |Δp| and the atan2 rotation angle of R_aᵀ R_b."""
    pos = np.linalg.norm(Ta[..., :3, 3] - Tb[..., :3, 3], axis=-1)
    R = np.swapaxes(Ta[..., :3, :3], -1, -2) @ Tb[..., :3, :3]
    v = np.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0],
                  R[..., 1, 0] - R[..., 0, 1]], axis=-1)  # fmt: skip
    tr = np.trace(R, axis1=-2, axis2=-1)
    return pos, np.arctan2(0.5 * np.linalg.norm(v, axis=-1), 0.5 * (tr - 1.0))


def ratio(a: float, b: float | None) -> str:
    return "-" if b is None or not np.isfinite(b) else f"{a / b:.2f}"


def main() -> None:
    arm = Arm.load("ur5e")
    rng = np.random.default_rng(2024)
    Q = rng.uniform(-np.pi, np.pi, size=(100_000, 6))
    q_list = [(q,) for q in Q[:2000]]

    pin = None
    if have("pinocchio"):
        import oracle
        import pinocchio

        pin = pinocchio
        pm = oracle.build_pinocchio_model(arm.model)
        pdata = pm.createData()
        fid = pm.getFrameId(oracle.FLANGE)
    ur = None
    if have("ur_analytic_ik"):
        import ur_analytic_ik

        ur = ur_analytic_ik.ur5e
    rtb = None
    if have("roboticstoolbox"):
        import roboticstoolbox

        rtb = roboticstoolbox
        m = arm.model
        robot = rtb.DHRobot(
            [rtb.RevoluteDH(d=m.d[i], a=m.a[i], alpha=m.alpha[i]) for i in range(6)], name="UR5e"
        )
        ets = robot.ets()

    # ---------------------------------------------------------------- 1. FK per call
    print("1. forward kinematics, per call (2,000 random configurations, median of 5 runs)")
    chain = chain_arrays(arm.model)
    out = np.empty((4, 4))
    arm.fk(Q[0])
    t_arm = per_call(arm.fk, q_list)
    t_kernel = per_call(lambda q: fk_kernel(chain, q, out), q_list)
    rows = [
        ["cosim Arm.fk (validated)", fmt_time(t_arm), "1.00"],
        ["cosim fk_kernel (raw numba)", fmt_time(t_kernel), ratio(t_kernel, t_arm)],
    ]
    peers: dict[str, float] = {}
    if pin is not None:

        def pin_fk(q: np.ndarray) -> np.ndarray:
            pin.forwardKinematics(pm, pdata, q)
            return pin.updateFramePlacement(pm, pdata, fid)

        peers["pinocchio forwardKinematics + flange frame"] = per_call(pin_fk, q_list)
    if ur is not None:
        peers["ur-analytic-ik forward_kinematics"] = per_call(lambda q: ur.forward_kinematics(*q),
                                                              q_list)  # fmt: skip
    if rtb is not None:
        peers["roboticstoolbox ETS fkine"] = per_call(ets.fkine, q_list[:500])
    peers["plain numpy D-H product"] = per_call(lambda q: dh_numpy(arm, q), q_list[:500])
    for name, t in peers.items():
        rows.append([name, fmt_time(t), ratio(t, t_arm)])
    print(table(["", "per call", "÷ Arm.fk"], rows))

    # ------------------------------------------------------------- 2. batched FK
    print("\n2. batched forward kinematics, N = 100,000 (median of 5 runs)")
    arm.fk(Q[:10])
    t_batch = measure(lambda: arm.fk(Q), repeats=5).median / len(Q)
    t_np = measure(lambda: dh_numpy(arm, Q), repeats=3).median / len(Q)
    rows = [
        ["cosim Arm.fk(Q)", fmt_time(t_batch), "1.00", "<= 1 µs"],
        ["plain numpy D-H product, vectorised", fmt_time(t_np), ratio(t_np, t_batch), ""],
    ]
    key = "pinocchio forwardKinematics + flange frame"
    if key in peers:
        rows.append([f"{key} (per call)", fmt_time(peers[key]), ratio(peers[key], t_batch), ""])
    print(table(["", "per configuration", "÷ cosim", "target"], rows))
    err = np.abs(arm.fk(Q[:2000]) - dh_numpy(arm, Q[:2000])).max()
    print(f"   max |cosim - numpy| over 2,000 poses: {err:.1e}")

    # ------------------------------------------------------------ 3. ik_all
    print("\n3. closed-form IK, every solution (10,000 random poses, median of 5 runs)")
    T = arm.fk(Q[:10_000])
    arm.ik_all(T[:10])
    t_all_batch = measure(lambda: arm.ik_all(T), repeats=5).median / len(T)
    t_all_call = per_call(arm.ik_all, [(t,) for t in T[:2000]])
    rows = [["cosim Arm.ik_all(T batch)", fmt_time(t_all_batch), "1.00", "<= 20 µs"],
            ["cosim Arm.ik_all(T) per call", fmt_time(t_all_call),
             ratio(t_all_call, t_all_batch), ""]]  # fmt: skip
    sols = arm.ik_all(T)
    counts = np.array([len(s) for s in sols])
    pe, oe = errors(dh_numpy(arm, np.concatenate(sols)), np.repeat(T, counts, axis=0))
    notes = [f"   cosim: {counts.mean():.2f} solutions/pose, max error {pe.max():.1e} m, "
             f"{oe.max():.1e} rad (independent FK)"]  # fmt: skip
    Tc = [np.ascontiguousarray(t) for t in T[:2000]]
    if ur is not None:
        t_ur = per_call(ur.inverse_kinematics, [(t,) for t in Tc])
        rows.append(["ur-analytic-ik inverse_kinematics (C++)", fmt_time(t_ur),
                     ratio(t_ur, t_all_batch), ""])  # fmt: skip
        us = [ur.inverse_kinematics(t) for t in Tc]
        uc = np.array([len(s) for s in us])
        flat = np.array([s for group in us for s in group])
        upe, uoe = errors(dh_numpy(arm, flat), np.repeat(np.array(Tc), uc, axis=0))
        notes.append(f"   ur-analytic-ik: {uc.mean():.2f} solutions/pose, max error "
                     f"{upe.max():.1e} m, {uoe.max():.1e} rad")  # fmt: skip
    print(table(["", "per pose", "÷ cosim batch", "target"], rows))
    print("\n".join(notes))
    Tu = np.ascontiguousarray(arm.fk(UPRIGHT))
    n_ur = len(ur.inverse_kinematics(Tu)) if ur is not None else "-"
    print(f"   upright pose: cosim {len(arm.ik_all(Tu))} solutions, ur-analytic-ik {n_ur}")

    # -------------------------------------------------------------- 4. ik
    print("\n4. numerical IK, 1,000 seeded random reachable targets from one fixed q0")
    Qt = np.random.default_rng(7).uniform(-2 * np.pi, 2 * np.pi, size=(1000, 6))
    Qt[:, 2] = np.random.default_rng(8).uniform(-np.pi, np.pi, size=1000)
    Tt = dh_numpy(arm, Qt)
    arm.ik(Tt[0], Q0)
    runs = measure(lambda: [arm.ik(t, Q0) for t in Tt], repeats=3)
    res = runs.results[0]
    t_ik = runs.median / len(Tt)
    qs = np.array([r.q for r in res])
    pe, oe = errors(dh_numpy(arm, qs), Tt)
    ok = float(np.mean((pe <= TOL_P) & (oe <= TOL_O)))
    per_solve = []
    for t in Tt[:300]:
        t0 = time.perf_counter()
        arm.ik(t, Q0)
        per_solve.append(time.perf_counter() - t0)
    rows = [["cosim Arm.ik (DLS, restarts)", fmt_time(t_ik), fmt_time(float(np.median(per_solve))),
             f"{100 * ok:.1f}%", "1.00", "<= 150 µs, >= 99.9%"]]  # fmt: skip
    its = np.array([r.iterations for r in res])
    note = [f"   cosim: {its.mean():.1f} iterations on average, "
            f"{100 * np.mean([r.restarts > 0 for r in res]):.1f}% restarted"]  # fmt: skip

    if pin is not None:
        J6 = pm.getFrameId(oracle.FLANGE)

        def pin_dls(Tgoal: np.ndarray) -> np.ndarray:
            oMdes = pin.SE3(Tgoal[:3, :3], Tgoal[:3, 3])
            q = Q0.copy()
            for _ in range(200):
                pin.framesForwardKinematics(pm, pdata, q)
                iMd = pdata.oMf[J6].actInv(oMdes)
                err = pin.log(iMd).vector
                if np.linalg.norm(err) < 1e-11:
                    break
                J = pin.computeFrameJacobian(pm, pdata, q, J6)
                J = -pin.Jlog6(iMd.inverse()) @ J
                v = -J.T @ np.linalg.solve(J @ J.T + 1e-12 * np.eye(6), err)
                q = pin.integrate(pm, q, v)
            return q

        sub = Tt[:300]
        prun = measure(lambda: [pin_dls(t) for t in sub], repeats=1, warmup=0)
        pq = np.array(prun.results[0])
        ppe, poe = errors(dh_numpy(arm, pq), sub)
        pok = float(np.mean((ppe <= TOL_P) & (poe <= TOL_O)))
        t_pin = prun.median / len(sub)
        rows.append(["pinocchio DLS loop (CLIK example, 300 targets)", fmt_time(t_pin), "-",
                     f"{100 * pok:.1f}%", ratio(t_pin, t_ik), ""])  # fmt: skip
    if rtb is not None:
        for tol in (1e-6, 1e-24):
            sub = Tt[:300]
            ets.ik_LM(sub[0], q0=Q0, tol=tol)
            rrun = measure(lambda tol=tol, sub=sub: [ets.ik_LM(t, q0=Q0, tol=tol) for t in sub],
                           repeats=1)  # fmt: skip
            rq = np.array([r.q for r in rrun.results[0]])
            rflag = np.mean([bool(r.success) for r in rrun.results[0]])
            rpe, roe = errors(dh_numpy(arm, rq), sub)
            rok = float(np.mean((rpe <= TOL_P) & (roe <= TOL_O)))
            t_r = rrun.median / len(sub)
            rows.append([f"roboticstoolbox ik_LM tol={tol:g} (300 targets)", fmt_time(t_r), "-",
                         f"{100 * rok:.1f}%", ratio(t_r, t_ik), ""])  # fmt: skip
            note.append(f"   ik_LM tol={tol:g}: reports success for {100 * rflag:.1f}%, "
                        f"median position error {np.median(rpe):.1e} m")  # fmt: skip
    print(table(["", "mean per solve", "median", "success (FK)", "÷ cosim", "target"], rows))
    print("\n".join(note))


if __name__ == "__main__":
    main()
