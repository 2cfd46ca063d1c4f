"""Numba kernels of the rigid-arm dynamics: one implementation of every formula.

Everything here works on plain float64 arrays so that a numba-compiled tick loop can call
the kernels directly; :mod:`cosim.robot.dynamics` re-exports the public ones and documents
the argument conventions. Nothing here validates beyond reporting non-finite numbers.

Recursive Newton–Euler, in link frames
-------------------------------------
Joint ``i`` (0-based) of the canonical chain of :mod:`cosim.robot.model` has the local
transform ``A_i = pre_i Rz(q_i + offset_i) post_i = [R_i, t_i]`` from link frame ``i-1``
to link frame ``i``. Its axis passes through the point ``s_i`` (translation of ``pre_i``,
parent axes, fixed in the parent); in link-``i`` axes the axis is ``u_i = R_postᵀ e_z`` and
the vector from the axis point to the link origin is ``r_i = R_postᵀ t_post`` (both
constant). With every vector of link ``i`` in its own axes, ``a_i`` the acceleration of
its origin and gravity entering as the base acceleration ``a_{-1} = −g``::

    a_P  = a_{i-1} + ω̇_{i-1} × s_i + ω_{i-1} × (ω_{i-1} × s_i)       (axis point, parent)
    ω_i  = R_iᵀ ω_{i-1} + u_i q̇_i
    ω̇_i  = R_iᵀ ω̇_{i-1} + u_i q̈_i + (R_iᵀ ω_{i-1}) × u_i q̇_i
    a_i  = R_iᵀ a_P + ω̇_i × r_i + ω_i × (ω_i × r_i)
    F_i  = m_i (a_i + ω̇_i × c_i + ω_i × (ω_i × c_i)),   N_i = I_i ω̇_i + ω_i × (I_i ω_i)
    f_i  = F_i + R_{i+1} f_{i+1}
    n_i  = N_i + c_i × F_i + R_{i+1} n_{i+1} + t_{i+1} × (R_{i+1} f_{i+1})  (about origin i)
    τ_i  = u_i · (n_i + r_i × f_i) + Ia_i q̈_i + b_i q̇_i + τc_i tanh(q̇_i / w_i)

(``c_i``, ``I_i``: COM and inertia about it in link axes), with ``Ia = N² Jm`` the
reflected rotor inertia (armature), ``b`` the viscous and ``τc`` the Coulomb coefficient,
``w`` the Coulomb velocity width.

World-frame quantities (mass matrix, Coriolis, energy)
----------------------------------------------------
``z[i]`` is the unit axis of joint ``i`` and ``p[i]`` its axis point, in base axes (z axis
and origin of ``T_link[i-1] @ pre_i``, fixed in bodies ``i-1`` and ``i``); ``c[i]`` the COM
of link ``i`` and ``Iw[i] = R I_i Rᵀ`` its inertia in base axes.

Composite-rigid-body mass matrix, in Plücker coordinates at the world origin: the motion
of joint ``i`` is ``S_i = (z_i, p_i × z_i)``; the composite of links ``i..n-1`` has mass
``m^c``, first moment ``h^c = Σ m_k c_k`` and rotational inertia about the origin
``Ī^c = Σ (Iw_k + m_k ([c_k]ₓᵀ[c_k]ₓ))``; its momentum under ``S_i`` is
``f = m^c v + ω × h^c``, ``n = Ī^c ω + h^c × v``, and ``M_ji = M_ij = z_j · n + (p_j × z_j) · f``
for ``j <= i``; the armature adds ``Ia_i`` to ``M_ii``.

Status codes returned by the kernels: 0 ok, 1 ``q`` not finite, 2 ``qd`` not finite,
3 ``qdd`` (or ``tau``) not finite (1, 2, 3: the first, second, third state argument),
4 the result is not finite (inputs too large), 5 the mass matrix is not positive
definite, 6 an argument has the wrong length.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray

from cosim.robot import _chain
from cosim.robot._linalg import cholesky_solve

# The chain primitives, compiled to inline into these kernels: numba passes every array
# argument of a call as about seven scalars, so a call of a 4-array helper in the joint loop
# costs more than its arithmetic (measured: 590 -> 260 ns for the six local transforms).
joint_local = njit(inline="always")(_chain.joint_local.py_func)
rigid_mul = njit(inline="always")(_chain.rigid_mul.py_func)

Array = NDArray[np.float64]

OK = 0
BAD_Q = 1
BAD_QD = 2
BAD_QDD = 3
BAD_RESULT = 4
NOT_PD = 5
BAD_SHAPE = 6

#: Number of float64 values per joint in a flat parameter pack (see :func:`unpack`).
PACK_WIDTH = 50


# --------------------------------------------------------------------------- helpers


# The scalar helpers are plain calls, not inline="always": LLVM inlines them anyway (same
# operations in the same order, so the same bits, and the same speed), while numba's own
# inlining deep-copies their IR into every call site (measured: forward dynamics compiled in
# 5.2 s instead of 7.8 s CPU without it).
@njit(cache=True)
def _cross(ax: float, ay: float, az: float, bx: float, by: float, bz: float):  # type: ignore[no-untyped-def]
    return ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx


@njit(cache=True, inline="always")
def _all_finite(x: Array) -> bool:
    for i in range(x.shape[0]):  # noqa: SIM110 (a generator is slower in numba)
        if not np.isfinite(x[i]):
            return False
    return True


@njit(cache=True)
def _friction(viscous: float, coulomb: float, cvel: float, qd: float) -> float:
    """Joint friction ``b q̇ + τc tanh(q̇ / w)``: viscous plus smooth (regularised) Coulomb."""
    if coulomb == 0.0:
        return viscous * qd
    return viscous * qd + coulomb * np.tanh(qd / cvel)


@njit(cache=True)
def unpack(P: Array, n: int):  # type: ignore[no-untyped-def]
    """Views ``(pre, post, offset, mass, com, inertia, armature, viscous, coulomb,
    coulomb_velocity)`` into a flat parameter pack of ``PACK_WIDTH * n`` values."""
    pre = P[0 : 16 * n].reshape((n, 4, 4))
    post = P[16 * n : 32 * n].reshape((n, 4, 4))
    offset = P[32 * n : 33 * n]
    mass = P[33 * n : 34 * n]
    com = P[34 * n : 37 * n].reshape((n, 3))
    inertia = P[37 * n : 46 * n].reshape((n, 3, 3))
    armature = P[46 * n : 47 * n]
    viscous = P[47 * n : 48 * n]
    coulomb = P[48 * n : 49 * n]
    cvel = P[49 * n : 50 * n]
    return pre, post, offset, mass, com, inertia, armature, viscous, coulomb, cvel


# ----------------------------------------------------------------------- kinematics


@njit(cache=True, inline="always")
def _local(pre: Array, post: Array, offset: Array, q: Array, A: Array) -> None:
    """Joint-local transforms ``A[i] = pre[i] @ Rz(q[i] + offset[i]) @ post[i]`` (n, 4, 4)."""
    for i in range(q.shape[0]):
        joint_local(pre[i], q[i] + offset[i], post[i], A[i])


@njit(cache=True, inline="always")
def _world(
    pre: Array,
    com: Array,
    inertia: Array,
    A: Array,
    T: Array,
    z: Array,
    p: Array,
    c: Array,
    Iw: Array,
) -> None:
    """From the local transforms ``A``: link frames ``T`` (n, 4, 4), world joint axes ``z``,
    axis points ``p``, COMs ``c`` (n, 3) and COM inertias in world axes ``Iw`` (n, 3, 3)."""
    n = A.shape[0]
    for i in range(n):
        if i == 0:
            for r in range(3):
                z[0, r] = pre[0, r, 2]
                p[0, r] = pre[0, r, 3]
                for s in range(4):
                    T[0, r, s] = A[0, r, s]
        else:
            Tp = T[i - 1]
            for r in range(3):
                z[i, r] = (
                    Tp[r, 0] * pre[i, 0, 2] + Tp[r, 1] * pre[i, 1, 2] + Tp[r, 2] * pre[i, 2, 2]
                )
                p[i, r] = (
                    Tp[r, 0] * pre[i, 0, 3]
                    + Tp[r, 1] * pre[i, 1, 3]
                    + Tp[r, 2] * pre[i, 2, 3]
                    + Tp[r, 3]
                )
            rigid_mul(Tp, A[i], T[i])
        Ti = T[i]
        for r in range(3):
            c[i, r] = Ti[r, 0] * com[i, 0] + Ti[r, 1] * com[i, 1] + Ti[r, 2] * com[i, 2] + Ti[r, 3]
        # Iw = R I Rᵀ, with B = R I first
        for r in range(3):
            b0 = (
                Ti[r, 0] * inertia[i, 0, 0]
                + Ti[r, 1] * inertia[i, 1, 0]
                + Ti[r, 2] * inertia[i, 2, 0]
            )
            b1 = (
                Ti[r, 0] * inertia[i, 0, 1]
                + Ti[r, 1] * inertia[i, 1, 1]
                + Ti[r, 2] * inertia[i, 2, 1]
            )
            b2 = (
                Ti[r, 0] * inertia[i, 0, 2]
                + Ti[r, 1] * inertia[i, 1, 2]
                + Ti[r, 2] * inertia[i, 2, 2]
            )
            for s in range(r, 3):
                v = b0 * Ti[s, 0] + b1 * Ti[s, 1] + b2 * Ti[s, 2]
                Iw[i, r, s] = v
                Iw[i, s, r] = v


# Not-inlined twins of the two kinematics passes, compiled once as calls, for every loop but
# inverse dynamics (the hottest): it keeps the cold-start compile time short, and one call
# per sample was measured to cost nothing visible (forward dynamics was even faster).
_local_call = njit(cache=True)(_local.py_func)
_world_call = njit(cache=True)(_world.py_func)


# -------------------------------------------------------------------------- RNEA core


@njit(cache=True)
def _rnea_core(
    pre: Array,
    post: Array,
    mass: Array,
    com: Array,
    inertia: Array,
    armature: Array,
    viscous: Array,
    coulomb: Array,
    cvel: Array,
    A: Array,
    qd: Array,
    qdd: Array,
    gravity: Array,
    F: Array,
    N: Array,
    out: Array,
) -> None:
    """RNEA in link frames on the local transforms ``A`` (formulas: module docstring).

    ``F``, ``N`` (n, 3) are scratch (force and moment at each link's COM, link axes).
    """
    n = qd.shape[0]
    # velocity, acceleration and origin acceleration of the parent, in the parent's axes
    wx = wy = wz = 0.0
    dwx = dwy = dwz = 0.0
    ax = -gravity[0]
    ay = -gravity[1]
    az = -gravity[2]
    for i in range(n):
        Ai = A[i]
        Pi = post[i]
        # a_P: acceleration of the joint-axis point s (fixed in the parent)
        sx = pre[i, 0, 3]
        sy = pre[i, 1, 3]
        sz = pre[i, 2, 3]
        if sx != 0.0 or sy != 0.0 or sz != 0.0:
            t0, t1, t2 = _cross(wx, wy, wz, sx, sy, sz)
            u0, u1, u2 = _cross(wx, wy, wz, t0, t1, t2)
            e0, e1, e2 = _cross(dwx, dwy, dwz, sx, sy, sz)
            ax += e0 + u0
            ay += e1 + u1
            az += e2 + u2
        # to the axes of link i: x_i = Rᵀ x
        rwx = Ai[0, 0] * wx + Ai[1, 0] * wy + Ai[2, 0] * wz
        rwy = Ai[0, 1] * wx + Ai[1, 1] * wy + Ai[2, 1] * wz
        rwz = Ai[0, 2] * wx + Ai[1, 2] * wy + Ai[2, 2] * wz
        rdx = Ai[0, 0] * dwx + Ai[1, 0] * dwy + Ai[2, 0] * dwz
        rdy = Ai[0, 1] * dwx + Ai[1, 1] * dwy + Ai[2, 1] * dwz
        rdz = Ai[0, 2] * dwx + Ai[1, 2] * dwy + Ai[2, 2] * dwz
        rax = Ai[0, 0] * ax + Ai[1, 0] * ay + Ai[2, 0] * az
        ray = Ai[0, 1] * ax + Ai[1, 1] * ay + Ai[2, 1] * az
        raz = Ai[0, 2] * ax + Ai[1, 2] * ay + Ai[2, 2] * az
        # joint axis u = R_postᵀ e_z and r = R_postᵀ t_post (axis point -> origin i)
        ux = Pi[2, 0]
        uy = Pi[2, 1]
        uz = Pi[2, 2]
        qdi = qd[i]
        qddi = qdd[i]
        k0, k1, k2 = _cross(rwx, rwy, rwz, ux, uy, uz)
        wx = rwx + ux * qdi
        wy = rwy + uy * qdi
        wz = rwz + uz * qdi
        dwx = rdx + ux * qddi + k0 * qdi
        dwy = rdy + uy * qddi + k1 * qdi
        dwz = rdz + uz * qddi + k2 * qdi
        rx = Pi[0, 0] * Pi[0, 3] + Pi[1, 0] * Pi[1, 3] + Pi[2, 0] * Pi[2, 3]
        ry = Pi[0, 1] * Pi[0, 3] + Pi[1, 1] * Pi[1, 3] + Pi[2, 1] * Pi[2, 3]
        rz = Pi[0, 2] * Pi[0, 3] + Pi[1, 2] * Pi[1, 3] + Pi[2, 2] * Pi[2, 3]
        t0, t1, t2 = _cross(wx, wy, wz, rx, ry, rz)
        u0, u1, u2 = _cross(wx, wy, wz, t0, t1, t2)
        e0, e1, e2 = _cross(dwx, dwy, dwz, rx, ry, rz)
        ax = rax + e0 + u0
        ay = ray + e1 + u1
        az = raz + e2 + u2
        # COM acceleration and the Newton-Euler force and moment
        cx = com[i, 0]
        cy = com[i, 1]
        cz = com[i, 2]
        t0, t1, t2 = _cross(wx, wy, wz, cx, cy, cz)
        u0, u1, u2 = _cross(wx, wy, wz, t0, t1, t2)
        e0, e1, e2 = _cross(dwx, dwy, dwz, cx, cy, cz)
        m = mass[i]
        F[i, 0] = m * (ax + e0 + u0)
        F[i, 1] = m * (ay + e1 + u1)
        F[i, 2] = m * (az + e2 + u2)
        Ji = inertia[i]
        l0 = Ji[0, 0] * wx + Ji[0, 1] * wy + Ji[0, 2] * wz
        l1 = Ji[1, 0] * wx + Ji[1, 1] * wy + Ji[1, 2] * wz
        l2 = Ji[2, 0] * wx + Ji[2, 1] * wy + Ji[2, 2] * wz
        g0, g1, g2 = _cross(wx, wy, wz, l0, l1, l2)
        N[i, 0] = Ji[0, 0] * dwx + Ji[0, 1] * dwy + Ji[0, 2] * dwz + g0
        N[i, 1] = Ji[1, 0] * dwx + Ji[1, 1] * dwy + Ji[1, 2] * dwz + g1
        N[i, 2] = Ji[2, 0] * dwx + Ji[2, 1] * dwy + Ji[2, 2] * dwz + g2
    # backward: f, n = force and moment (about the origin) that link i+1 needs, its axes
    fx = fy = fz = 0.0
    nx = ny = nz = 0.0
    for i in range(n - 1, -1, -1):
        if i < n - 1:
            Ac = A[i + 1]
            gx = Ac[0, 0] * fx + Ac[0, 1] * fy + Ac[0, 2] * fz
            gy = Ac[1, 0] * fx + Ac[1, 1] * fy + Ac[1, 2] * fz
            gz = Ac[2, 0] * fx + Ac[2, 1] * fy + Ac[2, 2] * fz
            hx = Ac[0, 0] * nx + Ac[0, 1] * ny + Ac[0, 2] * nz
            hy = Ac[1, 0] * nx + Ac[1, 1] * ny + Ac[1, 2] * nz
            hz = Ac[2, 0] * nx + Ac[2, 1] * ny + Ac[2, 2] * nz
            t0, t1, t2 = _cross(Ac[0, 3], Ac[1, 3], Ac[2, 3], gx, gy, gz)
            fx = gx
            fy = gy
            fz = gz
            nx = hx + t0
            ny = hy + t1
            nz = hz + t2
        t0, t1, t2 = _cross(com[i, 0], com[i, 1], com[i, 2], F[i, 0], F[i, 1], F[i, 2])
        nx += N[i, 0] + t0
        ny += N[i, 1] + t1
        nz += N[i, 2] + t2
        fx += F[i, 0]
        fy += F[i, 1]
        fz += F[i, 2]
        # torque about the joint axis: u · (n + r × f)
        Pi = post[i]
        ux = Pi[2, 0]
        uy = Pi[2, 1]
        uz = Pi[2, 2]
        rx = Pi[0, 0] * Pi[0, 3] + Pi[1, 0] * Pi[1, 3] + Pi[2, 0] * Pi[2, 3]
        ry = Pi[0, 1] * Pi[0, 3] + Pi[1, 1] * Pi[1, 3] + Pi[2, 1] * Pi[2, 3]
        rz = Pi[0, 2] * Pi[0, 3] + Pi[1, 2] * Pi[1, 3] + Pi[2, 2] * Pi[2, 3]
        t0, t1, t2 = _cross(rx, ry, rz, fx, fy, fz)
        tau = ux * (nx + t0) + uy * (ny + t1) + uz * (nz + t2)
        out[i] = tau + armature[i] * qdd[i] + _friction(viscous[i], coulomb[i], cvel[i], qd[i])


@njit(cache=True)
def _crba_core(mass: Array, armature: Array, z: Array, p: Array, c: Array, Iw: Array,
               M: Array) -> None:  # fmt: skip
    """Composite-rigid-body mass matrix on precomputed kinematics (module docstring)."""
    n = mass.shape[0]
    mc = 0.0
    hx = hy = hz = 0.0
    I00 = I01 = I02 = I11 = I12 = I22 = 0.0
    for i in range(n - 1, -1, -1):
        m = mass[i]
        cx = c[i, 0]
        cy = c[i, 1]
        cz = c[i, 2]
        mc += m
        hx += m * cx
        hy += m * cy
        hz += m * cz
        cc = cx * cx + cy * cy + cz * cz
        I00 += Iw[i, 0, 0] + m * (cc - cx * cx)
        I11 += Iw[i, 1, 1] + m * (cc - cy * cy)
        I22 += Iw[i, 2, 2] + m * (cc - cz * cz)
        I01 += Iw[i, 0, 1] - m * cx * cy
        I02 += Iw[i, 0, 2] - m * cx * cz
        I12 += Iw[i, 1, 2] - m * cy * cz
        # momentum of the composite under a unit rate of joint i
        wx = z[i, 0]
        wy = z[i, 1]
        wz = z[i, 2]
        vx, vy, vz = _cross(p[i, 0], p[i, 1], p[i, 2], wx, wy, wz)
        t0, t1, t2 = _cross(wx, wy, wz, hx, hy, hz)
        fx = mc * vx + t0
        fy = mc * vy + t1
        fz = mc * vz + t2
        t0, t1, t2 = _cross(hx, hy, hz, vx, vy, vz)
        nx = I00 * wx + I01 * wy + I02 * wz + t0
        ny = I01 * wx + I11 * wy + I12 * wz + t1
        nz = I02 * wx + I12 * wy + I22 * wz + t2
        for j in range(i + 1):
            sx, sy, sz = _cross(p[j, 0], p[j, 1], p[j, 2], z[j, 0], z[j, 1], z[j, 2])
            v = z[j, 0] * nx + z[j, 1] * ny + z[j, 2] * nz + sx * fx + sy * fy + sz * fz
            M[i, j] = v
            M[j, i] = v
        M[i, i] += armature[i]


# ----------------------------------------------------------------- velocity products


@njit(cache=True)
def _coriolis_core(mass: Array, z: Array, p: Array, c: Array, Iw: Array, qd: Array,
                   out: Array) -> None:  # fmt: skip
    """Christoffel Coriolis matrix on world kinematics (formula: :func:`coriolis_kernel`)."""
    n = qd.shape[0]
    w = np.empty((n, 3))  # ω_i
    vp = np.empty((n, 3))  # velocity of p_i
    vc = np.empty((n, 3))  # velocity of c_i
    zd = np.empty((n, 3))  # ż_i
    wx = wy = wz = 0.0
    vx = vy = vz = 0.0
    for i in range(n):
        if i > 0:
            t0, t1, t2 = _cross(wx, wy, wz, p[i, 0] - p[i - 1, 0], p[i, 1] - p[i - 1, 1],
                                p[i, 2] - p[i - 1, 2])  # fmt: skip
            vx += t0
            vy += t1
            vz += t2
        vp[i, 0] = vx
        vp[i, 1] = vy
        vp[i, 2] = vz
        wx += z[i, 0] * qd[i]
        wy += z[i, 1] * qd[i]
        wz += z[i, 2] * qd[i]
        w[i, 0] = wx
        w[i, 1] = wy
        w[i, 2] = wz
        a0, a1, a2 = _cross(wx, wy, wz, z[i, 0], z[i, 1], z[i, 2])
        zd[i, 0] = a0
        zd[i, 1] = a1
        zd[i, 2] = a2
        t0, t1, t2 = _cross(wx, wy, wz, c[i, 0] - p[i, 0], c[i, 1] - p[i, 1], c[i, 2] - p[i, 2])
        vc[i, 0] = vx + t0
        vc[i, 1] = vy + t1
        vc[i, 2] = vz + t2
    for a in range(n):
        for b in range(n):
            out[a, b] = 0.0
    Jv = np.empty((n, 3))
    Jvd = np.empty((n, 3))
    for i in range(n):
        m = mass[i]
        Ji = Iw[i]
        wi0 = w[i, 0]
        wi1 = w[i, 1]
        wi2 = w[i, 2]
        L0 = Ji[0, 0] * wi0 + Ji[0, 1] * wi1 + Ji[0, 2] * wi2
        L1 = Ji[1, 0] * wi0 + Ji[1, 1] * wi1 + Ji[1, 2] * wi2
        L2 = Ji[2, 0] * wi0 + Ji[2, 1] * wi1 + Ji[2, 2] * wi2
        for k in range(i + 1):
            rx = c[i, 0] - p[k, 0]
            ry = c[i, 1] - p[k, 1]
            rz = c[i, 2] - p[k, 2]
            j0, j1, j2 = _cross(z[k, 0], z[k, 1], z[k, 2], rx, ry, rz)
            Jv[k, 0] = j0
            Jv[k, 1] = j1
            Jv[k, 2] = j2
            e0, e1, e2 = _cross(zd[k, 0], zd[k, 1], zd[k, 2], rx, ry, rz)
            f0, f1, f2 = _cross(z[k, 0], z[k, 1], z[k, 2], vc[i, 0] - vp[k, 0],
                                vc[i, 1] - vp[k, 1], vc[i, 2] - vp[k, 2])  # fmt: skip
            Jvd[k, 0] = e0 + f0
            Jvd[k, 1] = e1 + f1
            Jvd[k, 2] = e2 + f2
        for k in range(i + 1):
            # column k of  Iw J̇_ω + B(ω_i) J_ω,  B(ω) = ½ ([ω]ₓ Iw − Iw [ω]ₓ − [Iw ω]ₓ)
            l0 = Ji[0, 0] * z[k, 0] + Ji[0, 1] * z[k, 1] + Ji[0, 2] * z[k, 2]
            l1 = Ji[1, 0] * z[k, 0] + Ji[1, 1] * z[k, 1] + Ji[1, 2] * z[k, 2]
            l2 = Ji[2, 0] * z[k, 0] + Ji[2, 1] * z[k, 1] + Ji[2, 2] * z[k, 2]
            g0, g1, g2 = _cross(wi0, wi1, wi2, l0, l1, l2)
            e0, e1, e2 = _cross(wi0, wi1, wi2, z[k, 0], z[k, 1], z[k, 2])
            o0, o1, o2 = _cross(L0, L1, L2, z[k, 0], z[k, 1], z[k, 2])
            g0 = 0.5 * (g0 - Ji[0, 0] * e0 - Ji[0, 1] * e1 - Ji[0, 2] * e2 - o0)
            g1 = 0.5 * (g1 - Ji[1, 0] * e0 - Ji[1, 1] * e1 - Ji[1, 2] * e2 - o1)
            g2 = 0.5 * (g2 - Ji[2, 0] * e0 - Ji[2, 1] * e1 - Ji[2, 2] * e2 - o2)
            h0 = Ji[0, 0] * zd[k, 0] + Ji[0, 1] * zd[k, 1] + Ji[0, 2] * zd[k, 2] + g0
            h1 = Ji[1, 0] * zd[k, 0] + Ji[1, 1] * zd[k, 1] + Ji[1, 2] * zd[k, 2] + g1
            h2 = Ji[2, 0] * zd[k, 0] + Ji[2, 1] * zd[k, 1] + Ji[2, 2] * zd[k, 2] + g2
            for j in range(i + 1):
                out[j, k] += (
                    m * (Jv[j, 0] * Jvd[k, 0] + Jv[j, 1] * Jvd[k, 1] + Jv[j, 2] * Jvd[k, 2])
                    + z[j, 0] * h0
                    + z[j, 1] * h1
                    + z[j, 2] * h2
                )


@njit(cache=True)
def _energy_core(mass: Array, armature: Array, z: Array, p: Array, c: Array, Iw: Array,
                 qd: Array, gravity: Array, out: Array) -> None:  # fmt: skip
    """Kinetic and potential energy on world kinematics (formula: :func:`energy_kernel`)."""
    n = qd.shape[0]
    wx = wy = wz = 0.0
    vx = vy = vz = 0.0
    kin = 0.0
    pot = 0.0
    for i in range(n):
        if i > 0:
            t0, t1, t2 = _cross(wx, wy, wz, p[i, 0] - p[i - 1, 0], p[i, 1] - p[i - 1, 1],
                                p[i, 2] - p[i - 1, 2])  # fmt: skip
            vx += t0
            vy += t1
            vz += t2
        wx += z[i, 0] * qd[i]
        wy += z[i, 1] * qd[i]
        wz += z[i, 2] * qd[i]
        t0, t1, t2 = _cross(wx, wy, wz, c[i, 0] - p[i, 0], c[i, 1] - p[i, 1], c[i, 2] - p[i, 2])
        ux = vx + t0
        uy = vy + t1
        uz = vz + t2
        Ji = Iw[i]
        l0 = Ji[0, 0] * wx + Ji[0, 1] * wy + Ji[0, 2] * wz
        l1 = Ji[1, 0] * wx + Ji[1, 1] * wy + Ji[1, 2] * wz
        l2 = Ji[2, 0] * wx + Ji[2, 1] * wy + Ji[2, 2] * wz
        kin += mass[i] * (ux * ux + uy * uy + uz * uz) + wx * l0 + wy * l1 + wz * l2
        kin += armature[i] * qd[i] * qd[i]
        pot -= mass[i] * (gravity[0] * c[i, 0] + gravity[1] * c[i, 1] + gravity[2] * c[i, 2])
    out[0] = 0.5 * kin
    out[1] = pot


# ------------------------------------------------------------------- sample loops
# Every formula is compiled exactly once, inside one loop over samples whose arguments
# are C-contiguous float64 arrays; the single-call kernels, the batches and the public
# plain-array kernels all reach it through these loops. The building blocks above are
# inlined into the loops (no per-joint call overhead) and the loops are not inlined into
# their callers (each is compiled once, which keeps the cold-start compile time short).
# The four cores (_rnea_core, _crba_core, _coriolis_core, _energy_core) are plain calls,
# compiled once and shared by every loop and the arm block's kernels: numba's
# inline="always" re-typed a copy of them in each (cold, _fd_loop compiled in 5.4 s
# instead of 1.7 s, test_dynamics' kernels in 31 s instead of 22 s), for ~0.1 us a call
# (benchmarks/dynamics.py: forward dynamics 1.41 against 1.29 us, batched inverse dynamics
# 0.78 against 0.69 us a sample; arm_quintic's tick 12.4 against 12.3 us).
#
# Scratch: a few stacked allocations per loop call, indexed on their first axis (integer
# indexing is free; reshaped views of one flat buffer cost ~25 ns each).


@njit(cache=True, inline="always")
def _world_ws(n: int):  # type: ignore[no-untyped-def]
    """Scratch for the world-frame loops: A, T (n, 4, 4); z, p, c (n, 3); Iw (n, 3, 3).
    Stacked allocations indexed on their first axis (reshaping views costs more)."""
    AT = np.empty((2, n, 4, 4))
    V = np.empty((3, n, 3))
    return AT[0], AT[1], V[0], V[1], V[2], np.empty((n, 3, 3))


@njit(cache=True, inline="always")
def _check_rows(Q: Array, QD: Array, QDD: Array, k: int) -> int:
    if not _all_finite(Q[k]):
        return BAD_Q
    if not _all_finite(QD[k]):
        return BAD_QD
    if not _all_finite(QDD[k]):
        return BAD_QDD
    return OK


@njit(cache=True)
def _id_loop(pre: Array, post: Array, offset: Array, mass: Array, com: Array, inertia: Array,
             armature: Array, viscous: Array, coulomb: Array, cvel: Array, Q: Array, QD: Array,
             QDD: Array, gravity: Array, OUT: Array):  # type: ignore[no-untyped-def]  # fmt: skip
    """RNEA on every row of ``Q, QD, QDD`` (B, n) into ``OUT``; ``(status, first bad row)``."""
    B, n = Q.shape
    A = np.empty((n, 4, 4))
    FN = np.empty((2, n, 3))
    F = FN[0]
    N = FN[1]
    for k in range(B):
        st = _check_rows(Q, QD, QDD, k)
        if st != OK:
            return st, k
        _local(pre, post, offset, Q[k], A)
        _rnea_core(pre, post, mass, com, inertia, armature, viscous, coulomb, cvel, A, QD[k],
                   QDD[k], gravity, F, N, OUT[k])  # fmt: skip
        if not _all_finite(OUT[k]):
            return BAD_RESULT, k
    return OK, -1


@njit(cache=True)
def _mm_loop(pre: Array, post: Array, offset: Array, mass: Array, com: Array, inertia: Array,
             armature: Array, Q: Array, OUT: Array):  # type: ignore[no-untyped-def]  # fmt: skip
    """CRBA on every row of ``Q`` (B, n) into ``OUT`` (B, n, n)."""
    B, n = Q.shape
    A, T, z, p, c, Iw = _world_ws(n)
    for k in range(B):
        if not _all_finite(Q[k]):
            return BAD_Q, k
        _local_call(pre, post, offset, Q[k], A)
        _world_call(pre, com, inertia, A, T, z, p, c, Iw)
        _crba_core(mass, armature, z, p, c, Iw, OUT[k])
    return OK, -1


@njit(cache=True)
def _fd_loop(pre: Array, post: Array, offset: Array, mass: Array, com: Array, inertia: Array,
             armature: Array, viscous: Array, coulomb: Array, cvel: Array, Q: Array, QD: Array,
             TAU: Array, gravity: Array, OUT: Array):  # type: ignore[no-untyped-def]  # fmt: skip
    """``q̈ = M⁻¹ (τ − h)`` on every row: one RNEA pass at q̈ = 0 for ``h``, CRBA on the
    same local transforms, Cholesky."""
    B, n = Q.shape
    A, T, z, p, c, Iw = _world_ws(n)
    FN = np.empty((2, n, 3))
    F = FN[0]
    N = FN[1]
    M = np.empty((n, n))
    rhs = np.empty(n)
    for k in range(B):
        st = _check_rows(Q, QD, TAU, k)
        if st != OK:
            return st, k
        out = OUT[k]
        _local_call(pre, post, offset, Q[k], A)
        _world_call(pre, com, inertia, A, T, z, p, c, Iw)
        for i in range(n):
            out[i] = 0.0
        _rnea_core(pre, post, mass, com, inertia, armature, viscous, coulomb, cvel, A, QD[k],
                   out, gravity, F, N, rhs)  # fmt: skip
        for i in range(n):
            rhs[i] = TAU[k, i] - rhs[i]
        _crba_core(mass, armature, z, p, c, Iw, M)
        if not cholesky_solve(M, rhs, out):
            return NOT_PD, k
        if not _all_finite(out):
            return BAD_RESULT, k
    return OK, -1


@njit(cache=True)
def _cor_loop(pre: Array, post: Array, offset: Array, mass: Array, com: Array, inertia: Array,
              Q: Array, QD: Array, OUT: Array):  # type: ignore[no-untyped-def]  # fmt: skip
    B, n = Q.shape
    A, T, z, p, c, Iw = _world_ws(n)
    for k in range(B):
        if not _all_finite(Q[k]):
            return BAD_Q, k
        if not _all_finite(QD[k]):
            return BAD_QD, k
        _local_call(pre, post, offset, Q[k], A)
        _world_call(pre, com, inertia, A, T, z, p, c, Iw)
        _coriolis_core(mass, z, p, c, Iw, QD[k], OUT[k])
        for a in range(n):
            if not _all_finite(OUT[k, a]):
                return BAD_RESULT, k
    return OK, -1


@njit(cache=True)
def _en_loop(pre: Array, post: Array, offset: Array, mass: Array, com: Array, inertia: Array,
             armature: Array, Q: Array, QD: Array, gravity: Array, OUT: Array):  # type: ignore[no-untyped-def]  # fmt: skip
    B, n = Q.shape
    A, T, z, p, c, Iw = _world_ws(n)
    for k in range(B):
        if not _all_finite(Q[k]):
            return BAD_Q, k
        if not _all_finite(QD[k]):
            return BAD_QD, k
        _local_call(pre, post, offset, Q[k], A)
        _world_call(pre, com, inertia, A, T, z, p, c, Iw)
        _energy_core(mass, armature, z, p, c, Iw, QD[k], gravity, OUT[k])
        if not _all_finite(OUT[k]):
            return BAD_RESULT, k
    return OK, -1


# ------------------------------------------------------------ public single kernels
# Thin: copy the arguments into C-contiguous scratch (checking they are finite on the way
# in the loop), run the loop on one row, copy the answer out. Inlined into numba callers.


@njit(cache=True, inline="always")
def _one(x: Array, y: Array, z_: Array, n: int) -> Array:
    """``(4, 1, n)`` scratch: rows 0-2 the three arguments (C-contiguous copies), row 3
    for the answer."""
    X = np.empty((4, 1, n))
    for i in range(n):
        X[0, 0, i] = x[i]
        X[1, 0, i] = y[i]
        X[2, 0, i] = z_[i]
    return X


@njit(cache=True, inline="always")
def _vec3(g: Array) -> Array:
    G = np.empty(3)
    G[0] = g[0]
    G[1] = g[1]
    G[2] = g[2]
    return G


@njit(cache=True, inline="always")
def rnea_kernel(
    pre: Array,
    post: Array,
    offset: Array,
    mass: Array,
    com: Array,
    inertia: Array,
    armature: Array,
    viscous: Array,
    coulomb: Array,
    coulomb_velocity: Array,
    q: Array,
    qd: Array,
    qdd: Array,
    gravity: Array,
    out: Array,
) -> int:
    """Inverse dynamics ``out = M(q) q̈ + C(q, q̇) q̇ + g(q) + τ_f(q̇)``; returns a status."""
    n = q.shape[0]
    X = _one(q, qd, qdd, n)
    Y = X[3]
    st, _k = _id_loop(pre, post, offset, mass, com, inertia, armature, viscous, coulomb,
                      coulomb_velocity, X[0], X[1], X[2], _vec3(gravity), Y)  # fmt: skip
    for i in range(n):
        out[i] = X[3, 0, i]
    return st


@njit(cache=True, inline="always")
def mass_matrix_kernel(
    pre: Array,
    post: Array,
    offset: Array,
    mass: Array,
    com: Array,
    inertia: Array,
    armature: Array,
    q: Array,
    out: Array,
) -> int:
    """Joint-space mass matrix ``out = M(q)`` (n, n), armature on the diagonal; status."""
    n = q.shape[0]
    X = np.empty((1, n))
    for i in range(n):
        X[0, i] = q[i]
    Y = np.empty((1, n, n))
    st, _k = _mm_loop(pre, post, offset, mass, com, inertia, armature, X, Y)
    for i in range(n):
        for j in range(n):
            out[i, j] = Y[0, i, j]
    return st


@njit(cache=True, inline="always")
def forward_dynamics_kernel(
    pre: Array,
    post: Array,
    offset: Array,
    mass: Array,
    com: Array,
    inertia: Array,
    armature: Array,
    viscous: Array,
    coulomb: Array,
    coulomb_velocity: Array,
    q: Array,
    qd: Array,
    tau: Array,
    gravity: Array,
    out: Array,
) -> int:
    """Forward dynamics ``out = q̈ = M⁻¹ (τ − C q̇ − g − τ_f)`` by Cholesky; returns a status."""
    n = q.shape[0]
    X = _one(q, qd, tau, n)
    Y = X[3]
    st, _k = _fd_loop(pre, post, offset, mass, com, inertia, armature, viscous, coulomb,
                      coulomb_velocity, X[0], X[1], X[2], _vec3(gravity), Y)  # fmt: skip
    for i in range(n):
        out[i] = X[3, 0, i]
    return st


@njit(cache=True, inline="always")
def rk4_step_kernel(
    pre: Array,
    post: Array,
    offset: Array,
    mass: Array,
    com: Array,
    inertia: Array,
    armature: Array,
    viscous: Array,
    coulomb: Array,
    coulomb_velocity: Array,
    q: Array,
    qd: Array,
    tau: Array,
    gravity: Array,
    dt: float,
    q_out: Array,
    qd_out: Array,
) -> int:
    """One classical RK4 step of ``q̈ = FD(q, q̇, τ)`` over ``dt`` with ``τ`` held; status.

    ``q_out``/``qd_out`` may alias ``q``/``qd`` (the stages are kept in scratch arrays).
    """
    n = q.shape[0]
    S = _one(q, qd, tau, n)  # stage state (q, qd) and the held torque
    K = np.empty((4, 1, n))  # qdd at the four stages
    V = np.empty((4, n))  # qd at the four stages
    G = _vec3(gravity)
    for s in range(4):
        if s > 0:
            h = 0.5 * dt if s < 3 else dt
            for i in range(n):
                S[0, 0, i] = q[i] + h * V[s - 1, i]
                S[1, 0, i] = qd[i] + h * K[s - 1, 0, i]
        for i in range(n):
            V[s, i] = S[1, 0, i]
        st, _k = _fd_loop(pre, post, offset, mass, com, inertia, armature, viscous, coulomb,
                          coulomb_velocity, S[0], S[1], S[2], G, K[s])  # fmt: skip
        if st != OK:
            return st
    w = dt / 6.0
    for i in range(n):
        qn = q[i] + w * (V[0, i] + 2.0 * V[1, i] + 2.0 * V[2, i] + V[3, i])
        vn = qd[i] + w * (K[0, 0, i] + 2.0 * K[1, 0, i] + 2.0 * K[2, 0, i] + K[3, 0, i])
        q_out[i] = qn
        qd_out[i] = vn
    return OK


@njit(cache=True, inline="always")
def coriolis_kernel(
    pre: Array,
    post: Array,
    offset: Array,
    mass: Array,
    com: Array,
    inertia: Array,
    q: Array,
    qd: Array,
    out: Array,
) -> int:
    """Coriolis/centrifugal matrix ``out = C(q, q̇)`` (n, n) with ``Ṁ − 2C`` skew; status.

    ``C`` is the Christoffel-symbol matrix ``C_ij = Σ_k Γ_ijk q̇_k``,
    ``Γ_ijk = ½ (∂M_ij/∂q_k + ∂M_ik/∂q_j − ∂M_jk/∂q_i)`` (the one that is linear in q̇
    with ``C(q, u) v = C(q, v) u``; pinocchio's ``computeCoriolisMatrix`` gives the same),
    computed without derivatives of ``M`` from the link Jacobians::

        C = Σ_i  m_i J_{v,i}ᵀ J̇_{v,i} + J_{ω,i}ᵀ (Iw_i J̇_{ω,i} + B(ω_i) J_{ω,i})
        B(ω) = ½ ([ω]ₓ Iw − Iw [ω]ₓ − [Iw ω]ₓ)

    with the COM Jacobian columns ``J_{v,i}[:, k] = z_k × (c_i − p_k)``, ``J_{ω,i}[:, k] = z_k``
    (k <= i), ``ż_k = ω_k × z_k`` and ``J̇_{v,i}[:, k] = ż_k × (c_i − p_k) + z_k × (v_{c_i} −
    v_{p_k})``. Then ``C q̇`` is the velocity-product torque of RNEA (``B(ω) ω = ω × Iw ω``)
    and ``Ṁ − 2C = Σ m (J̇ᵥᵀJᵥ − JᵥᵀJ̇ᵥ) + (J̇_ωᵀ Iw J_ω − J_ωᵀ Iw J̇_ω) + J_ωᵀ [Iw ω]ₓ J_ω``
    is skew-symmetric term by term.
    """
    n = q.shape[0]
    X = _one(q, qd, qd, n)
    Y = np.empty((1, n, n))
    st, _k = _cor_loop(pre, post, offset, mass, com, inertia, X[0], X[1], Y)
    for i in range(n):
        for j in range(n):
            out[i, j] = Y[0, i, j]
    return st


@njit(cache=True, inline="always")
def energy_kernel(
    pre: Array,
    post: Array,
    offset: Array,
    mass: Array,
    com: Array,
    inertia: Array,
    armature: Array,
    q: Array,
    qd: Array,
    gravity: Array,
    out: Array,
) -> int:
    """``out[0]`` kinetic, ``out[1]`` potential energy [J]; returns a status.

    ``T = ½ Σ_i (m_i |v_{c_i}|² + ω_iᵀ Iw_i ω_i) + ½ Σ_i Ia_i q̇_i²`` from the link
    velocities (not from ``M``), and ``V = −Σ_i m_i gᵀ c_i`` (zero at the base origin).
    """
    n = q.shape[0]
    X = _one(q, qd, qd, n)
    Y = np.empty((1, 2))
    st, _k = _en_loop(pre, post, offset, mass, com, inertia, armature, X[0], X[1],
                      _vec3(gravity), Y)  # fmt: skip
    out[0] = Y[0, 0]
    out[1] = Y[0, 1]
    return st


# ------------------------------------------------- packed and batched entry points
# The Python layer passes the model as one flat pack: numba unboxes every array argument
# at a cost of ~0.1 µs, so ten parameter arrays would cost more than the arithmetic.
# ``prm = unpack(P, n)`` is (pre, post, offset, mass, com, inertia, armature, viscous,
# coulomb, coulomb_velocity). Batch arguments are C-contiguous (the Python layer makes
# them so).


@njit(cache=True)
def rnea_packed(P: Array, q: Array, qd: Array, qdd: Array, gravity: Array, out: Array) -> int:
    n = P.shape[0] // PACK_WIDTH
    if q.shape[0] != n or qd.shape[0] != n or qdd.shape[0] != n or out.shape[0] != n:
        return BAD_SHAPE
    pre, post, off, mass, com, inertia, arm, vis, cou, cv = unpack(P, n)
    return rnea_kernel(pre, post, off, mass, com, inertia, arm, vis, cou, cv, q, qd, qdd,
                       gravity, out)  # fmt: skip


@njit(cache=True)
def rnea_batch(P: Array, Q: Array, QD: Array, QDD: Array, gravity: Array, OUT: Array):  # type: ignore[no-untyped-def]
    """Rows of ``Q, QD, QDD`` (B, n) -> ``OUT`` (B, n); returns ``(status, first bad row)``."""
    pre, post, off, mass, com, inertia, arm, vis, cou, cv = unpack(P, Q.shape[1])
    return _id_loop(pre, post, off, mass, com, inertia, arm, vis, cou, cv, Q, QD, QDD,
                    gravity, OUT)  # fmt: skip


@njit(cache=True)
def mass_matrix_packed(P: Array, q: Array, out: Array) -> int:
    n = P.shape[0] // PACK_WIDTH
    if q.shape[0] != n or out.shape[0] != n or out.shape[1] != n:
        return BAD_SHAPE
    pre, post, off, mass, com, inertia, arm, vis, cou, cv = unpack(P, n)  # noqa: RUF059
    return mass_matrix_kernel(pre, post, off, mass, com, inertia, arm, q, out)


@njit(cache=True)
def mass_matrix_batch(P: Array, Q: Array, OUT: Array):  # type: ignore[no-untyped-def]
    pre, post, off, mass, com, inertia, arm, vis, cou, cv = unpack(P, Q.shape[1])  # noqa: RUF059
    return _mm_loop(pre, post, off, mass, com, inertia, arm, Q, OUT)


@njit(cache=True)
def forward_dynamics_packed(P: Array, q: Array, qd: Array, tau: Array, gravity: Array,
                            out: Array) -> int:  # fmt: skip
    n = P.shape[0] // PACK_WIDTH
    if q.shape[0] != n or qd.shape[0] != n or tau.shape[0] != n or out.shape[0] != n:
        return BAD_SHAPE
    pre, post, off, mass, com, inertia, arm, vis, cou, cv = unpack(P, n)
    return forward_dynamics_kernel(pre, post, off, mass, com, inertia, arm, vis, cou, cv, q,
                                   qd, tau, gravity, out)  # fmt: skip


@njit(cache=True)
def forward_dynamics_batch(P: Array, Q: Array, QD: Array, TAU: Array, gravity: Array,
                           OUT: Array):  # type: ignore[no-untyped-def]  # fmt: skip
    pre, post, off, mass, com, inertia, arm, vis, cou, cv = unpack(P, Q.shape[1])
    return _fd_loop(pre, post, off, mass, com, inertia, arm, vis, cou, cv, Q, QD, TAU,
                    gravity, OUT)  # fmt: skip


@njit(cache=True)
def coriolis_batch(P: Array, Q: Array, QD: Array, OUT: Array):  # type: ignore[no-untyped-def]
    pre, post, off, mass, com, inertia, arm, vis, cou, cv = unpack(P, Q.shape[1])  # noqa: RUF059
    return _cor_loop(pre, post, off, mass, com, inertia, Q, QD, OUT)


@njit(cache=True)
def energy_batch(P: Array, Q: Array, QD: Array, gravity: Array, OUT: Array):  # type: ignore[no-untyped-def]
    pre, post, off, mass, com, inertia, arm, vis, cou, cv = unpack(P, Q.shape[1])  # noqa: RUF059
    return _en_loop(pre, post, off, mass, com, inertia, arm, Q, QD, gravity, OUT)


@njit(cache=True)
def friction_batch(P: Array, QD: Array, OUT: Array):  # type: ignore[no-untyped-def]
    B, n = QD.shape
    prm = unpack(P, n)
    vis = prm[7]
    cou = prm[8]
    cv = prm[9]
    for k in range(B):
        if not _all_finite(QD[k]):
            return BAD_Q, k  # the first (only) state argument
        for i in range(n):
            OUT[k, i] = _friction(vis[i], cou[i], cv[i], QD[k, i])
    return OK, -1


@njit(cache=True)
def rk4_run(P: Array, q0: Array, qd0: Array, tau: Array, gravity: Array, dt: float,
            steps: int, Q: Array, QD: Array):  # type: ignore[no-untyped-def]  # fmt: skip
    """``steps`` RK4 steps from ``(q0, qd0)`` with ``τ`` held; ``Q, QD`` (steps + 1, n)
    receive the states. Returns ``(status, failing step)``."""
    n = q0.shape[0]
    pre, post, off, mass, com, inertia, arm, vis, cou, cv = unpack(P, n)
    for i in range(n):
        Q[0, i] = q0[i]
        QD[0, i] = qd0[i]
    for k in range(steps):
        st = rk4_step_kernel(pre, post, off, mass, com, inertia, arm, vis, cou, cv, Q[k], QD[k],
                             tau, gravity, dt, Q[k + 1], QD[k + 1])  # fmt: skip
        if st != OK:
            return st, k
    return OK, -1
