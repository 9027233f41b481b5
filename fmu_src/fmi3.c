/* FMI 3.0 Co-Simulation and Model Exchange: a thin layer over the instance core (fmu_core.c), the
 * same as fmi2.c in FMI 3.0 terms.  Float64 variables are the core's reals, Int32 its integers; the
 * independent variable `time` (VR_TIME) reads the instance's time.  Not provided (an error with a log
 * line): Scheduled Execution, event mode in Co-Simulation, early return, clocks, configuration mode,
 * output derivatives, per-element dependencies (the ModelStructure lists the dependencies). */
#include <stdio.h>
#include <string.h>

#include "fmi3Functions.h"
#include "fmu_core.h"

typedef char check_int32[(sizeof(fmi3Int32) == sizeof(int)) ? 1 : -1];

static const char *const STATE_NAMES[8] = {"instantiated", "initialization mode", "step mode", "step failed",
                                           "terminated", "error", "event mode", "continuous-time mode"};

static void layer_log(const FmuInstance *c, FmuStatus status, const char *category, const char *message) {
    fmi3LogMessageCallback logger = (fmi3LogMessageCallback)c->layer_logger;
    if (logger) logger(c->layer_env, (fmi3Status)status, category, message);
}

#define ST_GET (ST_INIT_MODE | ST_INITIALIZED | ST_ME | ST_TERMINATED | ST_ERROR)
#define ST_SET (ST_INSTANTIATED | ST_INIT_MODE | ST_STEP_COMPLETE | ST_ME)
#define ST_STATE_OPS (ST_INSTANTIATED | ST_INIT_MODE | ST_INITIALIZED | ST_ME | ST_TERMINATED | ST_ERROR)

#define CHECK(fn, allowed)                          \
    FmuInstance *c = fmu_check(instance, fn, allowed); \
    if (!c) return fmi3Error

static int bad_count(const FmuInstance *c, const char *fn, size_t nvr, size_t nValues) {
    if (nValues == nvr) return 0;
    FMU_ERR(c, "%s: nValues = %zu but %zu value references are given (every variable is a scalar)", fn, nValues, nvr);
    return 1;
}

static fmi3Status not_provided(const FmuInstance *c, const char *fn, const char *why) {
    FMU_ERR(c, "%s: not provided (%s)", fn, why);
    return fmi3Error;
}

/* ---- instantiation ------------------------------------------------------------------------- */

static fmi3Instance instantiate(const char *fn, fmi3String instanceName, fmi3String instantiationToken,
                                fmi3String resourcePath, int is_me, fmi3InstanceEnvironment env,
                                fmi3LogMessageCallback logger) {
    char buf[512];
    if (!instanceName || !instanceName[0]) {
        snprintf(buf, sizeof buf, "%s: instanceName is NULL or empty", fn);
        if (logger) logger(env, fmi3Error, "logStatusError", buf);
        return NULL;
    }
    if (is_me && N_STATES == 0) {
        snprintf(buf, sizeof buf, "%s: this FMU has no Model Exchange", fn);
        if (logger) logger(env, fmi3Error, "logStatusError", buf);
        return NULL;
    }
    if (!instantiationToken) {
        snprintf(buf, sizeof buf, "%s: instantiationToken is NULL", fn);
        if (logger) logger(env, fmi3Error, "logStatusError", buf);
        return NULL;
    }
    const int exported = strcmp(instantiationToken, MODEL_GUID) != 0;   /* tailsitter-fmu export: fmu_start.c */
    FmuInstance *c = fmu_create(instanceName, "fmi3", is_me, layer_log, (FmuAnyFn)logger, env, NULL, NULL, STATE_NAMES);
    if (!c) {
        snprintf(buf, sizeof buf, "%s: out of memory", fn);
        if (logger) logger(env, fmi3Error, "logStatusError", buf);
        return NULL;
    }
    c->has_time_variable = 1;
    /* FMI 3: a native path, or NULL */
    if ((exported && fmu_load_start_values(c, fn, resourcePath, instantiationToken) != FMU_OK) ||
        fmu_load_resources(c, fn, resourcePath) != FMU_OK) {
        fmu_free(c);
        return NULL;
    }
    return c;
}

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    CHECK("fmi3SetDebugLogging", ST_ANY);
    return (fmi3Status)fmu_set_debug_logging(c, "fmi3SetDebugLogging", loggingOn, nCategories, categories);
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    (void)visible;
    (void)loggingOn; /* warnings and errors are always on; logCalls via fmi3SetDebugLogging */
    return instantiate("fmi3InstantiateModelExchange", instanceName, instantiationToken, resourcePath, 1,
                       instanceEnvironment, logMessage);
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
    (void)visible; (void)loggingOn; (void)requiredIntermediateVariables; (void)nRequiredIntermediateVariables;
    (void)intermediateUpdate;
    (void)earlyReturnAllowed;   /* allowed, never used: fmi3DoStep always completes its step */
    if (eventModeUsed) {
        if (logMessage)
            logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                       "fmi3InstantiateCoSimulation: eventModeUsed = true, but the FMU has no event mode "
                       "in Co-Simulation (hasEventMode=\"false\")");
        return NULL;
    }
    return instantiate("fmi3InstantiateCoSimulation", instanceName, instantiationToken, resourcePath, 0,
                       instanceEnvironment, logMessage);
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    if (logMessage)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   "fmi3InstantiateScheduledExecution: the FMU provides Co-Simulation and Model Exchange only");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance) { fmu_free((FmuInstance *)instance); }

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    CHECK("fmi3EnterInitializationMode", ST_INSTANTIATED);
    (void)stopTimeDefined; /* the model has no end: any stop time, or none, is fine */
    (void)stopTime;
    if (fmu_setup_experiment(c, "fmi3EnterInitializationMode", toleranceDefined, tolerance, startTime) != FMU_OK)
        return fmi3Error;
    return (fmi3Status)fmu_enter_initialization(c);
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    CHECK("fmi3ExitInitializationMode", ST_INIT_MODE);
    return (fmi3Status)fmu_exit_initialization(c, "fmi3ExitInitializationMode");
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
    CHECK("fmi3EnterEventMode", ST_EVENT_MODE | ST_CONT_MODE);
    c->state = ST_EVENT_MODE;
    return fmi3OK;
}

fmi3Status fmi3Terminate(fmi3Instance instance) {
    CHECK("fmi3Terminate", ST_INIT_MODE | ST_INITIALIZED | ST_ME | ST_ERROR);
    return (fmi3Status)fmu_terminate(c);
}

fmi3Status fmi3Reset(fmi3Instance instance) {
    CHECK("fmi3Reset", ST_ANY);
    return (fmi3Status)fmu_reset(c);
}

/* ---- get / set ----------------------------------------------------------------------------- */

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                          fmi3Float64 values[], size_t nValues) {
    CHECK("fmi3GetFloat64", ST_GET);
    if (bad_count(c, "fmi3GetFloat64", nValueReferences, nValues)) return fmi3Error;
    return (fmi3Status)fmu_get_real(c, "fmi3GetFloat64", valueReferences, nValueReferences, values);
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                          const fmi3Float64 values[], size_t nValues) {
    CHECK("fmi3SetFloat64", ST_SET);
    if (bad_count(c, "fmi3SetFloat64", nValueReferences, nValues)) return fmi3Error;
    return (fmi3Status)fmu_set_real(c, "fmi3SetFloat64", valueReferences, nValueReferences, values);
}

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        fmi3Int32 values[], size_t nValues) {
    CHECK("fmi3GetInt32", ST_GET);
    if (bad_count(c, "fmi3GetInt32", nValueReferences, nValues)) return fmi3Error;
    return (fmi3Status)fmu_get_integer(c, "fmi3GetInt32", valueReferences, nValueReferences, (int *)values);
}

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        const fmi3Int32 values[], size_t nValues) {
    CHECK("fmi3SetInt32", ST_SET);
    if (bad_count(c, "fmi3SetInt32", nValueReferences, nValues)) return fmi3Error;
    return (fmi3Status)fmu_set_integer(c, "fmi3SetInt32", valueReferences, nValueReferences, (const int *)values);
}

/* The types the model has no variable of. */
#define NO_VARIABLES(T, CT)                                                                                     \
    fmi3Status fmi3Get##T(fmi3Instance instance, const fmi3ValueReference valueReferences[],                    \
                          size_t nValueReferences, CT values[], size_t nValues) {                               \
        (void)nValues;                                                                                          \
        CHECK("fmi3Get" #T, ST_GET);                                                                            \
        return (fmi3Status)fmu_no_variables(c, "fmi3Get" #T, #T, valueReferences, nValueReferences, values);     \
    }                                                                                                           \
    fmi3Status fmi3Set##T(fmi3Instance instance, const fmi3ValueReference valueReferences[],                    \
                          size_t nValueReferences, const CT values[], size_t nValues) {                         \
        (void)nValues;                                                                                          \
        CHECK("fmi3Set" #T, ST_SET);                                                                            \
        return (fmi3Status)fmu_no_variables(c, "fmi3Set" #T, #T, valueReferences, nValueReferences, values);     \
    }

NO_VARIABLES(Float32, fmi3Float32)
NO_VARIABLES(Int8, fmi3Int8)
NO_VARIABLES(UInt8, fmi3UInt8)
NO_VARIABLES(Int16, fmi3Int16)
NO_VARIABLES(UInt16, fmi3UInt16)
NO_VARIABLES(UInt32, fmi3UInt32)
NO_VARIABLES(Int64, fmi3Int64)
NO_VARIABLES(UInt64, fmi3UInt64)
NO_VARIABLES(Boolean, fmi3Boolean)
NO_VARIABLES(String, fmi3String)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         size_t valueSizes[], fmi3Binary values[], size_t nValues) {
    (void)valueSizes; (void)nValues;
    CHECK("fmi3GetBinary", ST_GET);
    return (fmi3Status)fmu_no_variables(c, "fmi3GetBinary", "Binary", valueReferences, nValueReferences, values);
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         const size_t valueSizes[], const fmi3Binary values[], size_t nValues) {
    (void)valueSizes; (void)nValues;
    CHECK("fmi3SetBinary", ST_SET);
    return (fmi3Status)fmu_no_variables(c, "fmi3SetBinary", "Binary", valueReferences, nValueReferences, values);
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        fmi3Clock values[]) {
    CHECK("fmi3GetClock", ST_ANY);
    return (fmi3Status)fmu_no_variables(c, "fmi3GetClock", "Clock", valueReferences, nValueReferences, values);
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        const fmi3Clock values[]) {
    CHECK("fmi3SetClock", ST_ANY);
    return (fmi3Status)fmu_no_variables(c, "fmi3SetClock", "Clock", valueReferences, nValueReferences, values);
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference valueReference,
                                               size_t *nDependencies) {
    (void)valueReference; (void)nDependencies;
    CHECK("fmi3GetNumberOfVariableDependencies", ST_ANY);
    return not_provided(c, "fmi3GetNumberOfVariableDependencies",
                        "providesPerElementDependencies=false: the ModelStructure lists the dependencies");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[], fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[], fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies) {
    (void)dependent; (void)elementIndicesOfDependent; (void)independents; (void)elementIndicesOfIndependents;
    (void)dependencyKinds; (void)nDependencies;
    CHECK("fmi3GetVariableDependencies", ST_ANY);
    return not_provided(c, "fmi3GetVariableDependencies",
                        "providesPerElementDependencies=false: the ModelStructure lists the dependencies");
}

/* ---- FMU state ------------------------------------------------------------------------------ */

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    CHECK("fmi3GetFMUState", ST_STATE_OPS);
    return (fmi3Status)fmu_get_state(c, "fmi3GetFMUState", FMUState);
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    CHECK("fmi3SetFMUState", ST_STATE_OPS);
    return (fmi3Status)fmu_set_state(c, "fmi3SetFMUState", FMUState);
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    CHECK("fmi3FreeFMUState", ST_ANY);
    return (fmi3Status)fmu_free_state(c, "fmi3FreeFMUState", FMUState);
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size) {
    CHECK("fmi3SerializedFMUStateSize", ST_ANY);
    return (fmi3Status)fmu_state_size(c, "fmi3SerializedFMUStateSize", FMUState, size);
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[], size_t size) {
    CHECK("fmi3SerializeFMUState", ST_ANY);
    return (fmi3Status)fmu_serialize_state(c, "fmi3SerializeFMUState", FMUState, serializedState, size);
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *FMUState) {
    CHECK("fmi3DeserializeFMUState", ST_ANY);
    return (fmi3Status)fmu_deserialize_state(c, "fmi3DeserializeFMUState", serializedState, size, FMUState);
}

/* ---- derivatives --------------------------------------------------------------------------- */

#define ST_DERIVATIVES (ST_INIT_MODE | ST_INITIALIZED | ST_ME | ST_TERMINATED | ST_ERROR)

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                        const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                        size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    CHECK("fmi3GetDirectionalDerivative", ST_DERIVATIVES);
    if (nSeed != nKnowns || nSensitivity != nUnknowns) {
        FMU_ERR(c, "fmi3GetDirectionalDerivative: nSeed = %zu must equal nKnowns = %zu and nSensitivity = %zu "
                   "nUnknowns = %zu (every variable is a scalar)", nSeed, nKnowns, nSensitivity, nUnknowns);
        return fmi3Error;
    }
    return (fmi3Status)fmu_derivatives(c, "fmi3GetDirectionalDerivative", unknowns, nUnknowns, knowns, nKnowns, seed,
                                       sensitivity, 0);
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                    const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                    size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    CHECK("fmi3GetAdjointDerivative", ST_DERIVATIVES);
    if (nSeed != nUnknowns || nSensitivity != nKnowns) {
        FMU_ERR(c, "fmi3GetAdjointDerivative: nSeed = %zu must equal nUnknowns = %zu and nSensitivity = %zu "
                   "nKnowns = %zu (every variable is a scalar)", nSeed, nUnknowns, nSensitivity, nKnowns);
        return fmi3Error;
    }
    return (fmi3Status)fmu_derivatives(c, "fmi3GetAdjointDerivative", unknowns, nUnknowns, knowns, nKnowns, seed,
                                       sensitivity, 1);
}

/* ---- configuration, clocks: not provided ---------------------------------------------------- */

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) {
    CHECK("fmi3EnterConfigurationMode", ST_ANY);
    return not_provided(c, "fmi3EnterConfigurationMode", "the model has no structural parameters");
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) {
    CHECK("fmi3ExitConfigurationMode", ST_ANY);
    return not_provided(c, "fmi3ExitConfigurationMode", "the model has no structural parameters");
}

#define NO_CLOCKS "the model has no clocks"

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[]) {
    (void)valueReferences; (void)nValueReferences; (void)intervals; (void)qualifiers;
    CHECK("fmi3GetIntervalDecimal", ST_ANY);
    return not_provided(c, "fmi3GetIntervalDecimal", NO_CLOCKS);
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[],
                                   fmi3IntervalQualifier qualifiers[]) {
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions; (void)qualifiers;
    CHECK("fmi3GetIntervalFraction", ST_ANY);
    return not_provided(c, "fmi3GetIntervalFraction", NO_CLOCKS);
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, fmi3Float64 shifts[]) {
    (void)valueReferences; (void)nValueReferences; (void)shifts;
    CHECK("fmi3GetShiftDecimal", ST_ANY);
    return not_provided(c, "fmi3GetShiftDecimal", NO_CLOCKS);
}

fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[]) {
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    CHECK("fmi3GetShiftFraction", ST_ANY);
    return not_provided(c, "fmi3GetShiftFraction", NO_CLOCKS);
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, const fmi3Float64 intervals[]) {
    (void)valueReferences; (void)nValueReferences; (void)intervals;
    CHECK("fmi3SetIntervalDecimal", ST_ANY);
    return not_provided(c, "fmi3SetIntervalDecimal", NO_CLOCKS);
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, const fmi3UInt64 counters[],
                                   const fmi3UInt64 resolutions[]) {
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    CHECK("fmi3SetIntervalFraction", ST_ANY);
    return not_provided(c, "fmi3SetIntervalFraction", NO_CLOCKS);
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, const fmi3Float64 shifts[]) {
    (void)valueReferences; (void)nValueReferences; (void)shifts;
    CHECK("fmi3SetShiftDecimal", ST_ANY);
    return not_provided(c, "fmi3SetShiftDecimal", NO_CLOCKS);
}

fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    CHECK("fmi3SetShiftFraction", ST_ANY);
    return not_provided(c, "fmi3SetShiftFraction", NO_CLOCKS);
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) {
    CHECK("fmi3EvaluateDiscreteStates", ST_ANY);
    return not_provided(c, "fmi3EvaluateDiscreteStates", "providesEvaluateDiscreteStates=false");
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime) {
    (void)clockReference; (void)activationTime;
    CHECK("fmi3ActivateModelPartition", ST_ANY);
    return not_provided(c, "fmi3ActivateModelPartition", "no Scheduled Execution");
}

/* ---- Model Exchange ------------------------------------------------------------------------ */

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation, fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged, fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime) {
    CHECK("fmi3UpdateDiscreteStates", ST_EVENT_MODE);
    if (!discreteStatesNeedUpdate || !terminateSimulation || !nominalsOfContinuousStatesChanged ||
        !valuesOfContinuousStatesChanged || !nextEventTimeDefined || !nextEventTime) {
        FMU_ERR(c, "fmi3UpdateDiscreteStates: an output argument is NULL");
        return fmi3Error;
    }
    *discreteStatesNeedUpdate = fmi3False;
    *terminateSimulation = fmi3False;
    *nominalsOfContinuousStatesChanged = fmi3False;
    *valuesOfContinuousStatesChanged = fmi3False;
    *nextEventTimeDefined = fmi3False;
    *nextEventTime = 0.0;
    return fmi3OK;
}

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) {
    CHECK("fmi3EnterContinuousTimeMode", ST_EVENT_MODE);
    c->state = ST_CONT_MODE;
    return fmi3OK;
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint;
    CHECK("fmi3CompletedIntegratorStep", ST_CONT_MODE);
    if (!enterEventMode || !terminateSimulation) {
        FMU_ERR(c, "fmi3CompletedIntegratorStep: enterEventMode or terminateSimulation is NULL");
        return fmi3Error;
    }
    *enterEventMode = fmi3False;
    *terminateSimulation = fmi3False;
    return fmi3OK;
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
    CHECK("fmi3SetTime", ST_INSTANTIATED | ST_INIT_MODE | ST_ME);
    return (fmi3Status)fmu_set_time(c, "fmi3SetTime", time);
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates) {
    CHECK("fmi3SetContinuousStates", ST_ME);
    return (fmi3Status)fmu_set_states(c, "fmi3SetContinuousStates", continuousStates, nContinuousStates);
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                             size_t nContinuousStates) {
    CHECK("fmi3GetContinuousStateDerivatives", ST_INIT_MODE | ST_ME | ST_TERMINATED | ST_ERROR);
    return (fmi3Status)fmu_get_state_derivatives(c, "fmi3GetContinuousStateDerivatives", derivatives,
                                                 nContinuousStates);
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[], size_t nEventIndicators) {
    (void)eventIndicators;
    CHECK("fmi3GetEventIndicators", ST_INIT_MODE | ST_ME | ST_TERMINATED | ST_ERROR);
    return (fmi3Status)fmu_get_event_indicators(c, "fmi3GetEventIndicators", nEventIndicators);
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[], size_t nContinuousStates) {
    CHECK("fmi3GetContinuousStates", ST_INIT_MODE | ST_ME | ST_TERMINATED | ST_ERROR);
    return (fmi3Status)fmu_get_states(c, "fmi3GetContinuousStates", continuousStates, nContinuousStates);
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[], size_t nContinuousStates) {
    CHECK("fmi3GetNominalsOfContinuousStates", ST_ANY);
    return (fmi3Status)fmu_get_nominals(c, "fmi3GetNominalsOfContinuousStates", nominals, nContinuousStates);
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators) {
    CHECK("fmi3GetNumberOfEventIndicators", ST_ANY);
    if (!nEventIndicators) { FMU_ERR(c, "fmi3GetNumberOfEventIndicators: nEventIndicators is NULL"); return fmi3Error; }
    *nEventIndicators = 0;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates) {
    CHECK("fmi3GetNumberOfContinuousStates", ST_ANY);
    if (!nContinuousStates) {
        FMU_ERR(c, "fmi3GetNumberOfContinuousStates: nContinuousStates is NULL");
        return fmi3Error;
    }
    *nContinuousStates = N_STATES;
    return fmi3OK;
}

/* ---- Co-Simulation ------------------------------------------------------------------------- */

fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    CHECK("fmi3EnterStepMode", ST_EVENT_MODE);
    return not_provided(c, "fmi3EnterStepMode", "no event mode in Co-Simulation: the FMU is in step mode after "
                                                "fmi3ExitInitializationMode");
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                    size_t nValueReferences, const fmi3Int32 orders[], fmi3Float64 values[],
                                    size_t nValues) {
    (void)valueReferences; (void)nValueReferences; (void)orders; (void)values; (void)nValues;
    CHECK("fmi3GetOutputDerivatives", ST_ANY);
    return not_provided(c, "fmi3GetOutputDerivatives", "maxOutputDerivativeOrder=0");
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint, fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint, fmi3Boolean *eventHandlingNeeded,
                      fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    (void)noSetFMUStatePriorToCurrentPoint;
    CHECK("fmi3DoStep", ST_STEP_COMPLETE);
    if (!eventHandlingNeeded || !terminateSimulation || !earlyReturn || !lastSuccessfulTime) {
        FMU_ERR(c, "fmi3DoStep: an output argument is NULL");
        return fmi3Error;
    }
    const fmi3Status s = (fmi3Status)fmu_do_step(c, "fmi3DoStep", currentCommunicationPoint, communicationStepSize);
    *eventHandlingNeeded = fmi3False;
    *terminateSimulation = fmi3False;
    *earlyReturn = fmi3False;
    *lastSuccessfulTime = c->time;
    return s;
}
