/* hostile: an FMU that misbehaves on purpose, for the supervision tests.
 *
 *     x' = u,  y = x   (exact for inputs held over the step: x += u h)
 *
 * From a communication point t >= t_fail, fmi2DoStep does what `mode` says (when the
 * parameter `mode` is 0, the input `trigger`, rounded, chooses: a sweep over a Constant
 * feeding it makes some runs misbehave and others not):
 *   0 nothing (a well-behaved integrator), 1 dereferences NULL (SIGSEGV), 2 calls abort()
 *   (SIGABRT), 3 calls exit(0) (the process ends "successfully" mid-run), 4 never returns
 *   (a hang: sleeps in a loop).
 * In the set-up: mode 5 hangs in fmi2ExitInitializationMode, mode 6 dereferences NULL
 * there; the environment variable HOSTILE_INSTANTIATE=K (1..4) makes fmi2Instantiate (and
 * fmi2Reset) do what mode K does (a parameter is set only after instantiation).
 * Never shipped: built only by the tests (tests/fmu/hostile/).
 */
#define _POSIX_C_SOURCE 200809L /* nanosleep under -std=c99 */
#include <math.h>
#include <stdlib.h>
#include <time.h>

#include "fmu.h"

enum { VR_U = 1, VR_Y, VR_T_FAIL, VR_MODE, VR_TRIGGER };

typedef struct {
    double u, x, t_fail, trigger;
    int32_t mode;
} Hostile;

static void misbehave(int32_t mode);

static void reset(void *model) {
    Hostile *m = model;
    const char *at_instantiate = getenv("HOSTILE_INSTANTIATE");
    m->t_fail = 0.5;
    m->mode = 0;
    if (at_instantiate)
        misbehave((int32_t)atoi(at_instantiate));
}

static void misbehave(int32_t mode) {
    volatile int *nowhere = NULL;
    struct timespec nap = {0, 10000000}; /* 10 ms */
    switch (mode) {
    case 1: *nowhere = 1; break;
    case 2: abort();
    case 3: exit(0);
    case 4:
    case 5:
        for (;;) nanosleep(&nap, NULL);
    case 6: *nowhere = 1; break;
    default: break;
    }
}

static FmuStatus initialize(FmuInstance *fmu, void *model) {
    const Hostile *m = model;
    (void)fmu;
    if (m->mode == 5 || m->mode == 6)
        misbehave(m->mode);
    return FMU_OK;
}

static FmuStatus do_step(FmuInstance *fmu, void *model, double t, double h) {
    Hostile *m = model;
    (void)fmu;
    int32_t mode = m->mode != 0 ? m->mode : (int32_t)lround(m->trigger);
    if (t >= m->t_fail - 1e-9 * h && mode <= 4)
        misbehave(mode);
    m->x += m->u * h;
    return FMU_OK;
}

static FmuStatus get_real(FmuInstance *fmu, const void *model, uint32_t vr, double *v) {
    const Hostile *m = model;
    switch (vr) {
    case 0: *v = fmu_time(fmu); break;
    case VR_U: *v = m->u; break;
    case VR_Y: *v = m->x; break;
    case VR_T_FAIL: *v = m->t_fail; break;
    case VR_TRIGGER: *v = m->trigger; break;
    default: return fmu_log(fmu, FMU_ERROR, "hostile: no Real variable with value reference %u", vr);
    }
    return FMU_OK;
}

static FmuStatus set_real(FmuInstance *fmu, void *model, uint32_t vr, double v) {
    Hostile *m = model;
    if (vr == VR_U) m->u = v;
    else if (vr == VR_TRIGGER) m->trigger = v;
    else if (vr == VR_T_FAIL) m->t_fail = v;
    else return fmu_log(fmu, FMU_ERROR, "hostile: cannot set value reference %u", vr);
    return FMU_OK;
}

static FmuStatus get_integer(FmuInstance *fmu, const void *model, uint32_t vr, int32_t *v) {
    if (vr != VR_MODE)
        return fmu_log(fmu, FMU_ERROR, "hostile: no Integer variable with value reference %u", vr);
    *v = ((const Hostile *)model)->mode;
    return FMU_OK;
}

static FmuStatus set_integer(FmuInstance *fmu, void *model, uint32_t vr, int32_t v) {
    if (vr != VR_MODE)
        return fmu_log(fmu, FMU_ERROR, "hostile: no Integer variable with value reference %u", vr);
    if (v < 0 || v > 6)
        return fmu_log(fmu, FMU_ERROR, "hostile: mode must be 0..6, got %d", (int)v);
    ((Hostile *)model)->mode = v;
    return FMU_OK;
}

const FmuModel MODEL = {
    .identifier = "hostile",
    .size = sizeof(Hostile),
    .co_simulation = true,
    .reset = reset,
    .get_real = get_real,
    .set_real = set_real,
    .get_integer = get_integer,
    .set_integer = set_integer,
    .initialize = initialize,
    .do_step = do_step,
};
