/* servo: the ServoPlant block of cosim as an FMU of SERVO_N joints (cosim fmu export).
 *
 * The numbers of one block come from servo_params.h, written by cosim.fmu.export: the
 * mode (fixed at export), the joints' parameters and the initial state. The equations are
 * the block's (cosim/blocks/servo.py, SERVO_SPEC.md), in its order of operations:
 *
 *     i   = clamp(u / (N Kt), -i_max, i_max),   tau_m = N Kt i,   current = i
 *     rigid:     tau'' = wc^2 (tau_m - tau) - 2 zeta wc tau'              tau = tau (state)
 *     flexible:  J theta'' + B theta' + tau_c tanh(theta'/w) = tau_m - tau_g,
 *                tau_g = k (theta - q) + c (theta' - qd)                  tau = tau_g
 *     bench:     J theta'' + B theta' + tau_c tanh(theta'/w) = tau_m - tau_load
 *                                                                         tau = tau_m
 * with J = N^2 Jm, B = N^2 Bm, wc = 2 pi f_c. Co-Simulation: `substeps` classical RK4
 * steps of h / substeps per communication step, every input held or continued with its
 * slope (fmi2SetRealInputDerivatives, order 1), the saturation at every stage. Model
 * Exchange: the states (a, b) = (tau, tau') in rigid mode, (theta, omega) otherwise.
 */
#include <math.h>
#include <string.h>

#include "fmu.h"
#include "servo_params.h"

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif

#define N SERVO_N
#define RIGID 0
#define FLEXIBLE 1
#define BENCH 2

enum {
    VR_U = 1, VR_Q = 101, VR_QD = 201, VR_TAU_LOAD = 301, /* inputs */
    VR_A = 401, VR_B = 501, VR_DER_B = 601,               /* states and der(b) */
    VR_TAU = 701, VR_CURRENT = 801,                       /* outputs (tau: not rigid) */
    VR_PARAMETERS = 1001,                                 /* parameter p, joint i: 1001 + 100 p + i */
    VR_SUBSTEPS = 2101
};

enum { P_GEAR_RATIO, P_TORQUE_CONSTANT, P_CURRENT_LIMIT, P_TORQUE_BANDWIDTH, P_TORQUE_DAMPING,
       P_ROTOR_INERTIA, P_MOTOR_VISCOUS, P_COULOMB, P_COULOMB_VELOCITY, P_GEAR_STIFFNESS,
       P_GEAR_DAMPING, N_PARAMETERS };

static const char *PARAMETER_NAMES[N_PARAMETERS] = {
    "gear_ratio", "torque_constant", "current_limit", "torque_bandwidth", "torque_damping",
    "rotor_inertia", "motor_viscous", "coulomb", "coulomb_velocity", "gear_stiffness",
    "gear_damping"};
/* > 0 (1) or >= 0 (0); current_limit may be +inf; tunable (1) or fixed (0) */
static const int POSITIVE[N_PARAMETERS] = {1, 1, 1, 1, 1, 1, 0, 0, 1, 1, 0};
static const int TUNABLE[N_PARAMETERS] = {0, 0, 1, 1, 1, 0, 1, 1, 1, 0, 0};

typedef struct {
    double u[N], q[N], qd[N], load[N];     /* inputs */
    double du[N], dq[N], dqd[N], dload[N]; /* their slopes (0: held) */
    double x[2 * N];                       /* a[N], b[N] */
    double p[N_PARAMETERS][N];
    int32_t substeps;
} Servo;

static void reset(void *model) {
    Servo *s = model;
    memcpy(s->p, SERVO_PARAMETERS, sizeof s->p);
    memcpy(s->x, SERVO_X0, sizeof s->x);
    s->substeps = SERVO_SUBSTEPS;
}

static double clamp_current(double u, double NKt, double i_max) {
    double cur = u / NKt;
    if (cur > i_max) return i_max;
    if (cur < -i_max) return -i_max;
    return cur;
}

/* the derived values of joint i, as ServoPlant.kernel_params computes them */
typedef struct {
    double NKt, i_max, J, B, tc, w, k, c, wc, zeta;
} Joint;

static Joint joint(const Servo *s, int i) {
    double gr = s->p[P_GEAR_RATIO][i];
    Joint j = {gr * s->p[P_TORQUE_CONSTANT][i], s->p[P_CURRENT_LIMIT][i],
               gr * gr * s->p[P_ROTOR_INERTIA][i], gr * gr * s->p[P_MOTOR_VISCOUS][i],
               s->p[P_COULOMB][i], s->p[P_COULOMB_VELOCITY][i], s->p[P_GEAR_STIFFNESS][i],
               s->p[P_GEAR_DAMPING][i], 2.0 * M_PI * s->p[P_TORQUE_BANDWIDTH][i],
               s->p[P_TORQUE_DAMPING][i]};
    return j;
}

/* b' of joint j at the state (a, b) with the inputs at the stage time ds */
static double stage(const Joint *j, double a, double b, double ds, double u, double du, double q,
                    double dq, double qd, double dqd, double load, double dload) {
    double tau_m = j->NKt * clamp_current(u + du * ds, j->NKt, j->i_max);
#if SERVO_MODE == RIGID
    (void)q, (void)dq, (void)qd, (void)dqd, (void)load, (void)dload;
    return j->wc * j->wc * (tau_m - a) - 2.0 * j->zeta * j->wc * b;
#else
#if SERVO_MODE == FLEXIBLE
    (void)load, (void)dload;
    double tau_out = j->k * (a - (q + dq * ds)) + j->c * (b - (qd + dqd * ds));
#else
    (void)a, (void)q, (void)dq, (void)qd, (void)dqd;
    double tau_out = load + dload * ds;
#endif
    double rest = tau_m - tau_out - j->B * b;
    if (j->tc != 0.0) rest -= j->tc * tanh(b / j->w);
    return rest / j->J;
#endif
}

static FmuStatus do_step(FmuInstance *fmu, void *model, double t, double h) {
    (void)fmu;
    (void)t;
    Servo *s = model;
    int32_t m = s->substeps;
    double hs = h / m;
    for (int i = 0; i < N; i++) {
        Joint J = joint(s, i);
        double u0 = s->u[i], du0 = s->du[i], q0 = s->q[i], dq0 = s->dq[i];
        double qd0 = s->qd[i], dqd0 = s->dqd[i], l0 = s->load[i], dl0 = s->dload[i];
        double a = s->x[i], b = s->x[N + i];
        for (int32_t k = 0; k < m; k++) {
            double a1 = b;
            double b1 = stage(&J, a, b, k * hs, u0, du0, q0, dq0, qd0, dqd0, l0, dl0);
            double mid = (k + 0.5) * hs;
            double a2 = b + 0.5 * hs * b1;
            double b2 = stage(&J, a + 0.5 * hs * a1, a2, mid, u0, du0, q0, dq0, qd0, dqd0, l0, dl0);
            double a3 = b + 0.5 * hs * b2;
            double b3 = stage(&J, a + 0.5 * hs * a2, a3, mid, u0, du0, q0, dq0, qd0, dqd0, l0, dl0);
            double a4 = b + hs * b3;
            double b4 = stage(&J, a + hs * a3, a4, (k + 1) * hs, u0, du0, q0, dq0, qd0, dqd0, l0,
                              dl0);
            a += hs / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4);
            b += hs / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4);
        }
        s->x[i] = a;
        s->x[N + i] = b;
    }
    return FMU_OK;
}

static bool in_range(uint32_t vr, uint32_t base) { return vr >= base && vr < base + N; }

static double current(const Servo *s, int i) {
    Joint J = joint(s, i);
    return clamp_current(s->u[i], J.NKt, J.i_max);
}

static double der_b(const Servo *s, int i) {
    Joint J = joint(s, i);
    return stage(&J, s->x[i], s->x[N + i], 0.0, s->u[i], 0.0, s->q[i], 0.0, s->qd[i], 0.0,
                 s->load[i], 0.0);
}

static FmuStatus get_real(FmuInstance *fmu, const void *model, uint32_t vr, double *v) {
    const Servo *s = model;
    if (vr == 0) *v = fmu_time(fmu);
    else if (in_range(vr, VR_U)) *v = s->u[vr - VR_U];
    else if (in_range(vr, VR_Q)) *v = s->q[vr - VR_Q];
    else if (in_range(vr, VR_QD)) *v = s->qd[vr - VR_QD];
    else if (in_range(vr, VR_TAU_LOAD)) *v = s->load[vr - VR_TAU_LOAD];
    else if (in_range(vr, VR_A)) *v = s->x[vr - VR_A];
    else if (in_range(vr, VR_B)) *v = s->x[N + vr - VR_B];
    else if (in_range(vr, VR_DER_B)) *v = der_b(s, (int)(vr - VR_DER_B));
    else if (in_range(vr, VR_CURRENT)) *v = current(s, (int)(vr - VR_CURRENT));
    else if (in_range(vr, VR_TAU)) {
        int i = (int)(vr - VR_TAU);
        Joint J = joint(s, i);
#if SERVO_MODE == FLEXIBLE
        *v = J.k * (s->x[i] - s->q[i]) + J.c * (s->x[N + i] - s->qd[i]);
#else
        *v = J.NKt * current(s, i);
#endif
    } else if (vr >= VR_PARAMETERS && vr < VR_PARAMETERS + 100 * N_PARAMETERS &&
               (vr - VR_PARAMETERS) % 100 < N) {
        *v = s->p[(vr - VR_PARAMETERS) / 100][(vr - VR_PARAMETERS) % 100];
    } else {
        return fmu_log(fmu, FMU_ERROR, "%s: no Real variable with value reference %u",
                       MODEL.identifier, vr);
    }
    return FMU_OK;
}

static FmuStatus set_real(FmuInstance *fmu, void *model, uint32_t vr, double v) {
    Servo *s = model;
    double *slot = NULL;
    if (in_range(vr, VR_U)) slot = &s->u[vr - VR_U];
    else if (in_range(vr, VR_Q)) slot = &s->q[vr - VR_Q];
    else if (in_range(vr, VR_QD)) slot = &s->qd[vr - VR_QD];
    else if (in_range(vr, VR_TAU_LOAD)) slot = &s->load[vr - VR_TAU_LOAD];
    if (slot) {
        *slot = v;
        return FMU_OK;
    }
    if (in_range(vr, VR_A) || in_range(vr, VR_B)) {
        if (fmu_fixed(fmu, "a start value of the state")) return FMU_ERROR;
        if (!isfinite(v))
            return fmu_log(fmu, FMU_ERROR, "%s: a start value must be finite, got %g",
                           MODEL.identifier, v);
        s->x[in_range(vr, VR_A) ? vr - VR_A : N + vr - VR_B] = v;
        return FMU_OK;
    }
    if (vr >= VR_PARAMETERS && vr < VR_PARAMETERS + 100 * N_PARAMETERS &&
        (vr - VR_PARAMETERS) % 100 < N) {
        int p = (int)((vr - VR_PARAMETERS) / 100), i = (int)((vr - VR_PARAMETERS) % 100);
        if (!TUNABLE[p] && fmu_fixed(fmu, PARAMETER_NAMES[p])) return FMU_ERROR;
        bool inf_ok = p == P_CURRENT_LIMIT;
        if (isnan(v) || (isinf(v) && !(inf_ok && v > 0)) || (POSITIVE[p] ? !(v > 0) : !(v >= 0)))
            return fmu_log(fmu, FMU_ERROR, "%s: parameter %s[%d] must be %s, got %g",
                           MODEL.identifier, PARAMETER_NAMES[p], i + 1, POSITIVE[p] ? "> 0" : ">= 0",
                           v);
        s->p[p][i] = v;
        return FMU_OK;
    }
    return fmu_log(fmu, FMU_ERROR, "%s: cannot set value reference %u", MODEL.identifier, vr);
}

static FmuStatus get_integer(FmuInstance *fmu, const void *model, uint32_t vr, int32_t *v) {
    if (vr != VR_SUBSTEPS)
        return fmu_log(fmu, FMU_ERROR, "%s: no Integer variable with value reference %u",
                       MODEL.identifier, vr);
    *v = ((const Servo *)model)->substeps;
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
    ((Servo *)model)->substeps = v;
    return FMU_OK;
}

static FmuStatus set_input_derivative(FmuInstance *fmu, void *model, uint32_t vr, int order,
                                      double v) {
    Servo *s = model;
    double *slot = in_range(vr, VR_U) ? &s->du[vr - VR_U]
                 : in_range(vr, VR_Q) ? &s->dq[vr - VR_Q]
                 : in_range(vr, VR_QD) ? &s->dqd[vr - VR_QD]
                 : in_range(vr, VR_TAU_LOAD) ? &s->dload[vr - VR_TAU_LOAD] : NULL;
    if (!slot)
        return fmu_log(fmu, FMU_ERROR, "%s: fmi2SetRealInputDerivatives: value reference %u is "
                       "not a Real input", MODEL.identifier, vr);
    if (order != 1)
        return fmu_log(fmu, FMU_ERROR, "%s: fmi2SetRealInputDerivatives: only order 1 (linear "
                       "extrapolation) is supported, got order %d", MODEL.identifier, order);
    *slot = v;
    return FMU_OK;
}

static FmuStatus initialize(FmuInstance *fmu, void *model) {
    (void)fmu;
    (void)model;
    return FMU_OK;
}

static void get_states(const void *model, double x[]) {
    memcpy(x, ((const Servo *)model)->x, sizeof(double) * 2 * N);
}

static void set_states(void *model, const double x[]) {
    memcpy(((Servo *)model)->x, x, sizeof(double) * 2 * N);
}

static void get_derivatives(const void *model, double dx[]) {
    const Servo *s = model;
    for (int i = 0; i < N; i++) {
        dx[i] = s->x[N + i];
        dx[N + i] = der_b(s, i);
    }
}

const FmuModel MODEL = {
    .identifier = SERVO_IDENTIFIER,
    .size = sizeof(Servo),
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
