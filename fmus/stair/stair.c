/* stair: a counter stepped by time events, Model Exchange only (no continuous states).
 *
 *     counter = 1 on [0, 1), and counter + 1 at each time event t = 1, 2, ...
 *
 * Each event update schedules the next event one period later; counter(t) = floor(t) + 1
 * when the importer handles each event at exactly its time. At counter = stop it asks
 * to terminate the simulation (stop = 0: never).
 */
#include "fmu.h"

enum { VR_COUNTER = 1, VR_PERIOD, VR_STOP };

typedef struct {
    int32_t counter, stop;
    double period, next;
} Stair;

static void reset(void *model) {
    Stair *m = model;
    m->counter = 1;
    m->stop = 0;
    m->period = 1.0;
    m->next = 1.0;
}

static FmuStatus get_real(FmuInstance *fmu, const void *model, uint32_t vr, double *v) {
    const Stair *m = model;
    switch (vr) {
    case 0: *v = fmu_time(fmu); break;
    case VR_PERIOD: *v = m->period; break;
    default: return fmu_log(fmu, FMU_ERROR, "stair: no Real variable with value reference %u", vr);
    }
    return FMU_OK;
}

static FmuStatus set_real(FmuInstance *fmu, void *model, uint32_t vr, double v) {
    Stair *m = model;
    if (vr != VR_PERIOD) return fmu_log(fmu, FMU_ERROR, "stair: cannot set value reference %u", vr);
    if (fmu_fixed(fmu, "period")) return FMU_ERROR;
    if (!(v > 0)) return fmu_log(fmu, FMU_ERROR, "stair: period must be > 0, got %g", v);
    m->period = v;
    m->next = v;
    return FMU_OK;
}

static FmuStatus get_integer(FmuInstance *fmu, const void *model, uint32_t vr, int32_t *v) {
    const Stair *m = model;
    switch (vr) {
    case VR_COUNTER: *v = m->counter; break;
    case VR_STOP: *v = m->stop; break;
    default: return fmu_log(fmu, FMU_ERROR, "stair: no Integer variable with value reference %u", vr);
    }
    return FMU_OK;
}

static FmuStatus set_integer(FmuInstance *fmu, void *model, uint32_t vr, int32_t v) {
    Stair *m = model;
    if (vr != VR_STOP) return fmu_log(fmu, FMU_ERROR, "stair: cannot set value reference %u", vr);
    if (fmu_fixed(fmu, "stop")) return FMU_ERROR;
    m->stop = v;
    return FMU_OK;
}

static FmuStatus update_discrete(FmuInstance *fmu, void *model, FmuEventInfo *info) {
    Stair *m = model;
    if (fmu_time(fmu) >= m->next) { /* the time event (exact: the importer set this time) */
        m->counter += 1;
        m->next += m->period;
    }
    info->next_time_defined = true;
    info->next_time = m->next;
    info->terminate = m->stop > 0 && m->counter >= m->stop;
    return FMU_OK;
}

const FmuModel MODEL = {
    .identifier = "stair",
    .size = sizeof(Stair),
    .model_exchange = true,
    .nx = 0,
    .reset = reset,
    .get_real = get_real,
    .set_real = set_real,
    .get_integer = get_integer,
    .set_integer = set_integer,
    .update_discrete = update_discrete,
};
