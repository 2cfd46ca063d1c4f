/* dahlquist: Dahlquist's test equation, Co-Simulation and Model Exchange.
 *
 *     x' = -k x,  x(0) = x0,  so  x(t) = x0 exp(-k t)
 *
 * The Co-Simulation step is the closed form over the step (exact); the Model Exchange
 * interface gives x' to the importer's integrator. No inputs, no events.
 */
#include <math.h>

#include "fmu.h"

enum { VR_X = 1, VR_DER_X, VR_K };

typedef struct {
    double x, k;
} Dahlquist;

static void reset(void *model) {
    Dahlquist *m = model;
    m->x = 1.0;
    m->k = 1.0;
}

static FmuStatus get_real(FmuInstance *fmu, const void *model, uint32_t vr, double *v) {
    const Dahlquist *m = model;
    switch (vr) {
    case 0: *v = fmu_time(fmu); break;
    case VR_X: *v = m->x; break;
    case VR_DER_X: *v = -m->k * m->x; break;
    case VR_K: *v = m->k; break;
    default: return fmu_log(fmu, FMU_ERROR, "dahlquist: no Real variable with value reference %u", vr);
    }
    return FMU_OK;
}

static FmuStatus set_real(FmuInstance *fmu, void *model, uint32_t vr, double v) {
    Dahlquist *m = model;
    switch (vr) {
    case VR_X: if (fmu_fixed(fmu, "x")) return FMU_ERROR; m->x = v; return FMU_OK;
    case VR_K: if (fmu_fixed(fmu, "k")) return FMU_ERROR; m->k = v; return FMU_OK;
    default: return fmu_log(fmu, FMU_ERROR, "dahlquist: cannot set value reference %u", vr);
    }
}

static FmuStatus do_step(FmuInstance *fmu, void *model, double t, double h) {
    (void)fmu, (void)t;
    Dahlquist *m = model;
    m->x *= exp(-m->k * h);
    return FMU_OK;
}

static void get_states(const void *model, double x[]) { x[0] = ((const Dahlquist *)model)->x; }

static void set_states(void *model, const double x[]) { ((Dahlquist *)model)->x = x[0]; }

static void get_derivatives(const void *model, double dx[]) {
    const Dahlquist *m = model;
    dx[0] = -m->k * m->x;
}

const FmuModel MODEL = {
    .identifier = "dahlquist",
    .size = sizeof(Dahlquist),
    .co_simulation = true,
    .model_exchange = true,
    .nx = 1,
    .reset = reset,
    .get_real = get_real,
    .set_real = set_real,
    .do_step = do_step,
    .get_states = get_states,
    .set_states = set_states,
    .get_derivatives = get_derivatives,
};
