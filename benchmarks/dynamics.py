"""Dynamics benchmark: inverse dynamics, mass matrix, forward dynamics of the UR5e, with peers.

Run from the repository root (about a minute on 2 cores; never run by the tests)::

    python benchmarks/dynamics.py

Part 1 -- per call: ``Arm.inverse_dynamics`` / ``mass_matrix`` / ``forward_dynamics``
(validating methods), the same through the free functions of ``cosim.robot.dynamics``,
and the exported numba kernels called from a compiled loop (what a compiled tick loop
pays); against pinocchio ``rnea`` / ``crba`` / ``aba`` (the oracle model of
tests/golden/oracle.py), roboticstoolbox ``rne`` / ``inertia`` / ``accel`` (DHRobot,
C ``frne``) and a plain-numpy baseline (textbook Newton–Euler with 4x4 transforms and
the cross products written out (``np.cross`` on 3-vectors costs
~50 µs here); M column by column from unit-acceleration RNEA calls; forward dynamics by
``np.linalg.solve``).

Part 2 -- batched inverse dynamics over a 1,000-sample quintic trajectory:
``Arm.inverse_dynamics(Q, QD, QDD)`` per sample, against per-sample loops of pinocchio,
roboticstoolbox and numpy.

Part 3 -- the forward-dynamics algorithm: the shipped ``M⁻¹(τ − h)`` (RNEA + CRBA +
Cholesky, ``cosim.robot._dyn_kernels._fd_loop``) against an articulated-body algorithm
written here in the same style (numba, link frames, the same inlined chain primitives,
3x3 blocks for the 6x6 articulated inertias), both in one compiled loop over 10,000
states, after checking that they agree.

Every peer is first checked against cosim on the same states (max difference printed), so
the times compare the same computation. Targets (issue 3): per call ID <= 5 µs, M <= 5 µs,
FD <= 10 µs; batched ID <= 1 µs per sample. Times are medians of repeated runs in this
one process, wall clock and process CPU time; the machine is 2 shared cores (±30 %).
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
from _common import fmt_time, measure, table
from numba import njit

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests" / "golden"))

from cosim.robot import Arm  # noqa: E402
from cosim.robot import _dyn_kernels as K  # noqa: E402, N812
from cosim.robot import dynamics as dyn  # noqa: E402
from cosim.robot.trajectory import quintic  # noqa: E402

G = np.array([0.0, 0.0, -9.81])
CALLS = 2000  # calls per timed run in part 1


def have(name: str) -> bool:
    return importlib.util.find_spec(name) is not None


def per_call(fn, args_list, repeats: int = 7) -> tuple[float, float]:  # type: ignore[no-untyped-def]
    """Median wall and CPU time of one ``fn(*a)``, over runs of the whole ``args_list``."""

    def run() -> None:
        for a in args_list:
            fn(*a)

    t = measure(run, repeats=repeats)
    return t.median / len(args_list), t.cpu_median / len(args_list)


# ------------------------------------------------------------------- numpy baseline


def _dh(a: float, d: float, alpha: float, theta: float) -> np.ndarray:
    ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
    return np.array(
        [
            [ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0, sa, ca, d],
            [0, 0, 0, 1.0],
        ]
    )


def _cx(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product written out: np.cross on 3-vectors costs ~50 µs here (numpy 2.4)."""
    return np.array(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )


def rne_numpy(m, q, qd, qdd, g=G):  # type: ignore[no-untyped-def]
    """Textbook Newton–Euler (Craig ch. 6 style, standard D-H, link frames), plain numpy
    with the cross products written out (:func:`_cx`)."""
    n = 6
    Rs, ps = [], []
    for i in range(n):
        T = _dh(m.a[i], m.d[i], m.alpha[i], q[i] + m.theta_offset[i])
        Rs.append(T[:3, :3])
        ps.append(T[:3, 3])
    z = np.array([0.0, 0.0, 1.0])
    w, dw, a = np.zeros(3), np.zeros(3), -np.asarray(g, dtype=float)
    F, N = [], []
    for i in range(n):
        R = Rs[i]
        pst = R.T @ ps[i]  # origin of frame i from frame i-1, in frame i
        wp = R.T @ w
        w = wp + R.T @ z * qd[i]
        dw = R.T @ dw + R.T @ z * qdd[i] + _cx(wp, R.T @ z * qd[i])
        a = R.T @ a + _cx(dw, pst) + _cx(w, _cx(w, pst))
        c = m.com[i]
        ac = a + _cx(dw, c) + _cx(w, _cx(w, c))
        I = m.inertia[i]  # noqa: E741
        F.append(m.mass[i] * ac)
        N.append(I @ dw + _cx(w, I @ w))
    f, nm, tau = np.zeros(3), np.zeros(3), np.zeros(n)
    for i in range(n - 1, -1, -1):
        R = Rs[i]
        pst = R.T @ ps[i]
        if i < n - 1:
            Rn = Rs[i + 1]
            fn_, nn = Rn @ f, Rn @ nm
        else:
            fn_, nn = np.zeros(3), np.zeros(3)
        f = F[i] + fn_
        nm = N[i] + nn + _cx(pst + m.com[i], F[i]) + _cx(pst, fn_)
        tau[i] = nm @ (R.T @ z)
    return tau


def mass_numpy(m, q):  # type: ignore[no-untyped-def]
    z = np.zeros(6)
    return np.stack([rne_numpy(m, q, z, np.eye(6)[j], g=np.zeros(3)) for j in range(6)], axis=1)


def fd_numpy(m, q, qd, tau):  # type: ignore[no-untyped-def]
    h = rne_numpy(m, q, qd, np.zeros(6))
    return np.linalg.solve(mass_numpy(m, q), tau - h)


# ------------------------------------------------------------- ABA candidate (numba)


@njit(cache=False)
def _aba_loop(
    pre,
    post,
    offset,
    mass,
    com,
    inertia,
    armature,
    viscous,
    coulomb,
    cvel,
    Q,
    QD,  # type: ignore[no-untyped-def]
    TAU,
    gravity,
    OUT,
):
    """Articulated-body algorithm (Featherstone), link frames, spatial vectors (ω; v)."""
    B, n = Q.shape
    A = np.empty((n, 4, 4))
    S = np.empty((n, 6))
    v = np.empty((n, 6))
    c = np.empty((n, 6))
    IA = np.empty((n, 6, 6))
    pA = np.empty((n, 6))
    U = np.empty((n, 6))
    D = np.empty(n)
    u = np.empty(n)
    ap = np.empty(6)
    vj = np.empty(6)
    h = np.empty(6)
    Ia = np.empty((6, 6))
    pa = np.empty(6)
    Bm = np.empty((6, 6))
    Tm = np.zeros((3, 3))
    for k in range(B):
        K._local(pre, post, offset, Q[k], A)
        # pass 1: velocities, bias accelerations, rigid-body inertias and bias forces
        for i in range(n):
            Pi = post[i]
            ux, uy, uz = Pi[2, 0], Pi[2, 1], Pi[2, 2]
            rx = Pi[0, 0] * Pi[0, 3] + Pi[1, 0] * Pi[1, 3] + Pi[2, 0] * Pi[2, 3]
            ry = Pi[0, 1] * Pi[0, 3] + Pi[1, 1] * Pi[1, 3] + Pi[2, 1] * Pi[2, 3]
            rz = Pi[0, 2] * Pi[0, 3] + Pi[1, 2] * Pi[1, 3] + Pi[2, 2] * Pi[2, 3]
            s3, s4, s5 = K._cross(ux, uy, uz, rx, ry, rz)
            S[i, 0], S[i, 1], S[i, 2], S[i, 3], S[i, 4], S[i, 5] = ux, uy, uz, s3, s4, s5
            if i == 0:
                w0 = w1 = w2 = l0 = l1 = l2 = 0.0
            else:
                Ai = A[i]
                pw0, pw1, pw2 = v[i - 1, 0], v[i - 1, 1], v[i - 1, 2]
                tx, ty, tz = Ai[0, 3], Ai[1, 3], Ai[2, 3]
                e0, e1, e2 = K._cross(pw0, pw1, pw2, tx, ty, tz)
                q0 = v[i - 1, 3] + e0
                q1 = v[i - 1, 4] + e1
                q2 = v[i - 1, 5] + e2
                w0 = Ai[0, 0] * pw0 + Ai[1, 0] * pw1 + Ai[2, 0] * pw2
                w1 = Ai[0, 1] * pw0 + Ai[1, 1] * pw1 + Ai[2, 1] * pw2
                w2 = Ai[0, 2] * pw0 + Ai[1, 2] * pw1 + Ai[2, 2] * pw2
                l0 = Ai[0, 0] * q0 + Ai[1, 0] * q1 + Ai[2, 0] * q2
                l1 = Ai[0, 1] * q0 + Ai[1, 1] * q1 + Ai[2, 1] * q2
                l2 = Ai[0, 2] * q0 + Ai[1, 2] * q1 + Ai[2, 2] * q2
            qd = QD[k, i]
            for r in range(6):
                vj[r] = S[i, r] * qd
            v[i, 0], v[i, 1], v[i, 2] = w0 + vj[0], w1 + vj[1], w2 + vj[2]
            v[i, 3], v[i, 4], v[i, 5] = l0 + vj[3], l1 + vj[4], l2 + vj[5]
            # c = v ×m (S qd): (w × sw, w × sv + vo × sw)
            a0, a1, a2 = K._cross(v[i, 0], v[i, 1], v[i, 2], vj[0], vj[1], vj[2])
            b0, b1, b2 = K._cross(v[i, 0], v[i, 1], v[i, 2], vj[3], vj[4], vj[5])
            d0, d1, d2 = K._cross(v[i, 3], v[i, 4], v[i, 5], vj[0], vj[1], vj[2])
            c[i, 0], c[i, 1], c[i, 2] = a0, a1, a2
            c[i, 3], c[i, 4], c[i, 5] = b0 + d0, b1 + d1, b2 + d2
            # spatial inertia at the link origin: [Ic + m cx cxᵀ, m cx; m cxᵀ, m 1]
            m = mass[i]
            cx, cy, cz = com[i, 0], com[i, 1], com[i, 2]
            cc = cx * cx + cy * cy + cz * cz
            Ii = IA[i]
            for r in range(3):
                for s_ in range(3):
                    Ii[r, s_] = inertia[i, r, s_] - m * (com[i, r] * com[i, s_])
                    Ii[r + 3, s_ + 3] = m if r == s_ else 0.0
                Ii[r, r] += m * cc
            Ii[0, 3], Ii[0, 4], Ii[0, 5] = 0.0, -m * cz, m * cy
            Ii[1, 3], Ii[1, 4], Ii[1, 5] = m * cz, 0.0, -m * cx
            Ii[2, 3], Ii[2, 4], Ii[2, 5] = -m * cy, m * cx, 0.0
            for r in range(3):
                for s_ in range(3):
                    Ii[s_ + 3, r] = Ii[r, s_ + 3]
            # pA = v ×f (I v): (w × h + vo × p, w × p) with (h; p) = I v
            for r in range(6):
                acc = 0.0
                for s_ in range(6):
                    acc += Ii[r, s_] * v[i, s_]
                h[r] = acc
            a0, a1, a2 = K._cross(v[i, 0], v[i, 1], v[i, 2], h[0], h[1], h[2])
            b0, b1, b2 = K._cross(v[i, 3], v[i, 4], v[i, 5], h[3], h[4], h[5])
            d0, d1, d2 = K._cross(v[i, 0], v[i, 1], v[i, 2], h[3], h[4], h[5])
            pA[i, 0], pA[i, 1], pA[i, 2] = a0 + b0, a1 + b1, a2 + b2
            pA[i, 3], pA[i, 4], pA[i, 5] = d0, d1, d2
        # pass 2: articulated inertias, inward
        for i in range(n - 1, -1, -1):
            Ii = IA[i]
            for r in range(6):
                acc = 0.0
                for s_ in range(6):
                    acc += Ii[r, s_] * S[i, s_]
                U[i, r] = acc
            Di = armature[i]
            sp = 0.0
            for r in range(6):
                Di += S[i, r] * U[i, r]
                sp += S[i, r] * pA[i, r]
            D[i] = Di
            u[i] = TAU[k, i] - K._friction(viscous[i], coulomb[i], cvel[i], QD[k, i]) - sp
            if i == 0:
                continue
            for r in range(6):
                for s_ in range(6):
                    Ia[r, s_] = Ii[r, s_] - U[i, r] * U[i, s_] / Di
            for r in range(6):
                acc = pA[i, r] + U[i, r] * u[i] / Di
                for s_ in range(6):
                    acc += Ia[r, s_] * c[i, s_]
                pa[r] = acc
            # to the parent: rotate the blocks by R, then shift the origin by t
            Ai = A[i]
            for br in range(2):
                for bc in range(2):
                    for r in range(3):
                        for s_ in range(3):
                            acc = 0.0
                            for x in range(3):
                                for y in range(3):
                                    acc += Ai[r, x] * Ia[3 * br + x, 3 * bc + y] * Ai[s_, y]
                            Bm[3 * br + r, 3 * bc + s_] = acc
            tx, ty, tz = Ai[0, 3], Ai[1, 3], Ai[2, 3]
            Tm[0, 1], Tm[0, 2], Tm[1, 0], Tm[1, 2], Tm[2, 0], Tm[2, 1] = -tz, ty, tz, -tx, -ty, tx
            P = IA[i - 1]
            for r in range(3):
                for s_ in range(3):
                    b11 = Bm[r, s_]
                    tb21 = 0.0
                    b12t = 0.0
                    tb22t = 0.0
                    tb22 = 0.0
                    for x in range(3):
                        tb21 += Tm[r, x] * Bm[3 + x, s_]
                        b12t += Bm[r, 3 + x] * Tm[x, s_]
                        tb22 += Tm[r, x] * Bm[3 + x, 3 + s_]
                        for y in range(3):
                            tb22t += Tm[r, x] * Bm[3 + x, 3 + y] * Tm[y, s_]
                    P[r, s_] += b11 + tb21 - b12t - tb22t
                    P[r, 3 + s_] += Bm[r, 3 + s_] + tb22
                    P[3 + r, 3 + s_] += Bm[3 + r, 3 + s_]
            for r in range(3):
                for s_ in range(3):
                    P[3 + s_, r] = P[r, 3 + s_]
            n0 = Ai[0, 0] * pa[0] + Ai[0, 1] * pa[1] + Ai[0, 2] * pa[2]
            n1 = Ai[1, 0] * pa[0] + Ai[1, 1] * pa[1] + Ai[1, 2] * pa[2]
            n2 = Ai[2, 0] * pa[0] + Ai[2, 1] * pa[1] + Ai[2, 2] * pa[2]
            f0 = Ai[0, 0] * pa[3] + Ai[0, 1] * pa[4] + Ai[0, 2] * pa[5]
            f1 = Ai[1, 0] * pa[3] + Ai[1, 1] * pa[4] + Ai[1, 2] * pa[5]
            f2 = Ai[2, 0] * pa[3] + Ai[2, 1] * pa[4] + Ai[2, 2] * pa[5]
            e0, e1, e2 = K._cross(tx, ty, tz, f0, f1, f2)
            pA[i - 1, 0] += n0 + e0
            pA[i - 1, 1] += n1 + e1
            pA[i - 1, 2] += n2 + e2
            pA[i - 1, 3] += f0
            pA[i - 1, 4] += f1
            pA[i - 1, 5] += f2
        # pass 3: accelerations, outward (base acceleration -g: gravity)
        pa0, pa1, pa2 = 0.0, 0.0, 0.0
        pl0, pl1, pl2 = -gravity[0], -gravity[1], -gravity[2]
        for i in range(n):
            Ai = A[i]
            tx, ty, tz = Ai[0, 3], Ai[1, 3], Ai[2, 3]
            e0, e1, e2 = K._cross(pa0, pa1, pa2, tx, ty, tz)
            q0, q1, q2 = pl0 + e0, pl1 + e1, pl2 + e2
            ap[0] = Ai[0, 0] * pa0 + Ai[1, 0] * pa1 + Ai[2, 0] * pa2 + c[i, 0]
            ap[1] = Ai[0, 1] * pa0 + Ai[1, 1] * pa1 + Ai[2, 1] * pa2 + c[i, 1]
            ap[2] = Ai[0, 2] * pa0 + Ai[1, 2] * pa1 + Ai[2, 2] * pa2 + c[i, 2]
            ap[3] = Ai[0, 0] * q0 + Ai[1, 0] * q1 + Ai[2, 0] * q2 + c[i, 3]
            ap[4] = Ai[0, 1] * q0 + Ai[1, 1] * q1 + Ai[2, 1] * q2 + c[i, 4]
            ap[5] = Ai[0, 2] * q0 + Ai[1, 2] * q1 + Ai[2, 2] * q2 + c[i, 5]
            ua = 0.0
            for r in range(6):
                ua += U[i, r] * ap[r]
            qdd = (u[i] - ua) / D[i]
            OUT[k, i] = qdd
            pa0, pa1, pa2 = ap[0] + S[i, 0] * qdd, ap[1] + S[i, 1] * qdd, ap[2] + S[i, 2] * qdd
            pl0, pl1, pl2 = ap[3] + S[i, 3] * qdd, ap[4] + S[i, 4] * qdd, ap[5] + S[i, 5] * qdd
    return 0


@njit(cache=False)
def _kernel_loop(P, Q, QD, QDD, g, OUT, which):  # type: ignore[no-untyped-def]
    """Call an exported kernel once per row from compiled code (what a tick loop pays)."""
    pre, post, off, mass, com, inertia, arm, vis, cou, cv = K.unpack(P, Q.shape[1])
    M = np.empty((Q.shape[1], Q.shape[1]))
    for k in range(Q.shape[0]):
        if which == 0:
            dyn.rnea_kernel(
                pre,
                post,
                off,
                mass,
                com,
                inertia,
                arm,
                vis,
                cou,
                cv,
                Q[k],
                QD[k],
                QDD[k],
                g,
                OUT[k],
            )
        elif which == 1:
            dyn.mass_matrix_kernel(pre, post, off, mass, com, inertia, arm, Q[k], M)
        else:
            dyn.forward_dynamics_kernel(
                pre,
                post,
                off,
                mass,
                com,
                inertia,
                arm,
                vis,
                cou,
                cv,
                Q[k],
                QD[k],
                QDD[k],
                g,
                OUT[k],
            )
    return 0


def rtb_robot(arm: Arm):  # type: ignore[no-untyped-def]
    import roboticstoolbox as rtb

    m = arm.model
    links = [
        rtb.RevoluteDH(
            d=m.d[i],
            a=m.a[i],
            alpha=m.alpha[i],
            offset=m.theta_offset[i],
            m=m.mass[i],
            r=m.com[i],
            I=m.inertia[i],
            G=1.0,
            Jm=0.0,
            B=0.0,
            Tc=[0.0, 0.0],
        )
        for i in range(6)
    ]
    return rtb.DHRobot(links, name="UR5e", gravity=[0.0, 0.0, -9.81])


def main() -> None:
    arm = Arm.load("ur5e")
    model = arm.model
    rng = np.random.default_rng(0)
    Q = rng.uniform(-np.pi, np.pi, (CALLS, 6))
    QD = rng.normal(0, 1.0, (CALLS, 6))
    QDD = rng.normal(0, 2.0, (CALLS, 6))
    TAU = arm.inverse_dynamics(Q, QD, QDD)
    rows3 = [(Q[k], QD[k], QDD[k]) for k in range(CALLS)]
    rowsF = [(Q[k], QD[k], TAU[k]) for k in range(CALLS)]
    rows1 = [(Q[k],) for k in range(CALLS)]
    P = dyn.kernel_params(model).pack
    OUT = np.empty((CALLS, 6))

    print("checks on the timed states (max |difference| against cosim):")
    res: dict[str, dict[str, tuple[float, float]]] = {"ID": {}, "M": {}, "FD": {}}
    res["ID"]["cosim Arm method"] = per_call(arm.inverse_dynamics, rows3)
    res["ID"]["cosim free function"] = per_call(lambda *a: dyn.inverse_dynamics(model, *a), rows3)
    res["M"]["cosim Arm method"] = per_call(arm.mass_matrix, rows1)
    res["M"]["cosim free function"] = per_call(lambda q: dyn.mass_matrix(model, q), rows1)
    res["FD"]["cosim Arm method"] = per_call(arm.forward_dynamics, rowsF)
    res["FD"]["cosim free function"] = per_call(lambda *a: dyn.forward_dynamics(model, *a), rowsF)
    for key, which, third in (("ID", 0, QDD), ("M", 1, QDD), ("FD", 2, TAU)):
        _kernel_loop(P, Q[:2], QD[:2], third[:2], G, OUT[:2], which)
        t = measure(lambda w=which, x=third: _kernel_loop(P, Q, QD, x, G, OUT, w), repeats=7)
        res[key]["cosim kernel in a numba loop"] = (t.median / CALLS, t.cpu_median / CALLS)

    if have("pinocchio"):
        import oracle
        import pinocchio

        pm = oracle.build_pinocchio_model(model)
        data = pm.createData()
        d_id = max(np.abs(pinocchio.rnea(pm, data, *r) - TAU[k]).max() for k, r in enumerate(rows3))
        print(f"  pinocchio rnea {d_id:.1e} N m")
        res["ID"]["pinocchio rnea"] = per_call(lambda *a: pinocchio.rnea(pm, data, *a), rows3)
        res["M"]["pinocchio crba"] = per_call(lambda q: pinocchio.crba(pm, data, q), rows1)
        res["FD"]["pinocchio aba"] = per_call(lambda *a: pinocchio.aba(pm, data, *a), rowsF)
    else:
        print("  pinocchio: not installed (the oracle extra), skipped")
    if have("roboticstoolbox"):
        robot = rtb_robot(arm)
        sub = slice(0, 200)
        d_id = max(np.abs(robot.rne(*rows3[k]) - TAU[k]).max() for k in range(200))
        d_m = max(np.abs(robot.inertia(Q[k]) - arm.mass_matrix(Q[k])).max() for k in range(200))
        d_fd = max(np.abs(robot.accel(*rowsF[k]) - QDD[k]).max() for k in range(50))
        print(f"  roboticstoolbox rne {d_id:.1e} N m, inertia {d_m:.1e} kg m², accel {d_fd:.1e}")
        res["ID"]["roboticstoolbox rne (C)"] = per_call(robot.rne, rows3[sub])
        res["M"]["roboticstoolbox inertia"] = per_call(robot.inertia, rows1[sub])
        res["FD"]["roboticstoolbox accel"] = per_call(robot.accel, rowsF[:50], repeats=3)
    else:
        print("  roboticstoolbox: not installed, skipped")
    d_np = max(np.abs(rne_numpy(model, *rows3[k]) - TAU[k]).max() for k in range(100))
    d_fd = max(np.abs(fd_numpy(model, *rowsF[k]) - QDD[k]).max() for k in range(50))
    print(f"  plain numpy rne {d_np:.1e} N m, forward dynamics {d_fd:.1e} rad/s²")
    res["ID"]["plain numpy rne"] = per_call(lambda *a: rne_numpy(model, *a), rows3[:200], 3)
    res["M"]["plain numpy (6 rne)"] = per_call(lambda q: mass_numpy(model, q), rows1[:50], 3)
    res["FD"]["plain numpy (rne + M + solve)"] = per_call(
        lambda *a: fd_numpy(model, *a), rowsF[:50], 3
    )

    targets = {"ID": 5e-6, "M": 5e-6, "FD": 10e-6}
    print("\nPart 1 -- per call (median wall / CPU time; ratio = peer wall / cosim Arm wall)")
    for key in ("ID", "M", "FD"):
        ref = res[key]["cosim Arm method"][0]
        rows = [
            [name, fmt_time(w), fmt_time(c), f"{w / ref:.2f}"] for name, (w, c) in res[key].items()
        ]
        print(f"\n{key} (target <= {fmt_time(targets[key])} per call)")
        print(table(["", "wall", "cpu", "ratio"], rows))

    # part 2: a 1,000-sample quintic
    traj = quintic([0.0, -1.9, 1.2, -0.6, 1.1, 0.0], [1.0, -0.8, 0.4, -1.5, 0.2, 0.9], 2.0)
    t = np.linspace(0.0, 2.0, 1000)
    q, qd, qdd = traj.sample(t)
    batch = measure(lambda: arm.inverse_dynamics(q, qd, qdd), repeats=21)
    rows2 = [
        [
            "cosim Arm.inverse_dynamics(Q, QD, QDD)",
            fmt_time(batch.median / 1000),
            fmt_time(batch.cpu_median / 1000),
            "1.00",
        ]
    ]
    samples = [(q[k], qd[k], qdd[k]) for k in range(1000)]
    if have("pinocchio"):
        w, c = per_call(lambda *a: pinocchio.rnea(pm, data, *a), samples, 5)
        rows2.append(
            ["pinocchio rnea, loop", fmt_time(w), fmt_time(c), f"{w * 1000 / batch.median:.2f}"]
        )
    if have("roboticstoolbox"):
        tt = measure(lambda: robot.rne(q, qd, qdd), repeats=3)
        rows2.append(
            [
                "roboticstoolbox rne(Q, QD, QDD)",
                fmt_time(tt.median / 1000),
                fmt_time(tt.cpu_median / 1000),
                f"{tt.median / batch.median:.2f}",
            ]
        )
    w, c = per_call(lambda *a: rne_numpy(model, *a), samples[:200], 3)
    rows2.append(
        ["plain numpy rne, loop", fmt_time(w), fmt_time(c), f"{w * 1000 / batch.median:.2f}"]
    )
    print("\nPart 2 -- batched inverse dynamics, 1,000-sample quintic (per sample; target <= 1 µs)")
    print(table(["", "wall", "cpu", "ratio"], rows2))

    # part 3: forward-dynamics algorithm
    print()
    prm = K.unpack(P, 6)
    N3 = 10_000
    Q3 = rng.uniform(-np.pi, np.pi, (N3, 6))
    QD3 = rng.normal(0, 1.0, (N3, 6))
    T3 = rng.normal(0, 1.0, (N3, 6)) * 0.3 * model.tau_max
    O_chol, O_aba = np.empty((N3, 6)), np.empty((N3, 6))
    for mdl_name, mdl in (("ur5e", model), ("ur5e_motors", Arm.load("ur5e_motors").model)):
        pr = K.unpack(dyn.kernel_params(mdl).pack, 6)
        K._fd_loop(*pr, Q3, QD3, T3, G, O_chol)
        _aba_loop(*pr, Q3, QD3, T3, G, O_aba)
        rel = np.abs(O_aba - O_chol).max() / np.abs(O_chol).max()
        print(f"ABA candidate vs shipped Cholesky FD ({mdl_name}): max relative diff {rel:.1e}")
    tc = measure(lambda: K._fd_loop(*prm, Q3, QD3, T3, G, O_chol), repeats=9)
    ta = measure(lambda: _aba_loop(*prm, Q3, QD3, T3, G, O_aba), repeats=9)
    tr = measure(lambda: K._id_loop(*prm, Q3, QD3, T3, G, O_aba), repeats=9)
    print("\nPart 3 -- forward dynamics algorithm, one compiled loop over 10,000 states, per state")
    print(
        table(
            ["", "wall", "cpu", "ratio"],
            [
                [
                    "RNEA + CRBA + Cholesky (shipped)",
                    fmt_time(tc.median / N3),
                    fmt_time(tc.cpu_median / N3),
                    "1.00",
                ],
                [
                    "articulated-body algorithm",
                    fmt_time(ta.median / N3),
                    fmt_time(ta.cpu_median / N3),
                    f"{ta.median / tc.median:.2f}",
                ],
                [
                    "(RNEA alone, for scale)",
                    fmt_time(tr.median / N3),
                    fmt_time(tr.cpu_median / N3),
                    f"{tr.median / tc.median:.2f}",
                ],
            ],
        )
    )


if __name__ == "__main__":
    main()
