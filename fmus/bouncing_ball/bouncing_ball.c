/* bouncing_ball: a ball dropped on the floor, Model Exchange only, with a state event.
 *
 *     h' = v,  v' = -g,  h(0) = h0, v(0) = 0
 *
 * The event indicator is h: when it reaches 0 falling, the ball bounces, v = -e v (and
 * h = 0); a bounce slower than v_min leaves the ball at rest (v = 0, no gravity). Flight
 * n (after bounce n) is a parabola, so the bounce times have a closed form:
 * t1 = sqrt(2 h0 / g), t(n+1) = t(n) + 2 e^n sqrt(2 g h0) / g.
 */
#include "fmu.h"

enum { VR_H = 1, VR_DER_H, VR_V, VR_DER_V, VR_G, VR_E, VR_V_MIN };

typedef struct {
    double h, v, g, e, v_min;
    bool resting;
} Ball;

static void reset(void *model) {
    Ball *m = model;
    m->h = 1.0;
    m->v = 0.0;
    m->g = 9.81;
    m->e = 0.7;
    m->v_min = 0.1;
    m->resting = false;
}

static double acceleration(const Ball *m) { return m->resting ? 0.0 : -m->g; }

static FmuStatus get_real(FmuInstance *fmu, const void *model, uint32_t vr, double *v) {
    const Ball *m = model;
    switch (vr) {
    case 0: *v = fmu_time(fmu); break;
    case VR_H: *v = m->h; break;
    case VR_DER_H: *v = m->v; break;
    case VR_V: *v = m->v; break;
    case VR_DER_V: *v = acceleration(m); break;
    case VR_G: *v = m->g; break;
    case VR_E: *v = m->e; break;
    case VR_V_MIN: *v = m->v_min; break;
    default:
        return fmu_log(fmu, FMU_ERROR, "bouncing_ball: no Real variable with value reference %u", vr);
    }
    return FMU_OK;
}

static FmuStatus set_real(FmuInstance *fmu, void *model, uint32_t vr, double v) {
    Ball *m = model;
    switch (vr) {
    case VR_H: if (fmu_fixed(fmu, "h")) return FMU_ERROR; m->h = v; return FMU_OK;
    case VR_V: if (fmu_fixed(fmu, "v")) return FMU_ERROR; m->v = v; return FMU_OK;
    case VR_G: if (fmu_fixed(fmu, "g")) return FMU_ERROR; m->g = v; return FMU_OK;
    case VR_E: if (fmu_fixed(fmu, "e")) return FMU_ERROR; m->e = v; return FMU_OK;
    case VR_V_MIN: if (fmu_fixed(fmu, "v_min")) return FMU_ERROR; m->v_min = v; return FMU_OK;
    default: return fmu_log(fmu, FMU_ERROR, "bouncing_ball: cannot set value reference %u", vr);
    }
}

static void get_states(const void *model, double x[]) {
    const Ball *m = model;
    x[0] = m->h;
    x[1] = m->v;
}

static void set_states(void *model, const double x[]) {
    Ball *m = model;
    m->h = x[0];
    m->v = x[1];
}

static void get_derivatives(const void *model, double dx[]) {
    const Ball *m = model;
    dx[0] = m->v;
    dx[1] = acceleration(m);
}

static void get_event_indicators(const void *model, double z[]) { z[0] = ((const Ball *)model)->h; }

static FmuStatus update_discrete(FmuInstance *fmu, void *model, FmuEventInfo *info) {
    (void)fmu;
    Ball *m = model;
    if (!m->resting && m->h <= 0.0 && m->v < 0.0) {
        m->h = 0.0;
        m->v = -m->e * m->v;
        if (m->v < m->v_min) {
            m->v = 0.0;
            m->resting = true;
        }
        info->values_changed = true;
    }
    return FMU_OK;
}

const FmuModel MODEL = {
    .identifier = "bouncing_ball",
    .size = sizeof(Ball),
    .model_exchange = true,
    .nx = 2,
    .reset = reset,
    .get_real = get_real,
    .set_real = set_real,
    .get_states = get_states,
    .set_states = set_states,
    .get_derivatives = get_derivatives,
    .nz = 1,
    .get_event_indicators = get_event_indicators,
    .update_discrete = update_discrete,
};
