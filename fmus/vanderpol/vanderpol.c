/* vanderpol: the Van der Pol oscillator, Model Exchange only.
 *
 *     x0' = x1,  x1' = mu (1 - x0^2) x1 - x0,  x0(0) = 2, x1(0) = 0, mu = 1
 */
#include "fmu.h"

enum { VR_X0 = 1, VR_DER_X0, VR_X1, VR_DER_X1, VR_MU };

typedef struct {
    double x0, x1, mu;
} VanDerPol;

static void reset(void *model) {
    VanDerPol *m = model;
    m->x0 = 2.0;
    m->x1 = 0.0;
    m->mu = 1.0;
}

static void get_derivatives(const void *model, double dx[]) {
    const VanDerPol *m = model;
    dx[0] = m->x1;
    dx[1] = m->mu * (1.0 - m->x0 * m->x0) * m->x1 - m->x0;
}

static FmuStatus get_real(FmuInstance *fmu, const void *model, uint32_t vr, double *v) {
    const VanDerPol *m = model;
    double dx[2];
    get_derivatives(model, dx);
    switch (vr) {
    case 0: *v = fmu_time(fmu); break;
    case VR_X0: *v = m->x0; break;
    case VR_DER_X0: *v = dx[0]; break;
    case VR_X1: *v = m->x1; break;
    case VR_DER_X1: *v = dx[1]; break;
    case VR_MU: *v = m->mu; break;
    default: return fmu_log(fmu, FMU_ERROR, "vanderpol: no Real variable with value reference %u", vr);
    }
    return FMU_OK;
}

static FmuStatus set_real(FmuInstance *fmu, void *model, uint32_t vr, double v) {
    VanDerPol *m = model;
    switch (vr) {
    case VR_X0: if (fmu_fixed(fmu, "x0")) return FMU_ERROR; m->x0 = v; return FMU_OK;
    case VR_X1: if (fmu_fixed(fmu, "x1")) return FMU_ERROR; m->x1 = v; return FMU_OK;
    case VR_MU: if (fmu_fixed(fmu, "mu")) return FMU_ERROR; m->mu = v; return FMU_OK;
    default: return fmu_log(fmu, FMU_ERROR, "vanderpol: cannot set value reference %u", vr);
    }
}

static void get_states(const void *model, double x[]) {
    const VanDerPol *m = model;
    x[0] = m->x0;
    x[1] = m->x1;
}

static void set_states(void *model, const double x[]) {
    VanDerPol *m = model;
    m->x0 = x[0];
    m->x1 = x[1];
}

const FmuModel MODEL = {
    .identifier = "vanderpol",
    .size = sizeof(VanDerPol),
    .model_exchange = true,
    .nx = 2,
    .reset = reset,
    .get_real = get_real,
    .set_real = set_real,
    .get_states = get_states,
    .set_states = set_states,
    .get_derivatives = get_derivatives,
};
