/* FMI 2.0 Co-Simulation and Model Exchange: a thin layer over the instance core (fmu_core.c).  Each
 * function names the states in which it may be called; the core checks the instance, the state
 * and the arguments, logs why a call is refused and does the work. */
#include <stdio.h>
#include <string.h>

#include "fmi2Functions.h"
#include "fmu_core.h"

static const char *const STATE_NAMES[8] = {"instantiated", "initialization mode", "step complete", "step failed",
                                           "terminated", "error", "event mode", "continuous-time mode"};

static void layer_log(const FmuInstance *c, FmuStatus status, const char *category, const char *message) {
    fmi2CallbackLogger logger = (fmi2CallbackLogger)c->layer_logger;
    if (logger) logger(c->layer_env, c->name ? c->name : MODEL_IDENTIFIER, (fmi2Status)status, category, "%s", message);
}

#define ST_GET (ST_INIT_MODE | ST_INITIALIZED | ST_ME | ST_TERMINATED | ST_ERROR)
#define ST_SET (ST_INSTANTIATED | ST_INIT_MODE | ST_STEP_COMPLETE | ST_ME)
#define ST_STATE_OPS (ST_INSTANTIATED | ST_INIT_MODE | ST_INITIALIZED | ST_ME | ST_TERMINATED | ST_ERROR)
#define ST_STATUS (ST_INITIALIZED | ST_TERMINATED | ST_ERROR)

#define CHECK(fn, allowed)                      \
    FmuInstance *c = fmu_check(comp, fn, allowed); \
    if (!c) return fmi2Error

/* ---- common functions -------------------------------------------------------------------- */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component comp, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    CHECK("fmi2SetDebugLogging", ST_ANY);
    return (fmi2Status)fmu_set_debug_logging(c, "fmi2SetDebugLogging", loggingOn, nCategories, categories);
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    (void)visible;
    (void)loggingOn; /* warnings and errors are always on; logCalls via fmi2SetDebugLogging */
    fmi2CallbackLogger logger = functions ? functions->logger : NULL;
    fmi2ComponentEnvironment env = functions ? functions->componentEnvironment : NULL;
    const char *name = (instanceName && instanceName[0]) ? instanceName : MODEL_IDENTIFIER;
    if (!instanceName || !instanceName[0]) {
        if (logger) logger(env, name, fmi2Error, "logStatusError", "%s", "fmi2Instantiate: instanceName is NULL or empty");
        return NULL;
    }
    if (fmuType != fmi2CoSimulation && fmuType != fmi2ModelExchange) {
        if (logger)
            logger(env, name, fmi2Error, "logStatusError", "%s",
                   "fmi2Instantiate: fmuType must be fmi2ModelExchange or fmi2CoSimulation");
        return NULL;
    }
    if (fmuType == fmi2ModelExchange && N_STATES == 0) {
        if (logger) logger(env, name, fmi2Error, "logStatusError", "%s", "fmi2Instantiate: this FMU has no Model Exchange");
        return NULL;
    }
    if (!fmuGUID) {
        if (logger) logger(env, name, fmi2Error, "logStatusError", "%s", "fmi2Instantiate: fmuGUID is NULL");
        return NULL;
    }
    const int exported = strcmp(fmuGUID, MODEL_GUID) != 0;   /* tailsitter-fmu export: fmu_start.c */
    fmi2CallbackAllocateMemory alloc = functions ? functions->allocateMemory : NULL;
    fmi2CallbackFreeMemory free_mem = functions ? functions->freeMemory : NULL;
    FmuInstance *c = fmu_create(name, "fmi2", fmuType == fmi2ModelExchange, layer_log, (FmuAnyFn)logger, env, alloc,
                                free_mem, STATE_NAMES);
    if (!c) {
        if (logger) logger(env, name, fmi2Error, "logStatusError", "%s", "fmi2Instantiate: out of memory");
        return NULL;
    }
    if (exported || FMU_MODEL.load_resources) {   /* a file: URI */
        char dir[4096];
        const char *path = fmu_path_from_uri(fmuResourceLocation, dir, sizeof dir);
        if ((exported && fmu_load_start_values(c, "fmi2Instantiate", path, fmuGUID) != FMU_OK) ||
            fmu_load_resources(c, "fmi2Instantiate", path) != FMU_OK) {
            fmu_free(c);
            return NULL;
        }
    }
    return c;
}

void fmi2FreeInstance(fmi2Component comp) { fmu_free((FmuInstance *)comp); }

fmi2Status fmi2SetupExperiment(fmi2Component comp, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    CHECK("fmi2SetupExperiment", ST_INSTANTIATED);
    (void)stopTimeDefined; /* the model has no end: any stop time, or none, is fine */
    (void)stopTime;
    return (fmi2Status)fmu_setup_experiment(c, "fmi2SetupExperiment", toleranceDefined, tolerance, startTime);
}

fmi2Status fmi2EnterInitializationMode(fmi2Component comp) {
    CHECK("fmi2EnterInitializationMode", ST_INSTANTIATED);
    return (fmi2Status)fmu_enter_initialization(c);
}

fmi2Status fmi2ExitInitializationMode(fmi2Component comp) {
    CHECK("fmi2ExitInitializationMode", ST_INIT_MODE);
    return (fmi2Status)fmu_exit_initialization(c, "fmi2ExitInitializationMode");
}

fmi2Status fmi2Terminate(fmi2Component comp) {
    CHECK("fmi2Terminate", ST_INIT_MODE | ST_INITIALIZED | ST_ME | ST_ERROR);
    return (fmi2Status)fmu_terminate(c);
}

fmi2Status fmi2Reset(fmi2Component comp) {
    CHECK("fmi2Reset", ST_ANY);
    return (fmi2Status)fmu_reset(c);
}

/* ---- get / set ----------------------------------------------------------------------------- */

fmi2Status fmi2GetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    CHECK("fmi2GetReal", ST_GET);
    return (fmi2Status)fmu_get_real(c, "fmi2GetReal", vr, nvr, value);
}

fmi2Status fmi2GetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    CHECK("fmi2GetInteger", ST_GET);
    return (fmi2Status)fmu_get_integer(c, "fmi2GetInteger", vr, nvr, value);
}

fmi2Status fmi2GetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    CHECK("fmi2GetBoolean", ST_GET);
    return (fmi2Status)fmu_no_variables(c, "fmi2GetBoolean", "Boolean", vr, nvr, value);
}

fmi2Status fmi2GetString(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    CHECK("fmi2GetString", ST_GET);
    return (fmi2Status)fmu_no_variables(c, "fmi2GetString", "String", vr, nvr, value);
}

fmi2Status fmi2SetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    CHECK("fmi2SetReal", ST_SET);
    return (fmi2Status)fmu_set_real(c, "fmi2SetReal", vr, nvr, value);
}

fmi2Status fmi2SetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    CHECK("fmi2SetInteger", ST_SET);
    return (fmi2Status)fmu_set_integer(c, "fmi2SetInteger", vr, nvr, value);
}

fmi2Status fmi2SetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    CHECK("fmi2SetBoolean", ST_SET);
    return (fmi2Status)fmu_no_variables(c, "fmi2SetBoolean", "Boolean", vr, nvr, value);
}

fmi2Status fmi2SetString(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    CHECK("fmi2SetString", ST_SET);
    return (fmi2Status)fmu_no_variables(c, "fmi2SetString", "String", vr, nvr, value);
}

/* ---- FMU state ------------------------------------------------------------------------------ */

fmi2Status fmi2GetFMUstate(fmi2Component comp, fmi2FMUstate *FMUstate) {
    CHECK("fmi2GetFMUstate", ST_STATE_OPS);
    return (fmi2Status)fmu_get_state(c, "fmi2GetFMUstate", FMUstate);
}

fmi2Status fmi2SetFMUstate(fmi2Component comp, fmi2FMUstate FMUstate) {
    CHECK("fmi2SetFMUstate", ST_STATE_OPS);
    return (fmi2Status)fmu_set_state(c, "fmi2SetFMUstate", FMUstate);
}

fmi2Status fmi2FreeFMUstate(fmi2Component comp, fmi2FMUstate *FMUstate) {
    CHECK("fmi2FreeFMUstate", ST_ANY);
    return (fmi2Status)fmu_free_state(c, "fmi2FreeFMUstate", FMUstate);
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component comp, fmi2FMUstate FMUstate, size_t *size) {
    CHECK("fmi2SerializedFMUstateSize", ST_ANY);
    return (fmi2Status)fmu_state_size(c, "fmi2SerializedFMUstateSize", FMUstate, size);
}

fmi2Status fmi2SerializeFMUstate(fmi2Component comp, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size) {
    CHECK("fmi2SerializeFMUstate", ST_ANY);
    return (fmi2Status)fmu_serialize_state(c, "fmi2SerializeFMUstate", FMUstate, (unsigned char *)serializedState, size);
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component comp, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    CHECK("fmi2DeSerializeFMUstate", ST_ANY);
    return (fmi2Status)fmu_deserialize_state(c, "fmi2DeSerializeFMUstate", (const unsigned char *)serializedState,
                                             size, FMUstate);
}

/* Knowns: continuous states (by their state variables) and inputs; unknowns: outputs and state
 * derivatives (fmu_derivatives). */
fmi2Status fmi2GetDirectionalDerivative(fmi2Component comp, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    CHECK("fmi2GetDirectionalDerivative", ST_INIT_MODE | ST_INITIALIZED | ST_ME | ST_TERMINATED | ST_ERROR);
    return (fmi2Status)fmu_derivatives(c, "fmi2GetDirectionalDerivative", vUnknown_ref, nUnknown, vKnown_ref, nKnown,
                                       dvKnown, dvUnknown, 0);
}

/* ---- Model Exchange ------------------------------------------------------------------------ */

fmi2Status fmi2EnterEventMode(fmi2Component comp) {
    CHECK("fmi2EnterEventMode", ST_EVENT_MODE | ST_CONT_MODE);
    c->state = ST_EVENT_MODE;
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component comp, fmi2EventInfo *info) {
    CHECK("fmi2NewDiscreteStates", ST_EVENT_MODE);
    if (!info) { FMU_ERR(c, "fmi2NewDiscreteStates: fmi2EventInfo is NULL"); return fmi2Error; }
    info->newDiscreteStatesNeeded = fmi2False;
    info->terminateSimulation = fmi2False;
    info->nominalsOfContinuousStatesChanged = fmi2False;
    info->valuesOfContinuousStatesChanged = fmi2False;
    info->nextEventTimeDefined = fmi2False;
    info->nextEventTime = 0.0;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component comp) {
    CHECK("fmi2EnterContinuousTimeMode", ST_EVENT_MODE);
    c->state = ST_CONT_MODE;
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component comp, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint;
    CHECK("fmi2CompletedIntegratorStep", ST_CONT_MODE);
    if (!enterEventMode || !terminateSimulation) {
        FMU_ERR(c, "fmi2CompletedIntegratorStep: enterEventMode or terminateSimulation is NULL");
        return fmi2Error;
    }
    *enterEventMode = fmi2False;
    *terminateSimulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component comp, fmi2Real time) {
    CHECK("fmi2SetTime", ST_INSTANTIATED | ST_INIT_MODE | ST_ME);
    return (fmi2Status)fmu_set_time(c, "fmi2SetTime", time);
}

fmi2Status fmi2SetContinuousStates(fmi2Component comp, const fmi2Real x[], size_t nx) {
    CHECK("fmi2SetContinuousStates", ST_ME);
    return (fmi2Status)fmu_set_states(c, "fmi2SetContinuousStates", x, nx);
}

fmi2Status fmi2GetContinuousStates(fmi2Component comp, fmi2Real x[], size_t nx) {
    CHECK("fmi2GetContinuousStates", ST_INIT_MODE | ST_ME | ST_TERMINATED | ST_ERROR);
    return (fmi2Status)fmu_get_states(c, "fmi2GetContinuousStates", x, nx);
}

fmi2Status fmi2GetDerivatives(fmi2Component comp, fmi2Real derivatives[], size_t nx) {
    CHECK("fmi2GetDerivatives", ST_INIT_MODE | ST_ME | ST_TERMINATED | ST_ERROR);
    return (fmi2Status)fmu_get_state_derivatives(c, "fmi2GetDerivatives", derivatives, nx);
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component comp, fmi2Real x_nominal[], size_t nx) {
    CHECK("fmi2GetNominalsOfContinuousStates", ST_ANY);
    return (fmi2Status)fmu_get_nominals(c, "fmi2GetNominalsOfContinuousStates", x_nominal, nx);
}

fmi2Status fmi2GetEventIndicators(fmi2Component comp, fmi2Real eventIndicators[], size_t ni) {
    CHECK("fmi2GetEventIndicators", ST_INIT_MODE | ST_ME | ST_TERMINATED | ST_ERROR);
    (void)eventIndicators;
    return (fmi2Status)fmu_get_event_indicators(c, "fmi2GetEventIndicators", ni);
}

/* ---- Co-Simulation ------------------------------------------------------------------------- */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr; (void)nvr; (void)order; (void)value;
    CHECK("fmi2SetRealInputDerivatives", ST_ANY);
    FMU_ERR(c, "fmi2SetRealInputDerivatives: not supported (canInterpolateInputs=false)");
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)vr; (void)nvr; (void)order; (void)value;
    CHECK("fmi2GetRealOutputDerivatives", ST_ANY);
    FMU_ERR(c, "fmi2GetRealOutputDerivatives: not supported (maxOutputDerivativeOrder=0)");
    return fmi2Error;
}

fmi2Status fmi2DoStep(fmi2Component comp, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    (void)noSetFMUStatePriorToCurrentPoint;
    CHECK("fmi2DoStep", ST_STEP_COMPLETE);
    return (fmi2Status)fmu_do_step(c, "fmi2DoStep", currentCommunicationPoint, communicationStepSize);
}

fmi2Status fmi2CancelStep(fmi2Component comp) {
    CHECK("fmi2CancelStep", ST_ANY);
    FMU_ERR(c, "fmi2CancelStep: fmi2DoStep never returns fmi2Pending, there is nothing to cancel");
    return fmi2Error;
}

fmi2Status fmi2GetStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Status *value) {
    CHECK("fmi2GetStatus", ST_STATUS);
    (void)s;
    (void)value;
    FMU_ERR(c, "fmi2GetStatus: only meaningful after fmi2Pending, which this FMU never returns");
    return fmi2Discard;
}

fmi2Status fmi2GetRealStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Real *value) {
    CHECK("fmi2GetRealStatus", ST_STATUS);
    if (!value) { FMU_ERR(c, "fmi2GetRealStatus: value is NULL"); return fmi2Error; }
    if (s != fmi2LastSuccessfulTime) {
        FMU_ERR(c, "fmi2GetRealStatus: status kind %d is not a Real status", (int)s);
        return fmi2Error;
    }
    *value = c->time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Integer *value) {
    (void)s; (void)value;
    CHECK("fmi2GetIntegerStatus", ST_STATUS);
    FMU_ERR(c, "fmi2GetIntegerStatus: there is no Integer status");
    return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Boolean *value) {
    CHECK("fmi2GetBooleanStatus", ST_STATUS);
    if (!value) { FMU_ERR(c, "fmi2GetBooleanStatus: value is NULL"); return fmi2Error; }
    if (s != fmi2Terminated) {
        FMU_ERR(c, "fmi2GetBooleanStatus: status kind %d is not a Boolean status", (int)s);
        return fmi2Discard;
    }
    *value = fmi2False; /* the model never asks to end the simulation */
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component comp, const fmi2StatusKind s, fmi2String *value) {
    (void)s; (void)value;
    CHECK("fmi2GetStringStatus", ST_STATUS);
    FMU_ERR(c, "fmi2GetStringStatus: there is no String status");
    return fmi2Discard;
}
