/* The FMI 3.0 Co-Simulation API over a model of fmu.h: the same model source as the
 * FMI 2.0 build, so both compute bit-identical values.
 *
 * Basic Co-Simulation (no event mode, no early return, no intermediate update, no clocks)
 * and Model Exchange (event mode, time and state events through the model's
 * update_discrete and event indicators); no Scheduled Execution (its functions are
 * exported, as fmpy resolves all of them, and return fmi3Error with a log message). FMI 3.0 has
 * no input derivatives (fmi2SetRealInputDerivatives was removed, with canInterpolateInputs),
 * so this build holds its inputs over a communication step.
 */
#include <stdio.h>
#include <string.h>

#include "fmi3Functions.h"
#include "fmu_instance.h"

#define FMU(i) ((FmuInstance *)(i))
#define STATUS(s) ((fmi3Status)(s))
#define UNSUPPORTED(i, function) STATUS(fmu_unsupported(FMU(i), function))
#define UNUSED(x) (void)(x)

static void emit3(FmuInstance *fmu, FmuStatus status, const char *category, const char *message) {
    ((fmi3LogMessageCallback)fmu->logger)(fmu->environment, STATUS(status), category, message);
}

static bool scalar_sizes(FmuInstance *fmu, const char *function, size_t nvr, size_t nValues) {
    if (nvr == nValues) return true;
    fmu_log(fmu, FMU_ERROR, "%s: %s: %zu values for %zu scalar variables", MODEL.identifier,
            function, nValues, nvr);
    return false;
}

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    UNUSED(nCategories), UNUSED(categories);
    if (!instance) return fmi3Error;
    FMU(instance)->logging_on = loggingOn;
    return fmi3OK;
}

static void refuse(fmi3LogMessageCallback log, fmi3InstanceEnvironment env, const char *what) {
    if (log) {
        char message[512]; /* longer than every `what` (256) and identifier */
        snprintf(message, sizeof message, "%.200s %.300s", MODEL.identifier, what);
        log(env, fmi3Error, "logStatusError", message);
    }
}

/* The instance, once the interface's own checks passed: the token checked, memory taken. */
static fmi3Instance instantiate(fmi3String instanceName, fmi3String instantiationToken,
                                fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
                                fmi3LogMessageCallback logMessage) {
    char text[256];
    if (!instantiationToken || strcmp(instantiationToken, MODEL_GUID) != 0) {
        snprintf(text, sizeof text, "expects the instantiation token %s, got %s", MODEL_GUID,
                 instantiationToken ? instantiationToken : "NULL");
        refuse(logMessage, instanceEnvironment, text);
        return NULL;
    }
    FmuInstance *fmu = fmu_new(instanceName ? instanceName : MODEL.identifier, emit3,
                               (void *)logMessage, instanceEnvironment, loggingOn);
    if (!fmu) refuse(logMessage, instanceEnvironment, "is out of memory");
    return fmu;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible,
                                          fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    UNUSED(resourcePath), UNUSED(visible);
    if (!MODEL.model_exchange) {
        refuse(logMessage, instanceEnvironment, "has no FMI 3.0 Model Exchange interface");
        return NULL;
    }
    return instantiate(instanceName, instantiationToken, loggingOn, instanceEnvironment,
                       logMessage);
}

fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
    fmi3Boolean earlyReturnAllowed, const fmi3ValueReference requiredIntermediateVariables[],
    size_t nRequiredIntermediateVariables, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3IntermediateUpdateCallback intermediateUpdate) {
    UNUSED(resourcePath), UNUSED(visible), UNUSED(earlyReturnAllowed);
    UNUSED(requiredIntermediateVariables), UNUSED(nRequiredIntermediateVariables);
    UNUSED(intermediateUpdate);
    if (!MODEL.co_simulation) {
        refuse(logMessage, instanceEnvironment, "has no Co-Simulation interface");
        return NULL;
    }
    if (eventModeUsed) {
        refuse(logMessage, instanceEnvironment, "has no event mode (hasEventMode=\"false\")");
        return NULL;
    }
    return instantiate(instanceName, instantiationToken, loggingOn, instanceEnvironment,
                       logMessage);
}

fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
    fmi3LockPreemptionCallback lockPreemption, fmi3UnlockPreemptionCallback unlockPreemption) {
    UNUSED(instanceName), UNUSED(instantiationToken), UNUSED(resourcePath), UNUSED(visible);
    UNUSED(loggingOn), UNUSED(clockUpdate), UNUSED(lockPreemption), UNUSED(unlockPreemption);
    refuse(logMessage, instanceEnvironment, "has no Scheduled Execution interface");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance) { fmu_free(FMU(instance)); }

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined,
                                       fmi3Float64 tolerance, fmi3Float64 startTime,
                                       fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    UNUSED(toleranceDefined), UNUSED(tolerance), UNUSED(stopTimeDefined), UNUSED(stopTime);
    FmuStatus s = fmu_allowed(FMU(instance), "fmi3EnterInitializationMode",
                              FMU_BIT(FMU_INSTANTIATED));
    if (s == FMU_OK) {
        FMU(instance)->time = startTime;
        FMU(instance)->phase = FMU_INITIALIZATION;
    }
    return STATUS(s);
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    FmuStatus s = fmu_allowed(FMU(instance), "fmi3ExitInitializationMode",
                              FMU_BIT(FMU_INITIALIZATION));
    return STATUS(s == FMU_OK ? fmu_initialize(FMU(instance)) : s); /* to Step Mode */
}

/* A Model Exchange function: an Error for a model without that interface. */
#define ME_ONLY(instance, function)                                      \
    if (!(instance)) return fmi3Error;                                   \
    if (!MODEL.model_exchange) return UNSUPPORTED(instance, function);

static bool state_count(FmuInstance *fmu, const char *function, size_t n, size_t expected) {
    if (n == expected) return true;
    fmu_log(fmu, FMU_ERROR, "%s: %s: %zu values, the model has %zu", MODEL.identifier, function,
            n, expected);
    return false;
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
    ME_ONLY(instance, "fmi3EnterEventMode")
    return fmi3OK;
}

fmi3Status fmi3Terminate(fmi3Instance instance) {
    FmuStatus s = fmu_allowed(FMU(instance), "fmi3Terminate", FMU_BIT(FMU_STEP));
    if (s == FMU_OK) FMU(instance)->phase = FMU_TERMINATED;
    return STATUS(s);
}

fmi3Status fmi3Reset(fmi3Instance instance) {
    if (!instance) return fmi3Error;
    fmu_reset(FMU(instance));
    return fmi3OK;
}

/* ---- variables: Float64, Int32 and Boolean; the other types have no variables ---- */

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Float64 values[], size_t nValues) {
    if (!scalar_sizes(FMU(instance), "fmi3GetFloat64", nValueReferences, nValues))
        return fmi3Error;
    return STATUS(fmu_get_reals(FMU(instance), valueReferences, nValueReferences, values));
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, const fmi3Float64 values[], size_t nValues) {
    if (!scalar_sizes(FMU(instance), "fmi3SetFloat64", nValueReferences, nValues))
        return fmi3Error;
    return STATUS(fmu_set_reals(FMU(instance), valueReferences, nValueReferences, values));
}

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, fmi3Int32 values[], size_t nValues) {
    if (!scalar_sizes(FMU(instance), "fmi3GetInt32", nValueReferences, nValues)) return fmi3Error;
    return STATUS(fmu_get_integers(FMU(instance), valueReferences, nValueReferences, values));
}

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, const fmi3Int32 values[], size_t nValues) {
    if (!scalar_sizes(FMU(instance), "fmi3SetInt32", nValueReferences, nValues)) return fmi3Error;
    return STATUS(fmu_set_integers(FMU(instance), valueReferences, nValueReferences, values));
}

fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Boolean values[], size_t nValues) {
    if (!scalar_sizes(FMU(instance), "fmi3GetBoolean", nValueReferences, nValues))
        return fmi3Error;
    return STATUS(fmu_get_booleans(FMU(instance), valueReferences, nValueReferences, values));
}

fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, const fmi3Boolean values[], size_t nValues) {
    if (!scalar_sizes(FMU(instance), "fmi3SetBoolean", nValueReferences, nValues))
        return fmi3Error;
    return STATUS(fmu_set_booleans(FMU(instance), valueReferences, nValueReferences, values));
}

/* A type without variables: nothing to get or set. */
#define NO_VARIABLES(function, type)                                                        \
    fmi3Status function(fmi3Instance instance, const fmi3ValueReference valueReferences[], \
                        size_t nValueReferences, type values[], size_t nValues) {          \
        UNUSED(valueReferences), UNUSED(values), UNUSED(nValues);                          \
        return nValueReferences == 0 ? fmi3OK : UNSUPPORTED(instance, #function);          \
    }

NO_VARIABLES(fmi3GetFloat32, fmi3Float32)
NO_VARIABLES(fmi3GetInt8, fmi3Int8)
NO_VARIABLES(fmi3GetUInt8, fmi3UInt8)
NO_VARIABLES(fmi3GetInt16, fmi3Int16)
NO_VARIABLES(fmi3GetUInt16, fmi3UInt16)
NO_VARIABLES(fmi3GetUInt32, fmi3UInt32)
NO_VARIABLES(fmi3GetInt64, fmi3Int64)
NO_VARIABLES(fmi3GetUInt64, fmi3UInt64)
NO_VARIABLES(fmi3GetString, fmi3String)
NO_VARIABLES(fmi3SetFloat32, const fmi3Float32)
NO_VARIABLES(fmi3SetInt8, const fmi3Int8)
NO_VARIABLES(fmi3SetUInt8, const fmi3UInt8)
NO_VARIABLES(fmi3SetInt16, const fmi3Int16)
NO_VARIABLES(fmi3SetUInt16, const fmi3UInt16)
NO_VARIABLES(fmi3SetUInt32, const fmi3UInt32)
NO_VARIABLES(fmi3SetInt64, const fmi3Int64)
NO_VARIABLES(fmi3SetUInt64, const fmi3UInt64)
NO_VARIABLES(fmi3SetString, const fmi3String)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                         size_t nValueReferences, size_t valueSizes[], fmi3Binary values[],
                         size_t nValues) {
    UNUSED(valueReferences), UNUSED(valueSizes), UNUSED(values), UNUSED(nValues);
    return nValueReferences == 0 ? fmi3OK : UNSUPPORTED(instance, "fmi3GetBinary");
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                         size_t nValueReferences, const size_t valueSizes[],
                         const fmi3Binary values[], size_t nValues) {
    UNUSED(valueReferences), UNUSED(valueSizes), UNUSED(values), UNUSED(nValues);
    return nValueReferences == 0 ? fmi3OK : UNSUPPORTED(instance, "fmi3SetBinary");
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, fmi3Clock values[]) {
    UNUSED(valueReferences), UNUSED(values);
    return nValueReferences == 0 ? fmi3OK : UNSUPPORTED(instance, "fmi3GetClock");
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, const fmi3Clock values[]) {
    UNUSED(valueReferences), UNUSED(values);
    return nValueReferences == 0 ? fmi3OK : UNSUPPORTED(instance, "fmi3SetClock");
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance,
                                               fmi3ValueReference valueReference,
                                               size_t *nDependencies) {
    UNUSED(valueReference), UNUSED(nDependencies);
    return UNSUPPORTED(instance, "fmi3GetNumberOfVariableDependencies");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[],
                                       fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[],
                                       fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies) {
    UNUSED(dependent), UNUSED(elementIndicesOfDependent), UNUSED(independents);
    UNUSED(elementIndicesOfIndependents), UNUSED(dependencyKinds), UNUSED(nDependencies);
    return UNSUPPORTED(instance, "fmi3GetVariableDependencies");
}

/* ---- FMU states ---- */

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    if (!instance) return fmi3Error;
    return STATUS(fmu_save(FMU(instance), (FmuSavedState **)FMUState));
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    if (!instance) return fmi3Error;
    return STATUS(fmu_restore(FMU(instance), (const FmuSavedState *)FMUState));
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    if (!instance) return fmi3Error;
    if (FMUState) {
        fmu_free_state((FmuSavedState *)*FMUState);
        *FMUState = NULL;
    }
    return fmi3OK;
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState,
                                      size_t *size) {
    UNUSED(FMUState);
    if (!instance || !size) return fmi3Error;
    *size = fmu_serialized_size();
    return fmi3OK;
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState,
                                 fmi3Byte serializedState[], size_t size) {
    if (!instance) return fmi3Error;
    return STATUS(fmu_serialize(FMU(instance), (const FmuSavedState *)FMUState, serializedState,
                                size));
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[],
                                   size_t size, fmi3FMUState *FMUState) {
    if (!instance) return fmi3Error;
    return STATUS(fmu_deserialize(FMU(instance), serializedState, size,
                                  (FmuSavedState **)FMUState));
}

/* ---- partial derivatives, configuration, clocks, discrete states: not provided ---- */

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                        size_t nUnknowns, const fmi3ValueReference knowns[],
                                        size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
                                        fmi3Float64 sensitivity[], size_t nSensitivity) {
    UNUSED(unknowns), UNUSED(nUnknowns), UNUSED(knowns), UNUSED(nKnowns), UNUSED(seed);
    UNUSED(nSeed), UNUSED(sensitivity), UNUSED(nSensitivity);
    return UNSUPPORTED(instance, "fmi3GetDirectionalDerivative");
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                    size_t nUnknowns, const fmi3ValueReference knowns[],
                                    size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
                                    fmi3Float64 sensitivity[], size_t nSensitivity) {
    UNUSED(unknowns), UNUSED(nUnknowns), UNUSED(knowns), UNUSED(nKnowns), UNUSED(seed);
    UNUSED(nSeed), UNUSED(sensitivity), UNUSED(nSensitivity);
    return UNSUPPORTED(instance, "fmi3GetAdjointDerivative");
}

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) {
    return UNSUPPORTED(instance, "fmi3EnterConfigurationMode");
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) {
    return UNSUPPORTED(instance, "fmi3ExitConfigurationMode");
}

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[],
                                  size_t nvr, fmi3Float64 intervals[],
                                  fmi3IntervalQualifier qualifiers[]) {
    UNUSED(vr), UNUSED(nvr), UNUSED(intervals), UNUSED(qualifiers);
    return UNSUPPORTED(instance, "fmi3GetIntervalDecimal");
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[],
                                   size_t nvr, fmi3UInt64 counters[], fmi3UInt64 resolutions[],
                                   fmi3IntervalQualifier qualifiers[]) {
    UNUSED(vr), UNUSED(nvr), UNUSED(counters), UNUSED(resolutions), UNUSED(qualifiers);
    return UNSUPPORTED(instance, "fmi3GetIntervalFraction");
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                               fmi3Float64 shifts[]) {
    UNUSED(vr), UNUSED(nvr), UNUSED(shifts);
    return UNSUPPORTED(instance, "fmi3GetShiftDecimal");
}

fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                fmi3UInt64 counters[], fmi3UInt64 resolutions[]) {
    UNUSED(vr), UNUSED(nvr), UNUSED(counters), UNUSED(resolutions);
    return UNSUPPORTED(instance, "fmi3GetShiftFraction");
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[],
                                  size_t nvr, const fmi3Float64 intervals[]) {
    UNUSED(vr), UNUSED(nvr), UNUSED(intervals);
    return UNSUPPORTED(instance, "fmi3SetIntervalDecimal");
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[],
                                   size_t nvr, const fmi3UInt64 counters[],
                                   const fmi3UInt64 resolutions[]) {
    UNUSED(vr), UNUSED(nvr), UNUSED(counters), UNUSED(resolutions);
    return UNSUPPORTED(instance, "fmi3SetIntervalFraction");
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                               const fmi3Float64 shifts[]) {
    UNUSED(vr), UNUSED(nvr), UNUSED(shifts);
    return UNSUPPORTED(instance, "fmi3SetShiftDecimal");
}

fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    UNUSED(vr), UNUSED(nvr), UNUSED(counters), UNUSED(resolutions);
    return UNSUPPORTED(instance, "fmi3SetShiftFraction");
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) {
    return UNSUPPORTED(instance, "fmi3EvaluateDiscreteStates");
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation,
                                    fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged,
                                    fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime) {
    ME_ONLY(instance, "fmi3UpdateDiscreteStates")
    FmuEventInfo event = {false, false, false, false, 0.0};
    FmuStatus s = MODEL.update_discrete
                      ? MODEL.update_discrete(FMU(instance), FMU(instance)->model, &event)
                      : FMU_OK;
    if (event.terminate) fmu_request_termination(FMU(instance));
    *discreteStatesNeedUpdate = event.more;
    *terminateSimulation = event.terminate;
    *nominalsOfContinuousStatesChanged = fmi3False;
    *valuesOfContinuousStatesChanged = event.values_changed;
    *nextEventTimeDefined = event.next_time_defined;
    *nextEventTime = event.next_time;
    return STATUS(s);
}

/* ---- Model Exchange ---- */

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) {
    ME_ONLY(instance, "fmi3EnterContinuousTimeMode")
    return fmi3OK;
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance,
                                       fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode,
                                       fmi3Boolean *terminateSimulation) {
    UNUSED(noSetFMUStatePriorToCurrentPoint);
    ME_ONLY(instance, "fmi3CompletedIntegratorStep")
    *enterEventMode = fmi3False;
    *terminateSimulation = FMU(instance)->terminate_requested;
    return fmi3OK;
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
    ME_ONLY(instance, "fmi3SetTime")
    FMU(instance)->time = time;
    return fmi3OK;
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates) {
    ME_ONLY(instance, "fmi3SetContinuousStates")
    if (!state_count(FMU(instance), "fmi3SetContinuousStates", nContinuousStates, MODEL.nx))
        return fmi3Error;
    if (MODEL.nx > 0) MODEL.set_states(FMU(instance)->model, continuousStates);
    return fmi3OK;
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                             size_t nContinuousStates) {
    ME_ONLY(instance, "fmi3GetContinuousStateDerivatives")
    if (!state_count(FMU(instance), "fmi3GetContinuousStateDerivatives", nContinuousStates,
                     MODEL.nx))
        return fmi3Error;
    if (MODEL.nx > 0) MODEL.get_derivatives(FMU(instance)->model, derivatives);
    return fmi3OK;
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[],
                                  size_t nEventIndicators) {
    ME_ONLY(instance, "fmi3GetEventIndicators")
    if (!state_count(FMU(instance), "fmi3GetEventIndicators", nEventIndicators, MODEL.nz))
        return fmi3Error;
    if (MODEL.nz > 0) MODEL.get_event_indicators(FMU(instance)->model, eventIndicators);
    return fmi3OK;
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[],
                                   size_t nContinuousStates) {
    ME_ONLY(instance, "fmi3GetContinuousStates")
    if (!state_count(FMU(instance), "fmi3GetContinuousStates", nContinuousStates, MODEL.nx))
        return fmi3Error;
    if (MODEL.nx > 0) MODEL.get_states(FMU(instance)->model, continuousStates);
    return fmi3OK;
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[],
                                             size_t nContinuousStates) {
    ME_ONLY(instance, "fmi3GetNominalsOfContinuousStates")
    for (size_t i = 0; i < nContinuousStates; i++) nominals[i] = 1.0;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators) {
    ME_ONLY(instance, "fmi3GetNumberOfEventIndicators")
    *nEventIndicators = MODEL.nz;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates) {
    ME_ONLY(instance, "fmi3GetNumberOfContinuousStates")
    *nContinuousStates = MODEL.nx;
    return fmi3OK;
}

/* ---- Co-Simulation ---- */

fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    return UNSUPPORTED(instance, "fmi3EnterStepMode (no event mode)");
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance,
                                    const fmi3ValueReference valueReferences[],
                                    size_t nValueReferences, const fmi3Int32 orders[],
                                    fmi3Float64 values[], size_t nValues) {
    UNUSED(valueReferences), UNUSED(nValueReferences), UNUSED(orders), UNUSED(values);
    UNUSED(nValues);
    return UNSUPPORTED(instance, "fmi3GetOutputDerivatives");
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                      fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    UNUSED(noSetFMUStatePriorToCurrentPoint);
    FmuStatus s = fmu_step(FMU(instance), "fmi3DoStep", currentCommunicationPoint,
                           communicationStepSize);
    if (instance) {
        if (eventHandlingNeeded) *eventHandlingNeeded = fmi3False;
        if (terminateSimulation) *terminateSimulation = FMU(instance)->terminate_requested;
        if (earlyReturn) *earlyReturn = fmi3False;
        if (lastSuccessfulTime) *lastSuccessfulTime = FMU(instance)->last_successful_time;
    }
    return STATUS(s);
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime) {
    UNUSED(clockReference), UNUSED(activationTime);
    return UNSUPPORTED(instance, "fmi3ActivateModelPartition");
}
