/* arm: the rigid arm of cosim's ArmDynamics block as an FMU (cosim fmu export).
 *
 * The numbers of one arm come from arm_params.h, written by cosim.fmu.export from the
 * block's parameters and its arm file: the canonical chain (joint_pre, joint_post,
 * theta_offset: standard or modified D-H alike), the link masses, COMs and inertias, the
 * payload, the reflected rotor inertia N^2 Jm and the joint friction. This file is the
 * same for every arm: the equations of cosim.robot (cosim/robot/_dyn_kernels.py), written
 * out in the same order of operations, so that it computes what the numba kernels do.
 *
 *     M(q) qdd + C(q, qd) qd + g(q) + tau_f(qd) = tau
 *     tau_f = b qd + tau_c tanh(qd / w)            (0 without motors)
 *     qdd   = M^-1 (tau - h),  h = RNEA(q, qd, qdd = 0),  M = CRBA(q) + diag(N^2 Jm)
 *
 * M is solved by Cholesky. The payload (mass, COM and inertia in the flange frame) is
 * merged into the last link (cosim.robot.dynamics.merge_payload) whenever it changes.
 * Co-Simulation: over [t, t + h] `substeps` classical RK4 steps of h / substeps, the torque
 * held or continued with its slope (fmi2SetRealInputDerivatives, order 1), as the block.
 * Model Exchange: the states q, qd and their derivatives qd, qdd.
 */
#include <math.h>
#include <string.h>

#include "fmu.h"
#include "arm_params.h"

#define N ARM_N

/* value references: the same numbers as the model description */
enum {
    VR_TAU = 1,            /* inputs tau[1..N] */
    VR_Q = 101,            /* states q[1..N] */
    VR_QD = 201,           /* states qd[1..N] */
    VR_QDD = 301,          /* outputs qdd[1..N] */
    VR_PAYLOAD_MASS = 401, /* tunable: payload mass, COM (3), inertia (6) */
    VR_PAYLOAD_COM = 402,
    VR_PAYLOAD_INERTIA = 405,
    VR_VISCOUS = 501,      /* tunable friction, per joint */
    VR_COULOMB = 601,
    VR_COULOMB_VELOCITY = 701,
    VR_SUBSTEPS = 801,     /* fixed */
    VR_GRAVITY = 901       /* fixed, 3 */
};

typedef struct {
    double tau[N], dtau[N];         /* input and its slope (0: held) */
    double x[2 * N];                /* q, qd */
    double payload_mass, payload_com[3], payload_inertia[6];
    double viscous[N], coulomb[N], cvel[N];
    double gravity[3];
    int32_t substeps;
    /* the last link with the payload merged (merge()) */
    double mass_last, com_last[3], inertia_last[3][3];
    /* the last qdd output: [valid, q, qd, tau] and its value (a pure function of them) */
    double memo_valid, memo_in[3 * N], memo_qdd[N];
} Arm;

static void merge(Arm *a) {
    const int l = N - 1;
    double m = ARM_MASS[l], mp = a->payload_mass;
    const double *c = ARM_COM[l], *cp = a->payload_com;
    double Ip[3][3] = {{a->payload_inertia[0], a->payload_inertia[1], a->payload_inertia[2]},
                       {a->payload_inertia[1], a->payload_inertia[3], a->payload_inertia[4]},
                       {a->payload_inertia[2], a->payload_inertia[4], a->payload_inertia[5]}};
    if (mp > 0.0) {
        double mt = m + mp, ct[3], d[3], dp[3];
        for (int r = 0; r < 3; r++) ct[r] = (m * c[r] + mp * cp[r]) / mt;
        for (int r = 0; r < 3; r++) {
            d[r] = c[r] - ct[r];
            dp[r] = cp[r] - ct[r];
        }
        double dd = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
        double pp = dp[0] * dp[0] + dp[1] * dp[1] + dp[2] * dp[2];
        for (int r = 0; r < 3; r++)
            for (int s = 0; s < 3; s++) {
                double e = r == s ? 1.0 : 0.0;
                a->inertia_last[r][s] = ARM_INERTIA[l][r][s] + m * (dd * e - d[r] * d[s]) +
                                        Ip[r][s] + mp * (pp * e - dp[r] * dp[s]);
            }
        a->mass_last = mt;
        for (int r = 0; r < 3; r++) a->com_last[r] = ct[r];
    } else {
        a->mass_last = m;
        for (int r = 0; r < 3; r++) a->com_last[r] = c[r];
        for (int r = 0; r < 3; r++)
            for (int s = 0; s < 3; s++) a->inertia_last[r][s] = ARM_INERTIA[l][r][s] + Ip[r][s];
    }
    a->memo_valid = 0.0;
}

static void reset(void *model) {
    Arm *a = model;
    for (int i = 0; i < N; i++) {
        a->x[i] = ARM_Q0[i];
        a->x[N + i] = ARM_QD0[i];
        a->viscous[i] = ARM_VISCOUS[i];
        a->coulomb[i] = ARM_COULOMB[i];
        a->cvel[i] = ARM_COULOMB_VELOCITY[i];
    }
    a->payload_mass = ARM_PAYLOAD_MASS;
    for (int r = 0; r < 3; r++) {
        a->payload_com[r] = ARM_PAYLOAD_COM[r];
        a->gravity[r] = ARM_GRAVITY[r];
    }
    for (int r = 0; r < 6; r++) a->payload_inertia[r] = ARM_PAYLOAD_INERTIA[r];
    a->substeps = ARM_SUBSTEPS;
    merge(a);
}

/* link i's mass, COM and inertia (the last with the payload) */
static double link_mass(const Arm *a, int i) { return i == N - 1 ? a->mass_last : ARM_MASS[i]; }
static const double *link_com(const Arm *a, int i) {
    return i == N - 1 ? a->com_last : ARM_COM[i];
}
static double link_inertia(const Arm *a, int i, int r, int s) {
    return i == N - 1 ? a->inertia_last[r][s] : ARM_INERTIA[i][r][s];
}

#define CROSS(a0, a1, a2, b0, b1, b2, o0, o1, o2) \
    do {                                          \
        o0 = (a1) * (b2) - (a2) * (b1);           \
        o1 = (a2) * (b0) - (a0) * (b2);           \
        o2 = (a0) * (b1) - (a1) * (b0);           \
    } while (0)

static double friction(double viscous, double coulomb, double cvel, double qd) {
    if (coulomb == 0.0) return viscous * qd;
    return viscous * qd + coulomb * tanh(qd / cvel);
}

/* out = pre Rz(theta) post (cosim.robot._chain.joint_local) */
static void joint_local(const double pre[4][4], double theta, const double post[4][4],
                        double out[4][4]) {
    double c = cos(theta), s = sin(theta);
    double a00 = c * pre[0][0] + s * pre[0][1];
    double a01 = -s * pre[0][0] + c * pre[0][1];
    double a10 = c * pre[1][0] + s * pre[1][1];
    double a11 = -s * pre[1][0] + c * pre[1][1];
    double a20 = c * pre[2][0] + s * pre[2][1];
    double a21 = -s * pre[2][0] + c * pre[2][1];
    double rows[3][4] = {{a00, a01, pre[0][2], pre[0][3]},
                         {a10, a11, pre[1][2], pre[1][3]},
                         {a20, a21, pre[2][2], pre[2][3]}};
    for (int i = 0; i < 3; i++) {
        double r0 = rows[i][0], r1 = rows[i][1], r2 = rows[i][2], t = rows[i][3];
        for (int j = 0; j < 3; j++) out[i][j] = r0 * post[0][j] + r1 * post[1][j] + r2 * post[2][j];
        out[i][3] = r0 * post[0][3] + r1 * post[1][3] + r2 * post[2][3] + t;
    }
    out[3][0] = out[3][1] = out[3][2] = 0.0;
    out[3][3] = 1.0;
}

static void rigid_mul(const double A[4][4], const double B[4][4], double out[4][4]) {
    for (int i = 0; i < 3; i++) {
        double a0 = A[i][0], a1 = A[i][1], a2 = A[i][2];
        for (int j = 0; j < 3; j++) out[i][j] = a0 * B[0][j] + a1 * B[1][j] + a2 * B[2][j];
        out[i][3] = a0 * B[0][3] + a1 * B[1][3] + a2 * B[2][3] + A[i][3];
    }
    out[3][0] = out[3][1] = out[3][2] = 0.0;
    out[3][3] = 1.0;
}

typedef struct {
    double A[N][4][4], T[N][4][4], z[N][3], p[N][3], c[N][3], Iw[N][3][3];
    double F[N][3], Nm[N][3], M[N][N], h[N];
} Work;

/* world-frame kinematics from the local transforms (cosim.robot._dyn_kernels._world) */
static void world(const Arm *a, Work *w) {
    for (int i = 0; i < N; i++) {
        if (i == 0) {
            for (int r = 0; r < 3; r++) {
                w->z[0][r] = ARM_PRE[0][r][2];
                w->p[0][r] = ARM_PRE[0][r][3];
                for (int s = 0; s < 4; s++) w->T[0][r][s] = w->A[0][r][s];
            }
        } else {
            double (*Tp)[4] = w->T[i - 1];
            for (int r = 0; r < 3; r++) {
                w->z[i][r] = Tp[r][0] * ARM_PRE[i][0][2] + Tp[r][1] * ARM_PRE[i][1][2] +
                             Tp[r][2] * ARM_PRE[i][2][2];
                w->p[i][r] = Tp[r][0] * ARM_PRE[i][0][3] + Tp[r][1] * ARM_PRE[i][1][3] +
                             Tp[r][2] * ARM_PRE[i][2][3] + Tp[r][3];
            }
            rigid_mul((const double (*)[4])Tp, (const double (*)[4])w->A[i], w->T[i]);
        }
        double (*Ti)[4] = w->T[i];
        const double *com = link_com(a, i);
        for (int r = 0; r < 3; r++)
            w->c[i][r] = Ti[r][0] * com[0] + Ti[r][1] * com[1] + Ti[r][2] * com[2] + Ti[r][3];
        for (int r = 0; r < 3; r++) {
            double b0 = Ti[r][0] * link_inertia(a, i, 0, 0) + Ti[r][1] * link_inertia(a, i, 1, 0) +
                        Ti[r][2] * link_inertia(a, i, 2, 0);
            double b1 = Ti[r][0] * link_inertia(a, i, 0, 1) + Ti[r][1] * link_inertia(a, i, 1, 1) +
                        Ti[r][2] * link_inertia(a, i, 2, 1);
            double b2 = Ti[r][0] * link_inertia(a, i, 0, 2) + Ti[r][1] * link_inertia(a, i, 1, 2) +
                        Ti[r][2] * link_inertia(a, i, 2, 2);
            for (int s = r; s < 3; s++) {
                double v = b0 * Ti[s][0] + b1 * Ti[s][1] + b2 * Ti[s][2];
                w->Iw[i][r][s] = v;
                w->Iw[i][s][r] = v;
            }
        }
    }
}

/* out = RNEA(q, qd, qdd) on the local transforms w->A (cosim.robot._dyn_kernels._rnea_core) */
static void rnea(const Arm *a, Work *w, const double qd[N], const double qdd[N], double out[N]) {
    double wx = 0.0, wy = 0.0, wz = 0.0, dwx = 0.0, dwy = 0.0, dwz = 0.0;
    double ax = -a->gravity[0], ay = -a->gravity[1], az = -a->gravity[2];
    double t0, t1, t2, u0, u1, u2, e0, e1, e2;
    for (int i = 0; i < N; i++) {
        double (*Ai)[4] = w->A[i];
        const double (*Pi)[4] = ARM_POST[i];
        double sx = ARM_PRE[i][0][3], sy = ARM_PRE[i][1][3], sz = ARM_PRE[i][2][3];
        if (sx != 0.0 || sy != 0.0 || sz != 0.0) {
            CROSS(wx, wy, wz, sx, sy, sz, t0, t1, t2);
            CROSS(wx, wy, wz, t0, t1, t2, u0, u1, u2);
            CROSS(dwx, dwy, dwz, sx, sy, sz, e0, e1, e2);
            ax += e0 + u0;
            ay += e1 + u1;
            az += e2 + u2;
        }
        double rwx = Ai[0][0] * wx + Ai[1][0] * wy + Ai[2][0] * wz;
        double rwy = Ai[0][1] * wx + Ai[1][1] * wy + Ai[2][1] * wz;
        double rwz = Ai[0][2] * wx + Ai[1][2] * wy + Ai[2][2] * wz;
        double rdx = Ai[0][0] * dwx + Ai[1][0] * dwy + Ai[2][0] * dwz;
        double rdy = Ai[0][1] * dwx + Ai[1][1] * dwy + Ai[2][1] * dwz;
        double rdz = Ai[0][2] * dwx + Ai[1][2] * dwy + Ai[2][2] * dwz;
        double rax = Ai[0][0] * ax + Ai[1][0] * ay + Ai[2][0] * az;
        double ray = Ai[0][1] * ax + Ai[1][1] * ay + Ai[2][1] * az;
        double raz = Ai[0][2] * ax + Ai[1][2] * ay + Ai[2][2] * az;
        double ux = Pi[2][0], uy = Pi[2][1], uz = Pi[2][2];
        double qdi = qd[i], qddi = qdd[i], k0, k1, k2;
        CROSS(rwx, rwy, rwz, ux, uy, uz, k0, k1, k2);
        wx = rwx + ux * qdi;
        wy = rwy + uy * qdi;
        wz = rwz + uz * qdi;
        dwx = rdx + ux * qddi + k0 * qdi;
        dwy = rdy + uy * qddi + k1 * qdi;
        dwz = rdz + uz * qddi + k2 * qdi;
        double rx = Pi[0][0] * Pi[0][3] + Pi[1][0] * Pi[1][3] + Pi[2][0] * Pi[2][3];
        double ry = Pi[0][1] * Pi[0][3] + Pi[1][1] * Pi[1][3] + Pi[2][1] * Pi[2][3];
        double rz = Pi[0][2] * Pi[0][3] + Pi[1][2] * Pi[1][3] + Pi[2][2] * Pi[2][3];
        CROSS(wx, wy, wz, rx, ry, rz, t0, t1, t2);
        CROSS(wx, wy, wz, t0, t1, t2, u0, u1, u2);
        CROSS(dwx, dwy, dwz, rx, ry, rz, e0, e1, e2);
        ax = rax + e0 + u0;
        ay = ray + e1 + u1;
        az = raz + e2 + u2;
        const double *com = link_com(a, i);
        double cx = com[0], cy = com[1], cz = com[2];
        CROSS(wx, wy, wz, cx, cy, cz, t0, t1, t2);
        CROSS(wx, wy, wz, t0, t1, t2, u0, u1, u2);
        CROSS(dwx, dwy, dwz, cx, cy, cz, e0, e1, e2);
        double m = link_mass(a, i);
        w->F[i][0] = m * (ax + e0 + u0);
        w->F[i][1] = m * (ay + e1 + u1);
        w->F[i][2] = m * (az + e2 + u2);
        double J[3][3];
        for (int r = 0; r < 3; r++)
            for (int s = 0; s < 3; s++) J[r][s] = link_inertia(a, i, r, s);
        double l0 = J[0][0] * wx + J[0][1] * wy + J[0][2] * wz;
        double l1 = J[1][0] * wx + J[1][1] * wy + J[1][2] * wz;
        double l2 = J[2][0] * wx + J[2][1] * wy + J[2][2] * wz;
        double g0, g1, g2;
        CROSS(wx, wy, wz, l0, l1, l2, g0, g1, g2);
        w->Nm[i][0] = J[0][0] * dwx + J[0][1] * dwy + J[0][2] * dwz + g0;
        w->Nm[i][1] = J[1][0] * dwx + J[1][1] * dwy + J[1][2] * dwz + g1;
        w->Nm[i][2] = J[2][0] * dwx + J[2][1] * dwy + J[2][2] * dwz + g2;
    }
    double fx = 0.0, fy = 0.0, fz = 0.0, nx = 0.0, ny = 0.0, nz = 0.0;
    for (int i = N - 1; i >= 0; i--) {
        if (i < N - 1) {
            double (*Ac)[4] = w->A[i + 1];
            double gx = Ac[0][0] * fx + Ac[0][1] * fy + Ac[0][2] * fz;
            double gy = Ac[1][0] * fx + Ac[1][1] * fy + Ac[1][2] * fz;
            double gz = Ac[2][0] * fx + Ac[2][1] * fy + Ac[2][2] * fz;
            double hx = Ac[0][0] * nx + Ac[0][1] * ny + Ac[0][2] * nz;
            double hy = Ac[1][0] * nx + Ac[1][1] * ny + Ac[1][2] * nz;
            double hz = Ac[2][0] * nx + Ac[2][1] * ny + Ac[2][2] * nz;
            CROSS(Ac[0][3], Ac[1][3], Ac[2][3], gx, gy, gz, t0, t1, t2);
            fx = gx;
            fy = gy;
            fz = gz;
            nx = hx + t0;
            ny = hy + t1;
            nz = hz + t2;
        }
        const double *com = link_com(a, i);
        CROSS(com[0], com[1], com[2], w->F[i][0], w->F[i][1], w->F[i][2], t0, t1, t2);
        nx += w->Nm[i][0] + t0;
        ny += w->Nm[i][1] + t1;
        nz += w->Nm[i][2] + t2;
        fx += w->F[i][0];
        fy += w->F[i][1];
        fz += w->F[i][2];
        const double (*Pi)[4] = ARM_POST[i];
        double ux = Pi[2][0], uy = Pi[2][1], uz = Pi[2][2];
        double rx = Pi[0][0] * Pi[0][3] + Pi[1][0] * Pi[1][3] + Pi[2][0] * Pi[2][3];
        double ry = Pi[0][1] * Pi[0][3] + Pi[1][1] * Pi[1][3] + Pi[2][1] * Pi[2][3];
        double rz = Pi[0][2] * Pi[0][3] + Pi[1][2] * Pi[1][3] + Pi[2][2] * Pi[2][3];
        CROSS(rx, ry, rz, fx, fy, fz, t0, t1, t2);
        double tau = ux * (nx + t0) + uy * (ny + t1) + uz * (nz + t2);
        out[i] = tau + ARM_ARMATURE[i] * qdd[i] +
                 friction(a->viscous[i], a->coulomb[i], a->cvel[i], qd[i]);
    }
}

/* composite-rigid-body mass matrix (cosim.robot._dyn_kernels._crba_core) */
static void crba(const Arm *a, Work *w) {
    double mc = 0.0, hx = 0.0, hy = 0.0, hz = 0.0;
    double I00 = 0.0, I01 = 0.0, I02 = 0.0, I11 = 0.0, I12 = 0.0, I22 = 0.0;
    double t0, t1, t2, vx, vy, vz, sx, sy, sz;
    for (int i = N - 1; i >= 0; i--) {
        double m = link_mass(a, i);
        double cx = w->c[i][0], cy = w->c[i][1], cz = w->c[i][2];
        mc += m;
        hx += m * cx;
        hy += m * cy;
        hz += m * cz;
        double cc = cx * cx + cy * cy + cz * cz;
        I00 += w->Iw[i][0][0] + m * (cc - cx * cx);
        I11 += w->Iw[i][1][1] + m * (cc - cy * cy);
        I22 += w->Iw[i][2][2] + m * (cc - cz * cz);
        I01 += w->Iw[i][0][1] - m * cx * cy;
        I02 += w->Iw[i][0][2] - m * cx * cz;
        I12 += w->Iw[i][1][2] - m * cy * cz;
        double wx = w->z[i][0], wy = w->z[i][1], wz = w->z[i][2];
        CROSS(w->p[i][0], w->p[i][1], w->p[i][2], wx, wy, wz, vx, vy, vz);
        CROSS(wx, wy, wz, hx, hy, hz, t0, t1, t2);
        double fx = mc * vx + t0, fy = mc * vy + t1, fz = mc * vz + t2;
        CROSS(hx, hy, hz, vx, vy, vz, t0, t1, t2);
        double nx = I00 * wx + I01 * wy + I02 * wz + t0;
        double ny = I01 * wx + I11 * wy + I12 * wz + t1;
        double nz = I02 * wx + I12 * wy + I22 * wz + t2;
        for (int j = 0; j <= i; j++) {
            CROSS(w->p[j][0], w->p[j][1], w->p[j][2], w->z[j][0], w->z[j][1], w->z[j][2], sx, sy,
                  sz);
            double v = w->z[j][0] * nx + w->z[j][1] * ny + w->z[j][2] * nz + sx * fx + sy * fy +
                       sz * fz;
            w->M[i][j] = v;
            w->M[j][i] = v;
        }
        w->M[i][i] += ARM_ARMATURE[i];
    }
}

/* x = A^-1 b by Cholesky, A factored in place (cosim.robot._linalg.cholesky_solve) */
static bool cholesky_solve(double A[N][N], const double b[N], double x[N]) {
    for (int j = 0; j < N; j++) {
        double s = A[j][j];
        for (int k = 0; k < j; k++) s -= A[j][k] * A[j][k];
        if (!(s > 0.0)) return false;
        double d = sqrt(s);
        A[j][j] = d;
        for (int i = j + 1; i < N; i++) {
            s = A[i][j];
            for (int k = 0; k < j; k++) s -= A[i][k] * A[j][k];
            A[i][j] = s / d;
        }
    }
    for (int i = 0; i < N; i++) {
        double s = b[i];
        for (int k = 0; k < i; k++) s -= A[i][k] * x[k];
        x[i] = s / A[i][i];
    }
    for (int i = N - 1; i >= 0; i--) {
        double s = x[i];
        for (int k = i + 1; k < N; k++) s -= A[k][i] * x[k];
        x[i] = s / A[i][i];
    }
    return true;
}

/* qdd = M(q)^-1 (tau - h(q, qd)); false when M is not positive definite */
static bool accel(const Arm *a, const double q[N], const double qd[N], const double tau[N],
                  double qdd[N]) {
    static const double zero[N];
    Work w;
    for (int i = 0; i < N; i++) joint_local(ARM_PRE[i], q[i] + ARM_OFFSET[i], ARM_POST[i], w.A[i]);
    world(a, &w);
    rnea(a, &w, qd, zero, w.h);
    for (int i = 0; i < N; i++) w.h[i] = tau[i] - w.h[i];
    crba(a, &w);
    return cholesky_solve(w.M, w.h, qdd);
}

static void nan_fill(double *v, int n) {
    for (int i = 0; i < n; i++) v[i] = NAN;
}

/* qdd at the current state and torque, remembered for the calls that follow */
static const double *current_qdd(Arm *a) {
    bool hit = a->memo_valid == 1.0;
    for (int i = 0; hit && i < N; i++)
        hit = a->memo_in[i] == a->x[i] && a->memo_in[N + i] == a->x[N + i] &&
              a->memo_in[2 * N + i] == a->tau[i];
    if (!hit) {
        if (!accel(a, a->x, a->x + N, a->tau, a->memo_qdd)) nan_fill(a->memo_qdd, N);
        for (int i = 0; i < N; i++) {
            a->memo_in[i] = a->x[i];
            a->memo_in[N + i] = a->x[N + i];
            a->memo_in[2 * N + i] = a->tau[i];
        }
        a->memo_valid = 1.0;
    }
    return a->memo_qdd;
}

static FmuStatus do_step(FmuInstance *fmu, void *model, double t, double h) {
    (void)t;
    Arm *a = model;
    double kq[4][N], kv[4][N], q[N], qd[N], tau[N];
    double *x = a->x;
    double dt = h / a->substeps;
    for (int32_t j = 0; j < a->substeps; j++) {
        double s0 = j * dt;
        for (int stage = 0; stage < 4; stage++) {
            double wgt, s;
            if (stage == 0) {
                wgt = 0.0;
                s = s0;
            } else if (stage == 3) {
                wgt = dt;
                s = s0 + dt;
            } else {
                wgt = 0.5 * dt;
                s = s0 + 0.5 * dt;
            }
            for (int i = 0; i < N; i++) {
                if (stage == 0) {
                    q[i] = x[i];
                    qd[i] = x[N + i];
                } else {
                    q[i] = x[i] + wgt * kq[stage - 1][i];
                    qd[i] = x[N + i] + wgt * kv[stage - 1][i];
                }
                kq[stage][i] = qd[i];
                tau[i] = a->tau[i] + s * a->dtau[i];
            }
            if (j == 0 && stage == 0 && a->memo_valid == 1.0) {
                bool hit = true;
                for (int i = 0; hit && i < N; i++)
                    hit = a->memo_in[i] == q[i] && a->memo_in[N + i] == qd[i] &&
                          a->memo_in[2 * N + i] == tau[i];
                if (hit) {
                    memcpy(kv[0], a->memo_qdd, sizeof kv[0]);
                    continue;
                }
            }
            if (!accel(a, q, qd, tau, kv[stage]))
                return fmu_log(fmu, FMU_ERROR, "%s: the mass matrix is not positive definite at "
                               "t = %g (the state is not finite?)", MODEL.identifier, fmu_time(fmu));
        }
        double c = dt / 6.0;
        for (int i = 0; i < N; i++) {
            x[i] += c * (kq[0][i] + 2.0 * kq[1][i] + 2.0 * kq[2][i] + kq[3][i]);
            x[N + i] += c * (kv[0][i] + 2.0 * kv[1][i] + 2.0 * kv[2][i] + kv[3][i]);
        }
    }
    a->memo_valid = 0.0;
    return FMU_OK;
}

static bool in_range(uint32_t vr, uint32_t base, uint32_t n) { return vr >= base && vr < base + n; }

static FmuStatus get_real(FmuInstance *fmu, const void *model, uint32_t vr, double *v) {
    Arm *a = (Arm *)model; /* the qdd memo is a cache of a pure function */
    if (vr == 0) *v = fmu_time(fmu);
    else if (in_range(vr, VR_TAU, N)) *v = a->tau[vr - VR_TAU];
    else if (in_range(vr, VR_Q, N)) *v = a->x[vr - VR_Q];
    else if (in_range(vr, VR_QD, N)) *v = a->x[N + vr - VR_QD];
    else if (in_range(vr, VR_QDD, N)) *v = current_qdd(a)[vr - VR_QDD];
    else if (vr == VR_PAYLOAD_MASS) *v = a->payload_mass;
    else if (in_range(vr, VR_PAYLOAD_COM, 3)) *v = a->payload_com[vr - VR_PAYLOAD_COM];
    else if (in_range(vr, VR_PAYLOAD_INERTIA, 6)) *v = a->payload_inertia[vr - VR_PAYLOAD_INERTIA];
    else if (in_range(vr, VR_VISCOUS, N)) *v = a->viscous[vr - VR_VISCOUS];
    else if (in_range(vr, VR_COULOMB, N)) *v = a->coulomb[vr - VR_COULOMB];
    else if (in_range(vr, VR_COULOMB_VELOCITY, N)) *v = a->cvel[vr - VR_COULOMB_VELOCITY];
    else if (in_range(vr, VR_GRAVITY, 3)) *v = a->gravity[vr - VR_GRAVITY];
    else return fmu_log(fmu, FMU_ERROR, "%s: no Real variable with value reference %u",
                        MODEL.identifier, vr);
    return FMU_OK;
}

static FmuStatus bad(FmuInstance *fmu, const char *name, uint32_t k, const char *what, double v) {
    return fmu_log(fmu, FMU_ERROR, "%s: parameter %s[%u] must be %s, got %g", MODEL.identifier,
                   name, k + 1, what, v);
}

static FmuStatus set_real(FmuInstance *fmu, void *model, uint32_t vr, double v) {
    Arm *a = model;
    if (in_range(vr, VR_TAU, N)) {
        a->tau[vr - VR_TAU] = v;
        return FMU_OK;
    }
    if (in_range(vr, VR_QDD, N))
        return fmu_log(fmu, FMU_ERROR, "%s: cannot set the output qdd[%u]", MODEL.identifier,
                       vr - VR_QDD + 1);
    if (in_range(vr, VR_Q, N) || in_range(vr, VR_QD, N)) {
        if (fmu_fixed(fmu, "a start value of q or qd")) return FMU_ERROR;
        if (!isfinite(v)) return fmu_log(fmu, FMU_ERROR, "%s: q and qd must be finite, got %g",
                                         MODEL.identifier, v);
        a->x[in_range(vr, VR_Q, N) ? vr - VR_Q : N + vr - VR_QD] = v;
        a->memo_valid = 0.0;
        return FMU_OK;
    }
    if (vr == VR_PAYLOAD_MASS) {
        if (!(v >= 0.0) || isinf(v)) return bad(fmu, "payload_mass", 0, ">= 0 and finite", v);
        a->payload_mass = v;
    } else if (in_range(vr, VR_PAYLOAD_COM, 3)) {
        if (!isfinite(v)) return bad(fmu, "payload_com", vr - VR_PAYLOAD_COM, "finite", v);
        a->payload_com[vr - VR_PAYLOAD_COM] = v;
    } else if (in_range(vr, VR_PAYLOAD_INERTIA, 6)) {
        if (!isfinite(v)) return bad(fmu, "payload_inertia", vr - VR_PAYLOAD_INERTIA, "finite", v);
        a->payload_inertia[vr - VR_PAYLOAD_INERTIA] = v;
    } else if (in_range(vr, VR_VISCOUS, N)) {
        if (!(v >= 0.0) || isinf(v)) return bad(fmu, "viscous", vr - VR_VISCOUS, ">= 0", v);
        a->viscous[vr - VR_VISCOUS] = v;
    } else if (in_range(vr, VR_COULOMB, N)) {
        if (!(v >= 0.0) || isinf(v)) return bad(fmu, "coulomb", vr - VR_COULOMB, ">= 0", v);
        a->coulomb[vr - VR_COULOMB] = v;
    } else if (in_range(vr, VR_COULOMB_VELOCITY, N)) {
        if (!(v > 0.0) || isinf(v))
            return bad(fmu, "coulomb_velocity", vr - VR_COULOMB_VELOCITY, "> 0", v);
        a->cvel[vr - VR_COULOMB_VELOCITY] = v;
    } else if (in_range(vr, VR_GRAVITY, 3)) {
        if (fmu_fixed(fmu, "gravity")) return FMU_ERROR;
        if (!isfinite(v)) return bad(fmu, "gravity", vr - VR_GRAVITY, "finite", v);
        a->gravity[vr - VR_GRAVITY] = v;
    } else {
        return fmu_log(fmu, FMU_ERROR, "%s: no Real variable with value reference %u",
                       MODEL.identifier, vr);
    }
    merge(a);
    return FMU_OK;
}

static FmuStatus get_integer(FmuInstance *fmu, const void *model, uint32_t vr, int32_t *v) {
    if (vr != VR_SUBSTEPS)
        return fmu_log(fmu, FMU_ERROR, "%s: no Integer variable with value reference %u",
                       MODEL.identifier, vr);
    *v = ((const Arm *)model)->substeps;
    return FMU_OK;
}

static FmuStatus set_integer(FmuInstance *fmu, void *model, uint32_t vr, int32_t v) {
    if (vr != VR_SUBSTEPS)
        return fmu_log(fmu, FMU_ERROR, "%s: no Integer variable with value reference %u",
                       MODEL.identifier, vr);
    if (fmu_fixed(fmu, "substeps")) return FMU_ERROR;
    if (v < 1)
        return fmu_log(fmu, FMU_ERROR, "%s: parameter substeps must be >= 1, got %d",
                       MODEL.identifier, (int)v);
    ((Arm *)model)->substeps = v;
    return FMU_OK;
}

static FmuStatus set_input_derivative(FmuInstance *fmu, void *model, uint32_t vr, int order,
                                      double v) {
    if (!in_range(vr, VR_TAU, N))
        return fmu_log(fmu, FMU_ERROR, "%s: fmi2SetRealInputDerivatives: value reference %u is "
                       "not a Real input", MODEL.identifier, vr);
    if (order != 1)
        return fmu_log(fmu, FMU_ERROR, "%s: fmi2SetRealInputDerivatives: only order 1 (linear "
                       "extrapolation) is supported, got order %d", MODEL.identifier, order);
    ((Arm *)model)->dtau[vr - VR_TAU] = v;
    return FMU_OK;
}

static FmuStatus initialize(FmuInstance *fmu, void *model) {
    (void)fmu;
    merge(model);
    return FMU_OK;
}

static void get_states(const void *model, double x[]) {
    memcpy(x, ((const Arm *)model)->x, sizeof(double) * 2 * N);
}

static void set_states(void *model, const double x[]) {
    memcpy(((Arm *)model)->x, x, sizeof(double) * 2 * N);
}

static void get_derivatives(const void *model, double dx[]) {
    Arm *a = (Arm *)model;
    const double *qdd = current_qdd(a);
    for (int i = 0; i < N; i++) {
        dx[i] = a->x[N + i];
        dx[N + i] = qdd[i];
    }
}

const FmuModel MODEL = {
    .identifier = ARM_IDENTIFIER,
    .size = sizeof(Arm),
    .co_simulation = true,
    .model_exchange = true,
    .nx = 2 * N,
    .reset = reset,
    .get_real = get_real,
    .set_real = set_real,
    .get_integer = get_integer,
    .set_integer = set_integer,
    .set_input_derivative = set_input_derivative,
    .initialize = initialize,
    .do_step = do_step,
    .get_states = get_states,
    .set_states = set_states,
    .get_derivatives = get_derivatives,
};
