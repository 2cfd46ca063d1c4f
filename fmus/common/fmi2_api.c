/* The FMI 2.0 API (Co-Simulation and Model Exchange) over a model of fmu.h.
 *
 * Every FMI 2.0 function is exported (fmpy resolves all of them); those the model's
 * interfaces do not cover return fmi2Error with a log message. Memory comes from
 * calloc/free, so the model descriptions declare canNotUseMemoryManagementFunctions.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "fmu_instance.h"

_Static_assert(sizeof(fmi2Integer) == sizeof(int32_t), "fmi2Integer is int32");
_Static_assert(sizeof(fmi2ValueReference) == sizeof(uint32_t), "value references are uint32");

#define FMU(c) ((FmuInstance *)(c))
#define STATUS(s) ((fmi2Status)(s))

/* The FMI 2.0 logger is variadic (a printf format): the finished message is the format,
 * with any '%' doubled, so that a logger that formats and one that prints both show it. */
static void log_fmi2(fmi2CallbackLogger logger, void *env, const char *name, fmi2Status status,
                 const char *category, const char *message) {
    char escaped[1024];
    size_t j = 0;
    for (size_t i = 0; message[i] && j + 2 < sizeof escaped; i++) {
        if (message[i] == '%') escaped[j++] = '%';
        escaped[j++] = message[i];
    }
    escaped[j] = '\0';
    logger(env, name, status, category, escaped);
}

static void emit2(FmuInstance *fmu, FmuStatus status, const char *category, const char *message) {
    log_fmi2((fmi2CallbackLogger)fmu->logger, fmu->environment, fmu->name, STATUS(status), category,
         message);
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    (void)nCategories;
    (void)categories;
    if (!c) return fmi2Error;
    FMU(c)->logging_on = loggingOn;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn) {
    (void)fmuResourceLocation;
    (void)visible;
    fmi2CallbackLogger logger = functions ? functions->logger : NULL;
    void *env = functions ? functions->componentEnvironment : NULL;
    const char *name = instanceName ? instanceName : MODEL.identifier;
    const char *problem = NULL;
    char text[256], message[512];
    if (fmuType == fmi2CoSimulation && !MODEL.co_simulation)
        problem = "is a Model Exchange FMU: it cannot be instantiated for Co-Simulation";
    else if (fmuType == fmi2ModelExchange && !MODEL.model_exchange)
        problem = "is a Co-Simulation FMU: it cannot be instantiated for Model Exchange";
    else if (!fmuGUID || strcmp(fmuGUID, MODEL_GUID) != 0) {
        snprintf(text, sizeof text, "expects the GUID %s, got %s", MODEL_GUID,
                 fmuGUID ? fmuGUID : "NULL");
        problem = text;
    }
    if (!problem) {
        FmuInstance *fmu = fmu_new(name, emit2, (void *)logger, env, loggingOn);
        if (fmu) return fmu;
        problem = "is out of memory";
    }
    if (logger) {
        snprintf(message, sizeof message, "%.200s %.256s", MODEL.identifier, problem);
        log_fmi2(logger, env, name, fmi2Error, "logStatusError", message);
    }
    return NULL;
}

void fmi2FreeInstance(fmi2Component c) { fmu_free(FMU(c)); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    FmuStatus s = fmu_allowed(FMU(c), "fmi2SetupExperiment", FMU_BIT(FMU_INSTANTIATED));
    if (s == FMU_OK) FMU(c)->time = startTime;
    return STATUS(s);
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    FmuStatus s = fmu_allowed(FMU(c), "fmi2EnterInitializationMode", FMU_BIT(FMU_INSTANTIATED));
    if (s == FMU_OK) FMU(c)->phase = FMU_INITIALIZATION;
    return STATUS(s);
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    FmuStatus s = fmu_allowed(FMU(c), "fmi2ExitInitializationMode", FMU_BIT(FMU_INITIALIZATION));
    return STATUS(s == FMU_OK ? fmu_initialize(FMU(c)) : s);
}

fmi2Status fmi2Terminate(fmi2Component c) {
    FmuStatus s = fmu_allowed(FMU(c), "fmi2Terminate", FMU_BIT(FMU_STEP));
    if (s == FMU_OK) FMU(c)->phase = FMU_TERMINATED;
    return STATUS(s);
}

fmi2Status fmi2Reset(fmi2Component c) {
    if (!c) return fmi2Error;
    fmu_reset(FMU(c));
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[]) {
    return STATUS(fmu_get_reals(FMU(c), vr, nvr, value));
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[]) {
    return STATUS(fmu_get_integers(FMU(c), vr, nvr, (int32_t *)value));
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[]) {
    FmuStatus worst = FMU_OK;
    for (size_t i = 0; i < nvr && worst <= FMU_WARNING; i++) { /* fmi2Boolean is an int */
        bool b = false;
        FmuStatus s = fmu_get_booleans(FMU(c), &vr[i], 1, &b);
        value[i] = b ? fmi2True : fmi2False;
        if (s > worst) worst = s;
    }
    return STATUS(worst);
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[]) {
    (void)vr;
    (void)value;
    return nvr == 0 ? fmi2OK : STATUS(fmu_unsupported(FMU(c), "fmi2GetString"));
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[]) {
    return STATUS(fmu_set_reals(FMU(c), vr, nvr, value));
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[]) {
    return STATUS(fmu_set_integers(FMU(c), vr, nvr, (const int32_t *)value));
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[]) {
    FmuStatus worst = FMU_OK;
    for (size_t i = 0; i < nvr && worst <= FMU_WARNING; i++) {
        bool b = value[i] != fmi2False;
        FmuStatus s = fmu_set_booleans(FMU(c), &vr[i], 1, &b);
        if (s > worst) worst = s;
    }
    return STATUS(worst);
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[]) {
    (void)vr;
    (void)value;
    return nvr == 0 ? fmi2OK : STATUS(fmu_unsupported(FMU(c), "fmi2SetString"));
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    if (!c) return fmi2Error;
    return STATUS(fmu_save(FMU(c), (FmuSavedState **)FMUstate));
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    if (!c) return fmi2Error;
    return STATUS(fmu_restore(FMU(c), (const FmuSavedState *)FMUstate));
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    if (!c) return fmi2Error;
    if (FMUstate) {
        fmu_free_state((FmuSavedState *)*FMUstate);
        *FMUstate = NULL;
    }
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    (void)FMUstate;
    if (!c || !size) return fmi2Error;
    *size = fmu_serialized_size();
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate,
                                 fmi2Byte serializedState[], size_t size) {
    if (!c) return fmi2Error;
    return STATUS(fmu_serialize(FMU(c), (const FmuSavedState *)FMUstate,
                                (unsigned char *)serializedState, size));
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[],
                                   size_t size, fmi2FMUstate *FMUstate) {
    if (!c) return fmi2Error;
    return STATUS(fmu_deserialize(FMU(c), (const unsigned char *)serializedState, size,
                                  (FmuSavedState **)FMUstate));
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[]) {
    (void)vUnknown_ref, (void)nUnknown, (void)vKnown_ref, (void)nKnown, (void)dvKnown;
    (void)dvUnknown;
    return STATUS(fmu_unsupported(FMU(c), "fmi2GetDirectionalDerivative"));
}

/* ---- Co-Simulation ---- */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[]) {
    FmuInstance *fmu = FMU(c);
    FmuStatus s = fmu_allowed(fmu, "fmi2SetRealInputDerivatives",
                              FMU_BIT(FMU_INSTANTIATED) | FMU_BIT(FMU_INITIALIZATION) |
                                  FMU_BIT(FMU_STEP));
    if (s != FMU_OK) return STATUS(s);
    if (!MODEL.set_input_derivative)
        return STATUS(fmu_unsupported(fmu, "fmi2SetRealInputDerivatives"));
    for (size_t i = 0; i < nvr && s <= FMU_WARNING; i++)
        s = MODEL.set_input_derivative(fmu, fmu->model, vr[i], order[i], value[i]);
    return STATUS(s);
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[],
                                        fmi2Real value[]) {
    (void)vr, (void)nvr, (void)order, (void)value;
    return STATUS(fmu_unsupported(FMU(c), "fmi2GetRealOutputDerivatives"));
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    (void)noSetFMUStatePriorToCurrentPoint;
    return STATUS(fmu_step(FMU(c), "fmi2DoStep", currentCommunicationPoint,
                           communicationStepSize));
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    return STATUS(fmu_unsupported(FMU(c), "fmi2CancelStep")); /* doStep is synchronous */
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)s, (void)value;
    return STATUS(fmu_unsupported(FMU(c), "fmi2GetStatus"));
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    if (!c || !value) return fmi2Error;
    if (s != fmi2LastSuccessfulTime) return STATUS(fmu_unsupported(FMU(c), "fmi2GetRealStatus"));
    *value = FMU(c)->last_successful_time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)s, (void)value;
    return STATUS(fmu_unsupported(FMU(c), "fmi2GetIntegerStatus"));
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    if (!c || !value) return fmi2Error;
    if (s != fmi2Terminated)
        return STATUS(fmu_unsupported(FMU(c), "fmi2GetBooleanStatus"));
    *value = FMU(c)->terminate_requested ? fmi2True : fmi2False;
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)s, (void)value;
    return STATUS(fmu_unsupported(FMU(c), "fmi2GetStringStatus"));
}

/* ---- Model Exchange ---- */

#define ME_ONLY(function)                                           \
    if (!c) return fmi2Error;                                       \
    if (!MODEL.model_exchange) return STATUS(fmu_unsupported(FMU(c), function));

fmi2Status fmi2EnterEventMode(fmi2Component c) {
    ME_ONLY("fmi2EnterEventMode")
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *info) {
    ME_ONLY("fmi2NewDiscreteStates")
    FmuEventInfo event = {false, false, false, false, 0.0};
    FmuStatus s = MODEL.update_discrete ? MODEL.update_discrete(FMU(c), FMU(c)->model, &event)
                                        : FMU_OK;
    if (event.terminate) fmu_request_termination(FMU(c));
    info->newDiscreteStatesNeeded = event.more;
    info->terminateSimulation = event.terminate;
    info->nominalsOfContinuousStatesChanged = fmi2False;
    info->valuesOfContinuousStatesChanged = event.values_changed;
    info->nextEventTimeDefined = event.next_time_defined;
    info->nextEventTime = event.next_time;
    return STATUS(s);
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {
    ME_ONLY("fmi2EnterContinuousTimeMode")
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c,
                                       fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode,
                                       fmi2Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint;
    ME_ONLY("fmi2CompletedIntegratorStep")
    *enterEventMode = fmi2False;
    *terminateSimulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) {
    ME_ONLY("fmi2SetTime")
    FMU(c)->time = time;
    return fmi2OK;
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    ME_ONLY("fmi2SetContinuousStates")
    if (nx != MODEL.nx) return STATUS(fmu_log(FMU(c), FMU_ERROR, "%s: %zu states, got %zu",
                                              MODEL.identifier, MODEL.nx, nx));
    if (nx > 0) MODEL.set_states(FMU(c)->model, x);
    return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx) {
    ME_ONLY("fmi2GetDerivatives")
    if (nx != MODEL.nx) return STATUS(fmu_log(FMU(c), FMU_ERROR, "%s: %zu states, got %zu",
                                              MODEL.identifier, MODEL.nx, nx));
    if (nx > 0) MODEL.get_derivatives(FMU(c)->model, derivatives);
    return fmi2OK;
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni) {
    ME_ONLY("fmi2GetEventIndicators")
    if (ni != MODEL.nz) return STATUS(fmu_log(FMU(c), FMU_ERROR, "%s: %zu event indicators, got %zu",
                                              MODEL.identifier, MODEL.nz, ni));
    if (ni > 0) MODEL.get_event_indicators(FMU(c)->model, eventIndicators);
    return fmi2OK;
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    ME_ONLY("fmi2GetContinuousStates")
    if (nx != MODEL.nx) return STATUS(fmu_log(FMU(c), FMU_ERROR, "%s: %zu states, got %zu",
                                              MODEL.identifier, MODEL.nx, nx));
    if (nx > 0) MODEL.get_states(FMU(c)->model, x);
    return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx) {
    ME_ONLY("fmi2GetNominalsOfContinuousStates")
    for (size_t i = 0; i < nx; i++) x_nominal[i] = 1.0;
    return fmi2OK;
}
