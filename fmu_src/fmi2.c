/* FMI 2.0 Co-Simulation and Model Exchange layer over model.c: argument checks, a state machine that rejects illegal
 * call sequences with a log line, get/set by value reference, the step function and FMU state
 * (serialised as values with a checksum).  No globals; nothing allocated in the step path.
 *
 * Deliberate leniencies (docs/fmi.md): a rejected argument (NaN input, unknown value reference, bad
 * step size, bad parameters at fmi2ExitInitializationMode) returns fmi2Error, logs why and leaves
 * the instance as it was, so that the importer can correct the call or terminate cleanly. */
#include <complex.h>
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "model.h"
#include "solver.h"
#include "variables.h"

/* ---- instance ---------------------------------------------------------------------------- */

typedef enum {
    ST_INSTANTIATED = 1 << 0,
    ST_INIT_MODE = 1 << 1,
    ST_STEP_COMPLETE = 1 << 2,
    ST_STEP_FAILED = 1 << 3,
    ST_TERMINATED = 1 << 4,
    ST_ERROR = 1 << 5,
    ST_EVENT_MODE = 1 << 6,      /* Model Exchange */
    ST_CONT_MODE = 1 << 7,       /* Model Exchange: continuous-time mode */
} FsmState;

#define ST_ANY (ST_INSTANTIATED | ST_INIT_MODE | ST_STEP_COMPLETE | ST_STEP_FAILED | ST_TERMINATED | ST_ERROR | \
                ST_EVENT_MODE | ST_CONT_MODE)
#define ST_ME (ST_EVENT_MODE | ST_CONT_MODE)
#define ST_INITIALIZED (ST_STEP_COMPLETE | ST_STEP_FAILED)

enum { LOG_WARNING = 0, LOG_ERROR = 1, LOG_CALLS = 2, N_LOG_CATEGORIES = 3 };
static const char *const LOG_CATEGORY_NAMES[N_LOG_CATEGORIES] = {"logStatusWarning", "logStatusError",
                                                                 "logCalls"};

#define INSTANCE_MAGIC 0x54534d31u /* "TSM1": catches a pointer that is not one of our instances */

typedef struct {
    uint32_t magic;
    char *name;
    fmi2CallbackLogger logger;
    fmi2CallbackAllocateMemory alloc;
    fmi2CallbackFreeMemory free_mem;
    fmi2ComponentEnvironment env;
    int log_on[N_LOG_CATEGORIES];

    FsmState state;
    int is_me;           /* instantiated as Model Exchange */
    double real[N_REAL];
    int integer[N_INTEGER];
    double x[NX];
    double x_backup[NX];
    double time;
    double start_time;
    int tolerance_defined;
    double tolerance;
    int outputs_valid;   /* real[] outputs match x and the inputs */
    int const_valid;     /* mc matches the parameters */
    int warned_saturation[4];
    ModelConst mc;
    ModelInputs in;
    SolverWork work;
    struct SavedState *states;   /* FMU states handed out and not yet freed (freed with the instance) */
} Instance;

/* ---- logging (the message is never used as a format string) ------------------------------ */

static void log_msg(Instance *c, fmi2Status status, int category, const char *fmt, ...) {
    if (!c || !c->logger) return;
    if (category == LOG_CALLS && !c->log_on[LOG_CALLS]) return;
    if (category == LOG_WARNING && !c->log_on[LOG_WARNING]) return;
    char buf[1024];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    c->logger(c->env, c->name ? c->name : "TailSitter", status, LOG_CATEGORY_NAMES[category], "%s", buf);
}

#define LOG_ERROR_MSG(c, ...) log_msg((c), fmi2Error, LOG_ERROR, __VA_ARGS__)

static const char *state_name(FsmState s) {
    switch (s) {
        case ST_INSTANTIATED: return "instantiated";
        case ST_INIT_MODE: return "initialization mode";
        case ST_STEP_COMPLETE: return "step complete";
        case ST_STEP_FAILED: return "step failed";
        case ST_TERMINATED: return "terminated";
        case ST_ERROR: return "error";
        case ST_EVENT_MODE: return "event mode";
        case ST_CONT_MODE: return "continuous-time mode";
    }
    return "unknown";
}

/* The state mask check of every function: NULL or foreign instance, or a call out of sequence. */
static Instance *check_call(fmi2Component comp, const char *fn, unsigned allowed) {
    Instance *c = (Instance *)comp;
    if (!c || c->magic != INSTANCE_MAGIC) return NULL;
    if (!(c->state & allowed)) {
        LOG_ERROR_MSG(c, "%s: illegal call sequence: not allowed in state '%s'", fn, state_name(c->state));
        return NULL;
    }
    log_msg(c, fmi2OK, LOG_CALLS, "%s", fn);
    return c;
}

/* ---- helpers ----------------------------------------------------------------------------- */

static void reset_values(Instance *c) {
    memcpy(c->real, REAL_START, sizeof c->real);
    memcpy(c->integer, INTEGER_START, sizeof c->integer);
    c->time = 0.0;
    c->start_time = 0.0;
    c->tolerance_defined = 0;
    c->tolerance = 0.0;
    c->outputs_valid = 0;
    c->const_valid = 0;
    memset(c->warned_saturation, 0, sizeof c->warned_saturation);
    memset(&c->work, 0, sizeof c->work);
    model_initial_state(c->real, c->x);
}

static double clampd(double v, double lim) { return v > lim ? lim : (v < -lim ? -lim : v); }

/* Saturated inputs for the model; a saturation is logged once per input as a warning. */
static void gather_inputs(Instance *c) {
    static const int in_vr[4] = {VR_omega1, VR_omega2, VR_delta1, VR_delta2};
    const double lim[4] = {c->real[VR_omega_max], c->real[VR_omega_max], c->real[VR_delta_max],
                           c->real[VR_delta_max]};
    double sat[4];
    for (int i = 0; i < 4; i++) {
        double raw = c->real[in_vr[i]];
        sat[i] = clampd(raw, lim[i]);
        if (sat[i] != raw && !c->warned_saturation[i]) {
            c->warned_saturation[i] = 1;
            log_msg(c, fmi2Warning, LOG_WARNING,
                    "input %s = %g is beyond its limit +-%g and is saturated (logged once per input)",
                    REAL_NAMES[in_vr[i]], raw, lim[i]);
        }
    }
    c->in.omega[0] = sat[0];
    c->in.omega[1] = sat[1];
    c->in.delta[0] = sat[2];
    c->in.delta[1] = sat[3];
    c->in.wind[0] = c->real[VR_wind_n];
    c->in.wind[1] = c->real[VR_wind_e];
    c->in.wind[2] = c->real[VR_wind_d];
}

static void prepare_eval(Instance *c);

static void update_outputs(Instance *c) {
    if (c->outputs_valid) return;
    prepare_eval(c);
    model_outputs(&c->mc, &c->in, c->x, c->real);
    c->outputs_valid = 1;
}

typedef struct {
    const ModelConst *mc;
    const ModelInputs *in;
} RhsCtx;

static void rhs_cb(void *ctx, const double *x, double *dx) {
    const RhsCtx *r = (const RhsCtx *)ctx;
    model_rhs(r->mc, r->in, x, dx);
}

static int bad_vr_args(Instance *c, const char *fn, const fmi2ValueReference vr[], size_t nvr, const void *value) {
    if (nvr == 0) return 0;
    if (!vr) { LOG_ERROR_MSG(c, "%s: vr is NULL but nvr = %zu", fn, nvr); return 1; }
    if (!value) { LOG_ERROR_MSG(c, "%s: value is NULL but nvr = %zu", fn, nvr); return 1; }
    return 0;
}

/* ---- common functions -------------------------------------------------------------------- */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component comp, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    Instance *c = check_call(comp, "fmi2SetDebugLogging", ST_ANY);
    if (!c) return fmi2Error;
    if (nCategories == 0) {
        for (int i = 0; i < N_LOG_CATEGORIES; i++) c->log_on[i] = loggingOn ? 1 : 0;
        c->log_on[LOG_ERROR] = 1;
        return fmi2OK;
    }
    if (!categories) {
        LOG_ERROR_MSG(c, "fmi2SetDebugLogging: categories is NULL but nCategories = %zu", nCategories);
        return fmi2Error;
    }
    for (size_t i = 0; i < nCategories; i++) {
        int found = -1;
        for (int k = 0; k < N_LOG_CATEGORIES; k++)
            if (categories[i] && strcmp(categories[i], LOG_CATEGORY_NAMES[k]) == 0) found = k;
        if (found < 0) {
            LOG_ERROR_MSG(c, "fmi2SetDebugLogging: unknown log category '%s' (known: logStatusWarning, "
                             "logStatusError, logCalls)", categories[i] ? categories[i] : "(null)");
            return fmi2Error;
        }
    }
    for (size_t i = 0; i < nCategories; i++)
        for (int k = 0; k < N_LOG_CATEGORIES; k++)
            if (strcmp(categories[i], LOG_CATEGORY_NAMES[k]) == 0) c->log_on[k] = loggingOn ? 1 : 0;
    c->log_on[LOG_ERROR] = 1;   /* errors are always reported */
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    (void)fmuResourceLocation; /* the model needs no resources: any form, or NULL, is fine */
    (void)visible;
    fmi2CallbackLogger logger = functions ? functions->logger : NULL;
    fmi2ComponentEnvironment env = functions ? functions->componentEnvironment : NULL;
    const char *name = (instanceName && instanceName[0]) ? instanceName : "TailSitter";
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
    if (!fmuGUID || strcmp(fmuGUID, MODEL_GUID) != 0) {
        if (logger) {
            char buf[256];
            snprintf(buf, sizeof buf, "fmi2Instantiate: GUID '%s' does not match this binary's '%s'",
                     fmuGUID ? fmuGUID : "(null)", MODEL_GUID);
            logger(env, name, fmi2Error, "logStatusError", "%s", buf);
        }
        return NULL;
    }
    fmi2CallbackAllocateMemory alloc = (functions && functions->allocateMemory) ? functions->allocateMemory : NULL;
    fmi2CallbackFreeMemory free_mem = (functions && functions->freeMemory) ? functions->freeMemory : NULL;
    if ((alloc == NULL) != (free_mem == NULL)) { alloc = NULL; free_mem = NULL; }
    Instance *c = alloc ? (Instance *)alloc(1, sizeof(Instance)) : (Instance *)calloc(1, sizeof(Instance));
    size_t nlen = strlen(name) + 1;
    char *nm = c ? (alloc ? (char *)alloc(nlen, 1) : (char *)calloc(nlen, 1)) : NULL;
    if (!c || !nm) {
        if (c) { if (free_mem) free_mem(c); else free(c); }
        if (logger) logger(env, name, fmi2Error, "logStatusError", "%s", "fmi2Instantiate: out of memory");
        return NULL;
    }
    memset(c, 0, sizeof *c);
    memcpy(nm, name, nlen);
    c->magic = INSTANCE_MAGIC;
    c->name = nm;
    c->logger = logger;
    c->alloc = alloc;
    c->free_mem = free_mem;
    c->env = env;
    c->log_on[LOG_WARNING] = 1;
    c->log_on[LOG_ERROR] = 1;
    c->log_on[LOG_CALLS] = 0;
    (void)loggingOn; /* warnings and errors are always on; logCalls via fmi2SetDebugLogging */
    c->state = ST_INSTANTIATED;
    c->is_me = fmuType == fmi2ModelExchange;
    reset_values(c);
    return c;
}

struct SavedState;
static void free_state(Instance *c, struct SavedState *s);

static void release(Instance *c, void *p) {
    if (!p) return;
    if (c->free_mem) c->free_mem(p);
    else free(p);
}

void fmi2FreeInstance(fmi2Component comp) {
    Instance *c = (Instance *)comp;
    if (!c || c->magic != INSTANCE_MAGIC) return;
    c->magic = 0;
    while (c->states) free_state(c, c->states);
    release(c, c->name);
    c->name = NULL;
    release(c, c);
}

fmi2Status fmi2SetupExperiment(fmi2Component comp, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    Instance *c = check_call(comp, "fmi2SetupExperiment", ST_INSTANTIATED);
    if (!c) return fmi2Error;
    (void)stopTimeDefined; /* the model has no end: any stop time, or none, is fine */
    (void)stopTime;
    if (!isfinite(startTime)) {
        LOG_ERROR_MSG(c, "fmi2SetupExperiment: startTime = %g is not finite", startTime);
        return fmi2Error;
    }
    if (toleranceDefined && !(isfinite(tolerance) && tolerance > 0.0 && tolerance < 1.0)) {
        LOG_ERROR_MSG(c, "fmi2SetupExperiment: tolerance = %g must be in (0, 1)", tolerance);
        return fmi2Error;
    }
    c->tolerance_defined = toleranceDefined ? 1 : 0;
    c->tolerance = toleranceDefined ? tolerance : 0.0;
    c->start_time = startTime;
    c->time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component comp) {
    Instance *c = check_call(comp, "fmi2EnterInitializationMode", ST_INSTANTIATED);
    if (!c) return fmi2Error;
    c->state = ST_INIT_MODE;
    c->outputs_valid = 0;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component comp) {
    Instance *c = check_call(comp, "fmi2ExitInitializationMode", ST_INIT_MODE);
    if (!c) return fmi2Error;
    char msg[512];
    if (model_check(c->real, c->integer, msg, sizeof msg) != 0) {
        /* Stay in initialization mode: the importer may fix the parameter and call again. */
        LOG_ERROR_MSG(c, "fmi2ExitInitializationMode: %s", msg);
        return fmi2Error;
    }
    model_setup(&c->mc, c->real);
    c->const_valid = 1;
    model_initial_state(c->real, c->x);
    memset(&c->work, 0, sizeof c->work);
    c->time = c->start_time;
    c->state = c->is_me ? ST_EVENT_MODE : ST_STEP_COMPLETE;
    c->outputs_valid = 0;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component comp) {
    Instance *c = check_call(comp, "fmi2Terminate", ST_INIT_MODE | ST_INITIALIZED | ST_ME | ST_ERROR);
    if (!c) return fmi2Error;
    c->state = ST_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component comp) {
    Instance *c = check_call(comp, "fmi2Reset", ST_ANY);
    if (!c) return fmi2Error;
    c->state = ST_INSTANTIATED;
    reset_values(c);
    return fmi2OK;
}

/* ---- get / set ----------------------------------------------------------------------------- */

#define ST_GET (ST_INIT_MODE | ST_INITIALIZED | ST_ME | ST_TERMINATED | ST_ERROR)
#define ST_SET (ST_INSTANTIATED | ST_INIT_MODE | ST_STEP_COMPLETE | ST_ME)

fmi2Status fmi2GetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    Instance *c = check_call(comp, "fmi2GetReal", ST_GET);
    if (!c || bad_vr_args(c, "fmi2GetReal", vr, nvr, value)) return fmi2Error;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] >= N_REAL) {
            LOG_ERROR_MSG(c, "fmi2GetReal: unknown value reference %u", (unsigned)vr[i]);
            return fmi2Error;
        }
    }
    update_outputs(c);
    for (size_t i = 0; i < nvr; i++) {
        const double v = c->real[vr[i]];
        if (!isfinite(v)) {   /* never a silent NaN: say which output and why */
            LOG_ERROR_MSG(c, "fmi2GetReal: %s is not finite (%g): the state or the parameters are outside the "
                             "model's range%s", REAL_NAMES[vr[i]], v,
                          (c->state & (ST_INSTANTIATED | ST_INIT_MODE)) ? " (parameters are checked at "
                                                                          "fmi2ExitInitializationMode)" : "");
            return fmi2Error;
        }
    }
    for (size_t i = 0; i < nvr; i++) value[i] = c->real[vr[i]];
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    Instance *c = check_call(comp, "fmi2GetInteger", ST_GET);
    if (!c || bad_vr_args(c, "fmi2GetInteger", vr, nvr, value)) return fmi2Error;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] < INTEGER_VR_BASE || vr[i] >= INTEGER_VR_BASE + N_INTEGER) {
            LOG_ERROR_MSG(c, "fmi2GetInteger: unknown value reference %u", (unsigned)vr[i]);
            return fmi2Error;
        }
    }
    for (size_t i = 0; i < nvr; i++) value[i] = c->integer[vr[i] - INTEGER_VR_BASE];
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    Instance *c = check_call(comp, "fmi2GetBoolean", ST_GET);
    if (!c || bad_vr_args(c, "fmi2GetBoolean", vr, nvr, value)) return fmi2Error;
    if (nvr > 0) {
        LOG_ERROR_MSG(c, "fmi2GetBoolean: unknown value reference %u (the model has no Boolean variables)",
                      (unsigned)vr[0]);
        return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    Instance *c = check_call(comp, "fmi2GetString", ST_GET);
    if (!c || bad_vr_args(c, "fmi2GetString", vr, nvr, value)) return fmi2Error;
    if (nvr > 0) {
        LOG_ERROR_MSG(c, "fmi2GetString: unknown value reference %u (the model has no String variables)",
                      (unsigned)vr[0]);
        return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    Instance *c = check_call(comp, "fmi2SetReal", ST_SET);
    if (!c || bad_vr_args(c, "fmi2SetReal", vr, nvr, value)) return fmi2Error;
    /* Check everything first: a rejected call changes nothing. */
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] >= N_REAL) {
            LOG_ERROR_MSG(c, "fmi2SetReal: unknown value reference %u", (unsigned)vr[i]);
            return fmi2Error;
        }
        const int caus = REAL_CAUSALITY[vr[i]];
        if (caus == CAUSALITY_OUTPUT || caus == CAUSALITY_LOCAL) {
            LOG_ERROR_MSG(c, "fmi2SetReal: %s is %s and cannot be set", REAL_NAMES[vr[i]],
                          caus == CAUSALITY_OUTPUT ? "an output" : "a calculated variable");
            return fmi2Error;
        }
        if (caus == CAUSALITY_PARAMETER && !(c->state & (ST_INSTANTIATED | ST_INIT_MODE))) {
            LOG_ERROR_MSG(c, "fmi2SetReal: %s is a fixed parameter and can only be set before "
                             "fmi2ExitInitializationMode", REAL_NAMES[vr[i]]);
            return fmi2Error;
        }
        if (!isfinite(value[i])) {
            LOG_ERROR_MSG(c, "fmi2SetReal: %s = %g rejected: not a finite number (value kept at %g)",
                          REAL_NAMES[vr[i]], value[i], c->real[vr[i]]);
            return fmi2Error;
        }
        if ((vr[i] == VR_wind_n || vr[i] == VR_wind_e || vr[i] == VR_wind_d) && !(fabs(value[i]) <= WIND_LIMIT)) {
            LOG_ERROR_MSG(c, "fmi2SetReal: %s = %g rejected: beyond +-%g m/s, far outside the incompressible flow "
                             "the model assumes (value kept at %g)", REAL_NAMES[vr[i]], value[i], WIND_LIMIT,
                          c->real[vr[i]]);
            return fmi2Error;
        }
    }
    for (size_t i = 0; i < nvr; i++) c->real[vr[i]] = value[i];
    if (nvr) c->outputs_valid = 0;
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    Instance *c = check_call(comp, "fmi2SetInteger", ST_SET);
    if (!c || bad_vr_args(c, "fmi2SetInteger", vr, nvr, value)) return fmi2Error;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] < INTEGER_VR_BASE || vr[i] >= INTEGER_VR_BASE + N_INTEGER) {
            LOG_ERROR_MSG(c, "fmi2SetInteger: unknown value reference %u", (unsigned)vr[i]);
            return fmi2Error;
        }
        if (!(c->state & (ST_INSTANTIATED | ST_INIT_MODE))) {
            LOG_ERROR_MSG(c, "fmi2SetInteger: %s is a fixed parameter and can only be set before "
                             "fmi2ExitInitializationMode", INTEGER_NAMES[vr[i] - INTEGER_VR_BASE]);
            return fmi2Error;
        }
    }
    for (size_t i = 0; i < nvr; i++) c->integer[vr[i] - INTEGER_VR_BASE] = value[i];
    if (nvr) c->outputs_valid = 0;
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    Instance *c = check_call(comp, "fmi2SetBoolean", ST_SET);
    if (!c || bad_vr_args(c, "fmi2SetBoolean", vr, nvr, value)) return fmi2Error;
    if (nvr > 0) {
        LOG_ERROR_MSG(c, "fmi2SetBoolean: unknown value reference %u (the model has no Boolean variables)",
                      (unsigned)vr[0]);
        return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    Instance *c = check_call(comp, "fmi2SetString", ST_SET);
    if (!c || bad_vr_args(c, "fmi2SetString", vr, nvr, value)) return fmi2Error;
    if (nvr > 0) {
        LOG_ERROR_MSG(c, "fmi2SetString: unknown value reference %u (the model has no String variables)",
                      (unsigned)vr[0]);
        return fmi2Error;
    }
    return fmi2OK;
}

/* ---- FMU state: values, serialised with a layout version and a checksum -------------------- */

typedef struct SavedState {
    uint32_t magic;
    struct SavedState *next, *prev;   /* the instance's list of outstanding states (never serialised) */
    const void *owner;                /* the instance that allocated it */
    FsmState state;
    double real[N_REAL];
    int integer[N_INTEGER];
    double x[NX];
    double time, start_time, tolerance, h_next;
    int tolerance_defined;
    int warned_saturation[4];
} SavedState;

#define SAVED_MAGIC 0x54535331u

static SavedState *new_state(Instance *c) {
    SavedState *s = c->alloc ? (SavedState *)c->alloc(1, sizeof *s) : (SavedState *)calloc(1, sizeof *s);
    if (!s) return NULL;
    memset(s, 0, sizeof *s);
    s->magic = SAVED_MAGIC;
    s->owner = c;
    s->next = c->states;
    if (c->states) c->states->prev = s;
    c->states = s;
    return s;
}

static void free_state(Instance *c, struct SavedState *s) {
    if (s->prev) s->prev->next = s->next;
    else c->states = s->next;
    if (s->next) s->next->prev = s->prev;
    s->magic = 0;
    release(c, s);
}
static const char SER_TAG[8] = {'T', 'S', 'F', 'M', 'U', 'S', 'T', '1'};
/* Layout: tag[8] | u32 N_REAL | u32 N_INTEGER | u32 NX | u32 state | u32 tolerance_defined |
 * u32 warned[4] | f64 real[N_REAL] | i32 integer[N_INTEGER] | f64 x[NX] | f64 time, start_time,
 * tolerance, h_next | u64 FNV-1a checksum of everything before it.  Little-endian IEEE 754. */
#define SER_SIZE (8 + 4 * 9 + 8 * (size_t)N_REAL + 4 * (size_t)N_INTEGER + 8 * (size_t)NX + 8 * 4 + 8)

static void save_to(const Instance *c, SavedState *s) {
    s->state = c->state;
    memcpy(s->real, c->real, sizeof s->real);
    memcpy(s->integer, c->integer, sizeof s->integer);
    memcpy(s->x, c->x, sizeof s->x);
    s->time = c->time;
    s->start_time = c->start_time;
    s->tolerance = c->tolerance;
    s->h_next = c->work.h_next;
    s->tolerance_defined = c->tolerance_defined;
    memcpy(s->warned_saturation, c->warned_saturation, sizeof s->warned_saturation);
}

static void restore_from(Instance *c, const SavedState *s) {
    c->state = s->state;
    memcpy(c->real, s->real, sizeof c->real);
    memcpy(c->integer, s->integer, sizeof c->integer);
    memcpy(c->x, s->x, sizeof c->x);
    c->time = s->time;
    c->start_time = s->start_time;
    c->tolerance = s->tolerance;
    c->tolerance_defined = s->tolerance_defined;
    memset(&c->work, 0, sizeof c->work);
    c->work.h_next = s->h_next;
    memcpy(c->warned_saturation, s->warned_saturation, sizeof c->warned_saturation);
    model_setup(&c->mc, c->real);
    c->const_valid = (c->state & (ST_INITIALIZED | ST_TERMINATED | ST_ERROR)) ? 1 : 0;
    c->outputs_valid = 0;
}

#define ST_STATE_OPS (ST_INSTANTIATED | ST_INIT_MODE | ST_INITIALIZED | ST_ME | ST_TERMINATED | ST_ERROR)

fmi2Status fmi2GetFMUstate(fmi2Component comp, fmi2FMUstate *FMUstate) {
    Instance *c = check_call(comp, "fmi2GetFMUstate", ST_STATE_OPS);
    if (!c) return fmi2Error;
    if (!FMUstate) { LOG_ERROR_MSG(c, "fmi2GetFMUstate: FMUstate is NULL"); return fmi2Error; }
    SavedState *s = (SavedState *)*FMUstate;
    if (s && (s->magic != SAVED_MAGIC || s->owner != c)) {
        LOG_ERROR_MSG(c, "fmi2GetFMUstate: *FMUstate is neither NULL nor a state of this instance");
        return fmi2Error;
    }
    if (!s) {
        s = new_state(c);
        if (!s) { LOG_ERROR_MSG(c, "fmi2GetFMUstate: out of memory"); return fmi2Error; }
    }
    save_to(c, s);
    *FMUstate = s;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component comp, fmi2FMUstate FMUstate) {
    Instance *c = check_call(comp, "fmi2SetFMUstate", ST_STATE_OPS);
    if (!c) return fmi2Error;
    const SavedState *s = (const SavedState *)FMUstate;
    if (!s || s->magic != SAVED_MAGIC) {
        LOG_ERROR_MSG(c, "fmi2SetFMUstate: FMUstate is NULL or not a state of this FMU");
        return fmi2Error;
    }
    if ((c->is_me && (s->state & ST_INITIALIZED)) || (!c->is_me && (s->state & ST_ME))) {
        LOG_ERROR_MSG(c, "fmi2SetFMUstate: a %s state cannot be set in a %s instance",
                      c->is_me ? "Co-Simulation" : "Model Exchange", c->is_me ? "Model Exchange" : "Co-Simulation");
        return fmi2Error;
    }
    restore_from(c, s);
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component comp, fmi2FMUstate *FMUstate) {
    Instance *c = check_call(comp, "fmi2FreeFMUstate", ST_ANY);
    if (!c) return fmi2Error;
    if (!FMUstate) { LOG_ERROR_MSG(c, "fmi2FreeFMUstate: FMUstate is NULL"); return fmi2Error; }
    SavedState *s = (SavedState *)*FMUstate;
    if (!s) return fmi2OK;
    if (s->magic != SAVED_MAGIC || s->owner != c) {
        LOG_ERROR_MSG(c, "fmi2FreeFMUstate: *FMUstate is not a state of this instance");
        return fmi2Error;
    }
    free_state(c, s);
    *FMUstate = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component comp, fmi2FMUstate FMUstate, size_t *size) {
    Instance *c = check_call(comp, "fmi2SerializedFMUstateSize", ST_ANY);
    if (!c) return fmi2Error;
    if (!FMUstate || ((SavedState *)FMUstate)->magic != SAVED_MAGIC || !size) {
        LOG_ERROR_MSG(c, "fmi2SerializedFMUstateSize: FMUstate or size is NULL or invalid");
        return fmi2Error;
    }
    *size = SER_SIZE;
    return fmi2OK;
}

static uint64_t fnv1a(const unsigned char *p, size_t n) {
    uint64_t h = 1469598103934665603ULL;
    for (size_t i = 0; i < n; i++) { h ^= p[i]; h *= 1099511628211ULL; }
    return h;
}

static unsigned char *put_u32(unsigned char *p, uint32_t v) {
    for (int i = 0; i < 4; i++) p[i] = (unsigned char)(v >> (8 * i));
    return p + 4;
}
static unsigned char *put_u64(unsigned char *p, uint64_t v) {
    for (int i = 0; i < 8; i++) p[i] = (unsigned char)(v >> (8 * i));
    return p + 8;
}
static unsigned char *put_f64(unsigned char *p, double d) {
    uint64_t v;
    memcpy(&v, &d, 8);
    return put_u64(p, v);
}
static const unsigned char *get_u32(const unsigned char *p, uint32_t *v) {
    *v = 0;
    for (int i = 0; i < 4; i++) *v |= (uint32_t)p[i] << (8 * i);
    return p + 4;
}
static const unsigned char *get_u64(const unsigned char *p, uint64_t *v) {
    *v = 0;
    for (int i = 0; i < 8; i++) *v |= (uint64_t)p[i] << (8 * i);
    return p + 8;
}
static const unsigned char *get_f64(const unsigned char *p, double *d) {
    uint64_t v;
    p = get_u64(p, &v);
    memcpy(d, &v, 8);
    return p;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component comp, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size) {
    Instance *c = check_call(comp, "fmi2SerializeFMUstate", ST_ANY);
    if (!c) return fmi2Error;
    const SavedState *s = (const SavedState *)FMUstate;
    if (!s || s->magic != SAVED_MAGIC || !serializedState) {
        LOG_ERROR_MSG(c, "fmi2SerializeFMUstate: FMUstate or serializedState is NULL or invalid");
        return fmi2Error;
    }
    if (size < SER_SIZE) {
        LOG_ERROR_MSG(c, "fmi2SerializeFMUstate: buffer of %zu bytes is smaller than the %zu needed", size,
                      (size_t)SER_SIZE);
        return fmi2Error;
    }
    unsigned char *b = (unsigned char *)serializedState, *p = b;
    memcpy(p, SER_TAG, 8);
    p += 8;
    p = put_u32(p, N_REAL);
    p = put_u32(p, N_INTEGER);
    p = put_u32(p, NX);
    p = put_u32(p, (uint32_t)s->state);
    p = put_u32(p, (uint32_t)s->tolerance_defined);
    for (int i = 0; i < 4; i++) p = put_u32(p, (uint32_t)s->warned_saturation[i]);
    for (int i = 0; i < N_REAL; i++) p = put_f64(p, s->real[i]);
    for (int i = 0; i < N_INTEGER; i++) p = put_u32(p, (uint32_t)s->integer[i]);
    for (int i = 0; i < NX; i++) p = put_f64(p, s->x[i]);
    p = put_f64(p, s->time);
    p = put_f64(p, s->start_time);
    p = put_f64(p, s->tolerance);
    p = put_f64(p, s->h_next);
    p = put_u64(p, fnv1a(b, (size_t)(p - b)));
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component comp, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    Instance *c = check_call(comp, "fmi2DeSerializeFMUstate", ST_ANY);
    if (!c) return fmi2Error;
    if (!serializedState || !FMUstate) {
        LOG_ERROR_MSG(c, "fmi2DeSerializeFMUstate: serializedState or FMUstate is NULL");
        return fmi2Error;
    }
    if (size != SER_SIZE) {
        LOG_ERROR_MSG(c, "fmi2DeSerializeFMUstate: %zu bytes given, a state of this FMU has %zu: truncated or "
                         "foreign data rejected", size, (size_t)SER_SIZE);
        return fmi2Error;
    }
    const unsigned char *b = (const unsigned char *)serializedState, *p = b;
    if (memcmp(p, SER_TAG, 8) != 0) {
        LOG_ERROR_MSG(c, "fmi2DeSerializeFMUstate: not a serialized state of this FMU (bad tag)");
        return fmi2Error;
    }
    uint64_t sum;
    get_u64(b + SER_SIZE - 8, &sum);
    if (sum != fnv1a(b, SER_SIZE - 8)) {
        LOG_ERROR_MSG(c, "fmi2DeSerializeFMUstate: checksum mismatch: the serialized state is corrupted");
        return fmi2Error;
    }
    p += 8;
    uint32_t nr, ni, nx, st, told, w[4];
    p = get_u32(p, &nr);
    p = get_u32(p, &ni);
    p = get_u32(p, &nx);
    p = get_u32(p, &st);
    p = get_u32(p, &told);
    for (int i = 0; i < 4; i++) p = get_u32(p, &w[i]);
    if (nr != N_REAL || ni != N_INTEGER || nx != NX) {
        LOG_ERROR_MSG(c, "fmi2DeSerializeFMUstate: layout mismatch (variables %u/%u, states %u)", nr, ni, nx);
        return fmi2Error;
    }
    if (!(st & ST_ANY) || (st & (st - 1)) != 0) {
        LOG_ERROR_MSG(c, "fmi2DeSerializeFMUstate: invalid machine state %u", st);
        return fmi2Error;
    }
    SavedState tmp;
    memset(&tmp, 0, sizeof tmp);
    tmp.state = (FsmState)st;
    tmp.tolerance_defined = told ? 1 : 0;
    for (int i = 0; i < 4; i++) tmp.warned_saturation[i] = w[i] ? 1 : 0;
    for (int i = 0; i < N_REAL; i++) p = get_f64(p, &tmp.real[i]);
    for (int i = 0; i < N_INTEGER; i++) {
        uint32_t v;
        p = get_u32(p, &v);
        tmp.integer[i] = (int)(int32_t)v;
    }
    for (int i = 0; i < NX; i++) p = get_f64(p, &tmp.x[i]);
    p = get_f64(p, &tmp.time);
    p = get_f64(p, &tmp.start_time);
    p = get_f64(p, &tmp.tolerance);
    p = get_f64(p, &tmp.h_next);
    for (int i = 0; i < N_REAL; i++)
        if (REAL_CAUSALITY[i] != CAUSALITY_OUTPUT && !isfinite(tmp.real[i])) {
            LOG_ERROR_MSG(c, "fmi2DeSerializeFMUstate: %s is not finite in the serialized state", REAL_NAMES[i]);
            return fmi2Error;
        }
    for (int i = 0; i < NX; i++)
        if (!isfinite(tmp.x[i])) {
            LOG_ERROR_MSG(c, "fmi2DeSerializeFMUstate: state %d is not finite in the serialized state", i);
            return fmi2Error;
        }
    if (!isfinite(tmp.time) || !isfinite(tmp.h_next) || !isfinite(tmp.tolerance)) {
        LOG_ERROR_MSG(c, "fmi2DeSerializeFMUstate: time or solver data not finite");
        return fmi2Error;
    }
    SavedState *s = (SavedState *)*FMUstate;
    if (s && (s->magic != SAVED_MAGIC || s->owner != c)) {
        LOG_ERROR_MSG(c, "fmi2DeSerializeFMUstate: *FMUstate is neither NULL nor a state of this instance");
        return fmi2Error;
    }
    if (!s) {
        s = new_state(c);
        if (!s) { LOG_ERROR_MSG(c, "fmi2DeSerializeFMUstate: out of memory"); return fmi2Error; }
    }
    tmp.magic = SAVED_MAGIC;
    tmp.owner = s->owner;
    tmp.next = s->next;
    tmp.prev = s->prev;
    *s = tmp;
    *FMUstate = s;
    return fmi2OK;
}

static const int STATE_VR[NX] = {VR_pos_n, VR_pos_e, VR_pos_d, VR_u, VR_v, VR_w, VR_p, VR_q, VR_r,
                                 VR_quat_w, VR_quat_x, VR_quat_y, VR_quat_z};
static const int INPUT_VR[N_MODEL_INPUTS] = {VR_omega1, VR_omega2, VR_delta1, VR_delta2, VR_wind_n, VR_wind_e,
                                             VR_wind_d};

/* Brings x, mc and the saturated inputs up to date (before the end of initialisation the state
 * follows the initial-state parameters). */
static void prepare_eval(Instance *c) {
    if (c->state & (ST_INSTANTIATED | ST_INIT_MODE)) {
        model_initial_state(c->real, c->x);
        model_setup(&c->mc, c->real);
        c->const_valid = 0;
    } else if (!c->const_valid) {
        model_setup(&c->mc, c->real);
        c->const_valid = 1;
    }
    gather_inputs(c);
}

/* J dv by complex-step differentiation of the same equations (model_eqs.h): exact to round-off.
 * Knowns: continuous states (by their state variables) and inputs; unknowns: outputs and state
 * derivatives.  A saturated input has zero derivative. */
fmi2Status fmi2GetDirectionalDerivative(fmi2Component comp, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    Instance *c = check_call(comp, "fmi2GetDirectionalDerivative",
                             ST_INIT_MODE | ST_INITIALIZED | ST_ME | ST_TERMINATED | ST_ERROR);
    if (!c) return fmi2Error;
    if ((nUnknown && (!vUnknown_ref || !dvUnknown)) || (nKnown && (!vKnown_ref || !dvKnown))) {
        LOG_ERROR_MSG(c, "fmi2GetDirectionalDerivative: a reference or value array is NULL");
        return fmi2Error;
    }
    double scale = 0.0;
    for (size_t k = 0; k < nKnown; k++) {
        if (!isfinite(dvKnown[k])) {
            LOG_ERROR_MSG(c, "fmi2GetDirectionalDerivative: dvKnown[%zu] = %g is not finite", k, dvKnown[k]);
            return fmi2Error;
        }
        scale = fmax(scale, fabs(dvKnown[k]));
    }
    for (size_t k = 0; k < nUnknown; k++) {
        if (vUnknown_ref[k] >= N_REAL || (REAL_CAUSALITY[vUnknown_ref[k]] != CAUSALITY_OUTPUT &&
                                         REAL_CAUSALITY[vUnknown_ref[k]] != CAUSALITY_LOCAL)) {
            LOG_ERROR_MSG(c, "fmi2GetDirectionalDerivative: unknown %u is not an output or a state derivative",
                          (unsigned)vUnknown_ref[k]);
            return fmi2Error;
        }
    }
    prepare_eval(c);
    double u[N_MODEL_INPUTS];
    model_pack_inputs(&c->in, u);
    double complex xc[NX], uc[N_MODEL_INPUTS], dxc[NX], outc[N_REAL];
    for (int i = 0; i < NX; i++) xc[i] = c->x[i];
    for (int i = 0; i < N_MODEL_INPUTS; i++) uc[i] = u[i];
    const double h = 1e-30;   /* complex step: no subtraction, so any tiny step is exact */
    for (size_t k = 0; k < nKnown; k++) {
        const fmi2ValueReference vr = vKnown_ref[k];
        const double d = scale > 0.0 ? h * dvKnown[k] / scale : 0.0;
        int found = 0;
        for (int i = 0; i < NX && !found; i++)
            if ((fmi2ValueReference)STATE_VR[i] == vr) { xc[i] += I * d; found = 1; }
        for (int i = 0; i < N_MODEL_INPUTS && !found; i++)
            if ((fmi2ValueReference)INPUT_VR[i] == vr) {
                if (u[i] == c->real[vr]) uc[i] += I * d;   /* not saturated */
                found = 1;
            }
        if (!found) {
            LOG_ERROR_MSG(c, "fmi2GetDirectionalDerivative: known %u is not a continuous state or an input",
                          (unsigned)vr);
            return fmi2Error;
        }
    }
    for (int i = 0; i < N_REAL; i++) outc[i] = 0.0;
    model_eval_cs(&c->mc, uc, xc, dxc, outc);
    for (size_t k = 0; k < nUnknown; k++)
        dvUnknown[k] = scale > 0.0 ? cimag(outc[vUnknown_ref[k]]) / h * scale : 0.0;
    return fmi2OK;
}

/* ---- model exchange ------------------------------------------------------------------------ */

fmi2Status fmi2EnterEventMode(fmi2Component comp) {
    Instance *c = check_call(comp, "fmi2EnterEventMode", ST_EVENT_MODE | ST_CONT_MODE);
    if (!c) return fmi2Error;
    c->state = ST_EVENT_MODE;
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component comp, fmi2EventInfo *info) {
    Instance *c = check_call(comp, "fmi2NewDiscreteStates", ST_EVENT_MODE);
    if (!c) return fmi2Error;
    if (!info) { LOG_ERROR_MSG(c, "fmi2NewDiscreteStates: fmi2EventInfo is NULL"); return fmi2Error; }
    info->newDiscreteStatesNeeded = fmi2False;
    info->terminateSimulation = fmi2False;
    info->nominalsOfContinuousStatesChanged = fmi2False;
    info->valuesOfContinuousStatesChanged = fmi2False;
    info->nextEventTimeDefined = fmi2False;
    info->nextEventTime = 0.0;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component comp) {
    Instance *c = check_call(comp, "fmi2EnterContinuousTimeMode", ST_EVENT_MODE);
    if (!c) return fmi2Error;
    c->state = ST_CONT_MODE;
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component comp, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint;
    Instance *c = check_call(comp, "fmi2CompletedIntegratorStep", ST_CONT_MODE);
    if (!c) return fmi2Error;
    if (!enterEventMode || !terminateSimulation) {
        LOG_ERROR_MSG(c, "fmi2CompletedIntegratorStep: enterEventMode or terminateSimulation is NULL");
        return fmi2Error;
    }
    *enterEventMode = fmi2False;
    *terminateSimulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component comp, fmi2Real time) {
    Instance *c = check_call(comp, "fmi2SetTime", ST_INSTANTIATED | ST_INIT_MODE | ST_ME);
    if (!c) return fmi2Error;
    if (!c->is_me) { LOG_ERROR_MSG(c, "fmi2SetTime: only for Model Exchange instances"); return fmi2Error; }
    if (!isfinite(time)) { LOG_ERROR_MSG(c, "fmi2SetTime: time = %g is not finite", time); return fmi2Error; }
    c->time = time;
    return fmi2OK;
}

static int check_nx(Instance *c, const char *fn, const void *p, size_t nx) {
    if (!c->is_me) { LOG_ERROR_MSG(c, "%s: only for Model Exchange instances", fn); return 1; }
    if (!p && nx) { LOG_ERROR_MSG(c, "%s: array is NULL", fn); return 1; }
    if (nx != NX) { LOG_ERROR_MSG(c, "%s: nx = %zu but the model has %d continuous states", fn, nx, NX); return 1; }
    return 0;
}

fmi2Status fmi2SetContinuousStates(fmi2Component comp, const fmi2Real x[], size_t nx) {
    Instance *c = check_call(comp, "fmi2SetContinuousStates", ST_ME);
    if (!c || check_nx(c, "fmi2SetContinuousStates", x, nx)) return fmi2Error;
    for (size_t i = 0; i < nx; i++)
        if (!isfinite(x[i])) {
            LOG_ERROR_MSG(c, "fmi2SetContinuousStates: x[%zu] (%s) = %g rejected: not finite", i,
                          REAL_NAMES[STATE_VR[i]], x[i]);
            return fmi2Error;
        }
    memcpy(c->x, x, sizeof c->x);
    c->outputs_valid = 0;
    return fmi2OK;
}

fmi2Status fmi2GetContinuousStates(fmi2Component comp, fmi2Real x[], size_t nx) {
    Instance *c = check_call(comp, "fmi2GetContinuousStates", ST_INIT_MODE | ST_ME | ST_TERMINATED | ST_ERROR);
    if (!c || check_nx(c, "fmi2GetContinuousStates", x, nx)) return fmi2Error;
    if (c->state & ST_INIT_MODE) model_initial_state(c->real, c->x);
    memcpy(x, c->x, sizeof c->x);
    return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component comp, fmi2Real derivatives[], size_t nx) {
    Instance *c = check_call(comp, "fmi2GetDerivatives", ST_INIT_MODE | ST_ME | ST_TERMINATED | ST_ERROR);
    if (!c || check_nx(c, "fmi2GetDerivatives", derivatives, nx)) return fmi2Error;
    prepare_eval(c);
    model_rhs(&c->mc, &c->in, c->x, derivatives);
    return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component comp, fmi2Real x_nominal[], size_t nx) {
    Instance *c = check_call(comp, "fmi2GetNominalsOfContinuousStates", ST_ANY);
    if (!c || check_nx(c, "fmi2GetNominalsOfContinuousStates", x_nominal, nx)) return fmi2Error;
    for (size_t i = 0; i < nx; i++) x_nominal[i] = 1.0;
    return fmi2OK;
}

fmi2Status fmi2GetEventIndicators(fmi2Component comp, fmi2Real eventIndicators[], size_t ni) {
    Instance *c = check_call(comp, "fmi2GetEventIndicators", ST_INIT_MODE | ST_ME | ST_TERMINATED | ST_ERROR);
    if (!c) return fmi2Error;
    (void)eventIndicators;
    if (!c->is_me) { LOG_ERROR_MSG(c, "fmi2GetEventIndicators: only for Model Exchange instances"); return fmi2Error; }
    if (ni != 0) {
        LOG_ERROR_MSG(c, "fmi2GetEventIndicators: ni = %zu but the model has no event indicators", ni);
        return fmi2Error;
    }
    return fmi2OK;
}

/* ---- co-simulation ------------------------------------------------------------------------- */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr; (void)nvr; (void)order; (void)value;
    Instance *c = check_call(comp, "fmi2SetRealInputDerivatives", ST_ANY);
    if (!c) return fmi2Error;
    LOG_ERROR_MSG(c, "fmi2SetRealInputDerivatives: not supported (canInterpolateInputs=false)");
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)vr; (void)nvr; (void)order; (void)value;
    Instance *c = check_call(comp, "fmi2GetRealOutputDerivatives", ST_ANY);
    if (!c) return fmi2Error;
    LOG_ERROR_MSG(c, "fmi2GetRealOutputDerivatives: not supported (maxOutputDerivativeOrder=0)");
    return fmi2Error;
}

fmi2Status fmi2DoStep(fmi2Component comp, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    (void)noSetFMUStatePriorToCurrentPoint;
    Instance *c = check_call(comp, "fmi2DoStep", ST_STEP_COMPLETE);
    if (!c) return fmi2Error;
    const double h = communicationStepSize, t0 = currentCommunicationPoint;
    if (!(isfinite(h) && h > 0.0)) {
        LOG_ERROR_MSG(c, "fmi2DoStep: communicationStepSize = %g must be a finite number > 0", h);
        return fmi2Error;
    }
    if (!isfinite(t0) || fabs(t0 - c->time) > 1e-9 * fmax(1.0, fabs(c->time))) {
        LOG_ERROR_MSG(c, "fmi2DoStep: currentCommunicationPoint = %.17g does not match the FMU time %.17g", t0,
                      c->time);
        return fmi2Error;
    }
    if (!c->const_valid) {
        model_setup(&c->mc, c->real);
        c->const_valid = 1;
    }
    gather_inputs(c);
    RhsCtx ctx = {&c->mc, &c->in};
    memcpy(c->x_backup, c->x, sizeof c->x);
    const double h_next_backup = c->work.h_next;
    int rc;
    if (c->integer[VR_solver - INTEGER_VR_BASE] == 1) {
        rc = rk4_integrate(&c->work, rhs_cb, &ctx, c->x, t0, t0 + h, c->real[VR_fixed_step]);
    } else {
        const double tol = c->tolerance_defined ? c->tolerance : c->real[VR_default_tolerance];
        rc = dopri5_integrate(&c->work, rhs_cb, &ctx, c->x, t0, t0 + h, tol, tol, c->real[VR_max_step]);
    }
    if (rc != SOLVER_OK) {
        memcpy(c->x, c->x_backup, sizeof c->x);
        c->work.h_next = h_next_backup;
        static const char *const why[] = {"ok", "step size underflow", "non-finite state",
                                          "too many internal steps"};
        LOG_ERROR_MSG(c, "fmi2DoStep: integration from t = %.17g over %g s failed (%s); the state is left at the "
                         "start of the step", t0, h, why[rc]);
        return fmi2Error;
    }
    c->time = t0 + h;
    c->outputs_valid = 0;
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component comp) {
    Instance *c = check_call(comp, "fmi2CancelStep", ST_ANY);
    if (!c) return fmi2Error;
    LOG_ERROR_MSG(c, "fmi2CancelStep: fmi2DoStep never returns fmi2Pending, there is nothing to cancel");
    return fmi2Error;
}

fmi2Status fmi2GetStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Status *value) {
    Instance *c = check_call(comp, "fmi2GetStatus", ST_INITIALIZED | ST_TERMINATED | ST_ERROR);
    if (!c) return fmi2Error;
    (void)s;
    (void)value;
    LOG_ERROR_MSG(c, "fmi2GetStatus: only meaningful after fmi2Pending, which this FMU never returns");
    return fmi2Discard;
}

fmi2Status fmi2GetRealStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Real *value) {
    Instance *c = check_call(comp, "fmi2GetRealStatus", ST_INITIALIZED | ST_TERMINATED | ST_ERROR);
    if (!c) return fmi2Error;
    if (!value) { LOG_ERROR_MSG(c, "fmi2GetRealStatus: value is NULL"); return fmi2Error; }
    if (s != fmi2LastSuccessfulTime) {
        LOG_ERROR_MSG(c, "fmi2GetRealStatus: status kind %d is not a Real status", (int)s);
        return fmi2Error;
    }
    *value = c->time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Integer *value) {
    (void)s; (void)value;
    Instance *c = check_call(comp, "fmi2GetIntegerStatus", ST_INITIALIZED | ST_TERMINATED | ST_ERROR);
    if (!c) return fmi2Error;
    LOG_ERROR_MSG(c, "fmi2GetIntegerStatus: there is no Integer status");
    return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Boolean *value) {
    Instance *c = check_call(comp, "fmi2GetBooleanStatus", ST_INITIALIZED | ST_TERMINATED | ST_ERROR);
    if (!c) return fmi2Error;
    if (!value) { LOG_ERROR_MSG(c, "fmi2GetBooleanStatus: value is NULL"); return fmi2Error; }
    if (s != fmi2Terminated) {
        LOG_ERROR_MSG(c, "fmi2GetBooleanStatus: status kind %d is not a Boolean status", (int)s);
        return fmi2Discard;
    }
    *value = fmi2False; /* the model never asks to end the simulation */
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component comp, const fmi2StatusKind s, fmi2String *value) {
    (void)s; (void)value;
    Instance *c = check_call(comp, "fmi2GetStringStatus", ST_INITIALIZED | ST_TERMINATED | ST_ERROR);
    if (!c) return fmi2Error;
    LOG_ERROR_MSG(c, "fmi2GetStringStatus: there is no String status");
    return fmi2Discard;
}
