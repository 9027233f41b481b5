/* The model-independent instance core (fmu_core.h): the FMI 2.0 and FMI 3.0 layers are thin
 * wrappers over these functions, and the model plugs in through fmu_model.h.
 *
 * Deliberate leniencies (docs/fmi.md): a rejected argument (NaN input, unknown value reference, bad
 * step size, bad parameters at ExitInitializationMode) returns an error, logs why and leaves the
 * instance as it was, so that the importer can correct the call or terminate cleanly. */
#if defined(_WIN32) && !defined(__USE_MINGW_ANSI_STDIO)
#define __USE_MINGW_ANSI_STDIO 1   /* C99 printf (%zu) from mingw rather than msvcrt's */
#endif
#include "fmu_core.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

const char *const FMU_LOG_CATEGORY_NAMES[N_LOG_CATEGORIES] = {"logStatusWarning", "logStatusError", "logCalls"};

#define INSTANCE_MAGIC 0x54534d31u /* "TSM1": catches a pointer that is not one of our instances */
#define SAVED_MAGIC 0x54535331u

/* ---- logging (the message is never used as a format string) ------------------------------ */

void fmu_log(const FmuInstance *c, FmuStatus status, int category, const char *fmt, ...) {
    if (!c || !c->log) return;
    if (category == LOG_CALLS && !c->log_on[LOG_CALLS]) return;
    if (category == LOG_WARNING && !c->log_on[LOG_WARNING]) return;
    char buf[1024];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    c->log(c, status, FMU_LOG_CATEGORY_NAMES[category], buf);
}

static const char *state_name(const FmuInstance *c, FmuState s) {
    for (int i = 0; i < 8; i++)
        if (s == (FmuState)(1 << i)) return c->state_names[i];
    return "unknown";
}

FmuInstance *fmu_check(void *handle, const char *fn, unsigned allowed) {
    FmuInstance *c = (FmuInstance *)handle;
    if (!c || c->magic != INSTANCE_MAGIC) return NULL;
    if (!(c->state & allowed)) {
        FMU_ERR(c, "%s: illegal call sequence: not allowed in state '%s'", fn, state_name(c, c->state));
        return NULL;
    }
    fmu_log(c, FMU_OK, LOG_CALLS, "%s", fn);
    return c;
}

/* ---- memory --------------------------------------------------------------------------------- */

void *fmu_alloc(const FmuInstance *c, size_t size) {
    void *p = c->alloc ? c->alloc(1, size) : calloc(1, size);
    if (p) memset(p, 0, size);
    return p;
}

void fmu_release(const FmuInstance *c, void *p) {
    if (!p) return;
    if (c->free_mem) c->free_mem(p);
    else free(p);
}

/* ---- helpers ------------------------------------------------------------------------------ */

static void reset_values(FmuInstance *c) {
    memcpy(c->real, c->real_start, sizeof c->real);
#if N_INTEGER > 0
    memcpy(c->integer, c->integer_start, sizeof(int) * N_INTEGER);
#endif
    c->time = 0.0;
    c->start_time = 0.0;
    c->tolerance_defined = 0;
    c->tolerance = 0.0;
    c->outputs_valid = 0;
    c->const_valid = 0;
    FMU_MODEL.reset(c);
#if N_STATES > 0
    FMU_MODEL.initial_state(c, c->x);
#endif
}

/* Brings x, the derived constants and the model's inputs up to date (before the end of
 * initialisation the state follows the initial-state parameters). */
static void prepare_eval(FmuInstance *c) {
    if (c->state & (ST_INSTANTIATED | ST_INIT_MODE)) {
#if N_STATES > 0
        FMU_MODEL.initial_state(c, c->x);
#endif
        FMU_MODEL.setup(c);
        c->const_valid = 0;
    } else if (!c->const_valid) {
        FMU_MODEL.setup(c);
        c->const_valid = 1;
    }
    FMU_MODEL.inputs(c);
}

static void update_outputs(FmuInstance *c) {
    if (c->outputs_valid) return;
    prepare_eval(c);
    FMU_MODEL.outputs(c);
    c->outputs_valid = 1;
}

int fmu_bad_vr_args(const FmuInstance *c, const char *fn, const unsigned vr[], size_t nvr, const void *value) {
    if (nvr == 0) return 0;
    if (!vr) { FMU_ERR(c, "%s: vr is NULL but nvr = %zu", fn, nvr); return 1; }
    if (!value) { FMU_ERR(c, "%s: value is NULL but nvr = %zu", fn, nvr); return 1; }
    return 0;
}

/* ---- instance life ------------------------------------------------------------------------- */

FmuInstance *fmu_create(const char *name, const char *api, int is_me, FmuLogFn log, FmuAnyFn layer_logger,
                        void *layer_env, FmuAllocFn alloc, FmuFreeFn free_mem, const char *const *state_names) {
    if ((alloc == NULL) != (free_mem == NULL)) { alloc = NULL; free_mem = NULL; }
    FmuInstance *c = alloc ? (FmuInstance *)alloc(1, sizeof(FmuInstance)) : (FmuInstance *)calloc(1, sizeof(FmuInstance));
    size_t nlen = strlen(name) + 1;
    char *nm = c ? (alloc ? (char *)alloc(nlen, 1) : (char *)calloc(nlen, 1)) : NULL;
    if (!c || !nm) {
        if (c) { if (free_mem) free_mem(c); else free(c); }
        return NULL;
    }
    memset(c, 0, sizeof *c);
    memcpy(nm, name, nlen);
    c->magic = INSTANCE_MAGIC;
    c->name = nm;
    c->api = api;
    c->log = log;
    c->layer_logger = layer_logger;
    c->layer_env = layer_env;
    c->alloc = alloc;
    c->free_mem = free_mem;
    c->state_names = state_names;
    c->log_on[LOG_WARNING] = 1;
    c->log_on[LOG_ERROR] = 1;
    c->log_on[LOG_CALLS] = 0;
    c->state = ST_INSTANTIATED;
    c->is_me = is_me;
    memcpy(c->real_start, REAL_START, sizeof c->real_start);
#if N_INTEGER > 0
    memcpy(c->integer_start, INTEGER_START, sizeof(int) * N_INTEGER);
#endif
    reset_values(c);
    return c;
}

void fmu_restart_values(FmuInstance *c) { reset_values(c); }

static int hex_digit(char ch) {
    if (ch >= '0' && ch <= '9') return ch - '0';
    if (ch >= 'a' && ch <= 'f') return ch - 'a' + 10;
    if (ch >= 'A' && ch <= 'F') return ch - 'A' + 10;
    return -1;
}

const char *fmu_path_from_uri(const char *uri, char *buf, size_t len) {
    if (!uri || !uri[0] || len == 0) return NULL;
    const char *p = uri;
    if (strncmp(p, "file:", 5) == 0) {
        p += 5;
        if (strncmp(p, "//localhost/", 12) == 0) p += 11;
        else if (strncmp(p, "///", 3) == 0) p += 2;
        /* file:///C:/dir -> C:/dir (a drive letter after the slash) */
        if (p[0] == '/' && ((p[1] >= 'A' && p[1] <= 'Z') || (p[1] >= 'a' && p[1] <= 'z')) && p[2] == ':') p++;
    }
    size_t n = 0;
    for (; *p; p++) {
        char ch = *p;
        if (ch == '%' && hex_digit(p[1]) >= 0 && hex_digit(p[2]) >= 0) {
            ch = (char)(hex_digit(p[1]) * 16 + hex_digit(p[2]));
            p += 2;
        }
        if (n + 1 >= len) return NULL;
        buf[n++] = ch;
    }
    buf[n] = '\0';
    return buf;
}

FmuStatus fmu_load_resources(FmuInstance *c, const char *fn, const char *resource_dir) {
    if (!FMU_MODEL.load_resources) return FMU_OK;
    char msg[512];
    if (FMU_MODEL.load_resources(c, resource_dir, msg, sizeof msg) != 0) {
        FMU_ERR(c, "%s: %s", fn, msg);
        return FMU_ERROR;
    }
    return FMU_OK;
}

typedef struct FmuSavedState {
    uint32_t magic;
    struct FmuSavedState *next, *prev;   /* the instance's list of outstanding states (never serialised) */
    const void *owner;                   /* the instance that allocated it */
    FmuState state;
    double real[N_REAL];
    int integer[FMU_DIM(N_INTEGER)];
    double x[FMU_DIM(N_STATES)];
    double time, start_time, tolerance;
    int tolerance_defined;
    double persist_real[FMU_DIM(MODEL_PERSIST_REALS)];
    int persist_int[FMU_DIM(MODEL_PERSIST_INTS)];
} SavedState;

static void free_state(FmuInstance *c, SavedState *s) {
    if (s->prev) s->prev->next = s->next;
    else c->states = s->next;
    if (s->next) s->next->prev = s->prev;
    s->magic = 0;
    fmu_release(c, s);
}

void fmu_free(FmuInstance *c) {
    if (!c || c->magic != INSTANCE_MAGIC) return;
    c->magic = 0;
    while (c->states) free_state(c, c->states);
    if (FMU_MODEL.free_resources) FMU_MODEL.free_resources(c);
    fmu_release(c, c->name);
    c->name = NULL;
    fmu_release(c, c);
}

/* ---- common functions -------------------------------------------------------------------- */

FmuStatus fmu_set_debug_logging(FmuInstance *c, const char *fn, int on, size_t n, const char *const categories[]) {
    if (n == 0) {
        for (int i = 0; i < N_LOG_CATEGORIES; i++) c->log_on[i] = on ? 1 : 0;
        c->log_on[LOG_ERROR] = 1;
        return FMU_OK;
    }
    if (!categories) {
        FMU_ERR(c, "%s: categories is NULL but nCategories = %zu", fn, n);
        return FMU_ERROR;
    }
    for (size_t i = 0; i < n; i++) {
        int found = -1;
        for (int k = 0; k < N_LOG_CATEGORIES; k++)
            if (categories[i] && strcmp(categories[i], FMU_LOG_CATEGORY_NAMES[k]) == 0) found = k;
        if (found < 0) {
            FMU_ERR(c, "%s: unknown log category '%s' (known: logStatusWarning, logStatusError, logCalls)", fn,
                    categories[i] ? categories[i] : "(null)");
            return FMU_ERROR;
        }
    }
    for (size_t i = 0; i < n; i++)
        for (int k = 0; k < N_LOG_CATEGORIES; k++)
            if (strcmp(categories[i], FMU_LOG_CATEGORY_NAMES[k]) == 0) c->log_on[k] = on ? 1 : 0;
    c->log_on[LOG_ERROR] = 1;   /* errors are always reported */
    return FMU_OK;
}

FmuStatus fmu_setup_experiment(FmuInstance *c, const char *fn, int tolerance_defined, double tolerance,
                               double start_time) {
    if (!isfinite(start_time)) {
        FMU_ERR(c, "%s: startTime = %g is not finite", fn, start_time);
        return FMU_ERROR;
    }
    if (tolerance_defined && !(isfinite(tolerance) && tolerance > 0.0 && tolerance < 1.0)) {
        FMU_ERR(c, "%s: tolerance = %g must be in (0, 1)", fn, tolerance);
        return FMU_ERROR;
    }
    c->tolerance_defined = tolerance_defined ? 1 : 0;
    c->tolerance = tolerance_defined ? tolerance : 0.0;
    c->start_time = start_time;
    c->time = start_time;
    return FMU_OK;
}

FmuStatus fmu_enter_initialization(FmuInstance *c) {
    c->state = ST_INIT_MODE;
    c->outputs_valid = 0;
    return FMU_OK;
}

FmuStatus fmu_exit_initialization(FmuInstance *c, const char *fn) {
    char msg[512];
    if (FMU_MODEL.check(c, msg, sizeof msg) != 0) {
        /* Stay in initialization mode: the importer may fix the parameter and call again. */
        FMU_ERR(c, "%s: %s", fn, msg);
        return FMU_ERROR;
    }
    FMU_MODEL.setup(c);
    c->const_valid = 1;
#if N_STATES > 0
    FMU_MODEL.initial_state(c, c->x);
#endif
    FMU_MODEL.start(c);
    c->time = c->start_time;
    c->state = c->is_me ? ST_EVENT_MODE : ST_STEP_COMPLETE;
    c->outputs_valid = 0;
    return FMU_OK;
}

FmuStatus fmu_terminate(FmuInstance *c) {
    c->state = ST_TERMINATED;
    return FMU_OK;
}

FmuStatus fmu_reset(FmuInstance *c) {
    c->state = ST_INSTANTIATED;
    reset_values(c);
    return FMU_OK;
}

/* ---- get / set ----------------------------------------------------------------------------- */

FmuStatus fmu_get_real(FmuInstance *c, const char *fn, const unsigned vr[], size_t nvr, double value[]) {
    if (fmu_bad_vr_args(c, fn, vr, nvr, value)) return FMU_ERROR;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] >= N_REAL && !(c->has_time_variable && vr[i] == VR_TIME)) {
            FMU_ERR(c, "%s: unknown value reference %u", fn, vr[i]);
            return FMU_ERROR;
        }
    }
    update_outputs(c);
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] >= N_REAL) continue;   /* time */
        const double v = c->real[vr[i]];
        if (!isfinite(v)) {   /* never a silent NaN: say which output and why */
            const int early = (c->state & (ST_INSTANTIATED | ST_INIT_MODE)) != 0;
            FMU_ERR(c, "%s: %s is not finite (%g): the state or the parameters are outside the model's range%s%s%s", fn,
                    REAL_NAMES[vr[i]], v, early ? " (parameters are checked at " : "", early ? c->api : "",
                    early ? "ExitInitializationMode)" : "");
            return FMU_ERROR;
        }
    }
    for (size_t i = 0; i < nvr; i++) value[i] = vr[i] >= N_REAL ? c->time : c->real[vr[i]];
    return FMU_OK;
}

static const char *settable(const FmuInstance *c, int causality, const char *name, char *msg, size_t len) {
    if (causality == CAUSALITY_OUTPUT || causality == CAUSALITY_LOCAL) {
        snprintf(msg, len, "%s is %s and cannot be set", name,
                 causality == CAUSALITY_OUTPUT ? "an output" : "a calculated variable");
        return msg;
    }
    if (causality == CAUSALITY_PARAMETER && !(c->state & (ST_INSTANTIATED | ST_INIT_MODE))) {
        snprintf(msg, len, "%s is a fixed parameter and can only be set before %sExitInitializationMode", name,
                 c->api);
        return msg;
    }
    return NULL;
}

FmuStatus fmu_set_real(FmuInstance *c, const char *fn, const unsigned vr[], size_t nvr, const double value[]) {
    if (fmu_bad_vr_args(c, fn, vr, nvr, value)) return FMU_ERROR;
    char msg[512];
    /* Check everything first: a rejected call changes nothing. */
    for (size_t i = 0; i < nvr; i++) {
        if (c->has_time_variable && vr[i] == VR_TIME) {
            FMU_ERR(c, "%s: time is the independent variable and cannot be set (%sSetTime sets it in Model "
                       "Exchange)", fn, c->api);
            return FMU_ERROR;
        }
        if (vr[i] >= N_REAL) {
            FMU_ERR(c, "%s: unknown value reference %u", fn, vr[i]);
            return FMU_ERROR;
        }
        if (settable(c, REAL_CAUSALITY[vr[i]], REAL_NAMES[vr[i]], msg, sizeof msg)) {
            FMU_ERR(c, "%s: %s", fn, msg);
            return FMU_ERROR;
        }
        if (!isfinite(value[i])) {
            FMU_ERR(c, "%s: %s = %g rejected: not a finite number (value kept at %g)", fn, REAL_NAMES[vr[i]], value[i],
                    c->real[vr[i]]);
            return FMU_ERROR;
        }
        if (FMU_MODEL.check_value && FMU_MODEL.check_value(c, vr[i], value[i], msg, sizeof msg) != 0) {
            FMU_ERR(c, "%s: %s", fn, msg);
            return FMU_ERROR;
        }
    }
    for (size_t i = 0; i < nvr; i++) c->real[vr[i]] = value[i];
    if (nvr) c->outputs_valid = 0;
    return FMU_OK;
}

static int integer_index(unsigned vr) {
    return (vr >= INTEGER_VR_BASE && vr < INTEGER_VR_BASE + N_INTEGER) ? (int)(vr - INTEGER_VR_BASE) : -1;
}

FmuStatus fmu_get_integer(FmuInstance *c, const char *fn, const unsigned vr[], size_t nvr, int value[]) {
    if (fmu_bad_vr_args(c, fn, vr, nvr, value)) return FMU_ERROR;
    int calculated = 0;
    for (size_t i = 0; i < nvr; i++) {
        const int k = integer_index(vr[i]);
        if (k < 0) {
            FMU_ERR(c, "%s: unknown value reference %u", fn, vr[i]);
            return FMU_ERROR;
        }
        if (INTEGER_CAUSALITY[k] == CAUSALITY_OUTPUT || INTEGER_CAUSALITY[k] == CAUSALITY_LOCAL) calculated = 1;
    }
    if (calculated) update_outputs(c);
    for (size_t i = 0; i < nvr; i++) value[i] = c->integer[vr[i] - INTEGER_VR_BASE];
    return FMU_OK;
}

FmuStatus fmu_set_integer(FmuInstance *c, const char *fn, const unsigned vr[], size_t nvr, const int value[]) {
    if (fmu_bad_vr_args(c, fn, vr, nvr, value)) return FMU_ERROR;
    char msg[512];
    for (size_t i = 0; i < nvr; i++) {
        const int k = integer_index(vr[i]);
        if (k < 0) {
            FMU_ERR(c, "%s: unknown value reference %u", fn, vr[i]);
            return FMU_ERROR;
        }
        if (settable(c, INTEGER_CAUSALITY[k], INTEGER_NAMES[k], msg, sizeof msg)) {
            FMU_ERR(c, "%s: %s", fn, msg);
            return FMU_ERROR;
        }
    }
    for (size_t i = 0; i < nvr; i++) c->integer[vr[i] - INTEGER_VR_BASE] = value[i];
    if (nvr) c->outputs_valid = 0;
    return FMU_OK;
}

FmuStatus fmu_no_variables(const FmuInstance *c, const char *fn, const char *type, const unsigned vr[], size_t nvr,
                           const void *value) {
    if (fmu_bad_vr_args(c, fn, vr, nvr, value)) return FMU_ERROR;
    if (nvr > 0) {
        FMU_ERR(c, "%s: unknown value reference %u (the model has no %s variables)", fn, vr[0], type);
        return FMU_ERROR;
    }
    return FMU_OK;
}

/* ---- FMU state: values, serialised with a layout version and a checksum -------------------- */

static SavedState *new_state(FmuInstance *c) {
    SavedState *s = (SavedState *)fmu_alloc(c, sizeof *s);
    if (!s) return NULL;
    s->magic = SAVED_MAGIC;
    s->owner = c;
    s->next = c->states;
    if (c->states) c->states->prev = s;
    c->states = s;
    return s;
}

static const char SER_TAG[8] = {'T', 'S', 'F', 'M', 'U', 'S', 'T', '1'};
/* Layout: tag[8] | u32 N_REAL | u32 N_INTEGER | u32 N_STATES | u32 state | u32 tolerance_defined |
 * i32 persist_int[MODEL_PERSIST_INTS] | f64 real[N_REAL] | i32 integer[N_INTEGER] | f64 x[N_STATES] |
 * f64 time, start_time, tolerance | f64 persist_real[MODEL_PERSIST_REALS] | u64 FNV-1a checksum of
 * everything before it.  Little-endian IEEE 754, the same on every platform. */
#define SER_SIZE (8 + 4 * (5 + (size_t)MODEL_PERSIST_INTS) + 8 * (size_t)N_REAL + 4 * (size_t)N_INTEGER + \
                  8 * (size_t)N_STATES + 8 * 3 + 8 * (size_t)MODEL_PERSIST_REALS + 8)

static void save_to(const FmuInstance *c, SavedState *s) {
    s->state = c->state;
    memcpy(s->real, c->real, sizeof s->real);
    memcpy(s->integer, c->integer, sizeof s->integer);
    memcpy(s->x, c->x, sizeof s->x);
    s->time = c->time;
    s->start_time = c->start_time;
    s->tolerance = c->tolerance;
    s->tolerance_defined = c->tolerance_defined;
    FMU_MODEL.save(c, s->persist_real, s->persist_int);
}

static void restore_from(FmuInstance *c, const SavedState *s) {
    c->state = s->state;
    memcpy(c->real, s->real, sizeof c->real);
    memcpy(c->integer, s->integer, sizeof c->integer);
    memcpy(c->x, s->x, sizeof c->x);
    c->time = s->time;
    c->start_time = s->start_time;
    c->tolerance = s->tolerance;
    c->tolerance_defined = s->tolerance_defined;
    FMU_MODEL.load(c, s->persist_real, s->persist_int);
    FMU_MODEL.setup(c);
    c->const_valid = (c->state & (ST_INITIALIZED | ST_TERMINATED | ST_ERROR)) ? 1 : 0;
    c->outputs_valid = 0;
}

FmuStatus fmu_get_state(FmuInstance *c, const char *fn, void **state) {
    if (!state) { FMU_ERR(c, "%s: FMUstate is NULL", fn); return FMU_ERROR; }
    SavedState *s = (SavedState *)*state;
    if (s && (s->magic != SAVED_MAGIC || s->owner != c)) {
        FMU_ERR(c, "%s: *FMUstate is neither NULL nor a state of this instance", fn);
        return FMU_ERROR;
    }
    if (!s) {
        s = new_state(c);
        if (!s) { FMU_ERR(c, "%s: out of memory", fn); return FMU_ERROR; }
    }
    save_to(c, s);
    *state = s;
    return FMU_OK;
}

FmuStatus fmu_set_state(FmuInstance *c, const char *fn, const void *state) {
    const SavedState *s = (const SavedState *)state;
    if (!s || s->magic != SAVED_MAGIC) {
        FMU_ERR(c, "%s: FMUstate is NULL or not a state of this FMU", fn);
        return FMU_ERROR;
    }
    if ((c->is_me && (s->state & ST_INITIALIZED)) || (!c->is_me && (s->state & ST_ME))) {
        FMU_ERR(c, "%s: a %s state cannot be set in a %s instance", fn, c->is_me ? "Co-Simulation" : "Model Exchange",
                c->is_me ? "Model Exchange" : "Co-Simulation");
        return FMU_ERROR;
    }
    /* A state of another instance may hold parameters that this one's data refuses (the controller:
     * a profile its data file does not have): the same check as at ExitInitializationMode, or the
     * instance stays as it was. */
    SavedState old;
    save_to(c, &old);
    restore_from(c, s);
    char msg[512];
    if ((c->state & (ST_INITIALIZED | ST_TERMINATED)) && FMU_MODEL.check(c, msg, sizeof msg) != 0) {
        restore_from(c, &old);
        FMU_ERR(c, "%s: the state is refused: %s", fn, msg);
        return FMU_ERROR;
    }
    return FMU_OK;
}

FmuStatus fmu_free_state(FmuInstance *c, const char *fn, void **state) {
    if (!state) { FMU_ERR(c, "%s: FMUstate is NULL", fn); return FMU_ERROR; }
    SavedState *s = (SavedState *)*state;
    if (!s) return FMU_OK;
    if (s->magic != SAVED_MAGIC || s->owner != c) {
        FMU_ERR(c, "%s: *FMUstate is not a state of this instance", fn);
        return FMU_ERROR;
    }
    free_state(c, s);
    *state = NULL;
    return FMU_OK;
}

FmuStatus fmu_state_size(FmuInstance *c, const char *fn, const void *state, size_t *size) {
    if (!state || ((const SavedState *)state)->magic != SAVED_MAGIC || !size) {
        FMU_ERR(c, "%s: FMUstate or size is NULL or invalid", fn);
        return FMU_ERROR;
    }
    *size = SER_SIZE;
    return FMU_OK;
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

FmuStatus fmu_serialize_state(FmuInstance *c, const char *fn, const void *state, unsigned char *buf, size_t size) {
    const SavedState *s = (const SavedState *)state;
    if (!s || s->magic != SAVED_MAGIC || !buf) {
        FMU_ERR(c, "%s: FMUstate or serializedState is NULL or invalid", fn);
        return FMU_ERROR;
    }
    if (size < SER_SIZE) {
        FMU_ERR(c, "%s: buffer of %zu bytes is smaller than the %zu needed", fn, size, (size_t)SER_SIZE);
        return FMU_ERROR;
    }
    unsigned char *p = buf;
    memcpy(p, SER_TAG, 8);
    p += 8;
    p = put_u32(p, N_REAL);
    p = put_u32(p, N_INTEGER);
    p = put_u32(p, N_STATES);
    p = put_u32(p, (uint32_t)s->state);
    p = put_u32(p, (uint32_t)s->tolerance_defined);
    for (int i = 0; i < MODEL_PERSIST_INTS; i++) p = put_u32(p, (uint32_t)s->persist_int[i]);
    for (int i = 0; i < N_REAL; i++) p = put_f64(p, s->real[i]);
    for (int i = 0; i < N_INTEGER; i++) p = put_u32(p, (uint32_t)s->integer[i]);
    for (int i = 0; i < N_STATES; i++) p = put_f64(p, s->x[i]);
    p = put_f64(p, s->time);
    p = put_f64(p, s->start_time);
    p = put_f64(p, s->tolerance);
    for (int i = 0; i < MODEL_PERSIST_REALS; i++) p = put_f64(p, s->persist_real[i]);
    p = put_u64(p, fnv1a(buf, (size_t)(p - buf)));
    return FMU_OK;
}

FmuStatus fmu_deserialize_state(FmuInstance *c, const char *fn, const unsigned char *buf, size_t size, void **state) {
    if (!buf || !state) {
        FMU_ERR(c, "%s: serializedState or FMUstate is NULL", fn);
        return FMU_ERROR;
    }
    if (size != SER_SIZE) {
        FMU_ERR(c, "%s: %zu bytes given, a state of this FMU has %zu: truncated or foreign data rejected", fn, size,
                (size_t)SER_SIZE);
        return FMU_ERROR;
    }
    const unsigned char *p = buf;
    if (memcmp(p, SER_TAG, 8) != 0) {
        FMU_ERR(c, "%s: not a serialized state of this FMU (bad tag)", fn);
        return FMU_ERROR;
    }
    uint64_t sum;
    get_u64(buf + SER_SIZE - 8, &sum);
    if (sum != fnv1a(buf, SER_SIZE - 8)) {
        FMU_ERR(c, "%s: checksum mismatch: the serialized state is corrupted", fn);
        return FMU_ERROR;
    }
    p += 8;
    uint32_t nr, ni, nx, st, told;
    p = get_u32(p, &nr);
    p = get_u32(p, &ni);
    p = get_u32(p, &nx);
    p = get_u32(p, &st);
    p = get_u32(p, &told);
    SavedState tmp;
    memset(&tmp, 0, sizeof tmp);
    for (int i = 0; i < MODEL_PERSIST_INTS; i++) {
        uint32_t v;
        p = get_u32(p, &v);
        tmp.persist_int[i] = (int)(int32_t)v;
    }
    if (nr != N_REAL || ni != N_INTEGER || nx != N_STATES) {
        FMU_ERR(c, "%s: layout mismatch (variables %u/%u, states %u)", fn, (unsigned)nr, (unsigned)ni, (unsigned)nx);
        return FMU_ERROR;
    }
    if (!(st & ST_ANY) || (st & (st - 1)) != 0) {
        FMU_ERR(c, "%s: invalid machine state %u", fn, (unsigned)st);
        return FMU_ERROR;
    }
    tmp.state = (FmuState)st;
    tmp.tolerance_defined = told ? 1 : 0;
    for (int i = 0; i < N_REAL; i++) p = get_f64(p, &tmp.real[i]);
    for (int i = 0; i < N_INTEGER; i++) {
        uint32_t v;
        p = get_u32(p, &v);
        tmp.integer[i] = (int)(int32_t)v;
    }
    for (int i = 0; i < N_STATES; i++) p = get_f64(p, &tmp.x[i]);
    p = get_f64(p, &tmp.time);
    p = get_f64(p, &tmp.start_time);
    p = get_f64(p, &tmp.tolerance);
    int persist_finite = 1;
    for (int i = 0; i < MODEL_PERSIST_REALS; i++) {
        p = get_f64(p, &tmp.persist_real[i]);
        if (!isfinite(tmp.persist_real[i])) persist_finite = 0;
    }
    for (int i = 0; i < N_REAL; i++)
        if (REAL_CAUSALITY[i] != CAUSALITY_OUTPUT && !isfinite(tmp.real[i])) {
            FMU_ERR(c, "%s: %s is not finite in the serialized state", fn, REAL_NAMES[i]);
            return FMU_ERROR;
        }
    for (int i = 0; i < N_STATES; i++)
        if (!isfinite(tmp.x[i])) {
            FMU_ERR(c, "%s: state %d is not finite in the serialized state", fn, i);
            return FMU_ERROR;
        }
    if (!isfinite(tmp.time) || !persist_finite || !isfinite(tmp.tolerance)) {
        FMU_ERR(c, "%s: time or solver data not finite", fn);
        return FMU_ERROR;
    }
    SavedState *s = (SavedState *)*state;
    if (s && (s->magic != SAVED_MAGIC || s->owner != c)) {
        FMU_ERR(c, "%s: *FMUstate is neither NULL nor a state of this instance", fn);
        return FMU_ERROR;
    }
    if (!s) {
        s = new_state(c);
        if (!s) { FMU_ERR(c, "%s: out of memory", fn); return FMU_ERROR; }
    }
    tmp.magic = SAVED_MAGIC;
    tmp.owner = s->owner;
    tmp.next = s->next;
    tmp.prev = s->prev;
    *s = tmp;
    *state = s;
    return FMU_OK;
}

/* ---- directional and adjoint derivatives --------------------------------------------------- */

static int known_index(unsigned vr) {   /* 0..N_STATES-1: a state; N_STATES..: an input; -1: neither */
    for (int i = 0; i < N_STATES; i++)
        if ((unsigned)STATE_VR[i] == vr) return i;
    for (int i = 0; i < N_INPUTS; i++)
        if ((unsigned)INPUT_VR[i] == vr) return N_STATES + i;
    return -1;
}

FmuStatus fmu_derivatives(FmuInstance *c, const char *fn, const unsigned unknowns[], size_t n_unknown,
                          const unsigned knowns[], size_t n_known, const double seed[], double sensitivity[],
                          int adjoint) {
    const size_t n_seed = adjoint ? n_unknown : n_known, n_sens = adjoint ? n_known : n_unknown;
    if ((n_unknown && !unknowns) || (n_known && !knowns) || (n_seed && !seed) || (n_sens && !sensitivity)) {
        FMU_ERR(c, "%s: a reference or value array is NULL", fn);
        return FMU_ERROR;
    }
    if (!FMU_MODEL.jvp) {
        FMU_ERR(c, "%s: this model provides no derivatives", fn);
        return FMU_ERROR;
    }
    for (size_t k = 0; k < n_seed; k++)
        if (!isfinite(seed[k])) {
            FMU_ERR(c, "%s: %s[%zu] = %g is not finite", fn, adjoint ? "seed" : "dvKnown", k, seed[k]);
            return FMU_ERROR;
        }
    for (size_t k = 0; k < n_unknown; k++) {
        if (unknowns[k] >= N_REAL || (REAL_CAUSALITY[unknowns[k]] != CAUSALITY_OUTPUT &&
                                      REAL_CAUSALITY[unknowns[k]] != CAUSALITY_LOCAL)) {
            FMU_ERR(c, "%s: unknown %u is not an output or a state derivative", fn, unknowns[k]);
            return FMU_ERROR;
        }
    }
    prepare_eval(c);
    for (size_t k = 0; k < n_known; k++)
        if (known_index(knowns[k]) < 0) {
            FMU_ERR(c, "%s: known %u is not a continuous state or an input", fn, knowns[k]);
            return FMU_ERROR;
        }
    double seed_xu[FMU_DIM(N_STATES + N_INPUTS)], dv[N_REAL];
    if (!adjoint) {
        memset(seed_xu, 0, sizeof seed_xu);
        for (size_t k = 0; k < n_known; k++) seed_xu[known_index(knowns[k])] += seed[k];
        FMU_MODEL.jvp(c, seed_xu, seed_xu + N_STATES, dv);
        for (size_t k = 0; k < n_unknown; k++) sensitivity[k] = dv[unknowns[k]];
        return FMU_OK;
    }
    /* Adjoint: one directional derivative per known (its column of the Jacobian), weighted by the seed. */
    for (size_t j = 0; j < n_known; j++) {
        memset(seed_xu, 0, sizeof seed_xu);
        seed_xu[known_index(knowns[j])] = 1.0;
        FMU_MODEL.jvp(c, seed_xu, seed_xu + N_STATES, dv);
        double acc = 0.0;
        for (size_t i = 0; i < n_unknown; i++) acc += seed[i] * dv[unknowns[i]];
        sensitivity[j] = acc;
    }
    return FMU_OK;
}

/* ---- Model Exchange ------------------------------------------------------------------------ */

FmuStatus fmu_set_time(FmuInstance *c, const char *fn, double time) {
    if (!c->is_me) { FMU_ERR(c, "%s: only for Model Exchange instances", fn); return FMU_ERROR; }
    if (!isfinite(time)) { FMU_ERR(c, "%s: time = %g is not finite", fn, time); return FMU_ERROR; }
    c->time = time;
    return FMU_OK;
}

int fmu_check_nx(const FmuInstance *c, const char *fn, const void *p, size_t nx) {
    if (!c->is_me) { FMU_ERR(c, "%s: only for Model Exchange instances", fn); return 1; }
    if (!p && nx) { FMU_ERR(c, "%s: array is NULL", fn); return 1; }
    if (nx != N_STATES) {
        FMU_ERR(c, "%s: nx = %zu but the model has %d continuous states", fn, nx, N_STATES);
        return 1;
    }
    return 0;
}

FmuStatus fmu_set_states(FmuInstance *c, const char *fn, const double x[], size_t nx) {
    if (fmu_check_nx(c, fn, x, nx)) return FMU_ERROR;
    for (size_t i = 0; i < nx; i++)
        if (!isfinite(x[i])) {
            FMU_ERR(c, "%s: x[%zu] (%s) = %g rejected: not finite", fn, i, REAL_NAMES[STATE_VR[i]], x[i]);
            return FMU_ERROR;
        }
    if (nx) memcpy(c->x, x, sizeof(double) * nx);
    c->outputs_valid = 0;
    return FMU_OK;
}

FmuStatus fmu_get_states(FmuInstance *c, const char *fn, double x[], size_t nx) {
    if (fmu_check_nx(c, fn, x, nx)) return FMU_ERROR;
#if N_STATES > 0
    if (c->state & ST_INIT_MODE) FMU_MODEL.initial_state(c, c->x);
#endif
    if (nx) memcpy(x, c->x, sizeof(double) * nx);
    return FMU_OK;
}

FmuStatus fmu_get_state_derivatives(FmuInstance *c, const char *fn, double dx[], size_t nx) {
    if (fmu_check_nx(c, fn, dx, nx)) return FMU_ERROR;
    prepare_eval(c);
#if N_STATES > 0
    FMU_MODEL.derivatives(c, c->x, dx);
#endif
    return FMU_OK;
}

FmuStatus fmu_get_nominals(FmuInstance *c, const char *fn, double x[], size_t nx) {
    if (fmu_check_nx(c, fn, x, nx)) return FMU_ERROR;
    for (size_t i = 0; i < nx; i++) x[i] = 1.0;
    return FMU_OK;
}

FmuStatus fmu_get_event_indicators(FmuInstance *c, const char *fn, size_t ni) {
    if (!c->is_me) { FMU_ERR(c, "%s: only for Model Exchange instances", fn); return FMU_ERROR; }
    if (ni != 0) {
        FMU_ERR(c, "%s: ni = %zu but the model has no event indicators", fn, ni);
        return FMU_ERROR;
    }
    return FMU_OK;
}

/* ---- Co-Simulation ------------------------------------------------------------------------- */

FmuStatus fmu_do_step(FmuInstance *c, const char *fn, double t0, double h) {
    if (!(isfinite(h) && h > 0.0)) {
        FMU_ERR(c, "%s: communicationStepSize = %g must be a finite number > 0", fn, h);
        return FMU_ERROR;
    }
    if (!isfinite(t0) || fabs(t0 - c->time) > 1e-9 * fmax(1.0, fabs(c->time))) {
        FMU_ERR(c, "%s: currentCommunicationPoint = %.17g does not match the FMU time %.17g", fn, t0, c->time);
        return FMU_ERROR;
    }
    if (!c->const_valid) {
        FMU_MODEL.setup(c);
        c->const_valid = 1;
    }
    FMU_MODEL.inputs(c);
    memcpy(c->x_backup, c->x, sizeof c->x);
    char why[256];
    if (FMU_MODEL.step(c, t0, t0 + h, why, sizeof why) != 0) {
        memcpy(c->x, c->x_backup, sizeof c->x);
        FMU_ERR(c, "%s: integration from t = %.17g over %g s failed (%s); the state is left at the start of the step",
                fn, t0, h, why);
        return FMU_ERROR;
    }
    c->time = t0 + h;
    c->outputs_valid = 0;
    return FMU_OK;
}
